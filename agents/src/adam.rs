//! Adam (Kingma & Ba 2015) as Burn 0.22's `Adam` computes it, one pass per parameter on the
//! `flex` CPU backend.
//!
//! Burn's `Adam` updates each parameter with eleven tensor operations (the two moments, the bias
//! correction, the step), about a tenth of a PPO minibatch step at knotfly's sizes. [`FusedAdam`]
//! does, element by element, the same f32 operations in the same order, with its state in Burn's
//! own type (`AdamState`), so its steps, its saved optimizer files and a resume are the same to the
//! bit; a test checks both against Burn's. Off `flex`, or for another dtype, it is Burn's `Adam`.
//!
//! Per element, for the gradient g, the moments m and v, the step count t, β₁, β₂, ε and the
//! learning rate η (rounded to f32):
//!
//! * m ← m·β₁ + g·(1 − β₁) and v ← v·β₂ + (g·g)·(1 − β₂) (at the first step m ← g·(1 − β₁), v ← (g·g)·(1 − β₂));
//! * c₂ = √(1 − β₂ᵗ), c = c₂ / (1 − β₁ᵗ), both in f32;
//! * θ ← θ − ((m·c) / (√v + ε·c₂))·η.

use burn::backend::Flex;
use burn::backend::flex::FlexTensor;
use burn::optim::{
    Adam, AdamConfig, AdamState, AdaptiveMomentumState, LearningRate, ModuleOptimizer, Optimizer,
};
use burn::tensor::{Device, Tensor, TensorData};

/// Burn's Adam with the given ε and Burn's default β₁ 0.9 and β₂ 0.999, fused on `flex`.
#[derive(Clone)]
pub struct FusedAdam {
    burn: Adam,
    beta_1: f32,
    beta_2: f32,
    epsilon: f32,
}

impl FusedAdam {
    /// The optimizer `AdamConfig::new().with_epsilon(epsilon)` builds.
    pub fn new(epsilon: f32) -> Self {
        let (beta_1, beta_2) = (0.9, 0.999);
        let config = AdamConfig::new()
            .with_beta_1(beta_1)
            .with_beta_2(beta_2)
            .with_epsilon(epsilon);
        Self {
            burn: config.build(),
            beta_1,
            beta_2,
            epsilon,
        }
    }

    /// The whole-module optimizer (`AdamConfig::init`'s counterpart, without gradient clipping:
    /// PPO clips by the global norm itself).
    pub fn init(epsilon: f32) -> ModuleOptimizer {
        ModuleOptimizer::from(Self::new(epsilon))
    }

    /// One step of one parameter on flex; `None` where the tensors are not flex f32 ones.
    fn step_flex<const D: usize>(
        &self,
        lr: LearningRate,
        tensor: &Tensor<D>,
        grad: &Tensor<D>,
        state: Option<&AdamState<D>>,
    ) -> Option<(Tensor<D>, AdamState<D>)> {
        let flex = |t: &Tensor<D>| t.clone().try_into_primitive::<Flex>().ok();
        let (theta, g) = (flex(tensor)?.to_contiguous(), flex(grad)?.to_contiguous());
        let moments = match state {
            Some(s) => Some((
                flex(&s.momentum.moment_1)?.to_contiguous(),
                flex(&s.momentum.moment_2)?.to_contiguous(),
                s.momentum.time,
            )),
            None => None,
        };
        let (theta_v, g_v) = (theta.as_slice::<f32>()?, g.as_slice::<f32>()?);
        let (f1, f2) = (1.0 - self.beta_1, 1.0 - self.beta_2);
        let (m, v, time): (Vec<f32>, Vec<f32>, usize) = match &moments {
            Some((m, v, time)) => {
                let (m, v) = (m.as_slice::<f32>()?, v.as_slice::<f32>()?);
                (
                    m.iter()
                        .zip(g_v)
                        .map(|(&m, &g)| m * self.beta_1 + g * f1)
                        .collect(),
                    v.iter()
                        .zip(g_v)
                        .map(|(&v, &g)| v * self.beta_2 + (g * g) * f2)
                        .collect(),
                    time + 1,
                )
            }
            None => (
                g_v.iter().map(|&g| g * f1).collect(),
                g_v.iter().map(|&g| (g * g) * f2).collect(),
                1,
            ),
        };
        let t = time as i32;
        let c2 = (1.0 - self.beta_2.powi(t)).sqrt();
        let c = c2 / (1.0 - self.beta_1.powi(t));
        let (eps, lr) = (self.epsilon * c2, lr as f32);
        let updated: Vec<f32> = (theta_v.iter().zip(&m).zip(&v))
            .map(|((&theta, &m), &v)| theta - ((m * c) / (v.sqrt() + eps)) * lr)
            .collect();
        let shape = theta.layout().shape().clone();
        let tensor = |values: Vec<f32>| {
            Tensor::from_primitive::<Flex>(FlexTensor::from_data(TensorData::new(
                values,
                shape.clone(),
            )))
        };
        let state = AdamState::new(AdaptiveMomentumState::new(time, tensor(m), tensor(v)));
        Some((tensor(updated), state))
    }
}

impl Optimizer for FusedAdam {
    type State<const D: usize> = AdamState<D>;

    fn step<const D: usize>(
        &self,
        lr: LearningRate,
        tensor: Tensor<D>,
        grad: Tensor<D>,
        state: Option<Self::State<D>>,
    ) -> (Tensor<D>, Option<Self::State<D>>) {
        match self.step_flex(lr, &tensor, &grad, state.as_ref()) {
            Some((tensor, state)) => (tensor, Some(state)),
            None => self.burn.step(lr, tensor, grad, state),
        }
    }

    fn to_device<const D: usize>(state: Self::State<D>, device: &Device) -> Self::State<D> {
        <Adam as Optimizer>::to_device(state, device)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ActorCritic;
    use burn::optim::GradientsParams;
    use knotfly_policies::NetworkConfig;

    fn bits(model: &ActorCritic) -> Vec<Vec<u32>> {
        let tensors = model.named_tensors();
        tensors
            .iter()
            .map(|t| t.values.iter().map(|v| v.to_bits()).collect())
            .collect()
    }

    /// One step on a loss that reaches every parameter (the critic's values and the actor's
    /// means on fixed observations).
    fn step(model: ActorCritic, optimizer: &mut ModuleOptimizer, lr: f64) -> ActorCritic {
        let device = Device::flex().autodiff();
        let observations: Vec<f32> = (0..24).map(|i| (i as f32 * 0.37).sin()).collect();
        let x = Tensor::<2>::from_data(TensorData::new(observations, [8, 3]), &device);
        let loss = model.value(x.clone()).square().mean() + model.mean(x).mean();
        let grads = GradientsParams::from_grads(loss.backward(), &model);
        optimizer.step(lr, model, grads)
    }

    fn fresh() -> ActorCritic {
        let device = Device::flex().autodiff();
        let cfg = NetworkConfig::cleanrl(3, 1);
        ActorCritic::new(&cfg, 7, &device).expect("network")
    }

    /// The tests above compare with Burn's Adam; this one checks that they compared the fused
    /// pass, not Burn's Adam with itself.
    #[test]
    fn flex_parameters_take_the_fused_pass() {
        let device = Device::flex();
        let t = |v: Vec<f32>| Tensor::<1>::from_data(TensorData::new(v, [3]), &device);
        let adam = FusedAdam::new(1e-5);
        let first = adam.step_flex(
            1e-3,
            &t(vec![1.0, 2.0, 3.0]),
            &t(vec![0.5, -0.5, 0.0]),
            None,
        );
        let (_, state) = first.expect("flex tensors take the fused pass");
        let second = adam.step_flex(
            1e-3,
            &t(vec![1.0, 2.0, 3.0]),
            &t(vec![0.1, 0.2, 0.3]),
            Some(&state),
        );
        assert_eq!(second.map(|(_, s)| s.momentum.time), Some(2));
    }

    #[test]
    fn fused_adam_steps_as_burns_adam_to_the_bit() {
        let (mut burn, mut fused) = (
            AdamConfig::new().with_epsilon(1e-5).init(),
            FusedAdam::init(1e-5),
        );
        let (mut a, mut b) = (fresh(), fresh());
        for k in 0..4 {
            let lr = 1e-3 * (1.0 - k as f64 / 8.0);
            a = step(a, &mut burn, lr);
            b = step(b, &mut fused, lr);
            assert_eq!(bits(&a), bits(&b), "step {k}");
        }
    }

    /// Either optimizer resumes from the other's saved state and steps as it would have.
    #[test]
    fn fused_adam_and_burns_adam_read_each_others_state() {
        let mut burn = AdamConfig::new().with_epsilon(1e-5).init();
        let mut model = fresh();
        for _ in 0..3 {
            model = step(model, &mut burn, 1e-3);
        }
        let saved = burn.into_bytes().expect("state bytes");
        let mut resumed = FusedAdam::init(1e-5)
            .from_bytes(saved.clone())
            .expect("Burn's state read by the fused Adam");
        let (a, b) = (
            step(model.clone(), &mut burn, 1e-3),
            step(model.clone(), &mut resumed, 1e-3),
        );
        assert_eq!(bits(&a), bits(&b));

        let saved = resumed.into_bytes().expect("state bytes");
        let mut back = AdamConfig::new()
            .with_epsilon(1e-5)
            .init()
            .from_bytes(saved)
            .expect("the fused Adam's state read by Burn's");
        let (c, d) = (step(a.clone(), &mut burn, 1e-3), step(b, &mut back, 1e-3));
        assert_eq!(bits(&c), bits(&d));
        assert_ne!(bits(&a), bits(&c), "the steps moved the weights");
    }
}
