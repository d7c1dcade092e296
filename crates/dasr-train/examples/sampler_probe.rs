//! Stage 2 in isolation, with its diagnostics: trains a fresh sampling network through a
//! fixed denoiser and reports, every `every` steps, the spread of its logits and maps on
//! the validation views and the validation loss with its map beside the loss with the
//! uniform map (same alternatives, so the difference is the map's alone).
//!
//! ```text
//! cargo run --release -p dasr-train --example sampler_probe -- \
//!     data runs/default/stage1-denoiser.safetensors [lr] [iterations] [patch] [every]
//! ```
//!
//! Environment: `BATCH` (default 6), `INIT_SCALE` (the output layer's initial weights,
//! as a multiple of its He initialisation; default 0 = the uniform sampler), `SIGMA` (the
//! logits' blur, default `LOGIT_SMOOTHING`), `LAMBDA` (the logit penalty, default 0) and
//! `CLIP` (the firefly ratio of `renderer_gradient_clipped`, default none: the paper's).

use dasr_nn::prelude::*;
use dasr_nn::unet::UNet;
use dasr_simulator::dataset::{Dataset, DatasetProfile, Split};
use dasr_simulator::CHANNELS;
use dasr_train::adam::{Adam, AdamConfig};
use dasr_train::data::{compose_batch, draw_patches, step_rng, whole_views, Batch};
use dasr_train::trainer::normalisation_of;
use dfdx::prelude::*;

type SA = dasr_nn::architecture::CpuSamplingMap;
type DA = dasr_nn::architecture::CpuDenoiser;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().collect();
    let arg = |i: usize, d: f64| args.get(i).map(|s| s.parse::<f64>()).transpose().map(|v| v.unwrap_or(d));
    let lr = arg(3, 1e-3)?;
    let iterations = arg(4, 400.0)? as u64;
    let patch = arg(5, 64.0)? as u32;
    let every = arg(6, 50.0)? as u64;
    let batch_size: usize = std::env::var("BATCH").ok().map(|s| s.parse()).transpose()?.unwrap_or(6);
    let sigma: f32 =
        std::env::var("SIGMA").ok().map(|s| s.parse()).transpose()?.unwrap_or(dasr_nn::networks::LOGIT_SMOOTHING);
    let clip: f32 = std::env::var("CLIP").ok().map(|s| s.parse()).transpose()?.unwrap_or(f32::INFINITY);
    let lambda: f32 = std::env::var("LAMBDA").ok().map(|s| s.parse()).transpose()?.unwrap_or(0.0);
    let init_scale: f32 = std::env::var("INIT_SCALE").ok().map(|s| s.parse()).transpose()?.unwrap_or(0.0);
    dasr_nn::allocator::keep_freed_memory();
    let dataset = Dataset::new(&args[1], DatasetProfile::default_profile())?;
    let train = dataset.load_split(Split::Train)?;
    let val = dataset.load_split(Split::Validation)?;
    let dev = Cpu::default();
    let (d, _) = Denoiser::<DA>::load(std::path::Path::new(&args[2]), &dev)?;
    let norm = normalisation_of(&train)?;
    let cfg = SamplingMapConfig { average_samples: 3.0, cap: None };

    let mut params = UNet::<SA>::new(&dev, 2018 ^ 0x5A)?.params.as_vec();
    let out = UNet::<SA>::layers().pop().expect("output layer");
    for v in &mut params[out.weight_offset..out.weight_offset + out.weight_len()] {
        *v *= init_scale;
    }
    params[out.bias_offset..out.bias_offset + out.cout].fill(0.0);
    let mut adam = Adam::new(params.len(), AdamConfig::with_lr(lr));

    let vbatch = Batch::new(&val, whole_views(&val, 2018 ^ 0x7A11))?;
    let (vn, vh, vw) = (vbatch.len(), vbatch.height, vbatch.width);
    let vx: Tensor4 = dev.tensor_from_vec(vbatch.initial.clone(), (vn, CHANNELS, vh, vw));
    let vt: Tensor4 = dev.tensor_from_vec(vbatch.target_log(), (vn, 3, vh, vw));
    let val_loss = |add: &[Vec<u32>]| -> Result<f64, Box<dyn std::error::Error>> {
        let input = compose_batch(&val, &vbatch, add)?;
        let y = d.forward_log(dev.tensor_from_vec(input, (vn, CHANNELS, vh, vw)), GradientFlow::PARAMS)?;
        Ok(denoising_loss(y, &vt)?.array() as f64)
    };
    let uniform: Vec<Vec<u32>> = (0..vn).map(|_| vec![3u32; vh * vw]).collect();
    let l_uniform = val_loss(&uniform)?;
    println!("uniform map: validation loss {l_uniform:.5}");
    println!("iter  train_loss  val_loss  val-uniform  logit_std  logit_min  logit_max  map_max  frac0  grad_snr");

    let (mut window, mut count) = (0.0, 0usize);
    let mut grad_mean = vec![0.0f64; params.len()];
    let mut grad_sq = vec![0.0f64; params.len()];
    for it in 0..=iterations {
        if it % every == 0 {
            let s = SamplingMapNetwork::<SA> {
                unet: UNet::from_params(&dev, params.clone())?,
                normalisation: norm.clone(),
            };
            let logits = s.logits_smoothed(vx.clone(), GradientFlow::PARAMS, sigma)?.as_vec();
            let map = normalise_logits(&logits, [vn, vh, vw], &cfg)?;
            let add: Vec<Vec<u32>> = (0..vn).map(|i| vbatch.network_map_to_view(i, map.image(i))).collect();
            let l = val_loss(&add)?;
            let mean = logits.iter().map(|&v| v as f64).sum::<f64>() / logits.len() as f64;
            let std = (logits.iter().map(|&v| (v as f64 - mean).powi(2)).sum::<f64>() / logits.len() as f64).sqrt();
            let (mn, mx) = logits.iter().fold((f32::MAX, f32::MIN), |(a, b), &v| (a.min(v), b.max(v)));
            let map_max = map.additional.iter().max().copied().unwrap_or(0);
            let frac0 = map.additional.iter().filter(|&&v| v == 0).count() as f64 / map.additional.len() as f64;
            // signal-to-noise of the gradient over the last window: |mean| / rms, averaged
            let snr = if count > 1 {
                let k = count as f64;
                grad_mean.iter().zip(&grad_sq).map(|(m, q)| (m / k).abs() / ((q / k).sqrt() + 1e-30)).sum::<f64>()
                    / params.len() as f64
            } else {
                f64::NAN
            };
            println!(
                "{it:5} {:11.5} {l:9.5} {:12.5} {std:10.4} {mn:10.3} {mx:10.3} {map_max:8} {frac0:6.3} {snr:9.4}",
                if count > 0 { window / count as f64 } else { f64::NAN },
                l - l_uniform
            );
            window = 0.0;
            count = 0;
            grad_mean.fill(0.0);
            grad_sq.fill(0.0);
        }
        if it == iterations {
            break;
        }
        let mut rng = step_rng(2018, 2, it);
        let batch = Batch::new(&train, draw_patches(&mut rng, &train, patch, batch_size)?)?;
        let (n, h, w) = (batch.len(), batch.height, batch.width);
        let m = h * w;
        let s =
            SamplingMapNetwork::<SA> { unet: UNet::from_params(&dev, params.clone())?, normalisation: norm.clone() };
        let x: Tensor4 = dev.tensor_from_vec(batch.initial.clone(), (n, CHANNELS, h, w));
        let conv: Tensor4 = dev.tensor_from_vec(batch.reference.clone(), (n, 3, h, w));
        let target: Tensor4 = dev.tensor_from_vec(batch.target_log(), (n, 3, h, w));
        let grads = s.unet.alloc_grads();
        let logits = s.logits_smoothed(x.traced(grads), GradientFlow::PARAMS, sigma)?;
        let penalty = logits.with_empty_tape().square().mean() * lambda;
        let (map, samples) = sampling_map(logits, &cfg)?;
        let mut r = |total: &[u32]| -> Vec<f32> {
            let add: Vec<Vec<u32>> = (0..n)
                .map(|i| {
                    batch.network_map_to_view(i, &total[i * m..(i + 1) * m].iter().map(|&t| t - 1).collect::<Vec<_>>())
                })
                .collect();
            compose_batch(&train, &batch, &add).expect("compose")
        };
        let img = renderer_gradient_clipped(samples, &map, &conv, CHANNELS, &mut r, clip)?;
        let y = d.forward_log(img, GradientFlow::INPUT)?;
        let loss = denoising_loss(y, &target)? + penalty;
        let v = loss.array() as f64;
        let g = loss.backward().get(&s.unet.params).as_vec();
        if v.is_finite() && g.iter().all(|x| x.is_finite()) {
            for (i, &gi) in g.iter().enumerate() {
                grad_mean[i] += gi as f64;
                grad_sq[i] += (gi as f64).powi(2);
            }
            adam.step(&mut params, &g);
            window += v;
            count += 1;
        }
    }
    Ok(())
}
