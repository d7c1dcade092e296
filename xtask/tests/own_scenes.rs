//! A researcher's own scenes, end to end: the `smoke` profiles (`profiles/datasets/smoke.toml`
//! over the scene files under `scenes/`, and `profiles/training/smoke.toml`, the recipe's
//! settings for a few iterations) build their views, train every phase from nothing in a
//! fresh run directory and evaluate, all by `cargo xtask reproduce-table1 --retrain`; a rerun
//! resumes and changes nothing, and so does `cargo xtask train --build-datasets` on the same
//! run.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn xtask(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_xtask")).args(args).output().expect("xtask runs")
}

fn text(o: &Output) -> String {
    format!("{}\n{}", String::from_utf8_lossy(&o.stdout), String::from_utf8_lossy(&o.stderr))
}

#[test]
fn a_profile_over_scene_files_builds_trains_from_nothing_and_evaluates() {
    let root: PathBuf = std::env::temp_dir().join(format!("dasr-xtask-{}-own-scenes", std::process::id()));
    let _ = std::fs::remove_dir_all(&root);
    let (data, out, run) = (root.join("data"), root.join("results"), root.join("run"));
    let profile = Path::new(env!("CARGO_MANIFEST_DIR")).join("../profiles/training/smoke.toml");
    let args = [
        "reproduce-table1",
        "--retrain",
        "--profile",
        profile.to_str().unwrap(),
        "--retrain-dir",
        run.to_str().unwrap(),
        "--data",
        data.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--eq-max-spp",
        "7",
    ];
    let first = xtask(&args);
    assert!(first.status.success(), "{}", text(&first));
    let stdout = String::from_utf8_lossy(&first.stdout);
    // every view of the profile's scene files rendered, every phase trained, the test view scored
    assert!(stdout.contains("rendered 7 views"), "{stdout}");
    for phase in ["stage1-denoiser", "stage2-sampling-map", "stage3-joint", "baseline-uniform", "baseline-sure"] {
        assert!(stdout.contains(phase), "{phase}:\n{stdout}");
    }
    assert!(stdout.contains("| Ours | 4.00 |"), "{stdout}");
    let manifest = std::fs::read_to_string(run.join("models/sampling-map.manifest.json")).unwrap();
    assert!(manifest.contains("\"profile\": \"smoke\"") && manifest.contains("\"map_scale\": 2"), "{manifest}");
    // the export says how they run: the emission filtered apart, as they were trained
    let inference = std::fs::read_to_string(run.join("models/inference.json")).unwrap();
    assert!(inference.contains("\"emission\": \"filtered-apart\"") && inference.contains("flip-pair"), "{inference}");
    let table = std::fs::read_to_string(out.join("table1.csv")).unwrap();

    // Run again: the views are on disk, the run is finished, the table is the same.
    let second = xtask(&args);
    assert!(second.status.success(), "{}", text(&second));
    let again = String::from_utf8_lossy(&second.stdout);
    assert!(again.contains("rendered 0 views, skipped 7"), "{again}");
    let untimed = |csv: &str| -> Vec<String> {
        csv.lines().map(|l| l.split(',').enumerate().filter(|(i, _)| *i != 7).map(|(_, c)| c).collect()).collect()
    };
    assert_eq!(untimed(&std::fs::read_to_string(out.join("table1.csv")).unwrap()), untimed(&table));

    // `train --build-datasets`, as on a fresh machine resuming a committed run: the training
    // and validation views of every dataset the profile reads are checked (here all on disk;
    // 5 + 1 of the 7, the test view left to the evaluation), then the finished run re-exports.
    // the test views removed, as the evaluation's: they are not built again, not needed
    let store = std::fs::read_dir(&data)
        .unwrap()
        .map(|e| e.unwrap().path())
        .find(|p| p.file_name().unwrap().to_string_lossy().starts_with("smoke-"))
        .expect("the smoke dataset's store");
    std::fs::remove_dir_all(store.join("test")).unwrap();
    let models = root.join("resumed-models");
    let resumed = xtask(&[
        "train",
        "--build-datasets",
        "--profile",
        profile.to_str().unwrap(),
        "--data",
        data.to_str().unwrap(),
        "--run-dir",
        run.to_str().unwrap(),
        "--models",
        models.to_str().unwrap(),
    ]);
    assert!(resumed.status.success(), "{}", text(&resumed));
    let said = String::from_utf8_lossy(&resumed.stdout);
    assert!(
        said.contains("--build-datasets: cargo xtask dataset --profile")
            && said.contains("rendered 0 views, skipped 6"),
        "{said}"
    );
    assert!(said.contains("(6 in shard 0/1, split train + validation)"), "{said}");
    assert!(!store.join("test").exists(), "the test views were built again");
    assert_eq!(
        std::fs::read(models.join("denoiser-ours.safetensors")).unwrap(),
        std::fs::read(run.join("models/denoiser-ours.safetensors")).unwrap()
    );

    // Training another profile into this run directory is refused, naming both and what differs.
    let dir = root.join("mine");
    std::fs::create_dir_all(&dir).unwrap();
    let text_of = std::fs::read_to_string(&profile).unwrap();
    let mine = dir.join("mine.toml");
    let datasets = Path::new(env!("CARGO_MANIFEST_DIR")).join("../profiles/datasets/smoke.toml");
    std::fs::write(
        &mine,
        text_of
            .replace("name = \"smoke\"", "name = \"mine\"")
            .replace("dataset = \"smoke\"", &format!("dataset = \"{}\"", datasets.display()))
            .replace("seed = 2018", "seed = 7"),
    )
    .unwrap();
    let other = xtask(&[
        "train",
        "--profile",
        mine.to_str().unwrap(),
        "--data",
        data.to_str().unwrap(),
        "--run-dir",
        run.to_str().unwrap(),
        "--models",
        dir.join("models").to_str().unwrap(),
    ]);
    let e = text(&other);
    assert!(!other.status.success(), "{e}");
    assert!(e.contains("`smoke`") && e.contains("`mine`") && e.contains("seed"), "{e}");
    let _ = std::fs::remove_dir_all(&root);
}
