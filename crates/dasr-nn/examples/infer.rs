//! Inference timing of the paper denoiser on one 256x256 image (wall and CPU time).
use dasr_nn::prelude::*;
use dfdx::prelude::*;
#[path = "support/cpu_time.rs"]
mod cpu_time;
use cpu_time::cpu_ns;
fn main() {
    dasr_nn::allocator::keep_freed_memory();
    let dev = Cpu::default();
    let net = Denoiser::<PaperDenoiser>::new(&dev, 1, InputNormalisation::default()).unwrap();
    let x: Tensor4 = dev.tensor_from_vec(vec![0.5; 11 * 256 * 256], (1, 11, 256, 256));
    for _ in 0..6 {
        let t = std::time::Instant::now();
        let c = cpu_ns();
        let _ = net.denoise(&x).unwrap();
        println!("{:.1} ms wall, {:.1} ms cpu", t.elapsed().as_secs_f64() * 1e3, (cpu_ns() - c) as f64 / 1e6);
    }
}
