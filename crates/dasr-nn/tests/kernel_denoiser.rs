//! The kernel-predicting denoiser end to end: any size in, same size out; its parameter and
//! input gradients against finite differences; textures survive through demodulation.

use dasr_nn::prelude::*;
use dasr_nn::{CpuCascadeKernelDenoiser, CpuKernelDenoiser};
use dfdx::prelude::*;
use rand::RngCore;

/// Deterministic values in [-1, 1).
fn values(n: usize, seed: u64) -> Vec<f32> {
    let mut rng = rand_pcg::Pcg32::new(seed, 0xa02b_dbf7_bb3c_0a7);
    (0..n).map(|_| (rng.next_u32() >> 8) as f32 / (1u32 << 23) as f32 - 1.0).collect()
}

/// Buffers with positive colour and albedo in [0, 1] (and, for a 12-channel input, a
/// sample-count channel in [0, 1]).
fn buffers_of(n: usize, c: usize, h: usize, w: usize, seed: u64) -> Vec<f32> {
    let v = values(n * c * h * w, seed);
    let hw = h * w;
    v.iter()
        .enumerate()
        .map(|(i, &x)| match i / hw % c {
            0..=2 => (x + 1.0) * 2.0,
            3..=5 | 11 => (x + 1.0) * 0.5,
            _ => x,
        })
        .collect()
}

/// Runs a test body for each kernel-predicting architecture.
macro_rules! for_each_kernel_architecture {
    ($(fn $name:ident<$a:ident>() $body:block)*) => {
        $(
            mod $name {
                use super::*;
                fn body<$a: Architecture>() $body
                #[test]
                fn noisy_pyramid() {
                    body::<CpuKernelDenoiser>()
                }
                #[test]
                fn filtered_pyramid() {
                    body::<CpuCascadeKernelDenoiser>()
                }
                #[test]
                fn with_sample_counts() {
                    body::<CpuKernelSppDenoiser>()
                }
            }
        )*
    };
}

for_each_kernel_architecture! {
fn any_size_in_same_size_out_and_finite<A>() {
    let dev = Cpu::default();
    let d = Denoiser::<A>::new(&dev, 1, InputNormalisation::default()).unwrap();
    let x: Tensor4 = dev.tensor_from_vec(buffers_of(2, A::IN, 13, 37, 1), (2, A::IN, 13, 37));
    let y = d.denoise(&x).unwrap();
    assert_eq!(*y.shape(), (2, 3, 13, 37));
    assert!(y.as_vec().iter().all(|v| v.is_finite() && *v >= 0.0));
}

fn a_constant_radiance_is_returned_exactly_whatever_the_weights<A>() {
    // colour = albedo * L with constant L: every kernel of every scale returns L.
    let dev = Cpu::default();
    let d = Denoiser::<A>::new(&dev, 2, InputNormalisation::default()).unwrap();
    let (h, w) = (32, 32);
    let mut x = buffers_of(1, A::IN, h, w, 2);
    let hw = h * w;
    for c in 0..3 {
        for p in 0..hw {
            x[c * hw + p] = 1.7 * (x[(3 + c) * hw + p].max(0.0) + dasr_nn::kernel_prediction::DEMODULATION_EPSILON);
        }
    }
    let y = d.denoise(&dev.tensor_from_vec(x.clone(), (1, A::IN, h, w))).unwrap().as_vec();
    for (i, v) in y.iter().enumerate() {
        assert!((v - x[i]).abs() <= 1e-4 * (1.0 + x[i]), "pixel {i}: {v} vs {}", x[i]);
    }
}

fn parameter_and_input_gradients_match_finite_differences<A>() {
    let dev = Cpu::default();
    let d = Denoiser::<A>::new(&dev, 3, InputNormalisation::default()).unwrap();
    let (h, w) = (16, 16);
    let xv = buffers_of(1, A::IN, h, w, 4);
    let x: Tensor4 = dev.tensor_from_vec(xv.clone(), (1, A::IN, h, w));
    let r: Tensor4 = dev.tensor_from_vec(values(3 * h * w, 5), (1, 3, h, w));
    let loss_of = |d: &Denoiser<A>, x: Tensor4| -> f64 {
        let y = d.forward_log(x, GradientFlow::PARAMS).unwrap();
        y.as_vec().iter().zip(r.as_vec()).map(|(a, b)| *a as f64 * b as f64).sum()
    };
    let y = d.forward_log(x.leaky_trace(), GradientFlow::ALL).unwrap();
    let g = (y * r.clone()).sum().backward();
    let gp = g.get(&d.unet.params).as_vec();
    let gx = g.get(&x).as_vec();
    let ls = UNet::<A>::layers();
    let p0 = d.unet.params.as_vec();
    // a bias of each head (kernel logits and blend logits), a trunk weight, a head weight
    let probes = [
        ls[22].bias_offset + 3,
        ls[22].bias_offset + 25,
        ls[23].bias_offset + 7,
        ls[25].bias_offset + 1,
        ls[0].weight_offset + 5,
        ls[24].weight_offset + 11,
    ];
    for &i in &probes {
        let hstep = 1e-3f32;
        let mut p = p0.clone();
        p[i] += hstep;
        let mut dp = d.clone();
        dp.unet = UNet::from_params(&dev, p.clone()).unwrap();
        let lp = loss_of(&dp, x.clone());
        p[i] -= 2.0 * hstep;
        dp.unet = UNet::from_params(&dev, p).unwrap();
        let lm = loss_of(&dp, x.clone());
        let fd = (lp - lm) / (2.0 * hstep as f64);
        assert!((gp[i] as f64 - fd).abs() < 2e-2 * (1.0 + fd.abs()), "param {i}: {} vs {fd}", gp[i]);
    }
    // colour inputs reach the output through the kernels and through the network; the
    // sample-count channel (where there is one) through the network
    let mut inputs = vec![0usize, 100, 300, 700];
    if A::IN > 11 {
        inputs.extend([11 * h * w + 37, 11 * h * w + 200]);
    }
    for i in inputs {
        let hstep = 1e-2f32;
        let mut v = xv.clone();
        v[i] += hstep;
        let lp = loss_of(&d, dev.tensor_from_vec(v.clone(), (1, A::IN, h, w)));
        v[i] -= 2.0 * hstep;
        let lm = loss_of(&d, dev.tensor_from_vec(v, (1, A::IN, h, w)));
        let fd = (lp - lm) / (2.0 * hstep as f64);
        assert!((gx[i] as f64 - fd).abs() < 2e-2 * (1.0 + fd.abs()), "input {i}: {} vs {fd}", gx[i]);
    }
}

fn with_the_emission_filtered_apart_parameter_gradients_match_finite_differences<A>() {
    let dev = Cpu::default();
    let d = Denoiser::<A>::new(&dev, 7, InputNormalisation::default()).unwrap().with_emission_apart(true);
    let (h, w) = (16, 16);
    let hw = h * w;
    let xv = buffers_of(1, A::IN, h, w, 8);
    // every 7th pixel sees an emitter: half of its colour is emission
    let e: Vec<f32> = (0..3 * hw).map(|i| if (i % hw) % 7 == 0 { 0.5 * xv[i] } else { 0.0 }).collect();
    let e = std::sync::Arc::new(e);
    let x: Tensor4 = dev.tensor_from_vec(xv.clone(), (1, A::IN, h, w));
    let r: Tensor4 = dev.tensor_from_vec(values(3 * hw, 9), (1, 3, h, w));
    let loss_of = |d: &Denoiser<A>| -> f64 {
        let y = d.forward_log_with_emission(x.clone(), GradientFlow::PARAMS, Some(e.clone())).unwrap();
        y.as_vec().iter().zip(r.as_vec()).map(|(a, b)| *a as f64 * b as f64).sum()
    };
    let y = d.forward_log_with_emission(x.clone().leaky_trace(), GradientFlow::PARAMS, Some(e.clone())).unwrap();
    let g = (y * r.clone()).sum().backward();
    let gp = g.get(&d.unet.params).as_vec();
    // the emission reaches the output through the kernels too: its filtered value differs
    // from the one added back unfiltered
    let back = d.clone().with_emission_apart(false);
    assert!(loss_of(&back) != loss_of(&d));
    let ls = UNet::<A>::layers();
    let p0 = d.unet.params.as_vec();
    for &i in &[ls[22].bias_offset + 3, ls[22].bias_offset + 25, ls[23].bias_offset + 7, ls[24].weight_offset + 11] {
        let hstep = 1e-3f32;
        let mut p = p0.clone();
        p[i] += hstep;
        let mut dp = d.clone();
        dp.unet = UNet::from_params(&dev, p.clone()).unwrap();
        let lp = loss_of(&dp);
        p[i] -= 2.0 * hstep;
        dp.unet = UNet::from_params(&dev, p).unwrap();
        let lm = loss_of(&dp);
        let fd = (lp - lm) / (2.0 * hstep as f64);
        assert!((gp[i] as f64 - fd).abs() < 2e-2 * (1.0 + fd.abs()), "param {i}: {} vs {fd}", gp[i]);
    }
}

fn a_training_step_is_bit_identical_on_one_and_two_threads<A>() {
    let run = |threads: usize| {
        rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap().install(|| {
            let dev = Cpu::default();
            let d = Denoiser::<A>::new(&dev, 4, InputNormalisation::default()).unwrap();
            let x: Tensor4 = dev.tensor_from_vec(buffers_of(2, A::IN, 32, 32, 6), (2, A::IN, 32, 32));
            let y = d.forward_log(x.leaky_trace(), GradientFlow::ALL).unwrap();
            let g = y.square().sum().backward();
            (g.get(&d.unet.params).as_vec(), g.get(&x).as_vec())
        })
    };
    assert!(run(1) == run(2));
}
}
