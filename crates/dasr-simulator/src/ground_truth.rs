//! Ground truth that can tell: a test view's reference refined by two independent
//! half renders, and the reference's own error estimated from how far the halves differ.
//!
//! A view's store holds one reference of `reference_spp` samples. Where that reference is
//! noisy (fireflies, caustics, dark indirect light), rMSE against it measures the
//! reference as much as the method. [`GroundTruth`] adds two halves A and B of `M`
//! samples each (independent seeds, kept in `<view>/ground-truth/`), so the ground truth
//! is the mean of all `reference_spp + 2M` samples:
//!
//! ```text
//! I_gt = (R · reference_spp + (A + B) · M) / (reference_spp + 2M)
//! ```
//!
//! A and B are independent M-sample means, so per pixel and channel `E[(A − B)²] = 2σ²/M`
//! (σ² the per-sample variance) and the ground truth's variance is
//! `σ² / (reference_spp + 2M) ≈ M (A − B)² / (2 (reference_spp + 2M))`. The *reference
//! error* is that variance in the metric's terms, the expected rMSE of the ground truth
//! against the converged image:
//!
//! ```text
//! e_ref = mean over pixels and channels of var(I_gt) / (I_gt² + 0.01)
//! ```
//!
//! and a method's measured rMSE is about its true rMSE plus `e_ref` (the noise of the two
//! is independent). [`GroundTruth::refine`] doubles M until the caller's tolerance holds.
//! Files are written like the store's: images first, the manifest last, each atomically,
//! CRC-32 checked on every read; a manifest for another store is stale and never used.

use std::fs;
use std::path::{Path, PathBuf};
use std::time::Instant;

use dasr_render::render::{PreparedScene, RenderSettings, Renderer};
use serde::{Deserialize, Serialize};

use crate::error::{Result, SimulatorError};
use crate::planar::{PlanarImage, CHANNELS};
use crate::render_store::{check_invalid_samples, image_seed};
use crate::store::{decode_plane, encode_plane, write_atomically, FileEntry, PowerOfTwoRenders};

/// Directory of a view's ground truth, inside the view's directory.
pub const GROUND_TRUTH_DIR: &str = "ground-truth";

/// ε of the metric's denominator (rMSE), as in `dasr-eval`.
pub const RMSE_EPSILON: f64 = 0.01;

/// Version of the ground-truth manifest.
pub const GROUND_TRUTH_FORMAT: u32 = 1;

/// What is known about a view's ground truth.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct GroundTruthManifest {
    /// [`GROUND_TRUTH_FORMAT`].
    pub format_version: u32,
    /// The view, as in its store's manifest.
    pub view: String,
    /// The store's configuration key: a ground truth of another store is stale.
    pub config_key: String,
    /// Samples per pixel of each half.
    pub half_spp: u32,
    /// Samples per pixel of the store's reference.
    pub reference_spp: u32,
    /// The two half images (`half-a.plane`, `half-b.plane`).
    pub files: Vec<FileEntry>,
    /// Estimated rMSE of the ground truth against the converged image (module docs).
    pub reference_error: f64,
    /// The same estimate for the store's reference alone.
    pub store_reference_error: f64,
    /// Seconds spent rendering the halves, over all refinements.
    pub render_seconds: f64,
    /// Samples that came out NaN/Inf (counted as zero by the renderer).
    pub invalid_samples: u64,
}

/// A view's two half renders and what they say about its reference.
#[derive(Clone, Debug)]
pub struct GroundTruth {
    /// The manifest.
    pub manifest: GroundTruthManifest,
    /// Halves A and B, per-pixel means of `half_spp` samples each.
    pub halves: [PlanarImage; 2],
}

/// Seed of one refinement of one half: distinct from every image of the store (whose
/// levels use `(level, alternative)` tags and whose reference uses `None`).
fn half_seed(base: u64, half: u32, from_spp: u32) -> u64 {
    image_seed(base ^ 0x6A09_E667_F3BC_C908, Some(0xFFFF_0000 | half), from_spp)
}

/// Weighted mean of two per-pixel-mean images of `na` and `nb` samples.
fn weighted(a: &PlanarImage, na: f64, b: &PlanarImage, nb: f64) -> PlanarImage {
    let data =
        a.data.iter().zip(&b.data).map(|(&x, &y)| ((x as f64 * na + y as f64 * nb) / (na + nb)) as f32).collect();
    PlanarImage { width: a.width, height: a.height, data }
}

/// Estimated rMSE of a mean of `total_spp` samples, `mean`, from two independent
/// `half_spp`-sample means `a` and `b` of the same pixels (module docs). Colour only.
pub fn reference_error(a: &PlanarImage, b: &PlanarImage, half_spp: u32, mean: &PlanarImage, total_spp: u64) -> f64 {
    let n = a.pixels();
    let mut sum = 0.0f64;
    for c in 0..3 {
        let (pa, pb, pm) = (a.plane(c), b.plane(c), mean.plane(c));
        for i in 0..n {
            let d = pa[i] as f64 - pb[i] as f64;
            let var = half_spp as f64 * d * d / (2.0 * total_spp as f64);
            let m = pm[i] as f64;
            sum += var / (m * m + RMSE_EPSILON);
        }
    }
    sum / (3 * n).max(1) as f64
}

fn corrupt(path: &Path, message: impl Into<String>) -> SimulatorError {
    SimulatorError::Corrupt { path: path.to_path_buf(), message: message.into() }
}

impl GroundTruth {
    /// The directory of the ground truth of the view stored in `view_dir`.
    pub fn dir(view_dir: &Path) -> PathBuf {
        view_dir.join(GROUND_TRUTH_DIR)
    }

    /// Samples per pixel of the ground truth of `store`.
    pub fn total_spp(&self) -> u64 {
        self.manifest.reference_spp as u64 + 2 * self.manifest.half_spp as u64
    }

    /// The ground truth: the store's reference and both halves, weighted by their samples.
    pub fn reference(&self, store: &PowerOfTwoRenders) -> PlanarImage {
        let m = self.manifest.half_spp as f64;
        let halves = weighted(&self.halves[0], m, &self.halves[1], m);
        weighted(&store.reference, store.manifest.layout.reference_spp as f64, &halves, 2.0 * m)
    }

    /// Loads the ground truth of the view stored in `view_dir`: `None` when there is none
    /// (or only a partial one, whose manifest was never written); an error when it is
    /// damaged or belongs to another store.
    pub fn load(view_dir: &Path, store: &PowerOfTwoRenders) -> Result<Option<Self>> {
        let dir = Self::dir(view_dir);
        let path = dir.join("manifest.json");
        let bytes = match fs::read(&path) {
            Ok(b) => b,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
            Err(e) => return Err(SimulatorError::io(&path, e)),
        };
        let manifest: GroundTruthManifest = serde_json::from_slice(&bytes)
            .map_err(|e| corrupt(&path, format!("ground-truth manifest does not parse: {e}")))?;
        if manifest.format_version != GROUND_TRUTH_FORMAT {
            return Err(corrupt(
                &path,
                format!("format version {}, expected {GROUND_TRUTH_FORMAT}", manifest.format_version),
            ));
        }
        if manifest.config_key != store.manifest.config_key
            || manifest.reference_spp != store.manifest.layout.reference_spp
        {
            return Err(SimulatorError::Mismatch {
                path,
                message: format!(
                    "ground truth made for store key {} ({} reference spp), the view's store is {} ({}); \
                     `cargo xtask ground-truth` replaces it",
                    manifest.config_key,
                    manifest.reference_spp,
                    store.manifest.config_key,
                    store.manifest.layout.reference_spp
                ),
            });
        }
        if manifest.files.len() != 2 || manifest.files.iter().any(|f| f.spp != manifest.half_spp) {
            return Err(corrupt(
                &path,
                format!("expected two halves of {} spp, found {:?}", manifest.half_spp, manifest.files),
            ));
        }
        let (w, h) = (store.manifest.width, store.manifest.height);
        let mut halves = Vec::with_capacity(2);
        for entry in &manifest.files {
            let p = dir.join(&entry.name);
            let bytes = fs::read(&p).map_err(|e| SimulatorError::io(&p, e))?;
            let img = decode_plane(&p, &bytes, entry, w, h)?;
            img.check_finite(&manifest.view, &format!("ground-truth {}", entry.name))?;
            halves.push(img);
        }
        let b = halves.pop().expect("two");
        let a = halves.pop().expect("two");
        Ok(Some(GroundTruth { manifest, halves: [a, b] }))
    }

    /// Writes the halves, then the manifest, each atomically.
    pub fn save(&mut self, view_dir: &Path) -> Result<()> {
        let dir = Self::dir(view_dir);
        fs::create_dir_all(&dir).map_err(|e| SimulatorError::io(&dir, e))?;
        let mut files = Vec::with_capacity(2);
        for (k, img) in self.halves.iter().enumerate() {
            let name = format!("half-{}.plane", ['a', 'b'][k]);
            let bytes = encode_plane(img, self.manifest.half_spp);
            write_atomically(&dir.join(&name), &bytes)?;
            let crc32 = u32::from_le_bytes(bytes[bytes.len() - 4..].try_into().expect("4 bytes"));
            let seed = self.manifest.files.get(k).map(|f| f.seed).unwrap_or(0);
            files.push(FileEntry {
                name,
                level: None,
                alternative: k as u32,
                spp: self.manifest.half_spp,
                seed,
                bytes: bytes.len() as u64,
                crc32,
            });
        }
        self.manifest.files = files;
        let json = serde_json::to_vec_pretty(&self.manifest).expect("manifest serialises");
        write_atomically(&dir.join("manifest.json"), &json)
    }

    /// Adds `more_spp` samples to each half (or makes the first halves of `more_spp`
    /// when `previous` is `None`) and re-estimates the reference error. `base_seed` is the
    /// view's base seed; each increment has seeds of its own, so the halves stay
    /// independent of each other and of every image of the store.
    pub fn refine(
        store: &PowerOfTwoRenders,
        previous: Option<GroundTruth>,
        scene: &PreparedScene,
        settings: RenderSettings,
        base_seed: u64,
        more_spp: u32,
    ) -> Result<GroundTruth> {
        let start = Instant::now();
        let m = &store.manifest;
        let from = previous.as_ref().map_or(0, |g| g.manifest.half_spp);
        let mut invalid = previous.as_ref().map_or(0, |g| g.manifest.invalid_samples);
        let mut halves = Vec::with_capacity(2);
        for half in 0..2u32 {
            let seed = half_seed(base_seed, half, from);
            let buffers = Renderer::new(scene, settings.seed(seed)).render_uniform(more_spp)?;
            invalid += buffers.invalid_samples;
            let new = PlanarImage::from_buffers(&buffers);
            if (new.width, new.height) != (m.width, m.height) || new.data.len() != CHANNELS * new.pixels() {
                return Err(SimulatorError::Shape(format!(
                    "view '{}': ground-truth render has the wrong size",
                    m.view
                )));
            }
            halves.push(match &previous {
                Some(g) => weighted(&g.halves[half as usize], from as f64, &new, more_spp as f64),
                None => new,
            });
        }
        let b = halves.pop().expect("two");
        let a = halves.pop().expect("two");
        let half_spp = from + more_spp;
        // a ground truth with too many dropped (NaN/Inf) samples would be biased dark
        check_invalid_samples(
            &format!("{} (ground truth)", m.view),
            invalid,
            2 * half_spp as u64 * (m.width as u64 * m.height as u64),
        )?;
        let mut gt = GroundTruth {
            manifest: GroundTruthManifest {
                format_version: GROUND_TRUTH_FORMAT,
                view: m.view.clone(),
                config_key: m.config_key.clone(),
                half_spp,
                reference_spp: m.layout.reference_spp,
                files: Vec::new(),
                reference_error: 0.0,
                store_reference_error: 0.0,
                render_seconds: previous.as_ref().map_or(0.0, |g| g.manifest.render_seconds)
                    + start.elapsed().as_secs_f64(),
                invalid_samples: invalid,
            },
            halves: [a, b],
        };
        let (a, b) = (&gt.halves[0], &gt.halves[1]);
        gt.manifest.reference_error = reference_error(a, b, half_spp, &gt.reference(store), gt.total_spp());
        gt.manifest.store_reference_error =
            reference_error(a, b, half_spp, &store.reference, m.layout.reference_spp as u64);
        Ok(gt)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn image(w: u32, h: u32, f: impl FnMut(usize) -> f32) -> PlanarImage {
        PlanarImage { width: w, height: h, data: (0..CHANNELS * (w * h) as usize).map(f).collect() }
    }

    #[test]
    fn the_error_estimate_is_unbiased_for_gaussian_noise() {
        // Halves of M samples with per-sample σ: each half's mean has variance σ²/M.
        use rand::{Rng, SeedableRng};
        let mut rng = rand_pcg::Pcg64::seed_from_u64(7);
        let (w, h, m, sigma, mu) = (64u32, 64u32, 16u32, 0.8f64, 0.5f64);
        let sd_half = sigma / (m as f64).sqrt();
        let mut gauss = || {
            let (u1, u2): (f64, f64) = (rng.gen_range(1e-12..1.0), rng.gen_range(0.0..1.0));
            (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
        };
        let a = image(w, h, |_| (mu + sd_half * gauss()) as f32);
        let b = image(w, h, |_| (mu + sd_half * gauss()) as f32);
        let mean = image(w, h, |_| mu as f32);
        let total = 1000u64;
        let e = reference_error(&a, &b, m, &mean, total);
        let want = sigma * sigma / total as f64 / (mu * mu + RMSE_EPSILON);
        // 3 x 4096 chi-square(1) terms: relative standard error sqrt(2 / 12288) ≈ 1.3 %
        assert!((e / want - 1.0).abs() < 0.05, "{e} vs {want}");
    }

    #[test]
    fn identical_halves_mean_a_converged_reference() {
        let a = image(4, 4, |i| (i % 7) as f32);
        assert_eq!(reference_error(&a, &a, 64, &a, 1024), 0.0);
    }
}
