//! A denoiser's rMSE on the stored views it was trained on against views it never saw, on
//! the same footing: each view's store 4-spp render (alternative 0) denoised, scored against
//! the store's own 1024-spp reference (no refined ground truth: the training views have
//! none), for the training views, the validation views and the procedural test views. A
//! denoiser that fits its training views better than fresh views of the same generator has
//! data to gain; one that scores them alike is limited elsewhere.
//!
//!     cargo run --release -p dasr-eval --example generalisation_gap -- data WEIGHTS.safetensors [N [PROFILE]]
//!
//! `N` (default 32) caps the views of each split; `PROFILE` (default `default`) is the
//! dataset profile, e.g. `lamp-lit` or `lamp-lit-validation` for the second generator
//! family's views. Splits the profile has no views of are not printed.

use std::path::Path;

use dasr::AnyDenoiser;
use dasr::RgbImage;
use dasr_eval::metrics::rmse;
use dasr_simulator::dataset::{Dataset, DatasetProfile, Split};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let usage = "usage: generalisation_gap DATA_ROOT WEIGHTS.safetensors [N [PROFILE]]";
    let root = args.first().ok_or(usage)?;
    let weights = args.get(1).ok_or(usage)?;
    let n: usize = args.get(2).map(|s| s.parse()).transpose()?.unwrap_or(32);
    let dev = dfdx::prelude::Cpu::default();
    let net = AnyDenoiser::load(Path::new(weights), &dev)?;
    let profile = args.get(3).map_or("default", String::as_str);
    let profile = DatasetProfile::by_name(profile).ok_or_else(|| format!("unknown dataset profile `{profile}`"))?;
    let dataset = Dataset::new(Path::new(root), profile)?;
    for split in [Split::Train, Split::Validation, Split::Test] {
        let views: Vec<_> = dataset
            .profile
            .plan()
            .into_iter()
            .filter(|v| v.split == split && !v.name.starts_with("showcase-"))
            .take(n)
            .collect();
        let mut scores = Vec::new();
        for v in &views {
            let store = dataset.load_view(v)?;
            let spp = 4u32;
            let input = store.uniform_render(spp, 0).ok_or_else(|| format!("{} has no {spp}-spp render", v.name))?;
            let denoised = net.denoise_uniform(input, spp)?;
            scores.push(rmse(&denoised, &RgbImage::from_planar(&store.reference))?);
        }
        if scores.is_empty() {
            continue;
        }
        let mean = scores.iter().sum::<f64>() / scores.len().max(1) as f64;
        let mut sorted = scores.clone();
        sorted.sort_by(f64::total_cmp);
        let median = sorted.get(sorted.len() / 2).copied().unwrap_or(f64::NAN);
        println!("{:<10} {:>3} views: mean rMSE {:.3e}, median {:.3e}", split.name(), scores.len(), mean, median);
    }
    Ok(())
}
