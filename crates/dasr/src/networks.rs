//! The architectures a models directory may hold, chosen at load time from each weight
//! file's `architecture` metadata: [`AnyDenoiser`] and [`AnySamplingMap`] run whichever
//! network a file holds, compiled for tape-free inference at the precision the directory
//! asks for, and give it the inputs it takes (the denoisers that read the per-pixel sample
//! count get it as a 12th channel).

use std::path::Path;

use dasr_nn::{
    Architecture, CompiledDenoiser, CompiledSamplingMap, CpuCascadeKernelDenoiser, CpuDenoiser, CpuKernelDenoiser,
    CpuKernelSpp5Denoiser, CpuKernelSppDenoiser, CpuSamplingMap, CpuWideKernelSppDenoiser, Denoiser, PaperDenoiser,
    PaperSamplingMap, Precision, SamplingMapConfig, SamplingMapNetwork,
};
use dasr_simulator::PlanarImage;
use dfdx::prelude::*;

use crate::error::{DasrError, Result};
use crate::image::RgbImage;
use crate::manifest::WeightsHeader;

fn unknown(path: &Path, found: String, expected: &[&'static str]) -> DasrError {
    DasrError::UnknownArchitecture { path: path.into(), found, expected: expected.to_vec() }
}

/// A denoiser of any architecture dasr ships or has shipped, compiled for inference
/// (`dasr_nn::inference`) at the precision its directory asks for.
#[derive(Clone, Debug)]
pub struct AnyDenoiser {
    compiled: CompiledDenoiser,
}

/// The denoiser architectures a weight file may name.
const DENOISERS: [&str; 7] = [
    CpuDenoiser::NAME,
    PaperDenoiser::NAME,
    CpuKernelDenoiser::NAME,
    CpuCascadeKernelDenoiser::NAME,
    CpuKernelSppDenoiser::NAME,
    CpuWideKernelSppDenoiser::NAME,
    CpuKernelSpp5Denoiser::NAME,
];

fn compile_denoiser<A: Architecture>(path: &Path, dev: &Cpu) -> Result<CompiledDenoiser> {
    Ok(Denoiser::<A>::load(path, dev)?.0.compile(Precision::Fp32)?)
}

impl AnyDenoiser {
    /// Loads a weight file, choosing the type from its `architecture` metadata; it runs at
    /// f32 until [`AnyDenoiser::with_precision`] says otherwise.
    pub fn load(path: &Path, dev: &Cpu) -> Result<Self> {
        let arch = WeightsHeader::read(path)?.architecture;
        let compiled = match arch.as_str() {
            a if a == CpuDenoiser::NAME => compile_denoiser::<CpuDenoiser>(path, dev)?,
            a if a == PaperDenoiser::NAME => compile_denoiser::<PaperDenoiser>(path, dev)?,
            a if a == CpuKernelDenoiser::NAME => compile_denoiser::<CpuKernelDenoiser>(path, dev)?,
            a if a == CpuCascadeKernelDenoiser::NAME => compile_denoiser::<CpuCascadeKernelDenoiser>(path, dev)?,
            a if a == CpuKernelSppDenoiser::NAME => compile_denoiser::<CpuKernelSppDenoiser>(path, dev)?,
            a if a == CpuWideKernelSppDenoiser::NAME => compile_denoiser::<CpuWideKernelSppDenoiser>(path, dev)?,
            a if a == CpuKernelSpp5Denoiser::NAME => compile_denoiser::<CpuKernelSpp5Denoiser>(path, dev)?,
            _ => return Err(unknown(path, arch, &DENOISERS)),
        };
        Ok(Self { compiled })
    }

    /// The same network run at `precision` (f32 where the CPU cannot run it).
    pub fn with_precision(&self, precision: Precision) -> Self {
        Self { compiled: self.compiled.with_precision(precision) }
    }

    /// The same network filtering a given emission apart from the demodulated radiance
    /// (`true`) or adding it back unfiltered ([`dasr_nn::Denoiser::emission_apart`]).
    pub fn with_emission_apart(&self, apart: bool) -> Self {
        Self { compiled: self.compiled.clone().with_emission_apart(apart) }
    }

    /// The precision it runs at.
    pub fn precision(&self) -> Precision {
        self.compiled.precision()
    }

    /// The architecture's name.
    pub fn architecture(&self) -> &'static str {
        self.compiled.architecture()
    }

    /// Denoises one 11-channel input (averaged colour and auxiliary buffers) whose pixels
    /// hold `spp[p]` samples each (row-major; read by the denoisers that take the count).
    pub fn denoise(&self, input: &PlanarImage, spp: &[u32]) -> Result<RgbImage> {
        self.denoise_with_emission(input, spp, None)
    }

    /// [`AnyDenoiser::denoise`] with the directly seen emission (`3 x H x W` planes of
    /// per-pixel means) kept out of what the kernels filter and added back after
    /// (`dasr_nn::kernel_prediction::remove_emission`).
    pub fn denoise_with_emission(
        &self,
        input: &PlanarImage,
        spp: &[u32],
        emission: Option<&[f32]>,
    ) -> Result<RgbImage> {
        let (h, w) = (input.height as usize, input.width as usize);
        if spp.len() != h * w {
            return Err(DasrError::Shape(format!("{} sample counts for a {w}x{h} input", spp.len())));
        }
        if input.data.len() != dasr_simulator::CHANNELS * h * w {
            return Err(DasrError::Shape(format!("{} values for an 11-channel {w}x{h} input", input.data.len())));
        }
        let c = self.compiled.input_channels();
        let y = if c == dasr_simulator::CHANNELS {
            self.compiled.denoise(&input.data, [1, c, h, w], emission)?
        } else {
            // the denoisers that also take the sample count, as a 12th channel
            let data = dasr_nn::sample_count::append_spp_channel(&input.data, 1, h, w, spp)?;
            self.compiled.denoise(&data, [1, c, h, w], emission)?
        };
        let out = RgbImage::new(input.width, input.height, y)?;
        out.check_finite("denoiser output")?;
        Ok(out)
    }

    /// [`AnyDenoiser::denoise`] of an input with `spp` samples in every pixel.
    pub fn denoise_uniform(&self, input: &PlanarImage, spp: u32) -> Result<RgbImage> {
        self.denoise(input, &vec![spp; input.width as usize * input.height as usize])
    }
}

/// A sampling-map network of either architecture, compiled for inference.
#[derive(Clone, Debug)]
pub struct AnySamplingMap {
    compiled: CompiledSamplingMap,
    /// The block side it was trained at (its weight file's training profile; 1 for files
    /// written before the choice existed).
    trained_scale: usize,
}

impl AnySamplingMap {
    /// Loads a weight file, choosing the type from its `architecture` metadata; it runs at
    /// f32 until [`AnySamplingMap::with_precision`] says otherwise.
    pub fn load(path: &Path, dev: &Cpu) -> Result<Self> {
        let arch = WeightsHeader::read(path)?.architecture;
        let (compiled, training) = if arch == CpuSamplingMap::NAME {
            let (n, t) = SamplingMapNetwork::<CpuSamplingMap>::load(path, dev)?;
            (n.compile(Precision::Fp32)?, t)
        } else if arch == PaperSamplingMap::NAME {
            let (n, t) = SamplingMapNetwork::<PaperSamplingMap>::load(path, dev)?;
            (n.compile(Precision::Fp32)?, t)
        } else {
            return Err(unknown(path, arch, &[CpuSamplingMap::NAME, PaperSamplingMap::NAME]));
        };
        let trained_scale = training["profile"]["map_scale"].as_u64().unwrap_or(1) as usize;
        let compiled = compiled.with_scale(trained_scale)?;
        Ok(Self { compiled, trained_scale })
    }

    /// The block side the network was trained at, which it runs at unless told otherwise.
    pub fn trained_scale(&self) -> usize {
        self.trained_scale
    }

    /// The same network run at `precision` (f32 where the CPU cannot run it).
    pub fn with_precision(&self, precision: Precision) -> Self {
        Self { compiled: self.compiled.with_precision(precision), ..self.clone() }
    }

    /// The precision it runs at.
    pub fn precision(&self) -> Precision {
        self.compiled.precision()
    }

    /// The same network run on blocks of `scale x scale` pixels (1 to 8).
    pub fn with_scale(&self, scale: usize) -> Result<Self> {
        Ok(Self { compiled: self.compiled.with_scale(scale)?, ..self.clone() })
    }

    /// The block side the network runs at (1: every pixel).
    pub fn scale(&self) -> usize {
        self.compiled.scale()
    }

    /// The same network run in tiles as `tiling` says (its core and overlap at the network's
    /// block scale), so memory stays bounded at any size.
    pub fn with_tiling(&self, tiling: crate::Tiling) -> Self {
        let t = (tiling != crate::Tiling::NONE).then_some((tiling.core, tiling.overlap));
        Self { compiled: self.compiled.with_tiling(t), ..self.clone() }
    }

    /// The architecture's name.
    pub fn architecture(&self) -> &'static str {
        self.compiled.architecture()
    }

    /// The map of additional samples (Eq. 1) for one 1-spp input, row-major.
    pub fn sampling_map(&self, input: &PlanarImage, cfg: &SamplingMapConfig) -> Result<Vec<u32>> {
        let (h, w) = (input.height as usize, input.width as usize);
        if input.data.len() != dasr_simulator::CHANNELS * h * w {
            return Err(DasrError::Shape(format!("{} values for an 11-channel {w}x{h} input", input.data.len())));
        }
        let map = self.compiled.sampling_map(&input.data, [1, dasr_simulator::CHANNELS, h, w], cfg)?;
        Ok(map.additional)
    }

    /// [`AnySamplingMap::sampling_map`] of a render's buffers, bit for bit that of
    /// `PlanarImage::from_buffers(buffers)` without building it: the network's block means
    /// are read straight from the sums. The caller has checked the buffers are finite.
    pub fn sampling_map_of_buffers(
        &self,
        buffers: &dasr_render::RenderBuffers,
        cfg: &SamplingMapConfig,
    ) -> Result<Vec<u32>> {
        let (h, w) = (buffers.height as usize, buffers.width as usize);
        let logits = self.compiled.logits_with([1, h, w], |p, i| PlanarImage::buffer_mean(buffers, p, i))?;
        Ok(dasr_nn::normalise_logits(&logits, [1, h, w], cfg)?.additional)
    }
}
