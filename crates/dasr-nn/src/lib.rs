//! dasr-nn: the two networks of *Deep Adaptive Sampling for Low Sample Count Rendering*
//! (Kuznetsov, Kalantari, Ramamoorthi, EGSR 2018) on dfdx 0.13, with fast CPU ops.
//!
//! **Job.** The sampling-map network (1-spp colour + albedo + normal + depth + visibility,
//! 11 channels -> one logit per pixel), the normalisation of its logits into an integer
//! map of additional samples (Eq. 1), the renderer gradient that lets the loss reach the
//! sampling map (Sec. 4.2, Eq. 8), the denoiser, the training losses and safetensors weight
//! files with checksums. The shipped denoiser ([`CpuKernelSppDenoiser`]) reads the 11
//! channels of the adaptive render plus its per-pixel sample count as a 12th
//! ([`sample_count`]), and predicts per-pixel kernels at several scales that filter the
//! albedo-demodulated radiance ([`kernel_prediction`]); the paper's direct-prediction
//! U-Nets ([`PaperDenoiser`], [`PaperSamplingMap`]) and experimental variants are here too,
//! each named by its `architecture` metadata ([`Architecture::NAME`]).
//!
//! **Inputs and outputs.** Buffers are dfdx tensors `N x 11 x H x W` of linear values
//! (any H and W); the sampling-map network returns logits `N x 1 x H x W` and
//! [`SamplingMap`]s; the denoiser returns log-space RGB for training
//! ([`Denoiser::forward_log`]) and linear radiance for use ([`Denoiser::denoise`]).
//! Parameters are one dfdx tensor per network ([`UNet::params`]) and train with dfdx's
//! optimisers (the networks implement `TensorCollection`).
//!
//! **How.** dfdx's own conv and pooling need a nightly compiler, so the data-heavy ops
//! ([`conv`], [`pool`], [`upsample`], [`concat`](mod@concat), [`padding`]) are custom, multi-threaded
//! (rayon) and deterministic: results are bit-identical on any number of threads. They
//! pass activations as [`FeatureMap`]s that carry dfdx's tape; the 3x3 conv uses AVX-512
//! direct kernels where the CPU has them and banded im2col + `gemm` elsewhere.
//!
//! **Architecture invariant.** This crate knows nothing of scenes, rays or the render
//! simulator: the renderer enters only as a closure ([`renderer_gradient::Renderer`]).
//!
//! ```
//! use dasr_nn::prelude::*;
//! use dfdx::prelude::*;
//!
//! let dev = Cpu::default();
//! let norm = InputNormalisation::default();
//! let sampler = SamplingMapNetwork::<CpuSamplingMap>::new(&dev, 1, norm.clone())?;
//! let mut denoiser = Denoiser::<CpuDenoiser>::new(&dev, 2, norm)?;
//!
//! // 1-spp buffers of a 12 x 20 image (any size works), and its converged colour.
//! let buffers: Tensor4 = dev.tensor_from_vec(vec![0.5; 11 * 12 * 20], (1, 11, 12, 20));
//! let converged: Tensor4 = dev.tensor_from_vec(vec![0.4; 3 * 12 * 20], (1, 3, 12, 20));
//!
//! // Eq. 1: three additional samples per pixel on average, exactly.
//! let map = sampler.sampling_map(&buffers, &SamplingMapConfig::default())?;
//! assert_eq!(map.additional.iter().sum::<u32>(), 3 * 12 * 20);
//!
//! // One training step of the denoiser with dfdx's Adam.
//! let mut opt = dfdx::optim::Adam::new(&denoiser.unet, AdamConfig::default());
//! let grads = denoiser.unet.alloc_grads();
//! let y = denoiser.forward_log(buffers.clone().traced(grads), GradientFlow::PARAMS)?;
//! let target: Tensor4 = dev.tensor_from_vec(to_log_space(&converged.as_vec()), (1, 3, 12, 20));
//! let loss = denoising_loss(y, &target)?;
//! let grads = loss.backward();
//! opt.update(&mut denoiser.unet, &grads).expect("all parameters have gradients");
//!
//! // Linear radiance out.
//! let rgb = denoiser.denoise(&buffers)?;
//! assert_eq!(*rgb.shape(), (1, 3, 12, 20));
//! # Ok::<(), dasr_nn::NnError>(())
//! ```
#![warn(missing_docs)]

pub mod allocator;
pub mod architecture;
pub mod concat;
pub mod conv;
mod conv_bf16;
mod conv_direct;
mod conv_gemm;
pub mod error;
mod fast_math;
pub mod feature_map;
pub mod inference;
pub mod kernel_prediction;
pub mod loss;
pub mod map_resolution;
pub mod map_smoothing;
pub mod networks;
pub mod padding;
pub(crate) mod parallel;
pub mod params;
pub mod pool;
pub mod preprocess;
pub mod renderer_gradient;
pub mod sample_count;
pub mod sampling_map;
pub mod unet;
pub mod upsample;
pub mod weights;

pub use architecture::{
    Architecture, CpuCascadeKernelDenoiser, CpuDenoiser, CpuKernelDenoiser, CpuKernelSpp5Denoiser,
    CpuKernelSppDenoiser, CpuSamplingMap, CpuWideKernelSppDenoiser, PaperDenoiser, PaperSamplingMap,
};
pub use conv::{ConvShape, Nonlinearity};
pub use error::{NnError, Result};
pub use feature_map::{FeatureMap, GradCell, Tensor4};
pub use inference::{CompiledDenoiser, CompiledSamplingMap, Precision};
pub use loss::{denoising_loss, to_log_space, weighted_denoising_loss};
pub use networks::{Denoiser, SamplingMapNetwork};
pub use preprocess::{ColourEncoding, DepthEncoding, InputNormalisation, NormalisationStatistics};
pub use renderer_gradient::{renderer_gradient, renderer_gradient_clipped, Renderer};
pub use sampling_map::{normalise_logits, sampling_map, SamplingMap, SamplingMapConfig};
pub use unet::{GradientFlow, UNet};
pub use weights::{load_weights, save_weights, warm_start_weights, WeightsMetadata};

/// Everything a training or inference program needs, in one import: the shipped
/// architectures (`CpuSamplingMap`, `CpuKernelSppDenoiser`), the paper's widths and the small
/// direct-prediction `CpuDenoiser` of tests; the experimental variants are at the crate root.
pub mod prelude {
    pub use crate::{
        denoising_loss, normalise_logits, renderer_gradient, renderer_gradient_clipped, sampling_map, to_log_space,
        weighted_denoising_loss, Architecture, CpuDenoiser, CpuKernelSppDenoiser, CpuSamplingMap, Denoiser, FeatureMap,
        GradientFlow, InputNormalisation, NnError, NormalisationStatistics, PaperDenoiser, PaperSamplingMap, Renderer,
        SamplingMap, SamplingMapConfig, SamplingMapNetwork, Tensor4, UNet,
    };
}
