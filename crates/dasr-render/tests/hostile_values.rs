//! Hostile scene values: the broken inputs found by hand (texture parameters, MTL values
//! TOML refuses, sizes of 1e38) are errors naming the field; a TOML albedo/emission and the
//! same values as MTL `Kd`/`Ke` get the same verdict; and 1 000 seeded mutations each of a
//! TOML scene and of an MTL file never panic: each either fails with an error naming the
//! file or loads a scene that validates and renders finite pixels.

use std::path::{Path, PathBuf};

use dasr_render::scene_file::parse_scene_str;
use dasr_render::{PreparedScene, RenderSettings, Renderer, Scene};
use rand::{Rng, SeedableRng};

fn tmpdir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("dasr-hostile-values-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

const BASE: &str = r#"
[camera]
position = [0, 1, 4]
target = [0, 1, 0]

[materials.white]
type = "diffuse"
albedo = [0.8, 0.8, 0.8]

[materials.glass]
type = "dielectric"
ior = 1.5
tint = [1, 1, 1]

[materials.lamp]
type = "diffuse"
albedo = [0, 0, 0]
emission = [5, 5, 5]

[materials.checks]
type = "diffuse"
albedo_checker = { a = [0.1, 0.1, 0.1], b = [0.9, 0.9, 0.9], scale = 8 }

[materials.noise]
type = "diffuse"
albedo_noise = { a = [0.1, 0.2, 0.3], b = [0.7, 0.6, 0.5], scale = 4, octaves = 4, seed = 0 }

[materials.marble]
type = "diffuse"
albedo_marble = { a = [0.9, 0.9, 0.9], b = [0.2, 0.2, 0.2], scale = 4, turbulence = 2, seed = 1 }

[[objects]]
shape = { type = "sphere", radius = 0.5 }
material = "white"
translate = [0, 1, 0]

[[objects]]
shape = { type = "box", size = [0.4, 0.4, 0.4] }
material = "checks"
translate = [1, 0.5, 0]

[[objects]]
shape = { type = "sphere", radius = 0.3 }
material = "noise"
translate = [-1, 0.5, 0]

[[objects]]
shape = { type = "sphere", radius = 0.3 }
material = "marble"
translate = [0, 0.3, 1]

[[objects]]
shape = { type = "sphere", radius = 0.2 }
material = "glass"
translate = [0.5, 1.5, 1]

[[objects]]
shape = { type = "quad", size = [1, 1] }
material = "lamp"
translate = [0, 3, 0]
rotate = [90, 0, 0]
"#;

fn parse(text: &str) -> dasr_render::error::Result<Scene> {
    parse_scene_str(text, Path::new("."), Path::new("hostile.toml")).map(|d| d.scene)
}

/// Renders 4x4 at 1 spp; every pixel must be finite.
fn renders_finite(scene: &Scene) -> bool {
    let prepared = PreparedScene::new(scene).unwrap();
    let b = Renderer::new(&prepared, RenderSettings::new(4, 4).max_depth(3).seed(1)).render_uniform(1).unwrap();
    b.mean_color().iter().all(|c| c.is_finite())
}

#[test]
fn the_base_scene_loads_and_renders() {
    assert!(renders_finite(&parse(BASE).unwrap()));
}

#[test]
fn broken_texture_and_size_values_are_errors_naming_the_field() {
    for (from, to, expect) in [
        ("a = [0.9, 0.9, 0.9], b = [0.2, 0.2, 0.2]", "a = [inf, 0.9, 0.9], b = [0.2, 0.2, 0.2]", "marble colour a"),
        ("turbulence = 2, seed = 1", "turbulence = nan, seed = 1", "marble turbulence"),
        ("scale = 4, turbulence", "scale = nan, turbulence", "marble scale"),
        ("a = [0.1, 0.2, 0.3]", "a = [nan, 0.2, 0.3]", "noise colour a"),
        ("octaves = 4", "octaves = 4000000000", "noise octaves"),
        ("octaves = 4", "octaves = 0", "noise octaves"),
        ("a = [0.1, 0.1, 0.1]", "a = [-1, 0.1, 0.1]", "checker colour a"),
        ("scale = 8", "scale = 0", "checker scale"),
        ("tint = [1, 1, 1]", "tint = [1e38, 1, 1]", "tint"),
        ("albedo = [0.8, 0.8, 0.8]", "albedo = [1e38, 0.8, 0.8]", "albedo"),
        ("albedo = [0.8, 0.8, 0.8]", "albedo = [-5, 1e38, 0.5]", "albedo"),
        ("emission = [5, 5, 5]", "emission = [nan, 1, 1]", "emission"),
        ("emission = [5, 5, 5]", "emission = [1e38, 1, 1]", "emission"),
        ("ior = 1.5", "ior = 1e38", "ior"),
        ("size = [1, 1]", "size = [1e38, 1]", "size"),
        ("size = [0.4, 0.4, 0.4]", "size = [1e38, 0.4, 0.4]", "size"),
        ("radius = 0.5", "radius = 1e38", "radius"),
        ("translate = [0, 1, 0]", "translate = [1e38, 1, 0]", "translation"),
    ] {
        assert!(BASE.contains(from), "{from}");
        let e = match parse(&BASE.replacen(from, to, 1)) {
            Ok(_) => panic!("`{to}` was accepted"),
            Err(e) => e.to_string(),
        };
        assert!(e.contains("hostile.toml") && e.contains(expect), "`{to}`: {e}");
    }
}

/// An OBJ quad lit by a TOML lamp, with material `m` from an MTL holding `statements`.
fn obj_scene(dir: &Path, statements: &str) -> dasr_render::error::Result<Scene> {
    std::fs::write(dir.join("m.mtl"), format!("newmtl m\n{statements}\n")).unwrap();
    std::fs::write(
        dir.join("q.obj"),
        "mtllib m.mtl\nv -1 0 -1\nv 1 0 -1\nv 1 0 1\nv -1 0 1\nusemtl m\nf 1 2 3\nf 1 3 4\n",
    )
    .unwrap();
    let text = format!(
        "{}\n[[objects]]\nobj = \"q.obj\"\n",
        BASE.split("[[objects]]").next().unwrap().to_string()
            + "[[objects]]\nshape = { type = \"quad\", size = [1, 1] }\nmaterial = \"lamp\"\ntranslate = [0, 3, 0]\nrotate = [90, 0, 0]\n"
    );
    parse_scene_str(&text, dir, &dir.join("s.toml")).map(|d| d.scene)
}

#[test]
fn mtl_values_toml_refuses_are_errors_naming_the_mtl() {
    let d = tmpdir("mtl");
    for (statements, expect) in [
        ("Kd -5 1e38 0.5", "Kd"),
        ("Ke nan 1 1", "Ke"),
        ("Kd 0.5 0.5 0.5\nKe 1e38 1 1", "Ke"),
        ("Ks 2 0.5 0.5", "Ks"),
        ("Ns -1", "Ns"),
        ("Ns nan", "Ns"),
        ("d 2", "d "),
        ("Tr nan", "Tr"),
        ("d 0.5\nTf 1 2 1", "Tf"),
        ("d 0.5\nTf 1 x 1", "Tf"),
        ("illum 7\nNi nan", "Ni"),
        ("illum 7\nNi 1e38", "Ni"),
    ] {
        let e = match obj_scene(&d, statements) {
            Ok(_) => panic!("`{statements}` was accepted"),
            Err(e) => e.to_string(),
        };
        assert!(e.contains("m.mtl") && e.contains(expect), "`{statements}`: {e}");
    }
    // ordinary values still load
    assert!(renders_finite(&obj_scene(&d, "Kd 0.5 0.4 0.3\nKs 0.1 0.1 0.1\nNs 50\nNi 1.45").unwrap()));
    let _ = std::fs::remove_dir_all(&d);
}

/// Hostile numbers a user could type.
const HOSTILE: [&str; 14] =
    ["nan", "inf", "-inf", "-1", "-5", "0", "-0", "1e38", "-1e38", "4000000000", "1e-38", "2", "0.5", "1e7"];

fn hostile(rng: &mut impl Rng) -> &'static str {
    HOSTILE[rng.gen_range(0..HOSTILE.len())]
}

#[test]
fn toml_albedo_and_emission_get_the_verdict_of_mtl_kd_and_ke() {
    let d = tmpdir("agree");
    let mut rng = rand_pcg::Pcg64::seed_from_u64(30);
    for _ in 0..60 {
        let v = [hostile(&mut rng), hostile(&mut rng), hostile(&mut rng)];
        let albedo = parse(&BASE.replacen("albedo = [0.8, 0.8, 0.8]", &format!("albedo = [{}]", v.join(", ")), 1));
        let kd = obj_scene(&d, &format!("Kd {}", v.join(" ")));
        assert_eq!(albedo.is_ok(), kd.is_ok(), "albedo/Kd {v:?}: {:?} / {:?}", albedo.err(), kd.err());
        let emission = parse(&BASE.replacen("emission = [5, 5, 5]", &format!("emission = [{}]", v.join(", ")), 1));
        let ke = obj_scene(&d, &format!("Kd 0 0 0\nKe {}", v.join(" ")));
        assert_eq!(emission.is_ok(), ke.is_ok(), "emission/Ke {v:?}: {:?} / {:?}", emission.err(), ke.err());
    }
    let _ = std::fs::remove_dir_all(&d);
}

/// Every number token of `text` (start, end).
fn numbers(text: &str) -> Vec<(usize, usize)> {
    let b = text.as_bytes();
    let mut out = Vec::new();
    let mut i = 0;
    while i < b.len() {
        let starts = (b[i].is_ascii_digit() || b[i] == b'-') && (i == 0 || !b[i - 1].is_ascii_alphanumeric());
        if starts {
            let j =
                (i + 1..b.len()).find(|&j| !(b[j].is_ascii_digit() || b[j] == b'.' || b[j] == b'e')).unwrap_or(b.len());
            if text[i..j].parse::<f64>().is_ok() {
                out.push((i, j));
            }
            i = j;
        } else {
            i += 1;
        }
    }
    out
}

/// `text` with one to three of its numbers replaced by hostile values.
fn mutate(text: &str, rng: &mut impl Rng) -> String {
    let spots = numbers(text);
    let mut picks: Vec<usize> = (0..rng.gen_range(1..=3)).map(|_| rng.gen_range(0..spots.len())).collect();
    picks.sort_unstable();
    picks.dedup();
    let mut out = text.to_string();
    for &k in picks.iter().rev() {
        let (a, b) = spots[k];
        out.replace_range(a..b, hostile(rng));
    }
    out
}

#[test]
fn a_thousand_toml_mutations_give_an_error_or_a_finite_render() {
    let mut rng = rand_pcg::Pcg64::seed_from_u64(3030);
    let (mut errors, mut rendered) = (0, 0);
    for _ in 0..1000 {
        let text = mutate(BASE, &mut rng);
        match parse(&text) {
            Err(e) => {
                assert!(e.to_string().contains("hostile.toml"), "{e}");
                errors += 1;
            }
            Ok(scene) => {
                scene.validate().unwrap();
                assert!(renders_finite(&scene), "non-finite render of\n{text}");
                rendered += 1;
            }
        }
    }
    assert!(errors > 100 && rendered > 100, "{errors} errors, {rendered} rendered");
}

#[test]
fn a_thousand_mtl_mutations_give_an_error_or_a_finite_render() {
    let d = tmpdir("mtl-mutations");
    let base = "Kd 0.5 0.4 0.3\nKs 0.2 0.2 0.2\nKe 0 0 0\nNs 50\nNi 1.45\nd 1\nTr 0\nTf 1 1 1\nillum 2";
    let mut rng = rand_pcg::Pcg64::seed_from_u64(303);
    let (mut errors, mut rendered) = (0, 0);
    for _ in 0..1000 {
        let statements = mutate(base, &mut rng);
        match obj_scene(&d, &statements) {
            Err(e) => {
                assert!(e.to_string().contains("m.mtl"), "{statements}: {e}");
                errors += 1;
            }
            Ok(scene) => {
                scene.validate().unwrap();
                assert!(renders_finite(&scene), "non-finite render of\n{statements}");
                rendered += 1;
            }
        }
    }
    assert!(errors > 100 && rendered > 50, "{errors} errors, {rendered} rendered");
    let _ = std::fs::remove_dir_all(&d);
}
