//! Checks that geometry and scenes can be rendered, shared by the OBJ
//! loader, the scene file, the generators and library users who build
//! scenes in code: finite vertices, normals and texture coordinates,
//! indices and material/texture references in range, material, texture and
//! environment parameters by the rules of [`crate::value_rules`]. Zero-area triangles are not an error: they can never be hit,
//! so [`TriangleMesh::remove_degenerate_triangles`] drops and counts them
//! (the OBJ loader does this and logs the count).

use glam::Vec3;

use crate::error::{RenderError, Result};
use crate::materials::{Albedo, Bsdf, Material};
use crate::mesh::TriangleMesh;
use crate::scene::Scene;
use crate::textures::Texture;
use crate::value_rules as rules;

/// What [`Scene::validate`] found in a valid scene.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct SceneSummary {
    /// Triangles over all instances.
    pub triangles: usize,
    /// Emissive triangles over all instances (area lights).
    pub emissive_triangles: usize,
    /// Whether an environment light is present (and not black).
    pub has_environment: bool,
    /// Instances with linear motion.
    pub moving_instances: usize,
}

impl SceneSummary {
    /// True when anything emits light: an emissive triangle or an environment.
    pub fn has_light(&self) -> bool {
        self.emissive_triangles > 0 || self.has_environment
    }
}

impl std::fmt::Display for SceneSummary {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "{} triangles ({} emissive), {} moving instances, {}",
            self.triangles,
            self.emissive_triangles,
            self.moving_instances,
            if self.has_environment { "environment light" } else { "no environment" }
        )
    }
}

impl TriangleMesh {
    /// Checks that the mesh can be rendered with `material_count` materials:
    /// finite positions, normals (of non-zero length) and uvs; normals and uvs empty or one per
    /// position; one material id per triangle, in range; every index in
    /// range. The error names the mesh and the first offending element.
    pub fn validate(&self, material_count: usize) -> Result<()> {
        let bad = |message: String| Err(RenderError::InvalidMesh { mesh: self.name.clone(), message });
        let n = self.positions.len();
        if let Some(i) = self.positions.iter().position(|p| !p.is_finite()) {
            return bad(format!("vertex {i} has a non-finite position {}", self.positions[i]));
        }
        for (i, p) in self.positions.iter().enumerate() {
            rules::coordinate(&format!("vertex {i} position"), *p).or_else(bad)?;
        }
        if !self.normals.is_empty() {
            if self.normals.len() != n {
                return bad(format!("{} normals for {n} vertices", self.normals.len()));
            }
            if let Some(i) = self.normals.iter().position(|v| !v.is_finite()) {
                return bad(format!("vertex {i} has a non-finite normal {}", self.normals[i]));
            }
            if let Some(i) = self.normals.iter().position(|v| v.length_squared() <= 1e-20) {
                return bad(format!("vertex {i} has a zero-length normal"));
            }
        }
        if !self.uvs.is_empty() {
            if self.uvs.len() != n {
                return bad(format!("{} texture coordinates for {n} vertices", self.uvs.len()));
            }
            if let Some(i) = self.uvs.iter().position(|v| !v.is_finite()) {
                return bad(format!("vertex {i} has non-finite texture coordinates {}", self.uvs[i]));
            }
        }
        if self.material_ids.len() != self.indices.len() {
            return bad(format!("{} material ids for {} triangles", self.material_ids.len(), self.indices.len()));
        }
        for (t, tri) in self.indices.iter().enumerate() {
            if let Some(&i) = tri.iter().find(|&&i| i as usize >= n) {
                return bad(format!("triangle {t} refers to vertex {i} but there are only {n} vertices"));
            }
        }
        if let Some(t) = self.material_ids.iter().position(|&m| m as usize >= material_count) {
            return bad(format!(
                "triangle {t} uses material {} but there are only {material_count} materials",
                self.material_ids[t]
            ));
        }
        Ok(())
    }

    /// Twice the area of triangle `t` (the length of its edge cross
    /// product); 0 for out-of-range indices.
    pub fn triangle_double_area(&self, t: usize) -> f32 {
        let Some(tri) = self.indices.get(t) else { return 0.0 };
        if tri.iter().any(|&i| i as usize >= self.positions.len()) {
            return 0.0;
        }
        let [a, b, c] = tri.map(|i| self.positions[i as usize]);
        (b - a).cross(c - a).length()
    }

    /// Removes triangles with zero area (collinear or repeated vertices,
    /// relative to the triangle's size at f32 precision, or non-finite) and
    /// returns how many were dropped. They can never be hit by a ray, so
    /// dropping them changes nothing in the image.
    pub fn remove_degenerate_triangles(&mut self) -> usize {
        let before = self.indices.len();
        let keep: Vec<bool> = (0..before)
            .map(|t| {
                let tri = self.indices[t];
                if tri.iter().any(|&i| i as usize >= self.positions.len()) {
                    return true; // left for validate() to report
                }
                let [a, b, c] = tri.map(|i| self.positions[i as usize]);
                let scale = (b - a).length_squared().max((c - a).length_squared()).max((c - b).length_squared());
                let area2 = (b - a).cross(c - a).length();
                area2.is_finite() && area2 > 1e-7 * scale
            })
            .collect();
        let mut k = keep.iter();
        self.indices.retain(|_| *k.next().unwrap_or(&true));
        if self.material_ids.len() == before {
            let mut k = keep.iter();
            self.material_ids.retain(|_| *k.next().unwrap_or(&true));
        }
        before - self.indices.len()
    }

    /// Axis-aligned bounds of the vertices, `None` for an empty mesh.
    pub fn bounds(&self) -> Option<(Vec3, Vec3)> {
        let first = *self.positions.first()?;
        Some(self.positions.iter().fold((first, first), |(lo, hi), &p| (lo.min(p), hi.max(p))))
    }
}

/// Checks one material's parameters and texture references by [`crate::value_rules`].
pub(crate) fn check_material(m: &Material, index: usize, texture_count: usize) -> Result<()> {
    let bad = |what: String| Err(RenderError::InvalidScene(format!("material {index} '{}': {what}", m.name)));
    let albedo_ok = |a: &Albedo| -> rules::Rule {
        match a {
            Albedo::Constant(c) => rules::reflectance("albedo", *c),
            Albedo::Texture(t) if *t >= texture_count => {
                Err(format!("uses texture {t} but there are only {texture_count} textures"))
            }
            Albedo::Texture(_) => Ok(()),
        }
    };
    match &m.bsdf {
        Bsdf::Diffuse { albedo } => albedo_ok(albedo).or_else(bad)?,
        Bsdf::Conductor { albedo, roughness } => {
            albedo_ok(albedo).or_else(bad)?;
            rules::roughness("roughness", *roughness).or_else(bad)?;
        }
        Bsdf::Dielectric { ior, roughness, tint } => {
            rules::ior("ior", *ior).or_else(bad)?;
            rules::roughness("roughness", *roughness).or_else(bad)?;
            rules::reflectance("tint", *tint).or_else(bad)?;
        }
        Bsdf::Glossy { albedo, roughness, ior } => {
            albedo_ok(albedo).or_else(bad)?;
            rules::roughness("roughness", *roughness).or_else(bad)?;
            rules::ior("ior", *ior).or_else(bad)?;
        }
    }
    rules::radiance("emission", m.emission).or_else(bad)
}

/// Checks one texture's parameters by [`crate::value_rules`].
pub(crate) fn check_texture(t: &Texture, index: usize) -> Result<()> {
    let bad = |what: String| Err(RenderError::InvalidScene(format!("texture {index}: {what}")));
    match t {
        Texture::Image(img) => {
            if img.width == 0 || img.height == 0 || img.texels.len() != img.width as usize * img.height as usize {
                return bad(format!("{}x{} image with {} texels", img.width, img.height, img.texels.len()));
            }
            if img.texels.iter().any(|c| !c.is_finite()) {
                return bad("non-finite texel".into());
            }
        }
        Texture::Checker { a, b, scale } => {
            rules::reflectance("checker colour a", *a).or_else(bad)?;
            rules::reflectance("checker colour b", *b).or_else(bad)?;
            rules::texture_scale("checker scale", *scale).or_else(bad)?;
        }
        Texture::Noise { a, b, scale, octaves, seed: _ } => {
            rules::reflectance("noise colour a", *a).or_else(bad)?;
            rules::reflectance("noise colour b", *b).or_else(bad)?;
            rules::texture_scale("noise scale", *scale).or_else(bad)?;
            rules::octaves("noise octaves", *octaves).or_else(bad)?;
        }
        Texture::Marble { a, b, scale, turbulence, seed: _ } => {
            rules::reflectance("marble colour a", *a).or_else(bad)?;
            rules::reflectance("marble colour b", *b).or_else(bad)?;
            rules::texture_scale("marble scale", *scale).or_else(bad)?;
            rules::turbulence("marble turbulence", *turbulence).or_else(bad)?;
        }
    }
    Ok(())
}

impl Scene {
    /// Checks that every part of the scene can be rendered: each mesh
    /// ([`TriangleMesh::validate`]), instance references (mesh, material
    /// override) and finite transforms and motion, material parameters and
    /// texture references, textures, environment radiance. Does not require
    /// a light: a scene without one is valid and renders black; check
    /// [`SceneSummary::has_light`] where that matters.
    pub fn validate(&self) -> Result<SceneSummary> {
        for (i, t) in self.textures.iter().enumerate() {
            check_texture(t, i)?;
        }
        for (i, m) in self.materials.iter().enumerate() {
            check_material(m, i, self.textures.len())?;
        }
        for mesh in &self.meshes {
            mesh.validate(self.materials.len())?;
        }
        let mut summary = SceneSummary::default();
        for (i, inst) in self.instances.iter().enumerate() {
            let bad = |what: String| Err(RenderError::InvalidScene(format!("instance {i}: {what}")));
            let Some(mesh) = self.meshes.get(inst.mesh) else {
                return bad(format!("refers to mesh {} but there are only {} meshes", inst.mesh, self.meshes.len()));
            };
            if !(inst.transform.matrix3.is_finite() && inst.transform.translation.is_finite()) {
                return bad("transform is not finite".into());
            }
            let inst_err = |what: String| RenderError::InvalidScene(format!("instance {i}: {what}"));
            rules::coordinate("translation", inst.transform.translation.into()).map_err(inst_err)?;
            let m3 = inst.transform.matrix3;
            for (axis, c) in [("x", m3.x_axis), ("y", m3.y_axis), ("z", m3.z_axis)] {
                rules::coordinate(&format!("transform {axis} axis"), c.into()).map_err(inst_err)?;
            }
            if inst.transform.matrix3.determinant().abs() < 1e-12 {
                return bad("transform is singular".into());
            }
            if let Some(m) = inst.motion {
                if !m.translation.is_finite() {
                    return bad("motion is not finite".into());
                }
                rules::coordinate("motion", m.translation).map_err(inst_err)?;
                summary.moving_instances += 1;
            }
            if let Some(m) = inst.material_override {
                if m as usize >= self.materials.len() {
                    return bad(format!("material override {m} but there are only {} materials", self.materials.len()));
                }
            }
            summary.triangles += mesh.indices.len();
            let emissive = |m: u32| self.materials.get(m as usize).is_some_and(|m| m.emission.max_element() > 0.0);
            summary.emissive_triangles += match inst.material_override {
                Some(m) => {
                    if emissive(m) {
                        mesh.indices.len()
                    } else {
                        0
                    }
                }
                None => mesh.material_ids.iter().filter(|&&m| emissive(m)).count(),
            };
        }
        if let Some(env) = &self.environment {
            use crate::environment::Environment;
            let radiances: Vec<(&str, Vec3)> = match env {
                Environment::Constant(c) => vec![("environment radiance", *c)],
                Environment::Sky { zenith, horizon, ground } => {
                    vec![("sky zenith", *zenith), ("sky horizon", *horizon), ("sky ground", *ground)]
                }
            };
            for (what, c) in &radiances {
                rules::radiance(what, *c).map_err(RenderError::InvalidScene)?;
            }
            let lit = radiances.iter().any(|(_, c)| c.max_element() > 0.0);
            summary.has_environment = lit;
        }
        Ok(summary)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::Vec2;

    fn tri_mesh() -> TriangleMesh {
        TriangleMesh {
            name: "t".into(),
            positions: vec![Vec3::ZERO, Vec3::X, Vec3::Y, Vec3::X * 2.0],
            normals: vec![],
            uvs: vec![Vec2::ZERO; 4],
            indices: vec![[0, 1, 2], [0, 1, 3], [0, 0, 2]],
            material_ids: vec![0, 0, 0],
        }
    }

    #[test]
    fn degenerate_triangles_are_dropped_and_counted() {
        let mut m = tri_mesh();
        assert_eq!(m.remove_degenerate_triangles(), 2);
        assert_eq!(m.indices, vec![[0, 1, 2]]);
        assert_eq!(m.material_ids.len(), 1);
        m.validate(1).unwrap();
    }

    #[test]
    fn summary_prints_itself() {
        let s = SceneSummary { triangles: 12, emissive_triangles: 2, has_environment: false, moving_instances: 1 };
        assert_eq!(s.to_string(), "12 triangles (2 emissive), 1 moving instances, no environment");
    }

    #[test]
    fn invalid_meshes_name_the_problem() {
        let mut m = tri_mesh();
        m.positions[1].x = f32::NAN;
        assert!(m.validate(1).unwrap_err().to_string().contains("non-finite position"));
        let mut m = tri_mesh();
        m.indices[0][2] = 9;
        assert!(m.validate(1).unwrap_err().to_string().contains("vertex 9"));
        let m = tri_mesh();
        assert!(m.validate(0).unwrap_err().to_string().contains("material 0"));
        let mut m = tri_mesh();
        m.normals = vec![Vec3::Y];
        assert!(m.validate(1).is_err());
    }
}
