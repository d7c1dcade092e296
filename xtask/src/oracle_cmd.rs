//! `cargo xtask oracle-map`: how much could any sampling map gain with the shipped
//! denoiser, in Table 1's own terms? On each test view, with the real renderer and the
//! view's ground truth, it builds maps from knowledge no sampler has — Ours' denoiser's own
//! per-pixel relative error on a uniform 4-spp render of **another** draw, box-blurred and
//! raised to a power, mixed with uniform — renders the additional samples from the same
//! 1-spp start Table 1 uses, denoises with Ours' denoiser and scores. Beside it: uniform
//! sampling and Ours' learned map with the same denoiser, on the same initial render. The
//! ratio oracle / uniform is the ceiling the learned map's Ours / Uniform is measured
//! against; it is a diagnostic (it reads the reference), not a method.

use std::path::PathBuf;

use anyhow::Context;
use clap::Args;
use dasr_eval::method::{render_initial, run_method};
use dasr_eval::metrics::rmse;
use dasr_eval::Method;
use dasr_render::Renderer;
use dasr_train::error_target::{box_blur, per_pixel_error};

use crate::reproduce_cmd::{EvalArgs, EvalContext};

#[derive(Args)]
pub struct OracleArgs {
    #[command(flatten)]
    pub eval: EvalArgs,
    /// Powers applied to the blurred error map (comma-separated).
    #[arg(long, value_delimiter = ',', default_value = "0.5,1")]
    pub powers: Vec<f32>,
    /// Fractions of the budget spread uniformly (comma-separated).
    #[arg(long, value_delimiter = ',', default_value = "0.25,0.5")]
    pub uniform_fractions: Vec<f32>,
    /// Box-blur radius of the error map, in pixels.
    #[arg(long, default_value_t = 2)]
    pub blur: usize,
}

pub fn run(args: OracleArgs) -> anyhow::Result<()> {
    let ctx = EvalContext::load(&args.eval)?;
    let views = ctx.test_views();
    let ours_den = ctx.models.denoiser(Method::Ours);
    // uniform sampling denoised by Ours' denoiser, the oracle rows' denoiser
    let ours_everywhere = ctx.models.clone().with_one_denoiser(Method::Ours);
    let configs: Vec<(f32, f32)> =
        args.powers.iter().flat_map(|&p| args.uniform_fractions.iter().map(move |&u| (p, u))).collect();
    // Sums over views of rMSE: uniform, learned map, then each oracle config.
    let mut sums = vec![0.0f64; 2 + configs.len()];
    let mut log_ratio = vec![0.0f64; 1 + configs.len()];
    let mut csv = String::from("view,uniform,ours_map");
    for (p, u) in &configs {
        csv.push_str(&format!(",oracle_p{p}_u{u}"));
    }
    csv.push('\n');
    for view in &views {
        let (reference, _, prepared, settings) = ctx.view_setup(view)?;
        let renderer = Renderer::new(&prepared, settings);
        let initial = render_initial(&renderer, 1)?;
        let (w, h) = (settings.width as usize, settings.height as usize);
        let cfg = ctx.cfg.clone();
        let uniform = run_method(&renderer, &ours_everywhere, Method::Uniform, &initial, &cfg)?;
        let learned = run_method(&renderer, &ctx.models, Method::Ours, &initial, &cfg)?;
        let mut row = vec![rmse(&uniform.denoised, &reference)?, rmse(&learned.denoised, &reference)?];
        // The error map from an independent draw: uniform 4 spp, Ours' denoiser.
        let mut other = settings;
        other.seed = settings.seed ^ 0x0AC1_E5EE_D000_0001;
        let draw = Renderer::new(&prepared, other).render_uniform(4)?;
        let input = dasr_eval::method::denoiser_input(&draw, "oracle draw")?;
        let denoised = ours_den.denoise_with_emission(&input, &draw.spp, Some(&dasr::emission_planes(&draw)))?;
        let err = box_blur(&per_pixel_error(&denoised.data, &reference.data, w * h), w, h, args.blur);
        let budget = cfg.additional_spp as u64 * (w * h) as u64;
        for &(p, u) in &configs {
            let shaped: Vec<f32> = err.iter().map(|&e| e.max(0.0).powf(p)).collect();
            let mean = shaped.iter().map(|&v| v as f64).sum::<f64>() / shaped.len() as f64;
            let weights: Vec<f32> = shaped
                .iter()
                .map(|&v| u + (1.0 - u) * if mean > 0.0 { (v as f64 / mean) as f32 } else { 1.0 })
                .collect();
            let additional = dasr_baselines::distribute(&weights, budget, cfg.cap)?;
            let mut buffers = initial.buffers.clone();
            renderer.render_more(&mut buffers, &additional)?;
            let input = dasr_eval::method::denoiser_input(&buffers, "oracle render")?;
            let emission = dasr::emission_planes(&buffers);
            row.push(rmse(&ours_den.denoise_with_emission(&input, &buffers.spp, Some(&emission))?, &reference)?);
        }
        for (k, v) in row.iter().enumerate() {
            sums[k] += v;
            if k >= 1 {
                log_ratio[k - 1] += (v / row[0]).ln();
            }
        }
        csv.push_str(&view.name);
        for v in &row {
            csv.push_str(&format!(",{v:.6e}"));
        }
        csv.push('\n');
        println!(
            "{}: uniform {:.2}, learned {:.2}, oracles {}",
            view.name,
            row[0] * 1e3,
            row[1] * 1e3,
            row[2..].iter().map(|v| format!("{:.2}", v * 1e3)).collect::<Vec<_>>().join(" ")
        );
    }
    let n = views.len() as f64;
    let mut md = format!(
        "Oracle sampling maps with Ours' denoiser, {} test views, 1 + 3 spp on average, rMSE × 1e-3 \
         (`cargo xtask oracle-map`, weights {}). The oracle's map is Ours' denoiser's per-pixel relative error \
         on a uniform 4-spp render of another draw, box-blurred (radius {}), raised to the power p, and mixed \
         with a fraction u of uniform; every row starts from the same 1-spp render Table 1 uses.\n\n\
         | map | rMSE | / uniform (ratio of means) | geometric mean of ratios |\n|---|---:|---:|---:|\n",
        views.len(),
        ctx.weights.display(),
        args.blur
    );
    md.push_str(&format!("| uniform | {:.2} | 1 | 1 |\n", sums[0] / n * 1e3));
    let mut line = |label: String, k: usize| {
        md.push_str(&format!(
            "| {label} | {:.2} | {:.3} | {:.3} |\n",
            sums[k] / n * 1e3,
            sums[k] / sums[0],
            (log_ratio[k - 1] / n).exp()
        ))
    };
    line("Ours' learned map".into(), 1);
    for (i, (p, u)) in configs.iter().enumerate() {
        line(format!("oracle p = {p}, u = {u}"), 2 + i);
    }
    let out: PathBuf = ctx.args.out.clone();
    std::fs::create_dir_all(&out).with_context(|| format!("creating {}", out.display()))?;
    dasr_simulator::store::write_atomically(&out.join("oracle-map.csv"), csv.as_bytes())?;
    dasr_simulator::store::write_atomically(&out.join("oracle-map.md"), md.as_bytes())?;
    println!("{md}");
    Ok(())
}
