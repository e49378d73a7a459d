//! # knotfly-envs — the worlds
//!
//! Everything a knotfly agent acts in, with no learning code: clamped B-splines ([`bspline`]),
//! quadrotor differential flatness ([`flatness`]), Poisson forests and the sector sensor
//! ([`forest`]), the replanner task of thesis chapter 3 ([`replanner`]: conflict decision, knot
//! insertion, constraints, reward, presets, closed-loop flight), the tracker task of chapter 4
//! ([`tracker`]: Crazyflie dynamics, firmware inner loops, feasible random trajectories, the
//! 100 Hz roll/pitch environment), Gymnasium's Pendulum-v1 ([`pendulum`]) and CartPole-v1
//! ([`cartpole`]), the sanity tasks for continuous and discrete actions, the [`env::Env`] trait
//! with its action spaces, frame stacking ([`frame_stack`]), and the rayon vector environment the PPO engine steps ([`vec_env`]).
//! Equation numbers "(3.30)" refer to the thesis (Hasanzade, ITU 2021).

pub mod bspline;
pub mod cartpole;
pub mod env;
pub mod flatness;
pub mod forest;
pub mod frame_stack;
pub mod pendulum;
pub mod replanner;
pub mod seeding;
pub mod tracker;
pub mod vec_env;

pub use bspline::{BSpline, Point, SplineError, Trajectory};
pub use cartpole::CartPole;
pub use env::{ActionSpace, Env, EnvError, EnvSpec, Step};
pub use forest::{Forest, ForestConfig, Obstacle, Sensor};
pub use frame_stack::{FrameStack, ObservationHistory};
pub use pendulum::Pendulum;
pub use vec_env::{EpisodeStats, VecEnv};
