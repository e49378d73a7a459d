//! An experiment (docs/tracker.md, "What limits tracking"): how well a controller could track
//! `eval tracker`'s trajectories with its commands within ±B (30° in the thesis) if it knew the
//! whole future trajectory in advance, on simplified models of the vehicle and on the simulator:
//!
//! * **`point`: a lag-free point mass.** The tilt is whatever is asked, instantly; altitude held
//!   exactly; drag met along the reference. Holding altitude, the acceleration along one axis is
//!   g tan θ (x) or g tan φ / cos θ (y), so a tilt within ±B allows at most a_B = g tan B / cos B
//!   per axis (6.54 m/s² at 30°; the thrust limit is dropped). Each axis obeys ë = u − uʳ
//!   (uʳ = p̈ʳ + drag(ṗʳ), what the reference needs), |u| ≤ a_B. Every limit of the real vehicle
//!   is kept or loosened, so this optimum bounds every controller that holds its tilt within ±B.
//! * **`attitude`: the attitude-loop model** of `AttitudeLqr` (position, velocity, tilt and the
//!   firmware's attitude integral per axis; `axis_model`, ZOH at 100 Hz), driven by the tilt
//!   command's deviation from the model-inverting feed-forward τ_cʳ (drag included), with
//!   |τ_c| ≤ B. It takes the rate loop as ideal and drops the integral clamp, the thrust limit and
//!   the motor saturation (optimistic), and its acceleration is linear in the tilt, gτ (at 30°:
//!   5.14 m/s² where the vehicle reaches g tan 30° = 5.66; B = 38.2° gives the model the vehicle's
//!   a_B of 30°). Not a relaxation of the simulator, so its optimum is an estimate, not a bound.
//! * **`linearized`**: the same with the acceleration's slope by the tilt linearised along the
//!   reference (g / cos² τʳ for x, g / (cos² τʳ_y cos τʳ_x) for y) — pessimistic where the bound
//!   binds, since tan is convex there.
//! * **`simulator`: the simulator itself.** Gauss–Newton on the whole command sequence from the
//!   attitude-model LQR's flight (`floor::simulator::simulator_floor`): what it reaches is flown, so it is achievable, but
//!   a local optimum, not a bound. Here ITERATIONS are per round's QP and the last argument is the
//!   number of rounds (the bound B is the environment's own 30°).
//!
//! **The QP.** Per trajectory and axis (for `simulator`, per round, on the measured response),
//! δ held over each 10 ms step, the error sampled after every step as `eval tracker` samples it,
//! from rest on the reference: min ½ Σₖ eₖ² (position only) over the box, by FISTA with adaptive
//! restart. For the models the number reported is a *certified* lower bound on the QP's optimum
//! by Lagrangian duality, the value reached printed beside it. Its RMS over every step of every
//! trajectory is what the model's vehicle could at best score in `eval tracker`'s x, y columns.
//!
//! The models, the QP and the search are the library's (`knotfly_training::tracker::floor`);
//! `eval tracker-floor` reports the `simulator` and `attitude` modes on either preset. Here the
//! world is the `thesis` preset's. The `simulator` RMS counts a trajectory the LQR loses up to its
//! last step, as `eval tracker` does.
//!
//!     cargo run --release -p knotfly-experiments --bin tracker_bound -- \
//!         [episodes 500] [seed 1] [bound B, deg 30] [QP iterations 20000] \
//!         [model point|attitude|linearized|simulator] [drag in the reference's need 1|0,
//!         or simulator rounds 5]

use knotfly_envs::tracker::TrackerConfig;
use knotfly_training::tracker::floor::model::{
    ModelBound, ModelSettings, VehicleModel, model_bound,
};
use knotfly_training::tracker::floor::simulator::SimulatorSettings;
use knotfly_training::tracker::floor::{simulator_flights, summaries};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().collect();
    // Positional numbers, defaults when absent; one that does not parse is an error.
    let number = |i: usize, default: f64| -> Result<f64, String> {
        args.get(i).map_or(Ok(default), |s| {
            s.parse()
                .map_err(|_| format!("argument {i}: `{s}` is not a number"))
        })
    };
    let episodes = number(1, 500.0)? as u64;
    let seed = number(2, 1.0)? as u64;
    let tilt = number(3, 30.0)?.to_radians();
    let iterations = number(4, 20000.0)? as usize;
    let cfg = TrackerConfig::thesis();
    let started = std::time::Instant::now();
    let vehicle = match args.get(5).map_or("point", String::as_str) {
        "point" => VehicleModel::Point,
        "attitude" => VehicleModel::Attitude,
        "linearized" => VehicleModel::Linearized,
        "simulator" => {
            let rounds = number(6, 5.0)? as usize;
            let flights = simulator_flights(
                &cfg,
                seed,
                episodes,
                &SimulatorSettings { rounds, iterations },
            )?;
            let [lqr, best] = summaries(cfg.preset, seed, &flights);
            println!(
                "Gauss-Newton on the simulator's command sequence, {rounds} rounds of \
                 {iterations} FISTA iterations, {episodes} trajectories (seed {seed}; {} lost by \
                 the LQR): RMS x / y, attitude-model LQR {:.2} / {:.2} cm, best found \
                 {:.2} / {:.2} cm ({:.1} s)",
                best.terminated,
                lqr.rms.x_cm,
                lqr.rms.y_cm,
                best.rms.x_cm,
                best.rms.y_cm,
                started.elapsed().as_secs_f64()
            );
            return Ok(());
        }
        other => {
            let expected = "expected `point`, `attitude`, `linearized` or `simulator`";
            return Err(format!("model `{other}`: {expected}").into());
        }
    };
    // The reference's drag in its need: on (1) or off (0).
    let drag = number(6, 1.0)? != 0.0;
    let settings = ModelSettings {
        vehicle,
        tilt_limit: tilt,
        drag,
        iterations,
    };
    let ModelBound {
        x_cm,
        y_cm,
        reached_x_cm,
        reached_y_cm,
        binding,
    } = model_bound(&cfg, seed, episodes, &settings)?;
    println!(
        "{}, commands within ±{:.1}° (bound {:.3} per axis), {episodes} \
         trajectories (seed {seed}), {iterations} FISTA iterations:\n  certified lower bound on the model's \
         RMS x / y: {x_cm:.3} / {y_cm:.3} cm (primal reached {reached_x_cm:.3} / {reached_y_cm:.3} cm); the bound binds on {binding} \
         trajectories ({:.1} s)",
        match vehicle {
            VehicleModel::Point => "lag-free point mass",
            VehicleModel::Attitude => "attitude-loop model",
            VehicleModel::Linearized => "attitude-loop model, linearised gain",
        },
        tilt.to_degrees(),
        vehicle.input_limit(tilt),
        started.elapsed().as_secs_f64()
    );
    Ok(())
}
