//! `cargo xtask render SCENE --adaptive --weights DIR --out FILE.exr`: deep adaptive
//! sampling of any scene — 1 spp with auxiliary buffers, the trained sampling map, the
//! adaptive samples with the real renderer, and the trained denoiser (`--sampler variance`
//! or `sure`: a baseline's map and that method's trained denoiser instead). Writes beside FILE:
//! `FILE.exr` (denoised RGB) and `.png`, `FILE.noisy.exr` (the 1 + s(p) spp render with
//! every buffer) and `.png`, `FILE.map.exr` (channel `Y`: additional samples) and `.png`.

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{bail, Context};
use dasr::{AdaptiveRender, AdaptiveRenderer, Budget, Method};
use dasr_eval::figures::{colour_map, save_rgb8};
use dasr_eval::method::{render_initial, run_method};
use dasr_eval::MethodConfig;
use dasr_render::output::{write_exr, write_exr_channels, write_png, ToneMap};
use dasr_render::{PreparedScene, RenderSettings, Renderer};
use rayon::prelude::*;

use crate::render_cmd::RenderArgs;
use crate::scene_arg::NamedScene;

pub(crate) fn beside(out: &Path, suffix: &str, ext: &str) -> PathBuf {
    let stem = out.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_else(|| "out".into());
    out.with_file_name(format!("{stem}{suffix}.{ext}"))
}

pub fn run(args: &RenderArgs, named: NamedScene) -> anyhow::Result<()> {
    let d = named.defaults;
    let (w, h) = (args.width.unwrap_or(d.width), args.height.unwrap_or(d.height));
    let total = args.spp.unwrap_or(4);
    if total < 2 {
        bail!("--adaptive needs --spp of at least 2 (1 initial + adaptive samples on average)");
    }
    let load_start = Instant::now();
    let models = args.inference.load(&args.weights)?;
    let load = load_start.elapsed().as_secs_f64();
    let settings = RenderSettings::new(w, h).max_depth(args.max_depth.unwrap_or(d.max_depth)).seed(args.seed);
    let prepared = PreparedScene::new(&named.scene).with_context(|| format!("preparing '{}'", named.label))?;
    let renderer = Renderer::new(&prepared, settings);
    let budget = Budget::total(total)?;
    let out: AdaptiveRender = if args.sampler == Method::Ours {
        // the library's adaptive renderer, as a renderer embedding dasr calls it
        AdaptiveRenderer::new(&models).budget(budget).render(&renderer)?
    } else {
        // a baseline's map (dasr-baselines) and the denoiser trained for it
        let cfg = MethodConfig { initial_spp: 1, additional_spp: total - 1, ..MethodConfig::default() };
        let initial = render_initial(&renderer, 1)?;
        let o = run_method(&renderer, &models, args.sampler, &initial, &cfg)?;
        AdaptiveRender { additional: o.additional, buffers: o.buffers, denoised: o.denoised, times: o.times }
    };
    let buffers = &out.buffers;

    if let Some(dir) = args.out.parent().filter(|p| !p.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    }
    let tone = ToneMap::Filmic { exposure: args.exposure };
    let write_start = Instant::now();
    let png = args.out.with_extension("png");
    let noisy = beside(&args.out, ".noisy", "exr");
    let noisy_png = beside(&args.out, ".noisy", "png");
    let map: Vec<f32> = out.additional.iter().map(|&s| s as f32).collect();
    let map_exr = beside(&args.out, ".map", "exr");
    let map_png = beside(&args.out, ".map", "png");
    let max = map.iter().fold(0.0f32, |a, &b| a.max(b));
    // the six files side by side: each is written whole or not at all (atomic writes), and
    // the PNG encoders, serial each, overlap the EXR blocks' compression
    let writes: [&(dyn Fn() -> anyhow::Result<()> + Sync); 6] = [
        &|| Ok(write_exr_channels(&args.out, w, h, out.denoised.exr_channels())?),
        &|| Ok(write_png(&png, w, h, &out.denoised.to_pixels(), tone)?),
        &|| Ok(write_exr(&noisy, buffers)?),
        &|| Ok(write_png(&noisy_png, w, h, &buffers.mean_color(), tone)?),
        &|| Ok(write_exr_channels(&map_exr, w, h, vec![("Y".into(), map.clone())])?),
        &|| {
            let rgb: Vec<u8> = colour_map(&map, max).into_iter().flatten().collect();
            Ok(save_rgb8(&map_png, w, h, &rgb)?)
        },
    ];
    let results: Vec<anyhow::Result<()>> = writes
        .par_iter()
        .enumerate()
        .map(|(i, write)| {
            let t = Instant::now();
            let r = write();
            tracing::debug!("output file {i} written in {:.3}s", t.elapsed().as_secs_f64());
            r
        })
        .collect();
    for r in results {
        r?;
    }
    let write = write_start.elapsed().as_secs_f64();
    let t = out.times;
    println!(
        "{}: {w}x{h}, 1 + {} spp on average (map 0..{max:.0}, {}'s map and denoiser; {} networks, {}); render {:.2}s + {:.2}s, map {:.2}s, denoise {:.2}s (networks loaded in {load:.2}s, six files written in {write:.2}s)\n  {}\n  {}\n  {}",
        named.label,
        total - 1,
        args.sampler.name(),
        models.sampling_map.architecture(),
        inference_label(&models),
        t.render_initial,
        t.render_adaptive,
        t.map,
        t.denoise,
        args.out.display(),
        noisy.display(),
        map_exr.display()
    );
    Ok(())
}

/// How the networks ran: the denoiser's ensemble, the precision the CPU ran, the map's blocks.
fn inference_label(models: &dasr_eval::Models) -> String {
    let i = models.inference();
    let ensemble = match i.self_ensemble {
        dasr::SelfEnsemble::None => "one pass",
        dasr::SelfEnsemble::Flips => "the four flips' mean",
        dasr::SelfEnsemble::FlipPair => "the flip pair's mean",
    };
    let precision = match models.sampling_map.precision() {
        dasr_nn::Precision::Fp32 => "f32",
        dasr_nn::Precision::Bf16 => "bf16",
    };
    let scale = match models.sampling_map.scale() {
        1 => String::new(),
        s => format!(", map on {s}x{s} blocks"),
    };
    format!("{ensemble}, {precision}{scale}")
}
