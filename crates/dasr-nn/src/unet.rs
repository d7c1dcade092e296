//! The U-Net (Fig. 3): its parameters as one dfdx tensor, and its forward pass built from
//! this crate's ops, for training (with a tape) and for inference.

use std::marker::PhantomData;

use dfdx::prelude::*;
use rand::SeedableRng;
use rand_distr::{Distribution, Normal};

use crate::architecture::{layers_of, Architecture, LEVELS, SIZE_MULTIPLE};
use crate::concat::concat_channels;
use crate::conv::{conv3x3, Nonlinearity};
use crate::error::{NnError, Result};
use crate::feature_map::{FeatureMap, Tensor4};
use crate::padding::{crop_to, pad_to};
use crate::params::{ConvLayer, ParamSnapshot};
use crate::pool::max_pool2x2;
use crate::upsample::upsample2x;

/// Which gradients a taped forward pass computes.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct GradientFlow {
    /// Gradient with respect to the network input (needed when the input depends on
    /// another network, as the denoiser's input depends on the sampling map).
    pub input: bool,
    /// Gradient with respect to the parameters (off for a frozen network).
    pub params: bool,
}

impl GradientFlow {
    /// Parameters only: training one network on fixed inputs.
    pub const PARAMS: Self = Self { input: false, params: true };
    /// Input only: a frozen network in the middle of a chain.
    pub const INPUT: Self = Self { input: true, params: false };
    /// Both.
    pub const ALL: Self = Self { input: true, params: true };
}

/// A U-Net with architecture `A`. All parameters live in `params`, laid out as
/// [`UNet::layers`] says (OIHW weights then bias per conv).
pub struct UNet<A: Architecture, E: Dtype = f32, D: Device<E> = Cpu> {
    /// The flat parameter vector.
    pub params: Tensor<(A::NumParams,), E, D>,
    arch: PhantomData<A>,
}

impl<A: Architecture, E: Dtype, D: Device<E>> Clone for UNet<A, E, D> {
    fn clone(&self) -> Self {
        Self { params: self.params.clone(), arch: PhantomData }
    }
}

impl<A: Architecture, E: Dtype, D: Device<E>> std::fmt::Debug for UNet<A, E, D> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "UNet<{}>({} parameters)", A::NAME, <A::NumParams as ConstDim>::SIZE)
    }
}

pub(crate) fn he_init<A: Architecture>(seed: u64) -> Vec<f32> {
    let mut rng = rand_pcg::Pcg64::seed_from_u64(seed);
    let ls = layers_of::<A>();
    let mut v = vec![0.0f32; <A::NumParams as ConstDim>::SIZE];
    for (i, l) in ls.iter().enumerate() {
        // He et al. 2015: gain 2 / (1 + a^2) for a leaky rectifier of slope a
        let slope = match A::ACTIVATION {
            Nonlinearity::LeakyRelu(a) => a as f64,
            _ => 0.0,
        };
        // the output conv and the kernel heads have no nonlinearity
        let linear = i + 1 == ls.len() || l.name.starts_with("head");
        let gain = if linear { 1.0 } else { 2.0 / (1.0 + slope * slope) };
        let std = (gain / (9 * l.cin).max(1) as f64).sqrt();
        let d = Normal::new(0.0, std).expect("finite std");
        for w in &mut v[l.weight_offset..l.weight_offset + l.weight_len()] {
            *w = d.sample(&mut rng) as f32;
        }
    }
    v
}

fn reset_params<A: Architecture>(t: &mut Tensor<(A::NumParams,), f32, Cpu>) -> std::result::Result<(), CpuError> {
    t.copy_from(&he_init::<A>(0));
    Ok(())
}

impl<A: Architecture> TensorCollection<f32, Cpu> for UNet<A, f32, Cpu> {
    type To<E2: Dtype, D2: Device<E2>> = UNet<A, E2, D2>;

    fn iter_tensors<V: ModuleVisitor<Self, f32, Cpu>>(
        visitor: &mut V,
    ) -> std::result::Result<Option<Self::To<V::E2, V::D2>>, V::Err> {
        visitor.visit_fields(
            Self::tensor("params", |s| &s.params, |s| &mut s.params, TensorOptions::reset_with(reset_params::<A>)),
            |params| UNet { params, arch: PhantomData },
        )
    }
}

impl<A: Architecture> UNet<A, f32, Cpu> {
    /// A network with He-initialised weights and zero biases.
    pub fn new(dev: &Cpu, seed: u64) -> Result<Self> {
        let params = dev.try_tensor_from_vec(he_init::<A>(seed), (<A::NumParams>::default(),))?;
        Ok(Self { params, arch: PhantomData })
    }

    /// Wraps existing parameter values (length must be the architecture's count).
    pub fn from_params(dev: &Cpu, values: Vec<f32>) -> Result<Self> {
        let n = <A::NumParams as ConstDim>::SIZE;
        if values.len() != n {
            return Err(NnError::shape("UNet params", format!("[{n}]"), &[values.len()]));
        }
        Ok(Self { params: dev.try_tensor_from_vec(values, (<A::NumParams>::default(),))?, arch: PhantomData })
    }

    /// The conv layers in execution order (the last is the output conv).
    pub fn layers() -> Vec<ConvLayer> {
        layers_of::<A>()
    }

    /// Number of parameters.
    pub fn num_params() -> usize {
        <A::NumParams as ConstDim>::SIZE
    }

    /// Runs the network on a feature map of any height and width (padded to a multiple of
    /// 32 internally, cropped back). With an owned tape, `grads` selects which gradients
    /// the backward pass computes; parameter gradients go to `self.params`.
    pub fn forward_features<T: Tape<f32, Cpu>>(&self, x: FeatureMap<T>, grads: GradientFlow) -> Result<FeatureMap<T>> {
        if A::KERNELS.is_some() {
            return Err(NnError::invalid(A::NAME, "a kernel-predicting U-Net has heads, not one output"));
        }
        let [_, _, h, w] = x.shape();
        let mut out = self.forward_padded(x, grads)?;
        crop_to(out.pop().expect("one output"), h, w)
    }

    /// The kernel heads of a kernel-predicting architecture, index j at decoder level j,
    /// on the input padded to a multiple of 32 (head j is `N x head_channels(j) x ph/2^j x
    /// pw/2^j`); each head carries its own part of the tape, so the caller must merge them
    /// all into what it differentiates.
    pub fn forward_heads<T: Tape<f32, Cpu>>(
        &self,
        x: FeatureMap<T>,
        grads: GradientFlow,
    ) -> Result<Vec<FeatureMap<T>>> {
        if A::KERNELS.is_none() {
            return Err(NnError::invalid(A::NAME, "a direct-prediction U-Net has no kernel heads"));
        }
        self.forward_padded(x, grads)
    }

    /// The network on the padded input: `[output]` for direct prediction, the heads
    /// (level 0 first) for kernel prediction.
    fn forward_padded<T: Tape<f32, Cpu>>(&self, x: FeatureMap<T>, grads: GradientFlow) -> Result<Vec<FeatureMap<T>>> {
        let [_, c, h, w] = x.shape();
        if c != A::IN {
            return Err(NnError::shape(&format!("{} input", A::NAME), format!("N x {} x H x W", A::IN), &x.shape()));
        }
        let trace = T::OWNS_TAPE && grads.params;
        let snap = ParamSnapshot::new(self.params.as_vec(), trace);
        let (data, shape, grad, mut tape) = x.into_parts();
        if trace {
            // Registered before every conv, so it runs after all of them in the backward pass.
            let ghost = self.params.ghost();
            let s2 = snap.clone();
            tape.add_backward_op(move |g| {
                let pg = s2.take_grad();
                if !pg.is_empty() {
                    let dst = g.get_or_alloc_mut(&ghost)?;
                    for (d, s) in dst.iter_mut().zip(&pg) {
                        *d += s;
                    }
                }
                Ok(())
            });
        }
        let x = FeatureMap { data, shape, grad, tape };
        let ph = h.div_ceil(SIZE_MULTIPLE).max(1) * SIZE_MULTIPLE;
        let pw = w.div_ceil(SIZE_MULTIPLE).max(1) * SIZE_MULTIPLE;
        let mut f = pad_to(x, ph, pw)?;
        let ls = Self::layers();
        let act = A::ACTIVATION;
        let mut skips = Vec::with_capacity(LEVELS);
        let mut li = 0;
        let mut next = |f, act: Nonlinearity| -> Result<FeatureMap<T>> {
            let r = conv3x3(f, &snap, &ls[li], act);
            li += 1;
            r
        };
        for _ in 0..LEVELS {
            f = next(f, act)?;
            f = next(f, act)?;
            skips.push(f.branch());
            f = max_pool2x2(f)?;
        }
        f = next(f, act)?;
        f = next(f, act)?;
        let trunk = 4 * LEVELS + 2;
        let mut heads = Vec::new();
        for (j, skip) in skips.iter().enumerate().rev() {
            f = upsample2x(f)?;
            f = concat_channels(f, skip)?;
            f = next(f, act)?;
            f = next(f, act)?;
            if let Some(k) = A::KERNELS {
                if j == 0 {
                    heads.push(conv3x3(f, &snap, &ls[trunk], Nonlinearity::Identity)?);
                    heads.reverse();
                    return Ok(heads);
                } else if j < k.scales {
                    heads.push(conv3x3(f.fork(), &snap, &ls[trunk + j], Nonlinearity::Identity)?);
                }
            }
        }
        Ok(vec![next(f, Nonlinearity::Identity)?])
    }

    /// Runs the network on a dfdx tensor `N x IN x H x W`. With `OwnedTape`, this is the
    /// training forward pass (gradients as `grads` says); with `NoneTape`, inference.
    pub fn forward<T: Tape<f32, Cpu>>(&self, x: Tensor4<T>, grads: GradientFlow) -> Result<Tensor4<T>> {
        let dev = x.device().clone();
        let f = FeatureMap::from_tensor(x, grads.input);
        self.forward_features(f, grads)?.into_tensor(&dev)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::architecture::CpuDenoiser;
    use crate::feature_map::testing::values;
    use dfdx::optim::{Adam, AdamConfig};

    fn input(dev: &Cpu, n: usize, h: usize, w: usize) -> Tensor4 {
        dev.tensor_from_vec(values(n * 11 * h * w, 9), (n, 11, h, w))
    }

    #[test]
    fn any_size_in_same_size_out() {
        let dev = Cpu::default();
        let net = UNet::<CpuDenoiser>::new(&dev, 1).unwrap();
        let y = net.forward(input(&dev, 1, 5, 37), GradientFlow::PARAMS).unwrap();
        assert_eq!(*y.shape(), (1, 3, 5, 37));
        assert!(y.as_vec().iter().all(|v| v.is_finite()));
        let bad: Tensor4 = dev.zeros_like(&(1, 4, 8, 8));
        assert!(matches!(net.forward(bad, GradientFlow::PARAMS), Err(NnError::Shape { .. })));
    }

    #[test]
    fn adam_reduces_the_loss() {
        let dev = Cpu::default();
        let mut net = UNet::<CpuDenoiser>::new(&dev, 2).unwrap();
        let mut opt = Adam::new(&net, AdamConfig { lr: 1e-3, ..Default::default() });
        let x = input(&dev, 2, 16, 16);
        let target: Tensor4 =
            dev.tensor_from_vec(values(2 * 3 * 16 * 16, 4).iter().map(|v| v * 0.5).collect(), (2, 3, 16, 16));
        let mut grads = net.alloc_grads();
        let mut losses = Vec::new();
        for _ in 0..30 {
            let y = net.forward(x.clone().traced(grads), GradientFlow::PARAMS).unwrap();
            let loss = mse_loss(y, target.clone());
            losses.push(loss.array());
            grads = loss.backward();
            opt.update(&mut net, &grads).unwrap();
            net.zero_grads(&mut grads);
        }
        assert!(losses[29] < 0.7 * losses[0], "{losses:?}");
    }

    #[test]
    fn parameter_and_input_gradients_match_finite_differences() {
        let dev = Cpu::default();
        let net = UNet::<CpuDenoiser>::new(&dev, 3).unwrap();
        let x = input(&dev, 1, 8, 8);
        let r: Tensor4 = dev.tensor_from_vec(values(3 * 64, 5), (1, 3, 8, 8));
        let loss_of = |net: &UNet<CpuDenoiser>, x: Tensor4| -> f64 {
            let y = net.forward(x, GradientFlow::PARAMS).unwrap();
            y.as_vec().iter().zip(r.as_vec()).map(|(a, b)| *a as f64 * b as f64).sum()
        };
        let y = net.forward(x.leaky_trace(), GradientFlow::ALL).unwrap();
        let g = (y * r.clone()).sum().backward();
        let gp = g.get(&net.params).as_vec();
        let gx = g.get(&x).as_vec();
        let p0 = net.params.as_vec();
        // Probe the output conv's bias, a first-layer weight and a bottleneck weight.
        let ls = UNet::<CpuDenoiser>::layers();
        let probes = [ls[22].bias_offset, ls[0].weight_offset + 5, ls[10].weight_offset + 17, ls[21].weight_offset + 3];
        // The network is piecewise linear (leaky rectifiers, max-pooling): a central
        // difference is exact unless its step crosses a kink. With LeakyReLU every unit
        // passes gradient, so a first-layer weight stepped by 1e-2 crosses kinks; 1e-3
        // does not at these probes (and is still far above f32 rounding of the loss).
        for &i in &probes {
            let h = 1e-3f32;
            let mut p = p0.clone();
            p[i] += h;
            let lp = loss_of(&UNet::from_params(&dev, p.clone()).unwrap(), x.clone());
            p[i] -= 2.0 * h;
            let lm = loss_of(&UNet::from_params(&dev, p).unwrap(), x.clone());
            let fd = (lp - lm) / (2.0 * h as f64);
            assert!((gp[i] as f64 - fd).abs() < 2e-2 * (1.0 + fd.abs()), "param {i}: {} vs {fd}", gp[i]);
        }
        let xv = x.as_vec();
        for i in [0usize, 100, 400, 703] {
            let h = 1e-2f32;
            let mut v = xv.clone();
            v[i] += h;
            let lp = loss_of(&net, dev.tensor_from_vec(v.clone(), (1, 11, 8, 8)));
            v[i] -= 2.0 * h;
            let lm = loss_of(&net, dev.tensor_from_vec(v, (1, 11, 8, 8)));
            let fd = (lp - lm) / (2.0 * h as f64);
            assert!((gx[i] as f64 - fd).abs() < 2e-2 * (1.0 + fd.abs()), "input {i}: {} vs {fd}", gx[i]);
        }
    }

    #[test]
    fn training_step_is_bit_identical_on_one_and_two_threads() {
        let run = |threads: usize| {
            rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap().install(|| {
                let dev = Cpu::default();
                let net = UNet::<CpuDenoiser>::new(&dev, 4).unwrap();
                let x = input(&dev, 2, 32, 32);
                let y = net.forward(x.leaky_trace(), GradientFlow::ALL).unwrap();
                let g = y.square().sum().backward();
                (g.get(&net.params).as_vec(), g.get(&x).as_vec())
            })
        };
        assert!(run(1) == run(2));
    }
}
