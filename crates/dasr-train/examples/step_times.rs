//! Seconds per training iteration of every phase, measured through the public trainer on
//! the first views of a built dataset: what the `default` profile's iteration counts are
//! chosen from.
//!
//! ```text
//! cargo run --release -p dasr-train --example step_times -- [data-root] [patch] [views]
//! ```

use dasr_simulator::dataset::{Dataset, DatasetProfile, Split};
use dasr_train::{train, RunOutcome, TrainOptions, TrainProfile};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().collect();
    let root = args.get(1).map(String::as_str).unwrap_or("data");
    let patch: u32 = args.get(2).map(|s| s.parse()).transpose()?.unwrap_or(64);
    let count: usize = args.get(3).map(|s| s.parse()).transpose()?.unwrap_or(8);
    dasr_nn::allocator::keep_freed_memory();
    let dataset = Dataset::new(root, DatasetProfile::default_profile())?;
    let plan = dataset.profile.plan();
    let views = plan
        .iter()
        .filter(|v| v.split == Split::Train)
        .take(count)
        .map(|v| dataset.load_view(v))
        .collect::<Result<Vec<_>, _>>()?;
    let (train_views, val) = views.split_at(views.len() - 2);
    let profile = TrainProfile {
        patch,
        stage1_iterations: 20,
        stage2_iterations: 10,
        stage3_iterations: 20,
        baseline_iterations: 10,
        validation_every: 1000,
        checkpoint_every: 1000,
        ..TrainProfile::default_profile()
    };
    let run_dir = std::env::temp_dir().join(format!("dasr-step-times-{}", std::process::id()));
    let opts =
        TrainOptions { run_dir: run_dir.clone(), stop_after: None, progress: None, extra_dataset_keys: Vec::new() };
    let RunOutcome::Finished(results) = train(&profile, train_views, val, &dataset.key(), &opts)? else {
        unreachable!("no stop requested")
    };
    println!("patch {patch}, batch {}:", profile.batch);
    for r in &results {
        println!("  {:<20} {:.3} s/iteration", r.phase, r.wall_seconds / r.iterations as f64);
    }
    let _ = std::fs::remove_dir_all(run_dir);
    Ok(())
}
