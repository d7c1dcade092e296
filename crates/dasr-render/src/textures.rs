//! Textures: image textures (MTL `map_Kd`, decoded through `image`) and
//! procedural ones. Colours are linear RGB.

use glam::Vec3;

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
}
