//! Argument checks every command runs before it does any work: image sizes of at least one
//! pixel and within a memory budget (refused with the estimate), sample counts of at least
//! one and within a stated cap (refused with a time estimate), path depths of at least one
//! bounce, output paths whose extension matches what is written, and numeric options that
//! are finite and in range. Each command's arguments have a `validate` here, called at the
//! top of its `run`; every error names the option, the value and what was expected.

use std::path::Path;

use anyhow::{bail, ensure, Result};
use dasr_render::scene_file::RenderDefaults;

use crate::bench_cmd::BenchArgs;
use crate::dataset_cmd::DatasetArgs;
use crate::ground_truth_cmd::GroundTruthArgs;
use crate::headroom_cmd::HeadroomArgs;
use crate::oracle_cmd::OracleArgs;
use crate::render_cmd::RenderArgs;
use crate::reproduce_cmd::{ConvergenceArgs, EvalArgs, Table1Args};
use crate::train_cmd::TrainArgs;

/// Largest samples per pixel a command accepts.
pub const MAX_SPP: u32 = 1 << 16;

/// Largest number of samples (pixels x spp) one render accepts: about four hours at the
/// [`SAMPLES_PER_SECOND`] a 2-core machine reaches on the showcase scenes.
pub const MAX_SAMPLES: u64 = 1 << 36;

/// The rendering rate the time estimates assume (samples per second).
pub const SAMPLES_PER_SECOND: f64 = 5.0e6;

/// Largest path depth (bounces) accepted.
pub const MAX_DEPTH: u32 = 1024;

/// Memory per pixel of a uniform render (every auxiliary buffer, the EXR and PNG copies),
/// measured at 170 bytes and rounded up.
pub const UNIFORM_BYTES_PER_PIXEL: u64 = 256;

/// Memory per pixel with the networks (the sampling map's and denoiser's activations),
/// measured at about 900 bytes and rounded up.
pub const NETWORK_BYTES_PER_PIXEL: u64 = 1024;

/// Environment variable overriding the memory budget, in MiB.
pub const MEMORY_BUDGET_VAR: &str = "DASR_MEMORY_BUDGET_MIB";

/// The memory a command may plan to use: [`MEMORY_BUDGET_VAR`] if set, else three quarters
/// of the memory the system reports available, else 8 GiB.
pub fn memory_budget() -> u64 {
    if let Some(mib) = std::env::var(MEMORY_BUDGET_VAR).ok().and_then(|v| v.trim().parse::<u64>().ok()) {
        return mib.saturating_mul(1 << 20);
    }
    let available = std::fs::read_to_string("/proc/meminfo").ok().and_then(|t| {
        t.lines()
            .find(|l| l.starts_with("MemAvailable:"))
            .and_then(|l| l.split_whitespace().nth(1))
            .and_then(|kb| kb.parse::<u64>().ok())
    });
    match available {
        Some(kb) => kb.saturating_mul(1024) / 4 * 3,
        None => 8 << 30,
    }
}

fn gib(bytes: u64) -> f64 {
    bytes as f64 / (1u64 << 30) as f64
}

/// A `width` x `height` image of at least one pixel whose estimated memory
/// (`bytes_per_pixel` each) fits [`memory_budget`].
pub fn image_size(width: u32, height: u32, bytes_per_pixel: u64) -> Result<()> {
    ensure!(width >= 1 && height >= 1, "--width and --height must be at least 1 (got {width}x{height})");
    let estimate = (width as u64 * height as u64).saturating_mul(bytes_per_pixel);
    let budget = memory_budget();
    ensure!(
        estimate <= budget,
        "{width}x{height} would need about {:.1} GiB ({bytes_per_pixel} bytes per pixel), over the budget of {:.1} GiB \
         (three quarters of the available memory; set {MEMORY_BUDGET_VAR} to change it)",
        gib(estimate),
        gib(budget)
    );
    Ok(())
}

/// Samples per pixel between `min` and [`MAX_SPP`], and a total within [`MAX_SAMPLES`].
pub fn spp(option: &str, spp: u32, min: u32, pixels: u64) -> Result<()> {
    ensure!(spp >= min, "{option} must be at least {min} (got {spp})");
    ensure!(spp <= MAX_SPP, "{option} is {spp}, over the cap of {MAX_SPP} samples per pixel");
    let samples = pixels.saturating_mul(spp as u64);
    let hours = samples as f64 / SAMPLES_PER_SECOND / 3600.0;
    ensure!(
        samples <= MAX_SAMPLES,
        "{option} {spp} on {pixels} pixels is {samples} samples, about {hours:.1} hours at {:.0} M samples/s; \
         the cap is {MAX_SAMPLES} samples per render",
        SAMPLES_PER_SECOND / 1e6
    );
    if hours > 0.25 {
        tracing::warn!("{samples} samples: about {hours:.1} hours at {:.0} M samples/s", SAMPLES_PER_SECOND / 1e6);
    }
    Ok(())
}

/// A path depth of at least one bounce (depth 0 would be black but for the emitters seen
/// directly) and at most [`MAX_DEPTH`].
pub fn max_depth(depth: u32) -> Result<()> {
    ensure!(
        (1..=MAX_DEPTH).contains(&depth),
        "--max-depth must be between 1 and {MAX_DEPTH} bounces (got {depth}; 0 would render only directly seen emitters)"
    );
    Ok(())
}

/// An output path the command writes an EXR to, with `.png` previews beside it: it must end
/// in `.exr` (so no preview can overwrite it), have a file name and not be a directory.
pub fn exr_out(out: &Path) -> Result<()> {
    let ext = out.extension().map(|e| e.to_string_lossy().to_ascii_lowercase());
    if ext.as_deref() != Some("exr") {
        bail!(
            "--out {}: the image is written as OpenEXR and its PNG preview beside it with the extension .png; \
             give a path ending in .exr",
            out.display()
        );
    }
    ensure!(out.file_stem().is_some_and(|s| !s.is_empty()), "--out {}: no file name", out.display());
    ensure!(!out.is_dir(), "--out {} is a directory; give a file path ending in .exr", out.display());
    if let Some(parent) = out.parent().filter(|p| !p.as_os_str().is_empty()) {
        ensure!(!parent.is_file(), "--out {}: {} is a file, not a directory", out.display(), parent.display());
    }
    Ok(())
}

/// A directory option: if it exists it must be a directory.
pub fn dir_option(option: &str, dir: &Path) -> Result<()> {
    ensure!(!dir.exists() || dir.is_dir(), "{option} {} exists and is not a directory", dir.display());
    ensure!(!dir.as_os_str().is_empty(), "{option} is empty");
    Ok(())
}

/// An existing directory option (what a command reads).
pub fn existing_dir(option: &str, dir: &Path) -> Result<()> {
    ensure!(dir.is_dir(), "{option} {}: no such directory", dir.display());
    Ok(())
}

/// An existing file option (what a command reads).
pub fn existing_file(option: &str, file: &Path) -> Result<()> {
    ensure!(file.is_file(), "{option} {}: no such file", file.display());
    Ok(())
}

/// A finite value within `lo..=hi`.
pub fn finite_in(option: &str, v: f64, lo: f64, hi: f64) -> Result<()> {
    ensure!(v.is_finite() && (lo..=hi).contains(&v), "{option} must be a finite number in [{lo}, {hi}] (got {v})");
    Ok(())
}

/// A count within `lo..=hi`.
pub fn count_in(option: &str, v: u64, lo: u64, hi: u64) -> Result<()> {
    ensure!((lo..=hi).contains(&v), "{option} must be between {lo} and {hi} (got {v})");
    Ok(())
}

/// Largest iteration count of a training phase accepted on the command line.
pub const MAX_ITERATIONS: u64 = 100_000_000;

impl RenderArgs {
    /// Checks the arguments, with the scene file's defaults `d` for what is not given.
    pub fn validate(&self, d: &RenderDefaults) -> Result<()> {
        let (w, h) = (self.width.unwrap_or(d.width), self.height.unwrap_or(d.height));
        let networks = self.adaptive || self.denoise;
        image_size(w, h, if networks { NETWORK_BYTES_PER_PIXEL } else { UNIFORM_BYTES_PER_PIXEL })?;
        let pixels = w as u64 * h as u64;
        if self.adaptive {
            spp("--spp (with --adaptive: 1 initial + adaptive samples on average)", self.spp.unwrap_or(4), 2, pixels)?;
        } else {
            spp("--spp", self.spp.unwrap_or(d.spp), 1, pixels)?;
        }
        max_depth(self.max_depth.unwrap_or(d.max_depth))?;
        finite_in("--exposure", self.exposure as f64, -64.0, 64.0)?;
        exr_out(&self.out)?;
        if networks {
            existing_dir("--weights", &self.weights)?;
        }
        Ok(())
    }
}

impl DatasetArgs {
    /// Checks the arguments.
    pub fn validate(&self) -> Result<()> {
        dasr_simulator::dataset::Shard::parse(&self.shard).ok_or_else(|| {
            anyhow::anyhow!("--shard '{}' is not i/n with n at least 1 and i less than n", self.shard)
        })?;
        dir_option("--root", &self.root)
    }
}

impl TrainArgs {
    /// Checks the arguments.
    pub fn validate(&self) -> Result<()> {
        dir_option("--data", &self.data)?;
        if let Some(d) = &self.run_dir {
            dir_option("--run-dir", d)?;
        }
        if let Some(d) = &self.models {
            dir_option("--models", d)?;
        }
        for (option, v) in [
            ("--stage2-iterations", self.stage2_iterations),
            ("--stage3-iterations", self.stage3_iterations),
            ("--baseline-iterations", self.baseline_iterations),
        ] {
            if let Some(v) = v {
                count_in(option, v, 0, MAX_ITERATIONS)?;
            }
        }
        Ok(())
    }
}

impl EvalArgs {
    /// Checks the arguments.
    pub fn validate(&self) -> Result<()> {
        // a missing --weights directory is the loader's to report: it says how to make one
        if let Some(w) = &self.weights {
            ensure!(!w.is_file(), "--weights {} is a file; give the networks' directory", w.display());
        }
        dir_option("--data", &self.data)?;
        dir_option("--out", &self.out)?;
        if let Some(l) = self.limit {
            count_in("--limit", l as u64, 1, u32::MAX as u64)?;
        }
        count_in("--eq-max-spp", self.eq_max_spp as u64, 1, MAX_SPP as u64)
    }
}

impl Table1Args {
    /// Checks the arguments.
    pub fn validate(&self) -> Result<()> {
        self.eval.validate()?;
        if let Some(d) = &self.export_inputs {
            dir_option("--export-inputs", d)?;
        }
        if let Some(f) = &self.outside {
            existing_file("--outside", f)?;
        }
        Ok(())
    }
}

impl ConvergenceArgs {
    /// Checks the arguments.
    pub fn validate(&self) -> Result<()> {
        self.eval.validate()?;
        count_in("--batches", self.batches as u64, 1, 4096)
    }
}

impl GroundTruthArgs {
    /// Checks the arguments.
    pub fn validate(&self) -> Result<()> {
        dir_option("--data", &self.data)?;
        count_in("--half-spp", self.half_spp as u64, 1, MAX_SPP as u64)?;
        count_in("--max-half-spp", self.max_half_spp as u64, self.half_spp as u64, MAX_SPP as u64 * 16)?;
        finite_in("--fraction", self.fraction, f64::MIN_POSITIVE, 1.0)?;
        existing_file("--denoiser", &self.denoiser)?;
        if let Some(l) = self.limit {
            count_in("--limit", l as u64, 1, u32::MAX as u64)?;
        }
        Ok(())
    }
}

impl HeadroomArgs {
    /// Checks the arguments.
    pub fn validate(&self) -> Result<()> {
        dir_option("--data", &self.data)?;
        dir_option("--out", &self.out)?;
        ensure!(!self.denoisers.is_empty(), "--denoiser: at least one is needed");
        if let Some(d) = &self.export {
            dir_option("--export", d)?;
        }
        if let Some(l) = self.limit {
            count_in("--limit", l as u64, 1, u32::MAX as u64)?;
        }
        Ok(())
    }
}

impl BenchArgs {
    /// Checks the arguments.
    pub fn validate(&self) -> Result<()> {
        self.eval.validate()?;
        ensure!(!self.budgets.is_empty(), "--budgets: at least one is needed");
        for &b in &self.budgets {
            count_in("--budgets (1 initial + additional spp on average)", b as u64, 2, MAX_SPP as u64)?;
        }
        count_in("--repeats", self.repeats as u64, 1, 1000)
    }
}

impl OracleArgs {
    /// Checks the arguments.
    pub fn validate(&self) -> Result<()> {
        self.eval.validate()?;
        ensure!(
            !self.powers.is_empty() && !self.uniform_fractions.is_empty(),
            "--powers and --uniform-fractions need a value each"
        );
        for &p in &self.powers {
            finite_in("--powers", p as f64, 1e-3, 16.0)?;
        }
        for &u in &self.uniform_fractions {
            finite_in("--uniform-fractions", u as f64, 0.0, 1.0)?;
        }
        count_in("--blur", self.blur as u64, 0, 256)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::Parser;
    use proptest::prelude::*;

    #[derive(Parser)]
    struct Render {
        #[command(flatten)]
        args: RenderArgs,
    }

    fn render(extra: &[&str]) -> RenderArgs {
        let mut argv = vec!["render", "showcase:cornell-box"];
        if !extra.contains(&"--out") {
            argv.extend(["--out", "/tmp/x.exr"]);
        }
        argv.extend_from_slice(extra);
        Render::try_parse_from(argv).unwrap().args
    }

    #[test]
    fn the_broken_render_arguments_are_refused_with_what_was_expected() {
        std::env::set_var(MEMORY_BUDGET_VAR, "8192");
        let d = RenderDefaults::default();
        for (extra, expect) in [
            (&["--width", "0"][..], "at least 1"),
            (&["--height", "0"], "at least 1"),
            (&["--width", "0", "--adaptive"], "at least 1"),
            (&["--width", "100000", "--height", "100000"], "GiB"),
            (&["--spp", "0"], "--spp must be at least 1"),
            (&["--spp", "0", "--denoise"], "--spp must be at least 1"),
            (&["--spp", "4294967295"], "over the cap"),
            (&["--spp", "60000", "--width", "2048", "--height", "2048"], "hours"),
            (&["--spp", "1", "--adaptive"], "at least 2"),
            (&["--max-depth", "0"], "--max-depth"),
            (&["--exposure", "NaN"], "--exposure"),
            (&["--out", "x.png"], "ending in .exr"),
            (&["--out", "x"], "ending in .exr"),
            (&["--out", "/tmp"], "ending in .exr"),
            (&["--denoise", "--weights", "/nonexistent"], "/nonexistent"),
            (&["--adaptive", "--weights", "/nonexistent"], "/nonexistent"),
        ] {
            let e = render(extra).validate(&d).unwrap_err().to_string();
            assert!(e.contains(expect), "{extra:?}: {e}");
        }
        render(&[]).validate(&d).unwrap();
        render(&["--width", "1", "--height", "1", "--spp", "1", "--max-depth", "1"]).validate(&d).unwrap();
    }

    proptest! {
        #![proptest_config(ProptestConfig { cases: 1000, rng_seed: proptest::test_runner::RngSeed::Fixed(30), ..ProptestConfig::default() })]
        /// Any combination of sizes, counts, depths, exposure and output name: validation
        /// never panics, and what it accepts is within every stated limit.
        #[test]
        fn render_arguments_are_accepted_only_within_the_limits(
            w in prop_oneof![Just(0u32), 1u32..4096, Just(u32::MAX)],
            h in prop_oneof![Just(0u32), 1u32..4096, Just(u32::MAX)],
            s in prop_oneof![Just(0u32), 1u32..100_000, Just(u32::MAX)],
            depth in prop_oneof![Just(0u32), 1u32..2000, Just(u32::MAX)],
            exposure in prop_oneof![Just(f32::NAN), Just(f32::INFINITY), -100.0f32..100.0],
            ext in prop_oneof![Just("exr"), Just("EXR"), Just("png"), Just(""), Just("exr.png")],
            mode in 0usize..3,
        ) {
            std::env::set_var(MEMORY_BUDGET_VAR, "8192");
            let (ws, hs, ss, ds, es) = (w.to_string(), h.to_string(), s.to_string(), depth.to_string(), format!("--exposure={exposure}"));
            let out = if ext.is_empty() { "/tmp/out".to_string() } else { format!("/tmp/out.{ext}") };
            let mut argv = vec!["render", "showcase:cornell-box", "--out", &out, "--width", &ws, "--height", &hs,
                "--spp", &ss, "--max-depth", &ds, &es, "--weights", "/tmp"];
            if mode == 1 { argv.push("--adaptive"); }
            if mode == 2 { argv.push("--denoise"); }
            let args = Render::try_parse_from(argv).unwrap().args;
            let ok = args.validate(&RenderDefaults::default()).is_ok();
            let bpp = if mode == 0 { UNIFORM_BYTES_PER_PIXEL } else { NETWORK_BYTES_PER_PIXEL };
            let within = w >= 1 && h >= 1
                && (w as u128 * h as u128 * bpp as u128) <= memory_budget() as u128
                && s >= if mode == 1 { 2 } else { 1 } && s <= MAX_SPP
                && w as u128 * h as u128 * s as u128 <= MAX_SAMPLES as u128
                && (1..=MAX_DEPTH).contains(&depth)
                && exposure.is_finite() && exposure.abs() <= 64.0
                && ext.eq_ignore_ascii_case("exr");
            prop_assert_eq!(ok, within);
        }
    }
}
