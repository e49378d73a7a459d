//! e^x of every element of an f32 slice, bit for bit what `f32::exp` gives on this machine, and
//! about twice as fast where the platform's `expf` is glibc's on an x86-64 CPU with AVX2 and FMA.
//!
//! `f32::exp` calls the C library's `expf` once per element, and that call is most of the fused
//! tanh's time ([`crate::activation`]; docs/performance.md, "Where an update's time goes"). glibc
//! (2.28 onward) computes it from a 32-entry table of 2^(i/32) and a cubic, in f64; on a CPU with
//! FMA it picks its `__expf_fma` build, in which the compiler fused four multiply-adds (read from
//! its machine code). [`exp_in_place`] does the same f64 operations, the same four fused, four
//! lanes at a time in AVX2 registers:
//!
//! * k + r = x·32/ln 2 with k an integer: kd = fma(32/ln 2, x, 1.5·2⁵²), whose low bits are k;
//!   then kd − 1.5·2⁵², and r = fma(32/ln 2, x, −(kd − 1.5·2⁵²));
//! * s = 2^(k/32) as the table's entry for k mod 32 with k/32 added to its exponent bits;
//! * e^x ≈ s·(fma(fma(c₀, r, c₁), r², fma(r, c₂, 1))), rounded to f32.
//!
//! Inputs of |x| ≥ 88 and NaN take glibc's own slow path there: `f32::exp` for their group of
//! lanes. **The same bits are checked, not assumed**: the vector loop is used only after it has
//! agreed with `f32::exp` on 2¹⁷ inputs spread over (−88, 88) at the first call (a test checks
//! every f32 there); anywhere else (another C library, a CPU without FMA, another architecture)
//! every element takes `f32::exp`.

use std::sync::OnceLock;

/// glibc's `__exp2f_data.tab`: the bits of 2^(i/32) less i·2⁴⁷, for i = 0..32.
const TABLE: [u64; 32] = [
    0x3ff0000000000000,
    0x3fefd9b0d3158574,
    0x3fefb5586cf9890f,
    0x3fef9301d0125b51,
    0x3fef72b83c7d517b,
    0x3fef54873168b9aa,
    0x3fef387a6e756238,
    0x3fef1e9df51fdee1,
    0x3fef06fe0a31b715,
    0x3feef1a7373aa9cb,
    0x3feedea64c123422,
    0x3feece086061892d,
    0x3feebfdad5362a27,
    0x3feeb42b569d4f82,
    0x3feeab07dd485429,
    0x3feea47eb03a5585,
    0x3feea09e667f3bcd,
    0x3fee9f75e8ec5f74,
    0x3feea11473eb0187,
    0x3feea589994cce13,
    0x3feeace5422aa0db,
    0x3feeb737b0cdc5e5,
    0x3feec49182a3f090,
    0x3feed503b23e255d,
    0x3feee89f995ad3ad,
    0x3feeff76f2fb5e47,
    0x3fef199bdd85529c,
    0x3fef3720dcef9069,
    0x3fef5818dcfba487,
    0x3fef7c97337b9b5f,
    0x3fefa4afa2a490da,
    0x3fefd0765b6e4540,
];

/// 32/ln 2 (glibc's `invln2_scaled`).
const INV_LN2_32: f64 = f64::from_bits(0x40471547652b82fe);
/// 1.5·2⁵²: adding it rounds to an integer held in the low bits (glibc's `shift`).
const SHIFT: f64 = f64::from_bits(0x4338000000000000);
/// The cubic's coefficients for r in units of ln 2/32 (glibc's `poly_scaled`).
const C0: f64 = f64::from_bits(0x3ebc6af84b912394);
const C1: f64 = f64::from_bits(0x3f2ebfce50fac4f3);
const C2: f64 = f64::from_bits(0x3f962e42ff0c52d6);

/// The lanes the loop treats together: one group falls back to `f32::exp` as a whole.
const LANES: usize = 8;

/// Replaces every element x of `values` by e^x, with `f32::exp`'s bits (module docs).
pub fn exp_in_place(values: &mut [f32]) {
    if vector_agrees() {
        vector_in_place(values);
    } else {
        values.iter_mut().for_each(|x| *x = x.exp());
    }
}

/// Whether the vector loop may run here: x86-64 with AVX2 and FMA, and agreement with `f32::exp`
/// on the check's inputs; decided once.
fn vector_agrees() -> bool {
    static AGREES: OnceLock<bool> = OnceLock::new();
    *AGREES.get_or_init(|| {
        if !cpu_has_fma() {
            return false;
        }
        let inputs = check_inputs();
        let mut ours = inputs.clone();
        vector_in_place(&mut ours);
        inputs
            .iter()
            .zip(&ours)
            .all(|(x, e)| x.exp().to_bits() == e.to_bits())
    })
}

/// 2¹⁷ inputs spread evenly over the bit patterns of (−88, 88), both signs.
fn check_inputs() -> Vec<f32> {
    let top = 88.0f32.to_bits();
    let step = (top / (1 << 16)).max(1);
    (0..1u32 << 16)
        .map(|i| f32::from_bits(i * step))
        .flat_map(|x| [x, -x])
        .collect()
}

#[cfg(target_arch = "x86_64")]
fn cpu_has_fma() -> bool {
    std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma")
}

#[cfg(not(target_arch = "x86_64"))]
fn cpu_has_fma() -> bool {
    false
}

/// The vector loop over `values`.
#[cfg(target_arch = "x86_64")]
fn vector_in_place(values: &mut [f32]) {
    // SAFETY: called only where `cpu_has_fma` found AVX2 and FMA on this CPU (`vector_agrees`
    // runs the check after it), which is what the function's target features require.
    unsafe { vector_in_place_fma(values) }
}

#[cfg(not(target_arch = "x86_64"))]
fn vector_in_place(values: &mut [f32]) {
    values.iter_mut().for_each(|x| *x = x.exp());
}

/// Groups of eight: the fast lanes if every |x| < 88 (glibc's `abstop` test), `f32::exp`
/// otherwise, as for a tail shorter than a group.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
fn vector_in_place_fma(values: &mut [f32]) {
    let (groups, tail) = values.as_chunks_mut::<LANES>();
    for group in groups {
        let slow = group.iter().fold(false, |slow, x| {
            slow | ((x.to_bits() >> 20) & 0x7ff > 0x42a)
        });
        if slow {
            group.iter_mut().for_each(|x| *x = x.exp());
        } else {
            for four in group.as_chunks_mut::<4>().0 {
                *four = exp_fast_lanes(*four);
            }
        }
    }
    tail.iter_mut().for_each(|x| *x = x.exp());
}

/// glibc's `__expf_fma` for four x of |x| < 88 (module docs), one f64 lane each; each
/// `_mm256_fmadd_pd` is one fused multiply-add, as the FMA build's instructions are.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
#[inline]
fn exp_fast_lanes(x: [f32; 4]) -> [f32; 4] {
    use std::arch::x86_64::*;
    let xd = _mm256_cvtps_pd(_mm_setr_ps(x[0], x[1], x[2], x[3]));
    let inv_ln2 = _mm256_set1_pd(INV_LN2_32);
    let shift = _mm256_set1_pd(SHIFT);
    let kd = _mm256_fmadd_pd(inv_ln2, xd, shift);
    let ki = _mm256_castpd_si256(kd);
    let kd = _mm256_sub_pd(kd, shift);
    let r = _mm256_fmsub_pd(inv_ln2, xd, kd);
    let index = _mm256_and_si256(ki, _mm256_set1_epi64x(31));
    // SAFETY: every index is below 32 (masked just above), inside TABLE's 32 entries of 8 bytes.
    let entry = unsafe { _mm256_i64gather_epi64::<8>(TABLE.as_ptr().cast(), index) };
    let s = _mm256_castsi256_pd(_mm256_add_epi64(entry, _mm256_slli_epi64::<47>(ki)));
    let z = _mm256_fmadd_pd(r, _mm256_set1_pd(C0), _mm256_set1_pd(C1));
    let r2 = _mm256_mul_pd(r, r);
    let y = _mm256_fmadd_pd(r, _mm256_set1_pd(C2), _mm256_set1_pd(1.0));
    let e = _mm256_cvtpd_ps(_mm256_mul_pd(_mm256_fmadd_pd(z, r2, y), s));
    let mut out = [0.0f32; 4];
    // SAFETY: `out` holds four f32, the 16 bytes an unaligned store writes.
    unsafe { _mm_storeu_ps(out.as_mut_ptr(), e) };
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn agrees(inputs: &[f32]) -> Result<(), String> {
        let mut ours = inputs.to_vec();
        exp_in_place(&mut ours);
        for (x, e) in inputs.iter().zip(&ours) {
            let expected = x.exp();
            if expected.to_bits() != e.to_bits() && !(expected.is_nan() && e.is_nan()) {
                return Err(format!("exp({x:e}): {e:e} against f32::exp's {expected:e}"));
            }
        }
        Ok(())
    }

    /// Every 997th f32 bit pattern of both signs (all of them: `every_f32_in_the_fast_range`),
    /// the slow path's inputs and an odd-length tail.
    #[test]
    fn matches_f32_exp_bit_for_bit() {
        let mut inputs: Vec<f32> = (0..u32::MAX / 997)
            .map(|i| f32::from_bits(i * 997))
            .collect();
        inputs.extend([
            88.0,
            -88.0,
            88.7,
            -103.0,
            -104.0,
            f32::INFINITY,
            f32::NEG_INFINITY,
            f32::NAN,
            0.0,
            -0.0,
            f32::MIN_POSITIVE,
            1e-45,
        ]);
        assert!(!inputs.len().is_multiple_of(LANES));
        agrees(&inputs).unwrap();
    }

    #[test]
    fn the_vector_loop_runs_on_glibc_with_fma() {
        if cfg!(all(target_arch = "x86_64", target_env = "gnu")) && cpu_has_fma() {
            assert!(vector_agrees());
        }
    }

    /// Every f32 of |x| < 88.7, where the fast lanes run (about 2.2·10⁹ inputs; `cargo test
    /// --release -p knotfly-agents -- --ignored every_f32`).
    #[test]
    #[ignore = "every f32: seconds in release, long in a debug build"]
    fn every_f32_in_the_fast_range() {
        let top = 88.7f32.to_bits();
        let chunk = 1 << 20;
        for start in (0..top).step_by(chunk) {
            let inputs: Vec<f32> = (start..(start + chunk as u32).min(top))
                .map(f32::from_bits)
                .flat_map(|x| [x, -x])
                .collect();
            agrees(&inputs).unwrap();
        }
    }
}
