//! The two networks of the method: the sampling-map network (11 buffers -> 1 logit per
//! pixel) and the denoiser (averaged colour + 8 auxiliary channels -> RGB), each a U-Net
//! with its input preprocessing.

use std::sync::Arc;

use crate::architecture::{Architecture, PaperDenoiser, PaperSamplingMap};
use crate::concat::concat_taped;
use crate::error::{NnError, Result};
use crate::feature_map::{FeatureMap, Tensor4};
use crate::inference::{CompiledDenoiser, CompiledSamplingMap, Precision};
use crate::kernel_prediction::{
    avg_pool2x2, channel_range, colour_channels, demodulate, leading_channels, reconstruct_scale,
    remodulate_log_with_emission, remodulate_log_with_filtered_emission, remove_emission, Pyramid,
};
use crate::map_smoothing::gaussian_smooth;
use crate::padding::{crop_to, pad_to};
use crate::preprocess::{InputNormalisation, CHANNELS};
use crate::sampling_map::{SamplingMap, SamplingMapConfig};
use crate::unet::{GradientFlow, UNet};
use dfdx::prelude::*;

fn check_io<A: Architecture>(out: usize) -> Result<()> {
    // the sample-count channel (`IN = CHANNELS + 1`) only for kernel-predicting denoisers
    let spp_ok = A::IN == CHANNELS + 1 && A::KERNELS.is_some() && out == 3;
    if (A::IN != CHANNELS && !spp_ok) || A::OUT != out {
        return Err(NnError::invalid(
            A::NAME,
            format!(
                "architecture maps {} -> {}, expected {CHANNELS} -> {out} ({} -> 3 for a kernel-predicting denoiser that takes the sample count)",
                A::IN,
                A::OUT,
                CHANNELS + 1
            ),
        ));
    }
    Ok(())
}

fn run<A: Architecture, T: Tape<f32, Cpu>>(
    unet: &UNet<A>,
    norm: &InputNormalisation,
    x: Tensor4<T>,
    grads: GradientFlow,
) -> Result<Tensor4<T>> {
    let dev = x.device().clone();
    let f = FeatureMap::from_tensor(x, grads.input);
    let f = norm.apply(f)?;
    unet.forward_features(f, grads)?.into_tensor(&dev)
}

/// Bound of the sampling network's logits. The U-Net is piecewise linear, so its raw
/// output grows with the input's magnitude; unbounded, the trained network of the first
/// shipped run gave a bright pixel a logit so far above the rest that Eq. 1 handed it
/// every sample. With the bound, a pixel's share is at most e^(2 b) = e^4 ≈ 55 times
/// another's.
pub const LOGIT_BOUND: f32 = 2.0;

/// Standard deviation, in pixels, of the Gaussian blur of the sampling network's logits.
pub const LOGIT_SMOOTHING: f32 = 2.0;

/// The sampling-map network of Sec. 3: raw 1-spp buffers in, one logit per pixel out.
#[derive(Clone, Debug)]
pub struct SamplingMapNetwork<A: Architecture = PaperSamplingMap> {
    /// The U-Net (pass it to dfdx's optimiser).
    pub unet: UNet<A>,
    /// Statistics for the standardised input channels.
    pub normalisation: InputNormalisation,
}

impl<A: Architecture> SamplingMapNetwork<A> {
    /// A freshly initialised network.
    pub fn new(dev: &Cpu, seed: u64, normalisation: InputNormalisation) -> Result<Self> {
        check_io::<A>(1)?;
        normalisation.validate()?;
        Ok(Self { unet: UNet::new(dev, seed)?, normalisation })
    }

    /// Logits x for raw buffers `N x 11 x H x W` (linear colour, albedo, normal, depth,
    /// visibility), differentiable when the input carries a tape.
    /// The U-Net's output u is centred on its mean over each image and bounded to
    /// (-[`LOGIT_BOUND`], [`LOGIT_BOUND`]): `x = b * tanh((u - mean(u)) / b)`, so no pixel can
    /// take more than e^(2b) times another's share. Eq. 1 ignores a constant added to every
    /// logit, so nothing in the loss holds the mean of u in place; without the centring it
    /// drifts under Adam until every logit sits on the bound, the map is uniform and the
    /// gradient vanishes (what the second shipped run did).
    /// Before the centring, u is blurred by a Gaussian of [`LOGIT_SMOOTHING`] pixels
    /// ([`crate::map_smoothing`]), so the map is smooth on that scale.
    pub fn logits<T: Tape<f32, Cpu>>(&self, buffers: Tensor4<T>, grads: GradientFlow) -> Result<Tensor4<T>> {
        self.logits_smoothed(buffers, grads, LOGIT_SMOOTHING)
    }

    /// [`SamplingMapNetwork::logits`] with another smoothing width (0: none).
    pub fn logits_smoothed<T: Tape<f32, Cpu>>(
        &self,
        buffers: Tensor4<T>,
        grads: GradientFlow,
        sigma: f32,
    ) -> Result<Tensor4<T>> {
        bounded_logits(run(&self.unet, &self.normalisation, buffers, grads)?, sigma)
    }

    /// [`SamplingMapNetwork::logits`] of the network run on the buffers averaged over
    /// blocks of `scale x scale` pixels, its output interpolated back to every pixel before
    /// the blur ([`crate::map_resolution`]); differentiable in the parameters (the input is
    /// data: a gradient to it is refused). `scale` 1 is [`SamplingMapNetwork::logits`].
    pub fn logits_at_scale<T: Tape<f32, Cpu>>(
        &self,
        buffers: Tensor4<T>,
        grads: GradientFlow,
        scale: usize,
    ) -> Result<Tensor4<T>> {
        if scale == 1 {
            return self.logits(buffers, grads);
        }
        if !(2..=8).contains(&scale) || grads.input {
            return Err(NnError::invalid(
                "sampling-map scale",
                format!("must be 1 to 8, and the input takes no gradient at scales above 1 (got {scale})"),
            ));
        }
        let (n, c, h, w) = *buffers.shape();
        let dev = buffers.device().clone();
        let (data, tape) = buffers.split_tape();
        let coarse = crate::map_resolution::block_average(&data.as_vec(), n * c, h, w, scale);
        let x: Tensor4 = dev.try_tensor_from_vec(coarse, (n, c, h.div_ceil(scale), w.div_ceil(scale)))?;
        let u = run(&self.unet, &self.normalisation, x.put_tape(tape), grads)?;
        let u = crate::map_resolution::upsample_bilinear_tensor(u, h, w, scale)?;
        bounded_logits(u, LOGIT_SMOOTHING)
    }

    /// Inference: the integer map of additional samples (Eq. 1), by the compiled network
    /// ([`SamplingMapNetwork::compile`] at f32: the same values as the taped forward).
    pub fn sampling_map(&self, buffers: &Tensor4, cfg: &SamplingMapConfig) -> Result<SamplingMap> {
        let (n, c, h, w) = *buffers.shape();
        self.compile(Precision::Fp32)?.sampling_map(&buffers.as_vec(), [n, c, h, w], cfg)
    }

    /// The network compiled for tape-free inference ([`crate::inference`]).
    pub fn compile(&self, precision: Precision) -> Result<CompiledSamplingMap> {
        CompiledSamplingMap::new(self, precision)
    }
}

/// The sampling network's output u made logits: blurred by `sigma` pixels, centred on its
/// mean over each image and bounded ([`SamplingMapNetwork::logits`]).
pub(crate) fn bounded_logits<T: Tape<f32, Cpu>>(u: Tensor4<T>, sigma: f32) -> Result<Tensor4<T>> {
    let u = gaussian_smooth(u, sigma)?;
    let shape = *u.shape();
    let mean = u.with_empty_tape().mean::<(usize, usize), Axes2<2, 3>>().broadcast_like::<_, Axes2<2, 3>>(&shape);
    Ok(((u - mean) * (1.0 / LOGIT_BOUND)).tanh() * LOGIT_BOUND)
}

/// [`bounded_logits`] on plain planes (`n x h x w`), for inference: the same values bit for
/// bit, with one image-sized buffer beside the input instead of one per tensor op (at
/// 3840 x 2160 those were a quarter of a gigabyte).
pub(crate) fn bounded_logits_planes(u: Vec<f32>, n: usize, h: usize, w: usize, sigma: f32) -> Result<Vec<f32>> {
    use rayon::prelude::*;
    if !(sigma.is_finite() && sigma >= 0.0) {
        return Err(NnError::invalid("smoothing sigma", format!("must be finite and >= 0, got {sigma}")));
    }
    if u.len() != n * h * w {
        return Err(NnError::shape("sampling-map output", format!("{n} x 1 x {h} x {w}"), &[u.len()]));
    }
    let mut y = if sigma == 0.0 {
        u
    } else {
        crate::map_smoothing::blur(&u, n, h, w, &crate::map_smoothing::kernel(sigma), false)
    };
    // each image's mean as the tensor op computes it (its summation order)
    let dev = Cpu::default();
    let t: Tensor<(usize, usize, usize, usize), f32, Cpu> = dev.try_tensor_from_vec(y, (n, 1, h, w))?;
    let means = t.clone().mean::<(usize, usize), Axes2<2, 3>>().as_vec();
    y = t.as_vec();
    let hw = h * w;
    if hw > 0 {
        y.par_chunks_mut(hw).zip(means.par_iter()).for_each(|(img, &m)| {
            for v in img.iter_mut() {
                *v = ((*v - m) * (1.0 / LOGIT_BOUND)).tanh() * LOGIT_BOUND;
            }
        });
    }
    Ok(y)
}

/// The denoiser of Sec. 3: averaged colour and auxiliary buffers in, RGB out.
/// It works in log(1 + radiance) space; [`Denoiser::denoise`] returns linear radiance.
#[derive(Clone, Debug)]
pub struct Denoiser<A: Architecture = PaperDenoiser> {
    /// The U-Net (pass it to dfdx's optimiser).
    pub unet: UNet<A>,
    /// Statistics for the standardised input channels.
    pub normalisation: InputNormalisation,
    /// With the emission given ([`Denoiser::forward_log_with_emission`]): whether the
    /// kernels also filter it, apart from the demodulated radiance (never divided by the
    /// albedo), or each pixel's own emission is added back unfiltered.
    pub emission_apart: bool,
}

impl<A: Architecture> Denoiser<A> {
    /// A freshly initialised network.
    pub fn new(dev: &Cpu, seed: u64, normalisation: InputNormalisation) -> Result<Self> {
        check_io::<A>(3)?;
        normalisation.validate()?;
        Ok(Self { unet: UNet::new(dev, seed)?, normalisation, emission_apart: false })
    }

    /// The same network, filtering a given emission apart (`true`) or adding it back
    /// unfiltered (`false`, the default): [`Denoiser::emission_apart`].
    pub fn with_emission_apart(mut self, apart: bool) -> Self {
        self.emission_apart = apart;
        self
    }

    /// Training forward: raw buffers `N x 11 x H x W` -> log(1 + RGB) `N x 3 x H x W`
    /// (compare with [`crate::loss::denoising_loss`]). A direct architecture predicts the
    /// log colour; a kernel-predicting one ([`Architecture::KERNELS`]) filters the noisy
    /// demodulated radiance with the kernels it predicts ([`crate::kernel_prediction`]).
    pub fn forward_log<T: Tape<f32, Cpu>>(&self, buffers: Tensor4<T>, grads: GradientFlow) -> Result<Tensor4<T>> {
        self.forward_log_with_emission(buffers, grads, None)
    }

    /// [`Denoiser::forward_log`] with the emission seen directly at each pixel's first hit
    /// (`N x 3 x H x W` per-pixel means, row-major planes; no gradient) kept out of the
    /// signal the kernels filter and added back to each pixel after
    /// ([`crate::kernel_prediction::remove_emission`]). The network's own input is
    /// unchanged. A direct-prediction architecture ignores the emission.
    pub fn forward_log_with_emission<T: Tape<f32, Cpu>>(
        &self,
        buffers: Tensor4<T>,
        grads: GradientFlow,
        emission: Option<Arc<Vec<f32>>>,
    ) -> Result<Tensor4<T>> {
        let Some(k) = A::KERNELS else {
            return run(&self.unet, &self.normalisation, buffers, grads);
        };
        let dev = buffers.device().clone();
        let f = FeatureMap::from_tensor(buffers, grads.input);
        let [_, c, h, w] = f.shape();
        if c != A::IN {
            return Err(NnError::shape("denoiser input", format!("N x {} x H x W", A::IN), &f.shape()));
        }
        // with a sample-count channel: the buffers, and the channel beside them
        let (f, spp) = if A::IN == CHANNELS {
            (f, None)
        } else {
            (leading_channels(f.fork(), CHANNELS)?, Some(channel_range(f, CHANNELS, 1)?))
        };
        let (demodulated, factor) = demodulate(f)?;
        let radiance = colour_channels(demodulated.fork())?;
        let radiance = match &emission {
            Some(e) => remove_emission(radiance, e, &factor)?,
            None => radiance,
        };
        let x = self.normalisation.apply(demodulated)?;
        let x = match spp {
            Some(s) => concat_taped(x, s)?,
            None => x,
        };
        let heads = self.unet.forward_heads(x, grads)?;
        let [n, _, ph, pw] = heads[0].shape();
        // a signal's pyramid s_0 .. s_{S-1} on the padded image, each scale filtered by its
        // kernels and blended with the coarser result
        let filter = |signal: FeatureMap<T>, heads: Vec<FeatureMap<T>>| -> Result<FeatureMap<T>> {
            let mut pyramid = vec![pad_to(signal, ph, pw)?];
            for j in 1..k.scales {
                let finer = pyramid.last().expect("non-empty").fork();
                let source = match k.pyramid {
                    Pyramid::Noisy => finer,
                    // f_{j-1} alone; the blend below filters it again, beside its coarse result
                    Pyramid::Filtered => {
                        reconstruct_scale(leading_channels(heads[j - 1].fork(), k.taps())?, finer, None, k.size)?
                    }
                };
                pyramid.push(avg_pool2x2(source)?);
            }
            let mut out: Option<FeatureMap<T>> = None;
            for (head, r) in heads.into_iter().zip(pyramid).rev() {
                out = Some(reconstruct_scale(head, r, out, k.size)?);
            }
            crop_to(out.expect("at least one scale"), h, w)
        };
        // the emission filtered apart reads the same kernels: forks of the heads
        let emission_heads: Option<Vec<FeatureMap<T>>> =
            (self.emission_apart && emission.is_some()).then(|| heads.iter().map(FeatureMap::fork).collect());
        let out = filter(radiance, heads)?;
        match (emission, emission_heads) {
            (Some(e), Some(eh)) => {
                let filtered = filter(FeatureMap::constant(e.to_vec(), [n, 3, h, w])?, eh)?;
                remodulate_log_with_filtered_emission(out, factor, filtered, e)?.into_tensor(&dev)
            }
            (emission, _) => remodulate_log_with_emission(out, factor, emission)?.into_tensor(&dev),
        }
    }

    /// Inference: the denoised linear radiance, `max(exp(y) - 1, 0)`, each value at most
    /// [`crate::kernel_prediction::FOOTPRINT_ENERGY_FACTOR`] times the largest input
    /// radiance of its channel within the kernels' footprint (kernel architectures).
    pub fn denoise(&self, buffers: &Tensor4) -> Result<Tensor4> {
        self.denoise_with_emission(buffers, None)
    }

    /// [`Denoiser::denoise`] with the directly seen emission kept out of the filtered signal
    /// ([`Denoiser::forward_log_with_emission`]). Runs the compiled network
    /// ([`Denoiser::compile`] at f32: the same values as the taped forward).
    pub fn denoise_with_emission(&self, buffers: &Tensor4, emission: Option<&[f32]>) -> Result<Tensor4> {
        let (n, c, h, w) = *buffers.shape();
        let v = self.compile(Precision::Fp32)?.denoise(&buffers.as_vec(), [n, c, h, w], emission)?;
        Ok(buffers.device().try_tensor_from_vec(v, (n, 3, h, w))?)
    }

    /// The network compiled for tape-free inference ([`crate::inference`]).
    pub fn compile(&self, precision: Precision) -> Result<CompiledDenoiser> {
        CompiledDenoiser::new(self, precision)
    }

    /// [`Denoiser::denoise_with_emission`] through the taped ops (what the compiled network
    /// must equal).
    #[cfg(test)]
    pub(crate) fn denoise_taped(&self, buffers: &Tensor4, emission: Option<&[f32]>) -> Result<Tensor4> {
        use rayon::prelude::*;
        let (n, _, h, w) = *buffers.shape();
        let y = self.forward_log_with_emission(
            buffers.clone(),
            GradientFlow::PARAMS,
            emission.map(|e| Arc::new(e.to_vec())),
        )?;
        let dev = y.device().clone();
        let s = *y.shape();
        let mut v: Vec<f32> = y.as_vec().into_par_iter().map(|v| v.exp_m1().max(0.0)).collect();
        if let Some(k) = A::KERNELS {
            let input = buffers.as_vec();
            let c = input.len() / (n * h * w).max(1);
            let colour: Vec<f32> = (0..n).flat_map(|i| input[i * c * h * w..][..3 * h * w].iter().copied()).collect();
            crate::kernel_prediction::bound_by_footprint(&mut v, &colour, [n, 3, h, w], k.footprint_radius())?;
        }
        Ok(dev.try_tensor_from_vec(v, s)?)
    }
}
