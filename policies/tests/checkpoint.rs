//! The checkpoint format of docs/checkpoint-format.md: a bit-exact round trip (weights, normalisation statistics,
//! metadata), atomic replacement, the documented safetensors names, and a typed error naming the
//! file for every kind of damage.

use knotfly_envs::EnvSpec;
use knotfly_policies::checkpoint::{
    FORMAT_VERSION, META_FILE, NamedTensor, WEIGHTS_FILE, expected_tensors, serialize_tensors,
};
use knotfly_policies::{
    Checkpoint, CheckpointError, CheckpointMeta, NetworkConfig, PolicyRole, ResidualBase,
    RunningMeanStd,
};
use safetensors::{Dtype, SafeTensors};
use std::path::{Path, PathBuf};

/// A fresh, empty directory for one test (removed when dropped).
struct TempDir(PathBuf);

impl TempDir {
    fn new(test: &str) -> Self {
        let path = std::env::temp_dir().join(format!(
            "knotfly-checkpoint-test-{}-{test}",
            std::process::id()
        ));
        let _ = std::fs::remove_dir_all(&path);
        std::fs::create_dir_all(&path).expect("create the test directory");
        Self(path)
    }

    fn path(&self) -> &Path {
        &self.0
    }
}

impl Drop for TempDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

/// A small deterministic stream of awkward f32s: ordinary values of both signs, −0, subnormals,
/// values near f32::MAX and f32::MIN_POSITIVE.
fn awkward_f32(k: u64) -> f32 {
    let h = knotfly_envs::seeding::mix(k);
    match h % 16 {
        0 => -0.0,
        1 => f32::from_bits(1 + (h >> 40) as u32 % 1000), // subnormal
        2 => f32::MIN_POSITIVE * if h & 1 == 0 { 1.0 } else { -1.0 },
        3 => 3.0e38 * if h & 2 == 0 { 1.0 } else { -1.0 },
        _ => ((h >> 11) as f64 / (1u64 << 53) as f64 * 4.0 - 2.0) as f32,
    }
}

/// A full-precision f64 that decimal printing has to get exactly right.
fn awkward_f64(k: u64) -> f64 {
    let h = knotfly_envs::seeding::mix(k ^ 0xABCD);
    ((h >> 11) as f64 / (1u64 << 53) as f64 - 0.5) * 10f64.powi((h % 7) as i32 - 3)
}

fn network_config() -> NetworkConfig {
    NetworkConfig::cleanrl(3, 1)
}

/// A network's parameters, every one set from the awkward stream (log σ = −ln 2).
fn awkward_tensors(cfg: &NetworkConfig, salt: u64) -> Vec<NamedTensor> {
    let mut k = salt * 1_000_003;
    expected_tensors(cfg)
        .into_iter()
        .map(|(name, shape)| {
            let values = if name == "log_std" {
                vec![-std::f32::consts::LN_2]
            } else {
                (0..shape.iter().product::<usize>())
                    .map(|_| {
                        k += 1;
                        awkward_f32(k)
                    })
                    .collect()
            };
            NamedTensor {
                name,
                shape,
                values,
            }
        })
        .collect()
}

fn meta(task: &str) -> CheckpointMeta {
    let cfg = network_config();
    let mut stats = RunningMeanStd::new(3, 10.0);
    stats.mean = (0..3).map(awkward_f64).collect();
    stats.var = (3..6).map(|k| awkward_f64(k).abs() + 1e-3).collect();
    stats.count = 123_456.789_012_345_67;
    stats.epsilon = 1e-8;
    CheckpointMeta {
        format_version: FORMAT_VERSION,
        task: task.into(),
        preset: Some("default".into()),
        env: EnvSpec::continuous(3, vec![-2.0], vec![2.0]),
        network: cfg,
        observation_normalization: stats,
        training: serde_json::json!({"gamma": 0.95, "learning_rate": 1e-3, "hidden": [64, 64]}),
        steps: 204_800,
        seed: 17,
        crate_version: "0.1.0".into(),
        git_commit: Some("0123456789abcdef".into()),
        residual: None,
        repair: false,
        decision: None,
        observation_history: 1,
        checksums: None,
    }
}

fn checkpoint(salt: u64) -> Checkpoint {
    let meta = meta("pendulum");
    let tensors = awkward_tensors(&meta.network, salt);
    Checkpoint { meta, tensors }
}

fn bits(tensors: &[NamedTensor]) -> Vec<(String, Vec<usize>, Vec<u32>)> {
    tensors
        .iter()
        .map(|t| {
            (
                t.name.clone(),
                t.shape.clone(),
                t.values.iter().map(|x| x.to_bits()).collect(),
            )
        })
        .collect()
}

fn stats_bits(s: &RunningMeanStd) -> Vec<u64> {
    s.mean
        .iter()
        .chain(&s.var)
        .chain([&s.count, &s.clip, &s.epsilon])
        .map(|x| x.to_bits())
        .collect()
}

/// Saves a good checkpoint into `<tmp>/ckpt` and returns that directory.
fn saved(tmp: &TempDir) -> PathBuf {
    let dir = tmp.path().join("ckpt");
    checkpoint(1).save(&dir).expect("save");
    dir
}

fn load_err(dir: &Path) -> CheckpointError {
    match Checkpoint::load(dir) {
        Ok(_) => panic!("{} loaded, expected an error", dir.display()),
        Err(e) => e,
    }
}

/// The error message names `file`.
fn names_file(e: &CheckpointError, file: &Path) {
    let message = e.to_string();
    assert!(
        message.contains(&file.display().to_string()),
        "`{message}` does not name {}",
        file.display()
    );
}

fn edit_json(dir: &Path, edit: impl FnOnce(&mut serde_json::Map<String, serde_json::Value>)) {
    let path = dir.join(META_FILE);
    let mut v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap();
    edit(v.as_object_mut().unwrap());
    std::fs::write(&path, serde_json::to_string_pretty(&v).unwrap()).unwrap();
}

fn write_tensors(dir: &Path, tensors: &[NamedTensor]) {
    std::fs::write(dir.join(WEIGHTS_FILE), serialize_tensors(tensors).unwrap()).unwrap();
}

fn good_tensors() -> Vec<NamedTensor> {
    checkpoint(1).tensors
}

#[test]
fn round_trip_is_bit_exact() {
    let tmp = TempDir::new("round-trip");
    let original = checkpoint(1);
    let dir = tmp.path().join("nested/ckpt");
    original.save(&dir).unwrap();
    let loaded = Checkpoint::load(&dir).unwrap();
    assert_eq!(bits(&loaded.tensors), bits(&original.tensors));
    assert_eq!(
        stats_bits(&loaded.meta.observation_normalization),
        stats_bits(&original.meta.observation_normalization)
    );
    assert_eq!(loaded.meta, original.meta);
    // The awkward values really are in there (−0, subnormals, huge), so bit-equality means
    // something.
    let all: Vec<f32> = original
        .tensors
        .iter()
        .flat_map(|t| t.values.iter().copied())
        .collect();
    assert!(all.iter().any(|x| x.to_bits() == (-0.0f32).to_bits()));
    assert!(all.iter().any(|x| x.is_subnormal()));
    assert!(all.iter().any(|x| x.abs() > 1e38));
    // And a second save of what was loaded gives byte-identical files.
    let again = tmp.path().join("again");
    loaded.save(&again).unwrap();
    for file in [WEIGHTS_FILE, META_FILE] {
        assert_eq!(
            std::fs::read(dir.join(file)).unwrap(),
            std::fs::read(again.join(file)).unwrap(),
            "{file}"
        );
    }
}

#[test]
fn normalisation_statistics_round_trip_bit_exactly_for_many_values() {
    // serde_json's float parsing must give back exactly the printed f64, for every value.
    let tmp = TempDir::new("stats");
    let dir = tmp.path().join("ckpt");
    for round in 0..20u64 {
        let mut c = checkpoint(1);
        let s = &mut c.meta.observation_normalization;
        s.mean = (0..3).map(|j| awkward_f64(round * 10 + j)).collect();
        s.var = (3..6).map(|j| awkward_f64(round * 10 + j).abs()).collect();
        s.count = awkward_f64(round * 10 + 7).abs() * 1e9 + 1.0;
        c.save(&dir).unwrap();
        let loaded = Checkpoint::load(&dir).unwrap();
        assert_eq!(
            stats_bits(&loaded.meta.observation_normalization),
            stats_bits(&c.meta.observation_normalization),
            "round {round}"
        );
    }
}

#[test]
fn save_replaces_an_existing_checkpoint_and_leaves_no_temporaries() {
    let tmp = TempDir::new("replace");
    let dir = tmp.path().join("ckpt");
    checkpoint(1).save(&dir).unwrap();
    let mut second = checkpoint(2);
    second.meta.steps = 999;
    // A stray file in the old checkpoint must not survive the replacement.
    std::fs::write(dir.join("stray.txt"), b"old").unwrap();
    second.save(&dir).unwrap();
    let loaded = Checkpoint::load(&dir).unwrap();
    assert_eq!(loaded.meta.steps, 999);
    assert_eq!(bits(&loaded.tensors), bits(&second.tensors));
    assert_ne!(bits(&loaded.tensors), bits(&checkpoint(1).tensors));
    let mut entries: Vec<String> = std::fs::read_dir(tmp.path())
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    entries.sort();
    assert_eq!(entries, vec!["ckpt".to_string()], "temporaries left behind");
    let mut files: Vec<String> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    files.sort();
    assert_eq!(files, vec![META_FILE.to_string(), WEIGHTS_FILE.to_string()]);
}

#[test]
fn safetensors_file_has_the_documented_names_and_shapes() {
    let tmp = TempDir::new("names");
    let dir = saved(&tmp);
    let bytes = std::fs::read(dir.join(WEIGHTS_FILE)).unwrap();
    let file = SafeTensors::deserialize(&bytes).expect("readable by the safetensors crate");
    let documented: Vec<(&str, Vec<usize>)> = vec![
        ("actor.0.weight", vec![3, 64]),
        ("actor.0.bias", vec![64]),
        ("actor.1.weight", vec![64, 64]),
        ("actor.1.bias", vec![64]),
        ("actor.2.weight", vec![64, 1]),
        ("actor.2.bias", vec![1]),
        ("critic.0.weight", vec![3, 64]),
        ("critic.0.bias", vec![64]),
        ("critic.1.weight", vec![64, 64]),
        ("critic.1.bias", vec![64]),
        ("critic.2.weight", vec![64, 1]),
        ("critic.2.bias", vec![1]),
        ("log_std", vec![1]),
    ];
    let mut names: Vec<&str> = file.names();
    names.sort();
    let mut expected_names: Vec<&str> = documented.iter().map(|(n, _)| *n).collect();
    expected_names.sort();
    assert_eq!(names, expected_names);
    let tensors = checkpoint(1).tensors;
    for ((name, shape), t) in documented.iter().zip(&tensors) {
        let view = file.tensor(name).unwrap();
        assert_eq!(view.dtype(), Dtype::F32, "{name}");
        assert_eq!(view.shape(), shape.as_slice(), "{name}");
        // Little-endian f32, row-major [d_in, d_out] (y = x·W + b).
        let values: Vec<u32> = view
            .data()
            .chunks_exact(4)
            .map(|b| u32::from_le_bytes([b[0], b[1], b[2], b[3]]))
            .collect();
        assert_eq!(t.name, *name);
        let want: Vec<u32> = t.values.iter().map(|x| x.to_bits()).collect();
        assert_eq!(values, want, "{name}");
    }
}

#[test]
fn missing_directory() {
    let tmp = TempDir::new("missing-dir");
    let dir = tmp.path().join("does-not-exist");
    let e = load_err(&dir);
    assert!(matches!(&e, CheckpointError::Io { path, .. } if path == &dir.join(META_FILE)));
    names_file(&e, &dir.join(META_FILE));
}

#[test]
fn missing_policy_json() {
    let tmp = TempDir::new("missing-json");
    let dir = saved(&tmp);
    std::fs::remove_file(dir.join(META_FILE)).unwrap();
    let e = load_err(&dir);
    assert!(matches!(&e, CheckpointError::Io { source, .. }
        if source.kind() == std::io::ErrorKind::NotFound));
    names_file(&e, &dir.join(META_FILE));
}

#[test]
fn missing_policy_safetensors() {
    let tmp = TempDir::new("missing-weights");
    let dir = saved(&tmp);
    std::fs::remove_file(dir.join(WEIGHTS_FILE)).unwrap();
    let e = load_err(&dir);
    assert!(matches!(&e, CheckpointError::Io { path, source }
        if path == &dir.join(WEIGHTS_FILE) && source.kind() == std::io::ErrorKind::NotFound));
    names_file(&e, &dir.join(WEIGHTS_FILE));
}

#[test]
fn truncated_safetensors() {
    let tmp = TempDir::new("truncated");
    let dir = saved(&tmp);
    let path = dir.join(WEIGHTS_FILE);
    let bytes = std::fs::read(&path).unwrap();
    for keep in [0, 5, 100, bytes.len() / 2, bytes.len() - 1] {
        std::fs::write(&path, &bytes[..keep]).unwrap();
        let e = load_err(&dir);
        assert!(
            matches!(&e, CheckpointError::Safetensors { .. }),
            "{keep} bytes: {e}"
        );
        names_file(&e, &path);
    }
}

#[test]
fn tensor_with_the_wrong_shape() {
    let tmp = TempDir::new("shape");
    let dir = saved(&tmp);
    let mut tensors = good_tensors();
    // Same number of elements, transposed: PyTorch's [out, in] layout by mistake.
    tensors[0].shape = vec![64, 3];
    write_tensors(&dir, &tensors);
    let e = load_err(&dir);
    assert!(
        matches!(&e, CheckpointError::Shape { name, expected, found, .. }
            if name == "actor.0.weight" && expected == &[3, 64] && found == &[64, 3]),
        "{e}"
    );
    names_file(&e, &dir.join(WEIGHTS_FILE));
    assert!(e.to_string().contains("actor.0.weight"));
}

#[test]
fn missing_tensor() {
    let tmp = TempDir::new("missing-tensor");
    let dir = saved(&tmp);
    let tensors: Vec<NamedTensor> = good_tensors()
        .into_iter()
        .filter(|t| t.name != "critic.1.bias")
        .collect();
    write_tensors(&dir, &tensors);
    let e = load_err(&dir);
    assert!(
        matches!(&e, CheckpointError::MissingTensor { name, .. } if name == "critic.1.bias"),
        "{e}"
    );
    names_file(&e, &dir.join(WEIGHTS_FILE));
}

#[test]
fn extra_tensor() {
    let tmp = TempDir::new("extra-tensor");
    let dir = saved(&tmp);
    let mut tensors = good_tensors();
    tensors.push(NamedTensor {
        name: "actor.3.weight".into(),
        shape: vec![1, 1],
        values: vec![0.5],
    });
    write_tensors(&dir, &tensors);
    let e = load_err(&dir);
    assert!(
        matches!(&e, CheckpointError::UnexpectedTensor { name, .. } if name == "actor.3.weight"),
        "{e}"
    );
    names_file(&e, &dir.join(WEIGHTS_FILE));
}

#[test]
fn non_finite_weights() {
    let tmp = TempDir::new("nan");
    let dir = saved(&tmp);
    for bad in [f32::NAN, f32::INFINITY, f32::NEG_INFINITY] {
        let mut tensors = good_tensors();
        let t = tensors
            .iter_mut()
            .find(|t| t.name == "critic.0.weight")
            .unwrap();
        t.values[77] = bad;
        write_tensors(&dir, &tensors);
        let e = load_err(&dir);
        assert!(
            matches!(&e, CheckpointError::NonFinite { name, index: 77, .. }
                if name == "critic.0.weight"),
            "{e}"
        );
        names_file(&e, &dir.join(WEIGHTS_FILE));
    }
}

#[test]
fn tensor_with_the_wrong_dtype() {
    let tmp = TempDir::new("dtype");
    let dir = saved(&tmp);
    let tensors = good_tensors();
    let data: Vec<Vec<u8>> = tensors
        .iter()
        .map(|t| {
            if t.name == "log_std" {
                t.values
                    .iter()
                    .flat_map(|&x| f64::from(x).to_le_bytes())
                    .collect()
            } else {
                t.values.iter().flat_map(|x| x.to_le_bytes()).collect()
            }
        })
        .collect();
    let views: Vec<(&str, safetensors::tensor::TensorView)> = tensors
        .iter()
        .zip(&data)
        .map(|(t, d)| {
            let dtype = if t.name == "log_std" {
                Dtype::F64
            } else {
                Dtype::F32
            };
            let view = safetensors::tensor::TensorView::new(dtype, t.shape.clone(), d).unwrap();
            (t.name.as_str(), view)
        })
        .collect();
    std::fs::write(
        dir.join(WEIGHTS_FILE),
        safetensors::serialize(views, None).unwrap(),
    )
    .unwrap();
    let e = load_err(&dir);
    assert!(
        matches!(&e, CheckpointError::Dtype { name, .. } if name == "log_std"),
        "{e}"
    );
    names_file(&e, &dir.join(WEIGHTS_FILE));
}

#[test]
fn wrong_format_version() {
    let tmp = TempDir::new("version");
    let dir = saved(&tmp);
    edit_json(&dir, |m| {
        m.insert("format_version".into(), (FORMAT_VERSION + 1).into());
        // Even with fields a future version might add: the version error comes first.
        m.insert("future_field".into(), true.into());
    });
    let e = load_err(&dir);
    assert!(
        matches!(&e, CheckpointError::Version { found, expected, .. }
            if *found == FORMAT_VERSION + 1 && *expected == FORMAT_VERSION),
        "{e}"
    );
    names_file(&e, &dir.join(META_FILE));
}

#[test]
fn wrong_task() {
    let tmp = TempDir::new("task");
    // Weights that act (the awkward ones of `checkpoint` overflow the probe).
    let mut c = checkpoint(1);
    for t in &mut c.tensors {
        t.values.iter_mut().for_each(|v| *v = 0.01);
    }
    let dir = tmp.path().join("ckpt");
    c.save(&dir).unwrap();
    assert!(Checkpoint::load_for_task(&dir, "pendulum").is_ok());
    let e = Checkpoint::load_for_task(&dir, "replanner").unwrap_err();
    assert!(
        matches!(&e, CheckpointError::WrongTask { expected, found, .. }
            if expected == "replanner" && found == "pendulum"),
        "{e}"
    );
    names_file(&e, &dir.join(META_FILE));
}

/// A role is written as format 1's `residual` and `repair` fields and read back as it was; a
/// file claiming both is refused, naming the field.
#[test]
fn the_policy_role_round_trips_through_its_two_fields() {
    let tmp = TempDir::new("role");
    let base = ResidualBase {
        controller: "mpc".into(),
        bound: 0.1,
    };
    let roles = [
        ("tracker", PolicyRole::Direct),
        ("tracker", PolicyRole::Residual(base)),
        ("replanner", PolicyRole::Repair),
    ];
    for (k, (task, role)) in roles.into_iter().enumerate() {
        let meta = meta(task).with_role(role.clone());
        let tensors = awkward_tensors(&meta.network, 1);
        let dir = tmp.path().join(format!("role-{k}"));
        Checkpoint { meta, tensors }.save(&dir).unwrap();
        let text = std::fs::read_to_string(dir.join(META_FILE)).unwrap();
        assert_eq!(
            text.contains("\"residual\""),
            matches!(role, PolicyRole::Residual(_))
        );
        assert_eq!(text.contains("\"repair\""), role == PolicyRole::Repair);
        assert_eq!(Checkpoint::load(&dir).unwrap().meta.role(), role);
    }
    let dir = tmp.path().join("role-2");
    edit_json(&dir, |m| {
        m.insert(
            "residual".into(),
            serde_json::json!({"controller": "mpc", "bound": 0.1}),
        );
    });
    let e = load_err(&dir);
    assert!(e.to_string().contains("repair"), "{e}");
    names_file(&e, &dir.join(META_FILE));
}

#[test]
fn json_with_a_missing_field() {
    let tmp = TempDir::new("missing-field");
    let dir = saved(&tmp);
    edit_json(&dir, |m| {
        m.remove("seed");
    });
    let e = load_err(&dir);
    assert!(matches!(&e, CheckpointError::Json { .. }), "{e}");
    assert!(e.to_string().contains("seed"), "{e}");
    names_file(&e, &dir.join(META_FILE));
}

#[test]
fn json_with_an_extra_field() {
    let tmp = TempDir::new("extra-field");
    let dir = saved(&tmp);
    edit_json(&dir, |m| {
        m.insert("learning_rat".into(), 0.1.into());
    });
    let e = load_err(&dir);
    assert!(matches!(&e, CheckpointError::Json { .. }), "{e}");
    assert!(e.to_string().contains("learning_rat"), "{e}");
    names_file(&e, &dir.join(META_FILE));
}

#[test]
fn malformed_json() {
    let tmp = TempDir::new("malformed");
    let dir = saved(&tmp);
    let path = dir.join(META_FILE);
    let text = std::fs::read_to_string(&path).unwrap();
    for broken in [
        String::new(),
        "{".to_string(),
        text[..text.len() / 2].to_string(),
        "[1, 2, 3]".to_string(),
    ] {
        std::fs::write(&path, &broken).unwrap();
        let e = load_err(&dir);
        assert!(
            matches!(&e, CheckpointError::Json { .. }),
            "{broken:?}: {e}"
        );
        names_file(&e, &path);
    }
}

#[test]
fn observation_normalisation_length_mismatch() {
    let tmp = TempDir::new("norm-length");
    let dir = saved(&tmp);
    edit_json(&dir, |m| {
        let norm = m["observation_normalization"].as_object_mut().unwrap();
        norm.insert("mean".into(), serde_json::json!([0.0, 1.0]));
        norm.insert("var".into(), serde_json::json!([1.0, 1.0]));
    });
    let e = load_err(&dir);
    assert!(
        matches!(&e, CheckpointError::Invalid { field, .. } if field == "observation_normalization"),
        "{e}"
    );
    names_file(&e, &dir.join(META_FILE));
}

#[test]
fn non_finite_or_negative_normalisation_statistics() {
    let tmp = TempDir::new("norm-values");
    let dir = saved(&tmp);
    edit_json(&dir, |m| {
        let norm = m["observation_normalization"].as_object_mut().unwrap();
        norm.insert("var".into(), serde_json::json!([1.0, -1.0, 1.0]));
    });
    let e = load_err(&dir);
    assert!(
        matches!(&e, CheckpointError::Invalid { field, .. } if field == "observation_normalization"),
        "{e}"
    );
    names_file(&e, &dir.join(META_FILE));
}

#[test]
fn env_and_network_dimensions_must_agree() {
    let tmp = TempDir::new("dims");
    let dir = saved(&tmp);
    edit_json(&dir, |m| {
        m["env"]["observation_dim"] = 4.into();
    });
    let e = load_err(&dir);
    assert!(
        matches!(&e, CheckpointError::Invalid { field, .. } if field == "env.observation_dim"),
        "{e}"
    );
    names_file(&e, &dir.join(META_FILE));
}

/// Any single changed byte of a shipped policy's `policy.safetensors` or `policy.json` is
/// refused at load: 1,000 positions, half in each file, each byte XORed with a value of 1–255.
#[test]
fn every_flipped_byte_of_a_shipped_policy_is_refused() {
    let tmp = TempDir::new("flipped");
    let shipped = Path::new(env!("CARGO_MANIFEST_DIR")).join("pretrained/replanner-default");
    let files = ["policy.json", "policy.safetensors"];
    let originals: Vec<Vec<u8>> = files
        .iter()
        .map(|f| std::fs::read(shipped.join(f)).unwrap())
        .collect();
    let dir = tmp.path().join("flipped");
    std::fs::create_dir_all(&dir).unwrap();
    let mut h = 7u64;
    for trial in 0..1000 {
        h = knotfly_envs::seeding::mix(h);
        let file = trial % 2;
        let position = (h as usize >> 8) % originals[file].len();
        let flip = (h as u8).max(1);
        for (f, bytes) in files.iter().zip(&originals) {
            std::fs::write(dir.join(f), bytes).unwrap();
        }
        let mut damaged = originals[file].clone();
        damaged[position] ^= flip;
        std::fs::write(dir.join(files[file]), &damaged).unwrap();
        assert!(
            Checkpoint::load(&dir).is_err(),
            "{} byte {position} ^ {flip:#x} loaded",
            files[file]
        );
    }
    // The undamaged files load.
    for (f, bytes) in files.iter().zip(&originals) {
        std::fs::write(dir.join(f), bytes).unwrap();
    }
    assert!(Checkpoint::load(&dir).is_ok());
}

/// Weights that are each finite but overflow together (±3e38) are refused at load, naming the
/// actor, instead of failing at serving.
#[test]
fn weights_that_overflow_on_the_probe_are_refused_at_load() {
    let tmp = TempDir::new("overflow");
    let mut c = checkpoint(3);
    for t in c
        .tensors
        .iter_mut()
        .filter(|t| t.name.starts_with("actor."))
    {
        for (k, v) in t.values.iter_mut().enumerate() {
            *v = if k % 2 == 0 { 3e38 } else { -3e38 };
        }
    }
    let dir = tmp.path().join("c");
    c.save(&dir).unwrap();
    // The file is sound; the policy cannot act.
    assert!(Checkpoint::load(&dir).is_ok());
    let e = Checkpoint::load_for_task(&dir, &c.meta.task).unwrap_err();
    let text = e.to_string();
    assert!(
        text.contains("policy.safetensors: field `actor`") && text.contains("the weights overflow"),
        "{text}"
    );
}
