//! Training-step timing of the paper U-Net (wall and CPU time): `stepbench [size]`.
use dasr_nn::architecture::*;
use dasr_nn::unet::*;
use dfdx::prelude::*;
use std::time::Instant;
#[path = "support/cpu_time.rs"]
mod cpu_time;
use cpu_time::cpu_ns;
fn main() {
    let size: usize = std::env::args().nth(1).map(|s| s.parse().unwrap()).unwrap_or(64);
    if std::env::var_os("NO_MALLOPT").is_none() {
        dasr_nn::allocator::keep_freed_memory();
    }
    let dev = Cpu::default();
    let mut net = UNet::<PaperDenoiser>::new(&dev, 1).unwrap();
    let mut opt = dfdx::optim::Adam::new(&net, Default::default());
    let x: Tensor<(usize, usize, usize, usize), f32, Cpu> = dev.sample_normal_like(&(6, 11, size, size));
    let t: Tensor<(usize, usize, usize, usize), f32, Cpu> = dev.sample_normal_like(&(6, 3, size, size));
    let mut grads = net.alloc_grads();
    let mut best = f64::MAX;
    for i in 0..8 {
        let t0 = Instant::now();
        let c0 = cpu_ns();
        let y = net.forward(x.clone().traced(grads), GradientFlow::PARAMS).unwrap();
        let t1 = t0.elapsed().as_secs_f64();
        let c1 = cpu_ns();
        let loss = mse_loss(y, t.clone());
        grads = loss.backward();
        let t2 = t0.elapsed().as_secs_f64();
        let c2 = cpu_ns();
        opt.update(&mut net, &grads).unwrap();
        net.zero_grads(&mut grads);
        let e = t0.elapsed().as_secs_f64();
        let c3 = cpu_ns();
        println!(
            "step {i}: fwd {:.1} ms, +bwd {:.1} ms, total {:.1} ms; cpu fwd {:.1} bwd {:.1} adam {:.1}",
            t1 * 1e3,
            t2 * 1e3,
            e * 1e3,
            (c1 - c0) as f64 / 1e6,
            (c2 - c1) as f64 / 1e6,
            (c3 - c2) as f64 / 1e6
        );
        best = best.min(e);
    }
    println!("best step {:.1} ms", best * 1e3);
    let xi: Tensor<(usize, usize, usize, usize), f32, Cpu> = dev.sample_normal_like(&(1, 11, 256, 256));
    let mut bi = f64::MAX;
    for _ in 0..5 {
        let t0 = Instant::now();
        let _ = net.forward(xi.clone(), GradientFlow::PARAMS).unwrap();
        bi = bi.min(t0.elapsed().as_secs_f64());
    }
    println!("infer 256x256 {:.1} ms", bi * 1e3);
}
