//! The scene description: what is in the world, before any acceleration
//! structure is built. Plain data with public fields, so generators, scene
//! files and library users build it the same way.

use glam::{Affine3A, Vec3};

use crate::camera::Camera;
use crate::environment::Environment;
use crate::materials::{Material, MaterialId};
use crate::mesh::TriangleMesh;
use crate::textures::Texture;

/// Linear motion of an instance over the normalised shutter time t in [0, 1]:
/// the instance's transform at time t is `translate(t * translation) * transform`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Motion {
    /// World-space displacement between t = 0 and t = 1.
    pub translation: Vec3,
}

/// One placement of a mesh in the world.
#[derive(Clone, Debug, PartialEq)]
pub struct Instance {
    /// Index into [`Scene::meshes`].
    pub mesh: usize,
    /// Object-to-world transform at t = 0.
    pub transform: Affine3A,
    /// Linear motion over the shutter, `None` for a static instance.
    pub motion: Option<Motion>,
    /// Replaces every triangle's material when set.
    pub material_override: Option<MaterialId>,
}

impl Instance {
    /// A static instance of `mesh` with the given transform.
    pub fn new(mesh: usize, transform: Affine3A) -> Self {
        Instance { mesh, transform, motion: None, material_override: None }
    }
}

/// Everything needed to render one view.
#[derive(Clone, Debug, Default)]
pub struct Scene {
    /// Meshes in object space.
    pub meshes: Vec<TriangleMesh>,
    /// Materials, indexed by [`MaterialId`].
    pub materials: Vec<Material>,
    /// Textures, indexed by [`crate::textures::TextureId`].
    pub textures: Vec<Texture>,
    /// Placements of meshes in the world.
    pub instances: Vec<Instance>,
    /// The camera.
    pub camera: Camera,
    /// Radiance for rays that escape, `None` for black.
    pub environment: Option<Environment>,
}

impl Scene {
    /// Adds a material and returns its id.
    pub fn add_material(&mut self, material: Material) -> MaterialId {
        self.materials.push(material);
        (self.materials.len() - 1) as MaterialId
    }

    /// Adds a texture and returns its id.
    pub fn add_texture(&mut self, texture: Texture) -> usize {
        self.textures.push(texture);
        self.textures.len() - 1
    }

    /// Adds a mesh (not yet placed) and returns its index.
    pub fn add_mesh(&mut self, mesh: TriangleMesh) -> usize {
        self.meshes.push(mesh);
        self.meshes.len() - 1
    }

    /// Places a mesh with a static transform and returns the instance index.
    pub fn add_instance(&mut self, instance: Instance) -> usize {
        self.instances.push(instance);
        self.instances.len() - 1
    }
}
