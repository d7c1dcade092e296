//! `cargo xtask bench --equal-time`: dasr against the alternative a user would pick, uniform
//! samples denoised by Intel Open Image Denoise 2, at equal wall time, on scenes rendered at
//! several film sizes (the showcase scenes and the scene files of `scenes/outside/`, each file
//! keeping its camera).
//!
//! For each (scene, size) it renders two independent references (cached under
//! `OUT/equal-time-references/`), then measures rMSE and wall time of
//! - dasr adaptive, 1 + (B − 1) spp through `dasr::AdaptiveRenderer` at each budget B;
//! - uniform spp denoised by the Uniform method's denoiser (`Models::denoise_as`);
//! - uniform spp denoised by OIDN (`tools/oidn_worker.py`, one Python process kept alive),
//!   at 1, 2, 4, … spp until its time passes dasr's largest;
//!
//! **warm** (networks and OIDN's device loaded once, a warm-up call per size untimed, medians
//! of `--repeats`) and **cold** (`xtask render` and `oidn_worker.py denoise` as fresh
//! processes, the process wall time). Each dasr budget's verdict compares its error with
//! OIDN's error at the same seconds, interpolated log-log on OIDN's rMSE-against-seconds
//! curve ([`verdict`]). Writes `equal-time.md`, `equal-time.csv` and `equal-time.png`.

use std::io::{BufRead, BufReader, Read, Write};
use std::path::{Path, PathBuf};
use std::process::{Child, ChildStdin, ChildStdout, Command, Stdio};
use std::time::Instant;

use anyhow::{bail, Context};
use clap::Args;
use dasr::{AdaptiveRenderer, Budget, Method, Models, RgbImage};
use dasr_eval::figures::{line_plot_grid, Panel, Series};
use dasr_eval::metrics::rmse;
use dasr_eval::report::write_text;
use dasr_render::output::{read_exr, write_exr_channels};
use dasr_render::{PreparedScene, RenderBuffers, RenderSettings, Renderer};
use plotters::style::RGBColor;

use crate::scene_arg;

/// The options of `bench --equal-time` (beside `--budgets`, `--repeats`, `--weights`, `--out`).
#[derive(Args, Clone, Debug)]
pub struct EqualTimeArgs {
    /// Measure dasr against uniform + OIDN at equal wall time (`equal-time.md`) instead of the
    /// test views' bench.
    #[arg(long)]
    pub equal_time: bool,
    /// Film sizes, WxH (scene files keep their camera; only the film changes).
    #[arg(long, value_delimiter = ',', default_value = "128x128,256x256,512x512,1920x1080")]
    pub sizes: Vec<String>,
    /// Scenes (`showcase:NAME` or scene files); default: every showcase scene, then
    /// `scenes/outside/*.toml` and `scenes/textured_room.toml`.
    #[arg(long, value_delimiter = ',')]
    pub scenes: Vec<String>,
    /// Spp of each of the two references, one per size (or one for all).
    #[arg(long, value_delimiter = ',', default_value = "1024,512,256,64")]
    pub ref_spp: Vec<u32>,
    /// Largest uniform spp tried for the uniform curves.
    #[arg(long, default_value_t = 256)]
    pub max_spp: u32,
    /// Skip the cold (fresh process) measurements.
    #[arg(long)]
    pub no_cold: bool,
    /// Fresh processes per cold measurement (median kept).
    #[arg(long, default_value_t = 1)]
    pub cold_repeats: u32,
    /// A short smoke run: 128x128 (unless --sizes), the Cornell box (unless --scenes),
    /// budgets 4 and 8, one repeat, 64-spp references.
    #[arg(long)]
    pub quick: bool,
    /// The Python interpreter that runs `tools/oidn_worker.py`.
    #[arg(long, default_value = "python3")]
    pub python: String,
    /// Render seed of the measured images (the references use 1001 and 1002).
    #[arg(long, default_value_t = 7)]
    pub seed: u64,
}

// ---------------------------------------------------------------------------------------
// Equal-time arithmetic

/// How dasr's cell compares with uniform + OIDN at the same wall time.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Verdict {
    /// dasr's error is below OIDN's at dasr's time.
    Wins,
    /// dasr's error is at or above OIDN's at dasr's time.
    Loses,
    /// OIDN's curve does not reach dasr's time and does not settle it.
    Unresolved(&'static str),
}

impl Verdict {
    pub fn label(&self) -> String {
        match self {
            Verdict::Wins => "dasr".into(),
            Verdict::Loses => "OIDN".into(),
            Verdict::Unresolved(why) => format!("unresolved ({why})"),
        }
    }
}

/// The error of a curve of (seconds, rMSE) points at `t` seconds, interpolated linearly in
/// log seconds and log rMSE between the two points whose times bracket `t` (points sorted
/// by time); `None` outside the curve's times.
pub fn error_at_time(curve: &[(f64, f64)], t: f64) -> Option<f64> {
    let mut c: Vec<(f64, f64)> = curve.iter().copied().filter(|p| p.0 > 0.0 && p.1 > 0.0).collect();
    c.sort_by(|a, b| a.0.total_cmp(&b.0));
    let (first, last) = (c.first()?, c.last()?);
    if t < first.0 || t > last.0 || t <= 0.0 {
        return None;
    }
    for w in c.windows(2) {
        let ((t0, e0), (t1, e1)) = (w[0], w[1]);
        if t >= t0 && t <= t1 {
            let u = if t1 == t0 { 0.0 } else { (t.ln() - t0.ln()) / (t1.ln() - t0.ln()) };
            return Some((e0.ln() + u * (e1.ln() - e0.ln())).exp());
        }
    }
    Some(first.1) // a single point at exactly t
}

/// dasr's error `e` in `t` seconds against OIDN's (seconds, rMSE) curve: OIDN's error at
/// `t` where the curve covers it; if dasr is faster than OIDN's fastest point, a win when it
/// is also at least as accurate as that point; if dasr is slower than OIDN's slowest point,
/// a loss when OIDN reached dasr's error or lower in less time.
pub fn verdict(curve: &[(f64, f64)], t: f64, e: f64) -> (Option<f64>, Verdict) {
    if let Some(o) = error_at_time(curve, t) {
        return (Some(o), if e < o { Verdict::Wins } else { Verdict::Loses });
    }
    let valid: Vec<&(f64, f64)> = curve.iter().filter(|p| p.0 > 0.0 && p.1 > 0.0).collect();
    let Some(fastest) = valid.iter().min_by(|a, b| a.0.total_cmp(&b.0)) else {
        return (None, Verdict::Unresolved("no OIDN points"));
    };
    if t < fastest.0 {
        return if e <= fastest.1 {
            (None, Verdict::Wins)
        } else {
            (None, Verdict::Unresolved("faster than OIDN's fastest point, less accurate"))
        };
    }
    if valid.iter().any(|p| p.0 <= t && p.1 <= e) {
        (None, Verdict::Loses)
    } else {
        (None, Verdict::Unresolved("OIDN not measured up to dasr's time"))
    }
}

/// The uniform spp levels: 1, 2, 4, … while the last level's time is below `target` seconds
/// (one more level past it, so the curve brackets it), at least up to 4, at most `max`.
fn next_level(levels: &[(u32, f64)], target: f64, max: u32) -> Option<u32> {
    let &(spp, secs) = levels.last()?;
    let next = spp.checked_mul(2)?;
    if next > max || (spp >= 4 && secs > target) {
        return None;
    }
    Some(next)
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    if v.is_empty() {
        return f64::NAN;
    }
    let n = v.len();
    if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    }
}

fn parse_size(s: &str) -> anyhow::Result<(u32, u32)> {
    let (w, h) = s.split_once(['x', 'X']).with_context(|| format!("--sizes: '{s}' is not WxH (e.g. 256x256)"))?;
    let (w, h): (u32, u32) = (
        w.trim().parse().with_context(|| format!("--sizes: '{s}': width '{w}' is not a number"))?,
        h.trim().parse().with_context(|| format!("--sizes: '{s}': height '{h}' is not a number"))?,
    );
    if w < 8 || h < 8 {
        bail!("--sizes: {w}x{h} is below 8x8");
    }
    Ok((w, h))
}

// ---------------------------------------------------------------------------------------
// The OIDN sidecar

/// `tools/oidn_worker.py serve`, one process kept alive for the warm measurements.
pub struct OidnWorker {
    child: Child,
    stdin: ChildStdin,
    stdout: BufReader<ChildStdout>,
    pub version: String,
}

/// The sidecar's answer to one denoise request.
pub struct OidnAnswer {
    pub image: Vec<f32>,
    pub median: f64,
}

/// Why OIDN could not be started.
pub enum OidnStart {
    Ready(OidnWorker),
    /// pyoidn (or Python) is missing: the message says how to install it.
    Missing(String),
}

pub fn worker_script() -> PathBuf {
    PathBuf::from("tools/oidn_worker.py")
}

impl OidnWorker {
    pub fn start(python: &str, script: &Path) -> anyhow::Result<OidnStart> {
        if !script.is_file() {
            bail!("{}: the OIDN sidecar is missing (run from the repository root)", script.display());
        }
        let mut child = match Command::new(python)
            .arg(script)
            .arg("serve")
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .stderr(Stdio::inherit())
            .spawn()
        {
            Ok(c) => c,
            Err(e) => {
                return Ok(OidnStart::Missing(format!(
                    "cannot run '{python}' ({e}); install Python 3 and `pip install pyoidn`"
                )))
            }
        };
        let stdin = child.stdin.take().context("the OIDN sidecar's stdin")?;
        let mut stdout = BufReader::new(child.stdout.take().context("the OIDN sidecar's stdout")?);
        let mut line = String::new();
        stdout.read_line(&mut line).with_context(|| format!("{}: reading its greeting", script.display()))?;
        let hello: serde_json::Value = serde_json::from_str(&line)
            .with_context(|| format!("{}: its greeting is not JSON: {line:?}", script.display()))?;
        if hello["ok"] != true {
            let _ = child.wait();
            let msg = hello["error"].as_str().unwrap_or("pyoidn is missing; install it: pip install pyoidn");
            return Ok(OidnStart::Missing(msg.to_string()));
        }
        let version = hello["oidn"].as_str().unwrap_or("2").to_string();
        Ok(OidnStart::Ready(OidnWorker { child, stdin, stdout, version }))
    }

    fn answer(&mut self) -> anyhow::Result<serde_json::Value> {
        let mut line = String::new();
        if self.stdout.read_line(&mut line).context("reading the OIDN sidecar's answer")? == 0 {
            bail!("the OIDN sidecar ended without answering");
        }
        let v: serde_json::Value =
            serde_json::from_str(&line).with_context(|| format!("the OIDN sidecar's answer is not JSON: {line:?}"))?;
        if v["ok"] != true {
            bail!("the OIDN sidecar refused the request: {}", v["error"].as_str().unwrap_or("(no message)"));
        }
        Ok(v)
    }

    /// Denoises interleaved (H, W, 3) colour, albedo and normal: `warmup` untimed calls,
    /// then `repeats` timed ones; the image and the median seconds.
    pub fn denoise(
        &mut self,
        width: u32,
        height: u32,
        buffers: [&[f32]; 3],
        warmup: u32,
        repeats: u32,
    ) -> anyhow::Result<OidnAnswer> {
        let n = 3 * width as usize * height as usize;
        for (b, name) in buffers.iter().zip(["colour", "albedo", "normal"]) {
            if b.len() != n {
                bail!("OIDN input '{name}' holds {} values, a {width}x{height} image needs {n}", b.len());
            }
        }
        let req = serde_json::json!({"op": "denoise", "width": width, "height": height,
            "warmup": warmup, "repeats": repeats.max(1), "quality": "high"});
        let mut bytes = Vec::with_capacity(3 * n * 4);
        for b in buffers {
            for v in b {
                bytes.extend_from_slice(&v.to_le_bytes());
            }
        }
        writeln!(self.stdin, "{req}").context("writing to the OIDN sidecar")?;
        self.stdin.write_all(&bytes).context("writing to the OIDN sidecar")?;
        self.stdin.flush().context("writing to the OIDN sidecar")?;
        let v = self.answer()?;
        let median = v["median"].as_f64().context("the OIDN sidecar's answer has no 'median'")?;
        let mut raw = vec![0u8; n * 4];
        self.stdout.read_exact(&mut raw).context("reading the OIDN sidecar's image")?;
        let image = raw.chunks_exact(4).map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]])).collect();
        Ok(OidnAnswer { image, median })
    }
}

impl Drop for OidnWorker {
    fn drop(&mut self) {
        let _ = writeln!(self.stdin, "{{\"op\": \"quit\"}}");
        let _ = self.stdin.flush();
        let _ = self.child.wait();
    }
}

fn interleaved(v: &[glam::Vec3]) -> Vec<f32> {
    v.iter().flat_map(|p| [p.x, p.y, p.z]).collect()
}

fn planar_from_interleaved(width: u32, height: u32, v: &[f32]) -> anyhow::Result<RgbImage> {
    let m = width as usize * height as usize;
    let mut data = vec![0.0f32; 3 * m];
    for i in 0..m {
        for c in 0..3 {
            data[c * m + i] = v[3 * i + c];
        }
    }
    Ok(RgbImage::new(width, height, data)?)
}

fn rgb_of_exr(path: &Path) -> anyhow::Result<RgbImage> {
    let img = read_exr(path)?;
    let mut data = Vec::with_capacity(3 * img.width as usize * img.height as usize);
    for c in ["R", "G", "B"] {
        data.extend_from_slice(img.channel(c, path)?);
    }
    RgbImage::new(img.width, img.height, data).with_context(|| format!("{}: channels R G B", path.display()))
}

// ---------------------------------------------------------------------------------------
// Measurements

/// One measured point of a method on one (scene, size).
#[derive(Clone, Debug)]
struct Point {
    scene: String,
    size: (u32, u32),
    method: &'static str,
    spp: u32,
    rmse: f64,
    warm: f64,
    cold: Option<f64>,
    render: f64,
    map: f64,
    denoise: f64,
}

const DASR: &str = "dasr adaptive";
const UNI_DASR: &str = "uniform + dasr denoiser";
const UNI_OIDN: &str = "uniform + OIDN";

struct Reference {
    image: RgbImage,
    error: f64,
    spp: u32,
}

fn scene_key(arg: &str) -> String {
    let mut h = crc32fast::Hasher::new();
    h.update(arg.as_bytes());
    if let Ok(bytes) = std::fs::read(arg) {
        h.update(&bytes);
    }
    format!("{:08x}", h.finalize())
}

fn label_of(arg: &str) -> String {
    arg.strip_prefix("showcase:").map(str::to_string).unwrap_or_else(|| {
        Path::new(arg).file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_else(|| arg.to_string())
    })
}

/// Two independent references (seeds 1001 and 1002), cached as EXR; their mean and its
/// own error (rMSE between the two / 4).
fn reference(
    prepared: &PreparedScene,
    settings: &RenderSettings,
    arg: &str,
    spp: u32,
    dir: &Path,
) -> anyhow::Result<Reference> {
    let (w, h) = (settings.width, settings.height);
    let mut halves = Vec::new();
    for seed in [1001u64, 1002] {
        let path = dir.join(format!(
            "{}-{w}x{h}-d{}-{spp}spp-seed{seed}-{}.exr",
            label_of(arg),
            settings.max_depth,
            scene_key(arg)
        ));
        if !path.is_file() {
            let t = Instant::now();
            let b = Renderer::new(prepared, settings.clone().seed(seed)).render_uniform(spp)?;
            let img = RgbImage::from_pixels(w, h, &b.mean_color())?;
            std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
            write_exr_channels(&path, w, h, img.exr_channels())?;
            println!("  reference {} ({spp} spp) in {:.1}s", path.display(), t.elapsed().as_secs_f64());
        }
        halves.push(rgb_of_exr(&path)?);
    }
    let error = rmse(&halves[0], &halves[1])? / 4.0;
    let data = halves[0].data.iter().zip(&halves[1].data).map(|(a, b)| 0.5 * (a + b)).collect();
    Ok(Reference { image: RgbImage::new(w, h, data)?, error, spp })
}

fn load_avg() -> String {
    std::fs::read_to_string("/proc/loadavg")
        .unwrap_or_default()
        .split_whitespace()
        .take(3)
        .collect::<Vec<_>>()
        .join(" ")
}

fn load1() -> f64 {
    std::fs::read_to_string("/proc/loadavg")
        .ok()
        .and_then(|s| s.split_whitespace().next().and_then(|v| v.parse().ok()))
        .unwrap_or(f64::NAN)
}

fn cpu_model() -> String {
    std::fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("model name"))
                .map(|l| l.split(':').nth(1).unwrap_or("").trim().to_string())
        })
        .unwrap_or_else(|| "unknown CPU".into())
}

/// Wall time of one fresh process; its stderr in the error if it fails.
fn timed_process(cmd: &mut Command) -> anyhow::Result<f64> {
    let t = Instant::now();
    let out = cmd.output().with_context(|| format!("running {cmd:?}"))?;
    let secs = t.elapsed().as_secs_f64();
    if !out.status.success() {
        bail!("{cmd:?} failed ({}):\n{}", out.status, String::from_utf8_lossy(&out.stderr));
    }
    Ok(secs)
}

struct Ctx<'a> {
    args: &'a EqualTimeArgs,
    budgets: Vec<u32>,
    repeats: u32,
    weights: PathBuf,
    /// The `inference.json` overrides, passed on to the cold processes.
    inference_args: Vec<String>,
    models: Models,
    oidn: Option<OidnWorker>,
    xtask: PathBuf,
    work: PathBuf,
    out: PathBuf,
    load_max: f64,
}

fn oidn_inputs(b: &RenderBuffers) -> [Vec<f32>; 3] {
    [interleaved(&b.mean_color()), interleaved(&b.mean_albedo()), interleaved(&b.mean_normal())]
}

/// Measures one (scene, size): every method warm, then cold.
fn measure(
    ctx: &mut Ctx,
    arg: &str,
    (w, h): (u32, u32),
    ref_spp: u32,
    warm_up: bool,
) -> anyhow::Result<(Vec<Point>, Reference)> {
    let named = scene_arg::load(arg)?;
    let label = label_of(arg);
    let prepared = PreparedScene::new(&named.scene).with_context(|| format!("preparing '{arg}'"))?;
    let settings = RenderSettings::new(w, h).max_depth(named.defaults.max_depth).seed(ctx.args.seed);
    let reference = reference(&prepared, &settings, arg, ref_spp, &ctx.refs_dir())?;
    let renderer = Renderer::new(&prepared, settings.clone());
    let m = (w * h) as usize;
    let repeats = ctx.repeats.max(1);
    let mut points = Vec::new();
    let mk = |method, spp, rmse, warm, render, map, denoise| Point {
        scene: label.clone(),
        size: (w, h),
        method,
        spp,
        rmse,
        warm,
        cold: None,
        render,
        map,
        denoise,
    };

    // dasr adaptive, warm (a warm-up render per size, untimed)
    if warm_up {
        AdaptiveRenderer::new(&ctx.models).budget(Budget::total(ctx.budgets[0])?).render(&renderer)?;
    }
    for &b in &ctx.budgets {
        let ar = AdaptiveRenderer::new(&ctx.models).budget(Budget::total(b)?);
        let mut runs = Vec::new();
        for _ in 0..repeats {
            runs.push(ar.render(&renderer)?);
        }
        let e = rmse(&runs[0].denoised, &reference.image)?;
        let t = |f: fn(&dasr::PhaseTimes) -> f64| median(runs.iter().map(|r| f(&r.times)).collect());
        let p = mk(
            DASR,
            b,
            e,
            t(|t| t.total()),
            t(|t| t.render_initial + t.render_adaptive),
            t(|t| t.map),
            t(|t| t.denoise),
        );
        println!(
            "  {label} {w}x{h} dasr {b:3} spp: rMSE {:.3}e-3 in {:.3}s (render {:.3}, map {:.3}, denoise {:.3})",
            e * 1e3,
            p.warm,
            p.render,
            p.map,
            p.denoise
        );
        points.push(p);
    }
    let dasr_max = points.iter().map(|p| p.warm).fold(0.0, f64::max);
    let cold_dir = ctx.work.join(format!("{label}-{w}x{h}"));
    let mut dasr_cold_max = 0.0f64;
    if !ctx.args.no_cold {
        std::fs::create_dir_all(&cold_dir).with_context(|| format!("creating {}", cold_dir.display()))?;
        for p in points.iter_mut().filter(|p| p.method == DASR) {
            let out = cold_dir.join(format!("dasr-{}.exr", p.spp));
            let mut ts = Vec::new();
            for _ in 0..ctx.args.cold_repeats.max(1) {
                let mut c = ctx.cli(arg, (w, h), p.spp, &out);
                c.arg("--adaptive").arg("--weights").arg(&ctx.weights).args(&ctx.inference_args);
                ts.push(timed_process(&mut c)?);
            }
            let e = rmse(&rgb_of_exr(&out)?, &reference.image)?;
            if (e - p.rmse).abs() > 1e-3 * p.rmse.max(1e-12) {
                bail!(
                    "{}: the CLI's image scores {e:.4e}, the library's {:.4e} with the same seed: they should be one image",
                    out.display(),
                    p.rmse
                );
            }
            p.cold = Some(median(ts));
            dasr_cold_max = dasr_cold_max.max(median(ts_of(p.cold)));
            println!("  {label} {w}x{h} dasr {:3} spp cold: {:.3}s", p.spp, p.cold.unwrap_or(f64::NAN));
        }
    }

    // uniform levels: renders continued level by level (the k-th sample of a pixel is the
    // same either way), the render time of a level the sum of its parts
    let mut warm_levels: Vec<(u32, f64)> = Vec::new(); // (spp, uniform + OIDN seconds)
    let mut cold_levels: Vec<(u32, f64)> = Vec::new();
    let mut spp = 1u32;
    let mut buffers = RenderBuffers::new(w, h);
    let mut render_times = vec![0.0f64; repeats as usize];
    let mut extra: Vec<RenderBuffers> = (1..repeats).map(|_| RenderBuffers::new(w, h)).collect();
    let mut oidn_warm_up = warm_up;
    let mut den_warm_up = warm_up;
    let cold_oidn = !ctx.args.no_cold && ctx.oidn.is_some();
    loop {
        let have = buffers.spp[0];
        let add = vec![spp - have; m];
        let t = Instant::now();
        renderer.render_more(&mut buffers, &add)?;
        render_times[0] += t.elapsed().as_secs_f64();
        for (i, b) in extra.iter_mut().enumerate() {
            let t = Instant::now();
            renderer.render_more(b, &add)?;
            render_times[i + 1] += t.elapsed().as_secs_f64();
        }
        let render = median(render_times.clone());
        let input = dasr::network_input(&buffers, "uniform render")?;
        let emission = dasr::emission_planes(&buffers);
        if den_warm_up {
            ctx.models.denoise_as(Method::Uniform, &input, &buffers.spp, Some(&emission))?;
            den_warm_up = false;
        }
        let mut den = Vec::new();
        let mut image = None;
        for _ in 0..repeats {
            let t = Instant::now();
            image = Some(ctx.models.denoise_as(Method::Uniform, &input, &buffers.spp, Some(&emission))?);
            den.push(t.elapsed().as_secs_f64());
        }
        let den = median(den);
        let e = rmse(image.as_ref().context("no denoised image")?, &reference.image)?;
        points.push(mk(UNI_DASR, spp, e, render + den, render, 0.0, den));
        let mut line = format!(
            "  {label} {w}x{h} uniform {spp:3} spp: render {render:.3}s; dasr denoiser rMSE {:.3}e-3 in {:.3}s",
            e * 1e3,
            render + den
        );
        let mut total = render + den;
        if let Some(oidn) = ctx.oidn.as_mut() {
            let [c, a, n] = oidn_inputs(&buffers);
            let ans = oidn.denoise(w, h, [&c, &a, &n], u32::from(oidn_warm_up), repeats)?;
            oidn_warm_up = false;
            let e = rmse(&planar_from_interleaved(w, h, &ans.image)?, &reference.image)?;
            let mut p = mk(UNI_OIDN, spp, e, render + ans.median, render, 0.0, ans.median);
            line.push_str(&format!("; OIDN rMSE {:.3}e-3 in {:.3}s", e * 1e3, render + ans.median));
            total = render + ans.median;
            if cold_oidn {
                let noisy = cold_dir.join(format!("uniform-{spp}.exr"));
                let den = cold_dir.join(format!("uniform-{spp}.oidn.exr"));
                let mut ts = Vec::new();
                for _ in 0..ctx.args.cold_repeats.max(1) {
                    let r = timed_process(&mut ctx.cli(arg, (w, h), spp, &noisy))?;
                    let d = timed_process(
                        Command::new(&ctx.args.python).arg(worker_script()).arg("denoise").arg(&noisy).arg(&den),
                    )?;
                    ts.push(r + d);
                }
                let ec = rmse(&rgb_of_exr(&den)?, &reference.image)?;
                let secs = median(ts);
                line.push_str(&format!("; cold {secs:.3}s (rMSE {:.3}e-3)", ec * 1e3));
                p.cold = Some(secs);
                cold_levels.push((spp, secs));
                let _ = (std::fs::remove_file(&noisy), std::fs::remove_file(&den));
            }
            points.push(p);
        }
        println!("{line}");
        warm_levels.push((spp, total));
        ctx.load_max = ctx.load_max.max(load1());
        let warm_next = next_level(&warm_levels, dasr_max, ctx.args.max_spp);
        let cold_next = if cold_oidn { next_level(&cold_levels, dasr_cold_max, ctx.args.max_spp) } else { None };
        match warm_next.or(cold_next) {
            Some(n) => spp = n,
            None => break,
        }
    }
    if !ctx.args.no_cold {
        let _ = std::fs::remove_dir_all(&cold_dir);
    }
    Ok((points, reference))
}

fn ts_of(v: Option<f64>) -> Vec<f64> {
    v.into_iter().collect()
}

impl Ctx<'_> {
    fn refs_dir(&self) -> PathBuf {
        self.out.join("equal-time-references")
    }

    /// `xtask render SCENE` at this size, spp and seed, writing `out`: one fresh process.
    fn cli(&self, arg: &str, (w, h): (u32, u32), spp: u32, out: &Path) -> Command {
        let mut c = Command::new(&self.xtask);
        c.args(["render", arg, "--width", &w.to_string(), "--height", &h.to_string(), "--spp", &spp.to_string()])
            .args(["--seed", &self.args.seed.to_string(), "--out"])
            .arg(out);
        c
    }
}

// ---------------------------------------------------------------------------------------
// The run and its report

/// One dasr budget's cell and its verdicts.
struct Cell {
    scene: String,
    size: (u32, u32),
    budget: u32,
    rmse: f64,
    warm: f64,
    cold: Option<f64>,
    oidn_warm: Option<f64>,
    warm_verdict: Verdict,
    oidn_cold: Option<f64>,
    cold_verdict: Option<Verdict>,
}

fn cells(points: &[Point], have_oidn: bool) -> Vec<Cell> {
    let mut out = Vec::new();
    for d in points.iter().filter(|p| p.method == DASR) {
        let same = |p: &&Point| p.method == UNI_OIDN && p.scene == d.scene && p.size == d.size;
        let warm_curve: Vec<(f64, f64)> = points.iter().filter(same).map(|p| (p.warm, p.rmse)).collect();
        let cold_curve: Vec<(f64, f64)> = points.iter().filter(same).filter_map(|p| Some((p.cold?, p.rmse))).collect();
        let (oidn_warm, warm_verdict) = if have_oidn {
            verdict(&warm_curve, d.warm, d.rmse)
        } else {
            (None, Verdict::Unresolved("OIDN not installed"))
        };
        let (oidn_cold, cold_verdict) = match d.cold {
            Some(t) if !cold_curve.is_empty() => {
                let (o, v) = verdict(&cold_curve, t, d.rmse);
                (o, Some(v))
            }
            _ => (None, None),
        };
        out.push(Cell {
            scene: d.scene.clone(),
            size: d.size,
            budget: d.spp,
            rmse: d.rmse,
            warm: d.warm,
            cold: d.cold,
            oidn_warm,
            warm_verdict,
            oidn_cold,
            cold_verdict,
        });
    }
    out
}

/// Wins over cells, as "w / n (p %)".
fn fraction<'a>(verdicts: impl Iterator<Item = &'a Verdict>) -> (usize, usize) {
    let v: Vec<&Verdict> = verdicts.collect();
    (v.iter().filter(|v| ***v == Verdict::Wins).count(), v.len())
}

fn fmt_fraction((w, n): (usize, usize)) -> String {
    if n == 0 {
        "–".into()
    } else {
        format!("{w} / {n} ({:.0} %)", 100.0 * w as f64 / n as f64)
    }
}

pub fn run(
    args: &EqualTimeArgs,
    budgets: &[u32],
    repeats: u32,
    weights: &Path,
    inference: &crate::inference_args::InferenceArgs,
    out: &Path,
) -> anyhow::Result<()> {
    let mut args = args.clone();
    let mut budgets = budgets.to_vec();
    let mut repeats = repeats;
    if args.quick {
        if args.sizes == EqualTimeArgs::default_sizes() {
            args.sizes = vec!["128x128".into()];
        }
        if args.scenes.is_empty() {
            args.scenes = vec!["showcase:cornell-box".into()];
        }
        budgets = vec![4, 8];
        repeats = 1;
        args.ref_spp = vec![64];
    }
    if budgets.iter().any(|&b| b < 2) {
        bail!("--budgets must be at least 2 spp (1 initial + additional)");
    }
    let sizes: Vec<(u32, u32)> = args.sizes.iter().map(|s| parse_size(s)).collect::<anyhow::Result<_>>()?;
    let ref_spp: Vec<u32> = match args.ref_spp.len() {
        1 => vec![args.ref_spp[0]; sizes.len()],
        n if n == sizes.len() => args.ref_spp.clone(),
        n if n > sizes.len() && args.sizes == EqualTimeArgs::default_sizes() => args.ref_spp[..sizes.len()].to_vec(),
        n => bail!("--ref-spp gives {n} values for {} sizes: give one per size or one for all", sizes.len()),
    };
    if ref_spp.iter().any(|&s| s < 2) {
        bail!("--ref-spp must be at least 2");
    }
    let scenes: Vec<String> = if args.scenes.is_empty() { default_scenes()? } else { args.scenes.clone() };
    for s in &scenes {
        scene_arg::load(s)?; // every scene resolves before anything is measured
    }
    let models = inference.load(weights)?;
    let oidn = match OidnWorker::start(&args.python, &worker_script())? {
        OidnStart::Ready(w) => Some(w),
        OidnStart::Missing(msg) => {
            eprintln!(
                "warning: OIDN is not available ({msg}).\n  Install it with `pip install pyoidn`; measuring dasr and uniform + dasr's denoiser without it."
            );
            None
        }
    };
    let oidn_version = oidn.as_ref().map(|o| o.version.clone());
    std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
    let xtask = std::env::current_exe().context("the path of this xtask binary")?;
    let load_start = load_avg();
    let start = Instant::now();
    let mut ctx = Ctx {
        args: &args,
        budgets: budgets.clone(),
        repeats,
        weights: weights.to_path_buf(),
        inference_args: inference.to_args(),
        models,
        oidn,
        xtask,
        work: out.join(format!("equal-time-work.{}", std::process::id())),
        out: out.to_path_buf(),
        load_max: load1(),
    };
    let mut points = Vec::new();
    let mut refs: Vec<(String, (u32, u32), f64, u32)> = Vec::new();
    for (&size, &rs) in sizes.iter().zip(&ref_spp) {
        for (i, scene) in scenes.iter().enumerate() {
            println!("{scene} at {}x{}", size.0, size.1);
            let (p, r) = measure(&mut ctx, scene, size, rs, i == 0)?;
            refs.push((label_of(scene), size, r.error, r.spp));
            points.extend(p);
        }
    }
    let _ = std::fs::remove_dir_all(&ctx.work);
    let have_oidn = ctx.oidn.is_some();
    drop(ctx.oidn.take());
    let load_end = load_avg();
    let cells = cells(&points, have_oidn);

    // CSV: every point
    let mut csv = String::from(
        "scene,width,height,method,spp,rmse,seconds_warm,seconds_cold,seconds_render,seconds_map,seconds_denoise,reference_error\n",
    );
    for p in &points {
        let re = refs.iter().find(|r| r.0 == p.scene && r.1 == p.size).map_or(f64::NAN, |r| r.2);
        csv.push_str(&format!(
            "{},{},{},{},{},{},{},{},{},{},{},{}\n",
            p.scene,
            p.size.0,
            p.size.1,
            p.method,
            p.spp,
            p.rmse,
            p.warm,
            p.cold.map_or(String::new(), |c| c.to_string()),
            p.render,
            p.map,
            p.denoise,
            re
        ));
    }
    write_text(&out.join("equal-time.csv"), &csv)?;

    // the plot: one panel per (scene, size), error against warm seconds
    let colour = |m: &str| match m {
        DASR => RGBColor(214, 39, 40),
        UNI_DASR => RGBColor(31, 119, 180),
        _ => RGBColor(44, 160, 44),
    };
    let mut panels = Vec::new();
    for &size in &sizes {
        for scene in scenes.iter().map(|s| label_of(s)) {
            let series = [DASR, UNI_DASR, UNI_OIDN]
                .iter()
                .map(|&m| Series {
                    label: m.to_string(),
                    colour: colour(m),
                    points: points
                        .iter()
                        .filter(|p| p.method == m && p.scene == scene && p.size == size)
                        .map(|p| (p.warm, p.rmse))
                        .collect(),
                })
                .filter(|s| !s.points.is_empty())
                .collect();
            panels.push(Panel { title: format!("{scene} {}x{}", size.0, size.1), series });
        }
    }
    line_plot_grid(
        &out.join("equal-time.png"),
        "rMSE against wall time, warm (dasr adaptive at each budget; uniform spp denoised)",
        "seconds",
        "rMSE",
        &panels,
        scenes.len().min(4),
    )?;

    let md = report(&ReportInput {
        args: &args,
        inference_args: &inference.to_args(),
        budgets: &budgets,
        repeats,
        weights,
        sizes: &sizes,
        scenes: &scenes,
        points: &points,
        cells: &cells,
        refs: &refs,
        oidn_version: oidn_version.as_deref(),
        load_start: &load_start,
        load_end: &load_end,
        load_max: ctx.load_max,
        seconds: start.elapsed().as_secs_f64(),
    });
    write_text(&out.join("equal-time.md"), &md)?;
    println!("\n{md}");
    Ok(())
}

impl EqualTimeArgs {
    fn default_sizes() -> Vec<String> {
        ["128x128", "256x256", "512x512", "1920x1080"].iter().map(|s| s.to_string()).collect()
    }
}

/// Every showcase scene, then `scenes/outside/*.toml` (sorted) and `scenes/textured_room.toml`.
fn default_scenes() -> anyhow::Result<Vec<String>> {
    let mut v: Vec<String> = dasr_render::showcase::showcase_names().iter().map(|n| format!("showcase:{n}")).collect();
    let dir = Path::new("scenes/outside");
    let mut files: Vec<String> = std::fs::read_dir(dir)
        .with_context(|| format!("{}: listing the outside scenes (run from the repository root)", dir.display()))?
        .flatten()
        .map(|e| e.path())
        .filter(|p| p.extension().is_some_and(|e| e == "toml"))
        .map(|p| p.to_string_lossy().into_owned())
        .collect();
    files.sort();
    v.extend(files);
    v.push("scenes/textured_room.toml".into());
    Ok(v)
}

struct ReportInput<'a> {
    args: &'a EqualTimeArgs,
    /// The `inference.json` overrides, as arguments.
    inference_args: &'a [String],
    budgets: &'a [u32],
    repeats: u32,
    weights: &'a Path,
    sizes: &'a [(u32, u32)],
    scenes: &'a [String],
    points: &'a [Point],
    cells: &'a [Cell],
    refs: &'a [(String, (u32, u32), f64, u32)],
    oidn_version: Option<&'a str>,
    load_start: &'a str,
    load_end: &'a str,
    load_max: f64,
    seconds: f64,
}

fn report(r: &ReportInput) -> String {
    let a = r.args;
    let sizes_arg: Vec<String> = r.sizes.iter().map(|s| format!("{}x{}", s.0, s.1)).collect();
    let mut md = String::from("# Equal wall time: dasr against uniform + OIDN\n\n");
    md.push_str(&format!(
        "`cargo xtask bench --equal-time --weights {}{} --sizes {} --budgets {}{}{}`: {} scenes at {}; \
         {} threads ({}), load average {} at the start and {} at the end (1-minute peak {:.2}). \
         OIDN {} (`pyoidn.denoise`, colour + albedo + normal, hdr, quality high) in `tools/oidn_worker.py`. \
         **All ratios are measured in one run, on this machine.**\n\n",
        r.weights.display(),
        r.inference_args.iter().map(|a| format!(" {a}")).collect::<String>(),
        sizes_arg.join(","),
        r.budgets.iter().map(|b| b.to_string()).collect::<Vec<_>>().join(","),
        if a.scenes.is_empty() { String::new() } else { format!(" --scenes {}", a.scenes.join(",")) },
        if a.no_cold { " --no-cold" } else { "" },
        r.scenes.len(),
        sizes_arg.join(", "),
        std::thread::available_parallelism().map_or(0, |n| n.get()),
        cpu_model(),
        r.load_start,
        r.load_end,
        r.load_max,
        r.oidn_version.map_or("(not installed: `pip install pyoidn`)".to_string(), |v| v.to_string()),
    ));
    md.push_str(&format!(
        "- **warm** (the main result): the networks loaded once (`dasr::Models`), OIDN's device and filter \
         kept in one process; one untimed warm-up call per size; median of {} runs. dasr adaptive is \
         `AdaptiveRenderer` (1 spp, the map, B − 1 adaptive spp, Ours' denoiser); a uniform level's render \
         time is the median time of rendering its spp.\n\
         - **cold**: `xtask render SCENE --adaptive` and `xtask render SCENE` + `python3 tools/oidn_worker.py \
         denoise` as fresh processes (wall time, loading and file writes included), median of {}.\n\
         - **verdict**: OIDN's rMSE at dasr's seconds, interpolated log-log on its rMSE-against-seconds \
         curve (uniform 1, 2, 4, … spp until it passes dasr's time); dasr faster than OIDN's fastest point \
         wins if it is also as accurate; a point of OIDN at less time and lower error beats a dasr cell past \
         the curve's end.\n\
         - rMSE against the mean of two independent references (seeds 1001 and 1002); a reference's own \
         error is rMSE(a, b) / 4 and is in every score below.\n\n",
        r.repeats,
        a.cold_repeats.max(1)
    ));

    // per size: the verdict fractions and the network cost against OIDN's
    md.push_str(
        "## Verdict per size\n\n| size | cells | dasr wins, warm | dasr wins, cold | dasr map + denoise (s) | \
         OIDN (s) | dasr nets / OIDN | reference spp | reference error (max) |\n\
         |---|---:|---:|---:|---:|---:|---:|---:|---:|\n",
    );
    for &size in r.sizes {
        let cs: Vec<&Cell> = r.cells.iter().filter(|c| c.size == size).collect();
        let warm = fraction(cs.iter().map(|c| &c.warm_verdict));
        let cold_v: Vec<&Verdict> = cs.iter().filter_map(|c| c.cold_verdict.as_ref()).collect();
        let cold = fraction(cold_v.into_iter());
        let nets =
            median(r.points.iter().filter(|p| p.method == DASR && p.size == size).map(|p| p.map + p.denoise).collect());
        let oidn =
            median(r.points.iter().filter(|p| p.method == UNI_OIDN && p.size == size).map(|p| p.denoise).collect());
        let rs: Vec<&(String, (u32, u32), f64, u32)> = r.refs.iter().filter(|x| x.1 == size).collect();
        let ref_err = rs.iter().map(|x| x.2).fold(0.0, f64::max);
        md.push_str(&format!(
            "| {}x{} | {} | {} | {} | {nets:.3} | {} | {} | {} | {:.2e} |\n",
            size.0,
            size.1,
            cs.len(),
            fmt_fraction(warm),
            fmt_fraction(cold),
            if oidn.is_finite() { format!("{oidn:.3}") } else { "–".into() },
            if oidn.is_finite() { format!("{:.1}×", nets / oidn) } else { "–".into() },
            rs.first().map_or(0, |x| x.3),
            ref_err
        ));
    }
    let all_warm = fraction(r.cells.iter().map(|c| &c.warm_verdict));
    let all_cold = fraction(r.cells.iter().filter_map(|c| c.cold_verdict.as_ref()));
    md.push_str(&format!(
        "| **all** | {} | **{}** | {} | | | | | |\n\n\
         dasr's network time is the median over scenes and budgets of map + denoise (warm); OIDN's the median \
         of its denoise calls at that size. An unresolved cell counts as not won.\n\n",
        r.cells.len(),
        fmt_fraction(all_warm),
        fmt_fraction(all_cold)
    ));
    for b in r.budgets {
        let w = fraction(r.cells.iter().filter(|c| c.budget == *b).map(|c| &c.warm_verdict));
        md.push_str(&format!("- budget {b} spp: dasr wins {} of the cells, warm\n", fmt_fraction(w)));
    }

    md.push_str(
        "\n## Every cell\n\n| scene | size | B | dasr rMSE ×1e-3 | dasr s (warm) | OIDN rMSE at that time ×1e-3 | \
         warm verdict | dasr s (cold) | OIDN rMSE at that time ×1e-3 | cold verdict | reference error ×1e-3 |\n\
         |---|---|---:|---:|---:|---:|---|---:|---:|---|---:|\n",
    );
    let opt = |v: Option<f64>, scale: f64, digits: usize| {
        v.map_or("–".to_string(), |x| format!("{:.*}", digits, x * scale))
    };
    for c in r.cells {
        let re = r.refs.iter().find(|x| x.0 == c.scene && x.1 == c.size).map_or(f64::NAN, |x| x.2);
        md.push_str(&format!(
            "| {} | {}x{} | {} | {:.3} | {:.3} | {} | {} | {} | {} | {} | {:.3} |\n",
            c.scene,
            c.size.0,
            c.size.1,
            c.budget,
            c.rmse * 1e3,
            c.warm,
            opt(c.oidn_warm, 1e3, 3),
            c.warm_verdict.label(),
            opt(c.cold, 1.0, 3),
            opt(c.oidn_cold, 1e3, 3),
            c.cold_verdict.map_or("–".to_string(), |v| v.label()),
            re * 1e3
        ));
    }

    md.push_str(
        "\n## The curves\n\n| scene | size | method | spp | rMSE ×1e-3 | s warm | s cold | s render | s map | s denoise |\n\
         |---|---|---|---:|---:|---:|---:|---:|---:|---:|\n",
    );
    for p in r.points {
        md.push_str(&format!(
            "| {} | {}x{} | {} | {} | {:.3} | {:.3} | {} | {:.3} | {:.3} | {:.3} |\n",
            p.scene,
            p.size.0,
            p.size.1,
            p.method,
            p.spp,
            p.rmse * 1e3,
            p.warm,
            opt(p.cold, 1.0, 3),
            p.render,
            p.map,
            p.denoise
        ));
    }
    md.push_str(&format!("\nMeasured in {:.0} s. Plot: `equal-time.png`; every point: `equal-time.csv`.\n", r.seconds));
    md
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn error_at_time_interpolates_log_log_between_the_bracketing_points() {
        // rMSE ∝ 1/seconds: 1 s -> 0.04, 2 s -> 0.02, 4 s -> 0.01 (given out of order)
        let curve = [(2.0, 0.02), (1.0, 0.04), (4.0, 0.01)];
        assert!((error_at_time(&curve, 2.0).unwrap() - 0.02).abs() < 1e-12);
        // log-log: at sqrt(2) s, 0.04 / sqrt(2) (a linear interpolation would give 0.0317)
        let e = error_at_time(&curve, 2f64.sqrt()).unwrap();
        assert!((e - 0.04 / 2f64.sqrt()).abs() < 1e-9, "{e}");
        assert!((error_at_time(&curve, 3.0).unwrap() - 0.02 / 1.5).abs() < 1e-9);
        assert_eq!(error_at_time(&curve, 0.5), None);
        assert_eq!(error_at_time(&curve, 4.5), None);
        assert_eq!(error_at_time(&[], 1.0), None);
    }

    #[test]
    fn verdict_compares_at_equal_time_and_settles_the_ends_only_by_dominance() {
        let curve = [(1.0, 0.04), (2.0, 0.02), (4.0, 0.01)];
        // at 2 s OIDN has 0.02: below wins, above loses, a tie is not a win
        assert_eq!(verdict(&curve, 2.0, 0.019), (Some(0.02), Verdict::Wins));
        assert_eq!(verdict(&curve, 2.0, 0.021).1, Verdict::Loses);
        assert_eq!(verdict(&curve, 2.0, 0.02).1, Verdict::Loses);
        // 0.015 at 3 s: OIDN's 0.0133 there wins, though 0.015 beats OIDN at 2 s
        assert_eq!(verdict(&curve, 3.0, 0.015).1, Verdict::Loses);
        // faster than OIDN's fastest point: a win only if also as accurate as it
        assert_eq!(verdict(&curve, 0.5, 0.03), (None, Verdict::Wins));
        assert!(matches!(verdict(&curve, 0.5, 0.05).1, Verdict::Unresolved(_)));
        // slower than OIDN's slowest: a loss if OIDN got lower sooner, else unresolved
        assert_eq!(verdict(&curve, 8.0, 0.012).1, Verdict::Loses);
        assert!(matches!(verdict(&curve, 8.0, 0.005).1, Verdict::Unresolved(_)));
        assert!(matches!(verdict(&[], 1.0, 0.01).1, Verdict::Unresolved(_)));
    }

    #[test]
    fn win_fractions_count_unresolved_cells_as_not_won() {
        let v = [Verdict::Wins, Verdict::Loses, Verdict::Unresolved("x"), Verdict::Wins];
        assert_eq!(fraction(v.iter()), (2, 4));
        assert_eq!(fmt_fraction((2, 4)), "2 / 4 (50 %)");
        assert_eq!(fmt_fraction((0, 0)), "–");
    }

    #[test]
    fn levels_double_until_they_pass_the_target_time() {
        assert_eq!(next_level(&[(1, 0.1)], 1.0, 256), Some(2));
        // below 4 spp the curve goes on even past the target (at least 3 points)
        assert_eq!(next_level(&[(1, 0.1), (2, 2.0)], 1.0, 256), Some(4));
        assert_eq!(next_level(&[(4, 0.5)], 1.0, 256), Some(8));
        assert_eq!(next_level(&[(4, 0.5), (8, 1.5)], 1.0, 256), None);
        assert_eq!(next_level(&[(128, 0.5), (256, 0.9)], 1.0, 256), None);
    }

    #[test]
    fn sizes_parse_and_bad_ones_are_named() {
        assert_eq!(parse_size("1920x1080").unwrap(), (1920, 1080));
        assert!(parse_size("256").unwrap_err().to_string().contains("'256' is not WxH"));
        assert!(parse_size("4x4").unwrap_err().to_string().contains("below 8x8"));
        assert!(parse_size("ax8").unwrap_err().to_string().contains("width 'a'"));
    }

    #[test]
    fn the_median_of_an_even_count_is_the_mean_of_the_middle_two() {
        assert_eq!(median(vec![3.0, 1.0, 2.0]), 2.0);
        assert_eq!(median(vec![4.0, 1.0, 2.0, 3.0]), 2.5);
    }

    /// The sidecar's protocol end to end: greeting, a denoise with its timings and image, a
    /// refused request that leaves the stream in step, a bad input named.
    #[test]
    fn the_oidn_sidecar_answers_requests_in_step() {
        let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
        let script = root.join("tools/oidn_worker.py");
        let mut worker = match OidnWorker::start("python3", &script).unwrap() {
            OidnStart::Ready(w) => w,
            OidnStart::Missing(msg) => {
                eprintln!("skipping: OIDN is not available ({msg})");
                return;
            }
        };
        assert!(worker.version.starts_with('2'), "{}", worker.version);
        let (w, h) = (24u32, 16u32);
        let n = (3 * w * h) as usize;
        // a flat grey image: OIDN returns (about) the same grey
        let colour = vec![0.5f32; n];
        let albedo = vec![0.8f32; n];
        let normal: Vec<f32> = (0..n).map(|i| if i % 3 == 2 { 1.0 } else { 0.0 }).collect();
        let a = worker.denoise(w, h, [&colour, &albedo, &normal], 1, 2).unwrap();
        assert_eq!(a.image.len(), n);
        assert!(a.median > 0.0 && a.median < 10.0);
        let grey = |img: &[f32]| {
            let mean = img.iter().sum::<f32>() / img.len() as f32;
            (mean - 0.5).abs() < 0.02 && img.iter().all(|v| (v - 0.5).abs() < 0.25)
        };
        assert!(grey(&a.image), "{:?}", &a.image[..6]);
        // a wrong-sized buffer is refused before anything is sent
        let e = worker.denoise(w, h, [&colour[1..], &albedo, &normal], 0, 1).err().unwrap();
        assert!(e.to_string().contains("'colour'"), "{e}");
        // a NaN is refused by the sidecar, naming the buffer, and the next request still works
        let mut bad = albedo.clone();
        bad[5] = f32::NAN;
        let e = worker.denoise(w, h, [&colour, &bad, &normal], 0, 1).err().unwrap();
        assert!(e.to_string().contains("albedo"), "{e}");
        let b = worker.denoise(w, h, [&colour, &albedo, &normal], 0, 1).unwrap();
        assert_eq!(b.image.len(), n);
        assert!(grey(&b.image), "the answer after a refusal: {:?}", &b.image[..6]);
    }
}
