//! Whether a validation gain over a phase's start is one the validation views can resolve:
//! a 95 % paired bootstrap over the views of the mean per-view score difference. With 8
//! validation views the noise of a mean score is as large as the gains a fine-tune selects
//! (`docs/study.md` §2: the Uniform fine-tune lowered the validation rMSE by
//! 0.8 % and raised the test views' by 7 %), so a phase that uses it leaves its start only for
//! a gain whose whole interval is a gain.

use rand::{Rng, SeedableRng};

use crate::data::TrainRng;

/// Bootstrap resamples of the views.
const RESAMPLES: usize = 2000;

/// True when `candidate` (one score per validation view, lower is better) beats `start` (the
/// same views) by a gain the views resolve: the upper end of the 95 % interval of a paired
/// bootstrap (seeded, so deterministic) of the mean difference `candidate − start` is below 0.
/// Mismatched or empty inputs, or any non-finite score, are never a resolvable gain.
pub fn resolvable_gain(start: &[f64], candidate: &[f64]) -> bool {
    let n = start.len();
    if n == 0 || candidate.len() != n || start.iter().chain(candidate).any(|v| !v.is_finite()) {
        return false;
    }
    let diff: Vec<f64> = candidate.iter().zip(start).map(|(c, s)| c - s).collect();
    let mut rng = TrainRng::seed_from_u64(0x5E1E_C7);
    let mut means: Vec<f64> =
        (0..RESAMPLES).map(|_| (0..n).map(|_| diff[rng.gen_range(0..n)]).sum::<f64>() / n as f64).collect();
    means.sort_by(f64::total_cmp);
    means[(RESAMPLES as f64 * 0.975) as usize - 1] < 0.0
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn only_a_gain_on_most_views_is_resolvable() {
        let start = [1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0];
        // 2 % better on every view
        let better: Vec<f64> = start.iter().map(|s| s * 0.98).collect();
        assert!(resolvable_gain(&start, &better));
        // a lower mean carried by one view, the others a little worse: not resolvable
        let mut one = start.map(|s| s * 1.01);
        one[7] = 6.0;
        assert!(one.iter().sum::<f64>() < start.iter().sum::<f64>());
        assert!(!resolvable_gain(&start, &one));
        // equal, worse, mismatched, empty or non-finite: never
        assert!(!resolvable_gain(&start, &start));
        assert!(!resolvable_gain(&start, &start.map(|s| s * 1.1)));
        assert!(!resolvable_gain(&start, &better[..7]));
        assert!(!resolvable_gain(&[], &[]));
        let mut nan = better.clone();
        nan[0] = f64::NAN;
        assert!(!resolvable_gain(&start, &nan));
        // deterministic
        assert_eq!(resolvable_gain(&start, &one), resolvable_gain(&start, &one));
    }
}
