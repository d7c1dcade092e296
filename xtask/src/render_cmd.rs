//! `cargo xtask render`: one scene to an EXR with every auxiliary buffer and
//! an sRGB PNG preview beside it, with a progress bar.

use std::path::PathBuf;
use std::time::Instant;

use anyhow::Context;
use clap::Args;
use dasr_render::output::{write_exr, write_exr_channels, write_png, ToneMap};
use dasr_render::render::{PreparedScene, RenderSettings, Renderer};
use indicatif::{ProgressBar, ProgressStyle};

use crate::scene_arg;

#[derive(Args)]
pub struct RenderArgs {
    /// Scene file (TOML; see scenes/README.md).
    pub scene: String,
    /// Samples per pixel (default: the scene file's `[render] spp`).
    #[arg(long)]
    pub spp: Option<u32>,
    /// Image width (default: the scene file's).
    #[arg(long)]
    pub width: Option<u32>,
    /// Image height (default: the scene file's).
    #[arg(long)]
    pub height: Option<u32>,
    /// Maximum path depth (default: the scene file's).
    #[arg(long)]
    pub max_depth: Option<u32>,
    /// Random seed: different seeds give independent images.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Output EXR; the PNG preview is written beside it.
    #[arg(long)]
    pub out: PathBuf,
    /// Exposure of the PNG preview, in stops.
    #[arg(long, default_value_t = 0.0)]
    pub exposure: f32,
    /// Deep adaptive sampling instead of uniform: 1 spp, the sampling map, `--spp - 1`
    /// adaptive samples on average (default 3) and the denoiser; writes the denoised image,
    /// the noisy render (`.noisy.exr`) and the map (`.map.exr`), each with a PNG.
    #[arg(long)]
    pub adaptive: bool,
    /// Also denoise the uniform render with the trained Uniform method's denoiser (the one
    /// trained on uniform inputs), written beside `--out` as `.denoised.exr` and `.png`.
    #[arg(long, conflicts_with = "adaptive")]
    pub denoise: bool,
    /// With --denoise: whose trained denoiser to use (`uniform`, `ours`, `variance` or `sure`);
    /// `ours` on a uniform render separates what Ours' sampling map gains from what its
    /// denoiser does.
    #[arg(long, requires = "denoise", default_value = "uniform", value_parser = crate::reproduce_cmd::parse_method)]
    pub denoiser: dasr_eval::Method,
    /// With --adaptive: whose sampling map places the adaptive samples — `ours` (the trained
    /// network), `variance` or `sure` (the baselines, configured as Table 1 runs them) or
    /// `uniform` — each denoised by its own method's trained denoiser.
    #[arg(long, requires = "adaptive", default_value = "ours", value_parser = crate::reproduce_cmd::parse_method)]
    pub sampler: dasr_eval::Method,
    /// With --adaptive or --denoise: the trained networks' directory.
    #[arg(long, default_value = "models/default")]
    pub weights: PathBuf,
    #[command(flatten)]
    pub inference: crate::inference_args::InferenceArgs,
}

pub fn run(args: RenderArgs) -> anyhow::Result<()> {
    let named = scene_arg::load(&args.scene)?;
    args.validate(&named.defaults)?;
    if args.adaptive {
        return crate::adaptive_cmd::run(&args, named);
    }
    let d = named.defaults;
    let (w, h) = (args.width.unwrap_or(d.width), args.height.unwrap_or(d.height));
    let spp = args.spp.unwrap_or(d.spp);
    let settings = RenderSettings::new(w, h).max_depth(args.max_depth.unwrap_or(d.max_depth)).seed(args.seed);
    // the networks are loaded (and checked) before anything is rendered or written
    let models = if args.denoise { Some(args.inference.load(&args.weights)?) } else { None };
    let prepare_start = Instant::now();
    let prepared = PreparedScene::new(&named.scene).with_context(|| format!("preparing '{}'", named.label))?;
    tracing::info!(
        "{}: {} triangles, {} lights, features {:?}, prepared in {:.2}s",
        named.label,
        prepared.triangle_count(),
        prepared.light_count(),
        prepared.features(),
        prepare_start.elapsed().as_secs_f64()
    );
    let bar = ProgressBar::new(w as u64 * h as u64 * spp as u64);
    bar.set_style(
        ProgressStyle::with_template("{spinner} [{elapsed_precise}] {wide_bar} {percent}% samples, ETA {eta}")
            .expect("valid template"),
    );
    let start = Instant::now();
    let buffers = Renderer::new(&prepared, settings)
        .with_progress({
            let bar = bar.clone();
            move |done, total| {
                bar.set_length(total);
                bar.set_position(done);
            }
        })
        .render_uniform(spp)?;
    bar.finish_and_clear();
    let secs = start.elapsed().as_secs_f64();
    let samples = w as f64 * h as f64 * spp as f64;
    write_exr(&args.out, &buffers)?;
    let png = args.out.with_extension("png");
    write_png(&png, w, h, &buffers.mean_color(), ToneMap::Filmic { exposure: args.exposure })?;
    if let Some(models) = models {
        let t = Instant::now();
        let input = dasr_simulator::PlanarImage::from_buffers(&buffers);
        let denoised =
            models.denoise_as(args.denoiser, &input, &buffers.spp, Some(&dasr::emission_planes(&buffers)))?;
        let exr = crate::adaptive_cmd::beside(&args.out, ".denoised", "exr");
        write_exr_channels(&exr, w, h, denoised.exr_channels())?;
        let dpng = crate::adaptive_cmd::beside(&args.out, ".denoised", "png");
        write_png(&dpng, w, h, &denoised.to_pixels(), ToneMap::Filmic { exposure: args.exposure })?;
        println!(
            "denoised in {:.2}s with {}'s {} denoiser: {}",
            t.elapsed().as_secs_f64(),
            args.weights.display(),
            args.denoiser.name(),
            exr.display()
        );
    }
    println!(
        "{}: {w}x{h} at {spp} spp in {secs:.2}s ({:.2} M samples/s); {} invalid samples dropped\n  {}\n  {}",
        named.label,
        samples / secs / 1e6,
        buffers.invalid_samples,
        args.out.display(),
        png.display()
    );
    Ok(())
}
