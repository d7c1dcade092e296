//! Triangle meshes: the only geometric primitive. Loaded from OBJ/MTL through
//! tobj (see `obj` module) or built in code by the scene generators.

use glam::{Vec2, Vec3};

use crate::materials::MaterialId;

/// An indexed triangle mesh in object space.
///
/// `normals` and `uvs` are either empty (absent) or have one entry per
/// position. `material_ids` has one entry per triangle and indexes
/// [`crate::Scene::materials`].
#[derive(Clone, Debug, Default)]
pub struct TriangleMesh {
    /// Name used in error messages (the OBJ object name, or a generator's label).
    pub name: String,
    /// Vertex positions.
    pub positions: Vec<Vec3>,
    /// Per-vertex shading normals (empty: use the geometric normal).
    pub normals: Vec<Vec3>,
    /// Per-vertex texture coordinates (empty: (0, 0) everywhere).
    pub uvs: Vec<Vec2>,
    /// Vertex indices, three per triangle.
    pub indices: Vec<[u32; 3]>,
    /// One material per triangle.
    pub material_ids: Vec<MaterialId>,
}
