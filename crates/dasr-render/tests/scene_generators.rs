//! The procedural generator and the showcase scenes: determinism, flags
//! that are honoured, every generated and showcase scene valid and lit, and
//! each one rendering at a tiny size without invalid samples.

use dasr_render::features::SceneFeatures;
use dasr_render::procedural::{
    generate_family_scene, generate_scene, Effect, GeneratorFlags, Lighting, SceneFamily, TEST_SEEDS, TRAIN_SEEDS,
};
use dasr_render::render::{PreparedScene, RenderSettings, Renderer};
use dasr_render::showcase::{showcase, showcase_names};
use dasr_render::Scene;

/// A scene's full content as text (Scene has no PartialEq; Debug prints
/// every field, floats exactly).
fn fingerprint(scene: &Scene) -> String {
    format!("{scene:?}")
}

/// Checks a scene is valid and lit, and renders it at 12 x 12 with 2 spp:
/// no invalid sample, every pixel finite, some light reaches the camera.
fn check_renders(name: &str, scene: &Scene) {
    let summary = scene.validate().unwrap_or_else(|e| panic!("{name}: {e}"));
    assert!(summary.has_light(), "{name}: no light");
    let prepared = PreparedScene::new(scene).unwrap_or_else(|e| panic!("{name}: {e}"));
    let buffers = Renderer::new(&prepared, RenderSettings::new(12, 12)).render_uniform(2).unwrap();
    assert_eq!(buffers.invalid_samples, 0, "{name}");
    let mean = buffers.image_mean();
    assert!(buffers.color_sum.iter().all(|c| c.is_finite()), "{name}");
    assert!(mean.max_element() > 0.0, "{name}: black image");
}

#[test]
fn seed_ranges_never_overlap() {
    // Two ranges are disjoint when the later start is at or past the earlier end.
    let (train, test) = (TRAIN_SEEDS, TEST_SEEDS);
    assert!(train.start.max(test.start) >= train.end.min(test.end), "{train:?} and {test:?} overlap");
    for edge in [train.start, train.end - 1, test.start, test.end - 1] {
        assert!(!(train.contains(&edge) && test.contains(&edge)), "seed {edge} is in both");
    }
    assert!(!TRAIN_SEEDS.is_empty() && !TEST_SEEDS.is_empty());
}

#[test]
fn same_seed_same_scene_different_seed_different_scene() {
    let flags = GeneratorFlags::default();
    let mut seen = std::collections::HashSet::new();
    for family in SceneFamily::ALL {
        for seed in (0..12).chain(TEST_SEEDS.start..TEST_SEEDS.start + 4) {
            let a = fingerprint(&generate_family_scene(family, seed, &flags).0);
            let again = fingerprint(&generate_family_scene(family, seed, &flags).0);
            assert_eq!(a, again, "{family:?} seed {seed} is not deterministic");
            assert!(seen.insert(a), "{family:?} seed {seed} repeats an earlier scene (of either family)");
        }
    }
    // The rooms are generate_scene's.
    assert_eq!(
        fingerprint(&generate_scene(5, &flags)),
        fingerprint(&generate_family_scene(SceneFamily::Rooms, 5, &flags).0)
    );
}

#[test]
fn flags_force_effects_on_and_off() {
    type Set = fn(&mut GeneratorFlags, Effect);
    type Get = fn(&SceneFeatures) -> bool;
    let effects: [(&str, Set, Get); 5] = [
        ("glossy", |f, e| f.glossy = e, |s| s.glossy),
        ("glass", |f, e| f.glass = e, |s| s.glass),
        ("depth of field", |f, e| f.depth_of_field = e, |s| s.depth_of_field),
        ("motion blur", |f, e| f.motion_blur = e, |s| s.motion),
        ("textures", |f, e| f.textures = e, |s| s.textures),
    ];
    for (family, seed) in SceneFamily::ALL.into_iter().flat_map(|f| (0..6).map(move |s| (f, s))) {
        for (name, set, get) in effects {
            for (effect, want) in [(Effect::On, true), (Effect::Off, false)] {
                let mut flags = GeneratorFlags::default();
                set(&mut flags, effect);
                let (scene, fx) = generate_family_scene(family, seed, &flags);
                let features = SceneFeatures::detect(&scene);
                assert_eq!(get(&features), want, "{family:?} seed {seed}: {name} {effect:?}");
                if name == "motion blur" {
                    assert_eq!(scene.camera.shutter_close > scene.camera.shutter_open, want);
                    assert_eq!(fx.motion_blur, want);
                }
            }
        }
        // Thin structures.
        let thin_names = ["rod", "rods", "wire cube", "plant"];
        for (effect, want) in [(Effect::On, true), (Effect::Off, false)] {
            let flags = GeneratorFlags { thin_structures: effect, ..GeneratorFlags::default() };
            let scene = generate_family_scene(family, seed, &flags).0;
            let has = scene.meshes.iter().any(|m| thin_names.contains(&m.name.as_str()));
            assert_eq!(has, want, "{family:?} seed {seed}: thin structures {effect:?}");
        }
        // Lighting.
        let lit = |lighting| generate_family_scene(family, seed, &GeneratorFlags { lighting, ..Default::default() });
        let (opening, fx) = lit(Lighting::Windows);
        let (closed, no_fx) = lit(Lighting::CeilingLights);
        assert!(fx.windows && !no_fx.windows, "{family:?} seed {seed}");
        assert!(closed.environment.is_none(), "{family:?} seed {seed}: a closed room has no sky");
        assert!(closed.validate().unwrap().emissive_triangles > 0);
        if family == SceneFamily::LampLit {
            // An opening has a light beyond it; a closed room its lamps.
            let names = |s: &dasr_render::Scene| s.meshes.iter().map(|m| m.name.clone()).collect::<Vec<_>>();
            assert!(names(&opening).contains(&"light beyond".to_string()), "seed {seed}");
            assert!(!names(&closed).contains(&"light beyond".to_string()), "seed {seed}");
            continue;
        }
        let windows =
            generate_scene(seed, &GeneratorFlags { lighting: Lighting::Windows, ..GeneratorFlags::default() });
        assert!(windows.environment.is_some(), "seed {seed}: windows need a sky");
        let ceiling =
            generate_scene(seed, &GeneratorFlags { lighting: Lighting::CeilingLights, ..GeneratorFlags::default() });
        assert!(ceiling.environment.is_none(), "seed {seed}: a closed room has no sky");
        assert!(ceiling.validate().unwrap().emissive_triangles > 0);
    }
}

#[test]
fn generated_scenes_are_valid_and_lit() {
    let flags = GeneratorFlags::default();
    for family in SceneFamily::ALL {
        for seed in (TRAIN_SEEDS.start..TRAIN_SEEDS.start + 40).chain(TEST_SEEDS.start..TEST_SEEDS.start + 10) {
            let scene = generate_family_scene(family, seed, &flags).0;
            let s = scene.validate().unwrap_or_else(|e| panic!("{family:?} seed {seed}: {e}"));
            assert!(s.has_light(), "{family:?} seed {seed}");
            assert!(s.triangles > 12 && s.triangles < 100_000, "{family:?} seed {seed}: {} triangles", s.triangles);
            // The camera is inside the room.
            let room = scene.meshes.iter().find(|m| m.name == "room").expect("a room").bounds().unwrap();
            let p = scene.camera.position;
            assert!(p.cmpgt(room.0).all() && p.cmplt(room.1).all(), "{family:?} seed {seed}: camera at {p}");
        }
    }
    // Everything on at once, and everything off, still valid.
    let all = GeneratorFlags::all_on(Lighting::Windows, 12);
    let none = GeneratorFlags {
        glossy: Effect::Off,
        glass: Effect::Off,
        depth_of_field: Effect::Off,
        motion_blur: Effect::Off,
        textures: Effect::Off,
        thin_structures: Effect::Off,
        lighting: Lighting::CeilingLights,
        max_objects: 2,
    };
    for (family, seed) in SceneFamily::ALL.into_iter().flat_map(|f| (0..10).map(move |s| (f, s))) {
        for flags in [all, none] {
            let scene = generate_family_scene(family, seed, &flags).0;
            assert!(scene.validate().unwrap().has_light(), "{family:?} seed {seed}");
        }
    }
}

#[test]
fn generated_scenes_render_without_invalid_samples() {
    for family in SceneFamily::ALL {
        for seed in [0, 1, 2, 3, 4, 5, TEST_SEEDS.start, TEST_SEEDS.start + 1] {
            let scene = generate_family_scene(family, seed, &GeneratorFlags::default()).0;
            check_renders(&format!("{family:?} seed {seed}"), &scene);
        }
    }
}

#[test]
fn showcase_scenes_render_without_invalid_samples() {
    for name in showcase_names() {
        check_renders(name, &showcase(name).unwrap());
    }
}
