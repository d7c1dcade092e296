//! `cargo xtask bench`: wall time (rendering plus network or filter) against rMSE for every
//! method at average 4, 8 and 16 spp on the showcase scenes, as CSV, a plot and a Markdown
//! summary with the break-even cost of one spp: how expensive rendering must be per sample
//! for adaptive sampling to pay for its sampling-map network on this CPU.
//!
//! Break-even: at budget B, ours reaches rMSE e; uniform needs n(e) spp for the same error
//! (interpolated log-log on the uniform curve). Ours costs its map on top of B spp; uniform
//! costs n(e) − B more spp. So adaptive wins at equal time when one spp costs more than
//! t_map / (n(e) − B), and never when n(e) ≤ B. Timings are medians of `--repeats` runs.
//!
//! `--equal-time` runs the other benchmark instead (`equal_time_cmd.rs`): dasr against uniform
//! + OIDN at equal wall time, on scenes rendered at several sizes.

use std::time::Instant;

use anyhow::bail;
use clap::Args;
use dasr_eval::figures::{self, method_colour, Series};
use dasr_eval::method::{render_initial, run_method};
use dasr_eval::metrics::rmse;
use dasr_eval::report::write_text;
use dasr_eval::{Method, MethodConfig};
use dasr_render::Renderer;

use crate::equal_time_cmd::{self, EqualTimeArgs};
use crate::reproduce_cmd::{EvalArgs, EvalContext};

#[derive(Args)]
pub struct BenchArgs {
    #[command(flatten)]
    pub eval: EvalArgs,
    #[command(flatten)]
    pub equal_time: EqualTimeArgs,
    /// Average total spp budgets. The break-even cost at a budget needs the uniform error at a
    /// larger one, so the largest budget's row is an upper bound or unknown.
    #[arg(long, value_delimiter = ',', default_value = "4,8,16,32")]
    pub budgets: Vec<u32>,
    /// Runs per measurement (the median time is kept; the images are identical).
    #[arg(long, default_value_t = 3)]
    pub repeats: u32,
}

struct Point {
    view: String,
    method: Method,
    budget: u32,
    rmse: f64,
    seconds: f64,
    map: f64,
    denoise: f64,
    render: f64,
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

/// The uniform spp reaching `target` on a uniform curve (spp, rMSE), interpolated log-log;
/// `None` if the target is below the curve's end (more spp than measured would be needed).
fn uniform_spp_for(curve: &[(f64, f64)], target: f64) -> Option<f64> {
    if curve.is_empty() {
        return None;
    }
    if target >= curve[0].1 {
        return Some(curve[0].0 * (curve[0].1 / target).max(0.0)); // at or below the first budget
    }
    for w in curve.windows(2) {
        let ((s0, e0), (s1, e1)) = (w[0], w[1]);
        if target <= e0 && target >= e1 {
            let t = if e0 == e1 { 0.0 } else { (target.ln() - e0.ln()) / (e1.ln() - e0.ln()) };
            return Some((s0.ln() + t * (s1.ln() - s0.ln())).exp());
        }
    }
    None
}

pub fn run(args: BenchArgs) -> anyhow::Result<()> {
    if args.equal_time.equal_time {
        let weights = args.eval.weights.clone().unwrap_or_else(|| format!("models/{}", args.eval.profile).into());
        return equal_time_cmd::run(
            &args.equal_time,
            &args.budgets,
            args.repeats,
            &weights,
            &args.eval.inference,
            &args.eval.out,
        );
    }
    let ctx = EvalContext::load(&args.eval)?;
    let views = ctx.showcase_views();
    if args.budgets.iter().any(|&b| b < 2) {
        bail!("--budgets must be at least 2 spp (1 initial + additional)");
    }
    let start = Instant::now();
    let mut points = Vec::new();
    let mut spp_cost = Vec::new(); // (view, seconds per spp of the whole image)
    for view in &views {
        let (reference, _, prepared, settings) = ctx.view_setup(view)?;
        let renderer = Renderer::new(&prepared, settings);
        for &b in &args.budgets {
            let cfg = MethodConfig { initial_spp: 1, additional_spp: b - 1, ..ctx.cfg.clone() };
            for &m in Method::ALL {
                let mut runs = Vec::new();
                for _ in 0..args.repeats.max(1) {
                    let initial = render_initial(&renderer, 1)?;
                    runs.push(run_method(&renderer, &ctx.models, m, &initial, &cfg)?);
                }
                let e = rmse(&runs[0].denoised, &reference)?;
                let t = |f: fn(&dasr_eval::PhaseTimes) -> f64| median(runs.iter().map(|r| f(&r.times)).collect());
                let p = Point {
                    view: view.name.clone(),
                    method: m,
                    budget: b,
                    rmse: e,
                    seconds: t(|t| t.total()),
                    map: t(|t| t.map),
                    denoise: t(|t| t.denoise),
                    render: t(|t| t.render_initial + t.render_adaptive),
                };
                if m == Method::Uniform {
                    spp_cost.push((view.name.clone(), p.render / b as f64));
                }
                println!(
                    "{} {:8} {:2} spp: rMSE {:.2}e-3 in {:.3}s (render {:.3}, map {:.3}, denoise {:.3})",
                    view.name,
                    m.label(),
                    b,
                    e * 1e3,
                    p.seconds,
                    p.render,
                    p.map,
                    p.denoise
                );
                points.push(p);
            }
        }
    }
    let out = &ctx.args.out;
    let mut csv =
        String::from("view,method,budget_spp,rmse,seconds_total,seconds_render,seconds_map,seconds_denoise\n");
    for p in &points {
        csv.push_str(&format!(
            "{},{},{},{},{},{},{},{}\n",
            p.view,
            p.method.name(),
            p.budget,
            p.rmse,
            p.seconds,
            p.render,
            p.map,
            p.denoise
        ));
    }
    write_text(&out.join("bench.csv"), &csv)?;

    // Mean over the views per method and budget, for the plot and the summary.
    let mean = |m: Method, b: u32, f: fn(&Point) -> f64| -> f64 {
        let v: Vec<f64> = points.iter().filter(|p| p.method == m && p.budget == b).map(f).collect();
        v.iter().sum::<f64>() / v.len().max(1) as f64
    };
    let series: Vec<Series> = Method::ALL
        .iter()
        .map(|&m| Series {
            label: m.label().to_string(),
            colour: method_colour(m),
            points: args.budgets.iter().map(|&b| (mean(m, b, |p| p.seconds), mean(m, b, |p| p.rmse))).collect(),
        })
        .collect();
    figures::line_plot(
        &out.join("bench.png"),
        &format!("Wall time against rMSE at {:?} spp (mean of {} scenes)", args.budgets, views.len()),
        "seconds per image (render + map + denoise)",
        "rMSE (denoised)",
        &series,
        false,
        true,
    )?;

    let mut md = format!(
        "# Run time against error\n\n`cargo xtask bench --profile {} --weights {}`; {} scenes at {}x{}, median of {} runs, \
         {} threads, load average {}.\n{}\n| method | spp | rMSE ×1e-3 | s total | s render | s map | s denoise |\n|---|---:|---:|---:|---:|---:|---:|\n",
        ctx.profile.name,
        ctx.weights.display(),
        views.len(),
        ctx.profile.width,
        ctx.profile.height,
        args.repeats,
        std::thread::available_parallelism().map_or(0, |n| n.get()),
        std::fs::read_to_string("/proc/loadavg").unwrap_or_default().split_whitespace().take(3).collect::<Vec<_>>().join(" "),
        ctx.one_denoiser_line()
    );
    for &b in &args.budgets {
        for &m in Method::ALL {
            md.push_str(&format!(
                "| {} | {b} | {:.2} | {:.3} | {:.3} | {:.3} | {:.3} |\n",
                m.label(),
                mean(m, b, |p| p.rmse) * 1e3,
                mean(m, b, |p| p.seconds),
                mean(m, b, |p| p.render),
                mean(m, b, |p| p.map),
                mean(m, b, |p| p.denoise)
            ));
        }
    }
    md.push_str(
        "\n## Break-even cost of one spp\n\nOurs at budget B reaches rMSE e; uniform needs n(e) spp for it. Adaptive \
         sampling wins at equal time when rendering one spp of the image costs more than t_map / (n(e) − B).\n\n\
         | scene | B | uniform spp for ours' error | break-even s/spp | measured s/spp | adaptive pays? |\n|---|---:|---:|---:|---:|---|\n",
    );
    for view in &views {
        let curve: Vec<(f64, f64)> = args
            .budgets
            .iter()
            .filter_map(|&b| {
                points.iter().find(|p| p.view == view.name && p.method == Method::Uniform && p.budget == b)
            })
            .map(|p| (p.budget as f64, p.rmse))
            .collect();
        let measured = spp_cost.iter().filter(|c| c.0 == view.name).map(|c| c.1).sum::<f64>()
            / spp_cost.iter().filter(|c| c.0 == view.name).count().max(1) as f64;
        for &b in &args.budgets {
            let Some(o) = points.iter().find(|p| p.view == view.name && p.method == Method::Ours && p.budget == b)
            else {
                continue;
            };
            let (n, cost, pays) = match uniform_spp_for(&curve, o.rmse) {
                Some(n) if n > b as f64 => {
                    let c = o.map / (n - b as f64);
                    (format!("{n:.1}"), format!("{c:.4}"), if measured > c { "yes" } else { "no" }.to_string())
                }
                Some(n) => (format!("{n:.1}"), "never".into(), "no (ours is not better than uniform)".into()),
                None => {
                    // Uniform needs more than the largest measured budget: the break-even cost is
                    // below t_map / (max − B), an upper bound, when max > B.
                    let max = args.budgets.iter().copied().max().unwrap_or(b);
                    if max > b {
                        let c = o.map / (max - b) as f64;
                        let pays = if measured > c { "yes" } else { "unknown (measure larger budgets)" };
                        (format!("> {max}"), format!("< {c:.4}"), pays.to_string())
                    } else {
                        (format!("> {max}"), "unknown".into(), "unknown (measure larger budgets)".into())
                    }
                }
            };
            md.push_str(&format!(
                "| {} | {b} | {n} | {cost} | {measured:.4} | {pays} |\n",
                view.name.trim_start_matches("showcase-")
            ));
        }
    }
    md.push_str(&format!(
        "\nMeasured in {:.0}s. Plot: `bench.png`; raw numbers: `bench.csv`.\n",
        start.elapsed().as_secs_f64()
    ));
    write_text(&out.join("bench.md"), &md)?;
    println!("\n{md}");
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn uniform_spp_interpolates_log_log() {
        // rMSE ∝ 1/spp: 4 -> 0.04, 8 -> 0.02, 16 -> 0.01.
        let curve = [(4.0, 0.04), (8.0, 0.02), (16.0, 0.01)];
        assert!((uniform_spp_for(&curve, 0.02).unwrap() - 8.0).abs() < 1e-9);
        assert!((uniform_spp_for(&curve, 0.0141421356).unwrap() - 11.3137).abs() < 1e-3);
        assert!(uniform_spp_for(&curve, 0.005).is_none());
        assert!(uniform_spp_for(&curve, 0.08).unwrap() <= 4.0);
    }
}
