//! Discrete actions in the checkpoint format: a bad `env.action_space` or a network that does
//! not fit it is a typed error naming the field; the shipped (format 1) checkpoints read and
//! write byte for byte as before. (The categorical closed forms and the Burn path's agreement
//! with the fast path are tested on the training side, `agents/tests/categorical_policy.rs`.)

use knotfly_envs::EnvSpec;
use knotfly_policies::checkpoint::{META_FILE, parse_meta};
use knotfly_policies::{
    ActionDistribution, CheckpointError, CheckpointMeta, NetworkConfig, RunningMeanStd, pretrained,
};
use std::path::Path;

/// The metadata of a categorical checkpoint for `n` choices observing 3 numbers.
fn categorical_meta(n: usize) -> CheckpointMeta {
    let network = NetworkConfig::categorical(3, n);
    let stats = RunningMeanStd::new(3, 10.0);
    CheckpointMeta::new("cartpole", EnvSpec::discrete(3, n), network, stats)
}

/// One edit of a `policy.json` value.
type Edit = Box<dyn Fn(&mut serde_json::Value)>;

/// The `policy.json` of a categorical checkpoint with one edit.
fn edited(edit: impl Fn(&mut serde_json::Value)) -> String {
    let mut value = serde_json::to_value(categorical_meta(2)).unwrap();
    edit(&mut value);
    serde_json::to_string(&value).unwrap()
}

fn invalid_field(text: &str) -> (String, String) {
    match parse_meta(Path::new("ckpt/policy.json"), text) {
        Err(CheckpointError::Invalid { field, message, .. }) => (field, message),
        other => panic!("expected an invalid field, got {other:?}"),
    }
}

#[test]
fn bad_action_spaces_name_the_field() {
    let cases: [(&str, Edit); 6] = [
        (
            "env.action_space.n",
            Box::new(|v| v["env"]["action_space"]["n"] = 0.into()),
        ),
        (
            "env.action_dim",
            Box::new(|v| v["env"]["action_dim"] = 2.into()),
        ),
        (
            "env.action_low",
            Box::new(|v| v["env"]["action_low"] = serde_json::json!([0.0])),
        ),
        (
            "network.action_dim",
            Box::new(|v| {
                v["network"]["action_dim"] = 3.into();
            }),
        ),
        (
            "network.distribution",
            Box::new(|v| {
                v["network"].as_object_mut().unwrap().remove("distribution");
            }),
        ),
        (
            "env.action_low",
            Box::new(|v| {
                v["env"].as_object_mut().unwrap().remove("action_space");
            }),
        ),
    ];
    for (field, edit) in cases {
        let (got, message) = invalid_field(&edited(edit));
        assert_eq!(got, field, "{message}");
        let err = parse_meta(Path::new("ckpt/policy.json"), &edited(|_| {}));
        assert!(err.is_ok(), "{err:?}");
    }
    // An unknown space or distribution is a JSON error that names it.
    for (edit, needle) in [
        (
            Box::new(|v: &mut serde_json::Value| {
                v["env"]["action_space"]["type"] = "multi_discrete".into()
            }) as Edit,
            "multi_discrete",
        ),
        (
            Box::new(|v: &mut serde_json::Value| v["network"]["distribution"] = "beta".into()),
            "beta",
        ),
        (
            Box::new(|v: &mut serde_json::Value| v["env"]["action_space"]["m"] = 2.into()),
            "unknown field `m`",
        ),
    ] {
        match parse_meta(Path::new("ckpt/policy.json"), &edited(edit)) {
            Err(CheckpointError::Json { message, .. }) => {
                assert!(message.contains(needle), "{message}")
            }
            other => panic!("expected a JSON error naming `{needle}`, got {other:?}"),
        }
    }
    // A Gaussian checkpoint's network cannot claim a discrete space either.
    let gaussian = NetworkConfig::cleanrl(4, 2);
    assert_eq!(gaussian.distribution, ActionDistribution::Gaussian);
    let meta = CheckpointMeta::new(
        "cartpole",
        EnvSpec::discrete(4, 2),
        gaussian,
        RunningMeanStd::new(4, 10.0),
    );
    let text = serde_json::to_string(&meta).unwrap();
    assert_eq!(invalid_field(&text).0, "network.distribution");
}

/// Every shipped checkpoint (format 1, written before discrete spaces existed) parses, and its
/// metadata written again is its `policy.json` byte for byte: no new field appears in a
/// continuous checkpoint.
#[test]
fn format_1_checkpoints_read_and_write_unchanged() {
    for shipped in [
        pretrained::REPLANNER_DEFAULT,
        pretrained::REPLANNER_THESIS,
        pretrained::REPLANNER_CRAZYFLIE,
        pretrained::TRACKER_DEFAULT,
        pretrained::TRACKER_STACK,
        pretrained::TRACKER_THESIS,
    ] {
        let path = shipped.dir().join(META_FILE);
        let text = std::fs::read_to_string(&path).unwrap();
        let meta = parse_meta(&path, &text).unwrap();
        assert!(!meta.network.is_categorical());
        let again = serde_json::to_string_pretty(&meta).unwrap();
        assert_eq!(again.trim_end(), text.trim_end(), "{}", shipped.name);
        assert!(shipped.checkpoint().unwrap().tensor("log_std").is_some());
    }
}
