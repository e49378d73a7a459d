//! The policy's action distributions and their closed forms, on Burn tensors so PPO
//! differentiates them (CleanRL's `Normal` in `ppo_continuous_action.py`, `Categorical` in
//! `ppo.py`).
//!
//! * **Diagonal Gaussian** π(a|s) = N(μ(s), diag σ²) for a box action space (thesis §3.4, PPO
//!   3.36): the actor outputs μ, σ is a state-independent parameter.
//! * **gSDE** (generalized state-dependent exploration, Raffin et al. 2022; Stable-Baselines3's
//!   `StateDependentNoiseDistribution` with `full_std`, no `expln`, features not learned): the
//!   noise is z(s)·E with z(s) the actor's last hidden features (no gradient through them) and
//!   E ~ N(0, σ²) entrywise, so π(a|s) = N(μ(s), diag σ(s)²), σⱼ(s)² = Σₖ zₖ(s)² σₖⱼ² + ε.
//! * **Categorical** π(a|s) = softmax(ℓ(s))ₐ for a discrete one: the actor outputs one logit ℓₖ
//!   per choice; log π(a|s) = ℓₐ − log Σₖ exp ℓₖ (Burn's `log_softmax`, which subtracts the
//!   maximum first) and the entropy is −Σₖ πₖ log πₖ, per state. The deterministic action is the
//!   argmax of the logits (`knotfly_policies::fast_mlp::argmax`, the first of equal maxima, as NumPy
//!   and PyTorch pick).

use burn::tensor::activation::log_softmax;
use burn::tensor::{Device, Tensor, TensorData};

/// ln(2π).
pub const LN_2PI: f32 = 1.837_877_1;

/// log N(a; μ, diag σ²) summed over action components, `[batch]`:
/// Σᵢ −½((aᵢ − μᵢ)/σᵢ)² − log σᵢ − ½ ln 2π.
pub fn gaussian_log_prob(actions: Tensor<2>, mean: Tensor<2>, log_std: Tensor<1>) -> Tensor<1> {
    let log_std = log_std.unsqueeze::<2>();
    let z = (actions - mean) / log_std.clone().exp();
    (z.square().mul_scalar(-0.5) - log_std - 0.5 * LN_2PI)
        .sum_dim(1)
        .squeeze_dim::<1>(1)
}

/// Entropy of the diagonal Gaussian: Σᵢ log σᵢ + ½(1 + ln 2π), a one-element tensor.
pub fn gaussian_entropy(log_std: Tensor<1>) -> Tensor<1> {
    (log_std + 0.5 * (1.0 + LN_2PI)).sum()
}

/// gSDE's ε, added to the variance (SB3's `epsilon`).
pub const SDE_EPSILON: f32 = 1e-6;

/// gSDE's per-state σ(s) = √(z² · exp(2 log σ) + ε), `[batch, action_dim]`, for the features
/// `latent` `[batch, latent_dim]` and `log_std` `[latent_dim, action_dim]` (SB3:
/// `sqrt(mm(latent_sde², std²) + epsilon)`). The features are detached: the noise's scale is
/// learned through σ alone.
pub fn sde_std(latent: Tensor<2>, log_std: Tensor<2>) -> Tensor<2> {
    let variance = latent
        .detach()
        .square()
        .matmul(log_std.mul_scalar(2.0).exp());
    variance.add_scalar(SDE_EPSILON).sqrt()
}

/// log N(a; μ, diag σ²) summed over action components for a σ per row, `[batch]`:
/// Σᵢ −½((aᵢ − μᵢ)/σᵢ)² − log σᵢ − ½ ln 2π (gSDE's, with σ from [`sde_std`]).
pub fn gaussian_log_prob_per_row(actions: Tensor<2>, mean: Tensor<2>, std: Tensor<2>) -> Tensor<1> {
    let z = (actions - mean) / std.clone();
    (z.square().mul_scalar(-0.5) - std.log() - 0.5 * LN_2PI)
        .sum_dim(1)
        .squeeze_dim::<1>(1)
}

/// The entropy of the diagonal Gaussian with a σ per row, `[batch]`: Σᵢ log σᵢ + ½(1 + ln 2π).
pub fn gaussian_entropy_per_row(std: Tensor<2>) -> Tensor<1> {
    (std.log() + 0.5 * (1.0 + LN_2PI))
        .sum_dim(1)
        .squeeze_dim::<1>(1)
}

/// log softmax(ℓ)ₐ per row, `[batch]`, for `logits` `[batch, n]` and the actions as a one-hot
/// `[batch, n]` mask ([`one_hot`]).
pub fn categorical_log_prob(logits: Tensor<2>, one_hot: Tensor<2>) -> Tensor<1> {
    (log_softmax(logits, 1) * one_hot)
        .sum_dim(1)
        .squeeze_dim::<1>(1)
}

/// The categorical entropy −Σₖ πₖ log πₖ of each row of `logits` `[batch, n]`, `[batch]`.
pub fn categorical_entropy(logits: Tensor<2>) -> Tensor<1> {
    let log_p = log_softmax(logits, 1);
    (log_p.clone().exp() * log_p)
        .sum_dim(1)
        .squeeze_dim::<1>(1)
        .neg()
}

/// The one-hot `[indices.len(), n]` mask of action indices stored as f32 (an index outside
/// `0..n` gives a row of zeros; the vector env refuses such actions before they are stored).
pub fn one_hot(indices: &[f32], n: usize, device: &Device) -> Tensor<2> {
    let mut mask = vec![0.0f32; indices.len() * n];
    for (row, &index) in mask.chunks_exact_mut(n.max(1)).zip(indices) {
        if index >= 0.0 && (index as usize) < n {
            row[index as usize] = 1.0;
        }
    }
    Tensor::from_data(TensorData::new(mask, [indices.len(), n]), device)
}
