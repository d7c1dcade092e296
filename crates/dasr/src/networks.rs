//! The architectures a models directory may hold, chosen at load time from each weight
//! file's `architecture` metadata: [`AnyDenoiser`] and [`AnySamplingMap`] run whichever
//! network a file holds, and give it the inputs it takes (the denoisers that read the
//! per-pixel sample count get it as a 12th channel).

use std::path::Path;

use dasr_nn::{
    Architecture, CpuCascadeKernelDenoiser, CpuDenoiser, CpuKernelDenoiser, CpuKernelSppDenoiser, CpuSamplingMap,
    CpuWideKernelSppDenoiser, Denoiser, PaperDenoiser, PaperSamplingMap, SamplingMapConfig, SamplingMapNetwork,
    Tensor4,
};
use dasr_simulator::PlanarImage;
use dfdx::prelude::*;

use crate::error::{DasrError, Result};
use crate::image::RgbImage;
use crate::manifest::WeightsHeader;

fn tensor_of(dev: &Cpu, input: &PlanarImage) -> Result<Tensor4> {
    let (h, w) = (input.height as usize, input.width as usize);
    if input.data.len() != dasr_simulator::CHANNELS * h * w {
        return Err(DasrError::Shape(format!("{} values for an 11-channel {w}x{h} input", input.data.len())));
    }
    Ok(dev.tensor_from_vec(input.data.clone(), (1, dasr_simulator::CHANNELS, h, w)))
}

fn unknown(path: &Path, found: String, expected: &[&'static str]) -> DasrError {
    DasrError::UnknownArchitecture { path: path.into(), found, expected: expected.to_vec() }
}

/// A denoiser of either architecture.
#[derive(Clone, Debug)]
pub enum AnyDenoiser {
    /// The CPU-sized network (default profile).
    Cpu(Denoiser<CpuDenoiser>),
    /// The paper's widths.
    Paper(Denoiser<PaperDenoiser>),
    /// The kernel-predicting CPU-sized network (default profile).
    CpuKernel(Denoiser<CpuKernelDenoiser>),
    /// The kernel-predicting CPU-sized network with a filtered pyramid.
    CpuCascadeKernel(Denoiser<CpuCascadeKernelDenoiser>),
    /// The kernel-predicting CPU-sized network that takes the per-pixel sample count.
    CpuKernelSpp(Denoiser<CpuKernelSppDenoiser>),
    /// [`AnyDenoiser::CpuKernelSpp`] half as wide again.
    CpuWideKernelSpp(Denoiser<CpuWideKernelSppDenoiser>),
}

impl AnyDenoiser {
    /// Loads a weight file, choosing the type from its `architecture` metadata.
    pub fn load(path: &Path, dev: &Cpu) -> Result<Self> {
        let arch = WeightsHeader::read(path)?.architecture;
        Ok(if arch == CpuDenoiser::NAME {
            AnyDenoiser::Cpu(Denoiser::load(path, dev)?.0)
        } else if arch == PaperDenoiser::NAME {
            AnyDenoiser::Paper(Denoiser::load(path, dev)?.0)
        } else if arch == CpuKernelDenoiser::NAME {
            AnyDenoiser::CpuKernel(Denoiser::load(path, dev)?.0)
        } else if arch == CpuCascadeKernelDenoiser::NAME {
            AnyDenoiser::CpuCascadeKernel(Denoiser::load(path, dev)?.0)
        } else if arch == CpuKernelSppDenoiser::NAME {
            AnyDenoiser::CpuKernelSpp(Denoiser::load(path, dev)?.0)
        } else if arch == CpuWideKernelSppDenoiser::NAME {
            AnyDenoiser::CpuWideKernelSpp(Denoiser::load(path, dev)?.0)
        } else {
            let known = [
                CpuDenoiser::NAME,
                PaperDenoiser::NAME,
                CpuKernelDenoiser::NAME,
                CpuCascadeKernelDenoiser::NAME,
                CpuKernelSppDenoiser::NAME,
                CpuWideKernelSppDenoiser::NAME,
            ];
            return Err(unknown(path, arch, &known));
        })
    }

    /// The architecture's name.
    pub fn architecture(&self) -> &'static str {
        match self {
            AnyDenoiser::Cpu(_) => CpuDenoiser::NAME,
            AnyDenoiser::Paper(_) => PaperDenoiser::NAME,
            AnyDenoiser::CpuKernel(_) => CpuKernelDenoiser::NAME,
            AnyDenoiser::CpuCascadeKernel(_) => CpuCascadeKernelDenoiser::NAME,
            AnyDenoiser::CpuKernelSpp(_) => CpuKernelSppDenoiser::NAME,
            AnyDenoiser::CpuWideKernelSpp(_) => CpuWideKernelSppDenoiser::NAME,
        }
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
        let dev = Cpu::default();
        let (h, w) = (input.height as usize, input.width as usize);
        if spp.len() != h * w {
            return Err(DasrError::Shape(format!("{} sample counts for a {w}x{h} input", spp.len())));
        }
        // the denoisers that also take the sample count, as a 12th channel
        let with_spp = || -> Result<Tensor4> {
            let data = dasr_nn::sample_count::append_spp_channel(&input.data, 1, h, w, spp)?;
            Ok(dev.tensor_from_vec(data, (1, dasr_simulator::CHANNELS + 1, h, w)))
        };
        let y = match self {
            AnyDenoiser::CpuKernelSpp(d) => d.denoise_with_emission(&with_spp()?, emission)?,
            AnyDenoiser::CpuWideKernelSpp(d) => d.denoise_with_emission(&with_spp()?, emission)?,
            // the 11-channel tensor is made only for the networks that read it alone
            AnyDenoiser::Cpu(d) => d.denoise_with_emission(&tensor_of(&dev, input)?, emission)?,
            AnyDenoiser::Paper(d) => d.denoise_with_emission(&tensor_of(&dev, input)?, emission)?,
            AnyDenoiser::CpuKernel(d) => d.denoise_with_emission(&tensor_of(&dev, input)?, emission)?,
            AnyDenoiser::CpuCascadeKernel(d) => d.denoise_with_emission(&tensor_of(&dev, input)?, emission)?,
        };
        let out = RgbImage::new(input.width, input.height, y.as_vec())?;
        out.check_finite("denoiser output")?;
        Ok(out)
    }

    /// [`AnyDenoiser::denoise`] of an input with `spp` samples in every pixel.
    pub fn denoise_uniform(&self, input: &PlanarImage, spp: u32) -> Result<RgbImage> {
        self.denoise(input, &vec![spp; input.width as usize * input.height as usize])
    }
}

/// A sampling-map network of either architecture.
#[derive(Clone, Debug)]
pub enum AnySamplingMap {
    /// The CPU-sized network (default profile).
    Cpu(SamplingMapNetwork<CpuSamplingMap>),
    /// The paper's widths.
    Paper(SamplingMapNetwork<PaperSamplingMap>),
}

impl AnySamplingMap {
    /// Loads a weight file, choosing the type from its `architecture` metadata.
    pub fn load(path: &Path, dev: &Cpu) -> Result<Self> {
        let arch = WeightsHeader::read(path)?.architecture;
        Ok(if arch == CpuSamplingMap::NAME {
            AnySamplingMap::Cpu(SamplingMapNetwork::load(path, dev)?.0)
        } else if arch == PaperSamplingMap::NAME {
            AnySamplingMap::Paper(SamplingMapNetwork::load(path, dev)?.0)
        } else {
            return Err(unknown(path, arch, &[CpuSamplingMap::NAME, PaperSamplingMap::NAME]));
        })
    }

    /// The architecture's name.
    pub fn architecture(&self) -> &'static str {
        match self {
            AnySamplingMap::Cpu(_) => CpuSamplingMap::NAME,
            AnySamplingMap::Paper(_) => PaperSamplingMap::NAME,
        }
    }

    /// The map of additional samples (Eq. 1) for one 1-spp input, row-major.
    pub fn sampling_map(&self, input: &PlanarImage, cfg: &SamplingMapConfig) -> Result<Vec<u32>> {
        let dev = Cpu::default();
        let x = tensor_of(&dev, input)?;
        let map = match self {
            AnySamplingMap::Cpu(n) => n.sampling_map(&x, cfg)?,
            AnySamplingMap::Paper(n) => n.sampling_map(&x, cfg)?,
        };
        Ok(map.additional)
    }
}
