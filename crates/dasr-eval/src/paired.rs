//! How sure a difference between two methods' mean errors is, from the same test views.
//!
//! Table 1 compares means over a few dozen views, and a mean rMSE is dominated by its worst
//! views: two methods 2 % apart may differ by less than one view's noise. This file gives,
//! for a pair of methods measured on the same views, the ratio of their mean errors with a
//! 95 % interval from a paired bootstrap over views (views resampled with replacement, the
//! pairing kept), and the geometric mean of the per-view ratios, which no single view
//! dominates, with its interval from the same resamples. The bootstrap is seeded, so the
//! table is the same on every run.
//!
//! It knows nothing of images or methods: it takes two slices of per-view errors.

use rand::{Rng, SeedableRng};
use rand_pcg::Pcg64;
use serde::{Deserialize, Serialize};

/// Bootstrap resamples behind the interval.
pub const RESAMPLES: usize = 4000;
/// Seed of the bootstrap.
pub const SEED: u64 = 2018;

/// `a` against `b` over the same views.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct PairedComparison {
    /// mean(a) / mean(b).
    pub ratio_of_means: f64,
    /// 2.5th percentile of the ratio over bootstrap resamples of the views.
    pub ci_low: f64,
    /// 97.5th percentile.
    pub ci_high: f64,
    /// exp(mean(ln(a_i / b_i))): the typical per-view ratio.
    pub geometric_mean_ratio: f64,
    /// 2.5th percentile of the geometric mean over the same resamples.
    pub geometric_ci_low: f64,
    /// 97.5th percentile.
    pub geometric_ci_high: f64,
}

impl PairedComparison {
    /// Compares `a` with `b` (paired by index). `None` when the slices differ in length, are
    /// empty, or hold a value that is not finite and positive (a ratio would be meaningless).
    pub fn new(a: &[f64], b: &[f64]) -> Option<PairedComparison> {
        let n = a.len();
        if n == 0 || b.len() != n || a.iter().chain(b).any(|&x| !(x.is_finite() && x > 0.0)) {
            return None;
        }
        let ratio_of_means = a.iter().sum::<f64>() / b.iter().sum::<f64>();
        let log_ratio: Vec<f64> = a.iter().zip(b).map(|(x, y)| (x / y).ln()).collect();
        let mut rng = Pcg64::seed_from_u64(SEED);
        let (mut means, mut geometric): (Vec<f64>, Vec<f64>) = (0..RESAMPLES)
            .map(|_| {
                let (sa, sb, sl) = (0..n)
                    .map(|_| rng.gen_range(0..n))
                    .fold((0.0, 0.0, 0.0), |(sa, sb, sl), i| (sa + a[i], sb + b[i], sl + log_ratio[i]));
                (sa / sb, (sl / n as f64).exp())
            })
            .unzip();
        means.sort_by(f64::total_cmp);
        geometric.sort_by(f64::total_cmp);
        let quantile = |v: &[f64], q: f64| v[((q * (RESAMPLES - 1) as f64).round() as usize).min(RESAMPLES - 1)];
        let log_mean = log_ratio.iter().sum::<f64>() / n as f64;
        Some(PairedComparison {
            ratio_of_means,
            ci_low: quantile(&means, 0.025),
            ci_high: quantile(&means, 0.975),
            geometric_mean_ratio: log_mean.exp(),
            geometric_ci_low: quantile(&geometric, 0.025),
            geometric_ci_high: quantile(&geometric, 0.975),
        })
    }

    /// Whether the interval of the ratio of means excludes 1: `a` is then reliably better
    /// (below) or worse (above) in mean error.
    pub fn is_significant(&self) -> bool {
        self.ci_high < 1.0 || self.ci_low > 1.0
    }

    /// Whether the interval of the geometric mean excludes 1: `a` is then reliably better or
    /// worse on a typical view.
    pub fn is_typically_significant(&self) -> bool {
        self.geometric_ci_high < 1.0 || self.geometric_ci_low > 1.0
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn equal_errors_give_one_with_a_degenerate_interval() {
        let a = [1.0, 2.0, 3.0, 4.0];
        let c = PairedComparison::new(&a, &a).unwrap();
        assert_eq!((c.ratio_of_means, c.ci_low, c.ci_high, c.geometric_mean_ratio), (1.0, 1.0, 1.0, 1.0));
        assert_eq!((c.geometric_ci_low, c.geometric_ci_high), (1.0, 1.0));
        assert!(!c.is_significant() && !c.is_typically_significant());
    }

    #[test]
    fn a_uniform_scale_is_recovered_exactly_and_is_significant() {
        let b: Vec<f64> = (1..=30).map(|i| i as f64 * 0.37).collect();
        let a: Vec<f64> = b.iter().map(|x| 0.9 * x).collect();
        let c = PairedComparison::new(&a, &b).unwrap();
        for v in
            [c.ratio_of_means, c.ci_low, c.ci_high, c.geometric_mean_ratio, c.geometric_ci_low, c.geometric_ci_high]
        {
            assert!((v - 0.9).abs() < 1e-12, "{c:?}");
        }
        assert!(c.is_significant() && c.is_typically_significant());
    }

    #[test]
    fn one_outlier_view_moves_the_mean_ratio_not_the_geometric_mean() {
        // 39 views where a is 5 % better, one where it is 1.5x worse on a large error.
        let mut b = vec![1.0; 40];
        let mut a = vec![0.95; 40];
        b[0] = 20.0;
        a[0] = 30.0;
        let c = PairedComparison::new(&a, &b).unwrap();
        assert!(c.ratio_of_means > 1.1, "{c:?}");
        assert!(c.geometric_mean_ratio < 0.97, "{c:?}");
        // The interval spans the outlier's inclusion and exclusion: the mean is not resolved.
        assert!(c.ci_low < 1.0 && c.ci_high > 1.2, "{c:?}");
        assert!(!c.is_significant());
        // On a typical view a is better, and the 39 views say so reliably: the geometric
        // mean's interval lies below 1 even in resamples with three copies of the outlier.
        assert!(c.geometric_ci_low < c.geometric_mean_ratio && c.geometric_mean_ratio < c.geometric_ci_high, "{c:?}");
        assert!(c.is_typically_significant(), "{c:?}");
        // With the outlier 3x worse, three copies of it outweigh the rest: not resolved.
        a[0] = 60.0;
        assert!(!PairedComparison::new(&a, &b).unwrap().is_typically_significant());
    }

    #[test]
    fn the_interval_contains_the_point_estimate_and_is_reproducible() {
        let b: Vec<f64> = (0..40).map(|i| 1.0 + ((i * 7919) % 13) as f64 / 5.0).collect();
        let a: Vec<f64> = b.iter().enumerate().map(|(i, x)| x * (1.0 + ((i % 5) as f64 - 2.0) * 0.05)).collect();
        let c = PairedComparison::new(&a, &b).unwrap();
        assert!(c.ci_low <= c.ratio_of_means && c.ratio_of_means <= c.ci_high, "{c:?}");
        assert!(c.geometric_ci_low <= c.geometric_mean_ratio && c.geometric_mean_ratio <= c.geometric_ci_high, "{c:?}");
        assert_eq!(Some(c), PairedComparison::new(&a, &b));
    }

    #[test]
    fn bad_input_gives_none() {
        assert_eq!(PairedComparison::new(&[], &[]), None);
        assert_eq!(PairedComparison::new(&[1.0], &[1.0, 2.0]), None);
        assert_eq!(PairedComparison::new(&[1.0, f64::NAN], &[1.0, 2.0]), None);
        assert_eq!(PairedComparison::new(&[1.0, 0.0], &[1.0, 2.0]), None);
    }
}
