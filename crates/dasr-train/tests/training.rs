//! The trainer end to end on the tiny dataset: a killed and resumed run ends bit-identical
//! to an uninterrupted one, non-finite steps are skipped and never applied, and the
//! exported networks load with their manifests.

use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use dasr_nn::{CpuDenoiser, CpuSamplingMap, Denoiser, SamplingMapNetwork};
use dasr_simulator::dataset::{Dataset, DatasetProfile, Split};
use dasr_simulator::PowerOfTwoRenders;
use dasr_train::trainer::run_state;
use dasr_train::{export_models, train, RunOutcome, TrainOptions, TrainProfile, MODEL_FILES, PHASES};

struct Data {
    train: Vec<PowerOfTwoRenders>,
    val: Vec<PowerOfTwoRenders>,
    key: String,
}

/// Builds `profile`'s views in a temporary root and loads its training and validation views.
fn build(profile: DatasetProfile, root: &Path) -> Data {
    let dataset = Dataset::new(root, profile).unwrap();
    dataset.build(dasr_simulator::dataset::Shard::ALL, &|_| {}).unwrap();
    let d = Data {
        train: dataset.load_split(Split::Train).unwrap(),
        val: dataset.load_split(Split::Validation).unwrap(),
        key: dataset.key(),
    };
    let _ = std::fs::remove_dir_all(root);
    d
}

fn data() -> &'static Data {
    static DATA: OnceLock<Data> = OnceLock::new();
    DATA.get_or_init(|| {
        build(DatasetProfile::tiny(), &std::env::temp_dir().join(format!("dasr-train-data-{}", std::process::id())))
    })
}

fn profile() -> TrainProfile {
    TrainProfile {
        stage1_iterations: 5,
        stage2_iterations: 3,
        stage3_iterations: 4,
        baseline_iterations: 2,
        validation_every: 3,
        checkpoint_every: 2,
        ..TrainProfile::tiny()
    }
}

fn dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("dasr-train-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

fn run(p: &TrainProfile, train_views: &[PowerOfTwoRenders], run_dir: &Path, stop_after: Option<u64>) -> RunOutcome {
    let d = data();
    let opts = TrainOptions { run_dir: run_dir.into(), stop_after, progress: None, extra_dataset_keys: Vec::new() };
    train(p, train_views, &d.val, &d.key, &opts).unwrap()
}

/// Every tensor and the metadata of every weight file (metadata key order is not fixed
/// in the file, so compare parsed contents).
type Contents = (Vec<(String, Vec<u8>)>, std::collections::BTreeMap<String, String>);

fn contents(bytes: &[u8]) -> Contents {
    let st = safetensors::SafeTensors::deserialize(bytes).unwrap();
    let mut tensors: Vec<(String, Vec<u8>)> = st.tensors().into_iter().map(|(n, t)| (n, t.data().to_vec())).collect();
    tensors.sort();
    let (_, header) = safetensors::SafeTensors::read_metadata(bytes).unwrap();
    (tensors, header.metadata().clone().unwrap_or_default().into_iter().collect())
}

fn weights(run_dir: &Path) -> Vec<(String, Contents)> {
    let mut v: Vec<(String, Contents)> = std::fs::read_dir(run_dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "safetensors") && !p.ends_with("checkpoint.safetensors"))
        .map(|p| (p.file_name().unwrap().to_string_lossy().into_owned(), contents(&std::fs::read(&p).unwrap())))
        .collect();
    v.sort();
    v
}

fn losses(run_dir: &Path) -> Vec<String> {
    // every column but the wall-clock seconds
    std::fs::read_to_string(run_dir.join("losses.csv"))
        .unwrap()
        .lines()
        .map(|l| l.rsplit_once(',').unwrap().0.to_string())
        .collect()
}

#[test]
fn a_killed_run_resumes_bit_identically() {
    let p = profile();
    let d = data();
    let (a, b) = (dir("straight"), dir("killed"));
    let RunOutcome::Finished(results) = run(&p, &d.train, &a, None) else { panic!("not finished") };
    assert_eq!(results.iter().map(|r| r.phase.as_str()).collect::<Vec<_>>(), PHASES);
    // Every phase, stage 1 included, ends with its best-validated networks, the start
    // included; the recorded selection is the lowest validation loss the phase saw.
    for r in &results {
        let sel = r.selected;
        assert!(sel.is_some(), "{r:?}");
        if let Some(s) = sel {
            assert!(s.iteration <= r.iterations && s.validation_loss.is_finite());
        }
    }

    // Killed twice, mid-phase (3 steps: one after a checkpoint), then resumed to the end.
    assert!(matches!(run(&p, &d.train, &b, Some(3)), RunOutcome::Stopped { .. }));
    assert!(matches!(run(&p, &d.train, &b, Some(6)), RunOutcome::Stopped { .. }));
    assert!(matches!(run(&p, &d.train, &b, None), RunOutcome::Finished(_)));

    let (wa, wb) = (weights(&a), weights(&b));
    assert_eq!(wa.len(), 7, "{:?}", wa.iter().map(|w| &w.0).collect::<Vec<_>>());
    let differ: Vec<&String> = wa.iter().zip(&wb).filter(|(x, y)| x != y).map(|(x, _)| &x.0).collect();
    assert!(differ.is_empty(), "{differ:?} differ between the uninterrupted and the resumed run");
    assert_eq!(losses(&a), losses(&b));
    assert!(a.join("losses.png").exists());

    // A finished run does nothing more, but clears what a killed process was writing (a
    // run killed during its last write of losses.png would not write it again); another
    // profile in the same directory is refused.
    let dead = std::process::Command::new("true").spawn().unwrap();
    let pid = dead.id();
    drop(dead.wait_with_output());
    let stale = a.join(format!(".{pid}.tmp.losses.png"));
    std::fs::write(&stale, b"half a png").unwrap();
    // and curves older than the final checkpoint (killed between the two writes) drawn again
    let (csv, png) = (std::fs::read(a.join("losses.csv")).unwrap(), std::fs::read(a.join("losses.png")).unwrap());
    std::fs::write(a.join("losses.csv"), b"phase\n").unwrap();
    std::fs::write(a.join("losses.png"), b"an older png").unwrap();
    assert!(matches!(run(&p, &d.train, &a, None), RunOutcome::Finished(_)));
    assert!(!stale.exists(), "{} left behind", stale.display());
    assert_eq!(std::fs::read(a.join("losses.csv")).unwrap(), csv, "stale losses.csv kept");
    assert_eq!(std::fs::read(a.join("losses.png")).unwrap(), png, "stale losses.png kept");
    // New iteration counts on a finished run rerun nothing, but the run records them, so
    // that the export's manifests name the counts it was last run with.
    let before = weights(&a);
    let longer = TrainProfile { stage3_iterations: p.stage3_iterations + 2, ..p.clone() };
    assert!(matches!(run(&longer, &d.train, &a, None), RunOutcome::Finished(_)));
    assert_eq!(weights(&a), before);
    assert_eq!(run_state(&a).unwrap().unwrap().profile, longer);
    assert!(matches!(run(&p, &d.train, &a, None), RunOutcome::Finished(_)));
    assert_eq!(run_state(&a).unwrap().unwrap().profile, p);
    let other = TrainProfile { seed: 1, ..p.clone() };
    let opts = TrainOptions { run_dir: a.clone(), stop_after: None, progress: None, extra_dataset_keys: Vec::new() };
    let e = train(&other, &d.train, &d.val, &d.key, &opts).unwrap_err().to_string();
    assert!(e.contains("checkpoint.safetensors") && e.contains("another run") && e.contains("in seed"), "{e}");

    // The export: five networks that load, each with a manifest.
    let models = dir("models");
    let manifests = export_models(&a, &models, Some("abc".into())).unwrap();
    assert_eq!(manifests.len(), MODEL_FILES.len());
    // the run's curves travel with its networks
    assert_eq!(std::fs::read(models.join("losses.csv")).unwrap(), std::fs::read(a.join("losses.csv")).unwrap());
    assert!(models.join("losses.png").is_file());
    let dev = dfdx::prelude::Cpu::default();
    SamplingMapNetwork::<CpuSamplingMap>::load(&models.join("sampling-map.safetensors"), &dev).unwrap();
    for name in ["ours", "uniform", "variance", "sure"] {
        Denoiser::<CpuDenoiser>::load(&models.join(format!("denoiser-{name}.safetensors")), &dev).unwrap();
        let m: serde_json::Value =
            serde_json::from_slice(&std::fs::read(models.join(format!("denoiser-{name}.manifest.json"))).unwrap())
                .unwrap();
        assert_eq!(m["dataset_key"], d.key.as_str());
        assert_eq!(m["commit"], "abc");
        assert!(m["final_validation_loss"].as_f64().unwrap().is_finite());
        assert!(m["selected"]["validation_loss"].as_f64().unwrap().is_finite());
        // the manifest records the checksum the weight file carries
        let bytes = std::fs::read(models.join(format!("denoiser-{name}.safetensors"))).unwrap();
        let (_, meta) = contents(&bytes);
        assert!(m["checksum"].as_str().unwrap().starts_with("crc32-v2:"), "{m}");
        assert_eq!(m["checksum"].as_str(), meta.get(dasr_nn::weights::CHECKSUM_KEY).map(String::as_str));
        // and the file carries its role: the manifest and the file belong together
        dasr_nn::weights::verify_against_manifest(
            &models.join(format!("denoiser-{name}.safetensors")),
            m["checksum"].as_str().unwrap(),
            &format!("denoiser-{name}"),
        )
        .unwrap();
    }
    // Exporting the same profile again is fine; a directory holding another profile's
    // networks (the shipped models/default may come from another profile) is refused, naming
    // both profiles, and a manifest that is not one names its file.
    export_models(&a, &models, None).unwrap();
    let manifest = models.join("denoiser-uniform.manifest.json");
    let text = std::fs::read_to_string(&manifest).unwrap();
    let mut m: serde_json::Value = serde_json::from_str(&text).unwrap();
    m["profile"] = "spp".into();
    std::fs::write(&manifest, serde_json::to_string(&m).unwrap()).unwrap();
    let before = weights_in(&models);
    let e = export_models(&a, &models, None).unwrap_err().to_string();
    assert!(e.contains("`spp`") && e.contains(&format!("`{}`", p.name)) && e.contains("--models"), "{e}");
    assert_eq!(weights_in(&models), before, "a refused export wrote nothing");
    std::fs::write(&manifest, "{ not json").unwrap();
    let e = dasr_train::check_export_target(&models, &p.name).unwrap_err().to_string();
    assert!(e.contains("denoiser-uniform.manifest.json"), "{e}");
    for x in [a, b, models] {
        let _ = std::fs::remove_dir_all(x);
    }
}

#[test]
fn a_run_resumes_only_on_the_extra_datasets_it_began_with() {
    let d = data();
    let p = TrainProfile { extra_datasets: vec!["second-family".into()], ..profile() };
    let go = |dir: &Path, keys: &[&str], stop_after| {
        let opts = TrainOptions {
            run_dir: dir.into(),
            stop_after,
            progress: None,
            extra_dataset_keys: keys.iter().map(|k| k.to_string()).collect(),
        };
        train(&p, &d.train, &d.val, &d.key, &opts)
    };
    let a = dir("extra-keys");
    assert!(matches!(go(&a, &["k1"], Some(3)), Ok(RunOutcome::Stopped { .. })));
    assert_eq!(run_state(&a).unwrap().unwrap().extra_dataset_keys, ["k1"]);
    // other keys, none, or more of them: refused, naming both sides
    for other in [&["k2"][..], &[], &["k1", "k2"]] {
        let e = go(&a, other, Some(1)).unwrap_err().to_string();
        assert!(
            e.contains("checkpoint.safetensors") && e.contains("\"k1\"") && e.contains(&format!("{other:?}")),
            "{e}"
        );
    }
    // A run begun before the keys were recorded (its checkpoint has none although its
    // profile names an extra dataset) records those it resumes on, then holds to them.
    let b = dir("extra-keys-old");
    assert!(matches!(go(&b, &[], Some(3)), Ok(RunOutcome::Stopped { .. })));
    assert!(matches!(go(&b, &["k1"], Some(1)), Ok(RunOutcome::Stopped { .. })));
    assert_eq!(run_state(&b).unwrap().unwrap().extra_dataset_keys, ["k1"]);
    assert!(go(&b, &["k2"], Some(1)).is_err());
    for x in [a, b] {
        let _ = std::fs::remove_dir_all(x);
    }
}

/// Every weight file of a models directory, by name.
fn weights_in(models: &std::path::Path) -> Vec<(String, Vec<u8>)> {
    MODEL_FILES
        .iter()
        .map(|(name, _, _)| (name.to_string(), std::fs::read(models.join(format!("{name}.safetensors"))).unwrap()))
        .collect()
}

#[test]
fn non_finite_steps_are_skipped_and_never_applied() {
    let d = data();
    // Poison the ground truth of one training view: every step that draws it has a NaN loss.
    let mut views = d.train.clone();
    for v in &mut views[..1] {
        v.reference.data[5] = f32::NAN;
    }
    let p = TrainProfile { stage1_iterations: 12, ..profile() };
    let r = dir("nan");
    let RunOutcome::Finished(results) = run(&p, &views, &r, None) else { panic!("not finished") };
    let skipped: u64 = results.iter().map(|r| r.skipped_steps).sum();
    assert!(skipped > 0, "some steps drew the poisoned view");
    assert!(results.iter().all(|r| r.final_validation_loss.is_finite()));
    // every weight file loads, which checks that every value is finite
    let dev = dfdx::prelude::Cpu::default();
    Denoiser::<CpuDenoiser>::load(&r.join("stage1-denoiser.safetensors"), &dev).unwrap();
    SamplingMapNetwork::<CpuSamplingMap>::load(&r.join("stage3-sampling-map.safetensors"), &dev).unwrap();
    let _ = std::fs::remove_dir_all(r);
}

/// A run of `arch` warm-started from the stage-1 denoiser of the finished run in `run_dir`
/// (`results` its phases), with no stage-1 update: (that run's stage-1 selection, the new
/// run's, the new run's directory).
fn warm_started(
    results: &[dasr_train::checkpoint::PhaseResult],
    run_dir: &Path,
    p: &TrainProfile,
    arch: dasr_train::profile::ArchitectureChoice,
    tag: &str,
) -> (dasr_train::checkpoint::Selection, dasr_train::checkpoint::Selection, PathBuf) {
    let d = data();
    let stage1 = results.iter().find(|r| r.phase == "stage1-denoiser").unwrap().selected.unwrap();
    let warm = TrainProfile {
        architecture: arch,
        warm_start: Some(run_dir.join("stage1-denoiser.safetensors").display().to_string()),
        stage1_iterations: 0,
        ..p.clone()
    };
    let warm_dir = dir(&format!("arch-{tag}"));
    let RunOutcome::Finished(w) = run(&warm, &d.train, &warm_dir, None) else { panic!("{tag}: not finished") };
    let s = w.iter().find(|r| r.phase == "stage1-denoiser").unwrap().selected.unwrap();
    (stage1, s, warm_dir)
}

#[test]
fn every_kernel_denoiser_trains_through_every_phase() {
    use dasr_nn::{CpuCascadeKernelDenoiser, CpuKernelDenoiser, CpuKernelSppDenoiser};
    use dasr_train::profile::ArchitectureChoice;
    let d = data();
    let dev = dfdx::prelude::Cpu::default();
    for (arch, name) in [
        (ArchitectureChoice::CpuKernel, "kernel"),
        (ArchitectureChoice::CpuKernelCascade, "cascade"),
        (ArchitectureChoice::CpuKernelSpp, "spp"),
    ] {
        // the sample-count run selects on the test metric
        let selection_metric = match arch {
            ArchitectureChoice::CpuKernelSpp => dasr_train::SelectionMetric::ValidationRmse,
            _ => dasr_train::SelectionMetric::ValidationLoss,
        };
        let p = TrainProfile {
            architecture: arch,
            selection_metric,
            stage1_iterations: 2,
            stage2_iterations: 2,
            stage3_iterations: 2,
            baseline_iterations: 1,
            ..profile()
        };
        let run_dir = dir(&format!("arch-{name}"));
        let RunOutcome::Finished(results) = run(&p, &d.train, &run_dir, None) else { panic!("{name}: not finished") };
        for r in &results {
            assert!(r.final_train_loss.is_finite() && r.final_validation_loss.is_finite(), "{name}: {r:?}");
            assert_eq!(r.skipped_steps, 0, "{name}: {r:?}");
            let rmse = r.selected.and_then(|s| s.validation_rmse);
            assert!(rmse.is_some_and(|v| v.is_finite() && v >= 0.0), "{name}: {r:?}");
        }
        // every validation records both scores
        let csv = std::fs::read_to_string(run_dir.join("losses.csv")).unwrap();
        assert!(csv.starts_with("phase,iteration,network,train_loss,validation_loss,validation_rmse,"), "{csv}");
        if arch == ArchitectureChoice::CpuKernel {
            // A warm start of the sample-count denoiser from this run's stage 1: the new
            // channel starts at zero weight, so before any update it validates exactly as
            // the file it started from did.
            let (stage1, s, warm_dir) = warm_started(&results, &run_dir, &p, ArchitectureChoice::CpuKernelSpp, "warm");
            assert_eq!((s.iteration, s.validation_loss), (0, stage1.validation_loss));
            let _ = std::fs::remove_dir_all(warm_dir);
            // a file whose layers do not fit is an error naming it
            let bad = TrainProfile {
                architecture: ArchitectureChoice::Cpu,
                warm_start: Some(run_dir.join("stage1-denoiser.safetensors").display().to_string()),
                ..p.clone()
            };
            let bad_dir = dir("arch-bad");
            let opts = TrainOptions {
                run_dir: bad_dir.clone(),
                stop_after: None,
                progress: None,
                extra_dataset_keys: Vec::new(),
            };
            let e = train(&bad, &d.train, &d.val, &d.key, &opts).unwrap_err().to_string();
            assert!(e.contains("stage1-denoiser.safetensors"), "{e}");
            let _ = std::fs::remove_dir_all(bad_dir);
        }
        let f = run_dir.join("stage3-denoiser.safetensors");
        match arch {
            ArchitectureChoice::CpuKernel => drop(Denoiser::<CpuKernelDenoiser>::load(&f, &dev).unwrap()),
            ArchitectureChoice::CpuKernelCascade => drop(Denoiser::<CpuCascadeKernelDenoiser>::load(&f, &dev).unwrap()),
            _ => drop(Denoiser::<CpuKernelSppDenoiser>::load(&f, &dev).unwrap()),
        }
        if arch == ArchitectureChoice::CpuKernelSpp {
            // A widening warm start of the wider denoiser from this run's stage 1: before any
            // update it validates as the file it started from did (up to rounding).
            let (stage1, s, wide_dir) =
                warm_started(&results, &run_dir, &p, ArchitectureChoice::CpuWideKernelSpp, "wide");
            assert_eq!(s.iteration, 0);
            let rel = (s.validation_loss - stage1.validation_loss).abs() / stage1.validation_loss;
            assert!(rel < 1e-4, "widened start {} against {}", s.validation_loss, stage1.validation_loss);
            let f = wide_dir.join("stage3-denoiser.safetensors");
            drop(Denoiser::<dasr_nn::CpuWideKernelSppDenoiser>::load(&f, &dev).unwrap());
            let _ = std::fs::remove_dir_all(wide_dir);
            // The baselines' fine-tunes with per-pixel alternatives (the spp profile's), or
            // with some stage-1 random maps among their own: stages 1-3 are the same run;
            // the baselines' inputs, and so their training losses, are not (their selection
            // may keep the start in runs this short).
            let plain = losses(&run_dir);
            for (what, mixed) in [
                ("alternatives", TrainProfile { baseline_pixel_alternatives: true, ..p.clone() }),
                ("maps", TrainProfile { baseline_random_maps: 0.5, ..p.clone() }),
            ] {
                let mixed_dir = dir(&format!("arch-spp-mixed-{what}"));
                let RunOutcome::Finished(m) = run(&mixed, &d.train, &mixed_dir, None) else {
                    panic!("{what}: not finished")
                };
                assert!(m.iter().all(|r| r.final_train_loss.is_finite() && r.skipped_steps == 0), "{what}: {m:?}");
                for ((name, a), (_, b)) in weights(&run_dir).iter().zip(&weights(&mixed_dir)) {
                    if !name.starts_with("baseline") {
                        // the tensors: the metadata records the profile, which differs
                        assert!(a.0 == b.0, "{what}: {name}");
                    }
                }
                for (a, b) in plain.iter().zip(&losses(&mixed_dir)) {
                    assert_eq!(a == b, !a.starts_with("baseline"), "{what}: {a} / {b}");
                }
                let _ = std::fs::remove_dir_all(mixed_dir);
            }
            let bad = TrainProfile { baseline_random_maps: 1.5, ..p.clone() };
            assert!(bad.validate().unwrap_err().to_string().contains("baseline_random_maps"));

            // The resolvable-gain selection changes what a phase exports,
            // never how its live networks train: stage 1's curve is the same.
            let strict = TrainProfile { selection_resolvable: true, ..p.clone() };
            let strict_dir = dir("arch-spp-strict");
            let RunOutcome::Finished(r) = run(&strict, &d.train, &strict_dir, None) else {
                panic!("strict: not finished")
            };
            assert!(r.iter().all(|x| x.selected.is_some_and(|s| s.iteration <= x.iterations)), "{r:?}");
            let stage1 = |l: &Vec<String>| l.iter().filter(|x| x.starts_with("stage1")).cloned().collect::<Vec<_>>();
            assert_eq!(stage1(&losses(&strict_dir)), stage1(&plain));
            let _ = std::fs::remove_dir_all(strict_dir);

            // The relative-MSE term changes every update from the first (the recorded
            // training loss includes it), and its steps stay finite.
            let metric = TrainProfile { relative_mse_weight: 1.0, ..p.clone() };
            let metric_dir = dir("arch-spp-metric");
            let RunOutcome::Finished(r) = run(&metric, &d.train, &metric_dir, None) else {
                panic!("metric: not finished")
            };
            assert!(r.iter().all(|x| x.final_train_loss.is_finite() && x.skipped_steps == 0), "{r:?}");
            let curve = losses(&metric_dir);
            let (a, b) = (stage1(&curve), stage1(&plain));
            assert_eq!(a.len(), b.len());
            assert!(a.iter().zip(&b).all(|(x, y)| x != y), "{a:?} / {b:?}");
            let _ = std::fs::remove_dir_all(metric_dir);
        }
        let _ = std::fs::remove_dir_all(run_dir);
    }
}

#[test]
fn the_error_regression_map_and_the_invariant_encodings_train_through_every_phase() {
    use dasr_train::profile::ArchitectureChoice;
    use dasr_train::MapObjective;
    let d = data();
    let dev = dfdx::prelude::Cpu::default();
    let p = TrainProfile {
        architecture: ArchitectureChoice::CpuKernelSpp,
        depth_encoding: dasr_nn::DepthEncoding::RelativeLog1p,
        colour_encoding: dasr_nn::ColourEncoding::Exposure,
        map_objective: MapObjective::DenoiserError { power: 1.0, uniform: 0.25, blur: 2 },
        stage3_frozen_map: true,
        // stage 2 on whole 32-pixel views, one per batch, its rate on a cosine
        stage2_patch: Some((32, 1)),
        stage2_lr_floor: Some(0.05),
        stage1_iterations: 2,
        stage2_iterations: 3,
        stage3_iterations: 2,
        baseline_iterations: 1,
        ..profile()
    };
    // a stage-2 patch larger than the views is refused before training starts, naming both sizes
    let too_big = TrainProfile { stage2_patch: Some((64, 1)), ..p.clone() };
    let big_dir = dir("error-regression-too-big");
    let opts =
        TrainOptions { run_dir: big_dir.clone(), stop_after: None, progress: None, extra_dataset_keys: Vec::new() };
    let e = train(&too_big, &d.train, &d.val, &d.key, &opts).map(|_| ()).unwrap_err().to_string();
    assert!(e.contains("32x32") && e.contains("64-pixel"), "{e}");
    assert!(!big_dir.join(dasr_train::trainer::CHECKPOINT).exists(), "refused before any phase ran");
    let _ = std::fs::remove_dir_all(big_dir);
    let run_dir = dir("error-regression");
    let RunOutcome::Finished(results) = run(&p, &d.train, &run_dir, None) else { panic!("not finished") };
    for r in &results {
        assert!(r.final_train_loss.is_finite() && r.final_validation_loss.is_finite(), "{r:?}");
        assert_eq!(r.skipped_steps, 0, "{r:?}");
    }
    // the regression's loss is a mean squared logit error: bounded by (2 B)^2
    let stage2 = results.iter().find(|r| r.phase == "stage2-sampling-map").unwrap();
    assert!(stage2.final_train_loss >= 0.0 && stage2.final_train_loss <= 16.0, "{stage2:?}");
    // every exported network carries the depth encoding it was trained with
    let (s, _) =
        SamplingMapNetwork::<CpuSamplingMap>::load(&run_dir.join("stage3-sampling-map.safetensors"), &dev).unwrap();
    assert_eq!(s.normalisation.depth, dasr_nn::DepthEncoding::RelativeLog1p);
    let (den, _) =
        Denoiser::<dasr_nn::CpuKernelSppDenoiser>::load(&run_dir.join("baseline-sure-denoiser.safetensors"), &dev)
            .unwrap();
    assert_eq!(den.normalisation.depth, dasr_nn::DepthEncoding::RelativeLog1p);
    assert_eq!(
        (s.normalisation.colour, den.normalisation.colour),
        (dasr_nn::ColourEncoding::Exposure, dasr_nn::ColourEncoding::Exposure)
    );
    let _ = std::fs::remove_dir_all(run_dir);
}

#[test]
fn stage2_holds_the_named_denoiser_frozen_and_refuses_a_missing_or_mismatched_one() {
    let d = data();
    let p = profile();
    let plain_dir = dir("stage2-den-plain");
    run(&p, &d.train, &plain_dir, None);
    let files = dir("stage2-den-files");
    std::fs::create_dir_all(&files).unwrap();
    let stage1 = files.join("stage1.safetensors");
    std::fs::copy(plain_dir.join("stage1-denoiser.safetensors"), &stage1).unwrap();
    let named = |f: &Path| TrainProfile { stage2_denoiser: Some(f.display().to_string()), ..p.clone() };

    // The run's own stage-1 denoiser named as a file: the same run, tensor for tensor.
    let same_dir = dir("stage2-den-same");
    run(&named(&stage1), &d.train, &same_dir, None);
    for ((name, a), (_, b)) in weights(&plain_dir).iter().zip(&weights(&same_dir)) {
        assert!(a.0 == b.0, "{name}"); // the tensors (the metadata records the profile)
    }
    assert_eq!(losses(&plain_dir), losses(&same_dir));

    // Another denoiser (the fine-tuned stage 3's): stage 1 and the baselines are unchanged,
    // stage 2 trains through the other network.
    let stage3 = files.join("stage3.safetensors");
    std::fs::copy(plain_dir.join("stage3-denoiser.safetensors"), &stage3).unwrap();
    let other_dir = dir("stage2-den-other");
    run(&named(&stage3), &d.train, &other_dir, None);
    let (a, b) = (losses(&plain_dir), losses(&other_dir));
    for (x, y) in a.iter().zip(&b) {
        if x.starts_with("stage1") || x.starts_with("baseline") {
            assert_eq!(x, y);
        }
    }
    let stage2 = |l: &[String]| l.iter().filter(|x| x.starts_with("stage2")).cloned().collect::<Vec<_>>();
    assert_ne!(stage2(&a), stage2(&b), "stage 2 must train through the named denoiser");

    // A missing file, or one that standardises its inputs otherwise, fails before any phase
    // runs, naming the file.
    let dev = dfdx::prelude::Cpu::default();
    let (mut den, training) = Denoiser::<CpuDenoiser>::load(&stage1, &dev).unwrap();
    den.normalisation.depth = match den.normalisation.depth {
        dasr_nn::DepthEncoding::RelativeLog1p => dasr_nn::DepthEncoding::default(),
        _ => dasr_nn::DepthEncoding::RelativeLog1p,
    };
    let mismatched = files.join("other-normalisation.safetensors");
    den.save(&mismatched, &training).unwrap();
    for (f, what) in [(files.join("missing.safetensors"), "missing"), (mismatched, "standardises")] {
        let bad_dir = dir("stage2-den-bad");
        let opts =
            TrainOptions { run_dir: bad_dir.clone(), stop_after: None, progress: None, extra_dataset_keys: Vec::new() };
        let e = train(&named(&f), &d.train, &d.val, &d.key, &opts).unwrap_err().to_string();
        assert!(e.contains(&f.display().to_string()), "{what}: {e}");
        assert!(what == "missing" || e.contains(what), "{e}");
        assert!(!bad_dir.join("stage1-denoiser.safetensors").exists(), "{what}: stage 1 ran first");
        let _ = std::fs::remove_dir_all(bad_dir);
    }
    for d in [plain_dir, same_dir, other_dir, files] {
        let _ = std::fs::remove_dir_all(d);
    }
}

#[test]
fn colour_permutation_permutes_the_composed_input_and_its_ground_truth_alike_and_reaches_the_trainer() {
    use dasr_train::data::{compose_denoiser_input, draw_patches, random_map, step_rng, Alternatives, Batch};
    use dasr_train::ColourPermutation;
    let d = data();
    let side = 16usize;
    let plain = draw_patches(&mut step_rng(9, 0, 0), &d.train, side as u32, 3).unwrap();
    let mut rng = step_rng(9, 1, 0);
    let maps: Vec<Vec<u32>> = plain.iter().map(|_| random_map(&mut rng, side, side, 4, 3.0, 7).unwrap()).collect();
    let base = Batch::new(&d.train, plain.clone()).unwrap();
    let base_input = compose_denoiser_input(&d.train, &base, &maps, true, Alternatives::PerLevel).unwrap();
    let m = side * side;
    for p in ColourPermutation::all() {
        let draws: Vec<_> = plain.iter().map(|x| dasr_train::data::PatchDraw { colour: p, ..*x }).collect();
        let batch = Batch::new(&d.train, draws).unwrap();
        let input = compose_denoiser_input(&d.train, &batch, &maps, true, Alternatives::PerLevel).unwrap();
        let (e, base_e) = (input.emission.as_ref().unwrap(), base_input.emission.as_ref().unwrap());
        for (planes, got, want) in [
            (11, &batch.initial, &base.initial),
            (3, &batch.reference, &base.reference),
            (12, &input.buffers, &base_input.buffers),
            (3, e, base_e),
        ] {
            for (g, w) in got.chunks(planes * m).zip(want.chunks(planes * m)) {
                let mut expected = w.to_vec();
                p.apply_planes(&mut expected, m);
                assert_eq!(g, &expected[..], "{p:?}, {planes} planes");
            }
        }
    }
    // the profile's flag reaches the trainer: the same run with and without it differs
    let p = TrainProfile {
        stage1_iterations: 2,
        stage2_iterations: 1,
        stage3_iterations: 2,
        baseline_iterations: 1,
        ..profile()
    };
    let permuted = TrainProfile { colour_permutation: true, ..p.clone() };
    let (a, b) = (dir("colour-off"), dir("colour-on"));
    let RunOutcome::Finished(results) = run(&permuted, &d.train, &b, None) else { panic!("not finished") };
    assert!(results.iter().all(|r| r.final_train_loss.is_finite() && r.skipped_steps == 0), "{results:?}");
    run(&p, &d.train, &a, None);
    let stage1 = |dir: &Path| std::fs::read(dir.join("stage1-denoiser.safetensors")).unwrap();
    assert_ne!(stage1(&a), stage1(&b));
    let _ = (std::fs::remove_dir_all(a), std::fs::remove_dir_all(b));
}

#[test]
fn stage1_s_validation_maps_reach_the_trainer() {
    // The same stage 1 (same seed, same steps) validated on random maps and at the uniform
    // budget trains identically and selects by different numbers.
    let d = data();
    let p = TrainProfile { stage1_iterations: 3, validation_every: 3, ..profile() };
    let uniform = TrainProfile { stage1_validation_maps: dasr_train::Stage1ValidationMaps::Uniform, ..p.clone() };
    let stage1 = |p: &TrainProfile, tag: &str| {
        let run_dir = dir(tag);
        // stops in the next phase, after stage 1 finished
        assert!(matches!(run(p, &d.train, &run_dir, Some(3)), RunOutcome::Stopped { .. }));
        let state = run_state(&run_dir).unwrap().unwrap();
        let r = state.finished.iter().find(|r| r.phase == "stage1-denoiser").cloned().expect("stage 1 finished");
        let _ = std::fs::remove_dir_all(run_dir);
        r
    };
    let (a, b) = (stage1(&p, "val-random"), stage1(&uniform, "val-uniform"));
    assert_eq!(a.final_train_loss, b.final_train_loss, "validation changes no training step");
    let rmse = |r: &dasr_train::checkpoint::PhaseResult| r.selected.unwrap().validation_rmse.unwrap();
    assert!(rmse(&a).is_finite() && rmse(&b).is_finite());
    assert_ne!(rmse(&a), rmse(&b), "{a:?} {b:?}");
}

/// The sampling-map network trained on 2 x 2 blocks (`map_scale`) through every phase, both
/// map objectives; the exported weights record the scale, and `dasr::Models` runs them at it.
#[test]
fn a_map_network_trained_on_blocks_trains_exports_and_runs_at_its_scale() {
    use dasr_train::profile::ArchitectureChoice;
    use dasr_train::MapObjective;
    for (name, objective) in [
        ("map-blocks-end-to-end", MapObjective::EndToEnd),
        ("map-blocks-error", MapObjective::DenoiserError { power: 1.0, uniform: 0.25, blur: 2 }),
    ] {
        let p = TrainProfile {
            architecture: ArchitectureChoice::CpuKernelSpp,
            map_objective: objective,
            map_scale: 2,
            stage1_iterations: 2,
            stage2_iterations: 3,
            stage3_iterations: 2,
            baseline_iterations: 1,
            ..profile()
        };
        let run_dir = dir(name);
        let RunOutcome::Finished(results) = run(&p, &data().train, &run_dir, None) else { panic!("not finished") };
        for r in &results {
            assert!(r.final_train_loss.is_finite() && r.final_validation_loss.is_finite(), "{name}: {r:?}");
            assert_eq!(r.skipped_steps, 0, "{name}: {r:?}");
        }
        let models = dir(&format!("{name}-models"));
        export_models(&run_dir, &models, None).unwrap();
        let m = dasr::Models::load(&models).unwrap();
        assert_eq!((m.sampling_map.trained_scale(), m.sampling_map.scale()), (2, 2), "{name}");
        let mut input = dasr::PlanarImage::zeros(32, 32);
        for (i, v) in input.data.iter_mut().enumerate() {
            *v = (i % 5) as f32 * 0.2;
        }
        let map = m.sampling_map(&input, &dasr::Budget::default()).unwrap();
        assert_eq!(map.iter().sum::<u32>(), 3 * 32 * 32, "{name}");
        for d in [run_dir, models] {
            let _ = std::fs::remove_dir_all(d);
        }
    }
    // a scale the networks cannot run is refused before training starts
    let bad = TrainProfile { map_scale: 9, ..profile() };
    assert!(bad.validate().unwrap_err().to_string().contains("map_scale"));
}

/// A finished phase sent back to its start (`checkpoint::restart`, `cargo xtask train
/// --restart`) trains again to the same networks bit for bit, the phases before it kept; a
/// phase the run never had is refused, naming the ones it has.
#[test]
fn a_restarted_phase_trains_again_to_the_same_networks() {
    let p = profile();
    let run_dir = dir("restart");
    let RunOutcome::Finished(first) = run(&p, &data().train, &run_dir, None) else { panic!("not finished") };
    let before = weights(&run_dir);
    let path = run_dir.join(dasr_train::trainer::CHECKPOINT);
    let restarted = dasr_train::checkpoint::restart(&path, &["stage3-joint".into()], false, None, None).unwrap();
    assert_eq!(restarted, vec!["stage3-joint".to_string()]);
    let state = run_state(&run_dir).unwrap().expect("a checkpoint");
    assert!(state.finished.iter().all(|r| r.phase != "stage3-joint"));
    assert!(state.finished.iter().any(|r| r.phase == "stage1-denoiser"));
    let RunOutcome::Finished(again) = run(&p, &data().train, &run_dir, None) else { panic!("not finished") };
    let pick = |v: &[dasr_train::PhaseResult]| {
        v.iter().find(|r| r.phase == "stage3-joint").map(|r| (r.final_train_loss, r.final_validation_loss))
    };
    assert_eq!(pick(&first), pick(&again));
    assert_eq!(weights(&run_dir), before, "every weight file as the uninterrupted run wrote it");
    let e = dasr_train::checkpoint::restart(&path, &["stage9".into()], false, None, None).unwrap_err().to_string();
    assert!(e.contains("stage9") && e.contains("stage1-denoiser"), "{e}");
    let _ = std::fs::remove_dir_all(run_dir);
}

/// The map phases sent back to their start under another `map_scale` (`cargo xtask train
/// --restart stage2-sampling-map stage3-joint --adopt-profile`) train the very networks a run
/// of that scale from nothing trains: stage 1 and the baseline denoisers never read the map's
/// scale, so the phases kept are the ones such a run would have trained.
#[test]
fn map_phases_restarted_at_another_map_scale_equal_a_run_from_nothing_at_it() {
    let at_one = profile();
    assert_eq!(at_one.map_scale, 1);
    let fresh = dir("map-scale-fresh");
    let RunOutcome::Finished(_) = run(&at_one, &data().train, &fresh, None) else { panic!("not finished") };
    let restarted = dir("map-scale-restarted");
    let at_two = TrainProfile { map_scale: 2, ..profile() };
    let RunOutcome::Finished(_) = run(&at_two, &data().train, &restarted, None) else { panic!("not finished") };
    assert_ne!(weights(&restarted), weights(&fresh), "the scale changes the map phases");
    let path = restarted.join(dasr_train::trainer::CHECKPOINT);
    let phases = ["stage2-sampling-map".to_string(), "stage3-joint".to_string()];
    dasr_train::checkpoint::restart(&path, &phases, false, Some(at_one.clone()), None).unwrap();
    let RunOutcome::Finished(_) = run(&at_one, &data().train, &restarted, None) else { panic!("not finished") };
    // every network bit for bit; the phases kept record the profile they trained under, which
    // differs from the run from nothing's in the map's scale alone
    let (a, b) = (weights(&restarted), weights(&fresh));
    assert_eq!(a.iter().map(|w| &w.0).collect::<Vec<_>>(), b.iter().map(|w| &w.0).collect::<Vec<_>>());
    for ((name, x), (_, y)) in a.iter().zip(&b) {
        assert!(x.0 == y.0, "{name}: its tensors differ from the run from nothing's");
        for (k, v) in &x.1 {
            let w = &y.1[k];
            match k.as_str() {
                "checksum" => {}
                "training" => {
                    let mut t: serde_json::Value = serde_json::from_str(v).unwrap();
                    let kept = ["stage1-", "baseline-"].iter().any(|p| name.starts_with(p));
                    assert_eq!(t["profile"]["map_scale"], if kept { 2 } else { 1 }, "{name}");
                    t["profile"]["map_scale"] = 1.into();
                    assert_eq!(t, serde_json::from_str::<serde_json::Value>(w).unwrap(), "{name}: its record");
                }
                _ => assert_eq!(v, w, "{name}: metadata {k}"),
            }
        }
    }
    for d in [fresh, restarted] {
        let _ = std::fs::remove_dir_all(d);
    }
}

/// A snapshot of a run's phase in progress (`checkpoint::snapshot`, `cargo xtask train
/// --snapshot`) is a weight file of the run's architecture; the run is not touched.
#[test]
fn a_snapshot_of_a_phase_in_progress_loads_and_leaves_the_run_alone() {
    use dasr_train::profile::ArchitectureChoice;
    let p = TrainProfile { architecture: ArchitectureChoice::CpuKernelSpp, stage1_iterations: 4, ..profile() };
    let run_dir = dir("snapshot");
    run(&p, &data().train, &run_dir, Some(3));
    let path = run_dir.join(dasr_train::trainer::CHECKPOINT);
    let before = std::fs::read(&path).unwrap();
    let out = run_dir.join("snap.safetensors");
    for live in [false, true] {
        let said = dasr_train::checkpoint::snapshot(&path, &out, live).unwrap();
        assert!(said.contains("stage1-denoiser"), "{said}");
        let dev = dfdx::prelude::Cpu::default();
        Denoiser::<dasr_nn::CpuKernelSppDenoiser>::load(&out, &dev).unwrap();
    }
    assert_eq!(std::fs::read(&path).unwrap(), before, "the checkpoint is untouched");
    let _ = std::fs::remove_dir_all(run_dir);
}

#[test]
fn a_run_that_keeps_the_emission_out_trains_every_phase_on_it_and_exports_how_it_runs() {
    // views of the Cornell box, whose ceiling light every view sees
    use dasr_simulator::scene_views::{CameraJitter, SceneViews};
    let cornell = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../scenes/cornell_box.toml");
    let entry = |split, views, seed| SceneViews {
        file: cornell.clone(),
        split,
        views,
        jitter: CameraJitter { position: 0.05, angle_degrees: 3.0 },
        seed,
    };
    let profile_ = DatasetProfile {
        name: "emitters".into(),
        train_views: 0,
        validation_views: 0,
        test_views: 0,
        scenes: vec![entry(Split::Train, 3, 1), entry(Split::Validation, 1, 2)],
        ..DatasetProfile::tiny()
    };
    let d = &build(profile_, &dir("emitters-data"));
    // the views store their emission, and they see the emitter
    assert!(d.train.iter().chain(&d.val).all(|v| v.emission.is_some() && v.manifest.emission));
    let lit: f32 = d.train.iter().map(|v| v.emission.as_ref().unwrap().levels[0][0].data.iter().sum::<f32>()).sum();
    assert!(lit > 0.0, "no training view sees an emitter directly");
    let kept = TrainProfile {
        architecture: dasr_train::ArchitectureChoice::CpuKernelSpp,
        inference: dasr::InferenceConfig {
            emission: dasr::EmissionHandling::KeptOut,
            self_ensemble: dasr::SelfEnsemble::FlipPair,
            ..Default::default()
        },
        ..profile()
    };
    let filtered = TrainProfile { inference: dasr::InferenceConfig::default(), ..kept.clone() };
    assert!(!kept.same_run(&filtered), "the emission handling changes what training computes");
    let ensemble_only = TrainProfile {
        inference: dasr::InferenceConfig { self_ensemble: dasr::SelfEnsemble::Flips, ..kept.inference },
        ..kept.clone()
    };
    assert!(kept.same_run(&ensemble_only), "how the exports run does not");
    let (a, b) = (dir("kept-out"), dir("filtered"));
    let finished = |o: RunOutcome| match o {
        RunOutcome::Finished(r) => r,
        other => panic!("{other:?}"),
    };
    let run = |p: &TrainProfile, run_dir: &Path| {
        let opts =
            TrainOptions { run_dir: run_dir.into(), stop_after: None, progress: None, extra_dataset_keys: Vec::new() };
        train(p, &d.train, &d.val, &d.key, &opts).unwrap()
    };
    let ra = finished(run(&kept, &a));
    let rb = finished(run(&filtered, &b));
    assert_eq!(ra.len(), PHASES.len());
    // the emission entered the filtered signal: the denoisers' validation differs
    assert_ne!(ra[0].final_validation_loss, rb[0].final_validation_loss, "stage 1 never saw the emission");
    // filtered apart by the kernels: another run, whose export runs so
    let apart = TrainProfile {
        inference: dasr::InferenceConfig { emission: dasr::EmissionHandling::FilteredApart, ..kept.inference },
        ..kept.clone()
    };
    assert!(!kept.same_run(&apart) && apart.emission_kept_out());
    let c = dir("filtered-apart");
    let rc = finished(run(&apart, &c));
    assert_ne!(ra[0].final_validation_loss, rc[0].final_validation_loss, "the kernels never filtered the emission");
    let apart_models = dir("filtered-apart-models");
    export_models(&c, &apart_models, None).unwrap();
    assert_eq!(dasr::Models::load(&apart_models).unwrap().inference().emission, dasr::EmissionHandling::FilteredApart);
    let models = dir("kept-out-models");
    export_models(&a, &models, None).unwrap();
    let written: dasr::InferenceConfig =
        serde_json::from_slice(&std::fs::read(models.join("inference.json")).unwrap()).unwrap();
    assert_eq!(written, kept.inference);
    let loaded = dasr::Models::load(&models).unwrap();
    assert_eq!(
        (loaded.inference().emission, loaded.inference().self_ensemble),
        (dasr::EmissionHandling::KeptOut, dasr::SelfEnsemble::FlipPair)
    );
    // views without their emission (stored before it was) are refused, naming one
    let old: Vec<PowerOfTwoRenders> = d
        .train
        .iter()
        .cloned()
        .map(|mut v| {
            v.emission = None;
            v.manifest.emission = false;
            v
        })
        .collect();
    let opts =
        TrainOptions { run_dir: dir("no-emission"), stop_after: None, progress: None, extra_dataset_keys: Vec::new() };
    let e = train(&kept, &old, &d.val, &d.key, &opts).unwrap_err().to_string();
    assert!(e.contains("stores no emission") && e.contains("train/"), "{e}");
    for p in [a, b, c, models, apart_models] {
        let _ = std::fs::remove_dir_all(p);
    }
}

/// Validation views of two film sizes are validated one batch per size, and the loss and
/// rMSE recorded are the means over every value: the first stage-1 validation of a run on
/// both equals the value-weighted mean of runs on each (their networks are the same there).
#[test]
fn validation_views_of_two_sizes_score_as_the_mean_over_their_values() {
    let d = data();
    let larger = build(
        DatasetProfile {
            name: "tiny-48".into(),
            width: 48,
            height: 48,
            train_views: 0,
            test_views: 0,
            ..DatasetProfile::tiny()
        },
        &std::env::temp_dir().join(format!("dasr-train-data-48-{}", std::process::id())),
    );
    let p = TrainProfile { stage1_iterations: 3, stage2_iterations: 2, stage3_iterations: 2, ..profile() };
    let first_validation = |val: &[PowerOfTwoRenders], name: &str| -> (f64, f64) {
        let run_dir = dir(name);
        let opts =
            TrainOptions { run_dir: run_dir.clone(), stop_after: None, progress: None, extra_dataset_keys: Vec::new() };
        train(&p, &d.train, val, &d.key, &opts).unwrap();
        let text = std::fs::read_to_string(run_dir.join("losses.csv")).unwrap();
        let line = text
            .lines()
            .map(|l| l.split(',').collect::<Vec<_>>())
            .find(|f| f[0] == "stage1-denoiser" && !f[5].is_empty())
            .expect("a stage-1 validation");
        let _ = std::fs::remove_dir_all(&run_dir);
        (line[4].parse().unwrap(), line[5].parse().unwrap())
    };
    let small = first_validation(&d.val, "val-32");
    let large = first_validation(&larger.val, "val-48");
    let both: Vec<PowerOfTwoRenders> = d.val.iter().chain(&larger.val).cloned().collect();
    let mixed = first_validation(&both, "val-32-48");
    let (ms, ml) = ((d.val.len() * 32 * 32) as f64, (larger.val.len() * 48 * 48) as f64);
    for (m, s, l, what) in [(mixed.0, small.0, large.0, "loss"), (mixed.1, small.1, large.1, "rMSE")] {
        let expected = (s * ms + l * ml) / (ms + ml);
        assert!((m - expected).abs() <= 1e-6 * expected.abs(), "{what}: {m} against {expected} ({s}, {l})");
    }
}

/// A batch's patches are passed side by side on the thread pool: one thread and three give
/// the same networks and losses bit for bit.
#[test]
fn a_run_is_the_same_on_any_thread_count() {
    let p = profile();
    assert!(p.batch >= 2, "the test needs patches to pass side by side");
    let d = data();
    let on = |threads: usize, name: &str| {
        let run_dir = dir(name);
        let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
        pool.install(|| run(&p, &d.train, &run_dir, None));
        let out = (weights(&run_dir), losses(&run_dir));
        let _ = std::fs::remove_dir_all(&run_dir);
        out
    };
    let (one, three) = (on(1, "one-thread"), on(3, "three-threads"));
    assert_eq!(one.1, three.1, "losses differ between one thread and three");
    assert!(one.0 == three.0, "weights differ between one thread and three");
}
