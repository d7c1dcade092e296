//! Turning real-valued sampling densities into an integer map of additional
//! samples whose total is exactly the budget.
//!
//! Rounding (documented, total-preserving): the budget B is split in
//! proportion to the weights, t_p = B w_p / Σ w; with a per-pixel cap, pixels
//! whose share exceeds the cap are fixed at the cap and the rest of the
//! budget is shared again among the others (water-filling) until none
//! exceeds it. Then every pixel gets ⌊t_p⌋ and the B − Σ⌊t_p⌋ samples left go
//! to the largest fractional parts (ties to the lower pixel index), which is
//! the integer map closest to t in L1 with the exact total.
//! All-zero (or all-equal) weights give the uniform map.

use crate::error::{BaselineError, Result};

/// Distributes `total` samples over pixels in proportion to `weights`
/// (non-negative, finite), with an optional per-pixel `cap`.
pub fn distribute(weights: &[f32], total: u64, cap: Option<u32>) -> Result<Vec<u32>> {
    let m = weights.len();
    if m == 0 {
        return if total == 0 {
            Ok(Vec::new())
        } else {
            Err(BaselineError::Budget(format!("{total} samples for an empty image")))
        };
    }
    if let Some(i) = weights.iter().position(|w| !w.is_finite() || *w < 0.0) {
        return Err(BaselineError::Budget(format!(
            "weight {} at pixel index {i} is not a finite non-negative number",
            weights[i]
        )));
    }
    if let Some(cap) = cap {
        if (cap as u64) * (m as u64) < total {
            return Err(BaselineError::Budget(format!("{total} samples cannot fit {m} pixels capped at {cap}")));
        }
    }
    let sum: f64 = weights.iter().map(|&w| w as f64).sum();
    let w: Vec<f64> = if sum > 0.0 { weights.iter().map(|&x| x as f64).collect() } else { vec![1.0; m] };
    let mut fixed = vec![false; m];
    let mut targets = vec![0.0f64; m];
    let mut remaining = total as f64;
    loop {
        let free: f64 = w.iter().zip(&fixed).filter(|(_, f)| !**f).map(|(x, _)| *x).sum();
        let free_count = fixed.iter().filter(|f| !**f).count();
        let mut changed = false;
        for p in 0..m {
            if fixed[p] {
                continue;
            }
            targets[p] = if free > 0.0 { remaining * w[p] / free } else { remaining / free_count as f64 };
        }
        if let Some(cap) = cap {
            for p in 0..m {
                if !fixed[p] && targets[p] > cap as f64 {
                    fixed[p] = true;
                    targets[p] = cap as f64;
                    remaining -= cap as f64;
                    changed = true;
                }
            }
        }
        if !changed {
            break;
        }
    }
    let mut counts: Vec<u32> = targets.iter().map(|&t| t.floor() as u32).collect();
    let mut assigned: u64 = counts.iter().map(|&c| c as u64).sum();
    // Float rounding can only overshoot by a sample or two; take them back
    // from the smallest fractional parts.
    let mut p = 0;
    while assigned > total {
        let q = (0..m)
            .filter(|&q| counts[q] > 0)
            .min_by(|&a, &b| {
                (targets[a] - targets[a].floor()).total_cmp(&(targets[b] - targets[b].floor())).then(a.cmp(&b))
            })
            .unwrap_or(p);
        counts[q] -= 1;
        targets[q] = counts[q] as f64;
        assigned -= 1;
        p = q;
    }
    let mut left = total - assigned;
    if left > 0 {
        // The `left` pixels with the largest fractional parts (ties to the
        // lower index: a total order, so the set is unique). Selecting them is
        // O(m); only a cap that leaves fewer candidates than samples needs
        // more than one round.
        while left > 0 {
            let frac = |p: usize| targets[p] - targets[p].floor();
            let by_fraction = |a: &usize, b: &usize| frac(*b).total_cmp(&frac(*a)).then(a.cmp(b));
            let mut order: Vec<usize> = (0..m).filter(|&p| cap.is_none_or(|c| counts[p] < c)).collect();
            let take = (left as usize).min(order.len());
            if take < order.len() {
                order.select_nth_unstable_by(take, by_fraction);
            }
            for &p in &order[..take] {
                counts[p] += 1;
            }
            left -= take as u64;
            // A second round (only under a cap) must not favour the same
            // pixels' fractions again: from here on shares are integral.
            for p in 0..m {
                targets[p] = counts[p] as f64;
            }
        }
    }
    debug_assert_eq!(counts.iter().map(|&c| c as u64).sum::<u64>(), total);
    Ok(counts)
}
