//! Memory over many training steps: prints the resident set size every 250 steps.
//! `cargo run --release -p dasr-nn --example memory -- [steps] [size]`
use dasr_nn::prelude::*;
use dfdx::prelude::*;

fn rss_mib() -> f64 {
    let s = std::fs::read_to_string("/proc/self/statm").unwrap_or_default();
    let pages: f64 = s.split_whitespace().nth(1).and_then(|v| v.parse().ok()).unwrap_or(0.0);
    pages * 4096.0 / (1 << 20) as f64
}

fn main() -> Result<(), NnError> {
    let mut args = std::env::args().skip(1);
    let steps: usize = args.next().and_then(|v| v.parse().ok()).unwrap_or(2000);
    let size: usize = args.next().and_then(|v| v.parse().ok()).unwrap_or(32);
    dasr_nn::allocator::keep_freed_memory();
    let dev = Cpu::default();
    let mut net = Denoiser::<PaperDenoiser>::new(&dev, 1, InputNormalisation::default())?;
    let mut opt = dfdx::optim::Adam::new(&net.unet, AdamConfig { lr: 1e-4, ..Default::default() });
    let x: Tensor4 = dev.sample_uniform_like(&(6, 11, size, size));
    let t: Tensor4 = dev.sample_uniform_like(&(6, 3, size, size));
    let mut grads = net.unet.alloc_grads();
    for step in 0..=steps {
        let y = net.forward_log(x.clone().traced(grads), GradientFlow::PARAMS)?;
        let loss = denoising_loss(y, &t)?;
        let l = loss.array();
        grads = loss.backward();
        opt.update(&mut net.unet, &grads).expect("gradients for all parameters");
        net.unet.zero_grads(&mut grads);
        if step % 250 == 0 {
            println!("step {step:5}: loss {l:.4}, RSS {:.1} MiB", rss_mib());
        }
    }
    Ok(())
}
