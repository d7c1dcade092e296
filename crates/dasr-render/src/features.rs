//! Which rendering features a scene uses, detected once per scene, so the
//! renderer can pick a kernel that leaves the absent ones out of its hot loop.
//!
//! The integrator is monomorphised over the three features whose cost sits
//! on every ray or every hit: motion (time sampling and instance-space
//! transforms), depth of field (lens sampling) and textures (uv
//! interpolation and lookups). The others cost nothing when absent by
//! construction: a scene without an environment never evaluates one, one
//! without emitters never samples them, and the BSDF is an enum whose unused
//! variants are never taken.

use std::fmt;

use crate::materials::Bsdf;
use crate::scene::Scene;

/// The features a scene uses.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct SceneFeatures {
    /// Some instance moves over the shutter.
    pub motion: bool,
    /// The camera has a finite aperture.
    pub depth_of_field: bool,
    /// Some material's albedo comes from a texture.
    pub textures: bool,
    /// Some material is a conductor or glossy plastic.
    pub glossy: bool,
    /// Some material is a dielectric.
    pub glass: bool,
    /// The scene has an environment with non-zero radiance.
    pub environment: bool,
    /// The scene has emissive triangles.
    pub area_lights: bool,
}

impl SceneFeatures {
    /// Detects the features of `scene`. Only materials referenced by some
    /// instance's triangles count; `motion` counts only non-zero translations.
    pub fn detect(scene: &Scene) -> SceneFeatures {
        let mut used = vec![false; scene.materials.len()];
        let mut motion = false;
        for inst in &scene.instances {
            let Some(mesh) = scene.meshes.get(inst.mesh) else { continue };
            if mesh.indices.is_empty() {
                continue;
            }
            if inst.motion.is_some_and(|m| m.translation != glam::Vec3::ZERO) {
                motion = true;
            }
            match inst.material_override {
                Some(m) => {
                    if let Some(u) = used.get_mut(m as usize) {
                        *u = true;
                    }
                }
                None => {
                    for &m in &mesh.material_ids {
                        if let Some(u) = used.get_mut(m as usize) {
                            *u = true;
                        }
                    }
                }
            }
        }
        let mut f = SceneFeatures {
            motion,
            depth_of_field: scene.camera.aperture_radius > 0.0,
            environment: scene.environment.as_ref().is_some_and(|e| e.average_radiance().max_element() > 0.0),
            ..SceneFeatures::default()
        };
        for (m, _) in scene.materials.iter().zip(&used).filter(|(_, &u)| u) {
            f.textures |= m.bsdf.is_textured();
            f.glossy |= matches!(m.bsdf, Bsdf::Conductor { .. } | Bsdf::Glossy { .. });
            f.glass |= matches!(m.bsdf, Bsdf::Dielectric { .. });
            f.area_lights |= m.emission.max_element() > 0.0;
        }
        f
    }

    /// Every feature on: the general kernel.
    pub fn all() -> SceneFeatures {
        SceneFeatures {
            motion: true,
            depth_of_field: true,
            textures: true,
            glossy: true,
            glass: true,
            environment: true,
            area_lights: true,
        }
    }
}

impl fmt::Display for SceneFeatures {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let names = [
            (self.motion, "motion"),
            (self.depth_of_field, "depth-of-field"),
            (self.textures, "textures"),
            (self.glossy, "glossy"),
            (self.glass, "glass"),
            (self.environment, "environment"),
            (self.area_lights, "area-lights"),
        ];
        let on: Vec<&str> = names.iter().filter(|(b, _)| *b).map(|(_, n)| *n).collect();
        if on.is_empty() {
            write!(f, "(none)")
        } else {
            write!(f, "{}", on.join(", "))
        }
    }
}
