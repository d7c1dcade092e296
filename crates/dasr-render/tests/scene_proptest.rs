//! Property tests: random and mutated OBJ, MTL and scene-TOML text never
//! makes the loaders panic, and whatever they accept is a valid scene (and a scene file
//! that prepares renders finite buffers).
//! Inputs are written to temporary files, as users would give them.

mod scene_support;

use dasr_render::obj::load_obj;
use dasr_render::scene_file::load_scene_file;
use dasr_render::{PreparedScene, RenderSettings, Renderer};
use proptest::prelude::*;
use scene_support::{png_bytes, scenes_dir, TempDir};

/// Numbers as they appear in broken files: ordinary, huge, tiny, special.
fn number() -> impl Strategy<Value = String> {
    prop_oneof![
        (-10.0f32..10.0).prop_map(|x| format!("{x}")),
        (-5i64..40).prop_map(|x| x.to_string()),
        Just("nan".to_string()),
        Just("inf".to_string()),
        Just("-inf".to_string()),
        Just("1e39".to_string()),
        Just("-0".to_string()),
        Just("".to_string()),
        Just("x".to_string()),
        Just("9223372036854775808".to_string()),
    ]
}

/// A face corner: v, v/vt, v//vn or v/vt/vn with odd indices.
fn corner() -> impl Strategy<Value = String> {
    let idx = prop_oneof![
        (-6i64..12).prop_map(|i| i.to_string()),
        Just("".to_string()),
        Just("-9223372036854775808".to_string())
    ];
    (idx.clone(), idx.clone(), idx, 0u8..4).prop_map(|(a, b, c, form)| match form {
        0 => a,
        1 => format!("{a}/{b}"),
        2 => format!("{a}//{c}"),
        _ => format!("{a}/{b}/{c}"),
    })
}

fn obj_line() -> impl Strategy<Value = String> {
    prop_oneof![
        4 => prop::collection::vec(number(), 0..5).prop_map(|v| format!("v {}", v.join(" "))),
        2 => prop::collection::vec(number(), 0..4).prop_map(|v| format!("vt {}", v.join(" "))),
        2 => prop::collection::vec(number(), 0..4).prop_map(|v| format!("vn {}", v.join(" "))),
        4 => prop::collection::vec(corner(), 0..6).prop_map(|v| format!("f {}", v.join(" "))),
        1 => prop::collection::vec(corner(), 0..3).prop_map(|v| format!("l {}", v.join(" "))),
        1 => "[a-z]{0,6}".prop_map(|n| format!("o {n}")),
        1 => "[a-z]{0,6}".prop_map(|n| format!("g {n}")),
        1 => prop_oneof![Just("a"), Just("b"), Just("missing"), Just("")].prop_map(|n| format!("usemtl {n}")),
        1 => prop_oneof![Just("m.mtl"), Just("absent.mtl"), Just(""), Just("../m.mtl")].prop_map(|n| format!("mtllib {n}")),
        1 => Just("s 1".to_string()),
        1 => "[ -~]{0,20}",
    ]
}

fn mtl_line() -> impl Strategy<Value = String> {
    let key = prop_oneof![
        Just("Kd"),
        Just("Ks"),
        Just("Ka"),
        Just("Ke"),
        Just("Ns"),
        Just("Ni"),
        Just("d"),
        Just("Tr"),
        Just("Tf"),
        Just("illum"),
        Just("map_Kd"),
        Just("newmtl"),
        Just("map_Ks"),
        Just("bump")
    ];
    prop_oneof![
        6 => (key, prop::collection::vec(number(), 0..5)).prop_map(|(k, v)| format!("{k} {}", v.join(" "))),
        2 => prop_oneof![Just("a"), Just("b"), Just("")].prop_map(|n| format!("newmtl {n}")),
        2 => prop_oneof![Just("t.png"), Just("bad.png"), Just("none.png"), Just("-s 1 1 1 t.png"), Just("")].prop_map(|n| format!("map_Kd {n}")),
        1 => "[ -~]{0,20}",
    ]
}

/// Mutations of valid text: replace, insert or delete a byte, or cut it short.
#[derive(Clone, Debug)]
enum Mutation {
    Replace(usize, u8),
    Insert(usize, u8),
    Delete(usize),
    Truncate(usize),
}

fn mutation() -> impl Strategy<Value = Mutation> {
    let byte = prop_oneof![b' '..=b'~', Just(b'\n'), Just(b'"'), Just(b'['), Just(b'='), Just(0xffu8)];
    prop_oneof![
        (any::<usize>(), byte.clone()).prop_map(|(i, b)| Mutation::Replace(i, b)),
        (any::<usize>(), byte).prop_map(|(i, b)| Mutation::Insert(i, b)),
        any::<usize>().prop_map(Mutation::Delete),
        any::<usize>().prop_map(Mutation::Truncate),
    ]
}

fn mutate(text: &str, muts: &[Mutation]) -> Vec<u8> {
    let mut b = text.as_bytes().to_vec();
    for m in muts {
        if b.is_empty() {
            break;
        }
        match *m {
            Mutation::Replace(i, c) => {
                let i = i % b.len();
                b[i] = c;
            }
            Mutation::Insert(i, c) => {
                let i = i % (b.len() + 1);
                b.insert(i, c);
            }
            Mutation::Delete(i) => {
                let i = i % b.len();
                b.remove(i);
            }
            Mutation::Truncate(i) => b.truncate(i % (b.len() + 1)),
        }
    }
    b
}

const VALID_OBJ: &str = "mtllib m.mtl\no quad\nv 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nvt 0 0\nvt 1 0\nvt 1 1\nvt 0 1\nvn 0 0 1\nusemtl a\nf 1/1/1 2/2/1 3/3/1 4/4/1\no tri\nusemtl b\nf -1 -2 -3\n";
const VALID_MTL: &str =
    "newmtl a\nKd 0.5 0.5 0.5\nmap_Kd t.png\n\nnewmtl b\nKs 0.9 0.9 0.9\nNs 100\nd 0.5\nNi 1.5\nKe 1 1 1\n";

/// Loads an OBJ (and MTL) from a fresh directory with a good and a bad
/// texture beside it; accepted meshes must validate.
fn check_obj(obj: &[u8], mtl: &[u8]) {
    let dir = TempDir::new("prop-obj");
    dir.write("m.mtl", mtl);
    dir.write("t.png", png_bytes([200, 100, 50]));
    dir.write("bad.png", b"\x89PNG\r\n\x1a\n\0\0\0\rIHDR");
    let path = dir.write("model.obj", obj);
    if let Ok(scene) = load_obj(&path) {
        for m in &scene.meshes {
            m.validate(scene.materials.len()).unwrap();
            assert!(m.positions.iter().all(|p| p.is_finite()));
        }
    }
}

/// An accepted scene either fails to prepare with an error or renders finite buffers (a
/// tiny image, 1 spp: non-finite samples are counted, never summed).
fn renders_finite(scene: &dasr_render::Scene) {
    let Ok(prepared) = PreparedScene::new(scene) else { return };
    let r = Renderer::new(&prepared, RenderSettings::new(6, 4).max_depth(3)).render_uniform(1).unwrap();
    let finite3 = |v: &[glam::Vec3]| v.iter().all(|c| c.is_finite());
    assert!(finite3(&r.color_sum) && finite3(&r.color_sq_sum) && finite3(&r.albedo_sum) && finite3(&r.normal_sum));
    assert!(r.depth_sum.iter().chain(&r.visibility_sum).all(|v| v.is_finite()));
}

fn cornell_text() -> String {
    std::fs::read_to_string(scenes_dir().join("cornell_box.toml")).unwrap()
}

/// 1 000 cases per property (about 13 s for all four), or `DASR_PROPTEST_CASES`.
fn cases() -> u32 {
    std::env::var("DASR_PROPTEST_CASES").ok().and_then(|s| s.parse().ok()).unwrap_or(1000)
}

proptest! {
    #![proptest_config(ProptestConfig { cases: cases(), failure_persistence: None, ..ProptestConfig::default() })]

    #[test]
    fn random_obj_never_panics(lines in prop::collection::vec(obj_line(), 0..30), mtl in prop::collection::vec(mtl_line(), 0..12)) {
        check_obj(lines.join("\n").as_bytes(), mtl.join("\n").as_bytes());
    }

    #[test]
    fn mutated_obj_and_mtl_never_panic(obj_m in prop::collection::vec(mutation(), 1..6), mtl_m in prop::collection::vec(mutation(), 0..4)) {
        check_obj(&mutate(VALID_OBJ, &obj_m), &mutate(VALID_MTL, &mtl_m));
    }

    #[test]
    fn mutated_scene_toml_never_panics(muts in prop::collection::vec(mutation(), 1..6)) {
        let dir = TempDir::new("prop-toml");
        let path = dir.write("scene.toml", mutate(&cornell_text(), &muts));
        if let Ok(scene) = load_scene_file(&path) {
            scene.validate().unwrap();
            renders_finite(&scene);
        }
    }

    #[test]
    fn random_scene_toml_never_panics(
        values in prop::collection::vec(number(), 12),
        shape in prop_oneof![Just("box"), Just("sphere"), Just("quad"), Just("cylinder"), Just("cone"), Just("torus"), Just("stairs"), Just("plant"), Just("rod"), Just("blob")],
        kind in prop_oneof![Just("diffuse"), Just("conductor"), Just("dielectric"), Just("glossy"), Just("other")],
        extra in "[a-z_]{0,8}",
    ) {
        let v = |i: usize| if values[i].is_empty() { "0".to_string() } else { values[i].clone() };
        let text = format!(
            "[camera]\nposition = [{}, {}, {}]\ntarget = [0, 0, 0]\nfov = {}\naperture = {}\n\n\
             [materials.m]\ntype = \"{kind}\"\nroughness = {}\nemission = [{}, 1, 1]\n\n\
             [[objects]]\nshape = {{ type = \"{shape}\", radius = {}, height = {} }}\nmaterial = \"m\"\nscale = {}\nrotate = [{}, 0, 0]\nmotion = [{}, 0, 0]\n{extra}\n",
            v(0), v(1), v(2), v(3), v(4), v(5), v(6), v(7), v(8), v(9), v(10), v(11),
        );
        let dir = TempDir::new("prop-toml-rand");
        let path = dir.write("scene.toml", text);
        if let Ok(scene) = load_scene_file(&path) {
            scene.validate().unwrap();
            renders_finite(&scene);
        }
    }
}
