//! One minibatch's loss and its gradients, in two halves that run side by side.
//!
//! The loss is L = (L_clip − c_ent·H) + c_v·L_V (thesis eq. 3.36 with CleanRL's entropy and
//! value terms). The policy's half, L_clip − c_ent·H, depends on the actor's parameters alone,
//! and the value half, c_v·L_V, on the critic's alone, so the gradient of L is the gradient of
//! each half with respect to its own parameters. [`gradients`] runs the two halves' forward and
//! backward passes as one `rayon::join`, on both cores where the pool has two threads.
//!
//! **The same bits as one backward pass of L.** burn-autodiff's backward of L hands the gradient
//! 1 to each half unchanged (the sum's backward), and then runs each half's steps in the same
//! order among themselves as a backward from that half alone (its tape follows the graph from
//! the root, and the halves share no node), so each parameter's gradient is the same f32
//! operations in the same order either way. A test checks the gradients bit for bit against the
//! single backward pass, and every task's training run writes the same weights.

use super::{kl_and_clip_fraction, to_vec};
use crate::config::PpoConfig;
use crate::network::ActorCritic;
use crate::sampling::Scored;
use burn::module::{Module, ModuleVisitor, Param};
use burn::optim::GradientsParams;
use burn::tensor::{Device, Gradients, Tensor, TensorData};

/// A minibatch's rows as the rollout stored them, its advantages already normalised.
pub(super) struct Minibatch {
    pub rows: usize,
    pub observation_dim: usize,
    pub observations: Vec<f32>,
    pub actions: Vec<f32>,
    pub old_log_probs: Vec<f32>,
    pub old_values: Vec<f32>,
    pub returns: Vec<f32>,
    pub advantages: Vec<f32>,
}

impl Minibatch {
    fn observations(&self, device: &Device) -> Tensor<2> {
        let shape = [self.rows, self.observation_dim];
        Tensor::from_data(TensorData::new(self.observations.clone(), shape), device)
    }

    fn column(&self, values: &[f32], device: &Device) -> Tensor<1> {
        Tensor::from_data(TensorData::new(values.to_vec(), [self.rows]), device)
    }
}

/// The policy half's figures, CleanRL's logged quantities.
pub(super) struct PolicyFigures {
    pub policy_loss: f32,
    pub entropy: f32,
    pub old_approx_kl: f64,
    pub approx_kl: f64,
    pub clip_fraction: f64,
    /// max |ρ − 1| over the minibatch.
    pub ratio_error: f64,
}

/// Both halves' figures.
pub(super) struct LossFigures {
    pub policy: PolicyFigures,
    pub value_loss: f32,
}

/// The gradient of the minibatch's loss for every parameter of `model`, and the figures. In a
/// value warm-up (`PpoConfig::value_warmup_updates`) the policy half has weight 0: the actor's
/// gradients are zeros.
pub(super) fn gradients(
    model: &ActorCritic,
    batch: &Minibatch,
    config: &PpoConfig,
    value_warmup: bool,
    device: &Device,
) -> (GradientsParams, LossFigures) {
    let ((policy_grads, policy), (value_grads, value_loss)) = rayon::join(
        || policy_half(model, batch, config, value_warmup, device),
        || value_half(model, batch, config, device),
    );
    let mut grads = GradientsParams::new();
    model.visit(&mut Collect {
        halves: [policy_grads, value_grads],
        into: &mut grads,
    });
    (grads, LossFigures { policy, value_loss })
}

/// The policy half's backward pass and its figures.
fn policy_half(
    model: &ActorCritic,
    batch: &Minibatch,
    config: &PpoConfig,
    value_warmup: bool,
    device: &Device,
) -> (Gradients, PolicyFigures) {
    let (term, parts) = policy_term(model, batch, config, value_warmup, device);
    let grads = term.backward();
    let (old_approx_kl, approx_kl, clip_fraction) =
        kl_and_clip_fraction(&parts.log_ratio, config.clip_coef);
    let ratio_error = parts
        .log_ratio
        .iter()
        .map(|&x| (f64::from(x).exp() - 1.0).abs())
        .fold(0.0, f64::max);
    let figures = PolicyFigures {
        policy_loss: parts.policy_loss.into_scalar::<f32>(),
        entropy: parts.entropy.into_scalar::<f32>(),
        old_approx_kl,
        approx_kl,
        clip_fraction,
        ratio_error,
    };
    (grads, figures)
}

/// The value half's backward pass and L_V.
fn value_half(
    model: &ActorCritic,
    batch: &Minibatch,
    config: &PpoConfig,
    device: &Device,
) -> (Gradients, f32) {
    let (term, value_loss) = value_term(model, batch, config, device);
    (term.backward(), value_loss.into_scalar::<f32>())
}

/// What the policy half's figures are read from: its two terms and log ρ.
struct PolicyParts {
    policy_loss: Tensor<1>,
    entropy: Tensor<1>,
    log_ratio: Vec<f32>,
}

/// L_clip − c_ent·H: the clipped surrogate (3.36), max(−Â·ρ, −Â·clip(ρ, 1 − ε, 1 + ε)) averaged,
/// less the entropy bonus; times 0 in a value warm-up.
fn policy_term(
    model: &ActorCritic,
    batch: &Minibatch,
    config: &PpoConfig,
    value_warmup: bool,
    device: &Device,
) -> (Tensor<1>, PolicyParts) {
    let scored = Scored::new(
        model,
        batch.observations(device),
        batch.actions.clone(),
        device,
    );
    let new_log_probs = scored.log_probs.clone();
    let entropy = scored.entropy();

    let log_ratio = new_log_probs - batch.column(&batch.old_log_probs, device);
    let ratio = log_ratio.clone().exp();
    let log_ratio_values = to_vec(log_ratio);

    let eps = config.clip_coef as f32;
    let adv = batch.column(&batch.advantages, device);
    let pg_loss1 = adv.clone().neg() * ratio.clone();
    let pg_loss2 = adv.neg() * ratio.clamp(1.0 - eps, 1.0 + eps);
    let policy_loss = pg_loss1.max_pair(pg_loss2).mean();

    let mut term = policy_loss.clone() - entropy.clone().mul_scalar(config.ent_coef);
    if value_warmup {
        // Weight 0 rather than left out: a branch left out of the backward pass is never freed
        // by Burn's autodiff (measured: memory grew and each update slowed several-fold).
        term = term.mul_scalar(0.0);
    }
    (
        term,
        PolicyParts {
            policy_loss,
            entropy,
            log_ratio: log_ratio_values,
        },
    )
}

/// c_v·L_V and L_V: the value loss clipped around the rollout's values, ½·max((V − R)²,
/// (V_clip − R)²) averaged (or ½·(V − R)² averaged without clipping).
fn value_term(
    model: &ActorCritic,
    batch: &Minibatch,
    config: &PpoConfig,
    device: &Device,
) -> (Tensor<1>, Tensor<1>) {
    let eps = config.clip_coef as f32;
    let new_values = model.value(batch.observations(device));
    let returns = batch.column(&batch.returns, device);
    let value_loss = if config.clip_vloss {
        let old_values = batch.column(&batch.old_values, device);
        let unclipped = (new_values.clone() - returns.clone()).square();
        let clipped = old_values.clone() + (new_values - old_values).clamp(-eps, eps);
        let clipped = (clipped - returns).square();
        unclipped.max_pair(clipped).mean().mul_scalar(0.5)
    } else {
        (new_values - returns).square().mean().mul_scalar(0.5)
    };
    (value_loss.clone().mul_scalar(config.vf_coef), value_loss)
}

/// Moves each parameter's gradient, from whichever half holds it, into one set.
struct Collect<'a> {
    halves: [Gradients; 2],
    into: &'a mut GradientsParams,
}

impl ModuleVisitor for Collect<'_> {
    fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
        if !param.is_require_grad() {
            return;
        }
        let value = param.val();
        if let Some(grad) = self
            .halves
            .iter_mut()
            .find_map(|half| value.grad_remove(half))
        {
            self.into.register(param.id, grad);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use knotfly_policies::NetworkConfig;
    use knotfly_policies::network::ActionDistribution;

    fn batch(rows: usize, observation_dim: usize, actions: Vec<f32>) -> Minibatch {
        let wave = |n: usize, k: f32| (0..n).map(|i| (i as f32 * k).sin()).collect::<Vec<_>>();
        Minibatch {
            rows,
            observation_dim,
            observations: wave(rows * observation_dim, 0.37),
            actions,
            old_log_probs: wave(rows, 0.91).iter().map(|x| x - 1.5).collect(),
            old_values: wave(rows, 0.53),
            returns: wave(rows, 0.29).iter().map(|x| 2.0 * x).collect(),
            advantages: wave(rows, 0.71),
        }
    }

    /// Every parameter's gradient, as bits, in the module's order.
    fn bits(model: &ActorCritic, grads: &GradientsParams) -> Vec<Vec<u32>> {
        struct Bits<'a>(&'a GradientsParams, Vec<Vec<u32>>);
        impl ModuleVisitor for Bits<'_> {
            fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
                let grad = self.0.get::<D>(param.id).map(|g| {
                    let values = g.into_data().try_to_vec::<f32>().unwrap_or_default();
                    values.iter().map(|v| v.to_bits()).collect()
                });
                self.1.push(grad.unwrap_or_default());
            }
        }
        let mut visitor = Bits(grads, Vec::new());
        model.visit(&mut visitor);
        visitor.1
    }

    /// The halves' gradients against one backward pass of their sum, bit for bit, for each
    /// distribution, with and without value clipping and in a value warm-up.
    #[test]
    fn halves_match_one_backward_pass_of_the_sum() {
        let device = Device::flex().autodiff();
        let rows = 16;
        let continuous: Vec<f32> = (0..rows * 2).map(|i| (i as f32 * 0.43).cos()).collect();
        let discrete: Vec<f32> = (0..rows).map(|i| (i % 3) as f32).collect();
        let cases = [
            (NetworkConfig::cleanrl(4, 2), continuous.clone()),
            (
                NetworkConfig {
                    distribution: ActionDistribution::StateDependent,
                    ..NetworkConfig::cleanrl(4, 2)
                },
                continuous,
            ),
            (NetworkConfig::categorical(4, 3), discrete),
        ];
        for (network, actions) in cases {
            let model = ActorCritic::new(&network, 11, &device).expect("network");
            let batch = batch(rows, 4, actions);
            for (clip_vloss, value_warmup) in [(true, false), (false, false), (true, true)] {
                let config = PpoConfig {
                    clip_vloss,
                    ent_coef: 0.01,
                    ..PpoConfig::default()
                };
                let (halves, figures) = gradients(&model, &batch, &config, value_warmup, &device);
                let (policy, parts) = policy_term(&model, &batch, &config, value_warmup, &device);
                let (value, value_loss) = value_term(&model, &batch, &config, &device);
                let sum = GradientsParams::from_grads((policy + value).backward(), &model);
                let (ours, reference) = (bits(&model, &halves), bits(&model, &sum));
                assert_eq!(ours.len(), reference.len());
                assert!(
                    ours.iter().all(|g| !g.is_empty()),
                    "a parameter has no gradient"
                );
                assert_eq!(ours, reference, "{:?}", network.distribution);
                assert_eq!(
                    figures.policy.policy_loss.to_bits(),
                    parts.policy_loss.into_scalar::<f32>().to_bits()
                );
                assert_eq!(
                    figures.value_loss.to_bits(),
                    value_loss.into_scalar::<f32>().to_bits()
                );
            }
        }
    }
}
