//! Adam (Kingma and Ba 2015) on one flat parameter vector, with its state in plain
//! vectors so a checkpoint can store it and a resumed run continues bit-identically.
//! The update is dfdx's `Adam` with default settings (β = 0.9, 0.999, ε = 1e-8, no weight
//! decay), checked against it in a test.

use serde::{Deserialize, Serialize};

/// Adam's hyper-parameters.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct AdamConfig {
    /// Learning rate.
    pub lr: f64,
    /// Decay of the first moment.
    pub beta1: f64,
    /// Decay of the second moment.
    pub beta2: f64,
    /// Added to the root of the second moment.
    pub eps: f64,
}

impl AdamConfig {
    /// Default betas and epsilon with learning rate `lr`.
    pub fn with_lr(lr: f64) -> Self {
        AdamConfig { lr, beta1: 0.9, beta2: 0.999, eps: 1e-8 }
    }
}

/// The learning-rate factor of a cosine schedule at `iteration` of `iterations`: 1 at the
/// start, `floor` at the end and after it.
pub fn cosine_factor(iteration: u64, iterations: u64, floor: f64) -> f64 {
    let x = (iteration as f64 / iterations.max(1) as f64).min(1.0);
    floor + (1.0 - floor) * 0.5 * (1.0 + (std::f64::consts::PI * x).cos())
}

/// Steps before [`Adam::step_scaled`] clips: the running norm needs some history.
pub const CLIP_WARMUP: u64 = 100;

/// The optimiser state of one network.
#[derive(Clone, Debug, PartialEq)]
pub struct Adam {
    /// Hyper-parameters.
    pub cfg: AdamConfig,
    /// Steps taken.
    pub t: u64,
    /// First moment.
    pub m: Vec<f32>,
    /// Second moment.
    pub v: Vec<f32>,
}

impl Adam {
    /// Fresh state for `n` parameters.
    pub fn new(n: usize, cfg: AdamConfig) -> Self {
        Adam { cfg, t: 0, m: vec![0.0; n], v: vec![0.0; n] }
    }

    /// One update of `params` with gradient `grad` (same length; the caller has checked
    /// that every value is finite).
    pub fn step(&mut self, params: &mut [f32], grad: &[f32]) {
        self.step_scaled(params, grad, 1.0, None);
    }

    /// [`Adam::step`] at `lr_scale` times the learning rate, with the gradient first scaled
    /// down, if `clip` is given, to at most `clip` times the running RMS gradient norm
    /// (the root of the sum of the bias-corrected second moment), once [`CLIP_WARMUP`]
    /// steps have made that estimate meaningful. A single outlier batch (a firefly
    /// patch) then moves the weights no further than an ordinary one: without it, one
    /// such step in stage 1 raised the validation loss from 0.058 to 0.248. Returns true
    /// when the gradient was clipped.
    pub fn step_scaled(&mut self, params: &mut [f32], grad: &[f32], lr_scale: f64, clip: Option<f64>) -> bool {
        assert_eq!(params.len(), grad.len(), "Adam: gradient length");
        assert_eq!(params.len(), self.m.len(), "Adam: parameter count");
        let c = self.cfg;
        let mut scale = 1.0f32;
        if let Some(k) = clip.filter(|_| self.t >= CLIP_WARMUP) {
            let bc2 = 1.0 - c.beta2.powi(self.t as i32);
            let running: f64 = self.v.iter().map(|&v| v as f64).sum::<f64>() / bc2;
            let norm: f64 = grad.iter().map(|&g| (g as f64) * (g as f64)).sum();
            if norm > k * k * running && norm > 0.0 {
                scale = (k * (running / norm).sqrt()) as f32;
            }
        }
        self.t += 1;
        let (b1, b2) = (c.beta1 as f32, c.beta2 as f32);
        let bc1 = 1.0 - c.beta1.powi(self.t as i32) as f32;
        let bc2 = 1.0 - c.beta2.powi(self.t as i32) as f32;
        let (lr, eps) = ((c.lr * lr_scale) as f32, c.eps as f32);
        for i in 0..params.len() {
            let g = grad[i] * scale;
            self.m[i] = self.m[i] * b1 + g * (1.0 - b1);
            self.v[i] = self.v[i] * b2 + g * g * (1.0 - b2);
            let mh = self.m[i] / bc1;
            let vh = self.v[i] / bc2;
            params[i] -= lr * mh / (vh.sqrt() + eps);
        }
        scale < 1.0
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use dasr_nn::{CpuDenoiser, UNet};
    use dfdx::optim::Optimizer;
    use dfdx::prelude::*;

    /// Three steps on a real network agree with dfdx's Adam.
    #[test]
    fn matches_dfdx_adam() {
        let dev = Cpu::default();
        let mut a = UNet::<CpuDenoiser>::new(&dev, 3).unwrap();
        let n = UNet::<CpuDenoiser>::num_params();
        let mut ours = Adam::new(n, super::AdamConfig::with_lr(1e-3));
        let mut theirs = dfdx::optim::Adam::new(&a, dfdx::optim::AdamConfig { lr: 1e-3, ..Default::default() });
        let mut p = a.params.as_vec();
        for k in 0..3 {
            let g: Vec<f32> = (0..n).map(|i| ((i * 7 + k * 13) % 19) as f32 * 0.01 - 0.09).collect();
            ours.step(&mut p, &g);
            let mut grads = a.alloc_grads();
            grads.get_or_alloc_mut(&a.params).unwrap().copy_from_slice(&g);
            theirs.update(&mut a, &grads).unwrap();
        }
        let q = a.params.as_vec();
        let worst = p.iter().zip(&q).map(|(x, y)| (x - y).abs()).fold(0.0f32, f32::max);
        assert!(worst < 1e-6, "largest difference {worst}");
    }

    #[test]
    fn the_cosine_runs_from_one_to_the_floor() {
        assert_eq!(cosine_factor(0, 100, 0.05), 1.0);
        assert!((cosine_factor(50, 100, 0.05) - 0.525).abs() < 1e-12);
        assert!((cosine_factor(100, 100, 0.05) - 0.05).abs() < 1e-12);
        assert!((cosine_factor(150, 100, 0.05) - 0.05).abs() < 1e-12);
        assert!(cosine_factor(30, 100, 0.05) > cosine_factor(31, 100, 0.05));
    }

    /// After the warm-up, a gradient 100x the usual size moves the weights as far as
    /// one `clip` times the usual size would; ordinary gradients are untouched, and
    /// `lr_scale` scales the step.
    #[test]
    fn clipping_bounds_an_outlier_step_to_the_running_norm() {
        let n = 8;
        let usual: Vec<f32> = (0..n).map(|i| if i % 2 == 0 { 0.1 } else { -0.1 }).collect();
        let mut a = Adam::new(n, super::AdamConfig::with_lr(1e-2));
        let mut p = vec![0.0f32; n];
        for _ in 0..CLIP_WARMUP {
            assert!(!a.step_scaled(&mut p, &usual, 1.0, Some(3.0)));
        }
        let (mut clipped, mut reference) = (a.clone(), a.clone());
        let (mut pc, mut pr) = (p.clone(), p.clone());
        let outlier: Vec<f32> = usual.iter().map(|g| g * 100.0).collect();
        assert!(clipped.step_scaled(&mut pc, &outlier, 1.0, Some(3.0)));
        let three: Vec<f32> = usual.iter().map(|g| g * 3.0).collect();
        reference.step_scaled(&mut pr, &three, 1.0, None);
        let worst = pc.iter().zip(&pr).map(|(x, y)| (x - y).abs()).fold(0.0f32, f32::max);
        assert!(worst < 1e-6, "clipped step differs from a 3x step by {worst}");
        // an ordinary gradient is not clipped; half the learning rate, half the step
        let (mut h, mut f) = (a.clone(), a.clone());
        let (mut ph, mut pf) = (p.clone(), p.clone());
        assert!(!h.step_scaled(&mut ph, &usual, 0.5, Some(3.0)));
        f.step_scaled(&mut pf, &usual, 1.0, Some(3.0));
        for i in 0..n {
            assert!(((ph[i] - p[i]) * 2.0 - (pf[i] - p[i])).abs() < 1e-6, "{} {}", ph[i] - p[i], pf[i] - p[i]);
        }
    }
}
