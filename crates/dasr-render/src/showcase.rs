//! Named showcase scenes in the spirit of the paper's six test scenes, plus
//! the classic Cornell box. They are built in code from [`crate::shapes`]
//! (no asset files), with moderate triangle counts so tests can render them
//! at small sizes. Each exercises what its namesake does in the paper:
//!
//! - `library`: a textured interior with shelves of books, lit through a
//!   window and by a ceiling panel (global illumination, textures).
//! - `dining`: glassware (wine glasses, a tumbler, a bottle) on a table under
//!   a pendant light (glass, caustics, glossy reflections).
//! - `stairway`: a stairway lit only indirectly, by a light that faces the
//!   ceiling from behind a parapet (indirect illumination).
//! - `spaceship`: a metal ship under a glass canopy dome on a checkered
//!   ground in a sky (glass-covered object).
//! - `monkey`: a blobby head moving over the shutter in a coloured room
//!   (motion blur under global illumination).
//! - `plants`: potted plants with a thin-lens camera focused on the middle
//!   one, under a large soft light (depth of field, soft shadows, thin
//!   structures).
//! - `cornell-box`: [`cornell_box`].

use std::f32::consts::PI;

use glam::{Affine3A, Quat, Vec2, Vec3};

use crate::environment::Environment;
use crate::error::{RenderError, Result};
use crate::scene::Scene;
use crate::scene_builder::{SceneBuilder, SceneRng, Window};
use crate::shapes;
use crate::textures::Texture;

const NAMES: &[&str] =
    &["cornell-box", "cornell-spheres", "library", "dining", "stairway", "spaceship", "monkey", "plants"];

/// The names [`showcase`] accepts.
pub fn showcase_names() -> &'static [&'static str] {
    NAMES
}

/// The showcase scene called `name` (see [`showcase_names`]).
pub fn showcase(name: &str) -> Result<Scene> {
    Ok(match name {
        "cornell-box" | "cornell_box" | "cornell" => cornell_box(),
        "cornell-spheres" => cornell_spheres(),
        "library" => library(),
        "dining" => dining(),
        "stairway" => stairway(),
        "spaceship" => spaceship(),
        "monkey" => monkey(),
        "plants" => plants(),
        other => {
            return Err(RenderError::InvalidScene(format!(
                "no showcase scene named '{other}' (known: {})",
                NAMES.join(", ")
            )))
        }
    })
}

/// The Cornell box exactly as Mitsuba 3's `mi.cornell_box()` defines it, so
/// an independent renderer can render the same scene:
///
/// - Box: the cube [-1, 1]^3 without its front (+Z) face. Floor y = -1
///   (facing +Y), ceiling y = 1, back wall z = -1, red wall x = -1 (facing
///   +X), green wall x = +1 (facing -X), each a 2 x 2 square.
/// - Reflectances (linear RGB, Lambertian): white (0.885809, 0.698859,
///   0.666422) on floor, ceiling, back wall, both boxes and the light's
///   surface; red (0.570068, 0.0430135, 0.0443706); green (0.105421,
///   0.37798, 0.076425).
/// - Light: a one-sided rectangle x in [-0.23, 0.23], z in [-0.18, 0.20] at
///   y = 0.99, facing down (-Y), radiance (18.387, 13.9873, 6.75357).
/// - Short box: the unit cube [-1, 1]^3 scaled by 0.3, rotated -17 degrees
///   about +Y, translated to (0.335, -0.7, 0.38).
/// - Tall box: [-1, 1]^3 scaled by (0.3, 0.61, 0.3), rotated 18.25 degrees
///   about +Y, translated to (-0.33, -0.4, -0.28). (Rotations right-handed;
///   transform = translate * rotate * scale.)
/// - Camera: pinhole at (0, 0, 3.9) looking at the origin, up +Y, vertical
///   field of view 39.3077 degrees (Mitsuba's `fov_axis = "smaller"` for a
///   square image). No environment.
pub fn cornell_box() -> Scene {
    let mut b = SceneBuilder::new();
    let white = b.diffuse("white", Vec3::new(0.885809, 0.698859, 0.666422));
    let green = b.diffuse("green", Vec3::new(0.105421, 0.37798, 0.076425));
    let red = b.diffuse("red", Vec3::new(0.570068, 0.0430135, 0.0443706));
    let light = b.material(
        "light",
        crate::materials::Bsdf::Diffuse {
            albedo: crate::materials::Albedo::Constant(Vec3::new(0.885809, 0.698859, 0.666422)),
        },
        Vec3::new(18.387, 13.9873, 6.75357),
    );
    let quad = |c: Vec3, n: Vec3, mat| {
        // A 2 x 2 square centred at c facing n.
        let (u, v) = if n.y.abs() > 0.5 {
            (Vec3::X, Vec3::Z)
        } else if n.x.abs() > 0.5 {
            (Vec3::Z, Vec3::Y)
        } else {
            (Vec3::X, Vec3::Y)
        };
        let q = shapes::quad(c, u, v, mat);
        if u.cross(v).dot(n) > 0.0 {
            q
        } else {
            q.flipped()
        }
    };
    let mut walls = quad(Vec3::new(0.0, -1.0, 0.0), Vec3::Y, white);
    walls.append(&quad(Vec3::new(0.0, 1.0, 0.0), -Vec3::Y, white));
    walls.append(&quad(Vec3::new(0.0, 0.0, -1.0), Vec3::Z, white));
    walls.append(&quad(Vec3::new(-1.0, 0.0, 0.0), Vec3::X, red));
    walls.append(&quad(Vec3::new(1.0, 0.0, 0.0), -Vec3::X, green));
    walls.name = "cornell walls".into();
    b.add(walls);
    let mut lamp = shapes::quad(Vec3::new(0.0, 0.99, 0.01), Vec3::X * 0.23, Vec3::Z * 0.19, light);
    if lamp.normals[0].y > 0.0 {
        lamp = lamp.flipped();
    }
    lamp.name = "cornell light".into();
    b.add(lamp);
    let cube = shapes::cuboid(-Vec3::ONE, Vec3::ONE, white);
    let short = Affine3A::from_scale_rotation_translation(
        Vec3::splat(0.3),
        Quat::from_rotation_y((-17f32).to_radians()),
        Vec3::new(0.335, -0.7, 0.38),
    );
    let tall = Affine3A::from_scale_rotation_translation(
        Vec3::new(0.3, 0.61, 0.3),
        Quat::from_rotation_y(18.25f32.to_radians()),
        Vec3::new(-0.33, -0.4, -0.28),
    );
    let cube_mesh = b.scene.add_mesh(TriangleMeshNamed::named(cube, "cornell box"));
    b.scene.add_instance(crate::scene::Instance::new(cube_mesh, short));
    b.scene.add_instance(crate::scene::Instance::new(cube_mesh, tall));
    b.camera(Vec3::new(0.0, 0.0, 3.9), Vec3::ZERO, 39.3077);
    b.finish()
}

/// The Cornell box of [`cornell_box`] with its two boxes replaced by a
/// mirror sphere and a glass sphere (the classic caustics setup), to check
/// specular transport against an independent renderer:
///
/// - mirror: [`crate::Bsdf::Conductor`] with F0 = 1 and roughness 0 (a
///   perfect mirror, Mitsuba's `conductor` with `material = "none"`),
///   centre (-0.42, -0.7, -0.3), radius 0.3;
/// - glass: smooth [`crate::Bsdf::Dielectric`] of IOR 1.5, clear, centre
///   (0.42, -0.7, 0.3), radius 0.3.
///
/// Both are UV spheres of 64 segments and 32 rings with smooth normals
/// (export the meshes to compare exactly).
pub fn cornell_spheres() -> Scene {
    let mut s = cornell_box();
    s.instances.retain(|i| s.meshes[i.mesh].name != "cornell box");
    let mirror = s.add_material(crate::materials::Material {
        name: "mirror".into(),
        bsdf: crate::materials::Bsdf::Conductor {
            albedo: crate::materials::Albedo::Constant(Vec3::ONE),
            roughness: 0.0,
        },
        emission: Vec3::ZERO,
    });
    let glass = s.add_material(crate::materials::Material {
        name: "glass".into(),
        bsdf: crate::materials::Bsdf::Dielectric { ior: 1.5, roughness: 0.0, tint: Vec3::ONE },
        emission: Vec3::ZERO,
    });
    for (centre, mat, name) in
        [(Vec3::new(-0.42, -0.7, -0.3), mirror, "mirror sphere"), (Vec3::new(0.42, -0.7, 0.3), glass, "glass sphere")]
    {
        let m = s.add_mesh(shapes::uv_sphere(centre, 0.3, 64, 32, mat).named(name));
        s.add_instance(crate::scene::Instance::new(m, Affine3A::IDENTITY));
    }
    s
}

/// Renames a mesh in a builder chain.
trait TriangleMeshNamed {
    fn named(self, name: &str) -> Self;
}

impl TriangleMeshNamed for crate::mesh::TriangleMesh {
    fn named(mut self, name: &str) -> Self {
        self.name = name.to_string();
        self
    }
}

/// Wood-like grain for floors and tables.
fn wood(seed: u32, dark: bool) -> Texture {
    let (a, b) = if dark {
        (Vec3::new(0.20, 0.10, 0.05), Vec3::new(0.33, 0.18, 0.08))
    } else {
        (Vec3::new(0.45, 0.28, 0.14), Vec3::new(0.62, 0.42, 0.22))
    };
    Texture::Marble { a, b, scale: 6.0, turbulence: 1.5, seed }
}

fn library() -> Scene {
    let mut b = SceneBuilder::new();
    let mut rng = SceneRng::new(0x11b);
    let floor = b.glossy_textured("floor", wood(1, false), 0.25);
    let wall = b.diffuse_textured(
        "wallpaper",
        Texture::Noise {
            a: Vec3::new(0.55, 0.5, 0.4),
            b: Vec3::new(0.7, 0.65, 0.52),
            scale: 12.0,
            octaves: 3,
            seed: 5,
        },
    );
    let ceiling = b.diffuse("ceiling", Vec3::splat(0.8));
    let shelf_mat = b.diffuse_textured("shelf", wood(2, true));
    let lamp = b.emitter("panel", Vec3::splat(15.0));
    let size = Vec3::new(6.0, 3.0, 6.0);
    b.room(size, floor, wall, ceiling, &[Window { wall: 1, u: (0.35, 0.75), v: (0.3, 0.85) }], 0.5);
    b.environment(Environment::Sky {
        zenith: Vec3::new(3.0, 3.8, 5.5),
        horizon: Vec3::new(6.0, 5.8, 5.3),
        ground: Vec3::splat(0.8),
    });
    b.add(shapes::quad(Vec3::new(0.0, 2.98, 0.0), Vec3::X * 0.6, -Vec3::Z * 0.6, lamp).flipped());
    let book_colours = [
        Vec3::new(0.45, 0.05, 0.04),
        Vec3::new(0.05, 0.25, 0.08),
        Vec3::new(0.04, 0.07, 0.3),
        Vec3::new(0.6, 0.42, 0.1),
        Vec3::new(0.3, 0.04, 0.12),
        Vec3::new(0.05, 0.3, 0.3),
        Vec3::new(0.7, 0.65, 0.55),
    ];
    let book_mats: Vec<_> =
        book_colours.iter().enumerate().map(|(i, &c)| b.glossy(&format!("book{i}"), c, 0.4)).collect();
    // Two bookcases: along the back wall and the left wall.
    for (origin, along, depth_dir) in
        [(Vec3::new(-2.6, 0.0, -2.95), Vec3::X, Vec3::Z), (Vec3::new(-2.95, 0.0, 2.2), -Vec3::Z, Vec3::X)]
    {
        let (width, depth, height, shelves) = (3.6, 0.35, 2.4, 4);
        let mut case = crate::mesh::TriangleMesh { name: "bookcase".into(), ..Default::default() };
        let slab = |a: Vec3, b: Vec3| shapes::cuboid(a.min(b), a.max(b), shelf_mat);
        let side = depth_dir * depth;
        case.append(&slab(origin, origin + along * 0.04 + side + Vec3::Y * height));
        case.append(&slab(origin + along * (width - 0.04), origin + along * width + side + Vec3::Y * height));
        let mut books = crate::mesh::TriangleMesh { name: "books".into(), ..Default::default() };
        for s in 0..=shelves {
            let y = s as f32 * height / shelves as f32;
            case.append(&slab(origin + Vec3::Y * y, origin + along * width + side + Vec3::Y * (y + 0.03)));
            if s == shelves {
                break;
            }
            let mut x = 0.06;
            while x < width - 0.12 {
                let t = rng.range(0.03, 0.07);
                let h = rng.range(0.28, 0.48).min(height / shelves as f32 - 0.05);
                let d = rng.range(0.22, 0.3);
                let lean = if rng.chance(0.05) { 0.1 } else { 0.0 };
                let p0 = origin + along * x + Vec3::Y * (y + 0.03) + depth_dir * 0.03;
                let book = shapes::cuboid(Vec3::ZERO, Vec3::new(t, h, d), *rng.pick(&book_mats));
                let basis = glam::Mat3::from_cols(along, Vec3::Y, depth_dir);
                let m = Affine3A::from_mat3_translation(basis * glam::Mat3::from_rotation_z(-lean), p0);
                books.append(&book.transformed(&m));
                x += t + rng.range(0.002, 0.01) + lean * 0.5;
            }
        }
        b.add(case);
        b.add(books);
    }
    // A reading table with a lamp-lit book and a metal bowl.
    let table = b.glossy_textured("table", wood(3, true), 0.15);
    let mut t = shapes::cuboid(Vec3::new(-0.8, 0.72, -0.5), Vec3::new(0.8, 0.78, 0.5), table);
    for (x, z) in [(-0.72, -0.42), (0.72, -0.42), (-0.72, 0.42), (0.72, 0.42)] {
        t.append(&shapes::cylinder(Vec3::new(x, 0.0, z), Vec3::Y * 0.72, 0.04, 16, false, table));
    }
    b.place(t, Affine3A::from_translation(Vec3::new(0.6, 0.0, 0.3)), None);
    let brass = b.conductor("brass", Vec3::new(0.9, 0.7, 0.35), 0.2);
    b.add(shapes::torus(Vec3::new(0.9, 0.84, 0.4), 0.12, 0.04, 32, 12, brass));
    b.add(shapes::cuboid(Vec3::new(0.1, 0.78, 0.2), Vec3::new(0.4, 0.82, 0.6), book_mats[0]));
    b.camera(Vec3::new(2.3, 1.6, 2.5), Vec3::new(-1.0, 1.0, -1.5), 55.0);
    b.finish()
}

/// A closed thin-walled glass profile (r, y): up the outside, down the inside.
fn wine_glass_profile() -> Vec<Vec2> {
    let mut p = vec![
        Vec2::new(0.0, 0.0),
        Vec2::new(0.07, 0.0),
        Vec2::new(0.07, 0.006),
        Vec2::new(0.012, 0.015),
        Vec2::new(0.008, 0.1),
    ];
    let bowl = 10;
    for i in 0..=bowl {
        let t = i as f32 / bowl as f32;
        p.push(Vec2::new(0.01 + 0.055 * (t * PI * 0.55).sin(), 0.1 + 0.12 * t));
    }
    let rim = *p.last().unwrap();
    for i in 0..=bowl {
        let t = 1.0 - i as f32 / bowl as f32;
        let r = (0.01 + 0.055 * (t * PI * 0.55).sin() - 0.004).max(0.0);
        p.push(Vec2::new(if i == bowl { 0.0 } else { r.min(rim.x - 0.004) }, 0.106 + 0.114 * t));
    }
    p
}

fn dining() -> Scene {
    let mut b = SceneBuilder::new();
    let floor =
        b.diffuse_textured("floor", Texture::Checker { a: Vec3::splat(0.65), b: Vec3::splat(0.15), scale: 1.0 });
    let wall = b.diffuse("wall", Vec3::new(0.7, 0.6, 0.5));
    let ceiling = b.diffuse("ceiling", Vec3::splat(0.8));
    b.room(Vec3::new(5.0, 3.0, 5.0), floor, wall, ceiling, &[Window { wall: 2, u: (0.55, 0.9), v: (0.35, 0.85) }], 1.0);
    b.environment(Environment::Sky {
        zenith: Vec3::new(2.5, 3.2, 5.5),
        horizon: Vec3::new(6.5, 6.2, 5.4),
        ground: Vec3::splat(0.8),
    });
    let table = b.glossy_textured("table", wood(7, true), 0.08);
    let cloth = b.diffuse("runner", Vec3::new(0.6, 0.1, 0.1));
    let mut t = shapes::cuboid(Vec3::new(-1.0, 0.72, -0.6), Vec3::new(1.0, 0.77, 0.6), table);
    for (x, z) in [(-0.9, -0.5), (0.9, -0.5), (-0.9, 0.5), (0.9, 0.5)] {
        t.append(&shapes::cylinder(Vec3::new(x, 0.0, z), Vec3::Y * 0.72, 0.045, 16, false, table));
    }
    b.add(t);
    b.add(shapes::cuboid(Vec3::new(-0.9, 0.77, -0.15), Vec3::new(0.9, 0.772, 0.15), cloth));
    let glass = b.glass("glass", 1.5, 0.0, Vec3::ONE);
    let green_glass = b.glass("bottle glass", 1.5, 0.0, Vec3::new(0.4, 0.8, 0.45));
    let plate = b.glossy("porcelain", Vec3::splat(0.85), 0.05);
    let silver = b.conductor("silver", Vec3::new(0.95, 0.93, 0.88), 0.08);
    let profile = wine_glass_profile();
    for (i, (x, z)) in [(-0.55, 0.28), (0.05, 0.3), (0.5, -0.25), (-0.2, -0.3)].into_iter().enumerate() {
        let y = 0.772;
        b.add(shapes::lathe(Vec3::new(x, y, z), &profile, 32, glass).named(&format!("wine glass {i}")));
        b.add(shapes::cylinder(Vec3::new(x + 0.22, y, z), Vec3::Y * 0.012, 0.12, 32, true, plate));
        b.add(shapes::rod(
            Vec3::new(x + 0.38, y + 0.005, z - 0.08),
            Vec3::new(x + 0.38, y + 0.005, z + 0.1),
            0.006,
            6,
            silver,
        ));
    }
    // A tumbler and a bottle.
    let tumbler = [
        Vec2::new(0.0, 0.0),
        Vec2::new(0.045, 0.0),
        Vec2::new(0.05, 0.11),
        Vec2::new(0.045, 0.11),
        Vec2::new(0.04, 0.01),
        Vec2::new(0.0, 0.01),
    ];
    b.add(shapes::lathe(Vec3::new(0.35, 0.772, 0.15), &tumbler, 32, glass));
    let bottle = [
        Vec2::new(0.0, 0.0),
        Vec2::new(0.06, 0.0),
        Vec2::new(0.065, 0.02),
        Vec2::new(0.065, 0.2),
        Vec2::new(0.05, 0.25),
        Vec2::new(0.018, 0.3),
        Vec2::new(0.016, 0.36),
        Vec2::new(0.0, 0.36),
    ];
    b.add(shapes::lathe(Vec3::new(-0.1, 0.772, 0.0), &bottle, 32, green_glass));
    // Pendant lamp.
    let lamp = b.emitter("lamp", Vec3::splat(60.0));
    let shade = b.conductor("shade", Vec3::new(0.2, 0.2, 0.22), 0.3);
    b.add(shapes::quad(Vec3::new(0.0, 1.9, 0.0), Vec3::X * 0.2, Vec3::Z * 0.2, lamp).flipped());
    b.add(shapes::rod(Vec3::new(0.0, 1.91, 0.0), Vec3::new(0.0, 3.0, 0.0), 0.008, 6, shade));
    b.add(shapes::cone(Vec3::new(0.0, 1.9, 0.0), Vec3::new(0.0, 2.1, 0.0), 0.3, 24, shade));
    b.camera(Vec3::new(0.25, 1.25, 1.25), Vec3::new(-0.05, 0.84, 0.0), 40.0);
    b.finish()
}

fn stairway() -> Scene {
    let mut b = SceneBuilder::new();
    let plaster = b.diffuse("plaster", Vec3::new(0.75, 0.72, 0.68));
    let floor = b.diffuse_textured(
        "tiles",
        Texture::Checker { a: Vec3::new(0.6, 0.55, 0.5), b: Vec3::new(0.3, 0.27, 0.25), scale: 2.0 },
    );
    let stone = b.glossy("stone", Vec3::new(0.6, 0.58, 0.55), 0.35);
    let metal = b.conductor("rail", Vec3::new(0.8, 0.8, 0.82), 0.25);
    let lamp = b.emitter("hidden lamp", Vec3::new(60.0, 52.0, 40.0));
    let size = Vec3::new(4.0, 6.0, 6.0);
    b.room(size, floor, plaster, plaster, &[], 1.0);
    // Stairs up along +Z on the left, to a landing at the back.
    let (steps, rise, run, width) = (12, 0.25, 0.3, 1.2);
    let origin = Vec3::new(-2.0, 0.0, -1.6);
    b.add(shapes::stairs(origin, steps, width, run, rise, stone));
    let landing_y = steps as f32 * rise;
    let land_z = origin.z + steps as f32 * run;
    b.add(shapes::cuboid(Vec3::new(-2.0, landing_y - 0.2, land_z), Vec3::new(2.0, landing_y, 3.0), stone));
    // A parapet hides the lamp, which faces the ceiling: every path from the
    // light to the stairs bounces off the ceiling or walls first.
    b.add(shapes::cuboid(Vec3::new(-0.8, landing_y, land_z), Vec3::new(2.0, landing_y + 0.9, land_z + 0.1), plaster));
    b.add(shapes::quad(Vec3::new(0.6, landing_y + 0.3, land_z + 0.7), Vec3::X * 0.8, -Vec3::Z * 0.3, lamp));
    // Railing: posts and a handrail along the stairs (thin structures).
    let rail_x = origin.x + width + 0.02;
    for i in (0..steps).step_by(2) {
        let z = origin.z + (i as f32 + 0.5) * run;
        let y = (i + 1) as f32 * rise;
        b.add(shapes::rod(Vec3::new(rail_x, y, z), Vec3::new(rail_x, y + 0.9, z), 0.012, 6, metal));
    }
    b.add(shapes::rod(
        Vec3::new(rail_x, rise + 0.9, origin.z + 0.5 * run),
        Vec3::new(rail_x, landing_y + 0.9, land_z - 0.5 * run),
        0.02,
        8,
        metal,
    ));
    b.camera(Vec3::new(1.6, 1.5, -2.7), Vec3::new(-1.2, 2.0, 1.0), 60.0);
    b.finish()
}

fn spaceship() -> Scene {
    let mut b = SceneBuilder::new();
    let ground =
        b.diffuse_textured("ground", Texture::Checker { a: Vec3::splat(0.7), b: Vec3::splat(0.25), scale: 1.0 });
    let hull = b.conductor("hull", Vec3::new(0.85, 0.86, 0.9), 0.15);
    let paint = b.glossy("paint", Vec3::new(0.7, 0.15, 0.1), 0.2);
    let glass = b.glass("canopy", 1.5, 0.0, Vec3::new(0.85, 0.95, 1.0));
    let seat = b.diffuse("seat", Vec3::new(0.1, 0.1, 0.12));
    let glow = b.emitter("engine glow", Vec3::new(8.0, 4.0, 1.5));
    let sun = b.emitter("sun", Vec3::splat(40.0));
    b.environment(Environment::Sky {
        zenith: Vec3::new(0.3, 0.45, 0.9),
        horizon: Vec3::new(0.9, 0.9, 1.0),
        ground: Vec3::splat(0.1),
    });
    b.add(shapes::quad(Vec3::ZERO, Vec3::X * 20.0, -Vec3::Z * 20.0, ground).with_uv_scale(Vec2::splat(20.0)));
    let lift = Vec3::Y * 0.6;
    // Fuselage: a sphere stretched along Z.
    let body = shapes::uv_sphere(Vec3::ZERO, 1.0, 40, 20, hull)
        .transformed(&Affine3A::from_scale_rotation_translation(Vec3::new(0.45, 0.3, 1.5), Quat::IDENTITY, lift));
    b.add(body);
    for s in [-1.0f32, 1.0] {
        let wing = shapes::cuboid(Vec3::new(-0.9, -0.025, -0.5), Vec3::new(0.9, 0.025, 0.35), paint).transformed(
            &Affine3A::from_rotation_translation(
                Quat::from_rotation_z(s * 0.12),
                lift + Vec3::new(s * 1.0, -0.05, 0.2),
            ),
        );
        b.add(wing);
        let eng = Vec3::new(s * 0.45, -0.05, 1.1) + lift;
        b.add(shapes::cylinder(eng - Vec3::Z * 0.9, Vec3::Z * 0.9, 0.14, 24, false, hull));
        b.add(shapes::cylinder(eng - Vec3::Z * 0.92, Vec3::Z * 0.02, 0.13, 24, true, glow));
    }
    b.add(shapes::cone(lift + Vec3::new(0.0, 0.15, 1.2), lift + Vec3::new(0.0, 0.75, 1.45), 0.25, 16, paint));
    // Pilot seat under a glass canopy (a closed ellipsoid).
    b.add(shapes::cuboid(lift + Vec3::new(-0.12, 0.15, -0.75), lift + Vec3::new(0.12, 0.45, -0.45), seat));
    let canopy =
        shapes::uv_sphere(Vec3::ZERO, 1.0, 40, 20, glass).transformed(&Affine3A::from_scale_rotation_translation(
            Vec3::new(0.28, 0.28, 0.6),
            Quat::IDENTITY,
            lift + Vec3::new(0.0, 0.22, -0.55),
        ));
    b.add(canopy);
    b.add(shapes::quad(Vec3::new(4.0, 8.0, -3.0), Vec3::X * 1.0, -Vec3::Z * 1.0, sun).flipped());
    b.camera(Vec3::new(-2.6, 2.0, -3.6), lift + Vec3::new(0.0, 0.1, -0.2), 40.0);
    b.finish()
}

/// A blobby head: a sphere with a snout, brow and ears pushed out of it.
fn head_mesh(mat: crate::materials::MaterialId) -> crate::mesh::TriangleMesh {
    let mut m = shapes::uv_sphere(Vec3::ZERO, 0.5, 64, 32, mat);
    let bumps = [
        (Vec3::new(0.0, -0.12, 0.48), 0.22, 0.14),
        (Vec3::new(0.0, 0.15, 0.45), 0.25, 0.06),
        (Vec3::new(0.45, 0.05, 0.0), 0.16, 0.16),
        (Vec3::new(-0.45, 0.05, 0.0), 0.16, 0.16),
        (Vec3::new(0.0, 0.45, -0.1), 0.35, 0.05),
    ];
    for p in &mut m.positions {
        let dir = p.normalize();
        let mut r = 0.5;
        for &(c, width, height) in &bumps {
            let d = (dir * 0.5 - c).length();
            r += height * (-(d * d) / (width * width)).exp();
        }
        *p = dir * r;
    }
    // Eye sockets.
    for p in &mut m.positions {
        for c in [Vec3::new(0.16, 0.08, 0.45), Vec3::new(-0.16, 0.08, 0.45)] {
            let d = (*p - c).length();
            *p -= p.normalize() * 0.06 * (-(d * d) / 0.006).exp();
        }
    }
    m.normals = m.vertex_normals();
    m.name = "head".into();
    m
}

fn monkey() -> Scene {
    let mut b = SceneBuilder::new();
    let floor = b.glossy_textured("floor", wood(11, false), 0.3);
    let wall = b.diffuse("wall", Vec3::new(0.8, 0.8, 0.75));
    let red = b.diffuse("red", Vec3::new(0.7, 0.12, 0.1));
    let blue = b.diffuse("blue", Vec3::new(0.12, 0.2, 0.7));
    let ceiling = b.diffuse("ceiling", Vec3::splat(0.85));
    let fur = b.glossy("head", Vec3::new(0.6, 0.4, 0.2), 0.3);
    let plinth = b.diffuse("plinth", Vec3::splat(0.6));
    let lamp = b.emitter("lamp", Vec3::splat(10.0));
    b.room(Vec3::new(5.0, 3.0, 5.0), floor, wall, ceiling, &[], 1.0);
    b.add(shapes::quad(Vec3::new(-2.49, 1.3, 0.0), Vec3::Y * 1.3, Vec3::Z * 2.5, red));
    b.add(shapes::quad(Vec3::new(2.49, 1.3, 0.0), Vec3::Z * 2.5, Vec3::Y * 1.3, blue));
    b.add(shapes::quad(Vec3::new(0.0, 2.98, 0.0), Vec3::X * 0.6, -Vec3::Z * 0.6, lamp).flipped());
    b.add(shapes::cylinder(Vec3::ZERO, Vec3::Y * 0.6, 0.35, 32, true, plinth));
    let head = head_mesh(fur);
    b.place(
        head,
        Affine3A::from_rotation_translation(Quat::from_rotation_y(-0.35), Vec3::new(-0.25, 1.15, 0.0)),
        Some(Vec3::new(0.25, 0.05, 0.0)),
    );
    b.camera(Vec3::new(0.0, 1.45, 2.3), Vec3::new(0.0, 1.05, 0.0), 50.0);
    b.scene.camera.shutter_open = 0.0;
    b.scene.camera.shutter_close = 1.0;
    b.finish()
}

fn plants() -> Scene {
    let mut b = SceneBuilder::new();
    let floor = b.diffuse_textured(
        "floor",
        Texture::Noise {
            a: Vec3::new(0.35, 0.3, 0.25),
            b: Vec3::new(0.55, 0.5, 0.42),
            scale: 3.0,
            octaves: 4,
            seed: 9,
        },
    );
    let wall = b.diffuse("wall", Vec3::new(0.75, 0.75, 0.7));
    let ceiling = b.diffuse("ceiling", Vec3::splat(0.8));
    let pot = b.glossy("terracotta", Vec3::new(0.6, 0.28, 0.15), 0.4);
    let soil = b.diffuse("soil", Vec3::new(0.12, 0.08, 0.05));
    let stem = b.diffuse("stem", Vec3::new(0.25, 0.4, 0.12));
    let leaf_mats =
        [b.glossy("leaf a", Vec3::new(0.1, 0.4, 0.08), 0.35), b.glossy("leaf b", Vec3::new(0.2, 0.5, 0.1), 0.4)];
    let light = b.emitter("softbox", Vec3::splat(4.0));
    b.room(Vec3::new(6.0, 3.0, 6.0), floor, wall, ceiling, &[], 1.0);
    b.add(shapes::quad(Vec3::new(-0.5, 2.95, 0.5), Vec3::X * 1.2, -Vec3::Z * 1.0, light).flipped());
    let pot_profile = [
        Vec2::new(0.0, 0.0),
        Vec2::new(0.13, 0.0),
        Vec2::new(0.17, 0.28),
        Vec2::new(0.19, 0.3),
        Vec2::new(0.19, 0.33),
        Vec2::new(0.16, 0.33),
        Vec2::new(0.0, 0.29),
    ];
    let spots = [(-1.1, -0.8, 0.9), (-0.2, 0.2, 1.2), (0.7, -0.6, 1.0), (1.3, 0.5, 0.7), (-0.9, 0.9, 0.6)];
    for (i, &(x, z, h)) in spots.iter().enumerate() {
        let base = Vec3::new(x, 0.0, z);
        b.add(shapes::lathe(base, &pot_profile, 24, pot));
        b.add(shapes::cylinder(base + Vec3::Y * 0.27, Vec3::Y * 0.01, 0.165, 24, true, soil));
        b.add(shapes::plant(base + Vec3::Y * 0.28, h, 9 + i as u32, 100 + i as u64, stem, leaf_mats[i % 2]));
        // A few grass-like blades (thin structures).
        for k in 0..5 {
            let a = k as f32 * 1.3 + i as f32;
            let tip = base + Vec3::new(a.cos() * 0.12, 0.28 + h * 0.5, a.sin() * 0.12);
            b.add(shapes::rod(base + Vec3::Y * 0.28, tip, 0.004, 4, stem));
        }
    }
    b.camera(Vec3::new(0.3, 1.1, 2.8), Vec3::new(-0.2, 0.75, 0.2), 45.0);
    // Focus on the middle plant; the others fall out of focus.
    b.scene.camera.focus_distance = Vec3::new(0.3, 1.1, 2.8).distance(Vec3::new(-0.2, 0.8, 0.2));
    b.scene.camera.aperture_radius = 0.06;
    b.finish()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_name_builds_a_valid_lit_scene() {
        for name in showcase_names() {
            let s = showcase(name).unwrap();
            let summary = s.validate().unwrap_or_else(|e| panic!("{name}: {e}"));
            assert!(summary.has_light(), "{name} has no light");
            assert!(summary.triangles < 200_000, "{name}: {} triangles", summary.triangles);
        }
        assert!(showcase("nope").is_err());
    }

    #[test]
    fn cornell_box_light_faces_down_and_is_the_documented_size() {
        let s = cornell_box();
        let light = s.materials.iter().position(|m| m.name == "light").unwrap() as u32;
        let mesh = s.meshes.iter().find(|m| m.material_ids.contains(&light)).unwrap();
        let (lo, hi) = mesh.bounds().unwrap();
        assert!(
            (lo - Vec3::new(-0.23, 0.99, -0.18)).length() < 1e-5 && (hi - Vec3::new(0.23, 0.99, 0.2)).length() < 1e-5
        );
        for t in &mesh.indices {
            let [a, b, c] = t.map(|i| mesh.positions[i as usize]);
            assert!((b - a).cross(c - a).y < 0.0);
        }
    }
}
