//! `cargo xtask dataset`: renders the training, validation and test views of
//! a dataset profile as power-of-two stores, resumably and shardably, with a
//! progress bar and an ETA. [`render_views`] is also how the evaluation commands render the
//! test views they need on a fresh clone.

use std::path::PathBuf;
use std::sync::Mutex;
use std::time::Instant;

use anyhow::Context;
use clap::Args;
use dasr_simulator::dataset::{BuildEvent, BuildReport, Dataset, Shard, Split, ViewPlan};
use indicatif::{MultiProgress, ProgressBar, ProgressStyle};

#[derive(Args)]
pub struct DatasetArgs {
    /// Dataset profile: a name under `profiles/datasets/` (`default`, sized for a 2-core
    /// machine; `paper`, the paper's scale; `lamp-lit`, ...), the built-in `tiny`, or the path
    /// of a profile file (`profiles/README.md` documents every field).
    #[arg(long, default_value = "default")]
    pub profile: String,
    /// Root directory of datasets.
    #[arg(long, default_value = "data")]
    pub root: PathBuf,
    /// Render only every n-th view starting at i (`i/n`), to split a dataset over jobs.
    #[arg(long, default_value = "0/1")]
    pub shard: String,
    /// Only this split: `train`, `validation` or `test` (the evaluation needs only `test`);
    /// repeat it for several (`--split train --split validation`: what training reads).
    #[arg(long, value_parser = parse_split)]
    pub split: Vec<Split>,
    /// Print the plan (views, samples, directory) and exit.
    #[arg(long)]
    pub dry_run: bool,
}

pub(crate) fn parse_split(s: &str) -> Result<Split, String> {
    [Split::Train, Split::Validation, Split::Test]
        .into_iter()
        .find(|x| x.name() == s)
        .ok_or_else(|| format!("unknown split '{s}' (known: train, validation, test)"))
}

/// How many of `views` use each effect the renderer supports (from the scenes themselves,
/// `SceneFeatures::detect`), and how many are lit only by emitters inside a closed room.
fn effect_mix(views: &[&ViewPlan]) -> anyhow::Result<String> {
    let mut counts = [0usize; 8];
    for v in views {
        let scene = v.source.scene()?;
        let f = dasr_render::SceneFeatures::detect(&scene);
        let flags = [
            f.motion,
            f.depth_of_field,
            f.textures,
            f.glossy,
            f.glass,
            f.environment,
            f.area_lights,
            f.area_lights && !f.environment,
        ];
        for (c, on) in counts.iter_mut().zip(flags) {
            *c += on as usize;
        }
    }
    let names =
        ["motion blur", "depth of field", "textures", "glossy", "glass", "environment", "area lights", "emitters only"];
    Ok(names.iter().zip(counts).map(|(n, c)| format!("{n} {c}")).collect::<Vec<_>>().join(", "))
}

pub fn run(args: DatasetArgs) -> anyhow::Result<()> {
    let profile = crate::profiles().dataset(&args.profile)?;
    let shard = Shard::parse(&args.shard).with_context(|| format!("--shard '{}' is not i/n with i < n", args.shard))?;
    let dataset = Dataset::new(&args.root, profile)?;
    let plan: Vec<ViewPlan> = dataset
        .profile
        .plan()
        .into_iter()
        .enumerate()
        .filter(|(i, v)| {
            *i as u32 % shard.count == shard.index && (args.split.is_empty() || args.split.contains(&v.split))
        })
        .map(|(_, v)| v)
        .collect();
    let per_view = dataset.profile.layout.samples_per_view() * (dataset.profile.width * dataset.profile.height) as u64;
    println!(
        "dataset {} -> {}\n  {} views ({} in shard {}/{}{}), {:.2} G samples per view, {:.1} G in all",
        dataset.profile.name,
        dataset.dir().display(),
        dataset.profile.plan().len(),
        plan.len(),
        shard.index,
        shard.count,
        if args.split.is_empty() {
            String::new()
        } else {
            format!(", split {}", args.split.iter().map(|s| s.name()).collect::<Vec<_>>().join(" + "))
        },
        per_view as f64 / 1e9,
        dataset.profile.total_samples() as f64 / 1e9
    );
    if args.dry_run {
        for split in [Split::Train, Split::Validation, Split::Test] {
            let views: Vec<&ViewPlan> = plan.iter().filter(|v| v.split == split).collect();
            if !views.is_empty() {
                println!("  {} ({} views): {}", split.name(), views.len(), effect_mix(&views)?);
            }
        }
        return Ok(());
    }
    let start = Instant::now();
    let (report, rendered_samples) = render_views(&dataset, &plan)?;
    let secs = start.elapsed().as_secs_f64();
    println!(
        "rendered {} views, skipped {} complete, replaced {} damaged/stale, in {secs:.0}s ({:.2} M samples/s); {:.2} GB on disk for this shard",
        report.rendered,
        report.skipped,
        report.replaced,
        rendered_samples as f64 / secs.max(1e-9) / 1e6,
        report.bytes as f64 / 1e9
    );
    Ok(())
}

/// Renders the views of `plan` that are not complete, with a progress bar; returns the
/// build report and the number of samples rendered.
pub fn render_views(dataset: &Dataset, plan: &[ViewPlan]) -> anyhow::Result<(BuildReport, u64)> {
    let per_view = dataset.profile.layout.samples_per_view() * (dataset.profile.width * dataset.profile.height) as u64;
    let multi = MultiProgress::new();
    let views_bar = multi.add(ProgressBar::new(0));
    views_bar.set_style(
        ProgressStyle::with_template("views {pos}/{len} [{elapsed_precise}] {wide_bar} ETA {eta}").expect("template"),
    );
    let view_bar = multi.add(ProgressBar::new(0));
    view_bar.set_style(ProgressStyle::with_template("  {msg} {wide_bar} {percent}%").expect("template"));
    let rendered_samples = Mutex::new(0u64);
    let report = dataset.build_views(plan, &|event| match event {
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
    let samples = *rendered_samples.lock().expect("not poisoned");
    Ok((report, samples))
}
