//! Shared by the tests that check an environment step by step against a Gymnasium fixture.

use serde_json::Value;

/// The fixture `tests/fixtures/<name>` (JSON written by its generator script beside it).
pub fn gymnasium_fixture(name: &str) -> Value {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/fixtures")
        .join(name);
    let text = std::fs::read_to_string(&path)
        .unwrap_or_else(|e| panic!("read the Gymnasium fixture {}: {e}", path.display()));
    serde_json::from_str(&text).expect("parse the Gymnasium fixture")
}

/// A JSON array of numbers.
pub fn floats(v: &Value) -> Vec<f64> {
    v.as_array()
        .expect("array")
        .iter()
        .map(|x| x.as_f64().expect("number"))
        .collect()
}
