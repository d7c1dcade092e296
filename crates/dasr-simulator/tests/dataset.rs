//! The dataset: disjoint splits, resumable and shardable builds, damage
//! detection, and keys that never mix configurations.

use std::collections::HashSet;

use dasr_simulator::dataset::{Dataset, DatasetProfile, Shard, Split, ViewSource};

fn seeds(profile: &DatasetProfile, split: Split) -> HashSet<u64> {
    profile
        .plan()
        .into_iter()
        .filter(|v| v.split == split)
        .filter_map(|v| match v.source {
            ViewSource::Procedural { seed } | ViewSource::Generated { seed, .. } => Some(seed),
            ViewSource::Showcase { .. } => None,
        })
        .collect()
}

#[test]
fn training_validation_and_test_views_never_share_a_procedural_seed() {
    let profiles = [
        DatasetProfile::default_profile(),
        DatasetProfile::paper(),
        DatasetProfile::tiny(),
        DatasetProfile::lamp_lit(),
        DatasetProfile::lamp_lit_validation(),
        DatasetProfile::rooms_validation(),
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
    let lamp = DatasetProfile::lamp_lit();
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
    let text = format!("{:?}", DatasetProfile::default_profile());
    assert_eq!(
        text,
        "DatasetProfile { name: \"default\", width: 128, height: 128, max_depth: 5, layout: StoreLayout { levels: 6, \
         alternatives: 2, reference_spp: 1024 }, train_views: 128, validation_views: 8, test_views: 32, showcase: true }"
    );
    assert!(format!("{lamp:?}").ends_with("showcase: false, family: LampLit }"), "{lamp:?}");
    // Its validation views are a dataset of their own, on seeds its training views never use.
    let val = DatasetProfile::lamp_lit_validation().plan();
    assert_eq!(val.len(), 8);
    assert!(val.iter().all(|v| v.split == Split::Validation && v.name.starts_with("lamp-")));
    assert!(val.iter().all(|v| !plan.iter().any(|t| t.source == v.source)));
    // and profile files written before families existed read as the rooms
    let mut v = serde_json::to_value(DatasetProfile::default_profile()).unwrap();
    v.as_object_mut().unwrap().remove("family");
    assert_eq!(serde_json::from_value::<DatasetProfile>(v).unwrap(), DatasetProfile::default_profile());
}

#[test]
fn further_validation_views_follow_the_default_profile_s_and_repeat_none_of_its_views() {
    let default = DatasetProfile::default_profile();
    let more = DatasetProfile::rooms_validation();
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
