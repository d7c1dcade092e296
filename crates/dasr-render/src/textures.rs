//! Textures: image textures (MTL `map_Kd`, decoded through `image` by the
//! loaders and handed over as sRGB bytes or linear texels) and procedural
//! ones (checker, fractal value noise, marble) that give generated training
//! scenes varied texture without any asset files. Colours are linear RGB.
//!
//! Texture coordinates follow OBJ: (0, 0) is the *bottom* left of an image,
//! v grows upwards, and every texture wraps (repeats) outside [0, 1).

use glam::{Vec2, Vec3};

use crate::error::{RenderError, Result};

/// Index into [`crate::Scene::textures`].
pub type TextureId = usize;

/// A decoded image texture, linear RGB, rows top to bottom.
#[derive(Clone, Debug, PartialEq)]
pub struct ImageTexture {
    /// Width in texels.
    pub width: u32,
    /// Height in texels.
    pub height: u32,
    /// Linear RGB texels, `width * height` of them, row-major from the top.
    pub texels: Vec<Vec3>,
}

/// A texture: a function from texture coordinates to linear RGB.
#[derive(Clone, Debug, PartialEq)]
pub enum Texture {
    /// An image, bilinearly filtered, wrapping.
    Image(ImageTexture),
    /// A checkerboard of two colours with `scale` squares per unit of uv.
    Checker {
        /// First colour.
        a: Vec3,
        /// Second colour.
        b: Vec3,
        /// Squares per unit of texture coordinate.
        scale: f32,
    },
    /// Fractal (fBm) value noise blending `a` (noise 0) to `b` (noise 1).
    Noise {
        /// Colour where the noise is 0.
        a: Vec3,
        /// Colour where the noise is 1.
        b: Vec3,
        /// Lattice cells of the first octave per unit of uv.
        scale: f32,
        /// Number of octaves, each at twice the frequency and half the
        /// amplitude of the previous (clamped to 1..=8).
        octaves: u32,
        /// Selects an independent noise pattern.
        seed: u32,
    },
    /// Marble: sinusoidal veins along u, displaced by fractal noise.
    Marble {
        /// Colour of the background.
        a: Vec3,
        /// Colour of the veins.
        b: Vec3,
        /// Veins per unit of u.
        scale: f32,
        /// How far the noise displaces the veins (0 = straight stripes).
        turbulence: f32,
        /// Selects an independent noise pattern.
        seed: u32,
    },
}

// ---------------------------------------------------------------------------
// Image textures
// ---------------------------------------------------------------------------

/// The sRGB electro-optical transfer function: an encoded value in [0, 1]
/// to linear.
#[inline]
pub fn srgb_to_linear(c: f32) -> f32 {
    if c <= 0.04045 {
        c / 12.92
    } else {
        ((c + 0.055) / 1.055).powf(2.4)
    }
}

/// Colour of an image texture whose texels do not match its size.
const BROKEN_IMAGE_COLOUR: Vec3 = Vec3::new(1.0, 0.0, 1.0);

impl ImageTexture {
    /// An image from 8-bit sRGB-encoded RGB bytes (3 per texel, rows from
    /// the top), converted to linear.
    pub fn from_srgb8(width: u32, height: u32, rgb: &[u8]) -> Result<ImageTexture> {
        let n = width as usize * height as usize;
        if width == 0 || height == 0 || rgb.len() != 3 * n {
            return Err(RenderError::InvalidScene(format!(
                "image texture of {width}x{height} texels needs {} RGB bytes, got {}",
                3 * n,
                rgb.len()
            )));
        }
        let lut: Vec<f32> = (0..256).map(|i| srgb_to_linear(i as f32 / 255.0)).collect();
        let texels = rgb
            .chunks_exact(3)
            .map(|p| Vec3::new(lut[p[0] as usize], lut[p[1] as usize], lut[p[2] as usize]))
            .collect();
        Ok(ImageTexture { width, height, texels })
    }

    /// An image from linear texels (rows from the top); non-finite or
    /// negative values are replaced by 0.
    pub fn from_linear(width: u32, height: u32, texels: Vec<Vec3>) -> Result<ImageTexture> {
        let n = width as usize * height as usize;
        if width == 0 || height == 0 || texels.len() != n {
            return Err(RenderError::InvalidScene(format!(
                "image texture of {width}x{height} texels needs {n} texels, got {}",
                texels.len()
            )));
        }
        let texels = texels
            .into_iter()
            .map(|t| Vec3::from_array(t.to_array().map(|c| if c.is_finite() { c.max(0.0) } else { 0.0 })))
            .collect();
        Ok(ImageTexture { width, height, texels })
    }

    /// Bilinear lookup with wrapping; texel centres sit at half-integers.
    #[inline]
    pub fn eval(&self, uv: Vec2) -> Vec3 {
        let (w, h) = (self.width as usize, self.height as usize);
        if w == 0 || h == 0 || self.texels.len() != w * h {
            return BROKEN_IMAGE_COLOUR;
        }
        let u = if uv.x.is_finite() { uv.x } else { 0.0 };
        let v = if uv.y.is_finite() { uv.y } else { 0.0 };
        // Wrap first so large coordinates keep their fractional precision.
        let x = (u - u.floor()) * w as f32 - 0.5;
        let y = ((1.0 - v) - (1.0 - v).floor()) * h as f32 - 0.5;
        let (x0, y0) = (x.floor(), y.floor());
        let (fx, fy) = (x - x0, y - y0);
        // After wrapping, x0 is in -1 ..= w - 1: wrap by comparison, not division.
        let wrap_pair = |i: f32, n: usize| {
            let i = i as i64;
            let a = if i < 0 { n - 1 } else { (i as usize).min(n - 1) };
            let b = if i + 1 >= n as i64 { 0 } else { (i + 1).max(0) as usize };
            (a, b)
        };
        let (xa, xb) = wrap_pair(x0, w);
        let (ya, yb) = wrap_pair(y0, h);
        let t = |x: usize, y: usize| self.texels[y * w + x];
        let top = t(xa, ya).lerp(t(xb, ya), fx);
        let bottom = t(xa, yb).lerp(t(xb, yb), fx);
        top.lerp(bottom, fy)
    }
}

// ---------------------------------------------------------------------------
// Procedural textures
// ---------------------------------------------------------------------------

/// A 32-bit integer hash (lowbias32 by C. Wellons) of a lattice point.
#[inline]
fn hash2(x: i32, y: i32, seed: u32) -> u32 {
    let mut h =
        (x as u32).wrapping_mul(0x8da6_b343) ^ (y as u32).wrapping_mul(0xd816_3841) ^ seed.wrapping_mul(0xcb1a_b31f);
    h ^= h >> 16;
    h = h.wrapping_mul(0x7feb_352d);
    h ^= h >> 15;
    h = h.wrapping_mul(0x846c_a68b);
    h ^= h >> 16;
    h
}

/// Value noise in [0, 1]: random values on the integer lattice, smoothly
/// (C¹) interpolated.
#[inline]
fn value_noise(p: Vec2, seed: u32) -> f32 {
    // Far from the origin f32 has no fractional bits left anyway; clamping
    // keeps the lattice arithmetic finite (and maps NaN to the bound).
    let p = p.clamp(Vec2::splat(-1e7), Vec2::splat(1e7));
    let (fx, fy) = (p.x.floor(), p.y.floor());
    let (ix, iy) = (fx as i32, fy as i32);
    let (tx, ty) = (p.x - fx, p.y - fy);
    let s = |t: f32| t * t * (3.0 - 2.0 * t);
    let (sx, sy) = (s(tx), s(ty));
    let val = |dx: i32, dy: i32| hash2(ix.wrapping_add(dx), iy.wrapping_add(dy), seed) as f32 * (1.0 / u32::MAX as f32);
    let a = val(0, 0) + (val(1, 0) - val(0, 0)) * sx;
    let b = val(0, 1) + (val(1, 1) - val(0, 1)) * sx;
    (a + (b - a) * sy).clamp(0.0, 1.0)
}

/// Fractal sum of `octaves` value-noise octaves, normalised to [0, 1].
#[inline]
fn fbm(p: Vec2, octaves: u32, seed: u32) -> f32 {
    let octaves = octaves.clamp(1, 8);
    let (mut sum, mut norm, mut amp, mut freq) = (0.0, 0.0, 1.0, 1.0);
    for o in 0..octaves {
        sum += amp * value_noise(p * freq, seed.wrapping_add(o.wrapping_mul(0x9e37_79b9)));
        norm += amp;
        amp *= 0.5;
        freq *= 2.0;
    }
    sum / norm
}

/// Finite texture coordinates (non-finite components become 0).
#[inline]
fn finite_uv(uv: Vec2) -> Vec2 {
    Vec2::new(if uv.x.is_finite() { uv.x } else { 0.0 }, if uv.y.is_finite() { uv.y } else { 0.0 })
}

/// A blend weight in [0, 1] (NaN, from NaN parameters, becomes 0).
#[inline]
fn finite_weight(t: f32) -> f32 {
    if t.is_finite() {
        t.clamp(0.0, 1.0)
    } else {
        0.0
    }
}

impl Texture {
    /// Linear RGB at texture coordinates `uv`; finite for any input.
    #[inline]
    pub fn eval(&self, uv: Vec2) -> Vec3 {
        match self {
            Texture::Image(image) => image.eval(uv),
            Texture::Checker { a, b, scale } => {
                let p = finite_uv(uv) * *scale;
                let parity = (p.x.floor() as i64).wrapping_add(p.y.floor() as i64) & 1;
                if parity == 0 {
                    *a
                } else {
                    *b
                }
            }
            Texture::Noise { a, b, scale, octaves, seed } => {
                let t = fbm(finite_uv(uv) * *scale, *octaves, *seed);
                a.lerp(*b, finite_weight(t))
            }
            Texture::Marble { a, b, scale, turbulence, seed } => {
                let p = finite_uv(uv) * *scale;
                let phase = p.x + turbulence * fbm(p, 5, *seed);
                let t = 0.5 + 0.5 * (std::f32::consts::TAU * phase).sin();
                // Sharpen into veins.
                a.lerp(*b, finite_weight(t * t * t))
            }
        }
    }

    /// A short label of the texture's kind, for diagnostics.
    pub fn kind(&self) -> &'static str {
        match self {
            Texture::Image(_) => "image",
            Texture::Checker { .. } => "checker",
            Texture::Noise { .. } => "noise",
            Texture::Marble { .. } => "marble",
        }
    }
}
