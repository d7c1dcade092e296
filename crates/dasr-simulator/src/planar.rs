//! `PlanarImage`: the per-pixel means of one render in channel-major
//! (planar) layout, the layout the networks consume (NCHW without N).
//!
//! Channel order is [`CHANNEL_NAMES`]: colour RGB, albedo RGB, normal XYZ,
//! depth, visibility — the 11 inputs of the sampling-map network.

use dasr_render::RenderBuffers;

use crate::error::{Result, SimulatorError};

/// Number of channels of a [`PlanarImage`].
pub const CHANNELS: usize = 11;

/// Names of the channels, in storage order.
pub const CHANNEL_NAMES: [&str; CHANNELS] = [
    "color.R",
    "color.G",
    "color.B",
    "albedo.R",
    "albedo.G",
    "albedo.B",
    "normal.X",
    "normal.Y",
    "normal.Z",
    "depth",
    "visibility",
];

/// The colour channels (0..3); the rest are auxiliary buffers.
pub const COLOR: std::ops::Range<usize> = 0..3;

/// Channels of an emission image ([`PlanarImage::emission_from_buffers`]): the radiance an
/// emitter at the first hit sends towards the camera, RGB, 0 elsewhere.
pub const EMISSION_CHANNELS: usize = 3;

/// Names of an emission image's channels.
pub const EMISSION_NAMES: [&str; EMISSION_CHANNELS] = ["emission.R", "emission.G", "emission.B"];

/// A rectangle of pixels.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Region {
    /// Left column.
    pub x: u32,
    /// Top row.
    pub y: u32,
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
}

impl Region {
    /// The whole of a `width` x `height` image.
    pub fn full(width: u32, height: u32) -> Self {
        Region { x: 0, y: 0, width, height }
    }

    /// Number of pixels.
    pub fn len(&self) -> usize {
        self.width as usize * self.height as usize
    }

    /// True when the region has no pixels.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Checks that the region lies inside a `width` x `height` image.
    pub fn check_inside(&self, width: u32, height: u32) -> Result<()> {
        if self.x as u64 + self.width as u64 > width as u64 || self.y as u64 + self.height as u64 > height as u64 {
            return Err(SimulatorError::Shape(format!("region {self:?} is not inside a {width}x{height} image")));
        }
        Ok(())
    }
}

/// Per-pixel means of a render, channel-major: channel `c` of pixel `i` is
/// `data[c * width * height + i]`. A render's buffers have [`CHANNELS`] channels; its
/// emission, stored beside them, [`EMISSION_CHANNELS`] (the count is `data.len()` over the
/// pixels, and every composition keeps it).
#[derive(Clone, Debug, PartialEq)]
pub struct PlanarImage {
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// `channels * width * height` values.
    pub data: Vec<f32>,
}

impl PlanarImage {
    /// An all-zero image.
    pub fn zeros(width: u32, height: u32) -> Self {
        PlanarImage { width, height, data: vec![0.0; CHANNELS * width as usize * height as usize] }
    }

    /// An all-zero image of `channels` channels.
    pub fn zeros_with(width: u32, height: u32, channels: usize) -> Self {
        PlanarImage { width, height, data: vec![0.0; channels * width as usize * height as usize] }
    }

    /// Number of pixels.
    pub fn pixels(&self) -> usize {
        self.width as usize * self.height as usize
    }

    /// Number of channels: [`CHANNELS`] for a render's buffers, [`EMISSION_CHANNELS`] for its
    /// emission.
    pub fn channels(&self) -> usize {
        self.data.len() / self.pixels().max(1)
    }

    /// The per-pixel means of a render's directly seen emission ([`EMISSION_CHANNELS`]
    /// planes; pixels without samples are zero).
    pub fn emission_from_buffers(buffers: &RenderBuffers) -> Self {
        let mut img = PlanarImage::zeros_with(buffers.width, buffers.height, EMISSION_CHANNELS);
        let m = img.pixels();
        for (i, e) in buffers.mean_emission().iter().enumerate() {
            for k in 0..3 {
                img.data[k * m + i] = e[k];
            }
        }
        img
    }

    /// One channel's plane.
    pub fn plane(&self, channel: usize) -> &[f32] {
        let m = self.pixels();
        &self.data[channel * m..(channel + 1) * m]
    }

    /// One channel's plane, mutable.
    pub fn plane_mut(&mut self, channel: usize) -> &mut [f32] {
        let m = self.pixels();
        &mut self.data[channel * m..(channel + 1) * m]
    }

    /// The per-pixel means of a render (pixels without samples are zero).
    pub fn from_buffers(buffers: &RenderBuffers) -> Self {
        use rayon::prelude::*;
        let mut img = PlanarImage::zeros(buffers.width, buffers.height);
        let m = img.pixels();
        if m == 0 {
            return img;
        }
        // each plane's means straight from the sums (no per-buffer copy of the means: at
        // 3840 x 2160 those are 366 MB beside the image's own 365)
        img.data.par_chunks_mut(m).enumerate().for_each(|(c, plane)| {
            for (i, v) in plane.iter_mut().enumerate() {
                *v = Self::buffer_mean(buffers, c, i);
            }
        });
        img
    }

    /// Channel `channel` (of [`CHANNELS`], in [`CHANNEL_NAMES`]' order) of pixel `i`'s
    /// per-pixel mean, read straight from a render's sums: what
    /// [`PlanarImage::from_buffers`] stores there, for inputs built without the whole image
    /// (a block average, a tile).
    pub fn buffer_mean(b: &RenderBuffers, channel: usize, i: usize) -> f32 {
        let (mean, n) = (RenderBuffers::mean_of, b.spp[i]);
        match channel {
            0..=2 => mean(b.color_sum[i][channel], n),
            3..=5 => mean(b.albedo_sum[i][channel - 3], n),
            6..=8 => mean(b.normal_sum[i][channel - 6], n),
            9 => mean(b.depth_sum[i], n),
            _ => mean(b.visibility_sum[i], n),
        }
    }

    /// Copies a region out into a new image.
    pub fn crop(&self, region: Region) -> Result<PlanarImage> {
        region.check_inside(self.width, self.height)?;
        let mut out = PlanarImage::zeros_with(region.width, region.height, self.channels());
        let (w, rw) = (self.width as usize, region.width as usize);
        for c in 0..self.channels() {
            let src = self.plane(c);
            let dst = out.plane_mut(c);
            for row in 0..region.height as usize {
                let s = (region.y as usize + row) * w + region.x as usize;
                dst[row * rw..(row + 1) * rw].copy_from_slice(&src[s..s + rw]);
            }
        }
        Ok(out)
    }

    /// The first non-finite value, as an error naming the view and image.
    pub fn check_finite(&self, view: &str, image: &str) -> Result<()> {
        let m = self.pixels().max(1);
        if let Some(i) = self.data.iter().position(|v| !v.is_finite()) {
            let (c, p) = (i / m, i % m);
            return Err(SimulatorError::NonFinite {
                view: view.to_string(),
                image: image.to_string(),
                channel: if self.channels() == EMISSION_CHANNELS { EMISSION_NAMES[c] } else { CHANNEL_NAMES[c] },
                value: self.data[i],
                x: (p % self.width.max(1) as usize) as u32,
                y: (p / self.width.max(1) as usize) as u32,
            });
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::Vec3;

    /// The planes are the buffers' means (`RenderBuffers::mean_*`) bit for bit, a pixel
    /// without samples 0.
    #[test]
    fn the_planes_are_the_buffers_means_bit_for_bit() {
        let (w, h) = (9u32, 7u32);
        let mut b = RenderBuffers::new(w, h);
        for i in 0..b.len() {
            let n = (i % 4) as u32;
            let f = i as f32 * 0.37 + 0.1;
            b.spp[i] = n;
            b.color_sum[i] = Vec3::new(f, f * 3.3, 1.0 / f) * n as f32;
            b.albedo_sum[i] = Vec3::new(0.3, f.sin().abs(), 0.7) * n as f32;
            b.normal_sum[i] = Vec3::new(f.cos(), 0.5, -0.2) * n as f32;
            b.depth_sum[i] = (2.0 + f) * n as f32;
            b.visibility_sum[i] = 0.25 * n as f32;
        }
        let img = PlanarImage::from_buffers(&b);
        let m = b.len();
        let (c, a, nn, d, v) = (b.mean_color(), b.mean_albedo(), b.mean_normal(), b.mean_depth(), b.mean_visibility());
        for i in 0..m {
            for k in 0..3 {
                assert_eq!(img.data[k * m + i].to_bits(), c[i][k].to_bits());
                assert_eq!(img.data[(3 + k) * m + i].to_bits(), a[i][k].to_bits());
                assert_eq!(img.data[(6 + k) * m + i].to_bits(), nn[i][k].to_bits());
            }
            assert_eq!(img.data[9 * m + i].to_bits(), d[i].to_bits());
            assert_eq!(img.data[10 * m + i].to_bits(), v[i].to_bits());
        }
    }
}
