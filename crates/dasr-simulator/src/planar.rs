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
        let mut img = PlanarImage::zeros(buffers.width, buffers.height);
        let m = img.pixels();
        let color = buffers.mean_color();
        let albedo = buffers.mean_albedo();
        let normal = buffers.mean_normal();
        let depth = buffers.mean_depth();
        let vis = buffers.mean_visibility();
        for i in 0..m {
            for k in 0..3 {
                img.data[k * m + i] = color[i][k];
                img.data[(3 + k) * m + i] = albedo[i][k];
                img.data[(6 + k) * m + i] = normal[i][k];
            }
            img.data[9 * m + i] = depth[i];
            img.data[10 * m + i] = vis[i];
        }
        img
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
