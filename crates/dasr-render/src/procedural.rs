//! The seeded procedural scene generator that makes the varied scenes the
//! networks train and are tested on: interiors with global illumination
//! (rooms lit by ceiling lights, or by a sun and sky through window
//! openings), glossy and metal surfaces, glass, depth of field, motion blur,
//! textures and thin structures. [`GeneratorFlags`] asks for (or forces off)
//! each effect; left at [`Effect::Random`], each seed decides. A second family,
//! [`SceneFamily::LampLit`] ([`lamp_lit`]), furnishes interiors lit by small and hidden
//! lights; [`generate_family_scene`] makes either.
//!
//! **Determinism**: a scene is a pure function of `(seed, flags)`, on every
//! platform: the generator uses its own fixed random number generator
//! ([`SceneRng`]) and no hash-map iteration.
//!
//! **Seed ranges**: [`TRAIN_SEEDS`] and [`TEST_SEEDS`] are disjoint, so
//! training and test sets never share a scene.
//!
//! ```
//! use dasr_render::procedural::{generate_scene, Effect, GeneratorFlags, TRAIN_SEEDS};
//!
//! let flags = GeneratorFlags { glass: Effect::On, motion_blur: Effect::Off, ..GeneratorFlags::default() };
//! let scene = generate_scene(TRAIN_SEEDS.start + 7, &flags);
//! assert!(scene.validate()?.has_light());
//! # Ok::<(), dasr_render::RenderError>(())
//! ```

use std::ops::Range;

use glam::{Affine3A, Quat, Vec2, Vec3};

use crate::environment::Environment;
use crate::materials::MaterialId;
use crate::mesh::TriangleMesh;
use crate::scene::Scene;
use crate::scene_builder::{SceneBuilder, SceneRng, Window};
use crate::shapes;
use crate::textures::Texture;

pub mod lamp_lit;

/// Seeds for training scenes.
pub const TRAIN_SEEDS: Range<u64> = 0..1_000_000;
/// Seeds for test scenes, disjoint from [`TRAIN_SEEDS`].
pub const TEST_SEEDS: Range<u64> = 1_000_000_000..1_001_000_000;

/// Whether `seed` is a training seed.
pub fn is_train_seed(seed: u64) -> bool {
    TRAIN_SEEDS.contains(&seed)
}

/// Whether `seed` is a test seed.
pub fn is_test_seed(seed: u64) -> bool {
    TEST_SEEDS.contains(&seed)
}

/// Whether an effect appears in a generated scene.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Effect {
    /// The seed decides (with the probability given in each flag's docs).
    #[default]
    Random,
    /// Always present.
    On,
    /// Never present.
    Off,
}

impl Effect {
    fn decide(self, rng: &mut SceneRng, p: f32) -> bool {
        let roll = rng.chance(p); // always drawn, so forcing one effect keeps the rest of the scene
        match self {
            Effect::Random => roll,
            Effect::On => true,
            Effect::Off => false,
        }
    }
}

/// How a generated room is lit.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Lighting {
    /// The seed decides (half each).
    #[default]
    Random,
    /// Emissive panels just below the ceiling.
    CeilingLights,
    /// A sun and a sky seen through window openings in the walls and
    /// ceiling: the room is lit mostly indirectly.
    Windows,
}

/// What to put in generated scenes. `Default` leaves every effect to the seed.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct GeneratorFlags {
    /// Glossy plastic and rough or mirror metal objects (random: 60 %).
    pub glossy: Effect,
    /// Glass (smooth or rough dielectric) objects (random: 40 %).
    pub glass: Effect,
    /// A thin-lens camera focused on an object (random: 35 %).
    pub depth_of_field: Effect,
    /// Moving objects and an open shutter (random: 30 %).
    pub motion_blur: Effect,
    /// Textured floor and objects (random: 60 %).
    pub textures: Effect,
    /// Thin structures: wire frames, rods, plants (random: 40 %).
    pub thin_structures: Effect,
    /// How the room is lit.
    pub lighting: Lighting,
    /// At most this many main objects (at least 2 are always placed).
    pub max_objects: u32,
}

impl GeneratorFlags {
    /// Every effect forced on, the given lighting and object limit.
    pub fn all_on(lighting: Lighting, max_objects: u32) -> Self {
        let on = Effect::On;
        GeneratorFlags {
            glossy: on,
            glass: on,
            depth_of_field: on,
            motion_blur: on,
            textures: on,
            thin_structures: on,
            lighting,
            max_objects,
        }
    }
}

impl Default for GeneratorFlags {
    fn default() -> Self {
        GeneratorFlags {
            glossy: Effect::Random,
            glass: Effect::Random,
            depth_of_field: Effect::Random,
            motion_blur: Effect::Random,
            textures: Effect::Random,
            thin_structures: Effect::Random,
            lighting: Lighting::Random,
            max_objects: 8,
        }
    }
}

/// The effects a generated scene ended up with.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct GeneratedEffects {
    /// At least one glossy or metal object.
    pub glossy: bool,
    /// At least one glass object.
    pub glass: bool,
    /// The camera has an aperture.
    pub depth_of_field: bool,
    /// At least one object moves and the shutter is open.
    pub motion_blur: bool,
    /// At least one textured material.
    pub textures: bool,
    /// Thin structures are present.
    pub thin_structures: bool,
    /// Lit through openings: windows onto a sun and sky (rooms; else ceiling lights), or an
    /// opening with a bright light beyond it (lamp-lit interiors; besides their lamps).
    pub windows: bool,
}

/// A family of generated scenes: each its own generator, drawing from the same seeds and
/// honouring the same [`GeneratorFlags`]. The same seed in two families gives unrelated scenes.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum SceneFamily {
    /// Box rooms lit by ceiling panels, or by a sun and sky through windows (the family the
    /// training, validation and test views of the default dataset come from).
    #[default]
    Rooms,
    /// Furnished interiors lit by small and hidden lights: bulbs, shaded lamps, cove lights,
    /// wall washers, a bright light beyond an opening ([`lamp_lit`]).
    LampLit,
}

impl SceneFamily {
    /// Every family.
    pub const ALL: [SceneFamily; 2] = [SceneFamily::Rooms, SceneFamily::LampLit];
}

/// The scene for `seed` (see the module docs).
pub fn generate_scene(seed: u64, flags: &GeneratorFlags) -> Scene {
    generate_scene_with_effects(seed, flags).0
}

/// The scene for `seed` and which effects it contains.
pub fn generate_scene_with_effects(seed: u64, flags: &GeneratorFlags) -> (Scene, GeneratedEffects) {
    generate_family_scene(SceneFamily::Rooms, seed, flags)
}

/// The scene of `family` for `seed`, and which effects it contains.
pub fn generate_family_scene(family: SceneFamily, seed: u64, flags: &GeneratorFlags) -> (Scene, GeneratedEffects) {
    let salt = match family {
        SceneFamily::Rooms => 0xE703_7ED1_A0B4_28DB,
        SceneFamily::LampLit => 0x8EBC_6AF0_9C88_C6E3,
    };
    let mut rng = SceneRng::new(seed.wrapping_mul(0xA076_1D64_78BD_642F) ^ salt);
    let fx = GeneratedEffects {
        glossy: flags.glossy.decide(&mut rng, 0.6),
        glass: flags.glass.decide(&mut rng, 0.4),
        depth_of_field: flags.depth_of_field.decide(&mut rng, 0.35),
        motion_blur: flags.motion_blur.decide(&mut rng, 0.3),
        textures: flags.textures.decide(&mut rng, 0.6),
        thin_structures: flags.thin_structures.decide(&mut rng, 0.4),
        windows: {
            let roll = rng.chance(0.5);
            match flags.lighting {
                Lighting::Random => roll,
                Lighting::CeilingLights => false,
                Lighting::Windows => true,
            }
        },
    };
    let mut g = Generator { b: SceneBuilder::new(), rng, fx, occupied: Vec::new() };
    match family {
        SceneFamily::Rooms => g.build(flags.max_objects.max(2)),
        SceneFamily::LampLit => g.build_lamp_lit(flags.max_objects.max(2)),
    }
    (g.b.finish(), fx)
}

struct Generator {
    b: SceneBuilder,
    rng: SceneRng,
    fx: GeneratedEffects,
    /// Footprints on the floor (centre x, z, radius) of placed objects.
    occupied: Vec<(Vec2, f32)>,
}

impl Generator {
    fn random_texture(&mut self) -> Texture {
        let a = self.rng.colour(0.05, 0.8);
        let b = self.rng.colour(0.05, 0.8);
        let seed = self.rng.next_u64() as u32;
        match self.rng.int(0, 3) {
            0 => Texture::Checker { a, b, scale: self.rng.range(2.0, 12.0) },
            1 => Texture::Noise { a, b, scale: self.rng.range(2.0, 16.0), octaves: self.rng.int(1, 5), seed },
            2 => Texture::Marble { a, b, scale: self.rng.range(1.0, 8.0), turbulence: self.rng.range(0.5, 4.0), seed },
            _ => self.stripes(a, b),
        }
    }

    /// A small image texture of stripes, so image lookups appear in training scenes.
    fn stripes(&mut self, a: Vec3, b: Vec3) -> Texture {
        let (w, h) = (32u32, 32u32);
        let period = self.rng.int(2, 8);
        let diagonal = self.rng.chance(0.5);
        let texels = (0..w * h)
            .map(|i| {
                let (x, y) = (i % w, i / w);
                let k = if diagonal { x + y } else { x };
                if (k / period) % 2 == 0 {
                    a
                } else {
                    b
                }
            })
            .collect();
        Texture::Image(crate::textures::ImageTexture { width: w, height: h, texels })
    }

    /// A material for an object, drawn from the enabled effects. `want`
    /// forces a kind: 0 diffuse, 1 glossy/metal, 2 glass, 3 textured.
    fn object_material(&mut self, want: Option<u32>) -> MaterialId {
        let mut kinds = vec![0u32];
        if self.fx.glossy {
            kinds.extend([1, 1]);
        }
        if self.fx.glass {
            kinds.push(2);
        }
        if self.fx.textures {
            kinds.push(3);
        }
        let kind = want.unwrap_or_else(|| *self.rng.pick(&kinds));
        let n = self.b.scene.materials.len();
        match kind {
            1 => {
                if self.rng.chance(0.5) {
                    let f0 = *self.rng.pick(&[
                        Vec3::new(0.95, 0.64, 0.54),
                        Vec3::new(0.95, 0.93, 0.88),
                        Vec3::new(1.0, 0.78, 0.34),
                        Vec3::splat(0.6),
                    ]);
                    let r = if self.rng.chance(0.25) { 0.0 } else { self.rng.range(0.02, 0.4) };
                    self.b.conductor(&format!("metal {n}"), f0, r)
                } else {
                    let (sat, val) = (self.rng.range(0.2, 0.9), self.rng.range(0.2, 0.85));
                    let c = self.rng.hue(sat, val);
                    let r = self.rng.range(0.01, 0.35);
                    self.b.glossy(&format!("plastic {n}"), c, r)
                }
            }
            2 => {
                let ior = self.rng.range(1.33, 1.8);
                let r = if self.rng.chance(0.7) { 0.0 } else { self.rng.range(0.05, 0.3) };
                let tint = if self.rng.chance(0.6) { Vec3::ONE } else { Vec3::ONE - self.rng.colour(0.0, 0.5) };
                self.b.glass(&format!("glass {n}"), ior, r, tint)
            }
            3 => {
                let t = self.random_texture();
                if self.rng.chance(0.3) && self.fx.glossy {
                    let r = self.rng.range(0.05, 0.4);
                    self.b.glossy_textured(&format!("textured plastic {n}"), t, r)
                } else {
                    self.b.diffuse_textured(&format!("textured {n}"), t)
                }
            }
            _ => {
                let (sat, val) = (self.rng.range(0.0, 0.9), self.rng.range(0.15, 0.85));
                let c = self.rng.hue(sat, val);
                self.b.diffuse(&format!("diffuse {n}"), c)
            }
        }
    }

    /// A free spot on the floor for a footprint of radius `r`, inside
    /// `half` (the usable half-extent), or `None` after a few tries.
    fn free_spot(&mut self, half: Vec2, r: f32) -> Option<Vec2> {
        for _ in 0..30 {
            let p = Vec2::new(self.rng.range(-half.x + r, half.x - r), self.rng.range(-half.y + r, half.y - r));
            if self.occupied.iter().all(|&(q, rq)| p.distance(q) > r + rq + 0.05) {
                self.occupied.push((p, r));
                return Some(p);
            }
        }
        None
    }

    /// One main object standing at `base` (on the floor, a table, a shelf) with footprint
    /// radius `r`; returns its mesh (world space) and its centre.
    fn object(&mut self, base: Vec3, r: f32, mat: MaterialId) -> (TriangleMesh, Vec3) {
        let h = self.rng.range(0.5, 2.0) * r;
        let spin = Quat::from_rotation_y(self.rng.range(0.0, std::f32::consts::TAU));
        let mesh = match self.rng.int(0, 6) {
            0 => {
                let size = Vec3::new(self.rng.range(0.6, 1.4) * r, h, self.rng.range(0.6, 1.4) * r);
                let m = shapes::cuboid(
                    Vec3::new(-size.x * 0.5, 0.0, -size.z * 0.5),
                    Vec3::new(size.x * 0.5, size.y, size.z * 0.5),
                    mat,
                );
                m.transformed(&Affine3A::from_rotation_translation(spin, base))
            }
            1 => shapes::uv_sphere(base + Vec3::Y * r, r, 32, 16, mat),
            2 => shapes::cylinder(base, Vec3::Y * h, r * 0.8, 32, true, mat),
            3 => shapes::cone(base, base + Vec3::Y * h * 1.3, r, 32, mat),
            4 => {
                let minor = r * self.rng.range(0.15, 0.35);
                let t = shapes::torus(Vec3::ZERO, r - minor, minor, 32, 16, mat);
                if self.rng.chance(0.5) {
                    t.transformed(&Affine3A::from_translation(base + Vec3::Y * minor))
                } else {
                    t.transformed(&Affine3A::from_rotation_translation(
                        spin * Quat::from_rotation_x(std::f32::consts::FRAC_PI_2),
                        base + Vec3::Y * r,
                    ))
                }
            }
            5 => {
                // A vase.
                let (a, b2, c) = (self.rng.range(0.5, 0.9), self.rng.range(0.7, 1.0), self.rng.range(0.3, 0.6));
                let profile = [
                    Vec2::new(0.0, 0.0),
                    Vec2::new(a * r, 0.0),
                    Vec2::new(b2 * r, h * 0.4),
                    Vec2::new(c * r, h * 0.85),
                    Vec2::new(c * r * 1.1, h),
                    Vec2::new(0.0, h),
                ];
                shapes::lathe(base, &profile, 32, mat)
            }
            _ => {
                // A stack of boxes.
                let mut m = TriangleMesh { name: "stack".into(), ..Default::default() };
                let mut y = 0.0;
                let mut s = r;
                for _ in 0..self.rng.int(2, 4) {
                    let bh = s * self.rng.range(0.5, 1.0);
                    let rot = Quat::from_rotation_y(self.rng.range(0.0, 1.5));
                    m.append(
                        &shapes::cuboid(Vec3::new(-s * 0.7, 0.0, -s * 0.7), Vec3::new(s * 0.7, bh, s * 0.7), mat)
                            .transformed(&Affine3A::from_rotation_translation(rot, base + Vec3::Y * y)),
                    );
                    y += bh;
                    s *= 0.7;
                }
                m
            }
        };
        let (lo, hi) = mesh.bounds().unwrap_or((base, base));
        (mesh, (lo + hi) * 0.5)
    }

    /// A thin structure at `p`: a wire-frame cube, a plant or a rod fence.
    fn thin_structure(&mut self, p: Vec2, r: f32) -> TriangleMesh {
        let base = Vec3::new(p.x, 0.0, p.y);
        let metal = if self.fx.glossy { self.object_material(Some(1)) } else { self.object_material(Some(0)) };
        let wire = self.rng.range(0.004, 0.015);
        match self.rng.int(0, 2) {
            0 => {
                let s = r * 0.7;
                let lift = Vec3::Y * (s + wire);
                let corners: Vec<Vec3> = (0..8)
                    .map(|i| {
                        Vec3::new(
                            if i & 1 == 0 { -s } else { s },
                            if i & 2 == 0 { -s } else { s },
                            if i & 4 == 0 { -s } else { s },
                        )
                    })
                    .collect();
                let mut m = TriangleMesh { name: "wire cube".into(), ..Default::default() };
                let spin = Quat::from_rotation_y(self.rng.range(0.0, 1.5));
                for i in 0..8usize {
                    for bit in [1usize, 2, 4] {
                        let j = i | bit;
                        if j != i {
                            m.append(&shapes::rod(
                                base + lift + spin * corners[i],
                                base + lift + spin * corners[j],
                                wire,
                                6,
                                metal,
                            ));
                        }
                    }
                }
                m
            }
            1 => {
                let stem = self.b.diffuse("stem", Vec3::new(0.2, 0.35, 0.1));
                let leaf_colour = self.rng.hue(0.7, 0.45) * Vec3::new(0.4, 1.0, 0.4);
                let leaf = if self.fx.glossy {
                    self.b.glossy("leaf", leaf_colour, 0.4)
                } else {
                    self.b.diffuse("leaf", leaf_colour)
                };
                let leaves = self.rng.int(5, 12);
                let seed = self.rng.next_u64();
                shapes::plant(base, self.rng.range(0.6, 1.6), leaves, seed, stem, leaf)
            }
            _ => {
                let mut m = TriangleMesh { name: "rods".into(), ..Default::default() };
                let n = self.rng.int(5, 12);
                let dir = Vec3::new(self.rng.range(-1.0, 1.0), 0.0, self.rng.range(-1.0, 1.0)).normalize_or(Vec3::X);
                let h = self.rng.range(0.5, 1.5);
                for k in 0..n {
                    let off = dir * ((k as f32 / (n - 1) as f32 - 0.5) * 2.0 * r);
                    m.append(&shapes::rod(base + off, base + off + Vec3::Y * h, wire, 6, metal));
                }
                m.append(&shapes::rod(
                    base - dir * r + Vec3::Y * h,
                    base + dir * r + Vec3::Y * h,
                    wire * 1.5,
                    6,
                    metal,
                ));
                m
            }
        }
    }

    /// The floor's material: textured, glossy or diffuse, as the enabled effects allow.
    fn floor_material(&mut self) -> MaterialId {
        if self.fx.textures && self.rng.chance(0.8) {
            let t = self.random_texture();
            if self.fx.glossy && self.rng.chance(0.4) {
                let r = self.rng.range(0.05, 0.4);
                self.b.glossy_textured("floor", t, r)
            } else {
                self.b.diffuse_textured("floor", t)
            }
        } else if self.fx.glossy && self.rng.chance(0.3) {
            let c = self.rng.colour(0.1, 0.6);
            let r = self.rng.range(0.05, 0.4);
            self.b.glossy("floor", c, r)
        } else {
            let c = self.rng.colour(0.1, 0.7);
            self.b.diffuse("floor", c)
        }
    }

    fn build(&mut self, max_objects: u32) {
        let size = Vec3::new(self.rng.range(4.0, 8.0), self.rng.range(2.5, 4.0), self.rng.range(4.0, 8.0));
        let half = Vec2::new(size.x, size.z) * 0.5;
        // Surfaces of the room.
        let wall_colour = self.rng.colour(0.35, 0.85);
        let walls = self.b.diffuse("walls", wall_colour);
        let ceiling = self.b.diffuse("ceiling", Vec3::splat(self.rng.range(0.6, 0.9)));
        let floor = self.floor_material();
        // Lighting.
        let mut windows = Vec::new();
        if self.fx.windows {
            let count = self.rng.int(1, 2);
            for _ in 0..count {
                let wall = self.rng.int(0, 4) as u8;
                let (u0, v0) = (self.rng.range(0.1, 0.6), self.rng.range(0.25, 0.55));
                let w =
                    Window { wall, u: (u0, u0 + self.rng.range(0.15, 0.35)), v: (v0, v0 + self.rng.range(0.2, 0.4)) };
                if windows.iter().all(|x: &Window| x.wall != wall) {
                    windows.push(w);
                }
            }
            let zenith = Vec3::new(0.5, 0.7, 1.2) * self.rng.range(1.0, 4.0);
            let horizon = Vec3::new(1.2, 1.15, 1.05) * self.rng.range(1.0, 4.0);
            self.b.environment(Environment::Sky { zenith, horizon, ground: Vec3::splat(self.rng.range(0.1, 0.6)) });
            // A sun outside the first window, shining in through it.
            let w = windows[0];
            let (centre, outward) = window_frame(size, &w);
            let dir_out = (outward + Vec3::Y * self.rng.range(0.3, 1.2) + self.rng.colour(-0.3, 0.3)).normalize();
            let dir_out = if w.wall == 4 { (Vec3::Y + self.rng.colour(-0.4, 0.4)).normalize() } else { dir_out };
            let dist = self.rng.range(6.0, 12.0);
            let sun_size = self.rng.range(0.5, 1.5);
            let sun_radiance =
                Vec3::new(1.0, 0.9, 0.75) * self.rng.range(150.0, 400.0) * (dist / 8.0).powi(2) / (sun_size * sun_size);
            let sun = self.b.emitter("sun", sun_radiance);
            let (t, bt) = ortho(dir_out);
            // Facing back along -dir_out, towards the window.
            let q = shapes::quad(centre + dir_out * dist, t * sun_size, bt * sun_size, sun);
            let q = if t.cross(bt).dot(-dir_out) > 0.0 { q } else { q.flipped() };
            self.b.add(q.named("sun"));
        }
        if !self.fx.windows || self.rng.chance(0.2) {
            let count = self.rng.int(1, 3);
            for k in 0..count {
                let (w, d) = (self.rng.range(0.25, 0.9), self.rng.range(0.25, 0.9));
                let c = Vec3::new(
                    self.rng.range(-half.x + 0.6, half.x - 0.6),
                    size.y - 0.01,
                    self.rng.range(-half.y + 0.6, half.y - 0.6),
                );
                let power = self.rng.range(15.0, 60.0) / count as f32;
                let colour = Vec3::ONE - self.rng.colour(0.0, 0.25);
                let lamp = self.b.emitter(&format!("ceiling light {k}"), colour * power / (4.0 * w * d));
                self.b.add(shapes::quad(c, Vec3::X * w * 0.5, Vec3::Z * d * 0.5, lamp).named("ceiling light"));
            }
        }
        self.b.room(size, floor, walls, ceiling, &windows, self.rng.range(0.3, 1.5));
        // Main objects, kept out of a margin along the walls where the camera goes.
        let usable = (half - Vec2::splat(1.3)).max(Vec2::splat(0.8));
        let mut forced = Vec::new();
        if self.fx.glossy {
            forced.push(1);
        }
        if self.fx.glass {
            forced.push(2);
        }
        if self.fx.textures {
            forced.push(3);
        }
        let n = self.rng.int(2, max_objects.max(2));
        let mut centres = Vec::new();
        let mut moving = 0;
        let mut placed = 0;
        for _ in 0..n {
            let r = self.rng.range(0.2, 0.6);
            let Some(p) = self.free_spot(usable, r) else { continue };
            centres.push(self.place_object(Vec3::new(p.x, 0.0, p.y), r, &forced, &mut placed, &mut moving));
        }
        self.forced_leftovers(&forced[placed.min(forced.len())..], usable, size, &mut centres);
        self.thin_structures(usable, half, size);
        self.motion_leftover(moving, size, &mut centres);
        // Camera near a wall, looking at an object.
        let side = self.rng.int(0, 3);
        let along = self.rng.range(-0.7, 0.7);
        let inset = self.rng.range(0.2, 0.6);
        let pos2 = match side {
            0 => Vec2::new(-half.x + inset, along * half.y),
            1 => Vec2::new(half.x - inset, along * half.y),
            2 => Vec2::new(along * half.x, -half.y + inset),
            _ => Vec2::new(along * half.x, half.y - inset),
        };
        let position = Vec3::new(pos2.x, self.rng.range(0.6, (size.y - 0.4).min(2.2)), pos2.y);
        let target = if centres.is_empty() || self.rng.chance(0.2) {
            Vec3::new(0.0, 0.8, 0.0)
        } else {
            *self.rng.pick(&centres)
        };
        let fov = self.rng.range(35.0, 65.0);
        self.b.camera(position, target, fov);
        self.lens_and_shutter(position, target);
    }

    /// One object of radius `r` standing on `base`, in the next of the `forced` materials not
    /// yet `placed` (else any), moving when [`Generator::motion`] says so; returns its centre.
    fn place_object(&mut self, base: Vec3, r: f32, forced: &[u32], placed: &mut usize, moving: &mut u32) -> Vec3 {
        let mat = self.object_material(forced.get(*placed).copied());
        *placed += 1;
        let (mesh, centre) = self.object(base, r, mat);
        let motion = self.motion(moving);
        self.b.place(mesh, Affine3A::IDENTITY, motion);
        centre
    }

    /// The displacement over the shutter of the next placed object, if it moves: the first
    /// one always (when the scene has motion blur), later ones 30 % of the time.
    fn motion(&mut self, moving: &mut u32) -> Option<Vec3> {
        if self.fx.motion_blur && (*moving == 0 || self.rng.chance(0.3)) {
            *moving += 1;
            Some(
                Vec3::new(self.rng.range(-1.0, 1.0), self.rng.range(0.0, 0.5), self.rng.range(-1.0, 1.0)).normalize()
                    * self.rng.range(0.1, 0.5),
            )
        } else {
            None
        }
    }

    /// The forced material kinds that found no place: small balls in mid-air.
    fn forced_leftovers(&mut self, kinds: &[u32], usable: Vec2, size: Vec3, centres: &mut Vec<Vec3>) {
        for &kind in kinds {
            let mat = self.object_material(Some(kind));
            let c = Vec3::new(
                self.rng.range(-usable.x, usable.x),
                self.rng.range(0.5, 0.8) * size.y,
                self.rng.range(-usable.y, usable.y),
            );
            self.b.add(shapes::uv_sphere(c, 0.2, 24, 12, mat));
            centres.push(c);
        }
    }

    /// One to three thin structures on free floor (when the scene has them); a rod across
    /// the room near the ceiling if none found room.
    fn thin_structures(&mut self, usable: Vec2, half: Vec2, size: Vec3) {
        if !self.fx.thin_structures {
            return;
        }
        let mut placed = 0;
        for _ in 0..self.rng.int(1, 3) {
            let r = self.rng.range(0.25, 0.5);
            if let Some(p) = self.free_spot(usable, r) {
                let m = self.thin_structure(p, r);
                self.b.add(m);
                placed += 1;
            }
        }
        if placed == 0 {
            // Guarantee one: a rod across the room near the ceiling.
            let metal = self.object_material(Some(0));
            self.b.add(shapes::rod(
                Vec3::new(-half.x + 0.1, size.y * 0.8, 0.0),
                Vec3::new(half.x - 0.1, size.y * 0.7, 0.3),
                0.01,
                6,
                metal,
            ));
        }
    }

    /// A moving ball in mid-air when the scene has motion blur but no object moves.
    fn motion_leftover(&mut self, moving: u32, size: Vec3, centres: &mut Vec<Vec3>) {
        if self.fx.motion_blur && moving == 0 {
            // No object found room: a small moving ball in mid-air.
            let mat = self.object_material(None);
            let m = shapes::uv_sphere(Vec3::new(0.0, size.y * 0.5, 0.0), 0.2, 24, 12, mat);
            self.b.place(m, Affine3A::IDENTITY, Some(Vec3::new(0.3, 0.0, 0.0)));
            centres.push(Vec3::new(0.0, size.y * 0.5, 0.0));
        }
    }

    /// A thin-lens aperture focused on `target`, and the open shutter, when the scene has them.
    fn lens_and_shutter(&mut self, position: Vec3, target: Vec3) {
        if self.fx.depth_of_field {
            self.b.scene.camera.aperture_radius = self.rng.range(0.01, 0.08);
            self.b.scene.camera.focus_distance = position.distance(target);
        }
        if self.fx.motion_blur {
            self.b.scene.camera.shutter_open = 0.0;
            self.b.scene.camera.shutter_close = 1.0;
        }
    }
}

/// Centre of a window opening and the wall's outward direction.
fn window_frame(size: Vec3, w: &Window) -> (Vec3, Vec3) {
    let h = size * 0.5;
    let (su, sv) = ((w.u.0 + w.u.1) * 0.5, (w.v.0 + w.v.1) * 0.5);
    match w.wall {
        0 => (Vec3::new(-h.x, sv * size.y, h.z - su * size.z), -Vec3::X),
        1 => (Vec3::new(h.x, sv * size.y, -h.z + su * size.z), Vec3::X),
        2 => (Vec3::new(-h.x + su * size.x, sv * size.y, -h.z), -Vec3::Z),
        3 => (Vec3::new(h.x - su * size.x, sv * size.y, h.z), Vec3::Z),
        _ => (Vec3::new(-h.x + su * size.x, size.y, -h.z + sv * size.z), Vec3::Y),
    }
}

fn ortho(n: Vec3) -> (Vec3, Vec3) {
    let helper = if n.x.abs() > 0.9 { Vec3::Y } else { Vec3::X };
    let t = helper.cross(n).normalize();
    (t, n.cross(t))
}

trait Named {
    fn named(self, name: &str) -> Self;
}

impl Named for TriangleMesh {
    fn named(mut self, name: &str) -> Self {
        self.name = name.to_string();
        self
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn seed_ranges_are_disjoint() {
        assert!(is_train_seed(0) && !is_test_seed(0));
        assert!(is_test_seed(TEST_SEEDS.start) && !is_train_seed(TEST_SEEDS.start));
    }

    #[test]
    fn windows_face_outwards_from_the_room() {
        let size = Vec3::new(4.0, 3.0, 5.0);
        for wall in 0..5 {
            let (c, out) = window_frame(size, &Window { wall, u: (0.4, 0.6), v: (0.4, 0.6) });
            let h = size * 0.5;
            assert!(c.x.abs() <= h.x + 1e-5 && c.z.abs() <= h.z + 1e-5 && c.y >= 0.0 && c.y <= size.y + 1e-5);
            assert!(
                (c + out * 0.1 - Vec3::new(0.0, size.y * 0.5, 0.0)).length()
                    > (c - Vec3::new(0.0, size.y * 0.5, 0.0)).length()
            );
        }
    }
}
