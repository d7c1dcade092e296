//! `cargo xtask reproduce-table1` (and `reproduce-table2`, `reproduce-table3`,
//! `convergence`): the paper's evaluation on the dataset's test split with the trained
//! networks, every method run with the real renderer. Each view's result is cached under
//! the output directory (atomic JSON, keyed by the weights, the dataset and the settings),
//! so an interrupted run resumes where it stopped and a finished one only redraws. Test views
//! missing from the dataset are rendered first (resumably, as `cargo xtask dataset` does).

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{bail, Context};
use clap::Args;
use dasr_eval::figures::{self, method_colour, Series};
use dasr_eval::method::{render_initial, run_batches, run_method};
use dasr_eval::metrics::Metrics;
use dasr_eval::report::{write_index, write_text, RunInfo};
use dasr_eval::table::{per_view_csv, PAPER_TABLE2};
use dasr_eval::view::{eval_seed, evaluate_view, ReferenceInfo, ViewImages, ViewResult};
use dasr_eval::{Method, MethodConfig, Models, RgbImage, Table1};
use dasr_render::{PreparedScene, RenderSettings, Renderer};
use dasr_simulator::dataset::{Dataset, DatasetProfile, Split, ViewPlan};
use dasr_simulator::ground_truth::GroundTruth;
use dasr_simulator::PlanarImage;
use indicatif::{ProgressBar, ProgressStyle};
use serde::{Deserialize, Serialize};

/// Bump when what a cached view result means changes.
const CACHE_VERSION: u32 = 1;

/// The paper's six showcase scenes (Table 3).
pub const TABLE3_SCENES: [&str; 6] = ["library", "dining", "stairway", "spaceship", "monkey", "plants"];

#[derive(Args, Clone)]
pub struct EvalArgs {
    /// Dataset profile of the test views: `default` (the 2-core machine), `paper`, `tiny`, a test
    /// set at a larger film (`test-256`, `test-512`) or a profile file.
    #[arg(long, default_value = "default")]
    pub profile: String,
    /// Directory of the trained networks; default `models/<profile>`, or `models/default` for a
    /// test set (a profile of test views alone, such as `test-256`).
    #[arg(long)]
    pub weights: Option<PathBuf>,
    /// Root directory of datasets (as for `cargo xtask dataset --root`).
    #[arg(long, default_value = "data")]
    pub data: PathBuf,
    /// Output directory (tables, figures, per-view cache).
    #[arg(long, default_value = "results")]
    pub out: PathBuf,
    /// Evaluate only the first N test views (smoke runs).
    #[arg(long)]
    pub limit: Option<usize>,
    /// Cap of the equal-quality uniform search, in spp.
    #[arg(long, default_value_t = 64)]
    pub eq_max_spp: u32,
    /// Denoise every method (EQ uniform included) with this method's denoiser (`ours`,
    /// `uniform`, `variance` or `sure`) instead of each with its own: the control that
    /// compares sampling maps alone.
    #[arg(long, value_parser = parse_method)]
    pub one_denoiser: Option<Method>,
    /// Score against each test view's store reference (one 1024-spp render), ignoring any
    /// ground truth `cargo xtask ground-truth` made: the table a fresh clone prints before
    /// the references are refined (`docs/results/table1-store-references.md`).
    #[arg(long)]
    pub store_references: bool,
    #[command(flatten)]
    pub inference: crate::inference_args::InferenceArgs,
}

pub(crate) fn parse_method(s: &str) -> Result<Method, String> {
    Method::ALL.iter().copied().find(|m| m.name() == s).ok_or_else(|| {
        format!("unknown method '{s}' (known: {})", Method::ALL.iter().map(|m| m.name()).collect::<Vec<_>>().join(", "))
    })
}

#[derive(Args)]
pub struct Table1Args {
    #[command(flatten)]
    pub eval: EvalArgs,
    /// Train the training profile `--profile` names from nothing first: build every dataset it
    /// reads (`cargo xtask dataset`), train it in a fresh run directory (`cargo xtask train`,
    /// resumable) and evaluate the networks it exports there, for a reproduction from nothing.
    #[arg(long)]
    pub retrain: bool,
    /// With --retrain: the run directory to train in (a killed run resumes there); default
    /// `runs/<profile>-retrain`, which git ignores.
    #[arg(long, requires = "retrain")]
    pub retrain_dir: Option<PathBuf>,
    /// Also write the Uniform method's exact 4-spp denoiser inputs of every test view (EXR,
    /// every buffer, with the reference) under this directory, for an outside denoiser:
    /// `python3 tools/score_oidn.py DIR --out <out>/table1-oidn.csv` scores OIDN on them.
    #[arg(long)]
    pub export_inputs: Option<PathBuf>,
    /// Scores of outside denoisers on those inputs (`view,denoiser,spp,rmse`; the rows at
    /// 4 spp are used), shown as rows of Table 1; default `<out>/table1-oidn.csv`, else the
    /// committed `docs/results/table1-oidn.csv`, if it exists. Only scores made against each
    /// view's current reference count.
    #[arg(long)]
    pub outside: Option<PathBuf>,
}

/// What a view's reference is, as a short tag: `store` for the store's own reference, or
/// the ground truth's half spp and its halves' CRC-32s (not the manifest's bytes, which hold
/// render times), so that scores made against one reference are never mixed with another's.
pub fn reference_tag(view_dir: &Path) -> String {
    let manifest = GroundTruth::dir(view_dir).join("manifest.json");
    let parsed = std::fs::read_to_string(&manifest)
        .ok()
        .and_then(|t| serde_json::from_str::<dasr_simulator::ground_truth::GroundTruthManifest>(&t).ok());
    match parsed {
        Some(m) => {
            let crcs: String = m.files.iter().map(|f| format!("{:08x}", f.crc32)).collect();
            format!("gt{}-{crcs}", m.half_spp)
        }
        None => "store".into(),
    }
}

/// Writes a view's Uniform 4-spp input and its reference where `tools/score_oidn.py` reads
/// them (`<dir>/<view>/spp04.exr`, `reference.exr`, `view.json`).
fn export_inputs(
    dir: &Path,
    view: &str,
    seed: u64,
    (reference, tag): (&RgbImage, &str),
    uniform: &PlanarImage,
) -> anyhow::Result<()> {
    use crate::headroom_cmd::{planar_channels, EXPORT_CHANNELS};
    let vd = dir.join(view);
    let (w, h) = (uniform.width, uniform.height);
    dasr_render::output::write_exr_channels(&vd.join("reference.exr"), w, h, reference.exr_channels())?;
    dasr_render::output::write_exr_channels(&vd.join("spp04.exr"), w, h, planar_channels(uniform, &EXPORT_CHANNELS))?;
    let meta = serde_json::json!({
        "view": view, "method": "Uniform", "evaluation_seed": seed, "reference": tag, "reference_error": null
    });
    write_text(&vd.join("view.json"), &serde_json::to_string_pretty(&meta)?)?;
    Ok(())
}

/// Where Table 1 and Table 3 find outside scores unless told: the run's own
/// `<out>/table1-oidn.csv`, else the committed `docs/results/table1-oidn.csv`.
fn default_outside(out: &Path) -> PathBuf {
    let own = out.join("table1-oidn.csv");
    if own.exists() {
        own
    } else {
        PathBuf::from("docs/results/table1-oidn.csv")
    }
}

/// Outside scores at 4 spp by denoiser label, then view: only those made against the
/// reference each view has now (`reference_tag`); a score without a tag or with another
/// one is left out, so its view is reported missing.
/// Beside each view's rMSE, its output's pixels above the footprint bound where the file
/// counted them.
fn read_outside(ctx: &EvalContext, path: &Path) -> anyhow::Result<BTreeMap<String, OutsideViews>> {
    let tags: BTreeMap<String, String> =
        ctx.test_views().iter().map(|v| (v.name.clone(), ctx.reference_tag(v))).collect();
    let mut out: BTreeMap<String, OutsideViews> = BTreeMap::new();
    for s in crate::headroom_cmd::read_outside_scores(path)?.into_iter().filter(|s| s.spp == 4) {
        if s.reference.is_some() && s.reference.as_ref() == tags.get(&s.view) {
            let (rmse, above) = out.entry(s.denoiser).or_default();
            if let Some(n) = s.footprint_above {
                above.insert(s.view.clone(), n);
            }
            rmse.insert(s.view, s.rmse);
        }
    }
    Ok(out)
}

/// An outside denoiser's rMSE per view and its pixels above the footprint bound per view.
type OutsideViews = (BTreeMap<String, f64>, BTreeMap<String, u64>);

#[derive(Args)]
pub struct ConvergenceArgs {
    #[command(flatten)]
    pub eval: EvalArgs,
    /// Rounds of (1 spp + map + 3 adaptive) to combine.
    #[arg(long, default_value_t = 8)]
    pub batches: u32,
}

/// Refuses weights trained on another dataset key than the one evaluated (another profile,
/// renderer version or renderer output): their table would silently differ from the one
/// their manifests describe. Weights without manifests are not checked.
fn check_dataset_key(weights: &Path, trained_on: Option<&str>, dataset: &str) -> anyhow::Result<()> {
    match trained_on {
        Some(k) if k != dataset => bail!(
            "{}: the networks were trained on dataset key {k}, the test views here are dataset key {dataset} \
             (renderer {}); retrain with `cargo xtask train` on this dataset, or evaluate the dataset they were \
             trained on (--data, --profile)",
            weights.display(),
            dasr_render::RENDERER_VERSION
        ),
        _ => Ok(()),
    }
}

/// Everything an evaluation needs, loaded once.
pub struct EvalContext {
    pub args: EvalArgs,
    pub profile: DatasetProfile,
    pub dataset: Dataset,
    pub models: Models,
    pub weights: PathBuf,
    pub cfg: MethodConfig,
}

impl EvalContext {
    pub fn load(args: &EvalArgs) -> anyhow::Result<EvalContext> {
        let profile = crate::profiles().dataset(&args.profile)?;
        // a test set (every view a test view) is evaluated with the shipped networks by default
        let default_models = if profile.is_test_set() { "default" } else { profile.name.as_str() };
        let weights = args.weights.clone().unwrap_or_else(|| PathBuf::from("models").join(default_models));
        let mut models = args.inference.load(&weights)?;
        if let Some(m) = args.one_denoiser {
            models = models.with_one_denoiser(m);
        }
        let dataset = Dataset::new(&args.data, profile.clone())?;
        if profile.is_test_set() {
            tracing::info!(
                "{} is a test set: evaluating {} (trained on dataset key {})",
                profile.name,
                weights.display(),
                models.dataset_key().unwrap_or("unrecorded")
            );
        } else {
            check_dataset_key(&weights, models.dataset_key(), &dataset.key())?;
        }
        let ctx = EvalContext { args: args.clone(), profile, dataset, models, weights, cfg: MethodConfig::default() };
        ctx.render_missing_views()?;
        Ok(ctx)
    }

    /// Renders the test views this evaluation reads (its stores and 1024-spp references) that
    /// are not on disk yet, as `cargo xtask dataset --split test` would: on a fresh clone the
    /// evaluation needs nothing else. Complete views are only checked.
    fn render_missing_views(&self) -> anyhow::Result<()> {
        let mut views = self.test_views();
        for v in self.showcase_views() {
            if !views.iter().any(|w| w.name == v.name) {
                views.push(v);
            }
        }
        let start = Instant::now();
        let (report, _) = crate::dataset_cmd::render_views(&self.dataset, &views)
            .with_context(|| format!("rendering the test views into {}", self.dataset.dir().display()))?;
        if report.rendered > 0 {
            println!(
                "rendered {} test views ({} were complete) into {} in {:.0} s",
                report.rendered,
                report.skipped,
                self.dataset.dir().display(),
                start.elapsed().as_secs_f64()
            );
        }
        Ok(())
    }

    /// The test views (optionally the first `--limit`).
    pub fn test_views(&self) -> Vec<ViewPlan> {
        let mut v: Vec<ViewPlan> = self.profile.plan().into_iter().filter(|v| v.split == Split::Test).collect();
        if let Some(n) = self.args.limit {
            v.truncate(n);
        }
        v
    }

    /// The views of the figures, Table 3, the convergence run and the benchmark: the paper's
    /// six showcase scenes, or, for a profile without them (e.g. `tiny`), its first two test
    /// views; at most `--limit`.
    pub fn showcase_views(&self) -> Vec<ViewPlan> {
        let test: Vec<ViewPlan> = self.profile.plan().into_iter().filter(|v| v.split == Split::Test).collect();
        let named: Vec<ViewPlan> = TABLE3_SCENES
            .iter()
            .filter_map(|s| test.iter().find(|v| v.name == format!("showcase-{s}")).cloned())
            .collect();
        let mut v = if named.is_empty() { test.into_iter().take(2).collect() } else { named };
        if let Some(n) = self.args.limit {
            v.truncate(n);
        }
        v
    }

    pub fn models_label(&self) -> String {
        let denoisers = match self.models.one_denoiser() {
            Some(m) => format!("every method denoised by {}' denoiser", m.label()),
            None => "denoisers".into(),
        };
        let ensemble = match self.models.inference().self_ensemble {
            dasr_eval::SelfEnsemble::None => "",
            dasr_eval::SelfEnsemble::Flips => ", each run as the mean of its four flips (inference.json)",
            dasr_eval::SelfEnsemble::FlipPair => {
                ", each run as the mean of two passes, as it is and flipped in x and y (inference.json)"
            }
        };
        let precision = match self.models.sampling_map.precision() {
            dasr_nn::Precision::Fp32 => "",
            dasr_nn::Precision::Bf16 => ", convolutions in bf16",
        };
        let precision = match self.models.sampling_map.scale() {
            1 => precision.to_string(),
            s => format!("{precision}, the map network on {s}x{s} blocks"),
        };
        format!(
            "{} ({}; {denoisers} {}{ensemble}{precision})",
            self.weights.display(),
            self.models.sampling_map.architecture(),
            self.models.denoiser(Method::Ours).architecture()
        )
    }

    /// The line under a table's title when every method used one method's denoiser
    /// (`--one-denoiser`), else nothing: no table made so reads as the usual one.
    pub fn one_denoiser_line(&self) -> String {
        self.models.one_denoiser().map(|m| format!("{}\n", dasr_eval::one_denoiser_note(m))).unwrap_or_default()
    }

    /// The per-view cache key: `key` and what the view's reference is ([`reference_tag`]),
    /// so a refined ground truth re-evaluates the view.
    pub fn view_key(&self, key: &str, view: &ViewPlan) -> String {
        format!("{key}-{}", self.reference_tag(view))
    }

    /// The [`reference_tag`] of the reference this run scores `view` against: `store` under
    /// `--store-references`, whatever ground truth the view has.
    pub fn reference_tag(&self, view: &ViewPlan) -> String {
        if self.args.store_references {
            "store".into()
        } else {
            reference_tag(&self.dataset.view_dir(view))
        }
    }

    /// Loads a view's reference (its ground truth where `cargo xtask ground-truth` made
    /// one, else the store's reference) and makes its evaluation renderer settings.
    pub fn view_setup(
        &self,
        view: &ViewPlan,
    ) -> anyhow::Result<(RgbImage, ReferenceInfo, PreparedScene, RenderSettings)> {
        let renders = self.dataset.load_view(view).with_context(|| {
            format!(
                "loading test view {} of {} (build it with `cargo xtask dataset --profile {} --root {}`)",
                view.name,
                self.dataset.dir().display(),
                self.profile.name,
                self.args.data.display()
            )
        })?;
        let dir = self.dataset.view_dir(view);
        let truth = if self.args.store_references {
            None
        } else {
            GroundTruth::load(&dir, &renders).with_context(|| format!("loading the ground truth of {}", view.name))?
        };
        let mut used: Vec<u64> = renders.manifest.files.iter().map(|f| f.seed).collect();
        let (reference, info) = match &truth {
            Some(g) => {
                used.extend(g.manifest.files.iter().map(|f| f.seed));
                let info = ReferenceInfo { spp: g.total_spp(), error: Some(g.manifest.reference_error) };
                (RgbImage::from_planar(&g.reference(&renders)), info)
            }
            None => {
                let info = ReferenceInfo { spp: renders.manifest.layout.reference_spp as u64, error: None };
                (RgbImage::from_planar(&renders.reference), info)
            }
        };
        let scene = view.source.scene()?;
        let prepared = PreparedScene::new(&scene).with_context(|| format!("preparing the scene of {}", view.name))?;
        let p = &self.profile;
        let settings = RenderSettings::new(p.width, p.height).max_depth(p.max_depth).seed(eval_seed(view.seed, &used));
        Ok((reference, info, prepared, settings))
    }

    /// Cache key of a per-view result: weights, dataset, settings.
    pub fn cache_key(&self, what: &str) -> anyhow::Result<String> {
        Ok(format!(
            "v{CACHE_VERSION}-{what}-{}-{}-{:016x}",
            self.models.fingerprint()?,
            self.dataset.key(),
            dasr_simulator::dataset::debug_hash(&(format!("{:?}", self.cfg), self.args.eq_max_spp))
        ))
    }
}

/// A cached per-view result: the key it was computed under and the CRC-32 of the
/// result's exact JSON text, so a damaged entry is recomputed rather than trusted.
#[derive(Serialize, Deserialize)]
struct Cached<R> {
    key: String,
    checksum: String,
    result: R,
}

fn checksum(text: &str) -> String {
    format!("crc32:{:08x}", crc32fast::hash(text.as_bytes()))
}

/// The cached result at `path` if it was computed under `key` and is intact; a damaged
/// entry is reported (naming the file) and treated as absent.
fn read_cached<T: for<'de> Deserialize<'de>>(path: &Path, key: &str) -> Option<T> {
    let text = std::fs::read_to_string(path).ok()?;
    let damaged = |why: String| {
        eprintln!("warning: {}: damaged cache entry ({why}); evaluating it again", path.display());
    };
    let c: Cached<Box<serde_json::value::RawValue>> = match serde_json::from_str(&text) {
        Ok(c) => c,
        Err(e) => {
            damaged(e.to_string());
            return None;
        }
    };
    if c.key != key {
        return None;
    }
    let found = checksum(c.result.get());
    if found != c.checksum {
        damaged(format!("result checksum {found}, recorded {}", c.checksum));
        return None;
    }
    serde_json::from_str(c.result.get()).map_err(|e| damaged(e.to_string())).ok()
}

fn write_cached<T: Serialize>(path: &Path, key: &str, result: T) -> anyhow::Result<()> {
    let result = serde_json::to_string_pretty(&result)?;
    let checksum = checksum(&result);
    let result = serde_json::value::RawValue::from_string(result)?;
    write_text(path, &serde_json::to_string_pretty(&Cached { key: key.to_string(), checksum, result })?)?;
    Ok(())
}

fn bar(n: usize, what: &str) -> ProgressBar {
    let bar = ProgressBar::new(n as u64);
    bar.set_style(
        ProgressStyle::with_template(&format!(
            "{{spinner}} [{{elapsed_precise}}] {{wide_bar}} {{pos}}/{{len}} {what} {{msg}} ETA {{eta}}"
        ))
        .expect("valid template"),
    );
    bar
}

/// Evaluates (or reads from the cache) every view of `views`; the showcase views also keep
/// their images for the figures.
pub fn evaluate_views(ctx: &EvalContext, views: &[ViewPlan], export: Option<&Path>) -> anyhow::Result<Vec<ViewResult>> {
    let key = ctx.cache_key("table1")?;
    let dir = ctx.args.out.join("views");
    let pb = bar(views.len(), "views");
    let figure_views: Vec<String> = ctx.showcase_views().into_iter().map(|v| v.name).collect();
    let mut results = Vec::new();
    for view in views {
        pb.set_message(view.name.clone());
        let path = dir.join(format!("{}.json", view.name));
        let images_dir = ctx.args.out.join("images").join(&view.name);
        let showcase = figure_views.contains(&view.name);
        let exported = export.is_none_or(|d| d.join(&view.name).join("view.json").is_file());
        let view_key = ctx.view_key(&key, view);
        if let Some(r) = read_cached::<ViewResult>(&path, &view_key).filter(|_| exported) {
            if !showcase || ViewImages::load(&images_dir).is_ok() {
                results.push(r);
                pb.inc(1);
                continue;
            }
        }
        let (reference, info, prepared, settings) = ctx.view_setup(view)?;
        let renderer = Renderer::new(&prepared, settings);
        let (mut r, images, inputs) =
            evaluate_view(&view.name, &renderer, &ctx.models, &reference, &ctx.cfg, ctx.args.eq_max_spp)
                .with_context(|| format!("evaluating {}", view.name))?;
        if let Some(dir) = export {
            let (_, uniform) = inputs.iter().find(|(m, _)| *m == Method::Uniform).expect("uniform is in ALL");
            let tag = ctx.reference_tag(view);
            export_inputs(dir, &view.name, r.seed, (&reference, &tag), uniform)?;
        }
        if showcase {
            images.save(&images_dir)?;
        }
        r.reference = Some(info);
        write_cached(&path, &view_key, &r)?;
        let line = format!(
            "{}: rMSE x1e-3 variance {:.2}, SURE {:.2}, uniform {:.2}, ours {:.2}; EQ {} spp ({:.1}s)",
            view.name,
            r.method(Method::Variance).map_or(f64::NAN, |m| m.metrics.rmse * 1e3),
            r.method(Method::Sure).map_or(f64::NAN, |m| m.metrics.rmse * 1e3),
            r.method(Method::Uniform).map_or(f64::NAN, |m| m.metrics.rmse * 1e3),
            r.method(Method::Ours).map_or(f64::NAN, |m| m.metrics.rmse * 1e3),
            r.eq.spp.map_or(format!(">{}", r.eq.stopped_at), |s| s.to_string()),
            r.seconds
        );
        pb.suspend(|| println!("{line}"));
        results.push(r);
        pb.inc(1);
    }
    pb.finish_and_clear();
    Ok(results)
}

/// What the references of `results` are: how many are ground truths (and of how many spp)
/// and the largest estimated reference error relative to the Uniform method's rMSE.
fn reference_note(results: &[ViewResult]) -> String {
    let truths: Vec<(&str, u64, f64, f64)> = results
        .iter()
        .filter_map(|r| {
            let info = r.reference?;
            Some((r.view.as_str(), info.spp, info.error?, r.method(Method::Uniform)?.metrics.rmse))
        })
        .collect();
    if truths.is_empty() {
        return "References: each view's store reference (one render; its error is not estimated: run \
                `cargo xtask ground-truth`)."
            .into();
    }
    let (lo, hi) = truths.iter().fold((u64::MAX, 0), |(lo, hi), t| (lo.min(t.1), hi.max(t.1)));
    let worst = truths.iter().max_by(|a, b| (a.2 / a.3).total_cmp(&(b.2 / b.3))).expect("non-empty");
    format!(
        "References: {} of {} views use their ground truth ({lo}–{hi} spp, two independent halves); the largest \
         estimated reference error is {:.1} % of the Uniform method's rMSE ({}); the other views use the store's \
         reference.",
        truths.len(),
        results.len(),
        100.0 * worst.2 / worst.3,
        worst.0
    )
}

fn showcase_images(ctx: &EvalContext, results: &[ViewResult]) -> Vec<(String, ViewImages)> {
    ctx.showcase_views()
        .into_iter()
        .map(|v| v.name)
        .filter(|n| results.iter().any(|r| &r.view == n))
        .filter_map(|n| ViewImages::load(&ctx.args.out.join("images").join(&n)).ok().map(|i| (n, i)))
        .collect()
}

fn machine_note() -> String {
    let load = std::fs::read_to_string("/proc/loadavg").unwrap_or_default();
    format!(
        "Machine: {} threads, load average {} at the end.",
        std::thread::available_parallelism().map_or(0, |n| n.get()),
        load.split_whitespace().take(3).collect::<Vec<_>>().join(" ")
    )
}

/// The `cargo xtask` steps that train the training profile `--profile` names from nothing:
/// every dataset it reads (its own and its extra datasets, each once), then the training into
/// `run_dir`, a directory no committed checkpoint is in (a killed `--retrain` resumes it), with
/// the networks exported to `run_dir/models`, which the evaluation then reads.
fn retrain_steps(args: &EvalArgs, run_dir: &std::path::Path) -> anyhow::Result<Vec<Vec<String>>> {
    let data = args.data.display().to_string();
    let training = crate::profiles().training(&args.profile).context("--retrain")?;
    let p = &training.profile;
    let datasets = crate::train_cmd::dataset_specs(&training);
    let profile_spec = training.file.as_ref().map_or_else(|| p.name.clone(), |f| f.display().to_string());
    let mut steps: Vec<Vec<String>> = datasets
        .into_iter()
        .map(|d| vec!["dataset".into(), "--profile".into(), d, "--root".into(), data.clone()])
        .collect();
    let run = run_dir.display().to_string();
    steps.push(
        ["train", "--profile", &profile_spec, "--data", &data, "--run-dir", &run, "--models", &format!("{run}/models")]
            .iter()
            .map(|s| s.to_string())
            .collect(),
    );
    Ok(steps)
}

/// The run directory of `--retrain`: `--retrain-dir`, or `runs/<profile>-retrain`.
fn retrain_dir(args: &Table1Args) -> PathBuf {
    args.retrain_dir.clone().unwrap_or_else(|| {
        let stem = std::path::Path::new(&args.eval.profile)
            .file_stem()
            .map_or_else(|| args.eval.profile.clone(), |s| s.to_string_lossy().into_owned());
        PathBuf::from("runs").join(format!("{stem}-retrain"))
    })
}

/// Trains `--profile` from nothing into its retrain directory; returns the models directory
/// it exported.
fn retrain(args: &Table1Args) -> anyhow::Result<PathBuf> {
    let exe = std::env::current_exe()?;
    let run_dir = retrain_dir(args);
    for step in retrain_steps(&args.eval, &run_dir)? {
        println!("--retrain: cargo xtask {}", step.join(" "));
        let status = std::process::Command::new(&exe).args(&step).status()?;
        if !status.success() {
            bail!("--retrain: `cargo xtask {}` failed ({status})", step.join(" "));
        }
    }
    Ok(run_dir.join("models"))
}

pub fn table1(args: Table1Args) -> anyhow::Result<()> {
    let start = Instant::now();
    let mut eval = args.eval.clone();
    if args.retrain {
        eval.weights = Some(retrain(&args)?);
        // the evaluation's dataset is the one the training profile trains on
        eval.profile = crate::profiles().training(&args.eval.profile)?.profile.dataset;
    }
    let ctx = EvalContext::load(&eval)?;
    let views = ctx.test_views();
    println!("Table 1: {} test views of {} with {}", views.len(), ctx.dataset.dir().display(), ctx.models_label());
    let results = evaluate_views(&ctx, &views, args.export_inputs.as_deref())?;
    let mut table = Table1::from_results(&results, ctx.args.eq_max_spp);
    table.one_denoiser = ctx.models.one_denoiser();
    let out = &ctx.args.out;
    // the run's own scores, else the committed ones (used only where the references match)
    let outside = args.outside.clone().unwrap_or_else(|| default_outside(out));
    if outside.exists() {
        for (label, (scores, above)) in read_outside(&ctx, &outside)? {
            if let Err(missing) = table.add_outside(&label, &results, &scores, &above) {
                println!(
                    "warning: {}: no {label} score against the current reference for {} of the {} views ({}); its row is left out. Rescore with \
                     `cargo xtask reproduce-table1 --export-inputs DIR` and `python3 tools/score_oidn.py DIR --out {}`",
                    outside.display(),
                    missing.len(),
                    results.len(),
                    missing.join(", "),
                    outside.display()
                );
            }
        }
    } else if args.outside.is_some() {
        bail!("{}: no such file of outside scores", outside.display());
    }
    let md = format!("{}\n{}\n", table.to_markdown(), reference_note(&results));
    println!("\n{md}");
    write_text(&out.join("table1.md"), &md)?;
    write_text(&out.join("table1.csv"), &table.to_csv())?;
    write_text(&out.join("per-view.csv"), &per_view_csv(&results))?;
    figures::fig5_relative_rmse(&results, &out.join("fig5-relative-rmse.png"))?;
    figures::fig6_eq_histogram(&results, ctx.args.eq_max_spp, &out.join("fig6-eq-histogram.png"))?;
    let show = showcase_images(&ctx, &results);
    let mut corr = Vec::new();
    if !show.is_empty() {
        figures::fig7_grid(&show, &out.join("fig7-grid.png"))?;
        figures::fig8_maps(&show, &out.join("fig8-maps.png"))?;
        corr = figures::map_vs_error(&show, &out.join("map-vs-error.png"))?;
    }
    let info = RunInfo {
        command: format!(
            "cargo xtask reproduce-table1 --profile {} --weights {} --data {} --out {}{}",
            ctx.profile.name,
            ctx.weights.display(),
            ctx.args.data.display(),
            out.display(),
            ctx.models.one_denoiser().map(|m| format!(" --one-denoiser {}", m.name())).unwrap_or_default()
        ),
        models: ctx.models_label(),
        dataset: ctx.dataset.dir().display().to_string(),
        seconds: start.elapsed().as_secs_f64(),
        machine: machine_note(),
    };
    write_index(out, &table, &results, &corr, &info)?;
    println!(
        "wrote {}/{{table1.md, table1.csv, per-view.csv, index.md, fig*.png}} in {:.0}s",
        out.display(),
        start.elapsed().as_secs_f64()
    );
    Ok(())
}

/// Table 3: the six showcase scenes (their Table 1 results, from the same cache).
pub fn table3(args: EvalArgs) -> anyhow::Result<()> {
    let ctx = EvalContext::load(&args)?;
    let views = ctx.showcase_views();
    let results = evaluate_views(&ctx, &views, None)?;
    // outside denoisers on Uniform's exact 4-spp inputs, as Table 1 reads them
    let outside_path = default_outside(&ctx.args.out);
    let outside = if outside_path.exists() { read_outside(&ctx, &outside_path)? } else { BTreeMap::new() };
    let mut s = String::from(
        "Table 3: rMSE × 1e-3 on the showcase scenes (paper's rMSE, unclipped; EQ = uniform spp matching ours).\n",
    );
    s.push_str(&ctx.one_denoiser_line());
    if !outside.is_empty() {
        s.push_str(&format!(
            "Outside denoisers on the Uniform method's exact 4-spp inputs, from `{}` (– where it has no score against \
             the view's current reference).\n",
            outside_path.display()
        ));
    }
    s.push('\n');
    let extra: String = outside.keys().map(|l| format!(" {l} on Uniform's inputs |")).collect();
    s.push_str(&format!(
        "| scene | Variance | SURE | Uniform | Ours | EQ spp |{extra}\n|---|---:|---:|---:|---:|---:|{}\n",
        "---:|".repeat(outside.len())
    ));
    for r in &results {
        let e = |m: Method| r.method(m).map_or(String::new(), |x| format!("{:.2}", x.metrics.rmse * 1e3));
        let o: String = outside
            .values()
            .map(|(per_view, _)| per_view.get(&r.view).map_or(" – |".to_string(), |v| format!(" {:.2} |", v * 1e3)))
            .collect();
        s.push_str(&format!(
            "| {} | {} | {} | {} | {} | {} |{o}\n",
            r.view.trim_start_matches("showcase-"),
            e(Method::Variance),
            e(Method::Sure),
            e(Method::Uniform),
            e(Method::Ours),
            r.eq.spp.map_or(format!(">{}", r.eq.stopped_at), |n| n.to_string())
        ));
    }
    println!("{s}");
    write_text(&ctx.args.out.join("table3.md"), &s)?;
    Ok(())
}

#[derive(Serialize, Deserialize)]
struct Table2View {
    /// (initial spp, metrics) of SURE.
    rows: Vec<(u32, Metrics)>,
}

/// Table 2: SURE from 1, 2 and 3 initial spp (4 spp in all), with the SURE denoiser.
pub fn table2(args: EvalArgs) -> anyhow::Result<()> {
    let ctx = EvalContext::load(&args)?;
    let views = ctx.test_views();
    let key = ctx.cache_key("table2")?;
    let pb = bar(views.len(), "views");
    let mut all: Vec<Table2View> = Vec::new();
    for view in &views {
        pb.set_message(view.name.clone());
        let path = ctx.args.out.join("table2").join(format!("{}.json", view.name));
        let view_key = ctx.view_key(&key, view);
        if let Some(r) = read_cached::<Table2View>(&path, &view_key) {
            all.push(r);
            pb.inc(1);
            continue;
        }
        let (reference, _, prepared, settings) = ctx.view_setup(view)?;
        let renderer = Renderer::new(&prepared, settings);
        let mut rows = Vec::new();
        for initial_spp in 1..=3u32 {
            let cfg = MethodConfig { initial_spp, additional_spp: 4 - initial_spp, ..ctx.cfg.clone() };
            let initial = render_initial(&renderer, initial_spp)?;
            let out = run_method(&renderer, &ctx.models, Method::Sure, &initial, &cfg)?;
            rows.push((initial_spp, Metrics::compute(&out.denoised, &reference)?));
        }
        let r = Table2View { rows };
        write_cached(&path, &view_key, &r)?;
        all.push(r);
        pb.inc(1);
    }
    pb.finish_and_clear();
    let mut s = format!(
        "Table 2: SURE from 1, 2, 3 initial spp (4 spp in all; SURE denoiser) on {} test views; rMSE × 1e-3 \
         (paper's, unclipped).\n{}\n| initial spp | rMSE | paper | rMSE clip | PSNR dB | SSIM |\n|---:|---:|---:|---:|---:|---:|\n",
        all.len(),
        ctx.one_denoiser_line()
    );
    for (k, &(spp, paper)) in PAPER_TABLE2.iter().enumerate() {
        let ms: Vec<Metrics> = all.iter().filter_map(|v| v.rows.get(k).map(|r| r.1)).collect();
        if let Some(m) = Metrics::mean(&ms) {
            s.push_str(&format!(
                "| {spp} | {:.2} | {paper:.2} | {:.2} | {:.2} | {:.4} |\n",
                m.rmse * 1e3,
                m.rmse_clipped * 1e3,
                m.psnr,
                m.ssim
            ));
        }
    }
    s.push_str(
        "\nThe SURE denoiser was trained on 1 + 3 spp inputs; the paper does not say whether it retrained per row.\n",
    );
    println!("{s}");
    write_text(&ctx.args.out.join("table2.md"), &s)?;
    Ok(())
}

/// Fig. 10: batches of (1 spp + map + 3 adaptive), combined and denoised, on the showcase
/// scenes, for every method; rMSE against spp.
pub fn convergence(args: ConvergenceArgs) -> anyhow::Result<()> {
    let ctx = EvalContext::load(&args.eval)?;
    let views = ctx.showcase_views();
    let pb = bar(views.len() * Method::ALL.len(), "runs");
    let mut csv = String::from("view,method,batches,mean_spp,rmse,rmse_clipped,psnr_db\n");
    // Mean rMSE over the views, per method and batch count.
    let mut sums = vec![vec![0.0f64; args.batches as usize]; Method::ALL.len()];
    for view in &views {
        let (reference, _, prepared, settings) = ctx.view_setup(view)?;
        for (k, &m) in Method::ALL.iter().enumerate() {
            pb.set_message(format!("{} {}", view.name, m.name()));
            let base = settings.seed;
            let steps = run_batches(
                &prepared,
                settings,
                |b| base ^ ((b as u64 + 1) << 48),
                &ctx.models,
                m,
                &ctx.cfg,
                args.batches,
            )?;
            for s in &steps {
                let x = Metrics::compute(&s.denoised, &reference)?;
                sums[k][s.batches as usize - 1] += x.rmse;
                csv.push_str(&format!(
                    "{},{},{},{},{},{},{}\n",
                    view.name,
                    m.name(),
                    s.batches,
                    s.mean_spp,
                    x.rmse,
                    x.rmse_clipped,
                    x.psnr
                ));
            }
            pb.inc(1);
        }
    }
    pb.finish_and_clear();
    let n = views.len() as f64;
    let series: Vec<Series> = Method::ALL
        .iter()
        .enumerate()
        .map(|(k, &m)| Series {
            label: m.label().to_string(),
            colour: method_colour(m),
            points: (0..args.batches as usize).map(|b| (4.0 * (b + 1) as f64, sums[k][b] / n)).collect(),
        })
        .collect();
    let out = &ctx.args.out;
    write_text(&out.join("convergence.csv"), &csv)?;
    figures::line_plot(
        &out.join("fig10-convergence.png"),
        &format!("Fig. 10: batches of 1 spp + map + 3 adaptive (mean of {} scenes)", views.len()),
        "spp",
        "rMSE (denoised)",
        &series,
        false,
        true,
    )?;
    print!("{}", ctx.one_denoiser_line());
    println!("mean rMSE x1e-3 after each batch of 4 spp:");
    for (k, &m) in Method::ALL.iter().enumerate() {
        let v: Vec<String> = sums[k].iter().map(|s| format!("{:.2}", s / n * 1e3)).collect();
        println!("  {:8} {}", m.label(), v.join(" "));
    }
    println!("wrote {}/convergence.csv and fig10-convergence.png", out.display());
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn args() -> EvalArgs {
        EvalArgs {
            profile: "default".into(),
            weights: None,
            data: "data".into(),
            out: "results".into(),
            limit: None,
            eq_max_spp: 64,
            one_denoiser: None,
            store_references: false,
            inference: Default::default(),
        }
    }

    #[test]
    fn retrain_builds_every_dataset_then_trains_into_a_fresh_run_directory() {
        let steps = |profile: &str| -> anyhow::Result<Vec<String>> {
            let a = EvalArgs { profile: profile.into(), ..args() };
            Ok(retrain_steps(&a, Path::new("runs/x-retrain"))?.iter().map(|v| v.join(" ")).collect())
        };
        // the recipe reads the rooms, the lamp-lit family, the further rooms validation views
        // and the rooms at 256x256: each dataset built first, once, then one run from
        // nothing, never into runs/ of a committed checkpoint and never over models/
        let recipe = steps("default").unwrap();
        let datasets = ["default", "lamp-lit", "lamp-lit-validation", "rooms-validation", "rooms-256"]
            .map(|d| format!("dataset --profile {d} --root data"));
        assert_eq!(recipe[..5], datasets);
        let file = crate::profiles().root.join("training").join("default.toml");
        assert_eq!(
            recipe[5],
            format!(
                "train --profile {} --data data --run-dir runs/x-retrain --models runs/x-retrain/models",
                file.display()
            )
        );
        assert_eq!(recipe.len(), 6);
        // a built-in profile, by name
        assert_eq!(
            steps("tiny").unwrap(),
            [
                "dataset --profile tiny --root data",
                "train --profile tiny --data data --run-dir runs/x-retrain --models runs/x-retrain/models"
            ]
        );
        let e = format!("{:#}", steps("nope").unwrap_err());
        assert!(e.contains("`nope`") && e.contains("training/nope.toml"), "{e}");
        let t = |retrain_dir: Option<&str>, profile: &str| Table1Args {
            eval: EvalArgs { profile: profile.into(), ..args() },
            retrain: true,
            retrain_dir: retrain_dir.map(PathBuf::from),
            export_inputs: None,
            outside: None,
        };
        assert_eq!(retrain_dir(&t(None, "default")), Path::new("runs/default-retrain"));
        assert_eq!(retrain_dir(&t(None, "profiles/training/smoke.toml")), Path::new("runs/smoke-retrain"));
        assert_eq!(retrain_dir(&t(Some("/tmp/r"), "default")), Path::new("/tmp/r"));
    }

    #[test]
    fn weights_of_another_dataset_key_are_refused_naming_both_keys() {
        let w = Path::new("models/x");
        assert!(check_dataset_key(w, Some("abc"), "abc").is_ok());
        assert!(check_dataset_key(w, None, "abc").is_ok());
        let e = check_dataset_key(w, Some("abc"), "def").unwrap_err().to_string();
        assert!(e.contains("models/x") && e.contains("abc") && e.contains("def"), "{e}");
        assert!(e.contains(dasr_render::RENDERER_VERSION), "{e}");
    }
}
