//! Inference timing on one 256x256 image (wall and CPU time): the paper's denoiser, or with
//! `kernel` as the first argument the kernel-predicting CPU denoiser, or with `both` the
//! shipped pair (CPU sampling-map network, then the kernel-predicting denoiser), e.g. under
//! `perf record`.
use dasr_nn::prelude::*;
use dasr_nn::unet::GradientFlow;
use dasr_nn::CpuKernelDenoiser;
use dfdx::prelude::*;
#[path = "support/cpu_time.rs"]
mod cpu_time;
use cpu_time::cpu_ns;
fn main() {
    dasr_nn::allocator::keep_freed_memory();
    let dev = Cpu::default();
    // a deterministic, varied input (a constant one would hide indexing errors)
    let v: Vec<f32> =
        (0..11 * 256 * 256u32).map(|i| (i.wrapping_mul(2654435761) >> 8) as f32 / (1u32 << 24) as f32).collect();
    let x: Tensor4 = dev.tensor_from_vec(v, (1, 11, 256, 256));
    let mode = std::env::args().nth(1).unwrap_or_default();
    let reps: usize = std::env::args().nth(2).and_then(|s| s.parse().ok()).unwrap_or(6);
    let paper = Denoiser::<PaperDenoiser>::new(&dev, 1, InputNormalisation::default()).unwrap();
    let cpu_kernel = Denoiser::<CpuKernelDenoiser>::new(&dev, 1, InputNormalisation::default()).unwrap();
    let map = SamplingMapNetwork::<CpuSamplingMap>::new(&dev, 2, InputNormalisation::default()).unwrap();
    for _ in 0..reps {
        let t = std::time::Instant::now();
        let c = cpu_ns();
        match mode.as_str() {
            "kernel" => {
                let y = cpu_kernel.denoise(&x).unwrap().as_vec();
                println!("checksum {:.9e}", y.iter().map(|&v| v as f64).sum::<f64>());
            }
            "both" => {
                let l = map.logits(x.clone(), GradientFlow::PARAMS).unwrap().as_vec();
                drop(cpu_kernel.denoise(&x).unwrap());
                println!("logits checksum {:.9e}", l.iter().map(|&v| (v as f64).abs()).sum::<f64>());
            }
            _ => drop(paper.denoise(&x).unwrap()),
        }
        println!("{:.1} ms wall, {:.1} ms cpu", t.elapsed().as_secs_f64() * 1e3, (cpu_ns() - c) as f64 / 1e6);
    }
}
