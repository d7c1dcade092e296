//! The dataset: disjoint splits, resumable and shardable builds, damage
//! detection, and keys that never mix configurations.

use std::collections::HashSet;

use std::path::{Path, PathBuf};

use dasr_simulator::dataset::{Dataset, DatasetProfile, Shard, Split, ViewSource};

/// The committed profile file `profiles/datasets/NAME.toml`.
fn file_path(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../profiles/datasets").join(format!("{name}.toml"))
}

/// That profile, read as the command line reads it (its scene files' directory left out, so
/// that it compares with a profile read back from JSON).
fn file(name: &str) -> DatasetProfile {
    let p = DatasetProfile::from_toml_file(&file_path(name)).unwrap();
    DatasetProfile { base_dir: PathBuf::new(), ..p }
}

fn seeds(profile: &DatasetProfile, split: Split) -> HashSet<u64> {
    profile
        .plan()
        .into_iter()
        .filter(|v| v.split == split)
        .filter_map(|v| match v.source {
            ViewSource::Procedural { seed } | ViewSource::Generated { seed, .. } => Some(seed),
            ViewSource::Showcase { .. } | ViewSource::SceneFile { .. } => None,
        })
        .collect()
}

#[test]
fn training_validation_and_test_views_never_share_a_procedural_seed() {
    let profiles = [
        file("default"),
        file("paper"),
        DatasetProfile::tiny(),
        file("lamp-lit"),
        file("lamp-lit-validation"),
        file("rooms-validation"),
    ];
    for profile in profiles {
        let (train, val, test) =
            (seeds(&profile, Split::Train), seeds(&profile, Split::Validation), seeds(&profile, Split::Test));
        assert_eq!(train.len(), profile.train_views as usize, "{}", profile.name);
        assert_eq!(val.len(), profile.validation_views as usize);
        assert_eq!(test.len(), profile.test_views as usize);
        assert!(train.is_disjoint(&test) && train.is_disjoint(&val) && val.is_disjoint(&test), "{}", profile.name);
        let names: HashSet<(Split, String)> = profile.plan().into_iter().map(|v| (v.split, v.name)).collect();
        assert_eq!(names.len(), profile.plan().len(), "view names are unique");
    }
}

#[test]
fn a_second_family_s_views_come_from_its_generator_and_leave_the_rooms_keys_alone() {
    let lamp = file("lamp-lit");
    let plan = lamp.plan();
    assert_eq!(plan.len(), 96);
    for v in &plan {
        assert_eq!(v.split, Split::Train);
        assert!(v.name.starts_with("lamp-"), "{}", v.name);
        let ViewSource::Generated { family, seed } = v.source else { panic!("{v:?}") };
        assert_eq!(family, dasr_render::procedural::SceneFamily::LampLit);
        let want = dasr_render::procedural::generate_family_scene(family, seed, &Default::default()).0;
        assert_eq!(format!("{:?}", v.source.scene().unwrap()), format!("{want:?}"));
    }
    // The key hashes the profile's Debug form: a rooms profile prints as before families
    // existed (every dataset built then keeps its key), another family names itself.
    let text = format!("{:?}", file("default"));
    assert_eq!(
        text,
        "DatasetProfile { name: \"default\", width: 128, height: 128, max_depth: 5, layout: StoreLayout { levels: 6, \
         alternatives: 2, reference_spp: 1024 }, train_views: 128, validation_views: 8, test_views: 32, showcase: true }"
    );
    assert!(format!("{lamp:?}").ends_with("showcase: false, family: LampLit }"), "{lamp:?}");
    // Its validation views are a dataset of their own, on seeds its training views never use.
    let val = file("lamp-lit-validation").plan();
    assert_eq!(val.len(), 8);
    assert!(val.iter().all(|v| v.split == Split::Validation && v.name.starts_with("lamp-")));
    assert!(val.iter().all(|v| !plan.iter().any(|t| t.source == v.source)));
    // and profile files written before families existed read as the rooms
    let mut v = serde_json::to_value(file("default")).unwrap();
    v.as_object_mut().unwrap().remove("family");
    assert_eq!(serde_json::from_value::<DatasetProfile>(v).unwrap(), file("default"));
}

#[test]
fn further_validation_views_follow_the_default_profile_s_and_repeat_none_of_its_views() {
    let default = file("default");
    let more = file("rooms-validation");
    let all: HashSet<u64> =
        [Split::Train, Split::Validation, Split::Test].iter().flat_map(|s| seeds(&default, *s)).collect();
    let extra = seeds(&more, Split::Validation);
    assert_eq!(extra.len(), 32);
    assert!(extra.is_disjoint(&all), "rooms-validation repeats a default view");
    // the 8 skipped are exactly the default's validation seeds: the two count down together
    let both = DatasetProfile { validation_views: 40, validation_skip: 0, ..more.clone() };
    let mut union = seeds(&default, Split::Validation);
    union.extend(&extra);
    assert_eq!(seeds(&both, Split::Validation), union);
    // the skip is printed (and so keyed) only where it is set, and read as 0 from older files
    assert!(!format!("{default:?}").contains("validation_skip"));
    assert!(format!("{more:?}").contains("validation_skip: 8"));
    let v = serde_json::to_value(&default).unwrap();
    assert!(v.get("validation_skip").is_none());
    assert_eq!(serde_json::from_value::<DatasetProfile>(v).unwrap(), default);
}

#[test]
fn the_renderer_fingerprint_is_deterministic() {
    let a = dasr_simulator::dataset::renderer_fingerprint().unwrap();
    let b = dasr_simulator::dataset::renderer_fingerprint().unwrap();
    assert_eq!(a, b);
}

#[test]
fn shard_specs_parse_and_reject_bad_ones() {
    assert_eq!(Shard::parse("1/3"), Some(Shard { index: 1, count: 3 }));
    assert_eq!(Shard::parse("3/3"), None);
    assert_eq!(Shard::parse("0/0"), None);
    assert_eq!(Shard::parse("x"), None);
}

#[test]
fn a_build_resumes_skips_finished_views_and_replaces_damaged_ones() {
    let root = std::env::temp_dir().join(format!("dasr-dataset-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&root);
    let dataset = Dataset::new(&root, DatasetProfile::tiny()).unwrap();
    let n = dataset.profile.plan().len();

    // Two shards together render every view once.
    let a = dataset.build(Shard { index: 0, count: 2 }, &|_| {}).unwrap();
    let b = dataset.build(Shard { index: 1, count: 2 }, &|_| {}).unwrap();
    assert_eq!(a.rendered + b.rendered, n);
    assert_eq!(a.skipped + b.skipped, 0);

    // A rerun renders nothing.
    let again = dataset.build(Shard::ALL, &|_| {}).unwrap();
    assert_eq!((again.rendered, again.skipped), (0, n));

    // A damaged file and a view killed before its manifest are rendered again.
    let views = dataset.profile.plan();
    let damaged = dataset.view_dir(&views[0]).join("level02-alt1.plane");
    let mut bytes = std::fs::read(&damaged).unwrap();
    bytes[100] ^= 1;
    std::fs::write(&damaged, bytes).unwrap();
    std::fs::remove_file(dataset.view_dir(&views[1]).join("manifest.json")).unwrap();
    assert!(dataset.load_view(&views[0]).is_err());
    let repaired = dataset.build(Shard::ALL, &|_| {}).unwrap();
    assert_eq!((repaired.rendered, repaired.replaced, repaired.skipped), (2, 2, n - 2));

    let train = dataset.load_split(Split::Train).unwrap();
    assert_eq!(train.len(), dataset.profile.train_views as usize);
    assert!(train.iter().all(|r| r.manifest.width == 32 && r.levels.len() == 4));
    assert_eq!(dataset.load_split(Split::Test).unwrap().len(), 2);

    // A view another renderer version wrote is refused, naming both versions.
    let manifest = dataset.view_dir(&views[2]).join("manifest.json");
    let original = std::fs::read_to_string(&manifest).unwrap();
    let mut m: serde_json::Value = serde_json::from_str(&original).unwrap();
    m["renderer_version"] = "dasr-render 0.0.9/1".into();
    m["config_key"] = "0123456789abcdef-0".into();
    std::fs::write(&manifest, serde_json::to_string(&m).unwrap()).unwrap();
    let e = dataset.load_view(&views[2]).unwrap_err().to_string();
    assert!(e.contains("dasr-render 0.0.9/1") && e.contains(dasr_render::RENDERER_VERSION), "{e}");
    assert!(e.contains("manifest.json"), "{e}");
    std::fs::write(&manifest, original).unwrap();

    // A changed configuration lives in another directory: nothing is mixed.
    let mut other = DatasetProfile::tiny();
    other.max_depth += 1;
    let other = Dataset::new(&root, other).unwrap();
    assert_ne!(other.dir(), dataset.dir());
    assert!(other.load_split(Split::Train).is_err());
    let _ = std::fs::remove_dir_all(&root);
}

#[test]
fn the_test_split_alone_is_the_same_files_a_full_build_makes() {
    let root = std::env::temp_dir().join(format!("dasr-dataset-split-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&root);
    let dataset = Dataset::new(&root, DatasetProfile::tiny()).unwrap();
    let plan = dataset.profile.plan();
    let test: Vec<_> = plan.iter().filter(|v| v.split == Split::Test).cloned().collect();

    // Only the test views are rendered, and they load; the training split is still missing.
    let r = dataset.build_views(&test, &|_| {}).unwrap();
    assert_eq!((r.rendered, r.skipped), (test.len(), 0));
    assert_eq!(dataset.load_split(Split::Test).unwrap().len(), test.len());
    assert!(dataset.load_split(Split::Train).is_err());

    // A full build then skips them and renders the rest.
    let full = dataset.build(Shard::ALL, &|_| {}).unwrap();
    assert_eq!((full.rendered, full.skipped), (plan.len() - test.len(), test.len()));
    let _ = std::fs::remove_dir_all(&root);
}

/// A floor under an area light of radiance `emission`, seen from above.
fn lamp_scene(emission: f32) -> dasr_render::Scene {
    use dasr_render::shapes::quad;
    use dasr_render::{Albedo, Bsdf, Instance, Material, Scene};
    use glam::{Affine3A, Vec3};
    let mut s = Scene::default();
    let material = |s: &mut Scene, albedo: f32, emission: f32| {
        s.add_material(Material {
            name: format!("m{albedo}"),
            bsdf: Bsdf::Diffuse { albedo: Albedo::Constant(Vec3::splat(albedo)) },
            emission: Vec3::splat(emission),
        })
    };
    let floor = material(&mut s, 0.7, 0.0);
    let light = material(&mut s, 0.0, emission);
    for mesh in [
        quad(Vec3::ZERO, Vec3::X * 2.0, -Vec3::Z * 2.0, floor),
        quad(Vec3::new(0.0, 1.5, 0.0), Vec3::X * 0.5, Vec3::Z * 0.5, light),
    ] {
        let m = s.add_mesh(mesh);
        s.add_instance(Instance::new(m, Affine3A::IDENTITY));
    }
    s.camera.position = Vec3::new(0.0, 1.2, 2.5);
    s.camera.target = Vec3::new(0.0, 0.3, 0.0);
    s
}

#[test]
fn a_view_with_too_many_invalid_samples_is_an_error_naming_the_view() {
    use dasr_render::render::{PreparedScene, RenderSettings};
    use dasr_simulator::{render_view, StoreLayout, ViewSpec, MAX_INVALID_SAMPLE_FRACTION};
    let settings = RenderSettings::new(8, 6).max_depth(3);
    let layout = StoreLayout { levels: 2, alternatives: 1, reference_spp: 4 };
    let spec = ViewSpec { view: "train/overflow".into(), config_key: "test".into(), seed: 5 };
    // Radiance squared overflows f32 for an emitter of 1e38: those samples are invalid.
    // (no valid scene is this bright: the scene rules refuse it, so past them)
    assert!(PreparedScene::new(&lamp_scene(1e38)).is_err());
    let prepared = PreparedScene::new_beyond_radiance_cap(&lamp_scene(1e38)).unwrap();
    let e = render_view(&prepared, settings, layout, &spec, &|_, _| {}).unwrap_err();
    let msg = e.to_string();
    assert!(matches!(e, dasr_simulator::SimulatorError::InvalidSamples { .. }), "{e:?}");
    assert!(msg.contains("'train/overflow'") && msg.contains("NaN or infinite"), "{msg}");
    let dasr_simulator::SimulatorError::InvalidSamples { fraction, .. } = e else { unreachable!() };
    assert!(fraction > MAX_INVALID_SAMPLE_FRACTION && fraction <= 1.0);
    // The same view with an ordinary emitter renders with none.
    let prepared = PreparedScene::new(&lamp_scene(8.0)).unwrap();
    let renders = render_view(&prepared, settings, layout, &spec, &|_, _| {}).unwrap();
    assert_eq!(renders.manifest.invalid_samples, 0);
}

#[test]
fn a_profile_over_scene_files_plans_their_views_with_jittered_cameras_and_recorded_seeds() {
    let smoke = DatasetProfile::from_toml_file(&file_path("smoke")).unwrap();
    let plan = smoke.plan();
    let names: Vec<String> = plan.iter().map(|v| format!("{}/{}", v.split.name(), v.name)).collect();
    assert_eq!(
        names,
        [
            "train/scene-cornell_box-000",
            "train/scene-cornell_box-001",
            "train/scene-cornell_box-002",
            "train/scene-textured_room-000",
            "train/scene-textured_room-001",
            "validation/scene-emitter_edge-000",
            "test/scene-glass_table-000"
        ]
    );
    let file_scene = dasr_render::scene_file::load_scene_file(
        &Path::new(env!("CARGO_MANIFEST_DIR")).join("../../scenes/cornell_box.toml"),
    )
    .unwrap();
    let cams: Vec<_> = plan[..3].iter().map(|v| v.source.scene().unwrap().camera).collect();
    assert_eq!(format!("{:?}", cams[0]), format!("{:?}", file_scene.camera), "view 0 is the file's own camera");
    assert_ne!(format!("{:?}", cams[1]), format!("{:?}", cams[0]));
    assert_ne!(format!("{:?}", cams[1]), format!("{:?}", cams[2]));
    for c in &cams[1..] {
        let d = (file_scene.camera.target - file_scene.camera.position).length();
        assert!((c.position - file_scene.camera.position).length() <= 0.05 * d + 1e-5);
    }
    // the seeds are in the plan, and the same file read twice plans the same views
    let again = DatasetProfile::from_toml_file(&file_path("smoke")).unwrap().plan();
    assert_eq!(again, plan);
    let ViewSource::SceneFile { seed, view, jitter, .. } = &plan[1].source else { panic!("{:?}", plan[1]) };
    assert_eq!((*seed, *view, jitter.position, jitter.angle_degrees), (1, 1, 0.05, 3.0));
    assert!(plan.windows(2).all(|w| w[0].seed != w[1].seed));
    // the key hashes the entries as written, not where the checkout is
    let root = std::env::temp_dir().join(format!("dasr-scene-views-{}", std::process::id()));
    let moved = DatasetProfile { base_dir: PathBuf::from("/elsewhere"), ..smoke.clone() };
    let (a, b) = (Dataset::new(&root, smoke.clone()).unwrap(), Dataset::new(&root, moved).unwrap());
    assert_eq!(a.key(), b.key());
    let mut wider = smoke.clone();
    wider.scenes[0].jitter.angle_degrees = 4.0;
    assert_ne!(Dataset::new(&root, wider).unwrap().key(), a.key());
}

#[test]
fn a_bad_dataset_profile_file_is_an_error_naming_the_file_and_the_field() {
    let dir = std::env::temp_dir().join(format!("dasr-bad-dataset-profile-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let text = std::fs::read_to_string(file_path("smoke")).unwrap().replace(
        "../../scenes/",
        &format!("{}/", Path::new(env!("CARGO_MANIFEST_DIR")).join("../../scenes").display()),
    );
    let cases = [
        (text.replace("width = 32", "widht = 32"), "unknown field `widht`"),
        (text.replace("width = 32", "width = 4"), "width = 4, height = 32: each must be 8 to 8192"),
        (text.replace("levels = 4", "levels = 40"), "levels = 40 must be 1 to 12"),
        (text.replace("views = 3", "views = 0"), "views = 0 must be 1 to 4096"),
        (
            text.replace(
                "position = 0.05, angle_degrees = 3.0 }\n\n[[scenes]]\nfile = \"",
                "position = 0.9, angle_degrees = 3.0 }\n\n[[scenes]]\nfile = \"",
            ),
            "jitter.position = 0.9 must be in [0, 0.5]",
        ),
        (text.replace("split = \"test\"", "split = \"testing\""), "testing"),
        (text.replace("reference_spp = 64\n", ""), "missing field `reference_spp`"),
        (text.replace("name = \"smoke\"", "name = \"other\""), "must be the file's stem"),
    ];
    for (body, want) in cases {
        let path = dir.join("smoke.toml");
        std::fs::write(&path, body).unwrap();
        let e = DatasetProfile::from_toml_file(&path).unwrap_err().to_string();
        assert!(e.contains(want) && e.contains("smoke.toml"), "{want}: {e}");
    }
    // a scene file that is not there is named when the view's scene is built
    let path = dir.join("smoke.toml");
    std::fs::write(&path, text.replace("checks/emitter_edge.toml", "checks/absent.toml")).unwrap();
    let p = DatasetProfile::from_toml_file(&path).unwrap();
    let view = p.plan().into_iter().find(|v| v.split == Split::Validation).unwrap();
    let e = view.source.scene().unwrap_err().to_string();
    assert!(e.contains("absent.toml"), "{e}");
    let _ = std::fs::remove_dir_all(&dir);
}
