//! The shipped networks belong to this build: the dataset key their manifests record is the
//! key this build gives the datasets they name (a change to what the renderer stores, or to
//! a dataset profile, would make every evaluation refuse them), and they load.

use std::path::Path;

use dasr_simulator::dataset::{Dataset, DatasetProfile};

#[test]
fn the_shipped_networks_dataset_keys_are_this_builds() {
    let models = Path::new(env!("CARGO_MANIFEST_DIR")).join("../models/default");
    let loaded = dasr::Models::load(&models).unwrap();
    let manifest = dasr::ModelManifest::read_beside(&models.join("sampling-map.safetensors")).unwrap().unwrap();
    let profile = manifest.training_profile["dataset"].as_str().expect("the profile names its dataset").to_string();
    let root = std::env::temp_dir().join(format!("dasr-shipped-key-{}", std::process::id()));
    // the profile files the command line reads: the shipped networks' datasets are these
    let file = |name: &str| {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../profiles/datasets").join(format!("{name}.toml"));
        DatasetProfile::from_toml_file(&path).unwrap()
    };
    let dataset = Dataset::new(&root, file(&profile)).unwrap();
    assert_eq!(loaded.dataset_key(), Some(dataset.key().as_str()), "dataset profile `{profile}`");
    let extra: Vec<String> = manifest.training_profile["extra_datasets"]
        .as_array()
        .map(|a| a.iter().map(|v| v.as_str().unwrap().to_string()).collect())
        .unwrap_or_default();
    let keys: Vec<String> = extra.iter().map(|name| Dataset::new(&root, file(name)).unwrap().key()).collect();
    assert_eq!(manifest.extra_dataset_keys, keys, "extra datasets {extra:?}");
    let _ = std::fs::remove_dir_all(&root);
}
