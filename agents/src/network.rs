//! The actor-critic network of docs/training.md, "PPO" (CleanRL `ppo_continuous_action`, and
//! `ppo` for discrete actions), one Burn module used for training (on an autodiff device) and for
//! inference (on the plain CPU device). Its shape is [`NetworkConfig`] (in `knotfly-policies`,
//! which a checkpoint records); its parameters go to and come from a checkpoint's named tensors
//! ([`ActorCritic::named_tensors`], [`ActorCritic::from_checkpoint`]).
//!
//! * Actor: MLP obs → 64 → 64 → action mean (Gaussian) or one logit per choice (categorical),
//!   tanh hidden activations.
//! * Critic: a separate MLP of the same shape ending in one value.
//! * Gaussian only: a state-independent log standard deviation, initialised to `log_std_init`
//!   (0) and clamped to `[log_std_min, log_std_max]` ([−5, 2]) wherever it is used, so σ never
//!   underflows. With gSDE (`use_sde`) it is a `[latent_dim, action_dim]` matrix instead: the
//!   σ of each entry of the exploration matrices ([`crate::distribution::sde_std`]), clamped the
//!   same way.
//! * Orthogonal initialisation with biases 0: gain √2 for hidden layers, 0.01 for the actor's
//!   head (near-zero initial means), 1 for the critic's head. The weights are drawn from our own
//!   seeded RNG, so a seed gives the same network on every machine.
//!
//! The policy is the diagonal Gaussian π(a|s) = N(μ(s), diag σ²) of thesis §3.4 (PPO, 3.36) for a
//! box action space, the categorical softmax(ℓ(s)) for a discrete one
//! ([`knotfly_policies::network::ActionDistribution`]);
//! their closed forms are in [`crate::distribution`].

use crate::activation::tanh;
use burn::module::{Module, Param, ParamId};
use burn::nn::Linear;
use burn::tensor::{Device, Tensor, TensorData};
use knotfly_policies::checkpoint::{Checkpoint, NamedTensor};
use knotfly_policies::network::{NetworkConfig, NetworkError};
use nalgebra::DMatrix;
use rand::SeedableRng;
use rand::rngs::StdRng;
use rand_distr::{Distribution, StandardNormal};

/// A tanh MLP; the last layer is linear.
#[derive(Module, Debug)]
pub struct Mlp {
    pub layers: Vec<Linear>,
}

impl Mlp {
    pub fn forward(&self, x: Tensor<2>) -> Tensor<2> {
        self.forward_with_features(x).1
    }

    /// The last hidden layer's output (the input when there is none) and the output.
    pub fn forward_with_features(&self, x: Tensor<2>) -> (Tensor<2>, Tensor<2>) {
        let Some((head, hidden)) = self.layers.split_last() else {
            return (x.clone(), x);
        };
        let features = hidden.iter().fold(x, |x, layer| tanh(layer.forward(x)));
        (features.clone(), head.forward(features))
    }
}

/// The actor-critic of docs/training.md, "PPO".
#[derive(Module, Debug)]
pub struct ActorCritic {
    pub actor: Mlp,
    pub critic: Mlp,
    /// Unclamped log σ, one per action component; `None` for a categorical or a gSDE policy.
    pub log_std: Option<Param<Tensor<1>>>,
    /// gSDE's unclamped log σ, `[latent_dim, action_dim]`; `None` unless the policy is gSDE's.
    pub sde_log_std: Option<Param<Tensor<2>>>,
    log_std_min: f32,
    log_std_max: f32,
}

impl ActorCritic {
    /// A freshly initialised network (orthogonal weights from `seed`, zero biases).
    pub fn new(cfg: &NetworkConfig, seed: u64, device: &Device) -> Result<Self, NetworkError> {
        cfg.validate()?;
        let mut rng = StdRng::seed_from_u64(seed);
        let mut mlp = |value: bool, head_gain: f64| {
            let sizes = cfg.layer_sizes(value);
            let last = sizes.len() - 2;
            let layers = sizes
                .windows(2)
                .enumerate()
                .map(|(i, w)| {
                    let gain = if i == last {
                        head_gain
                    } else {
                        std::f64::consts::SQRT_2
                    };
                    let weight = orthogonal(w[0], w[1], gain, &mut rng);
                    linear(weight, vec![0.0; w[1]], w[0], w[1], device)
                })
                .collect();
            Mlp { layers }
        };
        let actor = mlp(false, 0.01);
        let critic = mlp(true, 1.0);
        let log_std = match cfg.log_std_shape() {
            Some(shape) => {
                let values = vec![cfg.log_std_init; shape.iter().product()];
                LogStd::from_values(values, &shape, device)
            }
            None => LogStd::None,
        };
        Ok(Self::from_parts(cfg, actor, critic, log_std))
    }

    /// Gives every parameter a fixed id by its place in the network (actor layers, critic layers,
    /// log σ), so an optimizer state saved with one instance applies to a reloaded one (resume).
    fn with_stable_ids(mut self) -> Self {
        let mut next = 0u64;
        let mut id = || {
            next += 1;
            ParamId::from(next)
        };
        for layer in self
            .actor
            .layers
            .iter_mut()
            .chain(self.critic.layers.iter_mut())
        {
            layer.weight.id = id();
            if let Some(bias) = layer.bias.as_mut() {
                bias.id = id();
            }
        }
        if let Some(log_std) = self.log_std.as_mut() {
            log_std.id = id();
        }
        if let Some(log_std) = self.sde_log_std.as_mut() {
            log_std.id = id();
        }
        self
    }

    /// Assembles a network from its parts (checkpoint loading): the Gaussian's or gSDE's
    /// `log_std`, none for a categorical policy.
    pub fn from_parts(cfg: &NetworkConfig, actor: Mlp, critic: Mlp, log_std: LogStd) -> Self {
        let (log_std, sde_log_std) = match log_std {
            LogStd::Gaussian(t) => (Some(Param::from_tensor(t)), None),
            LogStd::StateDependent(t) => (None, Some(Param::from_tensor(t))),
            LogStd::None => (None, None),
        };
        Self::with_stable_ids(Self {
            actor,
            critic,
            log_std,
            sde_log_std,
            log_std_min: cfg.log_std_min,
            log_std_max: cfg.log_std_max,
        })
    }

    /// The network's log σ parameter, whichever its distribution (for [`Self::from_parts`]).
    pub fn log_std_parts(&self) -> LogStd {
        match (&self.log_std, &self.sde_log_std) {
            (Some(p), _) => LogStd::Gaussian(p.val()),
            (None, Some(p)) => LogStd::StateDependent(p.val()),
            (None, None) => LogStd::None,
        }
    }

    /// The network a checkpoint holds, on `device`. Its tensors were validated against its
    /// [`NetworkConfig`] when it was read, so every one is there with its shape.
    pub fn from_checkpoint(checkpoint: &Checkpoint, device: &Device) -> Self {
        let cfg = &checkpoint.meta.network;
        let take = |name: String| {
            checkpoint
                .tensor(&name)
                .map(|t| t.values.clone())
                .unwrap_or_default()
        };
        let mlp = |part: &str, value: bool| Mlp {
            layers: cfg
                .layer_sizes(value)
                .windows(2)
                .enumerate()
                .map(|(i, w)| {
                    let weight = take(format!("{part}.{i}.weight"));
                    let bias = take(format!("{part}.{i}.bias"));
                    linear(weight, bias, w[0], w[1], device)
                })
                .collect(),
        };
        let log_std = match cfg.log_std_shape() {
            Some(shape) => LogStd::from_values(take("log_std".into()), &shape, device),
            None => LogStd::None,
        };
        Self::from_parts(cfg, mlp("actor", false), mlp("critic", true), log_std)
    }

    /// The parameters by their checkpoint names, in
    /// [`knotfly_policies::checkpoint::expected_tensors`] order.
    pub fn named_tensors(&self) -> Vec<NamedTensor> {
        fn values<const D: usize>(p: &Param<Tensor<D>>) -> Vec<f32> {
            p.val().into_data().try_to_vec::<f32>().unwrap_or_default()
        }
        let mut out = Vec::new();
        for (part, mlp) in [("actor", &self.actor), ("critic", &self.critic)] {
            for (i, layer) in mlp.layers.iter().enumerate() {
                out.push(NamedTensor {
                    name: format!("{part}.{i}.weight"),
                    shape: layer.weight.val().dims().to_vec(),
                    values: values(&layer.weight),
                });
                let bias = layer.bias.as_ref().map(values).unwrap_or_default();
                out.push(NamedTensor {
                    name: format!("{part}.{i}.bias"),
                    shape: vec![bias.len()],
                    values: bias,
                });
            }
        }
        // One of the two at most: the Gaussian's `[action_dim]` or gSDE's `[latent, action]`.
        let log_std = (self.log_std.as_ref())
            .map(|p| (p.val().dims().to_vec(), values(p)))
            .or_else(|| (self.sde_log_std.as_ref()).map(|p| (p.val().dims().to_vec(), values(p))));
        if let Some((shape, values)) = log_std {
            out.push(NamedTensor {
                name: "log_std".into(),
                shape,
                values,
            });
        }
        out
    }

    /// The action means, `[batch, action_dim]` (for a categorical policy: its logits).
    pub fn mean(&self, observations: Tensor<2>) -> Tensor<2> {
        self.actor.forward(observations)
    }

    /// A categorical policy's logits, `[batch, n]` (the actor's output, as [`Self::mean`]).
    pub fn logits(&self, observations: Tensor<2>) -> Tensor<2> {
        self.actor.forward(observations)
    }

    /// The actor's last hidden features z(s) (gSDE's noise is z·E) and its outputs (the means,
    /// or the logits), from one forward pass.
    pub fn features_and_mean(&self, observations: Tensor<2>) -> (Tensor<2>, Tensor<2>) {
        self.actor.forward_with_features(observations)
    }

    /// Whether the policy is categorical (it has no σ).
    pub fn is_categorical(&self) -> bool {
        self.log_std.is_none() && self.sde_log_std.is_none()
    }

    /// gSDE's log σ clamped to its bounds, `[latent_dim, action_dim]` (`None` unless the policy
    /// is gSDE's).
    pub fn clamped_sde_log_std(&self) -> Option<Tensor<2>> {
        let log_std = self.sde_log_std.as_ref()?;
        Some(log_std.val().clamp(self.log_std_min, self.log_std_max))
    }

    /// The state values, `[batch]`.
    pub fn value(&self, observations: Tensor<2>) -> Tensor<1> {
        self.critic.forward(observations).squeeze_dim::<1>(1)
    }

    /// log σ clamped to its bounds, `[action_dim]` (`None` for a categorical policy).
    pub fn clamped_log_std(&self) -> Option<Tensor<1>> {
        let log_std = self.log_std.as_ref()?;
        Some(log_std.val().clamp(self.log_std_min, self.log_std_max))
    }
}

/// A network's log σ parameter, by its distribution.
pub enum LogStd {
    /// The Gaussian's, `[action_dim]`.
    Gaussian(Tensor<1>),
    /// gSDE's, `[latent_dim, action_dim]`.
    StateDependent(Tensor<2>),
    /// A categorical policy has none.
    None,
}

impl LogStd {
    /// `values` as the parameter of `shape` (one dimension: the Gaussian's; two: gSDE's).
    fn from_values(values: Vec<f32>, shape: &[usize], device: &Device) -> Self {
        match *shape {
            [rows, cols] => Self::StateDependent(Tensor::from_data(
                TensorData::new(values, [rows, cols]),
                device,
            )),
            _ => Self::Gaussian(Tensor::from_data(
                TensorData::new(values, [shape.iter().product::<usize>()]),
                device,
            )),
        }
    }
}

/// Builds a Linear layer from row-major `[d_in, d_out]` weights (Burn's layout: y = x·W + b).
pub fn linear(
    weight: Vec<f32>,
    bias: Vec<f32>,
    d_in: usize,
    d_out: usize,
    device: &Device,
) -> Linear {
    Linear {
        weight: Param::from_tensor(Tensor::from_data(
            TensorData::new(weight, [d_in, d_out]),
            device,
        )),
        bias: Some(Param::from_tensor(Tensor::from_data(
            TensorData::new(bias, [d_out]),
            device,
        ))),
    }
}

/// A `[d_in, d_out]` matrix with orthonormal rows or columns scaled by `gain` — the transpose of
/// what PyTorch's `orthogonal_` fills into its `[d_out, d_in]` weight: QR of a Gaussian matrix,
/// with Q's columns signed by diag(R) so the result is uniformly (Haar) distributed.
fn orthogonal(d_in: usize, d_out: usize, gain: f64, rng: &mut StdRng) -> Vec<f32> {
    let (tall, short) = (d_in.max(d_out), d_in.min(d_out));
    let gaussian = DMatrix::<f64>::from_fn(tall, short, |_, _| StandardNormal.sample(rng));
    let qr = gaussian.qr();
    let (mut q, r) = (qr.q(), qr.r());
    for j in 0..short {
        if r[(j, j)] < 0.0 {
            q.column_mut(j).neg_mut();
        }
    }
    // q is tall × short with orthonormal columns; lay it out as [d_in, d_out].
    let mut w = Vec::with_capacity(d_in * d_out);
    for i in 0..d_in {
        for j in 0..d_out {
            let x = if d_in >= d_out { q[(i, j)] } else { q[(j, i)] };
            w.push((gain * x) as f32);
        }
    }
    w
}
