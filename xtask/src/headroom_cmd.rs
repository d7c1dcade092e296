//! `cargo xtask headroom`: how each denoiser's error falls with uniform samples per pixel
//! (1, 2, 4, 8, 16, 32) on the test views — what a sampling map can exploit — as a table,
//! a per-view CSV and a log-log plot. It can export the exact inputs (EXR, every buffer)
//! and references, so an outside denoiser is scored on identical data
//! (`tools/score_oidn.py` scores Intel Open Image Denoise on them); a CSV of such scores
//! (`view,denoiser,spp,rmse`) is read back and shown beside dasr's rows.
//!
//! Inputs are the store's own renders at those counts (alternative 0): real renders, no
//! composition. The reference is the view's ground truth (`cargo xtask ground-truth`) when
//! it has one. A view whose reference has no error estimate, or one above a tenth of a
//! denoiser's 4-spp error, is named and left out of that denoiser's means. Each weight file
//! is run as its directory's `inference.json` says (`dasr::self_ensemble`; the row's
//! label then ends in "+ flips' mean").

use std::collections::{BTreeMap, BTreeSet};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use anyhow::Context;
use clap::Args;
use dasr::AnyDenoiser;
use dasr_eval::figures::{line_plot, Series};
use dasr_eval::metrics::{rmse, rmse_bias_variance, rmse_map};
use dasr_eval::paired::PairedComparison;
use dasr_eval::report::write_text;
use dasr_eval::{InferenceConfig, MethodDenoiser, RgbImage, SelfEnsemble};
use dasr_render::output::write_exr_channels;
use dasr_simulator::dataset::Split;
use dasr_simulator::ground_truth::GroundTruth;
use dasr_simulator::PlanarImage;
use dfdx::prelude::Cpu;
use plotters::style::RGBColor;

use crate::ground_truth_cmd::{uniform_input, uniform_input_alternative, views_of_split};

/// The sample counts of the report.
pub const SPPS: [u32; 6] = [1, 2, 4, 8, 16, 32];

/// A reference is good enough for a denoiser's numbers when its own error is at most this
/// fraction of the denoiser's 4-spp error.
pub const REFERENCE_FRACTION: f64 = 0.1;

/// EXR channel names of an exported input, in `PlanarImage` channel order (OIDN's readers
/// group `R,G,B` and `albedo.R/G/B`).
pub const EXPORT_CHANNELS: [&str; 11] =
    ["R", "G", "B", "albedo.R", "albedo.G", "albedo.B", "normal.X", "normal.Y", "normal.Z", "depth.Z", "visibility.Y"];

#[derive(Args, Clone)]
pub struct HeadroomArgs {
    /// Dataset profile.
    #[arg(long, default_value = "default")]
    pub profile: String,
    /// Root directory of datasets.
    #[arg(long, default_value = "data")]
    pub data: PathBuf,
    /// A denoiser to score, as `label=weights.safetensors` (repeatable).
    #[arg(long = "denoiser", default_value = "dasr uniform=models/default/denoiser-uniform.safetensors")]
    pub denoisers: Vec<String>,
    /// Scores of outside denoisers on the exported inputs (`view,denoiser,spp,rmse`), e.g.
    /// from `tools/score_oidn.py`; read when the file exists.
    #[arg(long, default_value = "docs/results/headroom-oidn.csv")]
    pub outside: PathBuf,
    /// Write every view's inputs and reference as EXR into this directory, and each dasr
    /// denoiser's output beside them (`denoised-<label>-sppNN.exr`).
    #[arg(long)]
    pub export: Option<PathBuf>,
    /// Where the table, CSV and plot go.
    #[arg(long, default_value = "docs/results")]
    pub out: PathBuf,
    /// Only the first N views (of `--split`).
    #[arg(long)]
    pub limit: Option<usize>,
    /// The views scored: the dataset's `test` split, or its `validation` (or `train`) views,
    /// to compare denoisers on what a training run selects on (their references are the
    /// stores', so with `--store-references`).
    #[arg(long, value_parser = crate::dataset_cmd::parse_split, default_value = "test")]
    pub split: Split,
    /// Also split each denoiser's error into bias and variance from its outputs on the
    /// store's two independent renders at each count (`bias-variance.md` and `.csv`; with
    /// `--export`, the second renders are exported too, as `sppNN-alt1.exr`).
    #[arg(long)]
    pub bias_variance: bool,
    /// Outside denoisers' bias and variance on the exported inputs
    /// (`view,denoiser,spp,bias,variance,reference`, from `tools/score_oidn.py --bias-variance`);
    /// read with `--bias-variance` when the file exists.
    #[arg(long, default_value = "docs/results/bias-variance-oidn.csv")]
    pub outside_bias_variance: PathBuf,
    /// Score views that have no ground truth against their store's reference (whose own
    /// error is not estimated) instead of leaving them out: for comparing denoisers with
    /// each other on the same references before the ground truth is refined.
    #[arg(long)]
    pub store_references: bool,
}

pub(crate) fn planar_channels(img: &PlanarImage, names: &[&str]) -> Vec<(String, Vec<f32>)> {
    names.iter().enumerate().map(|(c, n)| (n.to_string(), img.plane(c).to_vec())).collect()
}

/// A denoiser's label as part of a file name: ASCII letters and digits kept (lower-cased),
/// every other run of characters one `-`.
pub(crate) fn file_label(label: &str) -> String {
    let mut out = String::new();
    for c in label.chars() {
        if c.is_ascii_alphanumeric() {
            out.push(c.to_ascii_lowercase());
        } else if !out.ends_with('-') && !out.is_empty() {
            out.push('-');
        }
    }
    out.trim_end_matches('-').to_string()
}

fn colour() -> [RGBColor; 6] {
    [
        RGBColor(214, 39, 40),
        RGBColor(31, 119, 180),
        RGBColor(44, 160, 44),
        RGBColor(148, 103, 189),
        RGBColor(255, 127, 14),
        RGBColor(127, 127, 127),
    ]
}

/// One view's reference and what is known of its error.
struct ViewReference {
    name: String,
    error: Option<f64>,
    spp: u64,
    /// `reproduce_cmd::reference_tag`: outside scores must name the same.
    tag: String,
}

pub fn run(args: HeadroomArgs) -> anyhow::Result<()> {
    let (_, dataset, views) = views_of_split(&args.profile, &args.data, args.split, args.limit)?;
    let dev = Cpu::default();
    let mut denoisers = Vec::new();
    for d in &args.denoisers {
        let (label, path) = d.split_once('=').with_context(|| format!("--denoiser '{d}' is not label=path"))?;
        let net = AnyDenoiser::load(Path::new(path), &dev).with_context(|| format!("loading the denoiser {path}"))?;
        // run as the weight file's directory says (its `inference.json`), as every command
        // that loads a models directory does; the label says so
        let dir = Path::new(path).parent().unwrap_or(Path::new("."));
        let config = InferenceConfig::read(dir)?;
        let (mode, emission) = (config.self_ensemble, config.emission);
        let net = net.with_emission_apart(emission == dasr::EmissionHandling::FilteredApart);
        let label = match mode {
            SelfEnsemble::None => label.to_string(),
            SelfEnsemble::Flips => format!("{label} + flips' mean"),
            SelfEnsemble::FlipPair => format!("{label} + flip pair's mean"),
        };
        denoisers.push((label, net, mode, emission));
    }
    // rmse[denoiser label][view] = (per spp, per spp the tiles' mean errors)
    let mut scores: Scores = BTreeMap::new();
    let mut splits: Splits = BTreeMap::new();
    let mut refs = Vec::new();
    for view in &views {
        let store = dataset.load_view(view)?;
        let dir = dataset.view_dir(view);
        let (reference, error, spp) = match GroundTruth::load(&dir, &store)? {
            Some(g) => (g.reference(&store), Some(g.manifest.reference_error), g.total_spp()),
            None => (store.reference.clone(), None, store.manifest.layout.reference_spp as u64),
        };
        let rgb_ref = RgbImage::from_planar(&reference);
        if let Some(root) = &args.export {
            let vd = root.join(&view.name);
            std::fs::create_dir_all(&vd).with_context(|| format!("creating {}", vd.display()))?;
            let (w, h) = (reference.width, reference.height);
            write_exr_channels(&vd.join("reference.exr"), w, h, planar_channels(&reference, &EXPORT_CHANNELS[..3]))?;
            for s in SPPS.into_iter().filter(|&s| uniform_input(&store, s).is_ok()) {
                let input = uniform_input(&store, s)?;
                write_exr_channels(&vd.join(format!("spp{s:02}.exr")), w, h, planar_channels(input, &EXPORT_CHANNELS))?;
                if args.bias_variance {
                    let second = uniform_input_alternative(&store, s, 1)?;
                    let path = vd.join(format!("spp{s:02}-alt1.exr"));
                    write_exr_channels(&path, w, h, planar_channels(second, &EXPORT_CHANNELS))?;
                }
            }
            let tag = crate::reproduce_cmd::reference_tag(&dir);
            let meta = serde_json::json!({
                "view": view.name, "reference_spp": spp, "reference_error": error, "reference": tag
            });
            write_text(&vd.join("view.json"), &serde_json::to_string_pretty(&meta)?)?;
        }
        for (label, network, mode, emission) in &denoisers {
            // the store's emission, when it holds it, as the directory says; a view stored
            // before it was filters the whole colour
            let emission = if store.emission.is_some() { *emission } else { dasr::EmissionHandling::Filtered };
            let net = MethodDenoiser { network, self_ensemble: *mode, emission, tiling: dasr::Tiling::default() };
            let uniform = |s: u32, alternative: usize| -> anyhow::Result<RgbImage> {
                let input = uniform_input_alternative(&store, s, alternative)?;
                let e = store.uniform_emission(s, alternative).map(|e| e.data.as_slice());
                Ok(net.denoise_with_emission(input, &vec![s; input.pixels()], e)?)
            };
            let mut row = [f64::NAN; 6];
            let mut tiles = vec![Vec::new(); 6];
            let mut split = [(f64::NAN, f64::NAN); 6];
            // counts above the store's largest level stay NaN (shown as –)
            for (k, s) in SPPS.iter().enumerate() {
                if uniform_input(&store, *s).is_ok() {
                    let denoised = uniform(*s, 0)?;
                    if let Some(root) = &args.export {
                        let path = root.join(&view.name).join(format!("denoised-{}-spp{s:02}.exr", file_label(label)));
                        let (w, h) = (reference.width, reference.height);
                        write_exr_channels(&path, w, h, denoised.exr_channels())?;
                    }
                    row[k] = rmse(&denoised, &rgb_ref)?;
                    tiles[k] = tile_means(&rmse_map(&denoised, &rgb_ref)?, reference.width, reference.height);
                    if args.bias_variance {
                        let second = uniform(*s, 1)?;
                        split[k] = rmse_bias_variance(&denoised, &second, &rgb_ref)?;
                    }
                }
            }
            println!("{} {label}: {}", view.name, row.map(|v| format!("{v:.5}")).join(" / "));
            if args.bias_variance {
                splits.entry(label.clone()).or_default().insert(view.name.clone(), split);
            }
            scores.entry(label.clone()).or_default().insert(view.name.clone(), (row, tiles));
        }
        refs.push(ViewReference {
            name: view.name.clone(),
            error,
            spp,
            tag: crate::reproduce_cmd::reference_tag(&dir),
        });
    }
    if args.outside.exists() {
        let mut stale = std::collections::BTreeSet::new();
        for s in read_outside_scores(&args.outside)? {
            let Some(k) = SPPS.iter().position(|&x| x == s.spp) else { continue };
            let Some(r) = refs.iter().find(|r| r.name == s.view) else {
                continue; // a view outside this run (e.g. --limit)
            };
            if s.reference.as_ref() != Some(&r.tag) {
                stale.insert(s.view.clone());
                continue; // scored against another reference
            }
            let entry = scores.entry(s.denoiser).or_default().entry(s.view);
            entry.or_insert_with(|| ([f64::NAN; 6], vec![Vec::new(); 6])).0[k] = s.rmse;
        }
        if !stale.is_empty() {
            println!(
                "warning: {}: scores of {} views were made against another reference and are left out ({}); \
                 export and score them again",
                args.outside.display(),
                stale.len(),
                stale.into_iter().collect::<Vec<_>>().join(", ")
            );
        }
    }
    if args.bias_variance {
        if args.outside_bias_variance.exists() {
            read_outside_splits(&args.outside_bias_variance, &refs, &mut splits)?;
        }
        report_bias_variance(&args, &refs, &splits)?;
    }
    report(&args, &refs, &scores)
}

/// Adds the rows of an outside denoiser's bias-variance CSV whose view is in `refs` and was
/// scored against its current reference; a malformed line is an error naming file and line.
fn read_outside_splits(path: &Path, refs: &[ViewReference], splits: &mut Splits) -> anyhow::Result<()> {
    let text = std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    let mut stale = std::collections::BTreeSet::new();
    for (i, line) in text.lines().enumerate().skip(1) {
        let f: Vec<&str> = line.split(',').collect();
        let bad = || {
            format!("{}:{}: expected view,denoiser,spp,bias,variance,reference, got '{line}'", path.display(), i + 1)
        };
        anyhow::ensure!(f.len() == 6, bad());
        let spp: u32 = f[2].parse().with_context(bad)?;
        let (b, v): (f64, f64) = (f[3].parse().with_context(bad)?, f[4].parse().with_context(bad)?);
        anyhow::ensure!(b.is_finite() && v.is_finite() && v >= 0.0, "{}: bias and variance must be finite", bad());
        let (Some(k), Some(r)) = (SPPS.iter().position(|&x| x == spp), refs.iter().find(|r| r.name == f[0])) else {
            continue;
        };
        if r.tag != f[5] {
            stale.insert(f[0].to_string());
            continue;
        }
        splits.entry(f[1].to_string()).or_default().entry(f[0].to_string()).or_insert([(f64::NAN, f64::NAN); 6])[k] =
            (b, v);
    }
    if !stale.is_empty() {
        println!(
            "warning: {}: {} views were scored against another reference and are left out ({})",
            path.display(),
            stale.len(),
            stale.into_iter().collect::<Vec<_>>().join(", ")
        );
    }
    Ok(())
}

/// `bias-variance.md` and `.csv`: each denoiser's mean bias and variance parts per count,
/// over the views whose reference has an error estimate (its mean, which the bias parts
/// include, is stated as their floor).
fn report_bias_variance(args: &HeadroomArgs, refs: &[ViewReference], splits: &Splits) -> anyhow::Result<()> {
    std::fs::create_dir_all(&args.out).with_context(|| format!("creating {}", args.out.display()))?;
    let views: Vec<&ViewReference> = refs.iter().filter(|r| r.error.is_some()).collect();
    let mut csv = String::from("view,denoiser,spp,bias,variance\n");
    let mut md = String::from("# Bias and variance of each denoiser's error\n\n");
    // the reference's own error estimate is an rMSE: independent of the outputs, it adds
    // itself to their squared error, so to the bias part
    let floor = views.iter().filter_map(|r| r.error).sum::<f64>() / views.len().max(1) as f64;
    writeln!(
        md,
        "`cargo xtask headroom --bias-variance` on {} {} views: each denoiser denoises the store's two \
         independent uniform renders at each count; the variance part of its rMSE is half the relative \
         squared difference of the two outputs, the bias part the rest (`dasr_eval::metrics::rmse_bias_variance`; \
         bias + variance is the mean rMSE of the two). Means over the views, × 1e-3. Error that is bias \
         (over-smoothing, lost detail) does not fall with samples; variance does. The references' own \
         noise adds about {:.2} (the views' mean reference error estimate, × 1e-3) to every bias part.\n",
        views.len(),
        args.split.name(),
        1e3 * floor
    )?;
    let head: Vec<String> = SPPS.iter().map(|s| format!("{s} spp bias / var")).collect();
    writeln!(md, "| denoiser | {} |", head.join(" | "))?;
    writeln!(md, "|---|{}", "---:|".repeat(SPPS.len()))?;
    for (label, per_view) in splits {
        let mut cells = Vec::new();
        for k in 0..SPPS.len() {
            let vals: Vec<(f64, f64)> =
                views.iter().filter_map(|r| per_view.get(&r.name)).map(|s| s[k]).filter(|s| s.0.is_finite()).collect();
            for r in &views {
                if let Some(s) = per_view.get(&r.name) {
                    if s[k].0.is_finite() {
                        writeln!(csv, "{},{label},{},{:.6e},{:.6e}", r.name, SPPS[k], s[k].0, s[k].1)?;
                    }
                }
            }
            if vals.len() == views.len() && !vals.is_empty() {
                let n = vals.len() as f64;
                let (b, v) = vals.iter().fold((0.0, 0.0), |(b, v), s| (b + s.0, v + s.1));
                cells.push(format!("{:.2} / {:.2}", 1e3 * b / n, 1e3 * v / n));
            } else {
                cells.push("–".into());
            }
        }
        writeln!(md, "| {label} | {} |", cells.join(" | "))?;
    }
    write_text(&args.out.join("bias-variance.csv"), &csv)?;
    write_text(&args.out.join("bias-variance.md"), &md)?;
    println!("wrote {}/bias-variance.md", args.out.display());
    Ok(())
}

/// One score of an outside denoiser (a line of `tools/score_oidn.py`'s CSV).
pub(crate) struct OutsideScore {
    pub view: String,
    pub denoiser: String,
    pub spp: u32,
    pub rmse: f64,
    /// The reference it was scored against (`reproduce_cmd::reference_tag`); `None` in
    /// files written before the column existed.
    pub reference: Option<String>,
    /// Pixels of the output above the footprint bound (`tools/score_scene.py`'s
    /// `footprint_excess`); `None` in files written before the column existed.
    pub footprint_above: Option<u64>,
}

/// Reads `view,denoiser,spp,rmse[,reference[,footprint_above]]` lines; a malformed line or a
/// non-finite or negative rMSE is an error naming the file and line.
pub(crate) fn read_outside_scores(path: &Path) -> anyhow::Result<Vec<OutsideScore>> {
    let text = std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    let mut out = Vec::new();
    for (i, line) in text.lines().enumerate().skip(1) {
        let f: Vec<&str> = line.split(',').collect();
        let bad = || format!("{}:{}: expected view,denoiser,spp,rmse, got '{line}'", path.display(), i + 1);
        anyhow::ensure!((4..=6).contains(&f.len()), bad());
        let spp: u32 = f[2].parse().with_context(bad)?;
        let rmse: f64 = f[3].parse().with_context(bad)?;
        anyhow::ensure!(rmse.is_finite() && rmse >= 0.0, "{}: rMSE must be finite and non-negative", bad());
        let reference = f.get(4).filter(|t| !t.is_empty()).map(|t| t.to_string());
        let footprint_above = match f.get(5).filter(|t| !t.is_empty()) {
            Some(t) => Some(t.parse::<u64>().with_context(bad)?),
            None => None,
        };
        out.push(OutsideScore {
            view: f[0].to_string(),
            denoiser: f[1].to_string(),
            spp,
            rmse,
            reference,
            footprint_above,
        });
    }
    Ok(out)
}

/// Per denoiser label, per view: the rMSE at each of [`SPPS`], and at each the mean
/// error of every tile (empty for outside scores, which come without images).
/// `splits[denoiser label][view]` = per spp (bias, variance) of its rMSE.
type Splits = BTreeMap<String, BTreeMap<String, [(f64, f64); 6]>>;

type Scores = BTreeMap<String, BTreeMap<String, ([f64; 6], Vec<Vec<f64>>)>>;

/// The mean of a per-pixel error map over square tiles of the largest side of 16, 8, 4, 2
/// or 1 that divides both dimensions (equal tiles, so the tiles' mean is the image's).
fn tile_means(map: &[f32], width: u32, height: u32) -> Vec<f64> {
    let (w, h) = (width as usize, height as usize);
    let t = [16, 8, 4, 2, 1].into_iter().find(|t| w % t == 0 && h % t == 0).expect("1 divides");
    let mut out = Vec::with_capacity((w / t) * (h / t));
    for ty in 0..h / t {
        for tx in 0..w / t {
            let s: f64 = (0..t)
                .flat_map(|y| (0..t).map(move |x| (y, x)))
                .map(|(y, x)| map[(ty * t + y) * w + tx * t + x] as f64)
                .sum();
            out.push(s / (t * t) as f64);
        }
    }
    out
}

/// Whether doubling from index `j - 1` to `j` raised the error: `Some(true)` when the
/// rise is beyond the 95 % interval of a paired bootstrap over the tiles, `Some(false)`
/// when it is within it or there is no rise, `None` without tiles (outside scores).
fn doubling_rises(row: &[f64; 6], tiles: &[Vec<f64>], j: usize) -> Option<bool> {
    let (a, b) = (&tiles[j], &tiles[j - 1]);
    if a.is_empty() || b.is_empty() {
        return None;
    }
    Some(row[j] > row[j - 1] && PairedComparison::new(a, b).is_some_and(|c| c.ci_low > 1.0))
}

fn report(args: &HeadroomArgs, refs: &[ViewReference], scores: &Scores) -> anyhow::Result<()> {
    std::fs::create_dir_all(&args.out).with_context(|| format!("creating {}", args.out.display()))?;
    let mut csv = String::from("view,denoiser,spp,rmse,reference_spp,reference_error\n");
    let mut md = String::new();
    writeln!(md, "# Headroom: denoised rMSE against uniform spp\n")?;
    writeln!(
        md,
        "`cargo xtask headroom` on {} {} views; inputs are the stores' uniform renders (alternative 0), \
         the reference each view's ground truth. Every row is a mean rMSE over the same views: those whose \
         reference error is at most {REFERENCE_FRACTION} of every denoiser's 4-spp error (the count is in \
         the last column). A doubling counts as raising a view's error when the rise is beyond the 95 % \
         interval of a paired bootstrap over the view's 16x16-pixel tiles (for outside denoisers, scored \
         without images, every measured rise counts).\n",
        refs.len(),
        args.split.name()
    )?;
    let head: Vec<String> = SPPS.iter().map(|s| format!("{s} spp")).collect();
    writeln!(
        md,
        "| denoiser | {} | err(8)/err(4) | err(16)/err(4) | doublings that raise the error | views |",
        head.join(" | ")
    )?;
    writeln!(md, "|---|{}---:|---:|---:|---:|", "---:|".repeat(SPPS.len()))?;
    let mut series = Vec::new();
    let mut excluded_notes = Vec::new();
    // A view is scored only where its reference is good enough for every denoiser's 4-spp
    // error, so that every row is a mean over the same views.
    // With --store-references a view without a ground truth counts as its store's reference.
    let good_for = |r: &ViewReference, row: &[f64; 6]| match r.error {
        Some(e) => e <= REFERENCE_FRACTION * row[2],
        None => args.store_references,
    };
    let common: Vec<bool> = refs
        .iter()
        .map(|r| scores.values().all(|per_view| per_view.get(&r.name).is_some_and(|(row, _)| good_for(r, row))))
        .collect();
    for (k, (label, per_view)) in scores.iter().enumerate() {
        let mut sums = [0.0f64; 6];
        let mut counts = [0usize; 6];
        let mut n = 0usize;
        let mut rises = Vec::new();
        let mut within = 0usize;
        let mut excluded = Vec::new();
        for (r, &in_common) in refs.iter().zip(&common) {
            let Some((row, tiles)) = per_view.get(&r.name) else { continue };
            for (j, s) in SPPS.iter().enumerate().filter(|(j, _)| row[*j].is_finite()) {
                writeln!(
                    csv,
                    "{},{label},{s},{},{},{}",
                    r.name,
                    row[j],
                    r.spp,
                    r.error.map_or(String::new(), |e| format!("{e}"))
                )?;
            }
            if !good_for(r, row) {
                excluded.push(match r.error {
                    Some(e) => format!("{} (reference error {e:.2e} against {:.2e} at 4 spp)", r.name, row[2]),
                    None => format!("{} (no ground truth: run `cargo xtask ground-truth`)", r.name),
                });
                continue;
            }
            if !in_common {
                continue; // too noisy a reference for another row
            }
            n += 1;
            for j in (0..6).filter(|&j| row[j].is_finite()) {
                sums[j] += row[j];
                counts[j] += 1;
            }
            for j in 1..6 {
                if !(row[j].is_finite() && row[j - 1].is_finite()) {
                    continue;
                }
                let rises_here = doubling_rises(row, tiles, j).unwrap_or(row[j] > row[j - 1]);
                if rises_here {
                    rises.push(format!("{} {}->{}", r.name, SPPS[j - 1], SPPS[j]));
                } else if row[j] > row[j - 1] {
                    within += 1;
                }
            }
        }
        let means: Vec<f64> =
            sums.iter().zip(&counts).map(|(s, &c)| if c > 0 { s / c as f64 } else { f64::NAN }).collect();
        let cell = |v: f64, digits: usize| if v.is_finite() { format!("{v:.digits$e}") } else { "–".into() };
        let ratio = |v: f64| if v.is_finite() { format!("{v:.3}") } else { "–".into() };
        writeln!(
            md,
            "| {label} | {} | {} | {} | {} | {n} |",
            means.iter().map(|&m| cell(m, 3)).collect::<Vec<_>>().join(" | "),
            ratio(means[3] / means[2]),
            ratio(means[4] / means[2]),
            rises.len()
        )?;
        if !rises.is_empty() {
            excluded_notes.push(format!("- {label}: the error rises at {}", rises.join(", ")));
        }
        if within > 0 {
            excluded_notes.push(format!("- {label}: {within} more measured rises are within their interval"));
        }
        if !excluded.is_empty() {
            excluded_notes.push(format!("- {label}: left out: {}", excluded.join("; ")));
        }
        series.push(Series {
            label: label.clone(),
            colour: colour()[k % 6],
            points: SPPS.iter().zip(&means).filter(|(_, m)| m.is_finite()).map(|(&s, &m)| (s as f64, m)).collect(),
        });
    }
    if !excluded_notes.is_empty() {
        writeln!(md, "\n{}", excluded_notes.join("\n"))?;
    }
    writeln!(
        md,
        "\nReferences: {} of {} views have a ground truth with an error estimate.",
        refs.iter().filter(|r| r.error.is_some()).count(),
        refs.len()
    )?;
    if args.store_references {
        writeln!(
            md,
            "The others are scored against their store's reference ({} spp), whose own error is not \
             estimated (`--store-references`): a comparison of denoisers on the same references, not \
             their error.",
            refs.iter()
                .filter(|r| r.error.is_none())
                .map(|r| r.spp.to_string())
                .collect::<BTreeSet<_>>()
                .into_iter()
                .collect::<Vec<_>>()
                .join(", ")
        )?;
    }
    write_text(&args.out.join("headroom.md"), &md)?;
    write_text(&args.out.join("headroom.csv"), &csv)?;
    line_plot(
        &args.out.join("headroom.png"),
        &format!("Denoised rMSE against uniform spp ({} views)", args.split.name()),
        "samples per pixel",
        "mean rMSE",
        &series,
        true,
        true,
    )?;
    println!("{md}");
    println!("wrote {}", args.out.join("headroom.md").display());
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tiles_average_to_the_image_mean_and_follow_its_layout() {
        // 32 x 16: two 16-pixel tiles, left 1.0, right 3.0
        let map: Vec<f32> = (0..32 * 16).map(|i| if i % 32 < 16 { 1.0 } else { 3.0 }).collect();
        assert_eq!(tile_means(&map, 32, 16), vec![1.0, 3.0]);
        // 12 x 8 has no 16- or 8-pixel tiles: 4-pixel ones
        assert_eq!(tile_means(&vec![2.0; 96], 12, 8).len(), 6);
    }

    #[test]
    fn labels_become_file_names() {
        assert_eq!(file_label("dasr Ours' (shipped; stage 1)"), "dasr-ours-shipped-stage-1");
        assert_eq!(file_label("  x  "), "x");
    }

    #[test]
    fn a_rise_counts_only_beyond_its_bootstrap_interval() {
        // independent tile errors spread +-25 % around `level` (a fixed LCG per seed)
        let noisy = |seed: u64, level: f64| -> Vec<f64> {
            let mut x = seed;
            (0..64)
                .map(|_| {
                    x = x.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
                    level * (1.0 + 0.5 * ((x >> 11) as f64 / (1u64 << 53) as f64 - 0.5))
                })
                .collect()
        };
        let mean = |v: &Vec<f64>| v.iter().sum::<f64>() / v.len() as f64;
        let mut tiles = vec![Vec::new(); 6];
        tiles[0] = noisy(1, 1.0);
        // a 1 % rise of the mean, with independent tiles: within the tiles' spread
        let other = noisy(2, 1.0);
        let scale = 1.01 * mean(&tiles[0]) / mean(&other);
        tiles[1] = other.iter().map(|v| v * scale).collect();
        tiles[2] = noisy(3, 2.0); // doubled: beyond it
        let mut row = [f64::NAN; 6];
        for j in 0..3 {
            row[j] = mean(&tiles[j]);
        }
        assert!(row[1] > row[0]);
        assert_eq!(doubling_rises(&row, &tiles, 1), Some(false));
        assert_eq!(doubling_rises(&row, &tiles, 2), Some(true));
        assert_eq!(doubling_rises(&row, &tiles, 3), None, "no tiles: outside scores");
    }
}
