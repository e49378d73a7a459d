//! Fuzzing the checkpoint loader (docs/cli.md, "Fuzzing"): start from a valid saved checkpoint
//! and damage it — truncate `policy.safetensors`, flip bytes anywhere or in its header, set its
//! header length, rewrite its header JSON, retype, transpose or rename a tensor, write NaN into a weight, replace it by random bytes;
//! flip, truncate or replace `policy.json`, or change, remove or add fields anywhere in its JSON
//! tree; delete either file or the directory, or put a directory where a file belongs — one to
//! three of these at a time. [`Checkpoint::load`] and [`FastPolicy::load`] (what serving loads
//! with) must return `Ok` or `Err`
//! and never panic; every error names one of the checkpoint's files; whatever loads acts with
//! finite actions inside its bounds.
//!
//! `cargo test --release -p knotfly-policies --test fuzz_checkpoint` runs 256 cases;
//! `PROPTEST_CASES=10000 cargo test --release -p knotfly-policies --test fuzz_checkpoint` is the
//! long run (docs/cli.md, "Bad input").

mod common;

use knotfly_policies::checkpoint::{META_FILE, WEIGHTS_FILE};
use knotfly_policies::{Checkpoint, CheckpointError, FastPolicy};
use proptest::prelude::*;
use proptest::sample::Index;
use serde_json::Value;
use std::panic::{AssertUnwindSafe, catch_unwind};
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

/// The valid checkpoint every case starts from: (policy.json text, policy.safetensors bytes).
fn original() -> &'static (String, Vec<u8>) {
    static ORIGINAL: OnceLock<(String, Vec<u8>)> = OnceLock::new();
    ORIGINAL.get_or_init(|| {
        let mut checkpoint = common::patterned_checkpoint("pendulum", 3, 1, 0.4, 0.3);
        let meta = &mut checkpoint.meta;
        let stats = &mut meta.observation_normalization;
        stats.mean = vec![0.1, -0.2, 0.3];
        stats.var = vec![0.5, 1.5, 2.5];
        stats.count = 4096.0;
        meta.env = knotfly_envs::EnvSpec::continuous(3, vec![-2.0], vec![2.0]);
        meta.training = serde_json::json!({"gamma": 0.95, "hidden": [8, 8]});
        (meta.steps, meta.seed) = (4096, 1);
        let dir = scratch_root().join("original");
        checkpoint.save(&dir).unwrap();
        let files = (
            std::fs::read_to_string(dir.join(META_FILE)).unwrap(),
            std::fs::read(dir.join(WEIGHTS_FILE)).unwrap(),
        );
        assert!(Checkpoint::load(&dir).is_ok());
        files
    })
}

fn scratch_root() -> PathBuf {
    std::env::temp_dir().join(format!("knotfly-fuzz-checkpoint-{}", std::process::id()))
}

/// A JSON value to put somewhere.
fn json_value() -> impl Strategy<Value = Value> {
    prop_oneof![
        Just(Value::Null),
        any::<bool>().prop_map(Value::from),
        any::<i64>().prop_map(Value::from),
        any::<u64>().prop_map(Value::from),
        prop_oneof![
            Just(0u64),
            Just(1),
            Just(2),
            Just(3),
            Just(64),
            Just(u64::MAX)
        ]
        .prop_map(Value::from),
        prop_oneof![
            Just(-0.0f64),
            Just(1e308),
            Just(-1e-310),
            Just(0.5),
            -10.0f64..10.0
        ]
        .prop_map(Value::from),
        prop_oneof![
            Just("pendulum"),
            Just("tracker"),
            Just(""),
            Just("NaN"),
            Just("default")
        ]
        .prop_map(Value::from),
        Just(serde_json::json!([])),
        Just(serde_json::json!([1, 2, 3])),
        Just(serde_json::json!([64, 0])),
        Just(serde_json::json!({})),
    ]
}

/// A change to a JSON tree at one of its nodes (picked by index among all nodes).
#[derive(Debug, Clone)]
enum JsonEdit {
    Replace(Index, Value),
    Remove(Index),
    AddField(Index, String, Value),
}

fn json_edit() -> impl Strategy<Value = JsonEdit> {
    prop_oneof![
        3 => (any::<Index>(), json_value()).prop_map(|(i, v)| JsonEdit::Replace(i, v)),
        2 => any::<Index>().prop_map(JsonEdit::Remove),
        1 => (any::<Index>(), "[a-z_]{1,12}", json_value())
            .prop_map(|(i, k, v)| JsonEdit::AddField(i, k, v)),
    ]
}

/// Paths to every node of `v` (object keys as strings, array positions as numbers).
fn nodes(v: &Value, path: &mut Vec<Value>, out: &mut Vec<Vec<Value>>) {
    out.push(path.clone());
    match v {
        Value::Object(map) => {
            for (k, child) in map {
                path.push(Value::from(k.as_str()));
                nodes(child, path, out);
                path.pop();
            }
        }
        Value::Array(items) => {
            for (i, child) in items.iter().enumerate() {
                path.push(Value::from(i));
                nodes(child, path, out);
                path.pop();
            }
        }
        _ => {}
    }
}

fn node_mut<'a>(mut v: &'a mut Value, path: &[Value]) -> &'a mut Value {
    for step in path {
        v = match step {
            Value::String(k) => &mut v[k.as_str()],
            _ => &mut v[step.as_u64().unwrap_or(0) as usize],
        };
    }
    v
}

fn apply_json(edit: &JsonEdit, v: &mut Value) {
    let mut all = Vec::new();
    nodes(v, &mut Vec::new(), &mut all);
    match edit {
        JsonEdit::Replace(i, new) => *node_mut(v, &all[i.index(all.len())]) = new.clone(),
        JsonEdit::Remove(i) => {
            let path = &all[i.index(all.len())];
            let Some((last, parent)) = path.split_last() else {
                *v = Value::Null;
                return;
            };
            match (node_mut(v, parent), last) {
                (Value::Object(map), Value::String(k)) => {
                    map.remove(k);
                }
                (Value::Array(items), i) => {
                    items.remove(i.as_u64().unwrap_or(0) as usize);
                }
                _ => {}
            }
        }
        JsonEdit::AddField(i, key, new) => {
            if let Value::Object(map) = node_mut(v, &all[i.index(all.len())]) {
                map.insert(key.clone(), new.clone());
            }
        }
    }
}

/// One piece of damage.
#[derive(Debug, Clone)]
enum Damage {
    TruncateWeights(Index),
    FlipWeights(Vec<(Index, u8)>),
    FlipWeightsHeader(Vec<(Index, u8)>),
    SetHeaderLength(u64),
    EditWeightsHeader(JsonEdit),
    /// Same-size changes to one tensor's header entry (so only the loader's checks can fail).
    RetypeTensor(Index, &'static str),
    TransposeTensor(Index),
    RenameTensor(Index, String),
    NanWeight(Index, u32),
    RandomWeights(Vec<u8>),
    AppendWeights(Vec<u8>),
    TruncateMeta(Index),
    FlipMeta(Vec<(Index, u8)>),
    RandomMeta(Vec<u8>),
    EditMeta(Vec<JsonEdit>),
    DeleteWeights,
    DeleteMeta,
    DeleteDirectory,
    DirectoryForWeights,
    DirectoryForMeta,
}

fn flips() -> impl Strategy<Value = Vec<(Index, u8)>> {
    prop::collection::vec((any::<Index>(), 1u8..=255), 1..8)
}

fn damage() -> impl Strategy<Value = Damage> {
    prop_oneof![
        3 => any::<Index>().prop_map(Damage::TruncateWeights),
        3 => flips().prop_map(Damage::FlipWeights),
        3 => flips().prop_map(Damage::FlipWeightsHeader),
        1 => prop_oneof![any::<u64>(), 0u64..2000].prop_map(Damage::SetHeaderLength),
        4 => json_edit().prop_map(Damage::EditWeightsHeader),
        1 => (any::<Index>(), prop_oneof![Just("I32"), Just("U32"), Just("F16"), Just("BF16"), Just("F64")])
            .prop_map(|(i, t)| Damage::RetypeTensor(i, t)),
        1 => any::<Index>().prop_map(Damage::TransposeTensor),
        1 => (any::<Index>(), prop_oneof![Just("actor.9.weight".to_string()), "[a-z.0-9]{1,16}"])
            .prop_map(|(i, n)| Damage::RenameTensor(i, n)),
        2 => (
            any::<Index>(),
            prop_oneof![Just(0x7fc0_0000u32), Just(0x7f80_0000), Just(0xff80_0000)]
        )
            .prop_map(|(i, bits)| Damage::NanWeight(i, bits)),
        1 => prop::collection::vec(any::<u8>(), 0..64).prop_map(Damage::RandomWeights),
        1 => prop::collection::vec(any::<u8>(), 1..16).prop_map(Damage::AppendWeights),
        2 => any::<Index>().prop_map(Damage::TruncateMeta),
        3 => flips().prop_map(Damage::FlipMeta),
        3 => prop::collection::vec((any::<Index>(), 1u8..=127), 1..4).prop_map(Damage::FlipMeta),
        1 => prop::collection::vec(any::<u8>(), 0..64).prop_map(Damage::RandomMeta),
        8 => prop::collection::vec(json_edit(), 1..4).prop_map(Damage::EditMeta),
        1 => Just(Damage::DeleteWeights),
        1 => Just(Damage::DeleteMeta),
        1 => Just(Damage::DeleteDirectory),
        1 => Just(Damage::DirectoryForWeights),
        1 => Just(Damage::DirectoryForMeta),
    ]
}

fn flip(bytes: &mut [u8], flips: &[(Index, u8)], within: usize) {
    let within = within.min(bytes.len());
    if within == 0 {
        return;
    }
    for (i, x) in flips {
        bytes[i.index(within)] ^= x;
    }
}

/// The safetensors header's length (its first 8 bytes, little-endian), clamped to the file.
fn header_end(bytes: &[u8]) -> usize {
    let Some(len) = bytes.get(..8) else {
        return bytes.len();
    };
    let len = u64::from_le_bytes(len.try_into().unwrap_or([0; 8]));
    usize::try_from(len.saturating_add(8))
        .unwrap_or(usize::MAX)
        .min(bytes.len())
}

/// The checkpoint's files after the damage: `None` = deleted, `Some(Err(()))` = a directory.
struct Files {
    dir: bool,
    meta: Option<Result<Vec<u8>, ()>>,
    weights: Option<Result<Vec<u8>, ()>>,
}

fn bytes(f: &mut Option<Result<Vec<u8>, ()>>) -> Option<&mut Vec<u8>> {
    f.as_mut().and_then(|r| r.as_mut().ok())
}

fn apply(damage: &Damage, files: &mut Files) {
    match damage {
        Damage::TruncateWeights(i) => {
            if let Some(w) = bytes(&mut files.weights) {
                let n = i.index(w.len().max(1));
                w.truncate(n);
            }
        }
        Damage::FlipWeights(f) => {
            if let Some(w) = bytes(&mut files.weights) {
                let n = w.len();
                flip(w, f, n);
            }
        }
        Damage::FlipWeightsHeader(f) => {
            if let Some(w) = bytes(&mut files.weights) {
                let end = header_end(w);
                flip(w, f, end);
            }
        }
        Damage::SetHeaderLength(len) => {
            if let Some(w) = bytes(&mut files.weights)
                && w.len() >= 8
            {
                w[..8].copy_from_slice(&len.to_le_bytes());
            }
        }
        Damage::EditWeightsHeader(edit) => {
            if let Some(w) = bytes(&mut files.weights) {
                let end = header_end(w);
                if end < 8 {
                    return;
                }
                let Ok(mut header) = serde_json::from_slice::<Value>(&w[8..end]) else {
                    return;
                };
                apply_json(edit, &mut header);
                let text = serde_json::to_vec(&header).unwrap_or_default();
                let mut out = (text.len() as u64).to_le_bytes().to_vec();
                out.extend_from_slice(&text);
                out.extend_from_slice(&w[end..]);
                *w = out;
            }
        }
        Damage::RetypeTensor(i, dtype) => {
            edit_tensor_entry(files, i, |_, entry| {
                if let Some(entry) = entry.as_object_mut() {
                    entry.insert("dtype".into(), Value::from(*dtype));
                }
            });
        }
        Damage::TransposeTensor(i) => edit_tensor_entry(files, i, |_, entry| {
            if let Some(shape) = entry.get_mut("shape").and_then(Value::as_array_mut) {
                shape.reverse();
            }
        }),
        Damage::RenameTensor(i, name) => edit_tensor_entry(files, i, |header, _| {
            let Some(map) = header.as_object_mut() else {
                return;
            };
            let keys: Vec<String> = map
                .keys()
                .filter(|k| *k != "__metadata__")
                .cloned()
                .collect();
            if let Some(old) = keys.get(i.index(keys.len().max(1)))
                && let Some(v) = map.remove(old)
            {
                map.insert(name.clone(), v);
            }
        }),
        Damage::NanWeight(i, bits) => {
            if let Some(w) = bytes(&mut files.weights) {
                let end = header_end(w);
                let floats = (w.len() - end) / 4;
                if floats > 0 {
                    let at = end + 4 * i.index(floats);
                    w[at..at + 4].copy_from_slice(&bits.to_le_bytes());
                }
            }
        }
        Damage::RandomWeights(r) => files.weights = Some(Ok(r.clone())),
        Damage::AppendWeights(r) => {
            if let Some(w) = bytes(&mut files.weights) {
                w.extend_from_slice(r);
            }
        }
        Damage::TruncateMeta(i) => {
            if let Some(m) = bytes(&mut files.meta) {
                let n = i.index(m.len().max(1));
                m.truncate(n);
            }
        }
        Damage::FlipMeta(f) => {
            if let Some(m) = bytes(&mut files.meta) {
                let n = m.len();
                flip(m, f, n);
            }
        }
        Damage::RandomMeta(r) => files.meta = Some(Ok(r.clone())),
        Damage::EditMeta(edits) => {
            if let Some(m) = bytes(&mut files.meta)
                && let Ok(mut v) = serde_json::from_slice::<Value>(m)
            {
                for edit in edits {
                    apply_json(edit, &mut v);
                }
                *m = serde_json::to_vec_pretty(&v).unwrap_or_default();
            }
        }
        Damage::DeleteWeights => files.weights = None,
        Damage::DeleteMeta => files.meta = None,
        Damage::DeleteDirectory => files.dir = false,
        Damage::DirectoryForWeights => files.weights = Some(Err(())),
        Damage::DirectoryForMeta => files.meta = Some(Err(())),
    }
}

/// Rewrites the safetensors header with `edit(header, entry)` applied, where `entry` is a copy
/// of the header entry of tensor `i` that is written back (unless `edit` removed it).
fn edit_tensor_entry(files: &mut Files, i: &Index, edit: impl FnOnce(&mut Value, &mut Value)) {
    let Some(w) = bytes(&mut files.weights) else {
        return;
    };
    let end = header_end(w);
    if end < 8 {
        return;
    }
    let Ok(mut header) = serde_json::from_slice::<Value>(&w[8..end]) else {
        return;
    };
    let keys: Vec<String> = header
        .as_object()
        .map(|m| m.keys().filter(|k| *k != "__metadata__").cloned().collect())
        .unwrap_or_default();
    let Some(key) = keys.get(i.index(keys.len().max(1))).cloned() else {
        return;
    };
    let mut entry = header[key.as_str()].clone();
    edit(&mut header, &mut entry);
    if let Some(slot) = header.get_mut(key.as_str()) {
        *slot = entry;
    }
    let text = serde_json::to_vec(&header).unwrap_or_default();
    let mut out = (text.len() as u64).to_le_bytes().to_vec();
    out.extend_from_slice(&text);
    out.extend_from_slice(&w[end..]);
    *w = out;
}

fn write(dir: &Path, files: &Files) {
    let _ = std::fs::remove_dir_all(dir);
    if !files.dir {
        return;
    }
    std::fs::create_dir_all(dir).unwrap();
    for (name, file) in [(META_FILE, &files.meta), (WEIGHTS_FILE, &files.weights)] {
        match file {
            None => {}
            Some(Ok(bytes)) => std::fs::write(dir.join(name), bytes).unwrap(),
            Some(Err(())) => std::fs::create_dir(dir.join(name)).unwrap(),
        }
    }
}

fn check(dir: &Path) -> Result<(), TestCaseError> {
    let loaded = catch_unwind(AssertUnwindSafe(|| Checkpoint::load(dir)));
    let Ok(loaded) = loaded else {
        return Err(TestCaseError::fail("Checkpoint::load panicked"));
    };
    let policy = catch_unwind(AssertUnwindSafe(|| FastPolicy::load(dir, "pendulum")));
    let Ok(mut policy) = policy else {
        return Err(TestCaseError::fail("FastPolicy::load panicked"));
    };
    if let Some(e) = loaded.as_ref().err().or(policy.as_ref().err()) {
        let message = e.to_string();
        prop_assert!(
            message.contains(META_FILE) || message.contains(WEIGHTS_FILE),
            "error names no file: {message}"
        );
        if loaded.is_ok() {
            prop_assert!(matches!(e, CheckpointError::WrongTask { .. }), "{message}");
        }
        return Ok(());
    }
    let Ok(policy) = policy.as_mut() else {
        return Ok(());
    };
    let d = policy.observation_dim();
    for obs in [vec![0.0f32; d], vec![1e30; d], vec![-3.5; d]] {
        let acted = catch_unwind(AssertUnwindSafe(|| policy.act(&obs)));
        let Ok(Ok(action)) = acted else {
            return Err(TestCaseError::fail(format!("act failed: {acted:?}")));
        };
        let (lo, hi) = match &policy.meta().env.action_space {
            knotfly_envs::ActionSpace::Box { low, high } => (low.clone(), high.clone()),
            knotfly_envs::ActionSpace::Discrete { n } => (vec![0.0], vec![*n as f32 - 1.0]),
        };
        prop_assert_eq!(action.len(), lo.len());
        for ((a, l), h) in action.iter().zip(&lo).zip(&hi) {
            prop_assert!(
                a.is_finite() && l <= a && a <= h,
                "action {a} outside [{l}, {h}]"
            );
        }
    }
    Ok(())
}

proptest! {
    #[test]
    fn damaged_checkpoints_load_or_fail_but_never_panic(
        damages in prop::collection::vec(damage(), 1..=3),
    ) {
        let (meta, weights) = original();
        let mut files = Files {
            dir: true,
            meta: Some(Ok(meta.clone().into_bytes())),
            weights: Some(Ok(weights.clone())),
        };
        for d in &damages {
            apply(d, &mut files);
        }
        let dir = scratch_root().join("case");
        write(&dir, &files);
        check(&dir)?;
    }
}

#[test]
fn the_undamaged_original_loads() {
    let (meta, weights) = original();
    let dir = scratch_root().join("undamaged");
    let files = Files {
        dir: true,
        meta: Some(Ok(meta.clone().into_bytes())),
        weights: Some(Ok(weights.clone())),
    };
    write(&dir, &files);
    assert!(Checkpoint::load(&dir).is_ok());
    check(&dir).unwrap();
    let _ = std::fs::remove_dir_all(&dir);
}
