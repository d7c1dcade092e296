//! A small builder over [`Scene`] for scenes written in code (the showcase
//! scenes and the procedural generator): one-line materials, placing meshes,
//! and rooms with window openings. Also the deterministic random number
//! generator the generators use, so a seed means the same scene on every
//! platform and every version of the `rand` crate.

use glam::{Affine3A, Vec2, Vec3};

use crate::camera::Camera;
use crate::environment::Environment;
use crate::materials::{Albedo, Bsdf, Material, MaterialId};
use crate::mesh::TriangleMesh;
use crate::scene::{Instance, Motion, Scene};
use crate::shapes;
use crate::textures::Texture;

/// SplitMix64: a tiny, fast, well-mixed generator with a fixed algorithm,
/// so generated scenes never change with a dependency's version.
#[derive(Clone, Debug)]
pub struct SceneRng(u64);

impl SceneRng {
    /// A generator for `seed` (any value, including 0).
    pub fn new(seed: u64) -> Self {
        SceneRng(seed ^ 0x5DEE_CE66_D1CE_4E5B)
    }

    /// The next 64 random bits.
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// Uniform in [0, 1).
    pub fn f32(&mut self) -> f32 {
        (self.next_u64() >> 40) as f32 / (1u64 << 24) as f32
    }

    /// Uniform in [lo, hi).
    pub fn range(&mut self, lo: f32, hi: f32) -> f32 {
        lo + (hi - lo) * self.f32()
    }

    /// Uniform integer in [lo, hi] (inclusive).
    pub fn int(&mut self, lo: u32, hi: u32) -> u32 {
        if hi <= lo {
            return lo;
        }
        lo + (self.next_u64() % (hi - lo + 1) as u64) as u32
    }

    /// True with probability `p`.
    pub fn chance(&mut self, p: f32) -> bool {
        self.f32() < p
    }

    /// A uniformly chosen element.
    pub fn pick<'a, T>(&mut self, items: &'a [T]) -> &'a T {
        &items[(self.next_u64() % items.len() as u64) as usize]
    }

    /// A colour with each channel in [lo, hi).
    pub fn colour(&mut self, lo: f32, hi: f32) -> Vec3 {
        Vec3::new(self.range(lo, hi), self.range(lo, hi), self.range(lo, hi))
    }

    /// A saturated-ish colour: a random hue at the given value range.
    pub fn hue(&mut self, saturation: f32, value: f32) -> Vec3 {
        let h = self.f32() * 6.0;
        let f = h.fract();
        let (p, q, t) =
            (value * (1.0 - saturation), value * (1.0 - saturation * f), value * (1.0 - saturation * (1.0 - f)));
        match h as u32 {
            0 => Vec3::new(value, t, p),
            1 => Vec3::new(q, value, p),
            2 => Vec3::new(p, value, t),
            3 => Vec3::new(p, q, value),
            4 => Vec3::new(t, p, value),
            _ => Vec3::new(value, p, q),
        }
    }
}

/// Which walls of a room have a window opening, and where: fractions of
/// the wall's width and height, `(u0, u1, v0, v1)` with v up.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Window {
    /// Which wall: 0 = -X, 1 = +X, 2 = -Z (back), 3 = +Z (front), 4 = ceiling.
    pub wall: u8,
    /// Horizontal extent as fractions of the wall width.
    pub u: (f32, f32),
    /// Vertical extent as fractions of the wall height (depth for the ceiling).
    pub v: (f32, f32),
}

/// A [`Scene`] under construction.
#[derive(Clone, Debug, Default)]
pub struct SceneBuilder {
    /// The scene so far.
    pub scene: Scene,
}

impl SceneBuilder {
    /// An empty scene.
    pub fn new() -> Self {
        SceneBuilder::default()
    }

    /// Adds a material.
    pub fn material(&mut self, name: &str, bsdf: Bsdf, emission: Vec3) -> MaterialId {
        self.scene.add_material(Material { name: name.to_string(), bsdf, emission })
    }

    /// A Lambertian material of constant albedo.
    pub fn diffuse(&mut self, name: &str, albedo: Vec3) -> MaterialId {
        self.material(name, Bsdf::Diffuse { albedo: Albedo::Constant(albedo) }, Vec3::ZERO)
    }

    /// A Lambertian material with a texture.
    pub fn diffuse_textured(&mut self, name: &str, texture: Texture) -> MaterialId {
        let t = self.scene.add_texture(texture);
        self.material(name, Bsdf::Diffuse { albedo: Albedo::Texture(t) }, Vec3::ZERO)
    }

    /// Glossy plastic (diffuse base under a GGX coating of IOR 1.5).
    pub fn glossy(&mut self, name: &str, albedo: Vec3, roughness: f32) -> MaterialId {
        self.material(name, Bsdf::Glossy { albedo: Albedo::Constant(albedo), roughness, ior: 1.5 }, Vec3::ZERO)
    }

    /// Glossy plastic with a texture.
    pub fn glossy_textured(&mut self, name: &str, texture: Texture, roughness: f32) -> MaterialId {
        let t = self.scene.add_texture(texture);
        self.material(name, Bsdf::Glossy { albedo: Albedo::Texture(t), roughness, ior: 1.5 }, Vec3::ZERO)
    }

    /// A rough metal with Schlick F0 `f0`.
    pub fn conductor(&mut self, name: &str, f0: Vec3, roughness: f32) -> MaterialId {
        self.material(name, Bsdf::Conductor { albedo: Albedo::Constant(f0), roughness }, Vec3::ZERO)
    }

    /// Glass of index `ior`, roughness 0 = smooth.
    pub fn glass(&mut self, name: &str, ior: f32, roughness: f32, tint: Vec3) -> MaterialId {
        self.material(name, Bsdf::Dielectric { ior, roughness, tint }, Vec3::ZERO)
    }

    /// A black emitter of radiance `radiance` (an area light).
    pub fn emitter(&mut self, name: &str, radiance: Vec3) -> MaterialId {
        self.material(name, Bsdf::Diffuse { albedo: Albedo::Constant(Vec3::ZERO) }, radiance)
    }

    /// Places `mesh` (already in world space) statically.
    pub fn add(&mut self, mesh: TriangleMesh) -> usize {
        let m = self.scene.add_mesh(mesh);
        self.scene.add_instance(Instance::new(m, Affine3A::IDENTITY))
    }

    /// Places `mesh` with a transform and optional linear motion.
    pub fn place(&mut self, mesh: TriangleMesh, transform: Affine3A, motion: Option<Vec3>) -> usize {
        let m = self.scene.add_mesh(mesh);
        let mut inst = Instance::new(m, transform);
        inst.motion = motion.filter(|v| *v != Vec3::ZERO).map(|translation| Motion { translation });
        self.scene.add_instance(inst)
    }

    /// Sets the camera (pinhole, instant shutter).
    pub fn camera(&mut self, position: Vec3, target: Vec3, fov_deg: f32) {
        self.scene.camera = Camera {
            position,
            target,
            up: Vec3::Y,
            vertical_fov_deg: fov_deg,
            aperture_radius: 0.0,
            focus_distance: position.distance(target),
            shutter_open: 0.0,
            shutter_close: 0.0,
        };
    }

    /// Sets the environment.
    pub fn environment(&mut self, env: Environment) {
        self.scene.environment = Some(env);
    }

    /// A box-shaped room seen from inside: floor at y = 0, x in
    /// [-size.x/2, size.x/2], z in [-size.z/2, size.z/2], walls and ceiling
    /// facing inwards, with openings cut for `windows`. Floor uvs are in
    /// scene units times `floor_uv_scale`.
    pub fn room(
        &mut self,
        size: Vec3,
        floor: MaterialId,
        walls: MaterialId,
        ceiling: MaterialId,
        windows: &[Window],
        floor_uv_scale: f32,
    ) {
        let h = size * 0.5;
        let mut mesh = TriangleMesh { name: "room".into(), ..TriangleMesh::default() };
        let floor_q = shapes::quad(Vec3::ZERO, Vec3::X * h.x, -Vec3::Z * h.z, floor)
            .with_uv_scale(Vec2::new(size.x, size.z) * floor_uv_scale);
        mesh.append(&floor_q);
        // (corner, u along the wall, v up the wall, inward normal)
        let walls_def = [
            (Vec3::new(-h.x, 0.0, h.z), Vec3::new(0.0, 0.0, -size.z), Vec3::Y * size.y, Vec3::X),
            (Vec3::new(h.x, 0.0, -h.z), Vec3::new(0.0, 0.0, size.z), Vec3::Y * size.y, -Vec3::X),
            (Vec3::new(-h.x, 0.0, -h.z), Vec3::new(size.x, 0.0, 0.0), Vec3::Y * size.y, Vec3::Z),
            (Vec3::new(h.x, 0.0, h.z), Vec3::new(-size.x, 0.0, 0.0), Vec3::Y * size.y, -Vec3::Z),
            (Vec3::new(-h.x, size.y, -h.z), Vec3::new(size.x, 0.0, 0.0), Vec3::new(0.0, 0.0, size.z), -Vec3::Y),
        ];
        for (i, (corner, u, v, n)) in walls_def.into_iter().enumerate() {
            let mat = if i == 4 { ceiling } else { walls };
            let hole = windows.iter().find(|w| w.wall as usize == i);
            mesh.append(&wall_with_hole(corner, u, v, n, hole.map(|w| (w.u, w.v)), mat));
        }
        self.add(mesh);
    }

    /// The finished scene.
    pub fn finish(self) -> Scene {
        self.scene
    }
}

/// A rectangle `corner + s u + t v` (s, t in [0, 1]) facing `n`, with an
/// optional rectangular hole `((s0, s1), (t0, t1))`, as up to four quads.
pub fn wall_with_hole(
    corner: Vec3,
    u: Vec3,
    v: Vec3,
    n: Vec3,
    hole: Option<((f32, f32), (f32, f32))>,
    mat: MaterialId,
) -> TriangleMesh {
    let rect = |s0: f32, s1: f32, t0: f32, t1: f32| {
        let c = corner + u * ((s0 + s1) * 0.5) + v * ((t0 + t1) * 0.5);
        let (hu, hv) = (u * ((s1 - s0) * 0.5), v * ((t1 - t0) * 0.5));
        let q = if hu.cross(hv).dot(n) >= 0.0 { shapes::quad(c, hu, hv, mat) } else { shapes::quad(c, hv, hu, mat) };
        q.with_uv_scale(Vec2::new(u.length().max(1e-3), v.length().max(1e-3)))
    };
    let mut m = TriangleMesh { name: "wall".into(), ..TriangleMesh::default() };
    match hole {
        None => m.append(&rect(0.0, 1.0, 0.0, 1.0)),
        Some(((s0, s1), (t0, t1))) => {
            let (s0, s1) = (s0.clamp(0.0, 1.0), s1.clamp(0.0, 1.0));
            let (t0, t1) = (t0.clamp(0.0, 1.0), t1.clamp(0.0, 1.0));
            for (a, b, c, d) in [(0.0, 1.0, 0.0, t0), (0.0, 1.0, t1, 1.0), (0.0, s0, t0, t1), (s1, 1.0, t0, t1)] {
                if b - a > 1e-4 && d - c > 1e-4 {
                    m.append(&rect(a, b, c, d));
                }
            }
        }
    }
    m
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rng_is_deterministic_and_in_range() {
        let (mut a, mut b) = (SceneRng::new(7), SceneRng::new(7));
        for _ in 0..1000 {
            let x = a.f32();
            assert_eq!(x, b.f32());
            assert!((0.0..1.0).contains(&x));
            let k = a.int(2, 5);
            b.int(2, 5);
            assert!((2..=5).contains(&k));
        }
        assert_ne!(SceneRng::new(1).next_u64(), SceneRng::new(2).next_u64());
    }

    #[test]
    fn room_walls_face_inwards() {
        let mut b = SceneBuilder::new();
        let m = b.diffuse("w", Vec3::splat(0.5));
        b.room(Vec3::new(4.0, 3.0, 5.0), m, m, m, &[Window { wall: 2, u: (0.3, 0.7), v: (0.4, 0.8) }], 1.0);
        let mesh = &b.scene.meshes[0];
        let centre = Vec3::new(0.0, 1.5, 0.0);
        for t in &mesh.indices {
            let [p0, p1, p2] = t.map(|i| mesh.positions[i as usize]);
            let ng = (p1 - p0).cross(p2 - p0);
            assert!(ng.dot(centre - p0) > 0.0, "a wall faces outwards");
        }
        // floor + 3 full walls + ceiling = 5 quads, the back wall 4 quads.
        assert_eq!(mesh.indices.len(), 2 * (5 + 4));
    }
}
