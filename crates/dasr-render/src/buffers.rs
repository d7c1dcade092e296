//! The film: per-pixel sums of colour and auxiliary features over a pixel's
//! samples, the sample count, and the sum of squared colour.
//!
//! Buffers hold *sums*, not means, so two disjoint renders of the same view
//! combine by addition (1 spp plus s(p) more is exactly 1 + s(p) spp), and a
//! mean is taken only when asked for. Every auxiliary feature is averaged over
//! a pixel's samples exactly like colour.
//!
//! Conventions of the auxiliary buffers (per sample, at the first visible hit):
//! - **albedo**: the surface's reflectance (texture lookup included) in [0, 1];
//!   at a delta-specular first hit (smooth glass, mirror) the material tint;
//!   a miss gives the environment radiance clamped to [0, 1].
//! - **normal**: world-space shading normal facing the camera, in [-1, 1];
//!   a miss gives (0, 0, 0).
//! - **depth**: distance along the ray from the camera to the first hit; a
//!   miss gives 0.
//! - **visibility**: fraction of unoccluded next-event shadow rays at the
//!   first hit (1 for an emitter or a miss, 0 at a delta-specular hit, where
//!   no shadow ray is cast).
//! - **emission**: the radiance an emitter at the first hit emits towards the
//!   camera (0 elsewhere, the environment included): the part of the colour
//!   that a denoiser must not divide by the emitter's black albedo.

use glam::Vec3;

use crate::error::{RenderError, Result};

/// The auxiliary features of one sample (or one pixel's mean).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct AuxSample {
    /// Reflectance at the first hit.
    pub albedo: Vec3,
    /// World-space shading normal at the first hit.
    pub normal: Vec3,
    /// Camera distance to the first hit.
    pub depth: f32,
    /// Fraction of unoccluded shadow rays at the first hit.
    pub visibility: f32,
    /// Radiance emitted towards the camera by an emitter at the first hit.
    pub emission: Vec3,
}

/// Per-pixel sums over samples, row-major from the top-left pixel.
#[derive(Clone, Debug, PartialEq)]
pub struct RenderBuffers {
    /// Image width in pixels.
    pub width: u32,
    /// Image height in pixels.
    pub height: u32,
    /// Sum of sample radiance (linear RGB).
    pub color_sum: Vec<Vec3>,
    /// Sum of squared sample radiance, per channel.
    pub color_sq_sum: Vec<Vec3>,
    /// Sum of [`AuxSample::albedo`].
    pub albedo_sum: Vec<Vec3>,
    /// Sum of [`AuxSample::normal`].
    pub normal_sum: Vec<Vec3>,
    /// Sum of [`AuxSample::depth`].
    pub depth_sum: Vec<f32>,
    /// Sum of [`AuxSample::visibility`].
    pub visibility_sum: Vec<f32>,
    /// Sum of [`AuxSample::emission`].
    pub emission_sum: Vec<Vec3>,
    /// Number of samples taken at each pixel.
    pub spp: Vec<u32>,
    /// Samples whose radiance was NaN or infinite: counted here (and in
    /// `spp`, with zero radiance), never averaged in as a value.
    pub invalid_samples: u64,
}

/// The sums a store keeps of a render (every buffer but the emission), printed with `{:?}`
/// exactly as [`RenderBuffers`] printed before it also kept the emission: what the renderer
/// fingerprint, and so every dataset key, hashes, so adding a buffer the stores do not hold
/// changes no key.
pub struct StoredBuffers<'a>(pub &'a RenderBuffers);

impl std::fmt::Debug for StoredBuffers<'_> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let b = self.0;
        f.debug_struct("RenderBuffers")
            .field("width", &b.width)
            .field("height", &b.height)
            .field("color_sum", &b.color_sum)
            .field("color_sq_sum", &b.color_sq_sum)
            .field("albedo_sum", &b.albedo_sum)
            .field("normal_sum", &b.normal_sum)
            .field("depth_sum", &b.depth_sum)
            .field("visibility_sum", &b.visibility_sum)
            .field("spp", &b.spp)
            .field("invalid_samples", &b.invalid_samples)
            .finish()
    }
}

impl RenderBuffers {
    /// Empty buffers (all sums zero, no samples).
    pub fn new(width: u32, height: u32) -> Self {
        let n = width as usize * height as usize;
        RenderBuffers {
            width,
            height,
            color_sum: vec![Vec3::ZERO; n],
            color_sq_sum: vec![Vec3::ZERO; n],
            albedo_sum: vec![Vec3::ZERO; n],
            normal_sum: vec![Vec3::ZERO; n],
            depth_sum: vec![0.0; n],
            visibility_sum: vec![0.0; n],
            emission_sum: vec![Vec3::ZERO; n],
            spp: vec![0; n],
            invalid_samples: 0,
        }
    }

    /// Number of pixels.
    pub fn len(&self) -> usize {
        self.spp.len()
    }

    /// True for a 0x0 image.
    pub fn is_empty(&self) -> bool {
        self.spp.is_empty()
    }

    /// Adds the samples of a disjoint render of the same view (same size):
    /// the result is distributed exactly like one render with the summed counts.
    pub fn accumulate(&mut self, other: &RenderBuffers) -> Result<()> {
        if (self.width, self.height) != (other.width, other.height) {
            return Err(RenderError::InvalidRequest(format!(
                "cannot combine a {}x{} render with a {}x{} render",
                self.width, self.height, other.width, other.height
            )));
        }
        for i in 0..self.len() {
            self.color_sum[i] += other.color_sum[i];
            self.color_sq_sum[i] += other.color_sq_sum[i];
            self.albedo_sum[i] += other.albedo_sum[i];
            self.normal_sum[i] += other.normal_sum[i];
            self.depth_sum[i] += other.depth_sum[i];
            self.visibility_sum[i] += other.visibility_sum[i];
            self.emission_sum[i] += other.emission_sum[i];
            self.spp[i] += other.spp[i];
        }
        self.invalid_samples += other.invalid_samples;
        Ok(())
    }

    /// The mean of a pixel's `n` samples whose sum is `sum` (one channel): 0 without samples.
    /// Every per-pixel mean of the buffers is this.
    pub fn mean_of(sum: f32, n: u32) -> f32 {
        if n == 0 {
            0.0
        } else {
            sum / n as f32
        }
    }

    fn mean3(sum: &[Vec3], spp: &[u32]) -> Vec<Vec3> {
        sum.iter().zip(spp).map(|(s, &n)| if n == 0 { Vec3::ZERO } else { *s / n as f32 }).collect()
    }

    fn mean1(sum: &[f32], spp: &[u32]) -> Vec<f32> {
        sum.iter().zip(spp).map(|(s, &n)| Self::mean_of(*s, n)).collect()
    }

    /// Mean colour per pixel (black where no sample was taken).
    pub fn mean_color(&self) -> Vec<Vec3> {
        Self::mean3(&self.color_sum, &self.spp)
    }

    /// Mean albedo per pixel.
    pub fn mean_albedo(&self) -> Vec<Vec3> {
        Self::mean3(&self.albedo_sum, &self.spp)
    }

    /// Mean shading normal per pixel (not renormalised: its length shrinks
    /// where samples see different surfaces, which is information).
    pub fn mean_normal(&self) -> Vec<Vec3> {
        Self::mean3(&self.normal_sum, &self.spp)
    }

    /// Mean directly seen emission per pixel.
    pub fn mean_emission(&self) -> Vec<Vec3> {
        Self::mean3(&self.emission_sum, &self.spp)
    }

    /// Mean depth per pixel.
    pub fn mean_depth(&self) -> Vec<f32> {
        Self::mean1(&self.depth_sum, &self.spp)
    }

    /// Mean direct-light visibility per pixel.
    pub fn mean_visibility(&self) -> Vec<f32> {
        Self::mean1(&self.visibility_sum, &self.spp)
    }

    /// Unbiased per-pixel sample variance of colour, per channel (zero where
    /// fewer than two samples were taken).
    pub fn color_variance(&self) -> Vec<Vec3> {
        (0..self.len()).map(|i| self.color_variance_at(i)).collect()
    }

    /// [`RenderBuffers::color_variance`] of pixel `i` (row-major).
    pub fn color_variance_at(&self, i: usize) -> Vec3 {
        let n = self.spp[i] as f32;
        if self.spp[i] < 2 {
            return Vec3::ZERO;
        }
        let mean = self.color_sum[i] / n;
        ((self.color_sq_sum[i] - mean * self.color_sum[i]) / (n - 1.0)).max(Vec3::ZERO)
    }

    /// Mean of all pixels' mean colour (a convenience for tests and reports).
    pub fn image_mean(&self) -> Vec3 {
        let c = self.mean_color();
        if c.is_empty() {
            return Vec3::ZERO;
        }
        let s: glam::DVec3 = c.iter().map(|v| v.as_dvec3()).sum();
        (s / c.len() as f64).as_vec3()
    }
}
