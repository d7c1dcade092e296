//! Stage-1 loss after a few hundred iterations at a given learning rate, on the default
//! dataset: a quick probe of how fast the denoiser learns.
//!
//! ```text
//! cargo run --release -p dasr-train --example lr_probe -- [data-root] [lr] [iterations]
//! ```

use dasr_simulator::dataset::{Dataset, DatasetProfile, Split};
use dasr_train::{train, RunOutcome, TrainOptions, TrainProfile};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().collect();
    let root = args.get(1).map(String::as_str).unwrap_or("data");
    let lr: f64 = args.get(2).map(|s| s.parse()).transpose()?.unwrap_or(1e-4);
    let iterations: u64 = args.get(3).map(|s| s.parse()).transpose()?.unwrap_or(600);
    dasr_nn::allocator::keep_freed_memory();
    let dataset = Dataset::new(root, DatasetProfile::default_profile())?;
    let train_views = dataset.load_split(Split::Train)?;
    let val = dataset.load_split(Split::Validation)?;
    let profile = TrainProfile {
        learning_rate: lr,
        stage1_iterations: iterations,
        stage2_iterations: 1,
        stage3_iterations: 1,
        baseline_iterations: 1,
        validation_every: 100,
        ..TrainProfile::default_profile()
    };
    let run_dir = std::env::var("RUN_DIR")
        .map(std::path::PathBuf::from)
        .unwrap_or_else(|_| std::env::temp_dir().join(format!("dasr-lr-probe-{}", std::process::id())));
    let opts =
        TrainOptions { run_dir: run_dir.clone(), stop_after: None, progress: None, extra_dataset_keys: Vec::new() };
    let RunOutcome::Finished(_) = train(&profile, &train_views, &val, &dataset.key(), &opts)? else { unreachable!() };
    print!("{}", std::fs::read_to_string(run_dir.join("losses.csv"))?);
    if std::env::var("RUN_DIR").is_err() {
        let _ = std::fs::remove_dir_all(run_dir);
    }
    Ok(())
}
