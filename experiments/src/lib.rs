//! # knotfly-experiments — research programs, kept apart from the library
//!
//! Each program is a binary of this crate (`cargo run --release -p knotfly-experiments --bin
//! NAME -- ...`); its module doc gives its arguments and the docs section whose tables it
//! produced:
//!
//! * `calibrate`: the replanner presets' calibration grids in the forest crossing
//!   (docs/replanner.md, "Calibration");
//! * `tune_tracker`: the tuning of the tracker's classical controllers;
//! * `tracker_mpc`: a model-predictive tracker on the attitude-loop model;
//! * `tracker_bound`: what the whole future of a trajectory would buy (command sequences
//!   optimised with the trajectory known in advance);
//! * `minibatch_timing`: one PPO minibatch step (forward, backward, global clip, Adam) in
//!   isolation.
//!
//! Nothing here is published or tested as a product; what users need is promoted into the
//! library crates.
