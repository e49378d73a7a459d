//! The fast inference path: the actor's deterministic action as a hand-written f32 forward
//! pass over a checkpoint's weights — no Burn, no tensor, no allocation per call. It is what the
//! embedding API ([`crate::Replanner`], [`crate::Tracker`]) runs in a flight loop, read straight
//! from a [`Checkpoint`]'s tensors; Burn's forward (`knotfly_agents::Policy`) stays the training
//! and reference path, and a test holds the two to 1e-6.
//!
//! Per call, exactly as `knotfly_agents::Policy::act`:
//! 1. normalise the observation with the checkpoint's frozen statistics, in f64 as
//!    [`crate::RunningMeanStd::normalize`] does: clip((x − mean)/√(var + ε), ±clip);
//! 2. each hidden layer y = tanh(x·W + b), with tanh(x) = 1 − 2/(exp(2x) + 1) in f32 as
//!    `knotfly_agents::activation::tanh` computes it (the exponential by a polynomial that vectorises,
//!    within 2e-7 of f32's);
//! 3. the linear head gives the Gaussian's mean μ(s) (thesis §3.4), clipped to the action bounds;
//!    for a categorical policy it gives the logits, and the action is the index of the largest
//!    ([`argmax`], the first of equal maxima) as an `f32`.
//!
//! Weights are kept in the checkpoint's `[d_in, d_out]` row-major layout, so x·W is computed as
//! Σᵢ xᵢ·Wᵢ: a sum of rows scaled by one input each, whose inner loop over the outputs has no
//! reduction and vectorises; a block of outputs stays in registers over all the inputs.
//!
//! The layers are compiled twice, for baseline x86-64 (SSE2) and for AVX2 (8-wide registers),
//! and picked at run time by what the CPU has. Each output is the same sum in the same order
//! either way (no fused multiply-add), so both give the same bits (test); the AVX2 one takes
//! ≈ 30 % less time on this project's machine.

use crate::checkpoint::{Checkpoint, CheckpointError, CheckpointMeta};
use crate::network::ActionDistribution;
use knotfly_envs::ActionSpace;
use std::path::Path;

/// A wrong-sized or non-finite observation.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PolicyError {
    #[error("observation batch has {got} numbers, expected a multiple of {dim}")]
    ObservationLength { dim: usize, got: usize },
    #[error("action buffer has {got} numbers, the policy acts in {dim}")]
    ActionLength { dim: usize, got: usize },
    #[error("observation element {index} is not finite")]
    NonFinite { index: usize },
}

/// Outputs of a layer accumulated together ([`Dense::forward`]): 16 f32 fill four SSE registers
/// or two AVX ones (32 spill out of AVX2's registers and run slower).
const OUTPUT_BLOCK: usize = 16;

/// One dense layer, `y = x·W + b`, W row-major `[d_in, d_out]`.
#[derive(Debug, Clone)]
struct Dense {
    d_in: usize,
    d_out: usize,
    weight: Vec<f32>,
    bias: Vec<f32>,
}

impl Dense {
    /// `out = x·W + b` (`x.len() == d_in`, `out.len() == d_out`). Outputs are accumulated
    /// [`OUTPUT_BLOCK`] at a time in registers, over every input in order: each output sums
    /// b + x₀W₀ + x₁W₁ + … in the same order as a row-by-row pass would.
    #[inline(always)]
    fn forward(&self, x: &[f32], out: &mut [f32]) {
        // A zero-width layer only comes from a hand-built, unvalidated checkpoint: no output.
        let width = self.d_out.max(1);
        for (block, (outs, bias)) in out
            .chunks_mut(OUTPUT_BLOCK)
            .zip(self.bias.chunks(OUTPUT_BLOCK))
            .enumerate()
        {
            let (start, n) = (block * OUTPUT_BLOCK, outs.len());
            let mut sums = [0.0f32; OUTPUT_BLOCK];
            sums[..n].copy_from_slice(bias);
            let rows = x.iter().zip(self.weight.chunks_exact(width));
            if n == OUTPUT_BLOCK {
                for (xi, row) in rows {
                    let weights = &row[start..start + OUTPUT_BLOCK];
                    for k in 0..OUTPUT_BLOCK {
                        sums[k] += xi * weights[k];
                    }
                }
            } else {
                for (xi, row) in rows {
                    for (s, w) in sums.iter_mut().zip(&row[start..start + n]) {
                        *s += xi * w;
                    }
                }
            }
            outs.copy_from_slice(&sums[..n]);
        }
    }
}

/// The layers of `layers` on the normalised observation in `scratch[0]`: tanh on every hidden
/// layer, the head linear. Returns which scratch vector holds the output.
#[inline(always)]
fn run_layers(layers: &[Dense], scratch: &mut [Vec<f32>; 2]) -> usize {
    let last = layers.len().saturating_sub(1);
    let mut input = 0;
    for (i, layer) in layers.iter().enumerate() {
        let [a, b] = scratch;
        let (x, y) = if input == 0 { (a, b) } else { (b, a) };
        let out = &mut y[..layer.d_out];
        layer.forward(&x[..layer.d_in], out);
        if i < last {
            out.iter_mut().for_each(|v| *v = tanh(*v));
        }
        input = 1 - input;
    }
    input
}

/// [`run_layers`] compiled for AVX2.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn run_layers_avx2(layers: &[Dense], scratch: &mut [Vec<f32>; 2]) -> usize {
    run_layers(layers, scratch)
}

/// [`run_layers`] in the widest form the CPU runs (`portable` forces baseline x86-64, for the
/// test that both give the same bits).
#[allow(unsafe_code)]
fn run_layers_on_this_cpu(layers: &[Dense], scratch: &mut [Vec<f32>; 2], portable: bool) -> usize {
    #[cfg(target_arch = "x86_64")]
    if !portable && std::arch::is_x86_feature_detected!("avx2") {
        // SAFETY: `run_layers_avx2` only needs the CPU to have AVX2, checked just above.
        return unsafe { run_layers_avx2(layers, scratch) };
    }
    let _ = portable;
    run_layers(layers, scratch)
}

/// tanh(x) = 1 − 2/(exp(2x) + 1), the training network's own formula (`knotfly_agents::activation::tanh`), with
/// [`exp`] for the exponential.
#[inline(always)]
fn tanh(x: f32) -> f32 {
    1.0 - 2.0 / (exp(2.0 * x) + 1.0)
}

/// eˣ in f32 without a call into libm, so that a layer's tanh loop vectorises: x = n ln 2 + r
/// with n = round(x / ln 2) and |r| ≤ ln 2 / 2 (Cody–Waite: ln 2 in two parts), eʳ by its Taylor
/// polynomial of degree 7 (truncation below 5e-9 relative), times 2ⁿ built from its exponent
/// bits — integer and float arithmetic only, no conversion that would stop vectorising. x is clamped to [−87, 88], where eˣ is a normal f32: tanh is ±1 there to f32 precision
/// anyway. Within 2e-7 relative of f32's `exp` (test).
#[inline(always)]
fn exp(x: f32) -> f32 {
    const LN_2_HI: f32 = 0.693_145_75;
    const LN_2_LO: f32 = 1.428_606_8e-6;
    // Adding and subtracting 1.5 · 2²³ rounds to the nearest integer with plain arithmetic.
    const ROUND: f32 = 12_582_912.0;
    let x = x.clamp(-87.0, 88.0);
    let shifted = x * std::f32::consts::LOG2_E + ROUND;
    let n = shifted - ROUND;
    let r = (x - n * LN_2_HI) - n * LN_2_LO;
    // 1/k!, k = 7 … 0.
    const TAYLOR: [f32; 8] = [
        1.0 / 5040.0,
        1.0 / 720.0,
        1.0 / 120.0,
        1.0 / 24.0,
        1.0 / 6.0,
        0.5,
        1.0,
        1.0,
    ];
    let p = TAYLOR.iter().fold(0.0, |p, c| p * r + c);
    // The shifted sum holds n in its low mantissa bits: 2ⁿ's exponent field is n + 127.
    let exponent = shifted
        .to_bits()
        .wrapping_sub(ROUND.to_bits())
        .wrapping_add(127);
    p * f32::from_bits(exponent << 23)
}

/// A checkpoint's actor, ready for allocation-free deterministic inference.
#[derive(Debug, Clone)]
pub struct FastPolicy {
    meta: CheckpointMeta,
    layers: Vec<Dense>,
    /// Normalisation: mean and √(var + ε) per observation component, and the clip.
    mean: Vec<f64>,
    std: Vec<f64>,
    clip: f64,
    /// Box bounds (empty for a discrete space).
    action_low: Vec<f32>,
    action_high: Vec<f32>,
    /// Set for a categorical policy: the action is the argmax of the logits.
    discrete: bool,
    /// The Gaussian's standard deviation σ = exp(log σ) per action component, log σ clamped to
    /// the network's range as in training (empty for a discrete space).
    action_std: Vec<f32>,
    /// Two scratch vectors as wide as the widest layer.
    scratch: [Vec<f32>; 2],
}

impl FastPolicy {
    /// Copies the actor's weights, the normalisation and the bounds out of a checkpoint.
    pub fn new(checkpoint: &Checkpoint) -> Self {
        let meta = &checkpoint.meta;
        let sizes = meta.network.layer_sizes(false);
        let layers: Vec<Dense> = sizes
            .windows(2)
            .enumerate()
            .map(|(i, w)| {
                let take = |suffix: &str| {
                    checkpoint
                        .tensor(&format!("actor.{i}.{suffix}"))
                        .map(|t| t.values.clone())
                        .unwrap_or_default()
                };
                Dense {
                    d_in: w[0],
                    d_out: w[1],
                    weight: take("weight"),
                    bias: take("bias"),
                }
            })
            .collect();
        let width = sizes.iter().copied().max().unwrap_or(0);
        let norm = &meta.observation_normalization;
        let (action_low, action_high) = match &meta.env.action_space {
            ActionSpace::Box { low, high } => (low.clone(), high.clone()),
            ActionSpace::Discrete { .. } => (Vec::new(), Vec::new()),
        };
        let net = &meta.network;
        // σ of the state-independent Gaussian (policy-guided search draws from it); gSDE's σ
        // depends on the state and is not served.
        let action_std = match checkpoint.tensor("log_std") {
            Some(t) if net.distribution == ActionDistribution::Gaussian => t
                .values
                .iter()
                .map(|l| l.clamp(net.log_std_min, net.log_std_max).exp())
                .collect(),
            _ => Vec::new(),
        };
        Self {
            action_std,
            mean: norm.mean.clone(),
            std: norm.var.iter().map(|v| (v + norm.epsilon).sqrt()).collect(),
            clip: norm.clip,
            action_low,
            action_high,
            discrete: meta.network.is_categorical(),
            scratch: [vec![0.0; width], vec![0.0; width]],
            meta: meta.clone(),
            layers,
        }
    }

    /// Loads the checkpoint in `dir` (validated, [`Checkpoint::load_for_task`]) for `task`.
    pub fn load(dir: &Path, task: &str) -> Result<Self, CheckpointError> {
        Ok(Self::new(&Checkpoint::load_for_task(dir, task)?))
    }

    pub fn meta(&self) -> &CheckpointMeta {
        &self.meta
    }

    pub fn observation_dim(&self) -> usize {
        self.mean.len()
    }

    /// The length of the action: the box's dimension, 1 (the index) for a discrete space.
    pub fn action_dim(&self) -> usize {
        if self.discrete {
            1
        } else {
            self.action_low.len()
        }
    }

    /// The standard deviation of the policy's Gaussian per action component (the trained
    /// state-independent σ; empty for a discrete policy): what [`crate::replanner::PolicySearch`]
    /// samples candidates with.
    pub fn action_std(&self) -> &[f32] {
        &self.action_std
    }

    /// The action's lower and upper bounds (empty for a discrete space).
    pub fn action_bounds(&self) -> (&[f32], &[f32]) {
        (&self.action_low, &self.action_high)
    }

    /// Writes the deterministic action for one raw observation into `action`.
    pub fn act_into(&mut self, observation: &[f32], action: &mut [f32]) -> Result<(), PolicyError> {
        self.act_with(observation, action, false)
    }

    /// [`FastPolicy::act_into`], on baseline x86-64 instructions when `portable`.
    fn act_with(
        &mut self,
        observation: &[f32],
        action: &mut [f32],
        portable: bool,
    ) -> Result<(), PolicyError> {
        let dim = self.observation_dim();
        if observation.len() != dim {
            return Err(PolicyError::ObservationLength {
                dim,
                got: observation.len(),
            });
        }
        if action.len() != self.action_dim() {
            return Err(PolicyError::ActionLength {
                dim: self.action_dim(),
                got: action.len(),
            });
        }
        if let Some(index) = observation.iter().position(|x| !x.is_finite()) {
            return Err(PolicyError::NonFinite { index });
        }
        let input = &mut self.scratch[0];
        for (((xi, &o), &m), &s) in input
            .iter_mut()
            .zip(observation)
            .zip(&self.mean)
            .zip(&self.std)
        {
            *xi = ((f64::from(o) - m) / s).clamp(-self.clip, self.clip) as f32;
        }
        let output = run_layers_on_this_cpu(&self.layers, &mut self.scratch, portable);
        if self.discrete {
            let width = self.layers.last().map_or(0, |l| l.d_out);
            action[0] = argmax(&self.scratch[output][..width]) as f32;
            return Ok(());
        }
        for (((a, &m), &lo), &hi) in action
            .iter_mut()
            .zip(self.scratch[output].iter())
            .zip(&self.action_low)
            .zip(&self.action_high)
        {
            *a = m.clamp(lo, hi);
        }
        Ok(())
    }

    /// The deterministic action for one raw observation (allocates the result).
    pub fn act(&mut self, observation: &[f32]) -> Result<Vec<f32>, PolicyError> {
        let mut action = vec![0.0; self.action_dim()];
        self.act_into(observation, &mut action)?;
        Ok(action)
    }
}

/// The index of the largest of `values` (the first of equal maxima; 0 when empty). NaN is never
/// the largest.
pub fn argmax(values: &[f32]) -> usize {
    let mut best = 0;
    for (k, &v) in values.iter().enumerate() {
        if v > values[best] || values[best].is_nan() {
            best = k;
        }
    }
    best
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::rngs::StdRng;
    use rand::{Rng, SeedableRng};

    /// The AVX2 build of the layers (where the CPU has it) and the baseline one give the same
    /// bits: each output is the same sum in the same order.
    #[test]
    fn every_instruction_set_gives_the_same_bits() {
        let mut rng = StdRng::seed_from_u64(11);
        use crate::pretrained::{
            REPLANNER_CRAZYFLIE, REPLANNER_DEFAULT, REPLANNER_THESIS, TRACKER_DEFAULT,
            TRACKER_STACK, TRACKER_THESIS,
        };
        for policy in [
            REPLANNER_DEFAULT,
            REPLANNER_THESIS,
            REPLANNER_CRAZYFLIE,
            TRACKER_DEFAULT,
            TRACKER_STACK,
            TRACKER_THESIS,
        ] {
            let mut policy = FastPolicy::new(&policy.checkpoint().unwrap());
            let (mut fast, mut portable) = (
                vec![0.0; policy.action_dim()],
                vec![0.0; policy.action_dim()],
            );
            for _ in 0..1000 {
                let observation: Vec<f32> = (0..policy.observation_dim())
                    .map(|_| rng.random_range(-3.0..3.0))
                    .collect();
                policy.act_with(&observation, &mut fast, false).unwrap();
                policy.act_with(&observation, &mut portable, true).unwrap();
                let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
                assert_eq!(bits(&fast), bits(&portable));
            }
        }
    }

    #[test]
    fn argmax_takes_the_first_maximum() {
        assert_eq!(argmax(&[0.5, 2.0, 2.0, -1.0]), 1);
        assert_eq!(argmax(&[3.0]), 0);
        assert_eq!(argmax(&[f32::NAN, 1.0, 0.0]), 1);
        assert_eq!(argmax(&[]), 0);
    }

    #[test]
    fn the_polynomial_exponential_is_within_2e_7_of_f32_exp() {
        let mut worst = 0.0f64;
        for i in 0..=200_000 {
            let x = -87.0 + 175.0 * i as f32 / 200_000.0;
            let (got, want) = (f64::from(exp(x)), f64::from(x.exp()));
            worst = worst.max((got - want).abs() / want);
        }
        assert!(worst <= 2e-7, "relative error {worst}");
        // tanh saturates to ±1 beyond the clamp, and is odd within f32 precision.
        assert_eq!(tanh(100.0), 1.0);
        assert_eq!(tanh(-100.0), -1.0);
        for x in [0.0f32, 0.1, 0.5, 1.0, 3.0, 9.0] {
            assert!(
                (f64::from(tanh(x)) - f64::from(x).tanh()).abs() < 1e-6,
                "tanh({x})"
            );
            assert!((tanh(x) + tanh(-x)).abs() < 1e-6);
        }
    }
}
