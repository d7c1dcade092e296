//! Tunes the baselines' settings on the validation views: for every variance and SURE
//! setting of a grid, the loss of one fixed denoiser (the stage-1 denoiser, trained on
//! random maps, so it favours no strategy) on inputs composed with that strategy's maps,
//! averaged over several draws of the simulator's alternatives; uniform beside them.
//!
//! ```text
//! cargo run --release -p dasr-train --example baseline_tuning -- data runs/default/stage1-denoiser.safetensors
//! ```

use dasr_baselines::{BilateralParams, SamplingStrategy, SureConfig, VarianceConfig};
use dasr_nn::prelude::*;
use dasr_simulator::dataset::{Dataset, DatasetProfile, Split};
use dasr_simulator::CHANNELS;
use dasr_train::data::{compose_batch, initial_render, redraw, whole_views, Batch};
use dfdx::prelude::*;

type DA = dasr_nn::architecture::CpuDenoiser;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().collect();
    dasr_nn::allocator::keep_freed_memory();
    let dataset = Dataset::new(&args[1], DatasetProfile::default_profile())?;
    let val = dataset.load_split(Split::Validation)?;
    let dev = Cpu::default();
    let (d, _) = Denoiser::<DA>::load(std::path::Path::new(&args[2]), &dev)?;
    let batches: Vec<Batch> = (1..=4u64)
        .map(|k| Batch::new(&val, redraw(&whole_views(&val, 91), k * 0x9E37_79B9)))
        .collect::<Result<_, _>>()?;
    let (n, h, w) = (batches[0].len(), batches[0].height, batches[0].width);
    let target: Tensor4 = dev.tensor_from_vec(batches[0].target_log(), (n, 3, h, w));
    let inputs: Vec<_> = val.iter().map(|v| initial_render(v, 0)).collect::<Result<_, _>>()?;
    let loss_of = |strategy: &SamplingStrategy| -> Result<(f64, u32), Box<dyn std::error::Error>> {
        let maps: Vec<Vec<u32>> = inputs.iter().map(|i| strategy.map(i, 3, None)).collect::<Result<_, _>>()?;
        let peak = maps.iter().flatten().copied().max().unwrap_or(0);
        let mut total = 0.0;
        for b in &batches {
            let x = compose_batch(&val, b, &maps)?;
            let y = d.forward_log(dev.tensor_from_vec(x, (n, CHANNELS, h, w)), GradientFlow::PARAMS)?;
            total += denoising_loss(y, &target)?.array() as f64;
        }
        Ok((total / batches.len() as f64, peak))
    };
    let (lu, _) = loss_of(&SamplingStrategy::Uniform)?;
    println!("uniform: {lu:.5}");
    for relative in [false, true] {
        for per_channel in [false, true] {
            let (l, peak) = loss_of(&SamplingStrategy::Variance(VarianceConfig { relative, per_channel }))?;
            println!(
                "variance relative {relative:5} per_channel {per_channel:5}: {l:.5} ({:+.5} vs uniform), peak {peak}",
                l - lu
            );
        }
    }
    for sigmas in [vec![1.0f32, 2.0, 4.0], vec![0.5, 1.0, 2.0], vec![1.0, 2.0, 4.0, 8.0]] {
        for smooth in [1.0f32, 2.0, 4.0] {
            for feature_scale in [0.5f32, 1.0, 2.0] {
                let f = BilateralParams::spatial(0.0);
                let features = BilateralParams {
                    sigma_spatial: 0.0,
                    sigma_albedo: f.sigma_albedo * feature_scale,
                    sigma_normal: f.sigma_normal * feature_scale,
                    sigma_depth: f.sigma_depth * feature_scale,
                };
                let smoothing = BilateralParams { sigma_spatial: smooth, ..features };
                let cfg = SureConfig { spatial_sigmas: sigmas.clone(), features, smoothing };
                let (l, peak) = loss_of(&SamplingStrategy::Sure(cfg))?;
                println!(
                    "sure sigmas {sigmas:?} smoothing {smooth} features x{feature_scale}: {l:.5} ({:+.5} vs uniform), peak {peak}",
                    l - lu
                );
            }
        }
    }
    Ok(())
}
