//! Materials: a BSDF plus emission. BSDFs are evaluated and sampled in the
//! local shading frame (z = shading normal).

use glam::Vec3;

use crate::textures::TextureId;

/// Index into [`crate::Scene::materials`].
pub type MaterialId = u32;

/// Where a material's reflectance comes from.
#[derive(Clone, Debug, PartialEq)]
pub enum Albedo {
    /// The same RGB everywhere.
    Constant(Vec3),
    /// Looked up in [`crate::Scene::textures`] at the hit's texture coordinates.
    Texture(TextureId),
}

/// The scattering part of a material.
#[derive(Clone, Debug, PartialEq)]
pub enum Bsdf {
    /// Lambertian diffuse reflection.
    Diffuse {
        /// Reflectance in [0, 1].
        albedo: Albedo,
    },
    /// A rough (GGX) metal; `albedo` is the Schlick F0 tint. Roughness 0 is a mirror.
    Conductor {
        /// Normal-incidence reflectance.
        albedo: Albedo,
        /// GGX alpha (perceptual roughness squared), 0 = perfect mirror.
        roughness: f32,
    },
    /// Glass: refraction and Fresnel reflection. Roughness 0 is smooth (delta).
    Dielectric {
        /// Index of refraction of the inside (outside is 1).
        ior: f32,
        /// GGX alpha, 0 = smooth.
        roughness: f32,
        /// Transmission tint, 1 = clear.
        tint: Vec3,
    },
    /// Glossy plastic: a diffuse base under a dielectric GGX coating.
    Glossy {
        /// Diffuse base reflectance.
        albedo: Albedo,
        /// GGX alpha of the coating.
        roughness: f32,
        /// Index of refraction of the coating.
        ior: f32,
    },
}

/// A surface's BSDF and emitted radiance. Emission is one-sided (front face).
#[derive(Clone, Debug, PartialEq)]
pub struct Material {
    /// Name used in error messages and scene files.
    pub name: String,
    /// How the surface scatters light.
    pub bsdf: Bsdf,
    /// Emitted radiance (zero for non-emitters).
    pub emission: Vec3,
}
