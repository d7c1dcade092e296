//! Probe: does averaging a denoiser over symmetries of the square (each input transformed,
//! denoised, transformed back) lower its error? For each view of a split, the store's 4-spp
//! render (alternative 0) against the store's 1024-spp reference, as `generalisation_gap`:
//! one pass, the four flips' mean exactly as a models directory's `inference.json` runs it
//! (`dasr::self_ensemble`), and the mean over all eight symmetries of training's
//! augmentation (`dasr_train::Dihedral`), with each symmetry's own score. Square views only.
//!
//!     cargo run --release -p xtask --example self_ensemble_probe -- data WEIGHTS.safetensors [N [PROFILE [SPLIT]]]
//!
//! `PROBE_VIEW=<name>` also prints that view's score under each symmetry.

use std::path::Path;

use dasr::self_ensemble::{self, SelfEnsemble};
use dasr::AnyDenoiser;
use dasr::RgbImage;
use dasr_eval::metrics::rmse;
use dasr_simulator::dataset::{Dataset, DatasetProfile, Split};
use dasr_train::Dihedral;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let usage = "usage: self_ensemble_probe DATA_ROOT WEIGHTS.safetensors [N [PROFILE [SPLIT]]]";
    let root = args.first().ok_or(usage)?;
    let net = AnyDenoiser::load(Path::new(args.get(1).ok_or(usage)?), &dfdx::prelude::Cpu::default())?;
    let n: usize = args.get(2).map(|s| s.parse()).transpose()?.unwrap_or(32);
    let profile = DatasetProfile::by_name(args.get(3).map_or("default", String::as_str)).ok_or("unknown profile")?;
    let split = match args.get(4).map_or("test", String::as_str) {
        "train" => Split::Train,
        "validation" => Split::Validation,
        _ => Split::Test,
    };
    let dataset = Dataset::new(Path::new(root), profile)?;
    let views: Vec<_> = dataset.profile.plan().into_iter().filter(|v| v.split == split).take(n).collect();
    let (mut one, mut flips, mut eight) = (Vec::new(), Vec::new(), Vec::new());
    let mut per_symmetry = [0.0f64; 8];
    for v in &views {
        let store = dataset.load_view(v)?;
        let input = store.uniform_render(4, 0).ok_or("no 4-spp render")?;
        let reference = RgbImage::from_planar(&store.reference);
        let side = input.width as usize;
        if input.height as usize != side {
            continue;
        }
        let m = side * side;
        let counts = vec![4u32; m];
        let mut sum = vec![0.0f64; 3 * m];
        for d in Dihedral::all() {
            let y = net.denoise_uniform(&d.apply(input), 4)?;
            // output pixel o of the transformed image is input pixel src[o]
            let src = d.source_indices(side);
            let mut back = vec![0.0f32; 3 * m];
            for c in 0..3 {
                for (o, &s) in src.iter().enumerate() {
                    back[c * m + s] = y.data[c * m + o];
                }
            }
            for (s, b) in sum.iter_mut().zip(&back) {
                *s += *b as f64;
            }
            let r = rmse(&RgbImage::new(input.width, input.height, back)?, &reference)?;
            per_symmetry[d.0 as usize] += r;
            if std::env::var("PROBE_VIEW").is_ok_and(|n| n == v.name) {
                println!("  {} symmetry {}: {r:.4e}", v.name, d.0);
            }
            if d == Dihedral::IDENTITY {
                one.push(r);
            }
        }
        let mean8 = RgbImage::new(input.width, input.height, sum.iter().map(|&s| (s / 8.0) as f32).collect())?;
        eight.push(rmse(&mean8, &reference)?);
        let f = self_ensemble::run(SelfEnsemble::Flips, input, &counts, |x, s| Ok(net.denoise(x, s)?))?;
        flips.push(rmse(&f, &reference)?);
        let last = one.len() - 1;
        println!("{}: one {:.3e}, four flips {:.3e}, eight {:.3e}", v.name, one[last], flips[last], eight[last]);
    }
    let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len().max(1) as f64;
    println!(
        "mean over {} views: one {:.4e}, four flips {:.4e}, eight {:.4e}",
        one.len(),
        mean(&one),
        mean(&flips),
        mean(&eight)
    );
    println!("each symmetry alone: {:?}", per_symmetry.map(|r| format!("{:.4e}", r / one.len().max(1) as f64)));
    Ok(())
}
