//! The Cornell box against an independent renderer. Mitsuba 3 rendered
//! `mi.cornell_box()` (and the same box with a mirror and a glass sphere,
//! smooth and GGX-rough) at
//! 64 x 64, max depth 5, box filter (scenes/reference/mitsuba3_cornell_box.py);
//! its image means and 4 x 4 block means are below. dasr's
//! `showcase::cornell_box()` and `showcase::cornell_spheres()` must
//! reproduce them: this checks the scene definitions (geometry,
//! orientation, materials, light, camera) and the renderer together,
//! including specular and rough (GGX) reflection and refraction; and the
//! example OBJ room with image textures, loaded by both renderers' own OBJ
//! and image loaders.

use dasr_render::render::{PreparedScene, RenderSettings, Renderer};
use dasr_render::showcase::{cornell_box, cornell_spheres};
use dasr_render::{Albedo, Bsdf, Scene};
use glam::Vec3;

type Blocks = [[[f32; 3]; 4]; 4];

/// Mitsuba 3.9.1 (scalar_rgb), `box`, 1024 spp.
const BOX_MEAN: [f32; 3] = [0.227182, 0.138714, 0.059552];
const BOX_BLOCKS: Blocks = [
    [
        [0.10075, 0.01815, 0.00725],
        [0.99711, 0.70291, 0.33432],
        [0.96917, 0.70416, 0.33263],
        [0.04392, 0.03841, 0.00749],
    ],
    [
        [0.17772, 0.01885, 0.00845],
        [0.26840, 0.12804, 0.05526],
        [0.27210, 0.15406, 0.06319],
        [0.05031, 0.07967, 0.01112],
    ],
    [
        [0.10343, 0.01027, 0.00459],
        [0.10372, 0.04260, 0.01736],
        [0.17379, 0.10002, 0.04049],
        [0.03945, 0.06118, 0.00867],
    ],
    [
        [0.10276, 0.03238, 0.01438],
        [0.15649, 0.07260, 0.03208],
        [0.02767, 0.01167, 0.00461],
        [0.04813, 0.04443, 0.01095],
    ],
];

/// Mitsuba 3.9.1 (scalar_rgb), `spheres`, 4096 spp.
const SPHERES_MEAN: [f32; 3] = [0.249492, 0.152080, 0.065679];
const SPHERES_BLOCKS: Blocks = [
    [
        [0.08168, 0.01415, 0.00547],
        [0.95059, 0.68266, 0.32562],
        [0.93579, 0.68670, 0.32535],
        [0.03764, 0.03303, 0.00617],
    ],
    [
        [0.16482, 0.01798, 0.00800],
        [0.27390, 0.13603, 0.05934],
        [0.25314, 0.14382, 0.05964],
        [0.04765, 0.07518, 0.01055],
    ],
    [
        [0.13833, 0.01622, 0.00717],
        [0.24429, 0.12694, 0.05532],
        [0.21924, 0.12488, 0.05170],
        [0.04362, 0.06249, 0.00952],
    ],
    [
        [0.14125, 0.04554, 0.02013],
        [0.20142, 0.10273, 0.04470],
        [0.18363, 0.10637, 0.04491],
        [0.07488, 0.05856, 0.01727],
    ],
];

/// Mitsuba 3.9.1 (scalar_rgb), `rough`, 1024 spp.
const ROUGH_MEAN: [f32; 3] = [0.246885, 0.150766, 0.065154];
const ROUGH_BLOCKS: Blocks = [
    [
        [0.08120, 0.01391, 0.00538],
        [0.95210, 0.68401, 0.32626],
        [0.93537, 0.68650, 0.32529],
        [0.03678, 0.03260, 0.00599],
    ],
    [
        [0.16419, 0.01788, 0.00796],
        [0.27262, 0.13554, 0.05913],
        [0.25283, 0.14371, 0.05961],
        [0.04768, 0.07517, 0.01055],
    ],
    [
        [0.13730, 0.01608, 0.00711],
        [0.24074, 0.12609, 0.05511],
        [0.20965, 0.11933, 0.04925],
        [0.04256, 0.06150, 0.00925],
    ],
    [
        [0.13951, 0.04509, 0.01995],
        [0.19363, 0.09886, 0.04299],
        [0.17138, 0.09865, 0.04180],
        [0.07261, 0.05733, 0.01682],
    ],
];

/// Mitsuba 3.9.1 (scalar_rgb), scenes/assets/room.obj without its metal plate, 1024 spp.
const ROOM_MEAN: [f32; 3] = [0.158938, 0.082495, 0.049070];
const ROOM_BLOCKS: Blocks = [
    [
        [0.14204, 0.03262, 0.02101],
        [0.16804, 0.10845, 0.07585],
        [0.20622, 0.14916, 0.10638],
        [0.14473, 0.10136, 0.07029],
    ],
    [
        [0.18261, 0.03963, 0.02543],
        [0.21300, 0.13962, 0.09234],
        [0.27381, 0.20742, 0.15036],
        [0.20922, 0.15481, 0.11040],
    ],
    [
        [0.12018, 0.03409, 0.01167],
        [0.14858, 0.05792, 0.01819],
        [0.16555, 0.07212, 0.02915],
        [0.13211, 0.06053, 0.02726],
    ],
    [
        [0.09881, 0.03568, 0.01030],
        [0.11235, 0.04175, 0.01208],
        [0.11931, 0.04485, 0.01294],
        [0.10645, 0.03990, 0.01145],
    ],
];

/// Renders `scene` at 32 x 32 with 1024 spp (1M paths) and compares the
/// image mean (relative tolerance 1.5 %) and 4 x 4 block means (8 % +
/// 0.003) with Mitsuba's. Measured over seeds at this sample count, the
/// image mean's relative standard deviation is 0.35 % (box) and 0.3 %
/// (spheres), a block's about 1.5 %: the tolerances are over 4 sigma.
fn check_against_mitsuba(name: &str, scene: &Scene, mean_ref: [f32; 3], blocks_ref: &Blocks) {
    check_against_mitsuba_spp(name, scene, mean_ref, blocks_ref, 1024);
}

fn check_against_mitsuba_spp(name: &str, scene: &Scene, mean_ref: [f32; 3], blocks_ref: &Blocks, spp: u32) {
    let size = 32u32;
    let prepared = PreparedScene::new(scene).unwrap();
    let settings = RenderSettings::new(size, size).max_depth(5).seed(7);
    let buffers = Renderer::new(&prepared, settings).render_uniform(spp).unwrap();
    assert_eq!(buffers.invalid_samples, 0, "{name}");
    let pixels = buffers.mean_color();
    let mean = pixels.iter().copied().sum::<Vec3>() / pixels.len() as f32;
    let reference = Vec3::from(mean_ref);
    let rel = (mean - reference).abs() / reference;
    assert!(rel.max_element() < 0.015, "{name}: image mean {mean} vs Mitsuba {reference} (relative {rel})");
    let b = (size / 4) as usize;
    for (r, row) in blocks_ref.iter().enumerate() {
        for (c, &block) in row.iter().enumerate() {
            let mut sum = Vec3::ZERO;
            for y in r * b..(r + 1) * b {
                for x in c * b..(c + 1) * b {
                    sum += pixels[y * size as usize + x];
                }
            }
            let ours = sum / (b * b) as f32;
            let theirs = Vec3::from(block);
            let err = (ours - theirs).abs() - (theirs * 0.08 + Vec3::splat(0.003));
            assert!(err.max_element() < 0.0, "{name}: block ({r}, {c}): {ours} vs Mitsuba {theirs}");
        }
    }
}

#[test]
fn cornell_box_matches_mitsuba3() {
    check_against_mitsuba("cornell box", &cornell_box(), BOX_MEAN, &BOX_BLOCKS);
}

#[test]
fn cornell_box_with_mirror_and_glass_spheres_matches_mitsuba3() {
    check_against_mitsuba("cornell spheres", &cornell_spheres(), SPHERES_MEAN, &SPHERES_BLOCKS);
}

#[test]
fn cornell_box_with_rough_conductor_and_rough_glass_matches_mitsuba3() {
    let mut scene = cornell_spheres();
    for m in &mut scene.materials {
        match m.name.as_str() {
            "mirror" => m.bsdf = Bsdf::Conductor { albedo: Albedo::Constant(Vec3::ONE), roughness: 0.2 },
            "glass" => m.bsdf = Bsdf::Dielectric { ior: 1.5, roughness: 0.1, tint: Vec3::ONE },
            _ => {}
        }
    }
    check_against_mitsuba("rough spheres", &scene, ROUGH_MEAN, &ROUGH_BLOCKS);
}

#[test]
fn textured_obj_room_matches_mitsuba3() {
    // The OBJ/MTL/PNG pipeline (tobj, MTL mapping, sRGB decoding, uv
    // convention, bilinear lookup) against Mitsuba's own loaders. The image
    // mean's relative standard deviation at 512 spp is 0.1 %, so 256 spp
    // keeps the 1.5 % tolerance far away from noise.
    let assets = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../scenes/assets");
    let mut scene = Scene::default();
    let meshes = dasr_render::obj::load_obj(&assets.join("room.obj")).unwrap().append_to(&mut scene);
    for m in meshes {
        if scene.meshes[m].name != "metal" {
            scene.add_instance(dasr_render::Instance::new(m, glam::Affine3A::IDENTITY));
        }
    }
    scene.camera = dasr_render::Camera {
        position: Vec3::new(0.6, 1.4, 3.6),
        target: Vec3::new(0.0, 0.6, 0.0),
        vertical_fov_deg: 50.0,
        ..dasr_render::Camera::default()
    };
    check_against_mitsuba_spp("textured room", &scene, ROOM_MEAN, &ROOM_BLOCKS, 256);
}
