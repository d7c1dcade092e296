//! Table 1 from per-view results: the mean of every metric per method over the test views,
//! the EQ uniform row, and the paper's numbers beside them; as Markdown and CSV.
//! The headline column is the paper's rMSE (unclipped); the clipped variant sits beside it.

use std::fmt::Write as _;

use serde::{Deserialize, Serialize};

use crate::method::Method;
use crate::metrics::Metrics;
use crate::paired::PairedComparison;
use crate::view::{FootprintCount, ViewResult};

/// The paper's Table 1 (rMSE × 1e-3, mean of 60 test scenes), in [`Method::ALL`] order.
pub const PAPER_TABLE1: [(Method, f64); 4] =
    [(Method::Variance, 9.95), (Method::Sure, 8.86), (Method::Uniform, 7.50), (Method::Ours, 6.26)];
/// The paper's EQ uniform: 6.12 spp on average, reaching rMSE 5.92e-3.
pub const PAPER_EQ: (f64, f64) = (6.12, 5.92);
/// The paper's Table 2: SURE from 1, 2 and 3 initial spp (rMSE × 1e-3).
pub const PAPER_TABLE2: [(u32, f64); 3] = [(1, 8.86), (2, 8.32), (3, 8.08)];

/// One row of Table 1.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Row {
    /// Row label.
    pub label: String,
    /// Mean metrics over the views.
    pub metrics: Metrics,
    /// Mean spp.
    pub mean_spp: f64,
    /// Mean wall time per view (rendering + map + denoiser), seconds.
    pub seconds: f64,
    /// The paper's rMSE × 1e-3, if it reports one.
    pub paper_rmse_e3: Option<f64>,
    /// The paper's spp for this row.
    pub paper_spp: Option<f64>,
}

/// An outside denoiser (the anchor: OIDN) scored on the Uniform method's exact 4-spp
/// inputs of every view, beside dasr's rows.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct OutsideRow {
    /// Row label (e.g. "OIDN").
    pub label: String,
    /// Mean rMSE over the views.
    pub rmse: f64,
    /// Ours' rMSE against this row's, paired over the views.
    pub ours_relative: Option<PairedComparison>,
    /// Pixels of its outputs above the footprint bound, summed over the views, when every
    /// view's score counted them.
    #[serde(default)]
    pub footprint_above: Option<u64>,
}

/// One method's pixels against the footprint bound, summed over the views that counted them
/// ([`crate::view::FootprintCount`]).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct FootprintRow {
    /// The method.
    pub method: Method,
    /// The counts summed.
    pub count: FootprintCount,
    /// The views that counted them (results cached before the count existed do not).
    pub views: usize,
}

/// Table 1 over a set of views.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Table1 {
    /// Number of views averaged.
    pub views: usize,
    /// Variance, SURE, Uniform, Ours, then EQ uniform.
    pub rows: Vec<Row>,
    /// Views where EQ uniform did not reach ours' error within the cap.
    pub eq_capped: usize,
    /// The cap of the EQ search.
    pub eq_max_spp: u32,
    /// Median over views of EQ uniform's spp (capped views at the cap): unlike the mean,
    /// not moved by a view where uniform never reaches ours.
    #[serde(default)]
    pub eq_median_spp: f64,
    /// How many views ours beats each baseline on (by rMSE), in [`Method::ALL`] order.
    pub ours_wins: Vec<(Method, usize)>,
    /// Ours' rMSE against each baseline's on the same views, with a bootstrap interval, in
    /// [`Method::ALL`] order (absent in tables written before it existed).
    #[serde(default)]
    pub ours_relative: Vec<(Method, PairedComparison)>,
    /// Outside denoisers on the Uniform method's inputs ([`Table1::add_outside`]).
    #[serde(default)]
    pub outside: Vec<OutsideRow>,
    /// The method whose denoiser every method used (`dasr_eval::Models::with_one_denoiser`),
    /// if one did; stated under the title.
    #[serde(default)]
    pub one_denoiser: Option<Method>,
    /// The views' film size, when they share one.
    #[serde(default)]
    pub size: Option<(u32, u32)>,
    /// Each method's pixels against the footprint bound, in [`Method::ALL`] order.
    #[serde(default)]
    pub footprint: Vec<FootprintRow>,
}

impl Table1 {
    /// Averages `results` (any order; an empty set gives an empty table).
    pub fn from_results(results: &[ViewResult], eq_max_spp: u32) -> Table1 {
        let mut rows = Vec::new();
        for &(m, paper) in &PAPER_TABLE1 {
            let rs: Vec<_> = results.iter().filter_map(|r| r.method(m)).collect();
            let metrics: Vec<Metrics> = rs.iter().map(|r| r.metrics).collect();
            if let Some(mean) = Metrics::mean(&metrics) {
                let n = rs.len() as f64;
                rows.push(Row {
                    label: m.label().to_string(),
                    metrics: mean,
                    mean_spp: rs.iter().map(|r| r.mean_spp).sum::<f64>() / n,
                    seconds: rs.iter().map(|r| r.times.total()).sum::<f64>() / n,
                    paper_rmse_e3: Some(paper),
                    paper_spp: Some(4.0),
                });
            }
        }
        let eq: Vec<Metrics> = results.iter().map(|r| r.eq_metrics).collect();
        if let Some(mean) = Metrics::mean(&eq) {
            let n = results.len() as f64;
            rows.push(Row {
                label: "EQ uniform".into(),
                metrics: mean,
                mean_spp: results.iter().map(|r| r.eq.stopped_at as f64).sum::<f64>() / n,
                seconds: 0.0,
                paper_rmse_e3: Some(PAPER_EQ.1),
                paper_spp: Some(PAPER_EQ.0),
            });
        }
        let ours_wins = Method::ALL
            .iter()
            .filter(|&&m| m != Method::Ours)
            .map(|&m| {
                let wins = results
                    .iter()
                    .filter(|r| match (r.method(Method::Ours), r.method(m)) {
                        (Some(o), Some(b)) => o.metrics.rmse < b.metrics.rmse,
                        _ => false,
                    })
                    .count();
                (m, wins)
            })
            .collect();
        let ours_relative = Method::ALL
            .iter()
            .filter(|&&m| m != Method::Ours)
            .filter_map(|&m| {
                let (ours, base): (Vec<f64>, Vec<f64>) = results
                    .iter()
                    .filter_map(|r| Some((r.method(Method::Ours)?.metrics.rmse, r.method(m)?.metrics.rmse)))
                    .unzip();
                Some((m, PairedComparison::new(&ours, &base)?))
            })
            .collect();
        let footprint = Method::ALL
            .iter()
            .map(|&m| {
                let counted: Vec<FootprintCount> =
                    results.iter().filter_map(|r| r.method(m).and_then(|r| r.footprint)).collect();
                FootprintRow {
                    method: m,
                    count: FootprintCount {
                        above: counted.iter().map(|c| c.above).sum(),
                        at_bound: counted.iter().map(|c| c.at_bound).sum(),
                    },
                    views: counted.len(),
                }
            })
            .collect();
        let size = results.first().map(|r| (r.width, r.height));
        let size = size.filter(|&(w, h)| results.iter().all(|r| (r.width, r.height) == (w, h)));
        Table1 {
            size,
            footprint,
            views: results.len(),
            rows,
            eq_capped: results.iter().filter(|r| r.eq.spp.is_none()).count(),
            eq_max_spp,
            eq_median_spp: median(results.iter().map(|r| r.eq.stopped_at as f64).collect()),
            ours_wins,
            ours_relative,
            outside: Vec::new(),
            one_denoiser: None,
        }
    }

    /// Adds an outside denoiser's row from its rMSE per view (`scores`, by view name), which
    /// must cover every view of `results`; otherwise the views missing are the error.
    /// `footprint_above` is its outputs' pixels above the footprint bound per view, where its
    /// scores counted them (the row reports their sum when every view has one).
    pub fn add_outside(
        &mut self,
        label: &str,
        results: &[ViewResult],
        scores: &std::collections::BTreeMap<String, f64>,
        footprint_above: &std::collections::BTreeMap<String, u64>,
    ) -> std::result::Result<(), Vec<String>> {
        let missing: Vec<String> =
            results.iter().filter(|r| !scores.contains_key(&r.view)).map(|r| r.view.clone()).collect();
        if !missing.is_empty() || results.is_empty() {
            return Err(missing);
        }
        let theirs: Vec<f64> = results.iter().map(|r| scores[&r.view]).collect();
        let ours: Vec<f64> = results.iter().filter_map(|r| r.method(Method::Ours).map(|m| m.metrics.rmse)).collect();
        self.outside.push(OutsideRow {
            label: label.to_string(),
            rmse: theirs.iter().sum::<f64>() / theirs.len() as f64,
            ours_relative: PairedComparison::new(&ours, &theirs),
            footprint_above: results.iter().map(|r| footprint_above.get(&r.view).copied()).sum::<Option<u64>>(),
        });
        Ok(())
    }

    /// The table as Markdown, with a note on which rMSE it shows.
    pub fn to_markdown(&self) -> String {
        let mut s = String::new();
        let size = self.size.map(|(w, h)| format!(" at {w}x{h}")).unwrap_or_default();
        let _ = writeln!(s, "Table 1 on {} test views{size} (mean per view; rMSE × 1e-3).", self.views);
        if let Some(m) = self.one_denoiser {
            let _ = writeln!(s, "{}", one_denoiser_note(m));
        }
        let _ = writeln!(
            s,
            "`rMSE` is the paper's relative MSE, mean of (x − y)² / (y² + 0.01) on linear images; \
             `rMSE clip` is the same after clipping both images to [0, 1], as the public copy of the \
             authors' code computes it. PSNR and SSIM are on clipped images. `paper` is the paper's \
             Table 1 (its own 60 test scenes, 512x512, a GPU-trained network): compare the order and the \
             ratios, not the values.\n"
        );
        let _ = writeln!(s, "| method | spp | rMSE | paper rMSE | rMSE clip | PSNR dB | SMAPE | SSIM | s/view |");
        let _ = writeln!(s, "|---|---:|---:|---:|---:|---:|---:|---:|---:|");
        for r in &self.rows {
            let paper = match (r.paper_rmse_e3, r.paper_spp) {
                (Some(e), Some(spp)) if r.label == "EQ uniform" => format!("{e:.2} at {spp:.2} spp"),
                (Some(e), _) => format!("{e:.2}"),
                _ => "–".into(),
            };
            let secs = if r.seconds > 0.0 { format!("{:.2}", r.seconds) } else { "–".into() };
            let _ = writeln!(
                s,
                "| {} | {:.2} | {:.2} | {} | {:.2} | {:.2} | {:.4} | {:.4} | {} |",
                r.label,
                r.mean_spp,
                r.metrics.rmse * 1e3,
                paper,
                r.metrics.rmse_clipped * 1e3,
                r.metrics.psnr,
                r.metrics.smape,
                r.metrics.ssim,
                secs
            );
        }
        for o in &self.outside {
            let _ = writeln!(
                s,
                "| {} on Uniform's 4-spp inputs | 4.00 | {:.2} | – | – | – | – | – | – |",
                o.label,
                o.rmse * 1e3
            );
        }
        if self.views > 0 {
            let wins: Vec<String> =
                self.ours_wins.iter().map(|(m, w)| format!("{} on {w}/{}", m.label(), self.views)).collect();
            let _ = writeln!(s, "\nOurs has a lower rMSE than {}.", wins.join(", "));
            if !self.ours_relative.is_empty() {
                let _ = writeln!(
                    s,
                    "\nOurs' rMSE relative to each method on the same views: the ratio of the means and the \
                     geometric mean of the per-view ratios, each with a 95 % interval from a paired bootstrap over \
                     views ({} resamples, seed {}). The mean is dominated by the views of largest error; the \
                     geometric mean is the ratio on a typical view. Below 1 is better for Ours; an interval that \
                     contains 1 is not a difference these views can resolve.\n",
                    crate::paired::RESAMPLES,
                    crate::paired::SEED
                );
                let _ = writeln!(
                    s,
                    "| Ours against | ratio of means | 95 % interval | geometric mean of ratios | 95 % interval |"
                );
                let _ = writeln!(s, "|---|---:|---:|---:|---:|");
                let outside = self.outside.iter().filter_map(|o| o.ours_relative.map(|c| (o.label.clone(), c)));
                let rows = self.ours_relative.iter().map(|(m, c)| (m.label().to_string(), *c)).chain(outside);
                for (label, c) in rows {
                    let _ = writeln!(
                        s,
                        "| {} | {:.3} | {:.3} – {:.3} | {:.3} | {:.3} – {:.3} |",
                        label,
                        c.ratio_of_means,
                        c.ci_low,
                        c.ci_high,
                        c.geometric_mean_ratio,
                        c.geometric_ci_low,
                        c.geometric_ci_high
                    );
                }
                let _ = writeln!(s);
            }
            if self.footprint.iter().any(|f| f.views > 0) {
                let mut counts: Vec<String> = self
                    .footprint
                    .iter()
                    .map(|f| {
                        let partial =
                            if f.views < self.views { format!(" ({} views)", f.views) } else { String::new() };
                        format!("{} {} ({} at it){partial}", f.method.label(), f.count.above, f.count.at_bound)
                    })
                    .collect();
                counts
                    .extend(self.outside.iter().filter_map(|o| o.footprint_above.map(|n| format!("{} {n}", o.label))));
                let _ = writeln!(
                    s,
                    "Light created: pixels with a channel above {} times the brightest noisy input of that channel \
                     within {} pixels, summed over the views (in brackets, pixels at that bound, where the kernel \
                     denoisers' clamp acted): {}.\n",
                    dasr_nn::kernel_prediction::FOOTPRINT_ENERGY_FACTOR,
                    crate::view::FOOTPRINT_RADIUS,
                    counts.join("; ")
                );
            }
            let _ = writeln!(
                s,
                "EQ uniform: the smallest uniform spp whose denoised rMSE (uniform denoiser) is at most ours, \
                 searched up to {} spp; {} of {} views did not reach it and count as {} spp. \
                 Median over views: {} spp.",
                self.eq_max_spp, self.eq_capped, self.views, self.eq_max_spp, self.eq_median_spp
            );
        }
        s
    }

    /// The table as CSV (one row per method; our rMSE values unscaled, the paper's × 1e-3 as it prints them).
    pub fn to_csv(&self) -> String {
        let mut s = String::from(
            "method,mean_spp,rmse,rmse_clipped,psnr_db,smape,ssim,seconds_per_view,paper_rmse_e3,paper_spp\n",
        );
        for r in &self.rows {
            let opt = |v: Option<f64>, scale: f64| v.map(|v| format!("{}", v * scale)).unwrap_or_default();
            let _ = writeln!(
                s,
                "{},{},{},{},{},{},{},{},{},{}",
                r.label,
                r.mean_spp,
                r.metrics.rmse,
                r.metrics.rmse_clipped,
                r.metrics.psnr,
                r.metrics.smape,
                r.metrics.ssim,
                r.seconds,
                opt(r.paper_rmse_e3, 1.0),
                opt(r.paper_spp, 1.0)
            );
        }
        s
    }
}

/// The median of `v` (the mean of the middle two for an even count; 0 for none).
fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    match v.len() {
        0 => 0.0,
        n if n % 2 == 1 => v[n / 2],
        n => 0.5 * (v[n / 2 - 1] + v[n / 2]),
    }
}

/// Per-view CSV: one line per view and method (plus EQ), every metric.
pub fn per_view_csv(results: &[ViewResult]) -> String {
    let mut s = String::from(
        "view,method,mean_spp,rmse,rmse_clipped,psnr_db,smape,ssim,noisy_rmse,t_render_initial,t_map,t_render_adaptive,t_denoise\n",
    );
    for r in results {
        for m in &r.methods {
            let (x, t) = (&m.metrics, &m.times);
            let _ = writeln!(
                s,
                "{},{},{},{},{},{},{},{},{},{},{},{},{}",
                r.view,
                m.method.name(),
                m.mean_spp,
                x.rmse,
                x.rmse_clipped,
                x.psnr,
                x.smape,
                x.ssim,
                m.noisy_metrics.rmse,
                t.render_initial,
                t.map,
                t.render_adaptive,
                t.denoise
            );
        }
        let x = &r.eq_metrics;
        let _ = writeln!(
            s,
            "{},eq-uniform,{},{},{},{},{},{},,,,,",
            r.view, r.eq.stopped_at, x.rmse, x.rmse_clipped, x.psnr, x.smape, x.ssim
        );
    }
    s
}

/// The sentence a table made with one method's denoiser for every method
/// (`Models::with_one_denoiser`) carries under its title.
pub fn one_denoiser_note(m: Method) -> String {
    format!(
        "**Every method, EQ uniform included, is denoised by {}' denoiser** (`--one-denoiser {}`): this table \
         compares sampling maps alone, not how well each method's own denoiser was trained.",
        m.label(),
        m.name()
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::method::{EqUniform, PhaseTimes};
    use crate::view::MethodResult;

    fn metrics(rmse: f64) -> Metrics {
        Metrics { rmse, rmse_clipped: rmse / 2.0, psnr: 30.0, smape: 0.1, ssim: 0.9 }
    }

    fn view(name: &str, rmses: [f64; 4], eq_spp: Option<u32>) -> ViewResult {
        let methods = Method::ALL
            .iter()
            .zip(rmses)
            .map(|(&method, r)| MethodResult {
                method,
                metrics: metrics(r),
                noisy_metrics: metrics(10.0 * r),
                mean_spp: 4.0,
                times: PhaseTimes { render_initial: 1.0, map: 0.5, render_adaptive: 2.0, denoise: 0.5 },
                footprint: Some(FootprintCount { above: 0, at_bound: 2 }),
            })
            .collect();
        ViewResult {
            view: name.into(),
            width: 8,
            height: 8,
            seed: 1,
            methods,
            eq: EqUniform {
                target: rmses[3],
                spp: eq_spp,
                stopped_at: eq_spp.unwrap_or(64),
                rmse: 0.0,
                evaluations: vec![],
            },
            eq_metrics: metrics(rmses[3]),
            seconds: 4.0,
            reference: None,
        }
    }

    #[test]
    fn rows_are_means_over_views_in_the_papers_order() {
        let t = Table1::from_results(
            &[view("a", [0.010, 0.008, 0.006, 0.004], Some(6)), view("b", [0.020, 0.012, 0.010, 0.012], None)],
            64,
        );
        let labels: Vec<&str> = t.rows.iter().map(|r| r.label.as_str()).collect();
        assert_eq!(labels, ["Variance", "SURE", "Uniform", "Ours", "EQ uniform"]);
        assert!((t.rows[0].metrics.rmse - 0.015).abs() < 1e-15);
        assert!((t.rows[3].metrics.rmse - 0.008).abs() < 1e-15);
        assert_eq!(t.rows[0].seconds, 4.0);
        assert_eq!(t.rows[4].mean_spp, 35.0); // (6 + 64) / 2, capped views at the cap
        assert_eq!(t.eq_capped, 1);
        assert_eq!(t.eq_median_spp, 35.0);
        assert_eq!((median(vec![3.0, 1.0, 2.0]), median(vec![]), median(vec![4.0, 2.0, 64.0, 3.0])), (2.0, 0.0, 3.5));
        // Ours beats variance on both, SURE on one, uniform on one.
        assert_eq!(t.ours_wins, vec![(Method::Variance, 2), (Method::Sure, 1), (Method::Uniform, 1)]);
        // Ours' mean 0.008 against variance's 0.015, uniform's 0.008.
        let rel: Vec<(Method, f64)> = t.ours_relative.iter().map(|(m, c)| (*m, c.ratio_of_means)).collect();
        assert_eq!(rel.len(), 3);
        assert!((rel[0].1 - 0.008 / 0.015).abs() < 1e-12 && (rel[2].1 - 1.0).abs() < 1e-12, "{rel:?}");
        let md = t.to_markdown();
        assert!(md.contains("| Ours | 4.00 | 8.00 | 6.26 |"), "{md}");
        assert!(md.contains("5.92 at 6.12 spp"));
        assert!(md.contains("| Uniform | 1.000 |"), "{md}");
        // the views' size and the footprint counts, summed over the views
        assert_eq!(t.size, Some((8, 8)));
        assert!(md.contains("Table 1 on 2 test views at 8x8"), "{md}");
        assert_eq!(
            t.footprint[3],
            FootprintRow { method: Method::Ours, count: FootprintCount { above: 0, at_bound: 4 }, views: 2 }
        );
        assert!(md.contains("Ours 0 (4 at it)"), "{md}");
        let csv = t.to_csv();
        assert_eq!(csv.lines().count(), 6);
        assert!(csv.lines().nth(4).unwrap().starts_with("Ours,4,0.008,0.004,"));
    }

    #[test]
    fn an_empty_set_gives_an_empty_table() {
        let t = Table1::from_results(&[], 64);
        assert!(t.rows.is_empty());
        assert!(t.to_markdown().contains("0 test views"));
    }

    #[test]
    fn per_view_csv_has_a_line_per_method_and_eq() {
        let csv = per_view_csv(&[view("a", [0.01, 0.01, 0.01, 0.01], Some(3))]);
        assert_eq!(csv.lines().count(), 1 + 5);
        assert!(csv.lines().last().unwrap().starts_with("a,eq-uniform,3,"));
    }

    #[test]
    fn an_outside_row_needs_every_view_and_is_compared_with_ours() {
        let results = vec![view("a", [4.0, 3.0, 2.0, 1.0], Some(6)), view("b", [4.0, 3.0, 2.0, 3.0], Some(6))];
        let mut t = Table1::from_results(&results, 64);
        let partial: std::collections::BTreeMap<String, f64> = [("a".to_string(), 2.0)].into();
        let none = std::collections::BTreeMap::new();
        assert_eq!(t.add_outside("OIDN", &results, &partial, &none), Err(vec!["b".to_string()]));
        assert!(t.outside.is_empty());
        let all: std::collections::BTreeMap<String, f64> = [("a".to_string(), 2.0), ("b".to_string(), 2.0)].into();
        // a footprint count on one view only is no count for the row
        let one: std::collections::BTreeMap<String, u64> = [("a".to_string(), 5)].into();
        t.add_outside("OIDN", &results, &all, &one).unwrap();
        assert_eq!(t.outside[0].footprint_above, None);
        let both: std::collections::BTreeMap<String, u64> = [("a".to_string(), 5), ("b".to_string(), 1)].into();
        t.outside.clear();
        t.add_outside("OIDN", &results, &all, &both).unwrap();
        let o = &t.outside[0];
        assert_eq!(o.footprint_above, Some(6));
        assert!(t.to_markdown().contains("; OIDN 6."), "{}", t.to_markdown());
        assert_eq!(o.rmse, 2.0);
        assert_eq!(o.ours_relative.unwrap().ratio_of_means, 1.0); // ours: mean of 1 and 3
        let md = t.to_markdown();
        assert!(md.contains("| OIDN on Uniform's 4-spp inputs | 4.00 | 2000.00 |"), "{md}");
        assert!(md.contains("| OIDN | 1.000 |"), "{md}");
    }
}
