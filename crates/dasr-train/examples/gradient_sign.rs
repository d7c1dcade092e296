//! Does a step against the sampling-map gradient lower the loss? Logits are free
//! variables (starting at zero: the uniform map); the loss goes through Eq. 1, the
//! renderer gradient (simulator composition) and a trained denoiser. Prints the loss at
//! x, at x - eta g and at x + eta g for a few validation batches.
//!
//! ```text
//! cargo run --release -p dasr-train --example gradient_sign -- data runs/default/stage1-denoiser.safetensors
//! ```

use dasr_nn::prelude::*;
use dasr_simulator::dataset::{Dataset, DatasetProfile, Split};
use dasr_simulator::CHANNELS;
use dasr_train::data::{compose_batch, draw_patches, step_rng, Batch};
use dfdx::prelude::*;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().collect();
    let dataset = Dataset::new(&args[1], DatasetProfile::default_profile())?;
    let views = dataset.load_split(Split::Validation)?;
    let dev = Cpu::default();
    let (d, _) = Denoiser::<CpuDenoiser>::load(std::path::Path::new(&args[2]), &dev)?;
    let cfg = SamplingMapConfig { average_samples: 3.0, cap: Some(63) };
    let (n, side) = (4usize, 64usize);
    let m = side * side;
    for b in 0..4u64 {
        let mut rng = step_rng(9, 0, b);
        let batch = Batch::new(&views, draw_patches(&mut rng, &views, side as u32, n)?)?;
        let conv: Tensor4 = dev.tensor_from_vec(batch.reference.clone(), (n, 3, side, side));
        let target: Tensor4 = dev.tensor_from_vec(batch.target_log(), (n, 3, side, side));
        let loss_at = |x: &[f32], grad: bool| -> Result<(f64, Vec<f32>), Box<dyn std::error::Error>> {
            let xt: Tensor4 = dev.tensor_from_vec(x.to_vec(), (n, 1, side, side));
            let traced = xt.leaky_trace();
            let (map, samples) = sampling_map(traced, &cfg)?;
            let mut r = |total: &[u32]| -> Vec<f32> {
                let add: Vec<Vec<u32>> = (0..n)
                    .map(|i| {
                        batch.network_map_to_view(
                            i,
                            &total[i * m..(i + 1) * m].iter().map(|&t| t - 1).collect::<Vec<_>>(),
                        )
                    })
                    .collect();
                compose_batch(&views, &batch, &add).expect("compose")
            };
            let img = renderer_gradient(samples, &map, &conv, CHANNELS, &mut r)?;
            let y = d.forward_log(img, GradientFlow::INPUT)?;
            let l = denoising_loss(y, &target)?;
            let v = l.array() as f64;
            let g = if grad { l.backward().get(&xt).as_vec() } else { Vec::new() };
            Ok((v, g))
        };
        let x = vec![0.0f32; n * m];
        let (l0, g) = loss_at(&x, true)?;
        let gmax = g.iter().fold(0.0f32, |a, v| a.max(v.abs())).max(1e-30);
        for eta in [0.25f32, 1.0] {
            let minus: Vec<f32> = x.iter().zip(&g).map(|(a, b)| a - eta * b / gmax).collect();
            let plus: Vec<f32> = x.iter().zip(&g).map(|(a, b)| a + eta * b / gmax).collect();
            let (lm, _) = loss_at(&minus, false)?;
            let (lp, _) = loss_at(&plus, false)?;
            println!("batch {b} step {eta}: L(x) {l0:.5}  L(x - eta g) {lm:.5}  L(x + eta g) {lp:.5}");
        }
    }
    Ok(())
}
