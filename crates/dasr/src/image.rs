//! `RgbImage`: a linear RGB image in the planar (channel-major) layout the networks emit
//! and the first three planes of a `PlanarImage` hold, so no conversion sits between a
//! denoiser's output, a stored reference and a metric.

use dasr_simulator::PlanarImage;
use glam::Vec3;

use crate::error::{DasrError, Result};

/// Linear RGB, channel-major: channel `c` of pixel `i` is `data[c * width * height + i]`.
#[derive(Clone, Debug, PartialEq)]
pub struct RgbImage {
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// `3 * width * height` values.
    pub data: Vec<f32>,
}

impl RgbImage {
    /// An image from planar data, checking the length.
    pub fn new(width: u32, height: u32, data: Vec<f32>) -> Result<Self> {
        let want = 3 * width as usize * height as usize;
        if data.len() != want {
            return Err(DasrError::Shape(format!(
                "{} values for a {width}x{height} RGB image (want {want})",
                data.len()
            )));
        }
        Ok(RgbImage { width, height, data })
    }

    /// The colour planes (0..3) of a planar render or reference.
    pub fn from_planar(p: &PlanarImage) -> Self {
        let m = p.pixels();
        RgbImage { width: p.width, height: p.height, data: p.data[..3 * m].to_vec() }
    }

    /// From per-pixel colours (row-major).
    pub fn from_pixels(width: u32, height: u32, pixels: &[Vec3]) -> Result<Self> {
        let m = width as usize * height as usize;
        if pixels.len() != m {
            return Err(DasrError::Shape(format!("{} pixels for a {width}x{height} image", pixels.len())));
        }
        let mut data = vec![0.0; 3 * m];
        for (i, c) in pixels.iter().enumerate() {
            for k in 0..3 {
                data[k * m + i] = c[k];
            }
        }
        Ok(RgbImage { width, height, data })
    }

    /// Number of pixels.
    pub fn pixels(&self) -> usize {
        self.width as usize * self.height as usize
    }

    /// One channel's plane.
    pub fn plane(&self, c: usize) -> &[f32] {
        let m = self.pixels();
        &self.data[c * m..(c + 1) * m]
    }

    /// The planes as named EXR channels `R`, `G`, `B` (for `dasr_render::output::write_exr_channels`).
    pub fn exr_channels(&self) -> Vec<(String, Vec<f32>)> {
        ["R", "G", "B"].iter().enumerate().map(|(c, n)| (n.to_string(), self.plane(c).to_vec())).collect()
    }

    /// Per-pixel colours (row-major), e.g. for a PNG.
    pub fn to_pixels(&self) -> Vec<Vec3> {
        let m = self.pixels();
        (0..m).map(|i| Vec3::new(self.data[i], self.data[m + i], self.data[2 * m + i])).collect()
    }

    /// Every value clipped to [0, 1].
    pub fn clipped(&self) -> RgbImage {
        RgbImage { width: self.width, height: self.height, data: self.data.iter().map(|v| v.clamp(0.0, 1.0)).collect() }
    }

    /// The first NaN or Inf as an error naming the image, channel and pixel.
    pub fn check_finite(&self, image: &str) -> Result<()> {
        DasrError::first_non_finite(image, &self.data, self.width, self.height)
    }

    /// A `w x h` region starting at (`x`, `y`), which must lie inside.
    pub fn crop(&self, x: u32, y: u32, w: u32, h: u32) -> Result<RgbImage> {
        if x + w > self.width || y + h > self.height {
            return Err(DasrError::Shape(format!(
                "crop {w}x{h} at ({x}, {y}) is not inside a {}x{} image",
                self.width, self.height
            )));
        }
        let (m, n) = (self.pixels(), w as usize * h as usize);
        let mut data = vec![0.0; 3 * n];
        for c in 0..3 {
            for row in 0..h as usize {
                let s = c * m + (y as usize + row) * self.width as usize + x as usize;
                data[c * n + row * w as usize..c * n + (row + 1) * w as usize]
                    .copy_from_slice(&self.data[s..s + w as usize]);
            }
        }
        Ok(RgbImage { width: w, height: h, data })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn exr_channels_are_the_named_planes_in_order() {
        let img = RgbImage::new(2, 1, vec![1.0, 2.0, 3.0, 4.0, 5.0, 6.0]).unwrap();
        let ch = img.exr_channels();
        assert_eq!(ch.iter().map(|(n, _)| n.as_str()).collect::<Vec<_>>(), ["R", "G", "B"]);
        assert_eq!(
            ch.iter().map(|(_, v)| v.clone()).collect::<Vec<_>>(),
            [vec![1.0, 2.0], vec![3.0, 4.0], vec![5.0, 6.0]]
        );
    }
}
