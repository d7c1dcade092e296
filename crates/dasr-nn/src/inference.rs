//! Tape-free forward passes of both networks, for inference: a network is compiled once
//! ([`CompiledDenoiser`], [`CompiledSamplingMap`]) and then runs on plain `&[f32]` buffers,
//! without the taped ops' bookkeeping (no parameter copy per pass, no gradient cells, no
//! saved softmax weights, no dfdx tensors but the sampling map's one-channel tail).
//!
//! At [`Precision::Fp32`] every value is computed by the very functions the taped ops use
//! (`kernel_row`, `blend`, the convolutions, the preprocessing), in the same order, so a
//! compiled network's output equals [`Denoiser::denoise`]'s and
//! [`SamplingMapNetwork::sampling_map`]'s taped forward bit for bit (tested). At
//! [`Precision::Bf16`] the 3x3 convolutions multiply in bfloat16 and add in f32
//! (`conv_bf16.rs`), where the CPU has AVX-512 BF16; elsewhere, or with
//! `DASR_NO_BF16` set, it runs the f32 path and says so once in the log.
//!
//! **Does not know** how buffers were rendered, nor self-ensembles or tiling (the `dasr`
//! crate's): one call, one batch of whole images.

use std::sync::Arc;

use rayon::prelude::*;

use crate::architecture::{layers_of, Architecture, LEVELS, SIZE_MULTIPLE};
use crate::conv::{conv3x3_forward, ConvShape, Nonlinearity};
use crate::conv_direct::Part;
use crate::error::{NnError, Result};
use crate::kernel_prediction::{
    avg_pool2x2_planes, blend, bound_by_footprint, demodulate_planes, kernel_row, remodulated,
    remodulated_with_emission, seen_emission, without_emission, KernelOutput, Pyramid,
};
use crate::networks::{Denoiser, SamplingMapNetwork, LOGIT_SMOOTHING};
use crate::padding::copy_window;
use crate::pool::max_pool2x2_forward;
use crate::preprocess::{InputNormalisation, CHANNELS};
use crate::sampling_map::{normalise_logits, SamplingMap, SamplingMapConfig};

/// The arithmetic of a compiled network's 3x3 convolutions.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Precision {
    /// f32 products and sums: the taped forward's values bit for bit.
    #[default]
    Fp32,
    /// bfloat16 products (inputs and weights rounded to nearest even), f32 sums, with the
    /// AVX-512 BF16 dot-product instruction; f32 where the CPU lacks it.
    Bf16,
}

impl Precision {
    /// The precision this CPU runs when asked for `self`: [`Precision::Bf16`] only with
    /// AVX-512 BF16 and without `DASR_NO_BF16`.
    pub fn effective(self) -> Precision {
        match self {
            Precision::Bf16 if crate::conv_bf16::available() => Precision::Bf16,
            Precision::Bf16 => {
                static SAID: std::sync::Once = std::sync::Once::new();
                SAID.call_once(|| tracing::info!("bf16 inference asked for, but this CPU (or DASR_NO_BF16) runs f32"));
                Precision::Fp32
            }
            Precision::Fp32 => Precision::Fp32,
        }
    }
}

/// One 3x3 conv layer's parameters, ready to run.
#[derive(Clone, Debug)]
struct Conv {
    cin: usize,
    cout: usize,
    weight: Vec<f32>,
    /// `weight` packed for the f32 direct kernel, once.
    packed: Vec<f32>,
    bias: Vec<f32>,
    /// Weights packed for the bf16 kernel (at [`Precision::Bf16`] only).
    bf16: Option<crate::conv_bf16::PackedWeights>,
}

impl Conv {
    fn run(&self, x: &[f32], n: usize, h: usize, w: usize, act: Nonlinearity) -> Vec<f32> {
        self.run_parts(&[Part { data: x, channels: self.cin, upsampled: false }], n, h, w, act)
    }

    /// The conv of the concatenated `parts` (`h x w`, or half that for an upsampled part).
    fn run_parts(&self, parts: &[Part], n: usize, h: usize, w: usize, act: Nonlinearity) -> Vec<f32> {
        let s = ConvShape { n, cin: self.cin, cout: self.cout, h, w };
        let mut out = vec![0.0f32; n * self.cout * h * w];
        match (&self.bf16, crate::conv_direct::isa()) {
            (Some(p), _) if crate::conv_bf16::use_for(&s) => {
                crate::conv_bf16::forward_parts(parts, s, p, &self.bias, act, &mut out)
            }
            (_, Some(isa)) if crate::conv_direct::use_for(&s) => {
                crate::conv_direct::forward_parts(isa, parts, s, &self.packed, Some(&self.bias), act, &mut out, false)
            }
            _ => {
                // the portable path takes one buffer: the parts concatenated
                let mut x = Vec::with_capacity(n * self.cin * h * w);
                let mut tmp = Vec::new();
                for img in 0..n {
                    for ci in 0..self.cin {
                        for y in 0..h {
                            x.extend_from_slice(crate::conv_direct::channel_row(parts, img, ci, y, h, w, &mut tmp));
                        }
                    }
                }
                conv3x3_forward(&x, s, &self.weight, Some(&self.bias), act, &mut out, false)
            }
        }
        out
    }
}

/// A U-Net's parameters, unpacked per layer: what both compiled networks run.
#[derive(Clone, Debug)]
pub struct CompiledUNet {
    name: &'static str,
    convs: Vec<Conv>,
    inp: usize,
    act: Nonlinearity,
    kernels: Option<KernelOutput>,
    precision: Precision,
}

impl CompiledUNet {
    /// Compiles `params` laid out as architecture `A`'s ([`layers_of`]), for `precision`
    /// (as this CPU can run it: [`Precision::effective`]).
    pub fn new<A: Architecture>(params: &[f32], precision: Precision) -> Result<Self> {
        let layers = layers_of::<A>();
        let precision = precision.effective();
        let mut convs = Vec::with_capacity(layers.len());
        for l in &layers {
            let (wo, bo) = (l.weight_offset, l.bias_offset);
            if wo + l.weight_len() > params.len() || bo + l.cout > params.len() {
                return Err(NnError::invalid(&l.name, "parameter offsets outside the parameter vector"));
            }
            let weight = params[wo..wo + l.weight_len()].to_vec();
            let bf16 = (precision == Precision::Bf16).then(|| crate::conv_bf16::pack(&weight, l.cin, l.cout));
            let packed = crate::conv_direct::pack_weights(&weight, l.cin, l.cout);
            convs.push(Conv { cin: l.cin, cout: l.cout, weight, packed, bias: params[bo..bo + l.cout].to_vec(), bf16 });
        }
        Ok(Self { name: A::NAME, convs, inp: A::IN, act: A::ACTIVATION, kernels: A::KERNELS, precision })
    }

    /// The precision it runs at.
    pub fn precision(&self) -> Precision {
        self.precision
    }

    /// The same network at another precision (as this CPU can run it).
    pub fn with_precision(&self, precision: Precision) -> CompiledUNet {
        let precision = precision.effective();
        let convs = self
            .convs
            .iter()
            .map(|c| Conv {
                bf16: (precision == Precision::Bf16).then(|| crate::conv_bf16::pack(&c.weight, c.cin, c.cout)),
                ..c.clone()
            })
            .collect();
        CompiledUNet { convs, precision, ..self.clone() }
    }

    /// The network on an input already padded to a multiple of [`SIZE_MULTIPLE`]
    /// (`n x IN x ph x pw`): `[output]` for direct prediction, the kernel heads (level 0
    /// first, head j at `ph / 2^j x pw / 2^j`) for kernel prediction. Mirrors
    /// `UNet::forward_padded` layer for layer.
    fn forward_padded(&self, x: Vec<f32>, n: usize, ph: usize, pw: usize) -> Vec<Vec<f32>> {
        let act = self.act;
        let (mut h, mut w) = (ph, pw);
        let mut f = x;
        let mut li = 0;
        let mut skips: Vec<(Vec<f32>, usize)> = Vec::with_capacity(LEVELS);
        for _ in 0..LEVELS {
            f = self.convs[li].run(&f, n, h, w, act);
            f = self.convs[li + 1].run(&f, n, h, w, act);
            let c = self.convs[li + 1].cout;
            li += 2;
            let mut pooled = vec![0.0f32; n * c * (h / 2) * (w / 2)];
            let mut arg = vec![0u8; pooled.len()];
            max_pool2x2_forward(&f, n * c, h, w, &mut pooled, &mut arg);
            skips.push((f, c));
            f = pooled;
            (h, w) = (h / 2, w / 2);
        }
        f = self.convs[li].run(&f, n, h, w, act);
        f = self.convs[li + 1].run(&f, n, h, w, act);
        let mut c = self.convs[li + 1].cout;
        li += 2;
        // the heads follow the trunk's convs (`UNet::forward_padded`)
        let trunk = 4 * LEVELS + 2;
        let mut heads = Vec::new();
        for j in (0..LEVELS).rev() {
            // each skip is freed once its decoder unit has read it
            let (skip, cs) = skips.pop().expect("one skip per level");
            debug_assert_eq!(skips.len(), j);
            // the upsampled map and the skip, concatenated: read in place by the conv
            let parts =
                [Part { data: &f, channels: c, upsampled: true }, Part { data: &skip, channels: cs, upsampled: false }];
            (h, w) = (2 * h, 2 * w);
            f = self.convs[li].run_parts(&parts, n, h, w, act);
            drop(skip);
            f = self.convs[li + 1].run(&f, n, h, w, act);
            c = self.convs[li + 1].cout;
            li += 2;
            if let Some(k) = self.kernels {
                if j == 0 {
                    heads.push(self.convs[trunk].run(&f, n, h, w, Nonlinearity::Identity));
                    heads.reverse();
                    return heads;
                } else if j < k.scales {
                    heads.push(self.convs[trunk + j].run(&f, n, h, w, Nonlinearity::Identity));
                }
            }
        }
        vec![self.convs[li].run(&f, n, h, w, Nonlinearity::Identity)]
    }
}

/// The first `k` of each image's `c` planes of `hw` values.
fn leading_planes(x: &[f32], n: usize, c: usize, k: usize, hw: usize) -> Vec<f32> {
    let mut v = Vec::with_capacity(n * k * hw);
    for i in 0..n {
        v.extend_from_slice(&x[i * c * hw..][..k * hw]);
    }
    v
}

fn padded(h: usize, w: usize) -> (usize, usize) {
    (h.div_ceil(SIZE_MULTIPLE).max(1) * SIZE_MULTIPLE, w.div_ceil(SIZE_MULTIPLE).max(1) * SIZE_MULTIPLE)
}

/// `planes` planes of `h x w` zero-padded (bottom and right) to `ph x pw`; `x` itself when
/// no padding is needed.
fn pad(x: Vec<f32>, planes: usize, h: usize, w: usize, ph: usize, pw: usize) -> Vec<f32> {
    if (ph, pw) == (h, w) {
        return x;
    }
    let mut out = vec![0.0f32; planes * ph * pw];
    copy_window(&x, h, w, &mut out, ph, pw, planes, false);
    out
}

/// The top-left `h x w` window of `planes` planes of `sh x sw`.
fn crop(x: Vec<f32>, planes: usize, sh: usize, sw: usize, h: usize, w: usize) -> Vec<f32> {
    if (sh, sw) == (h, w) {
        return x;
    }
    let mut out = vec![0.0f32; planes * h * w];
    copy_window(&x, sh, sw, &mut out, h, w, planes, false);
    out
}

/// One scale of the kernel reconstruction for `n` images: `K ⊛ r`, blended with the coarser
/// result when there is one (`crate::kernel_prediction::reconstruct_scale`'s forward, with
/// the same `kernel_row` and `blend`). `head` is `n x hc x h x w`, `r` `n x 3 x h x w`,
/// `coarse` `n x 3 x h/2 x w/2`.
#[allow(clippy::too_many_arguments)]
fn reconstruct(
    head: &[f32],
    hc: usize,
    r: &[f32],
    coarse: Option<&[f32]>,
    n: usize,
    h: usize,
    w: usize,
    size: usize,
    precision: Precision,
) -> Vec<f32> {
    let row_fn = match precision {
        Precision::Fp32 => kernel_row,
        Precision::Bf16 => crate::fast_math::kernel_row_fast,
    };
    let (hw, taps) = (h * w, size * size);
    let mut out = vec![0.0f32; n * 3 * hw];
    for i in 0..n {
        let head = &head[i * hc * hw..][..hc * hw];
        let ri = &r[i * 3 * hw..][..3 * hw];
        // rows in parallel, each into its own [3][w] block
        let mut rows = vec![0.0f32; 3 * hw];
        rows.par_chunks_mut(3 * w)
            .enumerate()
            .for_each_init(|| vec![0.0f32; taps * w], |wrow, (y, row)| row_fn(head, ri, y, h, w, size, wrow, row));
        let o = &mut out[i * 3 * hw..][..3 * hw];
        for y in 0..h {
            for c in 0..3 {
                o[c * hw + y * w..][..w].copy_from_slice(&rows[(y * 3 + c) * w..][..w]);
            }
        }
        if let Some(cd) = coarse {
            let fine = o.to_vec();
            let (oh, ow) = (h / 2, w / 2);
            blend(&head[taps * hw..][..hw], &fine, &cd[i * 3 * oh * ow..][..3 * oh * ow], h, w, o);
        }
    }
    out
}

/// A denoiser compiled for inference ([`Denoiser::compile`]).
#[derive(Clone, Debug)]
pub struct CompiledDenoiser {
    unet: Arc<CompiledUNet>,
    normalisation: InputNormalisation,
    emission_apart: bool,
}

impl CompiledDenoiser {
    /// Compiles `denoiser` for `precision`.
    pub fn new<A: Architecture>(denoiser: &Denoiser<A>, precision: Precision) -> Result<Self> {
        Ok(Self {
            unet: Arc::new(CompiledUNet::new::<A>(&denoiser.unet.params.as_vec(), precision)?),
            normalisation: denoiser.normalisation.clone(),
            emission_apart: denoiser.emission_apart,
        })
    }

    /// The same network, filtering a given emission apart or adding it back unfiltered
    /// ([`Denoiser::emission_apart`]).
    pub fn with_emission_apart(mut self, apart: bool) -> Self {
        self.emission_apart = apart;
        self
    }

    /// The architecture's name.
    pub fn architecture(&self) -> &'static str {
        self.unet.name
    }

    /// The precision it runs at.
    pub fn precision(&self) -> Precision {
        self.unet.precision
    }

    /// The same network at another precision (as this CPU can run it).
    pub fn with_precision(&self, precision: Precision) -> Self {
        Self {
            unet: Arc::new(self.unet.with_precision(precision)),
            normalisation: self.normalisation.clone(),
            emission_apart: self.emission_apart,
        }
    }

    /// Input channels: 11, or 12 with the sample count.
    pub fn input_channels(&self) -> usize {
        self.unet.inp
    }

    /// [`Denoiser::denoise_with_emission`] on raw buffers `n x IN x h x w` (`shape`):
    /// linear RGB `n x 3 x h x w`.
    pub fn denoise(&self, buffers: &[f32], shape: [usize; 4], emission: Option<&[f32]>) -> Result<Vec<f32>> {
        let [n, c, h, w] = shape;
        let hw = h * w;
        if c != self.unet.inp || buffers.len() != n * c * hw {
            return Err(NnError::shape(
                "denoiser input",
                format!("N x {} x H x W", self.unet.inp),
                &[n, c, h, w, buffers.len()],
            ));
        }
        if let Some(e) = emission {
            if e.len() != n * 3 * hw {
                return Err(NnError::shape("emission", format!("{n} x 3 x {h} x {w}"), &[e.len()]));
            }
        }
        let Some(k) = self.unet.kernels else {
            return self.denoise_direct(buffers, shape);
        };
        // the 11 buffers, and the sample-count channel beside them
        let lead: Vec<f32> = if c == CHANNELS { buffers.to_vec() } else { leading_planes(buffers, n, c, CHANNELS, hw) };
        let (demodulated, factor) = demodulate_planes(&lead, n, hw);
        drop(lead);
        let mut radiance = leading_planes(&demodulated, n, CHANNELS, 3, hw);
        if let Some(e) = emission {
            radiance.par_iter_mut().zip(e.par_iter().zip(factor.par_iter())).for_each(|(r, (&e, &f))| {
                *r = without_emission(*r, e, f);
            });
        }
        let (x, _) =
            self.normalisation.forward_planes_with(&demodulated, n, h, w, self.unet.precision == Precision::Bf16);
        drop(demodulated);
        let x = if c == CHANNELS {
            x
        } else {
            let mut v = Vec::with_capacity(n * c * hw);
            for i in 0..n {
                v.extend_from_slice(&x[i * CHANNELS * hw..][..CHANNELS * hw]);
                v.extend_from_slice(&buffers[(i * c + CHANNELS) * hw..][..(c - CHANNELS) * hw]);
            }
            v
        };
        let (ph, pw) = padded(h, w);
        let x = pad(x, n * c, h, w, ph, pw);
        let heads = self.unet.forward_padded(x, n, ph, pw);
        let prec = self.unet.precision;
        // a signal's pyramid s_0 .. s_{S-1} on the padded image, each scale filtered by its
        // kernels and blended with the coarser result: the radiance, and with the emission
        // filtered apart the emission too (the same kernels, nothing divided by the albedo)
        let filter = |signal: Vec<f32>| -> Vec<f32> {
            let mut pyramid = vec![pad(signal, n * 3, h, w, ph, pw)];
            for j in 1..k.scales {
                let (fh, fw) = (ph >> (j - 1), pw >> (j - 1));
                let finer = pyramid.last().expect("non-empty");
                let pooled = match k.pyramid {
                    Pyramid::Noisy => avg_pool2x2_planes(finer, n * 3, fh, fw),
                    Pyramid::Filtered => {
                        let f =
                            reconstruct(&heads[j - 1], k.head_channels(j - 1), finer, None, n, fh, fw, k.size, prec);
                        avg_pool2x2_planes(&f, n * 3, fh, fw)
                    }
                };
                pyramid.push(pooled);
            }
            let mut out: Option<Vec<f32>> = None;
            for (j, (head, r)) in heads.iter().zip(&pyramid).enumerate().rev() {
                let (sh, sw) = (ph >> j, pw >> j);
                out = Some(reconstruct(head, k.head_channels(j), r, out.as_deref(), n, sh, sw, k.size, prec));
            }
            crop(out.expect("at least one scale"), n * 3, ph, pw, h, w)
        };
        let out = filter(radiance);
        // with the emission filtered apart, a pixel that sees an emitter gets the filtered
        // emission, the others none (kernel_prediction::remodulate_log_with_filtered_emission)
        let filtered_emission = match emission {
            // nothing sees an emitter (a tile or an image without one): every pixel gets
            // none, so the filtering is skipped, the result the same
            Some(e) if self.emission_apart && !e.par_iter().any(|&v| v > 0.0) => Some(vec![0.0; e.len()]),
            Some(e) if self.emission_apart => {
                let mut f = filter(e.to_vec());
                f.par_iter_mut().zip(e.par_iter()).for_each(|(f, &e)| *f = seen_emission(*f, e));
                Some(f)
            }
            _ => None,
        };
        let emission = filtered_emission.as_deref().or(emission);
        // At f32, log(1 + remodulated) and back to linear, as the taped path (whose output
        // is the loss's log space) computes it, so the values equal its bit for bit; at
        // bf16 the round trip, which changes a value by an ulp at most, is left out.
        let exact = self.unet.precision == Precision::Fp32;
        let linear = |v: f32| if exact { v.ln_1p().exp_m1().max(0.0) } else { v };
        let mut v: Vec<f32> = match emission {
            Some(e) => out
                .par_iter()
                .zip(factor.par_iter().zip(e.par_iter()))
                .map(|(&v, (&f, &e))| linear(remodulated_with_emission(v, f, e)))
                .collect(),
            None => out.par_iter().zip(factor.par_iter()).map(|(&v, &f)| linear(remodulated(v, f))).collect(),
        };
        let colour = leading_planes(buffers, n, c, 3, hw);
        bound_by_footprint(&mut v, &colour, [n, 3, h, w], k.footprint_radius())?;
        Ok(v)
    }

    /// A direct-prediction denoiser: the U-Net's log colour, back to linear.
    fn denoise_direct(&self, buffers: &[f32], [n, c, h, w]: [usize; 4]) -> Result<Vec<f32>> {
        let (x, _) = self.normalisation.forward_planes_with(buffers, n, h, w, self.unet.precision == Precision::Bf16);
        let (ph, pw) = padded(h, w);
        let y = self.unet.forward_padded(pad(x, n * c, h, w, ph, pw), n, ph, pw).pop().expect("one output");
        let y = crop(y, n * 3, ph, pw, h, w);
        Ok(y.into_par_iter().map(|v| v.exp_m1().max(0.0)).collect())
    }
}

/// A sampling-map network compiled for inference ([`SamplingMapNetwork::compile`]).
#[derive(Clone, Debug)]
pub struct CompiledSamplingMap {
    unet: Arc<CompiledUNet>,
    normalisation: InputNormalisation,
    /// The network runs on blocks of `scale x scale` pixels ([`crate::map_resolution`]).
    scale: usize,
    /// Images above `core x core` run in tiles with `overlap` pixels of context.
    tiling: Option<(usize, usize)>,
}

impl CompiledSamplingMap {
    /// Compiles `network` for `precision`.
    pub fn new<A: Architecture>(network: &SamplingMapNetwork<A>, precision: Precision) -> Result<Self> {
        Ok(Self {
            unet: Arc::new(CompiledUNet::new::<A>(&network.unet.params.as_vec(), precision)?),
            normalisation: network.normalisation.clone(),
            scale: 1,
            tiling: None,
        })
    }

    /// The architecture's name.
    pub fn architecture(&self) -> &'static str {
        self.unet.name
    }

    /// The precision it runs at.
    pub fn precision(&self) -> Precision {
        self.unet.precision
    }

    /// The same network at another precision (as this CPU can run it).
    pub fn with_precision(&self, precision: Precision) -> Self {
        Self { unet: Arc::new(self.unet.with_precision(precision)), ..self.clone() }
    }

    /// The block side the network runs at (1: every pixel).
    pub fn scale(&self) -> usize {
        self.scale
    }

    /// The same network run on the buffers averaged over blocks of `scale x scale` pixels,
    /// its output interpolated back to every pixel ([`crate::map_resolution`]); `scale`
    /// from 1 to 8.
    pub fn with_scale(&self, scale: usize) -> Result<Self> {
        if !(1..=8).contains(&scale) {
            return Err(NnError::invalid("sampling-map scale", format!("must be 1 to 8, got {scale}")));
        }
        Ok(Self { scale, ..self.clone() })
    }

    /// [`SamplingMapNetwork::logits`] of raw 1-spp buffers `n x 11 x h x w`: `n x h x w`.
    pub fn logits(&self, buffers: &[f32], [n, c, h, w]: [usize; 4]) -> Result<Vec<f32>> {
        if c != CHANNELS || buffers.len() != n * c * h * w {
            return Err(NnError::shape(
                "sampling-map input",
                format!("N x {CHANNELS} x H x W"),
                &[n, c, h, w, buffers.len()],
            ));
        }
        if self.scale == 1 {
            return self.logits_of_blocks(buffers.to_vec(), n, h, w);
        }
        let coarse = crate::map_resolution::block_average(buffers, n * c, h, w, self.scale);
        self.logits_of_blocks(coarse, n, h, w)
    }

    /// [`CompiledSamplingMap::logits`] of an input whose plane `p` (of `n x 11`) holds
    /// `value(p, i)` at pixel `i` (row-major, `h x w`), read block by block as the network's
    /// scale needs and never held at full resolution: a renderer's sums go straight to the
    /// network's coarse input. Bit for bit [`CompiledSamplingMap::logits`] of the planes
    /// written out.
    pub fn logits_with(&self, [n, h, w]: [usize; 3], value: impl Fn(usize, usize) -> f32 + Sync) -> Result<Vec<f32>> {
        let coarse = crate::map_resolution::block_average_with(n * CHANNELS, h, w, self.scale, value);
        self.logits_of_blocks(coarse, n, h, w)
    }

    /// The logits (`n x h x w`) of the block means `input` (`n x 11 x ceil(h / scale) x
    /// ceil(w / scale)`) of an `h x w` film's buffers, preprocessed in place (one copy of the
    /// input at a time, whatever the film's size).
    fn logits_of_blocks(&self, mut x: Vec<f32>, n: usize, h: usize, w: usize) -> Result<Vec<f32>> {
        let s = self.scale;
        let (hs, ws) = (h.div_ceil(s), w.div_ceil(s));
        // the per-image statistics (exposure, median depth) of the whole image, tiled or not
        self.normalisation.forward_planes_in_place(&mut x, n, hs, ws, self.unet.precision == Precision::Bf16);
        let u = match self.tiling {
            Some((core, overlap)) if hs * ws > core.saturating_mul(core) => {
                self.unet_tiled(&x, n, hs, ws, core, overlap)
            }
            _ => self.unet_whole(x, n, hs, ws),
        };
        let u = if s == 1 { u } else { crate::map_resolution::upsample_bilinear(&u, n, hs, ws, h, w, s) };
        crate::networks::bounded_logits_planes(u, n, h, w, LOGIT_SMOOTHING)
    }

    /// The U-Net's output (`n x h x w`) on a preprocessed input, whole.
    fn unet_whole(&self, x: Vec<f32>, n: usize, h: usize, w: usize) -> Vec<f32> {
        let (ph, pw) = padded(h, w);
        let u = self.unet.forward_padded(pad(x, n * CHANNELS, h, w, ph, pw), n, ph, pw).pop().expect("one output");
        crop(u, n, ph, pw, h, w)
    }

    /// [`CompiledSamplingMap::unet_whole`] core by core (`core x core` pixels, each run with
    /// `overlap` pixels of its neighbours and only its core kept), one tile after another.
    fn unet_tiled(&self, x: &[f32], n: usize, h: usize, w: usize, core: usize, overlap: usize) -> Vec<f32> {
        let mut u = vec![0.0f32; n * h * w];
        for i in 0..n {
            let img = &x[i * CHANNELS * h * w..][..CHANNELS * h * w];
            for y0 in (0..h).step_by(core) {
                for x0 in (0..w).step_by(core) {
                    let (x1, y1) = ((x0 + core).min(w), (y0 + core).min(h));
                    let (ex0, ey0) = (x0.saturating_sub(overlap), y0.saturating_sub(overlap));
                    let (ex1, ey1) = ((x1 + overlap).min(w), (y1 + overlap).min(h));
                    let (ew, eh) = (ex1 - ex0, ey1 - ey0);
                    let mut tile = Vec::with_capacity(CHANNELS * ew * eh);
                    for plane in img.chunks(h * w) {
                        for y in ey0..ey1 {
                            tile.extend_from_slice(&plane[y * w + ex0..y * w + ex1]);
                        }
                    }
                    let t = self.unet_whole(tile, 1, eh, ew);
                    for y in y0..y1 {
                        u[i * h * w + y * w + x0..][..x1 - x0]
                            .copy_from_slice(&t[(y - ey0) * ew + (x0 - ex0)..][..x1 - x0]);
                    }
                }
            }
        }
        u
    }

    /// The same network run in tiles on images larger than `core x core` pixels (at its
    /// block scale): cores with `overlap` pixels of context, each run alone, so that memory
    /// stays bounded; the blur, the centring and Eq. 1 still see the whole image. `None`
    /// (the default) runs every image whole.
    pub fn with_tiling(&self, tiling: Option<(usize, usize)>) -> Self {
        Self { tiling: tiling.map(|(c, o)| (c.max(32), o)), ..self.clone() }
    }

    /// [`SamplingMapNetwork::sampling_map`]: the integer map of additional samples (Eq. 1).
    pub fn sampling_map(&self, buffers: &[f32], shape: [usize; 4], cfg: &SamplingMapConfig) -> Result<SamplingMap> {
        let [n, _, h, w] = shape;
        normalise_logits(&self.logits(buffers, shape)?, [n, h, w], cfg)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::architecture::{
        CpuCascadeKernelDenoiser, CpuDenoiser, CpuKernelSpp5Denoiser, CpuKernelSppDenoiser, CpuSamplingMap,
    };
    use crate::feature_map::testing::values;
    use crate::feature_map::Tensor4;
    use crate::preprocess::{ColourEncoding, DepthEncoding};
    use crate::unet::GradientFlow;
    use dfdx::prelude::*;

    /// Plausible raw buffers: positive colour and albedo, depth > 0, visibility in [0, 1].
    fn buffers(n: usize, c: usize, h: usize, w: usize, seed: u64) -> Vec<f32> {
        let hw = h * w;
        let mut v: Vec<f32> = values(n * c * hw, seed).iter().map(|v| v.abs() * 2.0).collect();
        for i in 0..n {
            for k in 3..6 {
                for a in &mut v[(i * c + k) * hw..][..hw] {
                    *a = a.min(1.0) * 0.9;
                }
            }
            if c > CHANNELS {
                v[(i * c + CHANNELS) * hw..][..hw].iter_mut().enumerate().for_each(|(p, s)| *s = (p % 5) as f32 / 6.0);
            }
        }
        v
    }

    fn norm() -> InputNormalisation {
        InputNormalisation {
            mean: [0.3, 0.3, 0.3, 0.0, 0.1, 0.2, 0.5],
            std: [0.2, 0.25, 0.3, 0.6, 0.6, 0.6, 0.4],
            depth: DepthEncoding::RelativeLog1p,
            colour: ColourEncoding::Exposure,
        }
    }

    fn same_as_taped<A: Architecture>(seed: u64, emission: bool) {
        same_as_taped_with::<A>(seed, emission, false)
    }

    fn same_as_taped_with<A: Architecture>(seed: u64, emission: bool, apart: bool) {
        same_as_taped_lit::<A>(seed, emission, apart, 5.0)
    }

    /// `lit` scales the emission of every eleventh value (0: planes of emission, none seen).
    fn same_as_taped_lit<A: Architecture>(seed: u64, emission: bool, apart: bool, lit: f32) {
        same_as_taped_in_rows::<A>(seed, emission, apart, lit, 0..usize::MAX)
    }

    /// ... and only in the rows `rows` of each image (the others see no emitter).
    fn same_as_taped_in_rows<A: Architecture>(
        seed: u64,
        emission: bool,
        apart: bool,
        lit: f32,
        rows: std::ops::Range<usize>,
    ) {
        let dev = Cpu::default();
        let d = Denoiser::<A>::new(&dev, seed, norm()).unwrap().with_emission_apart(apart);
        let (n, h, w) = (2, 37, 45);
        let x = buffers(n, A::IN, h, w, seed + 1);
        let e: Option<Vec<f32>> = emission.then(|| {
            values(n * 3 * h * w, 7)
                .iter()
                .enumerate()
                .map(|(i, v)| if i % 11 == 0 && rows.contains(&((i / w) % h)) { v.abs() * lit } else { 0.0 })
                .collect()
        });
        let t: Tensor4 = dev.tensor_from_vec(x.clone(), (n, A::IN, h, w));
        let taped = d.denoise_taped(&t, e.as_deref()).unwrap().as_vec();
        let compiled = d.compile(Precision::Fp32).unwrap().denoise(&x, [n, A::IN, h, w], e.as_deref()).unwrap();
        assert_eq!(compiled.len(), taped.len());
        let differ = compiled.iter().zip(&taped).filter(|(a, b)| a.to_bits() != b.to_bits()).count();
        assert_eq!(differ, 0, "{}: {differ} values differ from the taped forward", A::NAME);
    }

    #[test]
    fn compiled_denoisers_equal_the_taped_forward_bit_for_bit() {
        same_as_taped::<CpuKernelSppDenoiser>(3, false);
        same_as_taped::<CpuKernelSppDenoiser>(4, true);
        same_as_taped_with::<CpuKernelSppDenoiser>(4, true, true);
        same_as_taped_with::<CpuCascadeKernelDenoiser>(8, true, true);
        // an image whose emission planes see no emitter: the filtering apart is skipped
        same_as_taped_lit::<CpuKernelSppDenoiser>(10, true, true, 0.0);
        // emitters in a few rows, with four and five scales and either pyramid
        same_as_taped_in_rows::<CpuKernelSppDenoiser>(11, true, true, 5.0, 9..12);
        same_as_taped_in_rows::<CpuKernelSpp5Denoiser>(12, true, true, 5.0, 30..31);
        same_as_taped_in_rows::<CpuCascadeKernelDenoiser>(13, true, true, 5.0, 0..2);
        same_as_taped::<CpuCascadeKernelDenoiser>(5, false);
        same_as_taped::<CpuDenoiser>(6, false);
    }

    #[test]
    fn compiled_sampling_map_equals_the_taped_forward_bit_for_bit() {
        let dev = Cpu::default();
        let net = SamplingMapNetwork::<CpuSamplingMap>::new(&dev, 9, norm()).unwrap();
        let (n, h, w) = (2, 33, 40);
        let x = buffers(n, CHANNELS, h, w, 12);
        let t: Tensor4 = dev.tensor_from_vec(x.clone(), (n, CHANNELS, h, w));
        let taped = net.logits(t, GradientFlow::PARAMS).unwrap().as_vec();
        let compiled = net.compile(Precision::Fp32).unwrap().logits(&x, [n, CHANNELS, h, w]).unwrap();
        assert!(compiled.iter().zip(&taped).all(|(a, b)| a.to_bits() == b.to_bits()));
    }

    #[test]
    fn compiled_sampling_map_on_blocks_equals_the_taped_forward_bit_for_bit() {
        let dev = Cpu::default();
        let net = SamplingMapNetwork::<CpuSamplingMap>::new(&dev, 19, norm()).unwrap();
        let (n, h, w) = (1, 45, 70);
        let x = buffers(n, CHANNELS, h, w, 20);
        let t: Tensor4 = dev.tensor_from_vec(x.clone(), (n, CHANNELS, h, w));
        for scale in [2, 3] {
            let taped = net.logits_at_scale(t.clone(), GradientFlow::PARAMS, scale).unwrap().as_vec();
            let compiled = net
                .compile(Precision::Fp32)
                .unwrap()
                .with_scale(scale)
                .unwrap()
                .logits(&x, [n, CHANNELS, h, w])
                .unwrap();
            assert!(compiled.iter().zip(&taped).all(|(a, b)| a.to_bits() == b.to_bits()), "scale {scale}");
        }
        assert!(net.logits_at_scale(t.clone(), GradientFlow::ALL, 2).is_err());
        assert!(net.logits_at_scale(t, GradientFlow::PARAMS, 9).is_err());
    }

    /// bf16 products against f32: the denoised image of a random network moves by well under
    /// a percent of its mean (the measured shipped networks' error is in `docs/study.md`).
    #[test]
    fn bf16_stays_close_to_f32() {
        let dev = Cpu::default();
        let d = Denoiser::<CpuKernelSppDenoiser>::new(&dev, 21, norm()).unwrap();
        let (n, c, h, w) = (1, CpuKernelSppDenoiser::IN, 64, 64);
        let x = buffers(n, c, h, w, 22);
        let f32_out = d.compile(Precision::Fp32).unwrap().denoise(&x, [n, c, h, w], None).unwrap();
        let compiled = d.compile(Precision::Bf16).unwrap();
        let bf = compiled.denoise(&x, [n, c, h, w], None).unwrap();
        if compiled.precision() == Precision::Fp32 {
            assert_eq!(bf, f32_out, "the fallback is the f32 path");
            return;
        }
        let mean = f32_out.iter().map(|v| *v as f64).sum::<f64>() / f32_out.len() as f64;
        let rmse =
            (f32_out.iter().zip(&bf).map(|(a, b)| ((a - b) as f64).powi(2)).sum::<f64>() / bf.len() as f64).sqrt();
        assert!(rmse < 5e-3 * mean, "bf16 rmse {rmse} against mean {mean}");
        assert!(bf.iter().all(|v| v.is_finite()));
    }

    #[test]
    fn bad_shapes_are_errors() {
        let dev = Cpu::default();
        let d = Denoiser::<CpuKernelSppDenoiser>::new(&dev, 1, norm()).unwrap().compile(Precision::Fp32).unwrap();
        assert!(d.denoise(&[0.0; 11 * 4], [1, 11, 2, 2], None).is_err());
        assert!(d.denoise(&[0.0; 12 * 4], [1, 12, 2, 2], Some(&[0.0; 3])).is_err());
        assert!(d.denoise(&[0.0; 12 * 4], [1, 12, 2, 3], None).is_err());
    }
}
