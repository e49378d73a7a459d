//! # knotfly-training — the binaries and their reports
//!
//! `eval` (and, with the PPO issue, `train`): the command-line contract of SPEC §10, parallel
//! Monte-Carlo evaluation ([`evaluate`]), the tables and JSON it prints and writes ([`report`]),
//! per-replan traces, and SVG plots of a flight ([`plot`]).

pub mod cli;
pub mod evaluate;
pub mod plot;
pub mod report;
