//! Probe: does averaging a denoiser over the eight symmetries of the square (each input
//! transformed, denoised, transformed back) lower its error? Each test view's store 4-spp
//! render (alternative 0) against the store's 1024-spp reference, as `generalisation_gap`.
//!
//!     cargo run --release -p dasr-eval --example self_ensemble_probe -- data WEIGHTS.safetensors [N [PROFILE [SPLIT]]]

use std::path::Path;

use dasr_eval::metrics::rmse;
use dasr_eval::models::AnyDenoiser;
use dasr_eval::rgb::RgbImage;
use dasr_simulator::dataset::{Dataset, DatasetProfile, Split};
use dasr_simulator::PlanarImage;

/// For each output pixel, the input pixel it shows (transpose after the flips).
fn source(k: u8, side: usize) -> Vec<usize> {
    let mut out = Vec::with_capacity(side * side);
    for y in 0..side {
        for x in 0..side {
            let (mut u, mut v) = (x, y);
            if k & 1 != 0 {
                u = side - 1 - u;
            }
            if k & 2 != 0 {
                v = side - 1 - v;
            }
            if k & 4 != 0 {
                std::mem::swap(&mut u, &mut v);
            }
            out.push(v * side + u);
        }
    }
    out
}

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
    let (mut one, mut two, mut eight) = (Vec::new(), Vec::new(), Vec::new());
    let mut per_k = [0.0f64; 8];
    let mut med = Vec::new();
    for v in &views {
        let store = dataset.load_view(v)?;
        let input = store.uniform_render(4, 0).ok_or("no 4-spp render")?;
        let reference = RgbImage::from_planar(&store.reference);
        let side = input.width as usize;
        if input.height as usize != side {
            continue;
        }
        let m = side * side;
        let mut sum = vec![0.0f64; 3 * m];
        let mut scores = Vec::new();
        let mut backs: Vec<Vec<f32>> = Vec::new();
        for k in 0..8u8 {
            let src = source(k, side);
            let mut t = PlanarImage { width: input.width, height: input.height, data: vec![0.0; input.data.len()] };
            for (o, i) in t.data.chunks_mut(m).zip(input.data.chunks(m)) {
                for (d, &s) in o.iter_mut().zip(&src) {
                    *d = i[s];
                }
            }
            let y = net.denoise_uniform(&t, 4)?;
            // back: output pixel o of the transformed image is input pixel src[o]
            for c in 0..3 {
                for (o, &s) in src.iter().enumerate() {
                    sum[c * m + s] += y.data[c * m + o] as f64;
                }
            }
            {
                let mut back = vec![0.0f32; 3 * m];
                for c in 0..3 {
                    for (o, &s) in src.iter().enumerate() {
                        back[c * m + s] = y.data[c * m + o];
                    }
                }
                let r = rmse(&RgbImage::new(input.width, input.height, back.clone())?, &reference)?;
                backs.push(back);
                per_k[k as usize] += r;
                if std::env::var("PROBE_VIEW").is_ok_and(|n| n == v.name) {
                    println!("  {} symmetry {k}: {r:.4e}", v.name);
                }
                if k == 0 {
                    scores.push(r);
                }
            }
            if k == 3 || k == 7 {
                let avg = RgbImage::new(
                    input.width,
                    input.height,
                    sum.iter().map(|&s| (s / (k + 1) as f64) as f32).collect(),
                )?;
                scores.push(rmse(&avg, &reference)?);
            }
        }
        let median: Vec<f32> = (0..3 * m)
            .map(|i| {
                let mut v: Vec<f32> = backs.iter().map(|b| b[i]).collect();
                v.sort_by(f32::total_cmp);
                0.5 * (v[3] + v[4])
            })
            .collect();
        med.push(rmse(&RgbImage::new(input.width, input.height, median)?, &reference)?);
        println!("{}: one {:.3e}, two {:.3e}, eight {:.3e}", v.name, scores[0], scores[1], scores[2]);
        one.push(scores[0]);
        two.push(scores[1]);
        eight.push(scores[2]);
    }
    let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len().max(1) as f64;
    println!(
        "mean over {} views: one {:.4e}, two {:.4e}, eight {:.4e}",
        one.len(),
        mean(&one),
        mean(&two),
        mean(&eight)
    );
    println!("four flips: {:.4e}; median of eight {:.4e}", mean(&two), mean(&med));
    println!("each symmetry alone: {:?}", per_k.map(|r| format!("{:.4e}", r / one.len().max(1) as f64)));
    Ok(())
}
