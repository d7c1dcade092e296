//! End to end: the gradient of the denoiser's loss reaches the sampling-map network's
//! parameters through the denoiser, the renderer gradient and Eq. 1 (stage 3 of training).

use dasr_nn::prelude::*;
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
