//! The hidden layers' tanh, tanh(x) = 1 − 2/(exp(2x) + 1) with x clamped to ±[`TANH_SATURATION`]
//! first, as one Burn operation on the `flex` CPU backend.
//!
//! Written with Burn's tensor operations ([`tanh_by_operations`]), it is seven operations:
//! burn-autodiff records each one, and differentiates the chain of them (about eighteen passes
//! over every activation, forward and backward, with `exp` evaluated twice), which is most of a
//! PPO minibatch step's time (docs/performance.md, "Where an update's time goes"). On `flex`,
//! [`tanh`] computes the same chain in one pass forward and one backward, as a custom autodiff
//! operation (burn-autodiff's `Backward`, reached through `Tensor::try_into_primitive`, Burn's
//! way for backend extensions).
//!
//! **The same bits.** The fused passes do, element by element, the f32 operations that flex does
//! for the seven operations and burn-autodiff for their backward steps, in the same order:
//!
//! * forward: c = min(x, 15) then max(c, −15) (NaN passes), a = 2c, e = exp(a), p = e + 1,
//!   r = 1/p, y = −2r + 1 (flex's scalar operations: `r * -2.0`, then `+ 1.0`);
//! * backward, for the incoming gradient g: add: g; mul by −2: g·(−2); recip: ·(−(1/(p·p))), since
//!   flex's `powi(−2)` is `1/(p·p)`; add: unchanged; exp: ·e (its backward recomputes exp(a),
//!   the same e); mul by 2: ·2; the clamp: 0 where x > 15 or x < −15 (burn-autodiff's mask fills, +0).
//!
//! e = exp(a) is [`crate::exponential::exp_in_place`]: `f32::exp`'s bits, several lanes at a time.
//!
//! So a training run writes the same weights with either, which a test checks on the values and
//! gradients and the shipped policies' training commands rely on. Any other backend (NdArray, the
//! GPUs) and any other dtype take [`tanh_by_operations`].

use burn::backend::autodiff::checkpoint::base::Checkpointer;
use burn::backend::autodiff::checkpoint::strategy::NoCheckpointing;
use burn::backend::autodiff::grads::Gradients;
use burn::backend::autodiff::ops::{Backward, Ops, OpsKind, unary};
use burn::backend::flex::FlexTensor;
use burn::backend::{Autodiff, Flex};
use burn::tensor::{Tensor, TensorData};

use crate::exponential::exp_in_place;

/// Where [`tanh`] saturates: tanh(15) = 1 − 1.9·10⁻¹³, 1 in f32. Beyond x ≈ 44, exp(2x) = ∞ and
/// the unclamped chain's backward would multiply 0 by ∞ (a NaN gradient).
pub const TANH_SATURATION: f32 = 15.0;

/// tanh of every element (module docs): fused on `flex`, Burn's operations elsewhere.
pub fn tanh(x: Tensor<2>) -> Tensor<2> {
    tanh_fused(x.clone()).unwrap_or_else(|| tanh_by_operations(x))
}

/// The fused tanh, or `None` where it does not apply: a tensor on another backend than `flex`
/// (with or without autodiff), or not of f32.
pub fn tanh_fused(x: Tensor<2>) -> Option<Tensor<2>> {
    if let Ok(tensor) = x.clone().try_into_primitive::<Autodiff<Flex>>() {
        return tanh_autodiff(&tensor).map(Tensor::from_primitive::<Autodiff<Flex>>);
    }
    let tensor = x.try_into_primitive::<Flex>().ok()?;
    forward(&tensor).map(|(y, _)| Tensor::from_primitive::<Flex>(y))
}

/// tanh(x) = 1 − 2/(exp(2x) + 1) in seven of Burn's operations, any backend. exp is evaluated in
/// f32: burn-ndarray evaluates `Tensor::tanh` element by element in f64, and flex with the scalar
/// `f32::tanh`, both several times slower.
pub fn tanh_by_operations(x: Tensor<2>) -> Tensor<2> {
    (x.clamp(-TANH_SATURATION, TANH_SATURATION)
        .mul_scalar(2.0)
        .exp()
        .add_scalar(1.0)
        .recip()
        .mul_scalar(-2.0))
    .add_scalar(1.0)
}

/// The clamp, then the doubling of the chain: a = 2c, whose exponential is e.
fn clamped_double(x: f32) -> f32 {
    let c = if x > TANH_SATURATION {
        TANH_SATURATION
    } else {
        x
    };
    let c = if c < -TANH_SATURATION {
        -TANH_SATURATION
    } else {
        c
    };
    c * 2.0
}

/// The rest of the chain: y = −2/(e + 1) + 1, as flex rounds it (r = 1/p, then r·(−2), then + 1).
fn from_exponential(e: f32) -> f32 {
    (1.0 / (e + 1.0)) * -2.0 + 1.0
}

/// tanh and the exponentials e = exp(2c), as flex tensors of `x`'s shape; `None` unless `x` holds
/// f32 values.
fn forward(x: &FlexTensor) -> Option<(FlexTensor, FlexTensor)> {
    let x = x.to_contiguous();
    let values = x.as_slice::<f32>()?;
    let shape = x.layout().shape().clone();
    let mut e: Vec<f32> = values.iter().map(|&x| clamped_double(x)).collect();
    exp_in_place(&mut e);
    let y: Vec<f32> = e.iter().map(|&e| from_exponential(e)).collect();
    Some((
        FlexTensor::from_data(TensorData::new(y, shape.clone())),
        FlexTensor::from_data(TensorData::new(e, shape)),
    ))
}

/// The gradient at x of the seven operations' chain (module docs), for the gradient `grad` at
/// their output.
fn backward(x: &FlexTensor, e: &FlexTensor, grad: FlexTensor) -> FlexTensor {
    let (x, e, grad) = (x.to_contiguous(), e.to_contiguous(), grad.to_contiguous());
    let shape = grad.layout().shape().clone();
    let (Some(x), Some(e), Some(g)) = (
        x.as_slice::<f32>(),
        e.as_slice::<f32>(),
        grad.as_slice::<f32>(),
    ) else {
        // Unreachable: the forward pass ran only on f32, so its state and gradient are f32.
        return grad;
    };
    let out: Vec<f32> = (x.iter().zip(e).zip(g))
        .map(|((&x, &e), &g)| {
            let p = e + 1.0;
            let through = ((g * -2.0) * -(1.0 / (p * p))) * e * 2.0;
            // The clamp's two masks: x above the bound, and min(x, bound) below −bound. Not
            // `!range.contains(&x)`, which would also mask a NaN, which flex passes through.
            #[allow(clippy::manual_range_contains)]
            if x > TANH_SATURATION || x < -TANH_SATURATION {
                0.0
            } else {
                through
            }
        })
        .collect();
    FlexTensor::from_data(TensorData::new(out, shape))
}

/// The fused tanh as one node of burn-autodiff's graph; its state is the input and e.
#[derive(Debug)]
struct FusedTanh;

impl Backward<Flex, 1> for FusedTanh {
    type State = (FlexTensor, FlexTensor);

    fn backward(self, ops: Ops<Self::State, 1>, grads: &mut Gradients, _: &mut Checkpointer) {
        let (x, e) = ops.state;
        unary::<Flex, _>(ops.parents, ops.node, grads, |grad| backward(&x, &e, grad));
    }
}

type AutodiffFlexTensor = <Autodiff<Flex> as burn::backend::BackendTypes>::FloatTensorPrimitive;

fn tanh_autodiff(x: &AutodiffFlexTensor) -> Option<AutodiffFlexTensor> {
    let input = x.primitive().clone();
    let (y, e) = forward(&input)?;
    Some(
        match FusedTanh
            .prepare::<NoCheckpointing>([x.node()])
            .compute_bound()
            .stateful()
        {
            OpsKind::Tracked(prep) => prep.finish((input, e), y),
            OpsKind::UnTracked(prep) => prep.finish(y),
        },
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use burn::tensor::Device;

    /// Inputs across the range, both saturations, the clamp's bounds and their neighbours, huge
    /// values, zeros and a NaN.
    fn inputs() -> Vec<f32> {
        let mut xs: Vec<f32> = (0..4001).map(|i| (i as f32 - 2000.0) / 100.0).collect();
        for bound in [TANH_SATURATION, -TANH_SATURATION] {
            xs.extend([bound, bound.next_up(), bound.next_down()]);
        }
        xs.extend([
            -1e30,
            -100.0,
            -44.5,
            44.5,
            100.0,
            1e30,
            0.0,
            -0.0,
            1e-30,
            f32::NAN,
        ]);
        xs
    }

    fn bits<const D: usize>(t: Tensor<D>) -> Vec<u32> {
        let values = t.into_data().try_to_vec::<f32>().unwrap_or_default();
        values.iter().map(|v| v.to_bits()).collect()
    }

    fn tensor(values: &[f32], device: &Device) -> Tensor<2> {
        Tensor::from_data(TensorData::new(values.to_vec(), [1, values.len()]), device)
    }

    #[test]
    fn the_fused_tanh_has_the_bits_of_the_seven_operations_on_flex() {
        let device = Device::flex();
        let xs = inputs();
        let fused = tanh_fused(tensor(&xs, &device)).expect("flex takes the fused path");
        assert_eq!(bits(fused), bits(tanh_by_operations(tensor(&xs, &device))));
    }

    /// The gradient too, for an incoming gradient that differs from element to element (a
    /// weighted sum), on flex's autodiff device.
    #[test]
    fn the_fused_tanh_has_the_gradient_bits_of_the_seven_operations() {
        let device = Device::flex().autodiff();
        let xs = inputs();
        let weights: Vec<f32> = (0..xs.len())
            .map(|i| ((i * 7919) % 1000) as f32 / 250.0 - 2.0)
            .collect();
        let gradient = |fused: bool| {
            let x = tensor(&xs, &device).require_grad();
            let y = if fused {
                tanh_fused(x.clone()).expect("flex's autodiff takes the fused path")
            } else {
                tanh_by_operations(x.clone())
            };
            let y_bits = bits(y.clone());
            let grads = (y * tensor(&weights, &device)).sum().backward();
            let g = x.grad(&grads).map(bits).unwrap_or_default();
            (y_bits, g)
        };
        let (fused, chain) = (gradient(true), gradient(false));
        assert_eq!(fused.0, chain.0);
        assert_eq!(fused.1.len(), xs.len());
        assert_eq!(fused.1, chain.1);
    }

    #[test]
    fn tanh_matches_the_f64_reference_and_saturates() {
        let device = crate::policy::inference_device();
        let xs: Vec<f32> = inputs().into_iter().filter(|x| !x.is_nan()).collect();
        let ys = tanh(tensor(&xs, &device))
            .into_data()
            .try_to_vec::<f32>()
            .unwrap();
        for (x, y) in xs.iter().zip(ys) {
            let want = f64::from(*x).tanh();
            assert!(
                (f64::from(y) - want).abs() < 1e-6,
                "tanh({x}) = {y}, want {want}"
            );
        }
    }

    /// Far in saturation the gradient is 0, not NaN (exp(2x) overflows beyond x ≈ 44).
    #[test]
    fn tanh_has_a_finite_gradient_in_saturation() {
        let device = crate::policy::inference_device().autodiff();
        let xs = vec![-1e4f32, -60.0, -16.0, 0.0, 0.5, 16.0, 60.0, 1e4];
        let x = tensor(&xs, &device).require_grad();
        let grads = tanh(x.clone()).sum().backward();
        let g = x
            .grad(&grads)
            .map(|g| g.into_data().try_to_vec::<f32>().unwrap_or_default())
            .unwrap_or_default();
        assert_eq!(g.len(), xs.len());
        for (x, g) in xs.iter().zip(g) {
            let want = 1.0 - f64::from(*x).tanh().powi(2);
            assert!(
                g.is_finite() && (f64::from(g) - want).abs() < 1e-5,
                "tanh'({x}) = {g}, want {want}"
            );
        }
    }
}
