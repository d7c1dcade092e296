//! The buffers a renderer hands to the networks: per-pixel means of colour and the
//! auxiliary features, in the interleaved layout most renderers keep, checked and turned
//! into the planar 11-channel [`PlanarImage`] the networks read.
//!
//! What each buffer means (the conventions the shipped networks were trained on, those of
//! `dasr_render::buffers`), all means over the pixel's samples at the first visible hit:
//! - **colour**: linear HDR radiance, RGB, ≥ 0;
//! - **albedo**: the surface reflectance in [0, 1] (the material tint at a mirror or
//!   glass; the environment radiance clamped to [0, 1] for a miss; 0 for a black emitter);
//! - **normal**: world-space shading normal facing the camera, in [-1, 1] (0 for a miss);
//! - **depth**: camera distance (0 for a miss; any unit: the networks take it relative to
//!   the image's median);
//! - **visibility**: fraction of unoccluded next-event shadow rays (1 for an emitter or a
//!   miss, 0 at a delta-specular hit);
//! - **emission** (optional): the radiance an emitter at the first hit emits towards the
//!   camera, 0 elsewhere. With it (and `"emission": "kept-out"` in the models directory's
//!   `inference.json`) the denoiser never divides an emitter's radiance by its black albedo.

use dasr_simulator::PlanarImage;

use crate::error::{DasrError, Result};

/// One render's per-pixel means, row-major from the top-left pixel.
#[derive(Clone, Copy, Debug)]
pub struct FrameBuffers<'a> {
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// Linear RGB radiance.
    pub colour: &'a [[f32; 3]],
    /// Reflectance at the first hit.
    pub albedo: &'a [[f32; 3]],
    /// Shading normal at the first hit.
    pub normal: &'a [[f32; 3]],
    /// Camera distance to the first hit.
    pub depth: &'a [f32],
    /// Fraction of unoccluded shadow rays at the first hit.
    pub visibility: &'a [f32],
    /// Radiance emitted towards the camera at the first hit, if the renderer keeps it.
    pub emission: Option<&'a [[f32; 3]]>,
}

impl FrameBuffers<'_> {
    /// The emission as `3 x H x W` planes (`None` without it), refusing a wrong length or
    /// NaN or Inf.
    pub fn emission_planes(&self) -> Result<Option<Vec<f32>>> {
        let Some(e) = self.emission else { return Ok(None) };
        let m = self.width as usize * self.height as usize;
        if e.len() != m {
            return Err(DasrError::Shape(format!(
                "buffer 'emission' has {} pixels, the {}x{} frame {m}",
                e.len(),
                self.width,
                self.height
            )));
        }
        let mut planes = vec![0.0f32; 3 * m];
        for (i, v) in e.iter().enumerate() {
            for c in 0..3 {
                planes[c * m + i] = v[c];
            }
        }
        DasrError::first_non_finite("emission", &planes, self.width, self.height)?;
        Ok(Some(planes))
    }

    /// The planar 11-channel image, refusing buffers of the wrong length (naming the
    /// buffer and both lengths) and NaN or Inf (naming the buffer, channel and pixel).
    pub fn to_planar(&self) -> Result<PlanarImage> {
        let m = self.width as usize * self.height as usize;
        if m == 0 {
            return Err(DasrError::Shape(format!("a {}x{} frame has no pixels", self.width, self.height)));
        }
        let lengths = [
            ("colour", self.colour.len()),
            ("albedo", self.albedo.len()),
            ("normal", self.normal.len()),
            ("depth", self.depth.len()),
            ("visibility", self.visibility.len()),
        ];
        for (name, len) in lengths {
            if len != m {
                return Err(DasrError::Shape(format!(
                    "buffer '{name}' has {len} pixels, the {}x{} frame {m}",
                    self.width, self.height
                )));
            }
        }
        let mut img = PlanarImage::zeros(self.width, self.height);
        for (k, rgb) in [self.colour, self.albedo, self.normal].into_iter().enumerate() {
            for (i, v) in rgb.iter().enumerate() {
                for c in 0..3 {
                    img.data[(3 * k + c) * m + i] = v[c];
                }
            }
        }
        img.data[9 * m..10 * m].copy_from_slice(self.depth);
        img.data[10 * m..].copy_from_slice(self.visibility);
        check_input(&img, "frame")?;
        Ok(img)
    }
}

/// Refuses an 11-channel input of the wrong length or with NaN or Inf, naming `what`.
pub fn check_input(input: &PlanarImage, what: &str) -> Result<()> {
    let m = input.width as usize * input.height as usize;
    if m == 0 || input.data.len() != dasr_simulator::CHANNELS * m {
        return Err(DasrError::Shape(format!(
            "{what}: {} values for an 11-channel {}x{} input",
            input.data.len(),
            input.width,
            input.height
        )));
    }
    let names = dasr_simulator::CHANNEL_NAMES;
    DasrError::first_non_finite(what, &input.data, input.width, input.height).map_err(|e| match e {
        DasrError::NonFinite { buffer, channel, x, y, value } => {
            DasrError::NonFinite { buffer: format!("{buffer} ({})", names[channel]), channel, x, y, value }
        }
        e => e,
    })
}

/// [`check_input`] of `PlanarImage::from_buffers(buffers)` without building it: the same
/// error for the same first non-finite mean (channel by channel, pixel by pixel).
pub fn check_buffers(buffers: &dasr_render::RenderBuffers, what: &str) -> Result<()> {
    use rayon::prelude::*;
    let (w, h) = (buffers.width, buffers.height);
    let m = w as usize * h as usize;
    if m == 0 || buffers.spp.len() != m {
        return Err(DasrError::Shape(format!("{what}: {} sample counts for a {w}x{h} render", buffers.spp.len())));
    }
    let first = (0..dasr_simulator::CHANNELS).into_par_iter().find_map_first(|c| {
        (0..m).map(|i| (c, i, PlanarImage::buffer_mean(buffers, c, i))).find(|(_, _, v)| !v.is_finite())
    });
    match first {
        None => Ok(()),
        Some((channel, i, value)) => Err(DasrError::NonFinite {
            buffer: format!("{what} ({})", dasr_simulator::CHANNEL_NAMES[channel]),
            channel,
            x: (i % w as usize) as u32,
            y: (i / w as usize) as u32,
            value,
        }),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn buffers_land_in_their_planes_and_bad_ones_are_named() {
        let colour = [[1.0, 2.0, 3.0], [4.0, 5.0, 6.0]];
        let albedo = [[0.1, 0.2, 0.3], [0.4, 0.5, 0.6]];
        let normal = [[0.0, 0.0, 1.0], [0.0, 1.0, 0.0]];
        let f = FrameBuffers {
            width: 2,
            height: 1,
            colour: &colour,
            albedo: &albedo,
            normal: &normal,
            depth: &[7.0, 8.0],
            visibility: &[1.0, 0.5],
            emission: None,
        };
        let p = f.to_planar().unwrap();
        assert_eq!(p.data[..6], [1.0, 4.0, 2.0, 5.0, 3.0, 6.0]);
        assert_eq!(p.data[18..], [7.0, 8.0, 1.0, 0.5]);
        let e = FrameBuffers { depth: &[1.0], ..f }.to_planar().unwrap_err().to_string();
        assert!(e.contains("'depth'") && e.contains("1 pixels"), "{e}");
        let bad = [[1.0, f32::NAN, 0.0], [0.0; 3]];
        let e = FrameBuffers { albedo: &bad, ..f }.to_planar().unwrap_err().to_string();
        assert!(e.contains("albedo.G") && e.contains("(0, 0)"), "{e}");
        let e = FrameBuffers { width: 0, ..f }.to_planar().unwrap_err().to_string();
        assert!(e.contains("no pixels"), "{e}");
        assert_eq!(f.emission_planes().unwrap(), None);
        let emission = [[12.0, 11.0, 10.0], [0.0; 3]];
        let planes = FrameBuffers { emission: Some(&emission), ..f }.emission_planes().unwrap().unwrap();
        assert_eq!(planes, [12.0, 0.0, 11.0, 0.0, 10.0, 0.0]);
        let e = FrameBuffers { emission: Some(&emission[..1]), ..f }.emission_planes().unwrap_err().to_string();
        assert!(e.contains("'emission'"), "{e}");
    }
}
