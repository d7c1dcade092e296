//! Overfits the stage-1 denoiser to one fixed batch: a check that the network and its
//! gradients can fit at all (the loss must fall far below that of the noisy input).
//!
//! ```text
//! cargo run --release -p dasr-train --example overfit -- [data-root] [lr] [steps]
//! ```

use dasr_nn::prelude::*;
use dasr_simulator::dataset::{Dataset, DatasetProfile, Split};
use dasr_train::adam::{Adam, AdamConfig};
use dasr_train::data::{compose_batch, draw_patches, step_rng, Batch};
use dfdx::prelude::*;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().collect();
    let root = args.get(1).map(String::as_str).unwrap_or("data");
    let lr: f64 = args.get(2).map(|s| s.parse()).transpose()?.unwrap_or(1e-3);
    let steps: usize = args.get(3).map(|s| s.parse()).transpose()?.unwrap_or(200);
    let dataset = Dataset::new(root, DatasetProfile::default_profile())?;
    let plan = dataset.profile.plan();
    let views = plan
        .iter()
        .filter(|v| v.split == Split::Train)
        .take(std::env::var("VIEWS").ok().and_then(|v| v.parse().ok()).unwrap_or(6))
        .map(|v| dataset.load_view(v))
        .collect::<Result<Vec<_>, _>>()?;
    let norm = dasr_train::trainer::normalisation_of(&views)?;
    let mut rng = step_rng(1, 0, 0);
    let batch = Batch::new(&views, draw_patches(&mut rng, &views, 64, 6)?)?;
    let add = vec![vec![3u32; 64 * 64]; 6];
    let input = compose_batch(&views, &batch, &add)?;
    let dev = Cpu::default();
    let x: Tensor4 = dev.tensor_from_vec(input.clone(), (6, 11, 64, 64));
    let t: Tensor4 = dev.tensor_from_vec(batch.target_log(), (6, 3, 64, 64));
    let m = 64 * 64;
    let mut noisy = Vec::new();
    for i in 0..6 {
        noisy.extend(to_log_space(&input[i * 11 * m..i * 11 * m + 3 * m]));
    }
    println!("noisy input loss {:.5}", dasr_nn::loss::loss_and_gradient(&noisy, &t.as_vec(), [6, 3, 64, 64]).0);
    let mut d = Denoiser::<CpuDenoiser>::new(&dev, 1, norm)?;
    let mut adam = Adam::new(UNet::<CpuDenoiser>::num_params(), AdamConfig::with_lr(lr));
    let fresh = args.get(4).map(String::as_str);
    let mut x = x;
    let mut t = t;
    for s in 0..steps {
        if let Some(mode) = fresh {
            let mut rng = step_rng(7, 0, s as u64);
            let mut draws = draw_patches(&mut rng, &views, 64, 6)?;
            if mode == "plain" {
                for d in &mut draws {
                    d.transform = dasr_train::Dihedral::IDENTITY;
                }
            }
            let b = Batch::new(&views, draws)?;
            let maps: Vec<Vec<u32>> = if mode == "random" {
                (0..6).map(|_| dasr_train::data::random_map(&mut rng, 64, 64, 8, 3.0, 63)).collect::<Result<_, _>>()?
            } else {
                add.clone()
            };
            x = dev.tensor_from_vec(compose_batch(&views, &b, &maps)?, (6, 11, 64, 64));
            t = dev.tensor_from_vec(b.target_log(), (6, 3, 64, 64));
        }
        let grads = d.unet.alloc_grads();
        let y = d.forward_log(x.clone().traced(grads), GradientFlow::PARAMS)?;
        let loss = denoising_loss(y, &t)?;
        let v = loss.array();
        let g = loss.backward().get(&d.unet.params).as_vec();
        let mut p = d.unet.params.as_vec();
        adam.step(&mut p, &g);
        d.unet.params.copy_from(&p);
        if s % 20 == 0 || s + 1 == steps {
            let gn = g.iter().map(|v| v * v).sum::<f32>().sqrt();
            println!("step {s:4} loss {v:.5} |grad| {gn:.3e}");
        }
    }
    Ok(())
}
