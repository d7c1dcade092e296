//! The sampling map (Eq. 1): network logits x -> an integer map of additional samples,
//!
//! ```text
//! s(p) = round( n * M * exp(x(p)) / sum_q exp(x(q)) )      M = pixels of the image
//! ```
//!
//! computed with the maximum subtracted (log-sum-exp), so logits of any finite size give a
//! finite map. The real-valued map sums to the budget B = round(n * M); it is rounded by the
//! **largest-remainder method** (floor every value, then give one more sample to the B - sum
//! pixels with the largest fractional parts, ties to the lower index), so the integer map
//! sums to exactly B. An optional per-pixel cap (the simulator's capacity) is applied by
//! water-filling before rounding: capped pixels get the cap and their excess is
//! redistributed over the other pixels in proportion to exp(x), so nothing is dropped.
//!
//! Backward: rounding is treated as the identity; the normalisation is differentiated
//! exactly. With the cap, the real map is s = cap on the capped set C and
//! s = (B - cap |C|) softmax_U(x) on the rest U, so dL/dx = 0 on C and
//! dL/dx_j = B_U p_j (g_j - sum_U p_i g_i) on U.

use dfdx::prelude::*;
use rayon::prelude::*;

use crate::error::{NnError, Result};
use crate::feature_map::Tensor4;

/// Parameters of Eq. 1.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct SamplingMapConfig {
    /// n: the average number of additional samples per pixel (the paper uses 3).
    pub average_samples: f64,
    /// Optional per-pixel maximum of additional samples.
    pub cap: Option<u32>,
}

impl Default for SamplingMapConfig {
    fn default() -> Self {
        Self { average_samples: 3.0, cap: None }
    }
}

/// Integer maps of additional samples for a batch of images (`n x h x w`, row-major).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct SamplingMap {
    /// Batch size, height, width.
    pub shape: [usize; 3],
    /// Additional samples per pixel (the initial sample is not counted).
    pub additional: Vec<u32>,
}

impl SamplingMap {
    /// The additional samples of image `i`.
    pub fn image(&self, i: usize) -> &[u32] {
        let m = self.shape[1] * self.shape[2];
        &self.additional[i * m..(i + 1) * m]
    }

    /// Total samples per pixel, counting the initial one: `1 + additional` (always >= 1).
    pub fn total_samples(&self) -> Vec<u32> {
        self.additional.iter().map(|&s| s + 1).collect()
    }
}

/// The real-valued map of one image, with the set of capped pixels; and the budget.
struct RealMap {
    s: Vec<f64>,
    capped: Vec<bool>,
    /// softmax over the uncapped pixels
    p: Vec<f64>,
    uncapped_budget: f64,
}

fn budget(cfg: &SamplingMapConfig, m: usize) -> Result<u64> {
    if !(cfg.average_samples.is_finite() && cfg.average_samples >= 0.0) {
        return Err(NnError::invalid(
            "average_samples",
            format!("must be finite and >= 0, got {}", cfg.average_samples),
        ));
    }
    let b = (cfg.average_samples * m as f64).round() as u64;
    if let Some(cap) = cfg.cap {
        if b > cap as u64 * m as u64 {
            return Err(NnError::BudgetExceedsCapacity { budget: b, cap, pixels: m });
        }
    }
    Ok(b)
}

fn real_map(x: &[f32], b: u64, cap: Option<u32>) -> RealMap {
    let m = x.len();
    let mut capped = vec![false; m];
    let mut p = vec![0.0; m];
    let mut s = vec![0.0; m];
    let mut ub = b as f64;
    loop {
        // softmax over the uncapped pixels, maximum subtracted
        let mx = x.iter().zip(&capped).filter(|(_, &c)| !c).map(|(&v, _)| v as f64).fold(f64::NEG_INFINITY, f64::max);
        // each value on its own (in parallel), then summed in index order
        p.par_iter_mut().zip(x.par_iter().zip(capped.par_iter())).for_each(|(p, (&x, &c))| {
            *p = if c { 0.0 } else { (x as f64 - mx).exp() };
        });
        let z: f64 = p.iter().sum();
        if z > 0.0 {
            for v in &mut p {
                *v /= z;
            }
        }
        let mut newly = false;
        for i in 0..m {
            if !capped[i] {
                s[i] = ub * p[i];
                if let Some(c) = cap {
                    if s[i] > c as f64 {
                        capped[i] = true;
                        newly = true;
                    }
                }
            }
        }
        if !newly {
            break;
        }
        let c = cap.unwrap_or(0) as f64;
        let nc = capped.iter().filter(|&&v| v).count();
        ub = b as f64 - c * nc as f64;
        for i in 0..m {
            if capped[i] {
                s[i] = c;
            }
        }
    }
    RealMap { s, capped, p, uncapped_budget: ub }
}

/// Largest-remainder rounding of `s` (which sums to `b` up to rounding error) to integers
/// summing to exactly `b`, never above `cap`.
fn round_preserving_total(s: &[f64], b: u64, cap: Option<u32>) -> Vec<u32> {
    let capv = cap.map_or(u32::MAX as f64, |c| c as f64);
    let mut out: Vec<u32> = s.iter().map(|&v| v.clamp(0.0, capv).floor() as u32).collect();
    let sum: u64 = out.iter().map(|&v| v as u64).sum();
    if sum < b {
        // The usual case, in linear time: the `b - sum` pixels first in the order below
        // (largest fractional part, ties to the lower index: a strict total order, so the
        // set is unique) are selected without sorting; when none of them is at the cap,
        // they are exactly the pixels the loop below would raise.
        let frac: Vec<f64> = s.iter().map(|&v| v - v.floor()).collect();
        let k = (b - sum) as usize;
        if k <= s.len() {
            let mut order: Vec<usize> = (0..s.len()).collect();
            let before = |i: &usize, j: &usize| frac[*j].total_cmp(&frac[*i]).then(i.cmp(j));
            if k < order.len() {
                order.select_nth_unstable_by(k, before);
            }
            if order[..k].iter().all(|&i| cap.is_none_or(|c| out[i] < c)) {
                for &i in &order[..k] {
                    out[i] += 1;
                }
                return out;
            }
        }
    }
    round_preserving_total_by_sorting(s, b, cap, out, sum)
}

/// [`round_preserving_total`] by sorting every pixel (where the cap interferes, or the sum
/// is over the budget).
fn round_preserving_total_by_sorting(s: &[f64], b: u64, cap: Option<u32>, mut out: Vec<u32>, sum: u64) -> Vec<u32> {
    let mut order: Vec<usize> = (0..s.len()).collect();
    if sum < b {
        // largest fractional part first, ties to the lower index
        order.sort_by(|&i, &j| {
            let (fi, fj) = (s[i] - s[i].floor(), s[j] - s[j].floor());
            fj.total_cmp(&fi).then(i.cmp(&j))
        });
        let mut left = b - sum;
        while left > 0 {
            let before = left;
            for &i in &order {
                if left == 0 {
                    break;
                }
                if cap.is_none_or(|c| out[i] < c) {
                    out[i] += 1;
                    left -= 1;
                }
            }
            if left == before {
                break; // unreachable when b <= cap * m (checked by the caller)
            }
        }
    } else if sum > b {
        // only from floating-point error: take from the smallest fractional parts
        order.sort_by(|&i, &j| {
            let (fi, fj) = (s[i] - s[i].floor(), s[j] - s[j].floor());
            fi.total_cmp(&fj).then(i.cmp(&j))
        });
        let mut extra = sum - b;
        for &i in order.iter().cycle().take(order.len() * 2) {
            if extra == 0 {
                break;
            }
            if out[i] > 0 {
                out[i] -= 1;
                extra -= 1;
            }
        }
    }
    out
}

/// Eq. 1 without gradients: the integer map of additional samples for logits `n x 1 x h x w`
/// given as a flat slice.
pub fn normalise_logits(logits: &[f32], shape: [usize; 3], cfg: &SamplingMapConfig) -> Result<SamplingMap> {
    let [n, h, w] = shape;
    let m = h * w;
    if logits.len() != n * m {
        return Err(NnError::shape("sampling-map logits", format!("{n} x 1 x {h} x {w}"), &[logits.len()]));
    }
    if let Some(i) = logits.iter().position(|v| !v.is_finite()) {
        return Err(NnError::invalid("sampling-map logits", format!("non-finite value at index {i}")));
    }
    let b = budget(cfg, m)?;
    let mut additional = Vec::with_capacity(n * m);
    for img in logits.chunks(m.max(1)).take(n) {
        let r = real_map(img, b, cfg.cap);
        additional.extend(round_preserving_total(&r.s, b, cfg.cap));
    }
    Ok(SamplingMap { shape, additional })
}

/// Eq. 1 as a differentiable op. Returns the integer map and a tensor `n x 1 x h x w` whose
/// values are the additional samples (as f32) and whose backward pass differentiates the
/// real-valued normalisation (rounding passed through).
pub fn sampling_map<T: Tape<f32, Cpu>>(
    logits: Tensor4<T>,
    cfg: &SamplingMapConfig,
) -> Result<(SamplingMap, Tensor4<T>)> {
    let (n, c, h, w) = *logits.shape();
    if c != 1 {
        return Err(NnError::shape("sampling-map logits", "N x 1 x H x W", &[n, c, h, w]));
    }
    let dev = logits.device().clone();
    let (x, mut tape) = logits.split_tape();
    let xv = x.as_vec();
    let map = normalise_logits(&xv, [n, h, w], cfg)?;
    let out: Tensor4 = dev.try_tensor_from_vec(map.additional.iter().map(|&v| v as f32).collect(), (n, 1, h, w))?;
    if T::OWNS_TAPE {
        let m = h * w;
        let b = budget(cfg, m)?;
        let cap = cfg.cap;
        let (xg, og) = (x.ghost(), out.ghost());
        tape.add_backward_op(move |grads| {
            let g = grads.get_or_alloc_mut(&og)?.to_vec();
            let dx = grads.get_or_alloc_mut(&xg)?;
            for (i, img) in xv.chunks(m.max(1)).take(n).enumerate() {
                let r = real_map(img, b, cap);
                let gi = &g[i * m..(i + 1) * m];
                let mean: f64 = (0..m).filter(|&j| !r.capped[j]).map(|j| r.p[j] * gi[j] as f64).sum();
                for j in 0..m {
                    if !r.capped[j] {
                        dx[i * m + j] += (r.uncapped_budget * r.p[j] * (gi[j] as f64 - mean)) as f32;
                    }
                }
            }
            Ok(())
        });
    }
    Ok((map, out.put_tape(tape)))
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    proptest! {
        #![proptest_config(ProptestConfig { cases: 64, ..ProptestConfig::default() })]

        #[test]
        fn total_equals_budget(logits in prop::collection::vec(-30.0f32..30.0, 1..200), n in 0.0f64..8.0) {
            let m = logits.len();
            let cfg = SamplingMapConfig { average_samples: n, cap: None };
            let map = normalise_logits(&logits, [1, 1, m], &cfg).unwrap();
            let total: u64 = map.additional.iter().map(|&v| v as u64).sum();
            prop_assert_eq!(total, (n * m as f64).round() as u64);
        }

        #[test]
        fn huge_logits_stay_finite_and_exact(logits in prop::collection::vec(prop_oneof![Just(1e4f32), Just(-1e4f32), -1e4f32..1e4], 1..100)) {
            let m = logits.len();
            let map = normalise_logits(&logits, [1, m, 1], &SamplingMapConfig::default()).unwrap();
            let total: u64 = map.additional.iter().map(|&v| v as u64).sum();
            prop_assert_eq!(total, 3 * m as u64);
        }

        #[test]
        fn cap_is_respected_and_excess_redistributed(logits in prop::collection::vec(-20.0f32..20.0, 4..150), cap in 3u32..12) {
            let m = logits.len();
            let cfg = SamplingMapConfig { average_samples: 3.0, cap: Some(cap) };
            let map = normalise_logits(&logits, [1, 1, m], &cfg).unwrap();
            prop_assert!(map.additional.iter().all(|&v| v <= cap));
            let total: u64 = map.additional.iter().map(|&v| v as u64).sum();
            prop_assert_eq!(total, 3 * m as u64);
        }
    }

    proptest! {
        /// The linear-time selection raises exactly the pixels the full sort does.
        #[test]
        fn selection_equals_the_full_sort(
            s in prop::collection::vec(prop_oneof![0.0f64..20.0, Just(1.5), Just(2.0), Just(0.25)], 1..300),
            cap in prop_oneof![Just(None), (1u32..8).prop_map(Some)],
            extra in 0u64..50,
        ) {
            let capv = cap.map_or(u32::MAX as f64, |c| c as f64);
            let floors: Vec<u32> = s.iter().map(|&v| v.clamp(0.0, capv).floor() as u32).collect();
            let sum: u64 = floors.iter().map(|&v| v as u64).sum();
            let room: u64 = cap.map_or(u64::MAX, |c| c as u64 * s.len() as u64);
            let b = (sum + extra).min(room);
            prop_assert_eq!(
                round_preserving_total(&s, b, cap),
                round_preserving_total_by_sorting(&s, b, cap, floors, sum)
            );
        }
    }

    #[test]
    fn budget_over_capacity_is_an_error() {
        let cfg = SamplingMapConfig { average_samples: 3.0, cap: Some(2) };
        assert!(matches!(normalise_logits(&[0.0; 4], [1, 2, 2], &cfg), Err(NnError::BudgetExceedsCapacity { .. })));
        assert!(matches!(
            normalise_logits(&[0.0, f32::NAN], [1, 1, 2], &SamplingMapConfig::default()),
            Err(NnError::InvalidArgument { .. })
        ));
    }

    #[test]
    fn uniform_logits_give_uniform_map() {
        let map = normalise_logits(&[5.0; 12], [1, 3, 4], &SamplingMapConfig::default()).unwrap();
        assert_eq!(map.additional, vec![3; 12]);
        assert_eq!(map.total_samples(), vec![4; 12]);
    }

    /// The backward pass against finite differences of the real-valued normalisation.
    #[test]
    fn gradient_is_the_exact_normalisation_gradient() {
        for cap in [None, Some(4u32)] {
            let dev = Cpu::default();
            let xv: Vec<f32> =
                (0..2 * 6).map(|i| ((i * 7) % 5) as f32 * 0.6 - 1.0 + if i == 3 { 2.5 } else { 0.0 }).collect();
            let r: Vec<f32> = (0..12).map(|i| ((i * 3) % 7) as f32 - 3.0).collect();
            let x: Tensor4 = dev.tensor_from_vec(xv.clone(), (2, 1, 2, 3));
            let cfg = SamplingMapConfig { average_samples: 3.0, cap };
            let (_, s) = sampling_map(x.leaky_trace(), &cfg).unwrap();
            let rt: Tensor4 = dev.tensor_from_vec(r.clone(), (2, 1, 2, 3));
            let g = (s * rt).sum().backward().get(&x).as_vec();
            let b = budget(&cfg, 6).unwrap();
            let loss = |xv: &[f32]| -> f64 {
                xv.chunks(6)
                    .enumerate()
                    .map(|(i, img)| {
                        real_map(img, b, cap).s.iter().zip(&r[i * 6..]).map(|(a, b)| a * *b as f64).sum::<f64>()
                    })
                    .sum()
            };
            for j in 0..12 {
                let h = 1e-3f32;
                let mut p = xv.clone();
                p[j] += h;
                let lp = loss(&p);
                p[j] -= 2.0 * h;
                let lm = loss(&p);
                let fd = (lp - lm) / (2.0 * h as f64);
                assert!((g[j] as f64 - fd).abs() < 1e-3 * (1.0 + fd.abs()), "cap {cap:?} x[{j}]: {} vs {fd}", g[j]);
            }
        }
    }
}
