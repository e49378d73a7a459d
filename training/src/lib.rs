//! # knotfly-training — the binaries and their reports
//!
//! `train` and `eval`: the command-line contract of SPEC §10 ([`cli`]), the tasks and their
//! tuned defaults ([`tasks`]), the training run ([`train`]) with its TensorBoard logging and
//! progress ([`logging`]), parallel Monte-Carlo evaluation ([`evaluate`]), the tables and JSON it
//! prints and writes ([`report`]), per-replan traces, and SVG plots of a flight ([`plot`]); the
//! tracker's evaluation and Table 4.3 ([`tracker_eval`]) and its plot ([`tracker_plot`]).

pub mod cli;
pub mod evaluate;
pub mod logging;
pub mod plot;
pub mod report;
pub mod tasks;
pub mod tracker_eval;
pub mod tracker_plot;
pub mod train;
