//! The committed profile files: every one reads, validates and names datasets that exist;
//! every training profile trains each method's denoiser equally; `profiles/README.md`
//! documents every field of both schemas.

use std::path::Path;

use dasr_simulator::dataset::DatasetProfile;
use dasr_train::{ProfileLibrary, TrainProfile};

fn library() -> ProfileLibrary {
    ProfileLibrary::new(Path::new(env!("CARGO_MANIFEST_DIR")).join("../../profiles"))
}

#[test]
fn every_committed_profile_reads_validates_and_names_datasets_that_exist() {
    let lib = library();
    let names = lib.training_names();
    for want in ["default", "paper", "smoke", "tiny"] {
        assert!(names.iter().any(|n| n == want), "{want} in {names:?}");
    }
    for name in &names {
        let t = lib.training(name).unwrap_or_else(|e| panic!("{name}: {e}"));
        assert_eq!(&t.profile.name, name);
        let (main, extra) = lib.datasets_of(&t).unwrap_or_else(|e| panic!("{name}: {e}"));
        assert_eq!(main.name, t.profile.dataset);
        assert_eq!(extra.len(), t.profile.extra_datasets.len());
        let (ours, baseline) = t.profile.denoiser_updates();
        assert_eq!(ours, baseline, "{name}: stage 3 gives its denoiser {ours} updates, each baseline {baseline}");
        assert!(t.profile.patch <= main.width.min(main.height), "{name}: patch larger than the views");
        if let Some((side, _)) = t.profile.stage2_patch {
            assert!(side <= main.width.min(main.height), "{name}: stage-2 patch larger than the views");
        }
    }
    for name in lib.dataset_names() {
        let d = lib.dataset(&name).unwrap_or_else(|e| panic!("{name}: {e}"));
        assert_eq!(d.name, name);
    }
    // the recipe starts from nothing: no file of another run
    let recipe = lib.training("default").unwrap().profile;
    assert_eq!((recipe.warm_start.as_deref(), recipe.stage2_denoiser.as_deref()), (None, None));
    // a name the library does not know lists the ones it does
    let e = lib.training("nope").unwrap_err().to_string();
    assert!(e.contains("nope.toml") && e.contains("default, paper, smoke, tiny"), "{e}");
    let e = lib.dataset("nope").unwrap_err().to_string();
    assert!(e.contains("lamp-lit") && e.contains("tiny"), "{e}");
}

#[test]
fn the_profiles_readme_documents_every_field_of_both_schemas() {
    let readme =
        std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("../../profiles/README.md")).unwrap();
    let train = serde_json::to_value(TrainProfile::tiny()).unwrap();
    let data = serde_json::to_value(library().dataset("smoke").unwrap()).unwrap();
    // every field; a table's by its dotted names (`layout.levels`, `jitter.position`)
    fn walk(v: &serde_json::Value, prefix: &str, out: &mut Vec<String>) {
        for (k, x) in v.as_object().unwrap() {
            match x {
                serde_json::Value::Object(_) if k != "map_objective" => walk(x, &format!("{k}."), out),
                serde_json::Value::Array(a) if a.first().is_some_and(|e| e.is_object()) => {
                    out.push(k.clone());
                    walk(&a[0], "", out)
                }
                _ => out.push(format!("{prefix}{k}")),
            }
        }
    }
    let mut fields = Vec::new();
    walk(&train, "", &mut fields);
    walk(&data, "", &mut fields);
    // fields serialised only when set
    fields.extend(
        ["validation_skip", "warm_start", "stage2_denoiser", "stage2_patch", "stage2_lr_floor"].map(String::from),
    );
    for f in fields {
        assert!(
            readme.contains(&format!("`{f}`")) || readme.contains(&format!("`{f},")),
            "profiles/README.md: no `{f}`"
        );
    }
    let _ = DatasetProfile::tiny();
}

#[test]
fn extra_datasets_may_have_another_film_size_but_not_another_layout_or_views_smaller_than_the_patches() {
    let lib = library();
    let with = |extra: &str, patch: u32| dasr_train::LoadedTraining {
        profile: TrainProfile {
            dataset: "default".into(),
            extra_datasets: vec![extra.into()],
            patch,
            stage2_patch: Some((128, 2)),
            ..TrainProfile::tiny()
        },
        file: None,
    };
    // 256x256 views of the same layout beside the 128x128 ones
    let (main, extra) = lib.datasets_of(&with("rooms-256", 64)).unwrap();
    assert_eq!((main.width, extra[0].width), (128, 256));
    // another layout: the levels a random map composes differ
    let e = lib.datasets_of(&with("paper", 64)).unwrap_err().to_string();
    assert!(e.contains("`paper`") && e.contains("layout"), "{e}");
    // an extra dataset whose views are smaller than the stage-2 patches
    let mut small = with("rooms-256", 64);
    small.profile.stage2_patch = Some((512, 2));
    let e = lib.datasets_of(&small).unwrap_err().to_string();
    assert!(e.contains("`rooms-256`") && e.contains("256x256") && e.contains("512-pixel"), "{e}");
}
