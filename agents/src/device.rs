//! Where Burn trains: `--device cpu|wgpu|cuda`.
//!
//! * `cpu` (the default): Burn's `flex` backend, or NdArray with the `ndarray` feature
//!   ([`crate::policy::inference_device`]); training is bit-for-bit deterministic for a seed at
//!   any thread count.
//! * `wgpu`: Burn's wgpu backend on the default adapter (Vulkan, Metal, DirectX or WebGPU, as the
//!   machine offers), with the `wgpu` cargo feature.
//! * `cuda`: Burn's CUDA backend on GPU 0, with the `cuda` feature.
//!
//! The GPU backends are cargo features so that a CPU build (and CI) compiles none of them; a
//! device whose feature was not compiled in is a [`DeviceError::NotCompiled`] naming the feature.
//! On a GPU the environments, the action sampling's generator and the minibatch order stay the
//! same, but the kernels' reduction order is the GPU's, so a run is repeatable at best on the same
//! device, driver and build, and differs from the CPU run in the last bits (docs/training.md,
//! "Devices").

use burn::tensor::Device;
use std::fmt;
use std::str::FromStr;

/// The compute device PPO's network and update run on.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub enum ComputeDevice {
    #[default]
    Cpu,
    Wgpu,
    Cuda,
}

/// A device that cannot be used in this build, or an unknown device name.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum DeviceError {
    #[error("unknown device `{0}` (expected `cpu`, `wgpu` or `cuda`)")]
    Unknown(String),
    #[error(
        "device `{device}` needs the `{feature}` feature, which this build does not have: build with `cargo run --release --features {feature} --bin train -- ...`"
    )]
    NotCompiled {
        device: &'static str,
        feature: &'static str,
    },
}

impl ComputeDevice {
    pub const ALL: [ComputeDevice; 3] =
        [ComputeDevice::Cpu, ComputeDevice::Wgpu, ComputeDevice::Cuda];

    pub fn name(self) -> &'static str {
        match self {
            ComputeDevice::Cpu => "cpu",
            ComputeDevice::Wgpu => "wgpu",
            ComputeDevice::Cuda => "cuda",
        }
    }

    /// The Burn device for inference (no autodiff), or why this build cannot give it.
    pub fn burn_device(self) -> Result<Device, DeviceError> {
        match self {
            ComputeDevice::Cpu => Ok(crate::policy::inference_device()),
            ComputeDevice::Wgpu => wgpu(),
            ComputeDevice::Cuda => cuda(),
        }
    }

    /// The Burn device PPO trains on: [`Self::burn_device`] with autodiff.
    pub fn training_device(self) -> Result<Device, DeviceError> {
        Ok(self.burn_device()?.autodiff())
    }
}

#[cfg(feature = "wgpu")]
fn wgpu() -> Result<Device, DeviceError> {
    Ok(Device::wgpu(burn::tensor::DeviceKind::DefaultDevice))
}

#[cfg(not(feature = "wgpu"))]
fn wgpu() -> Result<Device, DeviceError> {
    Err(DeviceError::NotCompiled {
        device: "wgpu",
        feature: "wgpu",
    })
}

#[cfg(feature = "cuda")]
fn cuda() -> Result<Device, DeviceError> {
    Ok(Device::cuda(0))
}

#[cfg(not(feature = "cuda"))]
fn cuda() -> Result<Device, DeviceError> {
    Err(DeviceError::NotCompiled {
        device: "cuda",
        feature: "cuda",
    })
}

impl fmt::Display for ComputeDevice {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for ComputeDevice {
    type Err = DeviceError;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        ComputeDevice::ALL
            .into_iter()
            .find(|d| d.name() == s)
            .ok_or_else(|| DeviceError::Unknown(s.to_string()))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_round_trip_and_unknown_names_are_refused() {
        for d in ComputeDevice::ALL {
            assert_eq!(d.name().parse::<ComputeDevice>(), Ok(d));
        }
        assert_eq!(
            "tpu".parse::<ComputeDevice>(),
            Err(DeviceError::Unknown("tpu".into()))
        );
        assert!(ComputeDevice::Cpu.training_device().is_ok());
    }

    #[cfg(not(feature = "wgpu"))]
    #[test]
    fn a_device_not_compiled_in_names_its_feature() {
        let e = ComputeDevice::Wgpu.burn_device().unwrap_err();
        assert!(e.to_string().contains("`wgpu` feature"), "{e}");
    }
}
