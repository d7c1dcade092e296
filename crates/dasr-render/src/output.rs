//! Writing and reading renders: single-part OpenEXR files with named channels
//! (full-range f32, readable by the reference OpenEXR library and viewers)
//! and sRGB PNG previews with a tone map.
//!
//! EXR channel layout of a written [`RenderBuffers`] (per-pixel *means*):
//!
//! | channel | meaning |
//! |---|---|
//! | `R`, `G`, `B` | mean linear radiance |
//! | `albedo.R/G/B` | mean albedo |
//! | `normal.X/Y/Z` | mean world-space shading normal |
//! | `depth.Z` | mean camera distance |
//! | `visibility.Y` | mean direct-light visibility |
//! | `emission.R/G/B` | mean emission seen directly (absent in files of older versions: read as 0) |
//! | `variance.R/G/B` | unbiased per-pixel sample variance of colour (0 below 2 spp) |
//! | `spp` | samples taken at the pixel |
//!
//! Every write goes to a temporary file beside the target and is renamed into
//! place, so a reader never sees a half-written image.

use std::collections::HashMap;
use std::fs::File;
use std::io::BufWriter;
use std::path::Path;

use exr::prelude::*;
use glam::Vec3;
use rayon::prelude::*;

use crate::buffers::RenderBuffers;
use crate::error::{RenderError, Result};

/// Channel names of an EXR written by [`write_exr`], in the file's (sorted) order.
pub const EXR_CHANNELS: [&str; 18] = [
    "B",
    "G",
    "R",
    "albedo.B",
    "albedo.G",
    "albedo.R",
    "depth.Z",
    "emission.B",
    "emission.G",
    "emission.R",
    "normal.X",
    "normal.Y",
    "normal.Z",
    "spp",
    "variance.B",
    "variance.G",
    "variance.R",
    "visibility.Y",
];

/// A decoded EXR image: its size and its channels by name.
#[derive(Clone, Debug)]
pub struct ExrImage {
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// Channel name to row-major samples.
    pub channels: HashMap<String, Vec<f32>>,
}

impl ExrImage {
    /// The samples of a channel, or an error naming the file and channel.
    pub fn channel(&self, name: &str, path: &Path) -> Result<&[f32]> {
        self.channels.get(name).map(Vec::as_slice).ok_or_else(|| RenderError::Image {
            path: path.to_path_buf(),
            message: format!("missing channel '{name}' (present: {:?})", self.sorted_names()),
        })
    }

    fn sorted_names(&self) -> Vec<&str> {
        let mut names: Vec<&str> = self.channels.keys().map(String::as_str).collect();
        names.sort_unstable();
        names
    }
}

/// Writes with `write` into a temporary file beside `path`, then renames it over `path`
/// ([`dasr_io::write_atomically_with`]).
pub fn write_atomically(path: &Path, write: impl FnOnce(&Path) -> Result<()>) -> Result<()> {
    dasr_io::write_atomically_with(path, write, |e| RenderError::io(e.path, e.source))
}

/// Writes named f32 channels of a `width` x `height` image as one-part EXR.
pub fn write_exr_channels(path: &Path, width: u32, height: u32, channels: Vec<(String, Vec<f32>)>) -> Result<()> {
    let n = width as usize * height as usize;
    for (name, data) in &channels {
        if data.len() != n && n > 0 {
            return Err(RenderError::Image {
                path: path.to_path_buf(),
                message: format!("channel '{name}' has {} samples, expected {n}", data.len()),
            });
        }
    }
    let names: Vec<&str> = channels.iter().map(|(name, _)| name.as_str()).collect();
    write_exr_with(path, width, height, &names, |c, i| channels[c].1[i])
}

/// The deflate level of the ZIP blocks [`write_exr_with`] writes: deflate's fastest. Measured
/// on a 1920x1080 render's 18 channels (2 cores, 2026-12-25): 0.13–0.15 s and 34.0 MB, against
/// 0.70–0.87 s and 31.8 MB for the `exr` crate's own ZIP writer (deflate level 4).
pub const EXR_DEFLATE_LEVEL: u32 = 1;

/// Writes a one-part EXR of f32 channels `names` whose sample of channel `c` (an index
/// into `names`) at row-major pixel `i` is `sample(c, i)`, computed as its block of
/// scan lines is compressed: nothing of the image is held in memory but the blocks in
/// flight (a 4K render's 18 channels would be 600 MB as owned planes).
///
/// The file is OpenEXR's ZIP compression (blocks of 16 scan lines), deflated at
/// [`EXR_DEFLATE_LEVEL`] by [`zip_block`]; any reader decodes it to the same samples as a
/// file written from owned planes. Blocks are compressed in parallel, a few per thread at a
/// time, and written in order: the bytes are the same on any thread count.
pub fn write_exr_with(
    path: &Path,
    width: u32,
    height: u32,
    names: &[&str],
    sample: impl Fn(usize, usize) -> f32 + Sync,
) -> Result<()> {
    use exr::block::chunk::{Chunk, CompressedBlock, CompressedScanLineBlock};
    use exr::block::writer::ChunksWriter;
    use exr::block::UncompressedBlock;
    use exr::meta::attribute::ChannelDescription;
    use exr::meta::header::Header;
    use exr::meta::BlockDescription;
    use rayon::prelude::*;

    let bad = |message: String| RenderError::Image { path: path.to_path_buf(), message };
    if width == 0 || height == 0 {
        return Err(bad(format!("a {width}x{height} image has no pixels; width and height must be at least 1")));
    }
    // an EXR lists its channels sorted by name; `order[k]` is the caller's index of the k-th
    let mut order: Vec<usize> = (0..names.len()).collect();
    order.sort_by(|&a, &b| names[a].cmp(names[b]));
    if let Some(w) = order.windows(2).find(|w| names[w[0]] == names[w[1]]) {
        return Err(bad(format!("channel '{}' is given twice", names[w[0]])));
    }
    let mut list = SmallVec::<[ChannelDescription; 5]>::new();
    for &k in &order {
        let name =
            Text::new_or_none(names[k]).ok_or_else(|| bad(format!("'{}' is not a valid channel name", names[k])))?;
        list.push(ChannelDescription::named(name, SampleType::F32));
    }
    let header = Header::new(Text::from("dasr"), (width as usize, height as usize), list).with_encoding(
        Compression::ZIP16,
        BlockDescription::ScanLines,
        LineOrder::Increasing,
    );
    let w = width as usize;
    write_atomically(path, |tmp| {
        let file = File::create(tmp).map_err(|e| RenderError::io(path, e))?;
        exr::block::write(BufWriter::new(file), SmallVec::from_vec(vec![header]), true, |meta, chunks| {
            let channels = &meta.headers[0].channels;
            let blocks: Vec<_> = exr::block::enumerate_ordered_header_block_indices(&meta.headers).collect();
            let in_flight = 4 * rayon::current_num_threads().max(1);
            for wave in blocks.chunks(in_flight) {
                let compressed: Vec<Chunk> = wave
                    .par_iter()
                    .map(|&(_, index)| {
                        let block = UncompressedBlock::from_lines(channels, index, |line| {
                            let c = order[line.location.channel];
                            // the line's position is in the image, not in the block
                            let start = line.location.position.y() * w + line.location.position.x();
                            line.write_samples(|x| sample(c, start + x)).expect("a line of f32 samples");
                        });
                        let y_coordinate = i32::try_from(index.pixel_position.y())
                            .map_err(|_| exr::error::Error::Invalid("a scan line beyond i32".into()))?;
                        Ok(Chunk {
                            layer_index: 0,
                            compressed_block: CompressedBlock::ScanLine(CompressedScanLineBlock {
                                y_coordinate,
                                compressed_pixels_le: zip_block(f32_samples_to_le(block.data))?,
                            }),
                        })
                    })
                    .collect::<exr::error::Result<_>>()?;
                for (&(index_in_header, _), chunk) in wave.iter().zip(compressed) {
                    chunks.write_chunk(index_in_header, chunk)?;
                }
            }
            Ok(())
        })
        .map_err(|e| bad(format!("could not write EXR: {e}")))
    })
}

/// A block of native-endian f32 samples in the file's little-endian order.
fn f32_samples_to_le(mut bytes: Vec<u8>) -> Vec<u8> {
    if cfg!(target_endian = "big") {
        bytes.chunks_exact_mut(4).for_each(<[u8]>::reverse);
    }
    bytes
}

/// One block of OpenEXR's ZIP compression from its little-endian bytes: the even-indexed
/// bytes, then the odd-indexed ones, each byte replaced by its difference from the one
/// before plus 128 (OpenEXR's predictor), deflated into a zlib stream at
/// [`EXR_DEFLATE_LEVEL`]. A block that would not shrink is stored as it is, as OpenEXR
/// does: a reader takes a block of the uncompressed size as uncompressed.
pub fn zip_block(le: Vec<u8>) -> std::io::Result<Vec<u8>> {
    use std::io::Write;
    let n = le.len();
    let half = n.div_ceil(2);
    let mut t = vec![0u8; n];
    for (i, pair) in le.chunks(2).enumerate() {
        t[i] = pair[0];
        if let [_, odd] = pair {
            t[half + i] = *odd;
        }
    }
    let mut previous = t.first().copied().unwrap_or(0);
    for b in t.iter_mut().skip(1) {
        let current = *b;
        *b = current.wrapping_sub(previous).wrapping_add(128);
        previous = current;
    }
    let mut z = flate2::write::ZlibEncoder::new(Vec::with_capacity(n / 2), flate2::Compression::new(EXR_DEFLATE_LEVEL));
    z.write_all(&t)?;
    let compressed = z.finish()?;
    Ok(if compressed.len() < n { compressed } else { le })
}

/// Writes a render's per-pixel means, variance and sample counts (see the
/// module docs for the channels), computed from its sums as the file is written.
pub fn write_exr(path: &Path, buffers: &RenderBuffers) -> Result<()> {
    const NAMES: [&str; 18] = [
        "R",
        "G",
        "B",
        "albedo.R",
        "albedo.G",
        "albedo.B",
        "normal.X",
        "normal.Y",
        "normal.Z",
        "variance.R",
        "variance.G",
        "variance.B",
        "emission.R",
        "emission.G",
        "emission.B",
        "depth.Z",
        "visibility.Y",
        "spp",
    ];
    let b = buffers;
    let expected = b.len();
    for (what, len) in [
        ("color_sum", b.color_sum.len()),
        ("color_sq_sum", b.color_sq_sum.len()),
        ("albedo_sum", b.albedo_sum.len()),
        ("normal_sum", b.normal_sum.len()),
        ("emission_sum", b.emission_sum.len()),
        ("depth_sum", b.depth_sum.len()),
        ("visibility_sum", b.visibility_sum.len()),
        ("spp", b.spp.len()),
    ] {
        if len != expected {
            return Err(RenderError::Image {
                path: path.to_path_buf(),
                message: format!("buffer '{what}' has {len} pixels, expected {expected}"),
            });
        }
    }
    write_exr_with(path, b.width, b.height, &NAMES, |c, i| {
        let n = b.spp[i];
        match c {
            0..=2 => RenderBuffers::mean_of(b.color_sum[i][c], n),
            3..=5 => RenderBuffers::mean_of(b.albedo_sum[i][c - 3], n),
            6..=8 => RenderBuffers::mean_of(b.normal_sum[i][c - 6], n),
            9..=11 => b.color_variance_at(i)[c - 9],
            12..=14 => RenderBuffers::mean_of(b.emission_sum[i][c - 12], n),
            15 => RenderBuffers::mean_of(b.depth_sum[i], n),
            16 => RenderBuffers::mean_of(b.visibility_sum[i], n),
            _ => n as f32,
        }
    })
}

/// Reads every channel of the first part of an EXR file as f32. Non-finite
/// samples are an error naming the file, the channel and the pixel.
pub fn read_exr(path: &Path) -> Result<ExrImage> {
    let image = read()
        .no_deep_data()
        .largest_resolution_level()
        .all_channels()
        .first_valid_layer()
        .all_attributes()
        .from_file(path)
        .map_err(|e| RenderError::Image { path: path.to_path_buf(), message: format!("not a readable EXR: {e}") })?;
    let layer = image.layer_data;
    let (width, height) = (layer.size.width() as u32, layer.size.height() as u32);
    let mut channels = HashMap::new();
    for channel in layer.channel_data.list {
        let name = channel.name.to_string();
        let data: Vec<f32> = channel.sample_data.values_as_f32().collect();
        if let Some(i) = data.iter().position(|v| !v.is_finite()) {
            return Err(RenderError::Image {
                path: path.to_path_buf(),
                message: format!(
                    "channel '{name}' has a non-finite value {} at pixel ({}, {})",
                    data[i],
                    i % width.max(1) as usize,
                    i / width.max(1) as usize
                ),
            });
        }
        channels.insert(name, data);
    }
    Ok(ExrImage { width, height, channels })
}

/// Reads an EXR written by [`write_exr`] back into sums (means times spp).
/// Round-trips up to f32 rounding.
pub fn read_exr_buffers(path: &Path) -> Result<RenderBuffers> {
    let img = read_exr(path)?;
    let mut b = RenderBuffers::new(img.width, img.height);
    let spp = img.channel("spp", path)?;
    for (i, &s) in spp.iter().enumerate() {
        if s < 0.0 || s.fract() != 0.0 || s > u32::MAX as f32 {
            return Err(RenderError::Image {
                path: path.to_path_buf(),
                message: format!("channel 'spp' holds {s} at pixel {i}, expected a non-negative integer"),
            });
        }
        b.spp[i] = s as u32;
    }
    let get3 = |names: [&str; 3]| -> Result<Vec<Vec3>> {
        let [x, y, z] = [img.channel(names[0], path)?, img.channel(names[1], path)?, img.channel(names[2], path)?];
        Ok((0..x.len()).map(|i| Vec3::new(x[i], y[i], z[i])).collect())
    };
    let color = get3(["R", "G", "B"])?;
    let albedo = get3(["albedo.R", "albedo.G", "albedo.B"])?;
    let normal = get3(["normal.X", "normal.Y", "normal.Z"])?;
    let variance = get3(["variance.R", "variance.G", "variance.B"])?;
    let depth = img.channel("depth.Z", path)?;
    let vis = img.channel("visibility.Y", path)?;
    let emission = if img.channels.contains_key("emission.R") {
        get3(["emission.R", "emission.G", "emission.B"])?
    } else {
        vec![Vec3::ZERO; b.len()]
    };
    for i in 0..b.len() {
        let n = b.spp[i] as f32;
        b.color_sum[i] = color[i] * n;
        b.albedo_sum[i] = albedo[i] * n;
        b.normal_sum[i] = normal[i] * n;
        b.depth_sum[i] = depth[i] * n;
        b.visibility_sum[i] = vis[i] * n;
        b.emission_sum[i] = emission[i] * n;
        // sum of squares = (n - 1) var + n mean^2
        b.color_sq_sum[i] = variance[i] * (n - 1.0).max(0.0) + color[i] * color[i] * n;
    }
    Ok(b)
}

/// How linear radiance becomes a displayable 8-bit value.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum ToneMap {
    /// Scale by 2^exposure and clip to [0, 1].
    Clamp {
        /// Exposure in stops.
        exposure: f32,
    },
    /// Scale by 2^exposure, then the ACES filmic fit of Narkowicz (2015).
    Filmic {
        /// Exposure in stops.
        exposure: f32,
    },
}

impl Default for ToneMap {
    fn default() -> Self {
        ToneMap::Filmic { exposure: 0.0 }
    }
}

impl ToneMap {
    /// Maps one linear value to display-linear [0, 1].
    pub fn apply(self, x: f32) -> f32 {
        let x = if x.is_finite() { x.max(0.0) } else { 0.0 };
        match self {
            ToneMap::Clamp { exposure } => (x * exposure.exp2()).min(1.0),
            ToneMap::Filmic { exposure } => {
                let x = x * exposure.exp2();
                ((x * (2.51 * x + 0.03)) / (x * (2.43 * x + 0.59) + 0.14)).clamp(0.0, 1.0)
            }
        }
    }
}

/// The sRGB transfer function (linear [0, 1] to encoded [0, 1]).
pub fn linear_to_srgb(x: f32) -> f32 {
    if x <= 0.003_130_8 {
        12.92 * x
    } else {
        1.055 * x.powf(1.0 / 2.4) - 0.055
    }
}

/// Writes linear RGB pixels as a tone-mapped sRGB PNG.
pub fn write_png(path: &Path, width: u32, height: u32, pixels: &[Vec3], tone: ToneMap) -> Result<()> {
    if width == 0 || height == 0 {
        return Err(RenderError::Image {
            path: path.to_path_buf(),
            message: format!("a {width}x{height} image has no pixels; width and height must be at least 1"),
        });
    }
    if pixels.len() != width as usize * height as usize {
        return Err(RenderError::Image {
            path: path.to_path_buf(),
            message: format!("{} pixels for a {width}x{height} image", pixels.len()),
        });
    }
    // tone mapping is per pixel: in parallel, the same bytes on any thread count
    let bytes: Vec<u8> = pixels
        .par_iter()
        .flat_map_iter(|c| c.to_array().map(|v| (linear_to_srgb(tone.apply(v)) * 255.0 + 0.5) as u8))
        .collect();
    write_png_rgb8(path, width, height, &bytes)
}

/// Writes 8-bit RGB bytes (`width * height * 3`, rows top down) as a PNG, atomically, with
/// the fast deflate: a preview, where encoding time matters more than a few per cent of
/// file size.
pub fn write_png_rgb8(path: &Path, width: u32, height: u32, rgb: &[u8]) -> Result<()> {
    use image::ImageEncoder;
    if rgb.len() != width as usize * height as usize * 3 {
        return Err(RenderError::Image {
            path: path.to_path_buf(),
            message: format!(
                "{} bytes for a {width}x{height} RGB image ({} expected)",
                rgb.len(),
                width as usize * height as usize * 3
            ),
        });
    }
    let failed = |e: image::ImageError| RenderError::Image {
        path: path.to_path_buf(),
        message: format!("could not write PNG: {e}"),
    };
    write_atomically(path, |tmp| {
        let mut file = BufWriter::new(File::create(tmp).map_err(|e| RenderError::io(tmp, e))?);
        image::codecs::png::PngEncoder::new_with_quality(
            &mut file,
            image::codecs::png::CompressionType::Fast,
            image::codecs::png::FilterType::Adaptive,
        )
        .write_image(rgb, width, height, image::ExtendedColorType::Rgb8)
        .map_err(failed)?;
        std::io::Write::flush(&mut file).map_err(|e| RenderError::io(tmp, e))
    })
}
