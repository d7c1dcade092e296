//! How much can any sampling map gain with a given denoiser? Evaluates, on the
//! validation views, the denoiser's loss for maps built with knowledge no sampler has
//! (the denoiser's own per-pixel error on the uniform input, and the 1-spp input's
//! error), blended with uniform, beside the uniform map. The error maps are measured on
//! one draw of the simulator's alternatives and the losses on others, so a map that only
//! chases one draw's noise does not score.
//!
//! Then the renderer gradient: its mean over draws at the uniform map, correlated with the
//! denoiser's error; maps stepped against it; and along a line of maps x(t) = t u (u: that
//! gradient, blurred, unit RMS), the true loss beside the slope dL/dt each estimator
//! predicts: `paper` (Eq. 8, (I_inf - I_s) / s), `log` (Eq. 8 on the denoiser's
//! log(1 + I) input) and `clip` (Eq. 8 with I_s above 2 I_inf clipped, as
//! `renderer_gradient_clipped`). A good estimator's slope turns positive where the true
//! loss turns up.
//!
//! Any CPU denoiser architecture (chosen by the weight file's `architecture` metadata); a
//! denoiser that takes the per-pixel sample count gets it, and the gradient estimators then
//! follow the image path only (not the count channel's direct path).
//!
//! ```text
//! cargo run --release -p dasr-train --example oracle_map -- data runs/default/stage1-denoiser.safetensors [sampling-map]
//! ```

use dasr_baselines::distribute;
use dasr_nn::prelude::*;
use dasr_simulator::dataset::{Dataset, DatasetProfile, Split};
use dasr_simulator::CHANNELS;
use dasr_train::data::{compose_denoiser_input, redraw, whole_views, Alternatives, Batch};
use dasr_train::error_target::box_blur;
use dfdx::prelude::*;

type SA = dasr_nn::architecture::CpuSamplingMap;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    use dasr_nn::architecture::{CpuCascadeKernelDenoiser, CpuDenoiser, CpuKernelDenoiser, CpuKernelSppDenoiser};
    let args: Vec<String> = std::env::args().collect();
    let bytes = std::fs::read(&args[2])?;
    let (_, header) = ::safetensors::SafeTensors::read_metadata(&bytes)?;
    let arch = header.metadata().as_ref().and_then(|m| m.get("architecture").cloned()).unwrap_or_default();
    match arch.as_str() {
        CpuDenoiser::NAME => study::<CpuDenoiser>(&args),
        CpuKernelDenoiser::NAME => study::<CpuKernelDenoiser>(&args),
        CpuCascadeKernelDenoiser::NAME => study::<CpuCascadeKernelDenoiser>(&args),
        CpuKernelSppDenoiser::NAME => study::<CpuKernelSppDenoiser>(&args),
        other => Err(format!("{}: architecture `{other}` is not a CPU denoiser", args[2]).into()),
    }
}

fn study<DA: Architecture>(args: &[String]) -> Result<(), Box<dyn std::error::Error>> {
    dasr_nn::allocator::keep_freed_memory();
    // the denoisers whose input has one channel more take the per-pixel sample count
    let (spp_channel, ch) = (DA::IN == CHANNELS + 1, DA::IN);
    let dataset = Dataset::new(&args[1], DatasetProfile::default_profile())?;
    let val = dataset.load_split(Split::Validation)?;
    let dev = Cpu::default();
    let (d, _) = Denoiser::<DA>::load(std::path::Path::new(&args[2]), &dev)?;
    let base = whole_views(&val, 77);
    let batch_with_seed =
        |s: u64| -> Result<Batch, Box<dyn std::error::Error>> { Ok(Batch::new(&val, redraw(&base, s))?) };
    let b0 = batch_with_seed(0)?;
    let (n, h, w) = (b0.len(), b0.height, b0.width);
    let m = h * w;
    let target: Tensor4 = dev.tensor_from_vec(b0.target_log(), (n, 3, h, w));
    let tv = b0.target_log();
    let denoise = |b: &Batch, add: &[Vec<u32>]| -> Result<(f64, Vec<f32>), Box<dyn std::error::Error>> {
        let input = compose_denoiser_input(&val, b, add, spp_channel, Alternatives::PerLevel)?;
        let y = d.forward_log(dev.tensor_from_vec(input, (n, ch, h, w)), GradientFlow::PARAMS)?;
        let yv = y.as_vec();
        Ok((denoising_loss(y, &target)?.array() as f64, yv))
    };
    let seeds: Vec<u64> = (1..=6).map(|k| k * 0x9E37_79B9).collect();
    let expected = |add: &[Vec<u32>]| -> Result<f64, Box<dyn std::error::Error>> {
        let mut s = 0.0;
        for &k in &seeds {
            s += denoise(&batch_with_seed(k)?, add)?.0;
        }
        Ok(s / seeds.len() as f64)
    };
    let uniform: Vec<Vec<u32>> = vec![vec![3; m]; n];
    let lu = expected(&uniform)?;
    println!("uniform                      {lu:.5}");
    for extra in [0u32, 1, 2, 5, 7, 15] {
        let l = expected(&vec![vec![extra; m]; n])?;
        println!("uniform {:2} spp               {l:.5}", extra + 1);
    }
    if std::env::var("ONLY_UNIFORM").is_ok() {
        return Ok(());
    }

    // error maps from the draw with seed 0: the denoiser's error on the uniform input, and
    // the 1-spp input's, per pixel (relative, log space, channel mean)
    let (_, y0) = denoise(&b0, &uniform)?;
    let init_log = dasr_nn::to_log_space(&b0.initial);
    let err = |pred: &dyn Fn(usize, usize, usize) -> f32| -> Vec<Vec<f32>> {
        (0..n)
            .map(|i| {
                (0..m)
                    .map(|p| {
                        (0..3)
                            .map(|c| (pred(i, c, p) - tv[(i * 3 + c) * m + p]).abs() / (tv[(i * 3 + c) * m + p] + 0.01))
                            .sum::<f32>()
                            / 3.0
                    })
                    .collect()
            })
            .collect()
    };
    let denoiser_error = err(&|i, c, p| y0[(i * 3 + c) * m + p]);
    let input_error = err(&|i, c, p| init_log[(i * CHANNELS + c) * m + p]);
    for (name, e) in [("denoiser error", &denoiser_error), ("1-spp input error", &input_error)] {
        for r in [2usize, 6] {
            for alpha in [0.25f32, 0.5, 1.0] {
                for gamma in [0.5f32, 1.0] {
                    let add: Vec<Vec<u32>> = e
                        .iter()
                        .map(|ei| {
                            let b = box_blur(&ei.iter().map(|v| v.powf(gamma)).collect::<Vec<_>>(), w, h, r);
                            let mean = b.iter().sum::<f32>() / m as f32 + 1e-12;
                            let wts: Vec<f32> = b.iter().map(|v| alpha * v / mean + (1.0 - alpha)).collect();
                            distribute(&wts, 3 * m as u64, None).expect("weights")
                        })
                        .collect();
                    let l = expected(&add)?;
                    println!("{name:18} blur {r} a {alpha:.2} g {gamma:.1}  {l:.5}  ({:+.5} vs uniform)", l - lu);
                }
            }
        }
    }
    // The renderer gradient at free per-pixel logits, averaged over draws other than the
    // ones the losses are measured on; each estimator computed by hand from dL/dI through
    // Eq. 1's softmax (`paper` is what `renderer_gradient` and `sampling_map` compute).
    let cfg = SamplingMapConfig::default();
    let conv = b0.reference.clone();
    let names = ["paper", "log", "clip"];
    // mean over draws of each estimator's dL/dx at logits x
    let gradients = |x: &[f32]| -> Result<Vec<Vec<f32>>, Box<dyn std::error::Error>> {
        let map = normalise_logits(x, [n, h, w], &cfg)?;
        let add: Vec<Vec<u32>> = (0..n).map(|i| map.image(i).to_vec()).collect();
        let mut out = vec![vec![0.0f32; n * m]; names.len()];
        let draws = 8u64;
        for k in 0..draws {
            let b = batch_with_seed(0xABCD + k * 7919)?;
            let input = compose_denoiser_input(&val, &b, &add, spp_channel, Alternatives::PerLevel)?;
            let it: Tensor4 = dev.tensor_from_vec(input.clone(), (n, ch, h, w));
            let y = d.forward_log(it.leaky_trace(), GradientFlow::INPUT)?;
            let gi = denoising_loss(y, &target)?.backward().get(&it).as_vec();
            for (e, out_e) in out.iter_mut().enumerate() {
                for i in 0..n {
                    // dL/ds per pixel
                    let g: Vec<f64> = (0..m)
                        .map(|p| {
                            let s = (1 + add[i][p]) as f64;
                            (0..3)
                                .map(|c| {
                                    let o = (i * ch + c) * m + p;
                                    let (is, inf) = (input[o] as f64, conv[(i * 3 + c) * m + p] as f64);
                                    let dl = gi[o] as f64;
                                    match e {
                                        0 => dl * (inf - is) / s,
                                        1 => dl * (1.0 + is) * ((1.0 + inf).ln() - (1.0 + is.max(0.0)).ln()) / s,
                                        _ => dl * (inf - is.min(2.0 * inf)) / s,
                                    }
                                })
                                .sum::<f64>()
                        })
                        .collect();
                    // through Eq. 1: dL/dx_j = B p_j (g_j - sum p g)
                    let xi = &x[i * m..(i + 1) * m];
                    let mx = xi.iter().fold(f32::MIN, |a, &v| a.max(v)) as f64;
                    let ex: Vec<f64> = xi.iter().map(|&v| (v as f64 - mx).exp()).collect();
                    let z: f64 = ex.iter().sum();
                    let mean: f64 = (0..m).map(|j| ex[j] / z * g[j]).sum();
                    for j in 0..m {
                        out_e[i * m + j] += (3.0 * m as f64 * ex[j] / z * (g[j] - mean) / draws as f64) as f32;
                    }
                }
            }
        }
        Ok(out)
    };
    let g0 = gradients(&vec![0.0; n * m])?;
    let gsum = &g0[0];
    let u: Vec<f32> = (0..n)
        .flat_map(|i| {
            let gi = box_blur(&g0[0][i * m..(i + 1) * m], w, h, 2);
            let sd = (gi.iter().map(|v| v * v).sum::<f32>() / m as f32).sqrt().max(1e-30);
            gi.into_iter().map(move |v| -v / sd)
        })
        .collect();
    println!("    t     loss  vs uniform   slope: paper        log       clip");
    for t in [0.0f32, 0.125, 0.25, 0.375, 0.5, 0.75, 1.0] {
        let x: Vec<f32> = u.iter().map(|v| t * v).collect();
        let map = normalise_logits(&x, [n, h, w], &cfg)?;
        let add: Vec<Vec<u32>> = (0..n).map(|i| map.image(i).to_vec()).collect();
        let l = expected(&add)?;
        let g = gradients(&x)?;
        let slopes: Vec<f64> = g.iter().map(|ge| ge.iter().zip(&u).map(|(a, b)| *a as f64 * *b as f64).sum()).collect();
        println!("{t:5.3} {l:8.5} {:+10.5}   {:+10.3e} {:+10.3e} {:+10.3e}", l - lu, slopes[0], slopes[1], slopes[2]);
    }
    for i in 0..n {
        let gi = &gsum[i * m..(i + 1) * m];
        let e = box_blur(&denoiser_error[i], w, h, 2);
        let corr = |a: &[f32], b: &[f32]| -> f32 {
            let (ma, mb) = (a.iter().sum::<f32>() / m as f32, b.iter().sum::<f32>() / m as f32);
            let cov: f32 = a.iter().zip(b).map(|(x, y)| (x - ma) * (y - mb)).sum();
            let va: f32 = a.iter().map(|x| (x - ma).powi(2)).sum();
            let vb: f32 = b.iter().map(|y| (y - mb).powi(2)).sum();
            cov / (va * vb).sqrt().max(1e-30)
        };
        let neg: Vec<f32> = gi.iter().map(|v| -v).collect();
        println!(
            "view {i}: corr(-grad, denoiser error) raw {:+.3}, both blurred {:+.3}",
            corr(&neg, &e),
            corr(&box_blur(&neg, w, h, 2), &e)
        );
    }
    for r in [0usize, 2, 6] {
        for eta in [0.25f32, 0.5, 1.0, 2.0] {
            let add: Vec<Vec<u32>> = (0..n)
                .map(|i| {
                    let gi = box_blur(&gsum[i * m..(i + 1) * m], w, h, r);
                    let sd = (gi.iter().map(|v| v * v).sum::<f32>() / m as f32).sqrt().max(1e-30);
                    let x: Vec<f32> = gi.iter().map(|v| -eta * v / sd).collect();
                    normalise_logits(&x, [1, h, w], &cfg).expect("map").additional
                })
                .collect();
            let l = expected(&add)?;
            println!("against the mean gradient, blur {r}, step {eta:.2} sd: {l:.5} ({:+.5} vs uniform)", l - lu);
        }
    }
    if let Some(path) = args.get(3) {
        let (s, _) = SamplingMapNetwork::<SA>::load(std::path::Path::new(path), &dev)?;
        let x: Tensor4 = dev.tensor_from_vec(b0.initial.clone(), (n, CHANNELS, h, w));
        let map = s.sampling_map(&x, &SamplingMapConfig::default())?;
        let add: Vec<Vec<u32>> = (0..n).map(|i| map.image(i).to_vec()).collect();
        let l = expected(&add)?;
        println!("sampling network {path}: {l:.5} ({:+.5} vs uniform)", l - lu);
    }
    Ok(())
}
