//! End to end: the gradient of the denoiser's loss reaches the sampling-map network's
//! parameters through the denoiser, the renderer gradient and Eq. 1 (stage 3 of training).

use dasr_nn::prelude::*;
use dasr_nn::CpuKernelSpp5Denoiser;
use dfdx::prelude::*;

#[test]
fn loss_gradient_reaches_the_sampling_map_network() {
    let dev = Cpu::default();
    let (h, w) = (8, 12);
    let m = h * w;
    let norm = InputNormalisation::default();
    let sampler = SamplingMapNetwork::<CpuSamplingMap>::new(&dev, 1, norm.clone()).unwrap();
    let denoiser = Denoiser::<CpuDenoiser>::new(&dev, 2, norm).unwrap();
    let buffers: Tensor4 = dev.tensor_from_vec((0..11 * m).map(|i| (i % 7) as f32 * 0.1).collect(), (1, 11, h, w));
    let converged: Tensor4 =
        dev.tensor_from_vec((0..3 * m).map(|i| 0.2 + (i % 5) as f32 * 0.1).collect(), (1, 3, h, w));
    let reference = converged.as_vec();
    let aux: Tensor4 = dev.tensor_from_vec(buffers.as_vec()[3 * m..].to_vec(), (1, 8, h, w));

    let grads = sampler.unet.alloc_grads();
    let logits = sampler.logits(buffers.clone().traced(grads), GradientFlow::PARAMS).unwrap();
    let (map, samples) = sampling_map(logits, &SamplingMapConfig::default()).unwrap();
    assert_eq!(map.additional.iter().sum::<u32>(), 3 * m as u32);
    // A synthetic renderer: the estimate approaches the reference as 1/s.
    let mut renderer = |s: &[u32]| -> Vec<f32> { (0..3 * m).map(|i| reference[i] + 0.3 / s[i % m] as f32).collect() };
    let colour = renderer_gradient(samples, &map, &converged, 3, &mut renderer).unwrap();
    let input = (colour, aux).concat_along(Axis::<1>);
    let out = denoiser.forward_log(input, GradientFlow::INPUT).unwrap();
    let target: Tensor4 = dev.tensor_from_vec(to_log_space(&reference), (1, 3, h, w));
    let loss = denoising_loss(out, &target).unwrap();
    let g = loss.backward();
    let gp = g.get(&sampler.unet.params).as_vec();
    assert!(gp.iter().all(|v| v.is_finite()));
    assert!(gp.iter().any(|&v| v != 0.0), "no gradient reached the sampling-map network");
}

/// Eq. 1 ignores a constant added to every logit, so nothing holds the network output's
/// mean in place; the logits are centred per image before the bound, so a shifted output
/// (here: its bias moved by 50) gives the same logits, and the bias gets no gradient.
#[test]
fn logits_ignore_a_constant_shift_of_the_network_output() {
    let dev = Cpu::default();
    let (h, w) = (8, 12);
    let norm = InputNormalisation::default();
    let s = SamplingMapNetwork::<CpuSamplingMap>::new(&dev, 5, norm.clone()).unwrap();
    let buffers: Tensor4 =
        dev.tensor_from_vec((0..11 * h * w).map(|i| ((i * 7) % 13) as f32 * 0.1).collect(), (2, 11, h / 2, w));
    let a = s.logits(buffers.clone(), GradientFlow::PARAMS).unwrap().as_vec();
    let out = UNet::<CpuSamplingMap>::layers().pop().unwrap();
    let mut p = s.unet.params.as_vec();
    p[out.bias_offset] += 50.0;
    let shifted =
        SamplingMapNetwork::<CpuSamplingMap> { unet: UNet::from_params(&dev, p).unwrap(), normalisation: norm };
    let b = shifted.logits(buffers.clone(), GradientFlow::PARAMS).unwrap().as_vec();
    assert!(a.iter().zip(&b).all(|(x, y)| (x - y).abs() < 1e-4), "shift changed the logits");
    assert!(a.iter().all(|v| v.abs() < dasr_nn::networks::LOGIT_BOUND));
    assert!(a.iter().any(|&v| v != a[0]), "logits should vary over the image");
    let grads = s.unet.alloc_grads();
    let r: Tensor4 = dev.tensor_from_vec((0..h * w).map(|i| (i % 5) as f32 - 2.0).collect(), (2, 1, h / 2, w));
    let g = (s.logits(buffers.traced(grads), GradientFlow::PARAMS).unwrap() * r).sum().backward();
    let gb = g.get(&s.unet.params).as_vec()[out.bias_offset];
    assert!(gb.abs() < 1e-4, "output bias gradient {gb}");
}

/// The trainer computes a batch's loss and gradient as the mean of its patches', one pass
/// per patch side by side: that is exact only if nothing in the denoiser couples the
/// images of a batch (statistics taken over the batch, say). Batch of two against the
/// mean of the two single-image passes, with a sample-count channel, the emission filtered
/// apart and the relative MSE in the loss.
#[test]
fn a_batch_gradient_is_the_mean_of_its_images_gradients() {
    let dev = Cpu::default();
    let (n, h, w) = (2, 32, 32);
    let c = CpuKernelSpp5Denoiser::IN;
    let mut d = Denoiser::<CpuKernelSpp5Denoiser>::new(&dev, 7, InputNormalisation::default()).unwrap();
    d.emission_apart = true;
    let x: Vec<f32> = (0..n * c * h * w).map(|i| ((i * 37) % 101) as f32 / 50.0).collect();
    let t: Vec<f32> = (0..n * 3 * h * w).map(|i| ((i * 13) % 29) as f32 / 20.0).collect();
    let e: Vec<f32> = (0..n * 3 * h * w).map(|i| if i % 97 == 0 { 0.5 } else { 0.0 }).collect();
    let pass = |k: usize, from: usize| -> (f32, Vec<f32>) {
        let (mi, mo) = (c * h * w, 3 * h * w);
        let xi: Tensor4 = dev.tensor_from_vec(x[from * mi..(from + k) * mi].to_vec(), (k, c, h, w));
        let ti: Tensor4 = dev.tensor_from_vec(t[from * mo..(from + k) * mo].to_vec(), (k, 3, h, w));
        let ei = std::sync::Arc::new(e[from * mo..(from + k) * mo].to_vec());
        let grads = d.unet.alloc_grads();
        let y = d.forward_log_with_emission(xi.traced(grads), GradientFlow::PARAMS, Some(ei)).unwrap();
        let loss = weighted_denoising_loss(y, &ti, 16.0).unwrap();
        let v = loss.array();
        (v, loss.backward().get(&d.unet.params).as_vec())
    };
    let (whole, g) = pass(2, 0);
    let ((a, ga), (b, gb)) = (pass(1, 0), pass(1, 1));
    assert!(((a + b) / 2.0 - whole).abs() <= 1e-5 * whole.abs(), "{a} {b} {whole}");
    let scale = g.iter().fold(0.0f32, |m, v| m.max(v.abs()));
    assert!(scale > 0.0);
    let worst = g.iter().zip(ga.iter().zip(&gb)).map(|(g, (a, b))| (g - (a + b) / 2.0).abs()).fold(0.0f32, f32::max);
    assert!(worst <= 1e-4 * scale, "largest difference {worst} of {scale}");
}
