//! The training loss of trivial "denoisers" on the validation views — the noisy input
//! itself and a 3x3 box blur of it — at 1 + 3 uniform spp: the numbers a trained
//! denoiser's validation loss must beat.
//!
//! ```text
//! cargo run --release -p dasr-train --example loss_floor -- [data-root]
//! ```

use dasr_simulator::dataset::{Dataset, DatasetProfile, Split};
use dasr_simulator::{Overflow, Region, RenderSimulator};
use rand::SeedableRng;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let root = std::env::args().nth(1).unwrap_or_else(|| "data".into());
    // optionally a run's checkpoint: its live denoiser is scored too
    let net = match std::env::args().nth(2) {
        Some(p) => {
            let (state, nets) = dasr_train::checkpoint::load(std::path::Path::new(&p))?;
            let params = nets.into_iter().find(|n| n.name == "denoiser").ok_or("no denoiser in checkpoint")?.params;
            let dev = dfdx::prelude::Cpu::default();
            Some(dasr_nn::Denoiser::<dasr_nn::CpuDenoiser> {
                unet: dasr_nn::UNet::from_params(&dev, params)?,
                normalisation: state.normalisation,
            })
        }
        None => None,
    };
    let mut network = 0.0;
    let dataset = Dataset::new(root, DatasetProfile::default_profile())?;
    let views = dataset.load_split(Split::Validation)?;
    let (mut identity, mut blur) = (0.0, 0.0);
    for v in &views {
        let (w, h) = (v.manifest.width as usize, v.manifest.height as usize);
        let sim = RenderSimulator::new(v);
        let region = Region::full(w as u32, h as u32);
        let mut rng = rand_pcg::Pcg64::seed_from_u64(1);
        let img = sim.compose_adaptive(0, &vec![3; w * h], region, &mut rng, Overflow::Error)?.image;
        let reference = sim.reference(region)?;
        let m = w * h;
        let target = dasr_nn::to_log_space(&reference.data[..3 * m]);
        let noisy = dasr_nn::to_log_space(&img.data[..3 * m]);
        identity += dasr_nn::loss::loss_and_gradient(&noisy, &target, [1, 3, h, w]).0;
        let mut b = noisy.clone();
        for c in 0..3 {
            for y in 0..h {
                for x in 0..w {
                    let (mut s, mut n) = (0.0, 0.0);
                    for dy in -1i32..=1 {
                        for dx in -1i32..=1 {
                            let (xx, yy) = (x as i32 + dx, y as i32 + dy);
                            if xx >= 0 && yy >= 0 && (xx as usize) < w && (yy as usize) < h {
                                s += noisy[c * m + yy as usize * w + xx as usize];
                                n += 1.0;
                            }
                        }
                    }
                    b[c * m + y * w + x] = s / n;
                }
            }
        }
        let lb = dasr_nn::loss::loss_and_gradient(&b, &target, [1, 3, h, w]).0;
        blur += lb;
        let ln = dasr_nn::loss::loss_and_gradient(&noisy, &target, [1, 3, h, w]).0;
        let mut line = format!("{}: noisy {ln:.4} blur {lb:.4}", v.manifest.view);
        if let Some(d) = &net {
            use dfdx::prelude::*;
            let dev = Cpu::default();
            let x: dasr_nn::Tensor4 = dev.tensor_from_vec(img.data.clone(), (1, 11, h, w));
            let y = d.forward_log(x, dasr_nn::GradientFlow::PARAMS)?.as_vec();
            let l = dasr_nn::loss::loss_and_gradient(&y, &target, [1, 3, h, w]).0;
            if let Ok(dir) = std::env::var("DUMP") {
                // raw little-endian f32 planes (log space): network, noisy, target
                let name = v.manifest.view.replace('/', "_");
                for (tag, data) in [("net", &y), ("noisy", &noisy), ("ref", &target)] {
                    let bytes: Vec<u8> = data.iter().flat_map(|v| v.to_le_bytes()).collect();
                    std::fs::write(format!("{dir}/{name}-{tag}.f32"), bytes)?;
                }
            }
            network += l;
            line += &format!(" network {l:.4}");
        }
        println!("{line}");
    }
    let n = views.len() as f64;
    println!(
        "validation loss at 1 + 3 uniform spp: noisy input {:.5}, 3x3 box blur {:.5}, network {:.5}",
        identity / n,
        blur / n,
        network / n
    );
    Ok(())
}
