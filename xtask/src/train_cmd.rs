//! `cargo xtask train`: the staged trainer over a built dataset — resumable (rerun the
//! same command after a kill), with a progress bar and ETA, loss curves in the run
//! directory, and the final networks exported to `models/<profile>/` with manifests.

use std::path::{Path, PathBuf};

use anyhow::Context;
use clap::Args;
use dasr_simulator::dataset::{Dataset, Split};
use dasr_train::{check_export_target, export_models, train, LoadedTraining, RunOutcome, TrainOptions};
use indicatif::{ProgressBar, ProgressStyle};

#[derive(Args)]
pub struct TrainArgs {
    /// Training profile: a name under `profiles/training/` (`default`, the shipped recipe from
    /// nothing; `paper`, the paper's scale), the built-in `tiny`, or the path of a profile file
    /// (`profiles/README.md` documents every field; an unknown name lists the known ones).
    #[arg(long, default_value = "default")]
    pub profile: String,
    /// Root directory of datasets (build it first with `cargo xtask dataset`).
    #[arg(long, default_value = "data")]
    pub data: PathBuf,
    /// Run directory (checkpoint, loss curves); default `runs/<profile>`.
    #[arg(long)]
    pub run_dir: Option<PathBuf>,
    /// Where the final networks go; default `models/<profile>`.
    #[arg(long)]
    pub models: Option<PathBuf>,
    /// Only export a finished run's networks.
    #[arg(long)]
    pub export_only: bool,
    /// Seed of every random choice of the run instead of the profile's (for repeat runs;
    /// a run directory keeps the seed it started with).
    #[arg(long)]
    pub seed: Option<u64>,
    /// Stage-2 iterations instead of the profile's (a run may be extended: a finished
    /// phase is not rerun, but one in progress or not yet started takes the new count).
    #[arg(long)]
    pub stage2_iterations: Option<u64>,
    /// Stage-3 iterations instead of the profile's.
    #[arg(long)]
    pub stage3_iterations: Option<u64>,
    /// Iterations of each baseline denoiser's fine-tuning instead of the profile's.
    #[arg(long)]
    pub baseline_iterations: Option<u64>,
    /// Send the run back to the start of these finished phases (repeatable) and of the phase
    /// in progress, then train on: their networks, Adam state and loss records are dropped,
    /// every other finished phase is kept (`stage1-denoiser`, `stage2-sampling-map`,
    /// `stage3-joint`, `baseline-uniform`, ...). With no phase named, the phase in progress.
    #[arg(long, num_args = 0.., value_name = "PHASE")]
    pub restart: Option<Vec<String>>,
    /// With --restart: keep the phase in progress (only the named finished phases restart).
    #[arg(long, requires = "restart")]
    pub keep_current: bool,
    /// With --restart: the run takes --profile's current settings (for a setting of the
    /// restarted phases that changed; the kept phases stay as they were trained), and
    /// --seed's seed when given.
    #[arg(long, requires = "restart")]
    pub adopt_profile: bool,
    /// Only write the best-validated denoiser of the run's phase in progress (its live one
    /// with --snapshot-live) to this weight file, to score a long phase before it ends; the
    /// run is not touched.
    #[arg(long, value_name = "OUT.safetensors", conflicts_with_all = ["restart", "export_only"])]
    pub snapshot: Option<PathBuf>,
    /// With --snapshot: the live denoiser instead of the best-validated one.
    #[arg(long, requires = "snapshot")]
    pub snapshot_live: bool,
    /// First build the training and validation views of every dataset the profile reads
    /// (`cargo xtask dataset --profile NAME --split train --split validation` for its dataset
    /// and each extra one, resumable: views already on disk are kept), then train: one command
    /// from a fresh clone, or on a fresh machine to resume a committed run. The test views are
    /// left to the evaluation, which builds them when it needs them.
    #[arg(long, conflicts_with_all = ["snapshot", "export_only"])]
    pub build_datasets: bool,
}

/// The dataset profiles `training` reads, its own first and then its extra datasets, each
/// once, as `cargo xtask dataset --profile` takes them: a dataset named by a relative path is
/// resolved against the training profile's file.
pub fn dataset_specs(training: &LoadedTraining) -> Vec<String> {
    let dir = training.file.as_deref().and_then(Path::parent);
    let p = &training.profile;
    let spec = |name: &str| -> String {
        let is_path = name.contains('/') || name.ends_with(".toml");
        match dir {
            Some(d) if is_path && Path::new(name).is_relative() => d.join(name).display().to_string(),
            _ => name.to_string(),
        }
    };
    let mut datasets: Vec<String> = Vec::new();
    for d in std::iter::once(&p.dataset).chain(&p.extra_datasets) {
        if !datasets.contains(&spec(d)) {
            datasets.push(spec(d));
        }
    }
    datasets
}

/// Builds the training and validation views of every dataset `training` reads under `root`,
/// one after another, each holding the data root's lock while it renders.
fn build_datasets(training: &LoadedTraining, root: &Path) -> anyhow::Result<()> {
    for spec in dataset_specs(training) {
        println!(
            "--build-datasets: cargo xtask dataset --profile {spec} --root {} --split train --split validation",
            root.display()
        );
        let args = crate::dataset_cmd::DatasetArgs {
            profile: spec.clone(),
            root: root.to_path_buf(),
            shard: "0/1".into(),
            split: vec![Split::Train, Split::Validation],
            dry_run: false,
        };
        args.validate()?;
        let _lock = dasr_io::lock::StoreLock::acquire(root)?;
        crate::dataset_cmd::run(args).with_context(|| format!("--build-datasets: the dataset {spec}"))?;
    }
    Ok(())
}

fn git_commit() -> Option<String> {
    let out = std::process::Command::new("git").args(["rev-parse", "HEAD"]).output().ok()?;
    out.status.success().then(|| String::from_utf8_lossy(&out.stdout).trim().to_string())
}

pub fn run(args: TrainArgs) -> anyhow::Result<()> {
    let library = crate::profiles();
    let loaded = library.training(&args.profile)?;
    if args.build_datasets {
        build_datasets(&loaded, &args.data)?;
    }
    let (main_dataset, extra_datasets) = library.datasets_of(&loaded)?;
    let mut profile = loaded.profile;
    if let Some(seed) = args.seed {
        profile.seed = seed;
    }
    profile.stage2_iterations = args.stage2_iterations.unwrap_or(profile.stage2_iterations);
    profile.stage3_iterations = args.stage3_iterations.unwrap_or(profile.stage3_iterations);
    profile.baseline_iterations = args.baseline_iterations.unwrap_or(profile.baseline_iterations);
    profile.validate()?;
    let (ours, baseline) = profile.denoiser_updates();
    if ours != baseline {
        eprintln!(
            "warning: stage 3 updates its denoiser {ours} times and each baseline denoiser is updated {baseline} \
             times; Table 1 then compares unequally trained denoisers as well as sampling maps \
             (equal: --stage3-iterations {})",
            2 * baseline
        );
    }
    let run_dir = args.run_dir.unwrap_or_else(|| PathBuf::from("runs").join(&profile.name));
    if let Some(out) = &args.snapshot {
        let path = run_dir.join(dasr_train::trainer::CHECKPOINT);
        println!("{}", dasr_train::checkpoint::snapshot(&path, out, args.snapshot_live)?);
        return Ok(());
    }
    // one writer per run directory, for the whole run
    let _lock = dasr_io::lock::StoreLock::acquire(&run_dir)?;
    if let Some(phases) = &args.restart {
        let path = run_dir.join(dasr_train::trainer::CHECKPOINT);
        let adopt = args.adopt_profile.then(|| profile.clone());
        let seed = if args.adopt_profile { None } else { args.seed };
        let restarted = dasr_train::checkpoint::restart(&path, phases, args.keep_current, adopt, seed)
            .with_context(|| format!("restarting phases of {}", run_dir.display()))?;
        println!(
            "{}: {} restart",
            run_dir.display(),
            if restarted.is_empty() { "no phase".into() } else { restarted.join(", ") }
        );
    }
    let models = args.models.unwrap_or_else(|| PathBuf::from("models").join(&profile.name));
    // Before hours of training, not after: the target must take this profile's networks.
    check_export_target(&models, &profile.name)?;
    if !args.export_only {
        let dataset = Dataset::new(&args.data, main_dataset)?;
        let hint = || {
            format!(
                "load the dataset {} (build it with `cargo xtask dataset --profile {}`, or every dataset the \
                 profile reads with `train --build-datasets`)",
                dataset.dir().display(),
                profile.dataset
            )
        };
        let mut train_views = dataset.load_split(Split::Train).with_context(hint)?;
        let mut val_views = dataset.load_split(Split::Validation).with_context(hint)?;
        println!(
            "training profile {} on dataset {} ({} training, {} validation views) in {}",
            profile.name,
            dataset.key(),
            train_views.len(),
            val_views.len(),
            run_dir.display()
        );
        let mut extra_dataset_keys = Vec::new();
        for (name, dp) in profile.extra_datasets.iter().zip(extra_datasets) {
            let extra = Dataset::new(&args.data, dp)?;
            let hint = || {
                format!(
                    "load the extra dataset {} (build it with `cargo xtask dataset --profile {name}`, or every \
                     dataset the profile reads with `train --build-datasets`)",
                    extra.dir().display()
                )
            };
            let (train, val) = (
                extra.load_split(Split::Train).with_context(hint)?,
                extra.load_split(Split::Validation).with_context(hint)?,
            );
            println!(
                "  joined by {} training and {} validation views of dataset {} ({name})",
                train.len(),
                val.len(),
                extra.key()
            );
            train_views.extend(train);
            val_views.extend(val);
            extra_dataset_keys.push(extra.key());
        }
        dasr_nn::allocator::keep_freed_memory();
        let bar = ProgressBar::new(0);
        bar.set_style(
            ProgressStyle::with_template("{msg} [{elapsed_precise}] {wide_bar} {pos}/{len} ETA {eta}")
                .expect("template"),
        );
        let progress = |p: &dasr_train::Progress| {
            bar.set_length(p.run_iterations);
            bar.set_position(p.run_iteration);
            let loss = p.loss.map(|l| format!("{l:.4}")).unwrap_or_else(|| "skipped".into());
            bar.set_message(format!("{} {}/{} loss {loss}", p.phase, p.iteration, p.iterations));
        };
        let opts =
            TrainOptions { run_dir: run_dir.clone(), stop_after: None, progress: Some(&progress), extra_dataset_keys };
        let outcome = train(&profile, &train_views, &val_views, &dataset.key(), &opts)?;
        bar.finish();
        if let RunOutcome::Finished(results) = &outcome {
            for r in results {
                println!(
                    "  {:<20} {:>6} iterations {:>7.0} s  train {:.5}  validation {:.5}  skipped {}",
                    r.phase, r.iterations, r.wall_seconds, r.final_train_loss, r.final_validation_loss, r.skipped_steps
                );
            }
        }
    }
    let manifests = export_models(&run_dir, &models, git_commit())?;
    println!("exported {} networks to {}", manifests.len(), models.display());
    Ok(())
}
