//! `cargo xtask dataset`: renders the training, validation and test views of
//! a dataset profile as power-of-two stores, resumably and shardably, with a
//! progress bar and an ETA.

use std::path::PathBuf;
use std::sync::Mutex;
use std::time::Instant;

use anyhow::Context;
use clap::Args;
use dasr_simulator::dataset::{BuildEvent, Dataset, DatasetProfile, Shard};
use indicatif::{MultiProgress, ProgressBar, ProgressStyle};

#[derive(Args)]
pub struct DatasetArgs {
    /// Profile: `default` (sized for a 2-core machine), `paper` (the paper's scale) or `tiny`.
    #[arg(long, default_value = "default")]
    pub profile: String,
    /// Root directory of datasets.
    #[arg(long, default_value = "data")]
    pub root: PathBuf,
    /// Render only every n-th view starting at i (`i/n`), to split a dataset over jobs.
    #[arg(long, default_value = "0/1")]
    pub shard: String,
    /// Print the plan (views, samples, directory) and exit.
    #[arg(long)]
    pub dry_run: bool,
}

pub fn run(args: DatasetArgs) -> anyhow::Result<()> {
    let profile = DatasetProfile::by_name(&args.profile)
        .with_context(|| format!("unknown profile '{}' (known: default, paper, tiny)", args.profile))?;
    let shard = Shard::parse(&args.shard).with_context(|| format!("--shard '{}' is not i/n with i < n", args.shard))?;
    let dataset = Dataset::new(&args.root, profile)?;
    let plan = dataset.profile.plan();
    let per_view = dataset.profile.layout.samples_per_view() * (dataset.profile.width * dataset.profile.height) as u64;
    println!(
        "dataset {} -> {}\n  {} views ({} in shard {}/{}), {:.2} G samples per view, {:.1} G in all",
        dataset.profile.name,
        dataset.dir().display(),
        plan.len(),
        plan.iter().enumerate().filter(|(i, _)| *i as u32 % shard.count == shard.index).count(),
        shard.index,
        shard.count,
        per_view as f64 / 1e9,
        dataset.profile.total_samples() as f64 / 1e9
    );
    if args.dry_run {
        return Ok(());
    }
    let multi = MultiProgress::new();
    let views_bar = multi.add(ProgressBar::new(0));
    views_bar.set_style(
        ProgressStyle::with_template("views {pos}/{len} [{elapsed_precise}] {wide_bar} ETA {eta}").expect("template"),
    );
    let view_bar = multi.add(ProgressBar::new(0));
    view_bar.set_style(ProgressStyle::with_template("  {msg} {wide_bar} {percent}%").expect("template"));
    let start = Instant::now();
    let rendered_samples = Mutex::new(0u64);
    let report = dataset.build(shard, &|event| match event {
        BuildEvent::ViewStarted { view, index, of } => {
            views_bar.set_length(of as u64);
            views_bar.set_position(index as u64);
            view_bar.set_message(format!("{}/{}", view.split.name(), view.name));
            view_bar.set_position(0);
        }
        BuildEvent::Samples(done, total) => {
            view_bar.set_length(total);
            view_bar.set_position(done);
        }
        BuildEvent::Skipped(_) => views_bar.inc(1),
        BuildEvent::ViewFinished(view, secs) => {
            *rendered_samples.lock().expect("not poisoned") += per_view;
            views_bar.inc(1);
            multi.suspend(|| tracing::info!("{}/{} rendered in {secs:.1}s", view.split.name(), view.name));
        }
    })?;
    views_bar.finish_and_clear();
    view_bar.finish_and_clear();
    let secs = start.elapsed().as_secs_f64();
    let samples = *rendered_samples.lock().expect("not poisoned");
    println!(
        "rendered {} views, skipped {} complete, replaced {} damaged/stale, in {secs:.0}s ({:.2} M samples/s); {:.2} GB on disk for this shard",
        report.rendered,
        report.skipped,
        report.replaced,
        samples as f64 / secs.max(1e-9) / 1e6,
        report.bytes as f64 / 1e9
    );
    Ok(())
}
