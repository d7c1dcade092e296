//! The test sets at larger films (`profiles/datasets/test-256.toml`, `test-512.toml`) hold the
//! default dataset's test views, the same scenes with the same cameras and render seeds: only
//! the film size differs, so a table at 256² or 512² measures the same views as Table 1.

use std::path::Path;

use dasr_simulator::dataset::{DatasetProfile, Split};

fn profile(name: &str) -> DatasetProfile {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../profiles/datasets").join(format!("{name}.toml"));
    DatasetProfile::from_toml_file(&path).unwrap()
}

#[test]
fn the_test_sets_are_the_default_datasets_test_views_on_a_larger_film() {
    let default = profile("default");
    assert!(!default.is_test_set(), "the default dataset has training views");
    let default_tests: Vec<_> = default.plan().into_iter().filter(|v| v.split == Split::Test).collect();
    for (name, size, procedural) in [("test-256", 256, 12), ("test-512", 512, 4)] {
        let set = profile(name);
        assert!(set.is_test_set(), "{name}");
        assert_eq!((set.width, set.height), (size, size), "{name}");
        assert_eq!(set.max_depth, default.max_depth, "{name}");
        let plan = set.plan();
        // the first `procedural` test views, then the showcase scenes, as in the default dataset
        let expected: Vec<_> = default_tests[..procedural]
            .iter()
            .chain(default_tests.iter().filter(|v| v.name.starts_with("showcase-")))
            .collect();
        assert_eq!(plan.len(), expected.len(), "{name}");
        for (v, w) in plan.iter().zip(expected) {
            // the same split, name, scene source and render seed: the scene and its camera are
            // built from the source alone, the film from the profile
            assert_eq!(v, w, "{name}");
        }
    }
}
