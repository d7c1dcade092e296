//! `cargo xtask ground-truth`: refines every test view's reference until its own error is a
//! small fraction of what a denoiser leaves at 4 uniform spp, so rMSE measures the method
//! and not the reference (`dasr_simulator::ground_truth`). Resumable: each refinement is
//! saved atomically, and a rerun continues from the halves on disk.

use std::path::PathBuf;
use std::time::Instant;

use anyhow::Context;
use clap::Args;
use dasr::AnyDenoiser;
use dasr_eval::metrics::rmse;
use dasr_eval::RgbImage;
use dasr_render::{PreparedScene, RenderSettings};
use dasr_simulator::dataset::{Dataset, DatasetProfile, Split, ViewPlan};
use dasr_simulator::ground_truth::GroundTruth;
use dasr_simulator::PowerOfTwoRenders;
use dfdx::prelude::Cpu;

#[derive(Args, Clone)]
pub struct GroundTruthArgs {
    /// Dataset profile.
    #[arg(long, default_value = "default")]
    pub profile: String,
    /// Root directory of datasets.
    #[arg(long, default_value = "data")]
    pub data: PathBuf,
    /// Samples per pixel of each half in the first refinement (each further one doubles it).
    #[arg(long, default_value_t = 2048)]
    pub half_spp: u32,
    /// Largest half: a view still too noisy there is reported, not refined further.
    #[arg(long, default_value_t = 8192)]
    pub max_half_spp: u32,
    /// The reference's estimated error must be at most this fraction of the denoiser's true
    /// 4-spp error (its measured rMSE minus the reference's error).
    #[arg(long, default_value_t = 0.1)]
    pub fraction: f64,
    /// The denoiser whose 4-spp uniform error sets the tolerance.
    #[arg(long, default_value = "models/default/denoiser-uniform.safetensors")]
    pub denoiser: PathBuf,
    /// Only the first N test views.
    #[arg(long)]
    pub limit: Option<usize>,
}

/// The uniform 4-spp input of a view as every report uses it: the store's 4-spp render,
/// alternative 0 (a real render, not a composition).
pub fn uniform_input(store: &PowerOfTwoRenders, spp: u32) -> anyhow::Result<&dasr_simulator::PlanarImage> {
    uniform_input_alternative(store, spp, 0)
}

/// [`uniform_input`] from another of the store's independent renders at that count.
pub fn uniform_input_alternative(
    store: &PowerOfTwoRenders,
    spp: u32,
    alternative: usize,
) -> anyhow::Result<&dasr_simulator::PlanarImage> {
    anyhow::ensure!(spp.is_power_of_two(), "uniform inputs come at powers of two, not {spp} spp");
    store
        .uniform_render(spp, alternative)
        .with_context(|| format!("view {} has no {spp}-spp render (alternative {alternative})", store.manifest.view))
}

/// The dataset of profile `name` under `data` and its test views (the first `limit`),
/// rendered first where they are missing.
pub fn test_split(
    name: &str,
    data: &std::path::Path,
    limit: Option<usize>,
) -> anyhow::Result<(DatasetProfile, Dataset, Vec<ViewPlan>)> {
    views_of_split(name, data, Split::Test, limit)
}

/// [`test_split`] for any split: the dataset of profile `name` under `data` and the views of
/// `split` (the first `limit`), rendered first where they are missing.
pub fn views_of_split(
    name: &str,
    data: &std::path::Path,
    split: Split,
    limit: Option<usize>,
) -> anyhow::Result<(DatasetProfile, Dataset, Vec<ViewPlan>)> {
    let profile = crate::profiles().dataset(name)?;
    let dataset = Dataset::new(data, profile.clone())?;
    let mut views: Vec<ViewPlan> = profile.plan().into_iter().filter(|v| v.split == split).collect();
    if let Some(n) = limit {
        views.truncate(n);
    }
    crate::dataset_cmd::render_views(&dataset, &views)?;
    Ok((profile, dataset, views))
}

pub fn run(args: GroundTruthArgs) -> anyhow::Result<()> {
    let (profile, dataset, views) = test_split(&args.profile, &args.data, args.limit)?;
    let dev = Cpu::default();
    let denoiser = AnyDenoiser::load(&args.denoiser, &dev)
        .with_context(|| format!("loading the denoiser {}", args.denoiser.display()))?;
    let settings = RenderSettings::new(profile.width, profile.height).max_depth(profile.max_depth);
    let start = Instant::now();
    let mut noisy = Vec::new();
    println!("| view | ground-truth spp | reference error | store reference error | denoised 4 spp | ratio |");
    println!("|---|---:|---:|---:|---:|---:|");
    for view in &views {
        let store = dataset.load_view(view)?;
        let dir = dataset.view_dir(view);
        let input = denoiser.denoise_uniform(uniform_input(&store, 4)?, 4)?;
        let mut gt = match GroundTruth::load(&dir, &store) {
            Err(dasr_simulator::SimulatorError::Mismatch { path, message }) => {
                // made for an older store of this view: start again from this store
                tracing::warn!("{}: {message}; refining it again from this store", path.display());
                let stale = GroundTruth::dir(&dir);
                std::fs::remove_dir_all(&stale).with_context(|| format!("removing {}", stale.display()))?;
                None
            }
            other => other?,
        };
        let mut prepared: Option<PreparedScene> = None;
        loop {
            let status = gt.as_ref().map(|g| {
                let reference = RgbImage::from_planar(&g.reference(&store));
                let measured = rmse(&input, &reference).unwrap_or(f64::NAN);
                (g.manifest.reference_error, measured)
            });
            let done = match (&gt, status) {
                (Some(g), Some((e, m))) => {
                    e <= args.fraction * (m - e).max(0.0) || g.manifest.half_spp >= args.max_half_spp
                }
                _ => false,
            };
            if done {
                let g = gt.as_ref().expect("done implies a ground truth");
                let (e, m) = status.expect("done implies a status");
                let ratio = e / (m - e).max(1e-12);
                println!(
                    "| {} | {} | {:.3e} | {:.3e} | {:.3e} | {:.3} |",
                    view.name,
                    g.total_spp(),
                    e,
                    g.manifest.store_reference_error,
                    m,
                    ratio
                );
                if ratio > args.fraction {
                    noisy.push((view.name.clone(), ratio));
                }
                break;
            }
            let scene = match &prepared {
                Some(p) => p,
                None => {
                    let s = view.source.scene()?;
                    prepared = Some(PreparedScene::new(&s).with_context(|| format!("preparing {}", view.name))?);
                    prepared.as_ref().expect("just set")
                }
            };
            let more = gt.as_ref().map_or(args.half_spp, |g| g.manifest.half_spp);
            let mut next = GroundTruth::refine(&store, gt.take(), scene, settings, view.seed, more)?;
            next.save(&dir)?;
            tracing::info!(
                "{}: halves of {} spp, reference error {:.3e}",
                view.name,
                next.manifest.half_spp,
                next.manifest.reference_error
            );
            gt = Some(next);
        }
    }
    println!("\n{} views in {:.0} s", views.len(), start.elapsed().as_secs_f64());
    if noisy.is_empty() {
        println!("every reference's error is at most {} of the denoised 4-spp error", args.fraction);
    } else {
        println!(
            "{} views still have a reference error above {} of the denoised error at {} spp per half: {}",
            noisy.len(),
            args.fraction,
            args.max_half_spp,
            noisy.iter().map(|(v, r)| format!("{v} ({r:.2})")).collect::<Vec<_>>().join(", ")
        );
    }
    Ok(())
}
