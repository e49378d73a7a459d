//! Seeds derived from (run seed, index), so environment i or episode i draws the same numbers
//! whatever the thread count or the order in which work is scheduled.

/// SplitMix64 finaliser: a well-mixed 64-bit function of its input.
pub fn mix(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// The seed of stream `index` of run `seed`.
pub fn derive(seed: u64, index: u64) -> u64 {
    mix(mix(seed) ^ index.wrapping_mul(0xD6E8_FEB8_6659_FD93))
}

#[cfg(test)]
mod tests {
    #[test]
    fn derived_seeds_differ() {
        let a: std::collections::HashSet<u64> = (0..1000).map(|i| super::derive(1, i)).collect();
        assert_eq!(a.len(), 1000);
        assert_ne!(super::derive(1, 0), super::derive(2, 0));
    }
}
