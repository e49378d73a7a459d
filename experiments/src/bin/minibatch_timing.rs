//! Times one PPO minibatch step (forward, backward, global clip, Adam) on the tracker's sizes
//! (8 → 64 → 64 → 2 actor, same critic), split into its parts. `cargo run --release -p
//! knotfly-experiments --bin minibatch_timing [samples] [hidden]`: `hidden` (default 64) sets the
//! width of both hidden layers, so the same operations run on more or less arithmetic.

use burn::optim::{AdamConfig, GradientsParams};
use burn::tensor::{Tensor, TensorData};
use knotfly_agents::ActorCritic;
use knotfly_agents::distribution::{gaussian_entropy, gaussian_log_prob};
use knotfly_agents::grad_clip::clip_global_norm;
use knotfly_agents::ppo::training_device;
use knotfly_policies::NetworkConfig;
use std::time::Instant;

fn main() {
    let n: usize = std::env::args()
        .nth(1)
        .and_then(|s| s.parse().ok())
        .unwrap_or(512);
    let hidden: usize = std::env::args()
        .nth(2)
        .and_then(|s| s.parse().ok())
        .unwrap_or(64);
    let pool = rayon::ThreadPoolBuilder::new()
        .build()
        .expect("thread pool");
    pool.install(|| run(n, hidden));
}

fn run(n: usize, hidden: usize) {
    let dev = training_device();
    let cfg = NetworkConfig {
        hidden: vec![hidden, hidden],
        ..NetworkConfig::cleanrl(8, 2)
    };
    let mut model = ActorCritic::new(&cfg, 1, &dev).expect("network");
    let mut optim = AdamConfig::new().with_epsilon(1e-5).init();
    let data = |k: usize, scale: f32| -> Vec<f32> {
        (0..k)
            .map(|i| ((i * 7919 % 1000) as f32 / 500.0 - 1.0) * scale)
            .collect()
    };
    let (obs, act, adv, ret, oldv, oldlp) = (
        data(n * 8, 1.0),
        data(n * 2, 0.5),
        data(n, 1.0),
        data(n, 1.0),
        data(n, 0.9),
        data(n, 0.2),
    );
    let reps = 200;
    let mut t = [0.0f64; 4];
    for rep in 0..reps + 20 {
        let t0 = Instant::now();
        let o = Tensor::<2>::from_data(TensorData::new(obs.clone(), [n, 8]), &dev);
        let a = Tensor::<2>::from_data(TensorData::new(act.clone(), [n, 2]), &dev);
        let t1 = |v: &Vec<f32>| Tensor::<1>::from_data(TensorData::new(v.clone(), [n]), &dev);
        let (adv, ret, oldv, oldlp) = (t1(&adv), t1(&ret), t1(&oldv), t1(&oldlp));
        let log_std = model
            .clamped_log_std()
            .expect("the Gaussian network built above has log σ");
        let lp = gaussian_log_prob(a, model.mean(o.clone()), log_std.clone());
        let v = model.value(o);
        let ratio = (lp - oldlp).exp();
        let pg = (adv.clone().neg() * ratio.clone())
            .max_pair(adv.neg() * ratio.clamp(0.8, 1.2))
            .mean();
        let vc = oldv.clone() + (v.clone() - oldv).clamp(-0.2, 0.2);
        let vl = (v - ret.clone())
            .square()
            .max_pair((vc - ret).square())
            .mean()
            .mul_scalar(0.5);
        let loss = pg - gaussian_entropy(log_std).mul_scalar(0.0) + vl.mul_scalar(0.5);
        let t_fwd = Instant::now();
        let mut grads = GradientsParams::from_grads(loss.backward(), &model);
        let t_bwd = Instant::now();
        clip_global_norm(&model, &mut grads, 0.5);
        let t_clip = Instant::now();
        model = optim.step(1e-4, model, grads);
        let t_adam = Instant::now();
        if rep >= 20 {
            t[0] += (t_fwd - t0).as_secs_f64();
            t[1] += (t_bwd - t_fwd).as_secs_f64();
            t[2] += (t_clip - t_bwd).as_secs_f64();
            t[3] += (t_adam - t_clip).as_secs_f64();
        }
    }
    let ms = |x: f64| x * 1e3 / reps as f64;
    println!(
        "{n} samples, hidden {hidden}: forward+loss {:.2} ms, backward {:.2} ms, global clip {:.2} ms, Adam {:.2} ms, total {:.2} ms",
        ms(t[0]),
        ms(t[1]),
        ms(t[2]),
        ms(t[3]),
        ms(t.iter().sum())
    );
}
