//! Inference timing of a denoiser on one 256x256 image (wall and CPU time): the paper's, or
//! with `kernel` as the first argument the kernel-predicting CPU denoiser (e.g. under `perf`).
use dasr_nn::prelude::*;
use dfdx::prelude::*;
#[path = "support/cpu_time.rs"]
mod cpu_time;
use cpu_time::cpu_ns;
fn main() {
    dasr_nn::allocator::keep_freed_memory();
    let dev = Cpu::default();
    let x: Tensor4 = dev.tensor_from_vec(vec![0.5; 11 * 256 * 256], (1, 11, 256, 256));
    let kernel = std::env::args().nth(1).as_deref() == Some("kernel");
    let paper = Denoiser::<PaperDenoiser>::new(&dev, 1, InputNormalisation::default()).unwrap();
    let cpu_kernel = Denoiser::<CpuKernelDenoiser>::new(&dev, 1, InputNormalisation::default()).unwrap();
    for _ in 0..6 {
        let t = std::time::Instant::now();
        let c = cpu_ns();
        let _ = if kernel { cpu_kernel.denoise(&x) } else { paper.denoise(&x) }.unwrap();
        println!("{:.1} ms wall, {:.1} ms cpu", t.elapsed().as_secs_f64() * 1e3, (cpu_ns() - c) as f64 / 1e6);
    }
}
