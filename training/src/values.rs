//! Command-line values that several commands' arguments share: the parsers of presets,
//! densities and devices, each refusing a bad value with a message naming it, and the episode
//! maximum.

use knotfly_envs::replanner::ReplannerPreset;
use knotfly_envs::tracker::TrackerPreset;

/// Most episodes one evaluation flies, in training (`[evaluation] episodes`) and in every `eval`
/// command (`--episodes`).
pub const MAX_EPISODES: u64 = 1_000_000;

pub fn parse_preset(s: &str) -> Result<ReplannerPreset, String> {
    s.parse::<ReplannerPreset>().map_err(|e| e.to_string())
}

/// A replanner decision by name (`knot` or `horizon`).
pub fn parse_decision(s: &str) -> Result<knotfly_envs::replanner::DecisionKind, String> {
    use knotfly_envs::replanner::DecisionKind;
    DecisionKind::from_name(s).ok_or_else(|| {
        let names: Vec<&str> = DecisionKind::ALL.iter().map(|d| d.name()).collect();
        format!(
            "unknown decision `{s}`: expected one of {}",
            names.join(", ")
        )
    })
}

pub fn parse_device(s: &str) -> Result<knotfly_agents::ComputeDevice, String> {
    s.parse()
        .map_err(|e: knotfly_agents::DeviceError| e.to_string())
}

pub fn parse_tracker_preset(s: &str) -> Result<TrackerPreset, String> {
    s.parse::<TrackerPreset>().map_err(|e| e.to_string())
}

pub fn parse_density(s: &str) -> Result<f64, String> {
    let v: f64 = s.parse().map_err(|_| format!("`{s}` is not a number"))?;
    if v.is_finite() && (0.0..=2.0).contains(&v) {
        Ok(v)
    } else {
        Err(format!("density {v} must be in [0, 2] obstacles/m²"))
    }
}

/// A plant mismatch case by name, or `all` for every case.
pub fn parse_mismatch(s: &str) -> Result<Vec<knotfly_envs::tracker::MismatchCase>, String> {
    use knotfly_envs::tracker::MismatchCase;
    if s == "all" {
        return Ok(MismatchCase::ALL.to_vec());
    }
    MismatchCase::from_name(s).map(|c| vec![c]).ok_or_else(|| {
        let names: Vec<&str> = MismatchCase::ALL.iter().map(|c| c.name()).collect();
        format!(
            "unknown mismatch case `{s}`: expected all or one of {}",
            names.join(", ")
        )
    })
}
