//! `InitialRender`: what every baseline sampler looks at — the initial
//! uniform render (usually 1 spp) with its auxiliary buffers and per-pixel
//! colour statistics, validated once.

use dasr_render::RenderBuffers;
use glam::Vec3;

use crate::error::{BaselineError, Result};

/// Rec. 709 luminance of linear RGB.
#[inline]
pub fn luminance(c: Vec3) -> f32 {
    0.2126 * c.x + 0.7152 * c.y + 0.0722 * c.z
}

/// Per-pixel means of the initial render, checked for NaN/Inf.
#[derive(Clone, Debug)]
pub struct InitialRender {
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// Samples per pixel of the initial render (the same at every pixel).
    pub spp: u32,
    /// Mean colour.
    pub color: Vec<Vec3>,
    /// Unbiased per-pixel sample variance of colour (zero below 2 spp).
    pub sample_variance: Vec<Vec3>,
    /// Mean albedo.
    pub albedo: Vec<Vec3>,
    /// Mean shading normal.
    pub normal: Vec<Vec3>,
    /// Mean depth.
    pub depth: Vec<f32>,
}

fn check3(buffer: &'static str, v: &[Vec3], width: u32) -> Result<()> {
    if let Some(i) = v.iter().position(|c| !c.is_finite()) {
        let bad = v[i].to_array().into_iter().find(|x| !x.is_finite()).unwrap_or(f32::NAN);
        return Err(BaselineError::NonFinite { buffer, value: bad, x: i as u32 % width, y: i as u32 / width });
    }
    Ok(())
}

impl InitialRender {
    /// Validates a uniform render (every pixel the same spp, at least 1) and
    /// takes its means. NaN/Inf in any buffer is an error naming it.
    pub fn from_buffers(b: &RenderBuffers) -> Result<Self> {
        let spp = b.spp.first().copied().unwrap_or(0);
        if b.is_empty() || spp == 0 || b.spp.iter().any(|&s| s != spp) {
            return Err(BaselineError::Shape(format!(
                "the initial render must be uniform with at least 1 spp (got {}x{} with spp from {} to {})",
                b.width,
                b.height,
                b.spp.iter().min().copied().unwrap_or(0),
                b.spp.iter().max().copied().unwrap_or(0)
            )));
        }
        let w = b.width.max(1);
        check3("colour", &b.color_sum, w)?;
        check3("colour squares", &b.color_sq_sum, w)?;
        check3("albedo", &b.albedo_sum, w)?;
        check3("normal", &b.normal_sum, w)?;
        if let Some(i) = b.depth_sum.iter().position(|d| !d.is_finite()) {
            return Err(BaselineError::NonFinite {
                buffer: "depth",
                value: b.depth_sum[i],
                x: i as u32 % w,
                y: i as u32 / w,
            });
        }
        let r = InitialRender {
            width: b.width,
            height: b.height,
            spp,
            color: b.mean_color(),
            sample_variance: b.color_variance(),
            albedo: b.mean_albedo(),
            normal: b.mean_normal(),
            depth: b.mean_depth(),
        };
        check3("colour", &r.color, w)?;
        check3("colour variance", &r.sample_variance, w)?;
        Ok(r)
    }

    /// Number of pixels.
    pub fn pixels(&self) -> usize {
        self.color.len()
    }

    /// Luminance of the mean colour.
    pub fn luminance(&self) -> Vec<f32> {
        self.color.iter().map(|&c| luminance(c)).collect()
    }

    /// Per-pixel, per-channel variance of the *mean* colour: from the
    /// pixel's own samples when it has at least 2 (sample variance / spp),
    /// otherwise from the 4x4 patch around it (see [`crate::variance`]).
    pub fn variance_of_mean(&self) -> Vec<Vec3> {
        if self.spp >= 2 {
            self.sample_variance.iter().map(|&v| v / self.spp as f32).collect()
        } else {
            crate::variance::patch_variance3(&self.color, self.width, self.height)
        }
    }
}
