//! Compares the baseline sampling maps on procedural test scenes, *without*
//! a denoiser: 1 spp, then 3 more on average placed by each map, and the
//! rMSE of the resulting 4-spp render against a 512-spp reference. This is
//! the evidence behind the variance sampler's default (absolute luminance
//! variance); with a denoiser the ranking may differ (see Table 1).
//!
//!     cargo run --release -p dasr-baselines --example compare_maps -- [SCENES] [SIZE]

use std::time::Instant;

use dasr_baselines::*;
use dasr_render::procedural::{generate_scene, GeneratorFlags, TEST_SEEDS};
use dasr_render::{PreparedScene, RenderBuffers, RenderSettings, Renderer};
use glam::Vec3;

fn rmse(b: &RenderBuffers, reference: &[Vec3]) -> f64 {
    let c = b.mean_color();
    c.iter()
        .zip(reference)
        .map(|(x, y)| {
            let d = *x - *y;
            ((d * d) / (*y * *y + Vec3::splat(0.01))).element_sum() as f64 / 3.0
        })
        .sum::<f64>()
        / c.len() as f64
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().collect();
    let scenes: u64 = args.get(1).and_then(|s| s.parse().ok()).unwrap_or(8);
    let size: u32 = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(128);
    let strategies = [
        ("uniform", SamplingStrategy::Uniform),
        ("variance rel-lum", SamplingStrategy::Variance(VarianceConfig { relative: true, per_channel: false })),
        (
            "variance abs-lum (default)",
            SamplingStrategy::Variance(VarianceConfig { relative: false, per_channel: false }),
        ),
        ("variance rel-rgb", SamplingStrategy::Variance(VarianceConfig { relative: true, per_channel: true })),
        ("variance abs-rgb", SamplingStrategy::Variance(VarianceConfig { relative: false, per_channel: true })),
        ("sure", SamplingStrategy::Sure(SureConfig::default())),
    ];
    let mut totals = vec![0.0f64; strategies.len()];
    // Per-scene log ratio to uniform: the mean rMSE is dominated by the odd
    // firefly, so the summary is the geometric mean of per-scene ratios.
    let mut log_ratio = vec![0.0f64; strategies.len()];
    let mut wins = vec![0u32; strategies.len()];
    let mut secs = vec![0.0f64; strategies.len()];
    for k in 0..scenes {
        let seed = TEST_SEEDS.start + k;
        let prepared = PreparedScene::new(&generate_scene(seed, &GeneratorFlags::default()))?;
        let settings = RenderSettings::new(size, size).seed(seed);
        let reference = Renderer::new(&prepared, settings.seed(seed ^ 0xFEED)).render_uniform(512)?.mean_color();
        let renderer = Renderer::new(&prepared, settings);
        let initial = renderer.render_uniform(1)?;
        let input = InitialRender::from_buffers(&initial)?;
        let mut row = Vec::new();
        for (i, (_, s)) in strategies.iter().enumerate() {
            let t = Instant::now();
            let map = s.map(&input, 3, None)?;
            secs[i] += t.elapsed().as_secs_f64();
            let mut b = initial.clone();
            renderer.render_more(&mut b, &map)?;
            let e = rmse(&b, &reference);
            totals[i] += e;
            row.push(e);
        }
        for i in 0..row.len() {
            log_ratio[i] += (row[i] / row[0]).ln();
        }
        let best = (0..row.len()).min_by(|&a, &b| row[a].total_cmp(&row[b])).unwrap_or(0);
        wins[best] += 1;
        println!("scene {seed}: {}", row.iter().map(|e| format!("{e:.4}")).collect::<Vec<_>>().join("  "));
    }
    println!("\n{scenes} procedural test scenes at {size}x{size}, 1 + 3 adaptive spp, no denoiser:");
    println!("{:<28} {:>12} {:>14} {:>6} {:>10}", "strategy", "mean rMSE", "geo-mean ratio", "wins", "map ms");
    for (i, (name, _)) in strategies.iter().enumerate() {
        println!(
            "{:<28} {:>12.5} {:>14.3} {:>6} {:>10.1}",
            name,
            totals[i] / scenes as f64,
            (log_ratio[i] / scenes as f64).exp(),
            wins[i],
            secs[i] * 1e3 / scenes as f64
        );
    }
    Ok(())
}
