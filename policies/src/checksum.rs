//! Checksums that let a checkpoint detect its own damage (docs/training.md, "Checkpoints"):
//! `policy.json` records one of `policy.safetensors` and one of its own text. Both are FNV-1a
//! (64 bits), which changes whenever any single byte changes: each step XORs one byte into the
//! state and multiplies it by an odd number, both one-to-one on 64-bit words. They are written
//! `fnv1a64:` and 16 hexadecimal digits.
//!
//! The checksum of `policy.json` covers the file's own bytes with its 16 digits read as zeros,
//! so that it can sit inside the file it checks.

use serde::{Deserialize, Serialize};

/// What a checksum string starts with.
pub const PREFIX: &str = "fnv1a64:";
/// Its digits before the checksum is known.
const UNSEALED: &str = "fnv1a64:0000000000000000";

/// The checksums `policy.json` records.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Checksums {
    /// Of `policy.safetensors`.
    pub weights: String,
    /// Of `policy.json` itself, its own 16 digits read as zeros.
    pub meta: String,
}

impl Checksums {
    /// The checksums of a checkpoint whose weights are `weights`, before `policy.json` is
    /// written ([`seal`] fills in `meta`).
    pub fn unsealed(weights: &[u8]) -> Self {
        Self {
            weights: text(fnv1a64(weights)),
            meta: UNSEALED.to_string(),
        }
    }
}

/// FNV-1a, 64 bits.
pub fn fnv1a64(bytes: &[u8]) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for &b in bytes {
        h ^= u64::from(b);
        h = h.wrapping_mul(0x0000_0100_0000_01b3);
    }
    h
}

fn text(h: u64) -> String {
    format!("{PREFIX}{h:016x}")
}

/// `json` (a `policy.json` written with [`Checksums::unsealed`]) with its own checksum filled in.
pub fn seal(json: &str) -> String {
    let quoted = format!("\"{UNSEALED}\"");
    match json.rfind(&quoted) {
        Some(at) => {
            let digits = at + 1 + PREFIX.len();
            let sum = format!("{:016x}", fnv1a64(json.as_bytes()));
            format!("{}{sum}{}", &json[..digits], &json[digits + 16..])
        }
        None => json.to_string(),
    }
}

/// Why a checksum does not match.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Mismatch {
    /// The file's own checksum (`checksums.meta`) does not match its text.
    Meta { recorded: String, computed: String },
    /// `checksums.weights` does not match `policy.safetensors`.
    Weights { recorded: String, computed: String },
}

/// Verifies `checksums`, read from the `policy.json` text `json`, against that text and the
/// `weights` bytes.
pub fn verify(checksums: &Checksums, json: &str, weights: &[u8]) -> Result<(), Mismatch> {
    let recorded = &checksums.meta;
    let computed = match (
        recorded.strip_prefix(PREFIX),
        json.rfind(&format!("\"{recorded}\"")),
    ) {
        (Some(digits), Some(at)) if digits.len() == 16 => {
            let start = at + 1 + PREFIX.len();
            let mut bytes = json.as_bytes().to_vec();
            bytes[start..start + 16].copy_from_slice(b"0000000000000000");
            text(fnv1a64(&bytes))
        }
        _ => "none".to_string(),
    };
    if &computed != recorded {
        return Err(Mismatch::Meta {
            recorded: recorded.clone(),
            computed,
        });
    }
    let computed = text(fnv1a64(weights));
    if computed != checksums.weights {
        return Err(Mismatch::Weights {
            recorded: checksums.weights.clone(),
            computed,
        });
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_sealed_file_verifies_and_every_changed_byte_is_caught() {
        let weights = b"some weights".to_vec();
        let sums = Checksums::unsealed(&weights);
        let json = format!(
            "{{\n  \"a\": 1,\n  \"checksums\": {{\"weights\": \"{}\", \"meta\": \"{}\"}}\n}}",
            sums.weights, sums.meta
        );
        let sealed = seal(&json);
        let read = |text: &str| -> Checksums {
            let v: serde_json::Value = serde_json::from_str(text).unwrap();
            serde_json::from_value(v["checksums"].clone()).unwrap()
        };
        assert_eq!(verify(&read(&sealed), &sealed, &weights), Ok(()));
        for i in 0..sealed.len() {
            let mut bytes = sealed.clone().into_bytes();
            bytes[i] ^= 0x01;
            let Ok(text) = String::from_utf8(bytes) else {
                continue;
            };
            let Ok(v) = serde_json::from_str::<serde_json::Value>(&text) else {
                continue;
            };
            let Ok(sums) = serde_json::from_value::<Checksums>(v["checksums"].clone()) else {
                continue;
            };
            assert!(verify(&sums, &text, &weights).is_err(), "byte {i}");
        }
        let mut damaged = weights.clone();
        damaged[3] ^= 0x80;
        assert!(matches!(
            verify(&read(&sealed), &sealed, &damaged),
            Err(Mismatch::Weights { .. })
        ));
    }
}
