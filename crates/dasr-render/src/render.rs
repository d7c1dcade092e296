//! The public rendering API: prepare a scene once ([`PreparedScene`]), then
//! render any per-pixel sample-count map with a [`Renderer`].
//!
//! Work is split into square tiles run by rayon. A pixel's samples are taken
//! in index order and accumulated into its existing sums, and sample k of
//! pixel p depends only on (scene, seed, p, k) (see [`crate::sampler`]), so
//! the result is bit-identical on any thread count, and continuing a render
//! with [`Renderer::render_more`] gives exactly the buffers a single render
//! with the summed counts would. A pixel with zero samples costs nothing.
//!
//! ```
//! use dasr_render::{showcase, PreparedScene, RenderSettings, Renderer};
//!
//! let scene = PreparedScene::new(&showcase::cornell_box())?;
//! let renderer = Renderer::new(&scene, RenderSettings::new(16, 16).max_depth(5).seed(7));
//! // One sample everywhere, then an adaptive map of extra samples (zeros allowed).
//! let mut buffers = renderer.render_uniform(1)?;
//! let extra: Vec<u32> = (0..16 * 16).map(|p| (p % 3) as u32).collect();
//! renderer.render_more(&mut buffers, &extra)?;
//! assert_eq!(buffers.spp[2], 3);
//! assert_eq!(buffers.invalid_samples, 0);
//! let mean = buffers.mean_color(); // per-pixel radiance estimates
//! assert!(mean[8 * 16 + 8].max_element() > 0.0);
//! # Ok::<(), dasr_render::RenderError>(())
//! ```

use std::sync::atomic::{AtomicU64, Ordering};

use glam::{Vec2, Vec3};
use rayon::prelude::*;

use crate::accel::{SceneAccel, NO_LIGHT};
use crate::buffers::{AuxSample, RenderBuffers};
use crate::camera::Camera;
use crate::environment::Environment;
use crate::error::{RenderError, Result};
use crate::features::SceneFeatures;
use crate::integrator::{PathSample, PathTracer};
use crate::lights::{LightSampler, TriangleLight};
use crate::materials::{Bsdf, SurfaceBsdf};
use crate::scene::Scene;
use crate::textures::Texture;

/// Which estimators of direct light the integrator uses. `Mis` is the
/// renderer; the other two exist so tests can check that all three converge
/// to the same image.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum LightStrategy {
    /// Next-event estimation and BSDF sampling, power-heuristic MIS.
    #[default]
    Mis,
    /// BSDF sampling only: emission counts where sampled rays hit it.
    BsdfOnly,
    /// Next-event estimation only (emission via BSDF sampling only after
    /// delta bounces, from the camera, or from emitters NEE cannot sample).
    LightOnly,
}

/// Which integrator kernel to run.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Kernel {
    /// The kernel specialised to the scene's features (the default).
    #[default]
    Specialised,
    /// The kernel with every feature on, whatever the scene uses (for the
    /// benchmark that measures what specialisation saves; same image
    /// distribution, different random numbers).
    General,
}

/// Settings of one render.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RenderSettings {
    /// Image width in pixels.
    pub width: u32,
    /// Image height in pixels.
    pub height: u32,
    /// Maximum number of path segments (1 = directly visible emission only).
    pub max_depth: u32,
    /// Russian roulette starts after this many segments.
    pub rr_depth: u32,
    /// Seed: different seeds give independent images.
    pub seed: u64,
    /// Direct-light estimator (tests only; keep `Mis`).
    pub strategy: LightStrategy,
    /// Which kernel runs.
    pub kernel: Kernel,
    /// Tile edge in pixels (affects speed only, never the result).
    pub tile_size: u32,
}

impl RenderSettings {
    /// Defaults for a `width` x `height` image: max depth 5, Russian roulette
    /// from depth 5, seed 0, MIS.
    pub fn new(width: u32, height: u32) -> RenderSettings {
        RenderSettings {
            width,
            height,
            max_depth: 5,
            rr_depth: 5,
            seed: 0,
            strategy: LightStrategy::Mis,
            kernel: Kernel::Specialised,
            tile_size: 16,
        }
    }

    /// Sets the maximum path depth.
    pub fn max_depth(mut self, max_depth: u32) -> Self {
        self.max_depth = max_depth;
        self
    }

    /// Sets the seed.
    pub fn seed(mut self, seed: u64) -> Self {
        self.seed = seed;
        self
    }
}

/// A material prepared for shading: its BSDF precomputed when constant.
#[derive(Clone, Debug)]
pub(crate) struct PreparedMaterial {
    pub bsdf: Bsdf,
    pub constant: Option<SurfaceBsdf>,
    pub emission: Vec3,
    pub emissive: bool,
}

/// A scene ready to render: BVHs built, lights gathered, materials checked
/// and precomputed, features detected. Build once, render many times.
#[derive(Clone, Debug)]
pub struct PreparedScene {
    pub(crate) accel: SceneAccel,
    pub(crate) lights: LightSampler,
    pub(crate) materials: Vec<PreparedMaterial>,
    pub(crate) textures: Vec<Texture>,
    pub(crate) environment: Option<Environment>,
    camera: Camera,
    features: SceneFeatures,
}

impl PreparedScene {
    /// Checks and prepares `scene`. Errors name the mesh, instance or camera
    /// parameter at fault. An empty scene and a scene without lights are
    /// valid and render black (plus the environment, if any).
    pub fn new(scene: &Scene) -> Result<PreparedScene> {
        // Every check on the description (references, finiteness, material
        // parameters, textures) in one place, for hand-built scenes too.
        scene.validate()?;
        Self::build(scene)
    }

    /// [`PreparedScene::new`] for a scene whose emitters are brighter than
    /// [`crate::value_rules::MAX_RADIANCE`] allows (finite still): everything else is
    /// checked as by `new`. No valid scene needs it: it exists so that tests can reach
    /// the guards against non-finite samples downstream (radiance squared overflows f32
    /// for an emitter of 1e38).
    #[doc(hidden)]
    pub fn new_beyond_radiance_cap(scene: &Scene) -> Result<PreparedScene> {
        let mut capped = scene.clone();
        for m in &mut capped.materials {
            if m.emission.is_finite() {
                m.emission = m.emission.min(Vec3::splat(crate::value_rules::MAX_RADIANCE));
            }
        }
        capped.validate()?;
        Self::build(scene)
    }

    fn build(scene: &Scene) -> Result<PreparedScene> {
        scene.camera.prepare(1, 1)?;
        for (i, m) in scene.materials.iter().enumerate() {
            if !m.emission.is_finite() || m.emission.min_element() < 0.0 {
                return Err(RenderError::InvalidScene(format!(
                    "material {i} '{}': emission {} must be finite and non-negative",
                    m.name, m.emission
                )));
            }
            if let Some(t) = texture_of(&m.bsdf) {
                if t >= scene.textures.len() {
                    return Err(RenderError::InvalidScene(format!(
                        "material {i} '{}' uses texture {t} but the scene has {} textures",
                        m.name,
                        scene.textures.len()
                    )));
                }
            }
        }
        let materials: Vec<PreparedMaterial> = scene
            .materials
            .iter()
            .map(|m| PreparedMaterial {
                bsdf: m.bsdf.clone(),
                constant: (!m.bsdf.is_textured()).then(|| m.bsdf.at(Vec2::ZERO, &scene.textures)),
                emission: m.emission,
                emissive: m.emission.max_element() > 0.0,
            })
            .collect();

        let mut triangle_lights = Vec::new();
        let accel = SceneAccel::build(scene, &mut |_inst, _tri, t, moving| {
            let m = &materials[t.material as usize];
            if moving || !m.emissive {
                return NO_LIGHT;
            }
            match TriangleLight::new(t.p, m.emission) {
                Some(l) => {
                    triangle_lights.push(l);
                    (triangle_lights.len() - 1) as u32
                }
                None => NO_LIGHT,
            }
        })?;
        let (lo, hi) = accel.bounds();
        let radius = if accel.is_empty() { 1.0 } else { 0.5 * (hi - lo).length() };
        let lights = LightSampler::new(triangle_lights, scene.environment.as_ref(), radius);
        let mut features = SceneFeatures::detect(scene);
        features.motion = accel.has_motion();
        Ok(PreparedScene {
            accel,
            lights,
            materials,
            textures: scene.textures.clone(),
            environment: scene.environment.clone(),
            camera: scene.camera.clone(),
            features,
        })
    }

    /// The features this scene uses (which kernel renders it).
    pub fn features(&self) -> SceneFeatures {
        self.features
    }

    /// Triangles in the acceleration structure (degenerate ones dropped).
    pub fn triangle_count(&self) -> usize {
        self.accel.triangle_count()
    }

    /// Emissive triangles sampled by next-event estimation.
    pub fn light_count(&self) -> usize {
        self.lights.triangles().len()
    }

    /// The scene's camera.
    pub fn camera(&self) -> &Camera {
        &self.camera
    }
}

fn texture_of(b: &Bsdf) -> Option<usize> {
    use crate::materials::Albedo;
    match b {
        Bsdf::Diffuse { albedo } | Bsdf::Conductor { albedo, .. } | Bsdf::Glossy { albedo, .. } => match albedo {
            Albedo::Texture(t) => Some(*t),
            Albedo::Constant(_) => None,
        },
        Bsdf::Dielectric { .. } => None,
    }
}

/// Counts of work done by a render.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct RenderStats {
    /// Samples taken.
    pub samples: u64,
    /// Rays traced (camera, bounce and shadow rays).
    pub rays: u64,
    /// Samples whose radiance was NaN or infinite.
    pub invalid_samples: u64,
}

/// A progress callback: `(samples done, samples total)`, called from worker
/// threads as tiles finish.
pub type ProgressFn<'a> = dyn Fn(u64, u64) + Send + Sync + 'a;

/// Renders a [`PreparedScene`] with fixed settings.
pub struct Renderer<'a> {
    scene: &'a PreparedScene,
    settings: RenderSettings,
    progress: Option<Box<ProgressFn<'a>>>,
}

/// Per-pixel sums of one tile, in the tile's row-major order.
struct TileSums {
    pixels: Vec<(usize, PixelSums)>,
    rays: u64,
    samples: u64,
    invalid: u64,
}

#[derive(Clone, Copy)]
struct PixelSums {
    color: Vec3,
    color_sq: Vec3,
    albedo: Vec3,
    normal: Vec3,
    depth: f32,
    visibility: f32,
    emission: Vec3,
    spp: u32,
}

impl<'a> Renderer<'a> {
    /// A renderer of `scene` with `settings`.
    pub fn new(scene: &'a PreparedScene, settings: RenderSettings) -> Renderer<'a> {
        Renderer { scene, settings, progress: None }
    }

    /// Calls `f(done, total)` as tiles finish.
    pub fn with_progress(mut self, f: impl Fn(u64, u64) + Send + Sync + 'a) -> Self {
        self.progress = Some(Box::new(f));
        self
    }

    /// The settings.
    pub fn settings(&self) -> &RenderSettings {
        &self.settings
    }

    /// `spp` samples in every pixel.
    pub fn render_uniform(&self, spp: u32) -> Result<RenderBuffers> {
        let n = self.settings.width as usize * self.settings.height as usize;
        self.render_counts(&vec![spp; n])
    }

    /// `counts[p]` samples in pixel p (row-major; zeros allowed).
    pub fn render_counts(&self, counts: &[u32]) -> Result<RenderBuffers> {
        let mut b = RenderBuffers::new(self.settings.width, self.settings.height);
        self.render_more(&mut b, counts)?;
        Ok(b)
    }

    /// Adds `counts[p]` samples to pixel p of `buffers`: sample indices
    /// `buffers.spp[p] .. buffers.spp[p] + counts[p]`, so the result is
    /// bit-identical to one render with the summed counts.
    pub fn render_more(&self, buffers: &mut RenderBuffers, counts: &[u32]) -> Result<()> {
        self.render_more_with_stats(buffers, counts).map(|_| ())
    }

    /// [`Renderer::render_more`], also reporting the work done.
    pub fn render_more_with_stats(&self, buffers: &mut RenderBuffers, counts: &[u32]) -> Result<RenderStats> {
        self.render_more_in_waves(buffers, counts, WAVE_PIXELS)
    }

    /// [`Renderer::render_more_with_stats`] in waves of at most `wave_pixels` pixels' sums.
    fn render_more_in_waves(
        &self,
        buffers: &mut RenderBuffers,
        counts: &[u32],
        wave_pixels: usize,
    ) -> Result<RenderStats> {
        let s = &self.settings;
        let (w, h) = (s.width, s.height);
        let n = w as usize * h as usize;
        if (buffers.width, buffers.height) != (w, h) || buffers.len() != n {
            return Err(RenderError::InvalidRequest(format!(
                "buffers are {}x{} but the render is {w}x{h}",
                buffers.width, buffers.height
            )));
        }
        if counts.len() != n {
            return Err(RenderError::InvalidRequest(format!(
                "sample-count map has {} entries for a {w}x{h} image ({n} pixels)",
                counts.len()
            )));
        }
        if let Some(p) = (0..n).find(|&p| buffers.spp[p].checked_add(counts[p]).is_none()) {
            return Err(RenderError::InvalidRequest(format!(
                "pixel {p}: {} + {} samples overflows the sample counter",
                buffers.spp[p], counts[p]
            )));
        }
        if n == 0 {
            return Ok(RenderStats::default());
        }
        let camera = self.scene.camera.prepare(w, h)?;
        let tracer = PathTracer {
            scene: self.scene,
            camera_terms: self.scene.accel.origin_terms(camera.origin()),
            camera,
            seed_key: crate::sampler::SampleStream::seed_key(s.seed),
            width: w,
            max_depth: s.max_depth,
            rr_depth: s.rr_depth,
            strategy: s.strategy,
        };
        let f = match s.kernel {
            Kernel::Specialised => self.scene.features,
            Kernel::General => SceneFeatures::all(),
        };
        let tile = s.tile_size.max(1);
        let (tx, ty) = (w.div_ceil(tile), h.div_ceil(tile));
        let total: u64 = counts.iter().map(|&c| c as u64).sum();
        let done = AtomicU64::new(0);
        let mut stats = RenderStats::default();
        // The image is rendered in waves of whole tile rows, each wave's sums written back
        // before the next starts, so the tiles' sums in flight stay bounded (at most
        // WAVE_PIXELS pixels: 80 MB) whatever the image size; every pixel's samples are
        // the same whichever wave renders them.
        let rows_per_wave = (wave_pixels / (tile as usize * w as usize).max(1)).max(1) as u32;
        for wave in (0..ty).step_by(rows_per_wave as usize) {
            let rows = wave..(wave + rows_per_wave).min(ty);
            let existing: &RenderBuffers = buffers;
            let tiles: Vec<Option<TileSums>> = (rows.start * tx..rows.end * tx)
                .into_par_iter()
                .map(|t| {
                    let (x0, y0) = ((t % tx) * tile, (t / tx) * tile);
                    let (x1, y1) = ((x0 + tile).min(w), (y0 + tile).min(h));
                    let r = match (f.motion, f.depth_of_field, f.textures) {
                        (false, false, false) => {
                            render_tile::<false, false, false>(&tracer, existing, counts, x0, y0, x1, y1)
                        }
                        (false, false, true) => {
                            render_tile::<false, false, true>(&tracer, existing, counts, x0, y0, x1, y1)
                        }
                        (false, true, false) => {
                            render_tile::<false, true, false>(&tracer, existing, counts, x0, y0, x1, y1)
                        }
                        (false, true, true) => {
                            render_tile::<false, true, true>(&tracer, existing, counts, x0, y0, x1, y1)
                        }
                        (true, false, false) => {
                            render_tile::<true, false, false>(&tracer, existing, counts, x0, y0, x1, y1)
                        }
                        (true, false, true) => {
                            render_tile::<true, false, true>(&tracer, existing, counts, x0, y0, x1, y1)
                        }
                        (true, true, false) => {
                            render_tile::<true, true, false>(&tracer, existing, counts, x0, y0, x1, y1)
                        }
                        (true, true, true) => {
                            render_tile::<true, true, true>(&tracer, existing, counts, x0, y0, x1, y1)
                        }
                    }?;
                    if let Some(p) = &self.progress {
                        let d = done.fetch_add(r.samples, Ordering::Relaxed) + r.samples;
                        p(d, total);
                    }
                    Some(r)
                })
                .collect();
            for t in tiles.iter().flatten() {
                stats.rays += t.rays;
                stats.samples += t.samples;
                stats.invalid_samples += t.invalid;
            }
            // The sums go back into the buffers in parallel too, one band of tile rows
            // per task (a serial copy, and the page faults of fresh buffers, left one
            // thread idle).
            let band = tile as usize * w as usize;
            let span = rows.start as usize * band..(rows.end as usize * band).min(n);
            let b = &mut *buffers;
            (
                b.color_sum[span.clone()].par_chunks_mut(band),
                b.color_sq_sum[span.clone()].par_chunks_mut(band),
                b.albedo_sum[span.clone()].par_chunks_mut(band),
                b.normal_sum[span.clone()].par_chunks_mut(band),
                b.depth_sum[span.clone()].par_chunks_mut(band),
                b.visibility_sum[span.clone()].par_chunks_mut(band),
                b.emission_sum[span.clone()].par_chunks_mut(band),
                b.spp[span.clone()].par_chunks_mut(band),
            )
                .into_par_iter()
                .zip(tiles.par_chunks(tx as usize))
                .enumerate()
                .for_each(
                    |(row, ((color, color_sq, albedo, normal, depth, visibility, emission, spp), band_tiles))| {
                        let base = span.start + row * band;
                        for t in band_tiles.iter().flatten() {
                            for &(p, ref s) in &t.pixels {
                                let q = p - base;
                                color[q] = s.color;
                                color_sq[q] = s.color_sq;
                                albedo[q] = s.albedo;
                                normal[q] = s.normal;
                                depth[q] = s.depth;
                                visibility[q] = s.visibility;
                                emission[q] = s.emission;
                                spp[q] = s.spp;
                            }
                        }
                    },
                );
        }
        buffers.invalid_samples += stats.invalid_samples;
        if stats.invalid_samples > 0 {
            tracing::warn!(
                invalid = stats.invalid_samples,
                samples = stats.samples,
                "samples with NaN or infinite radiance were counted with zero radiance"
            );
        }
        Ok(stats)
    }
}

/// Most pixels whose sums one wave of tiles holds before writing them back.
const WAVE_PIXELS: usize = 1 << 20;

/// Renders the pixels of one tile with samples to take; `None` if it has none.
#[allow(clippy::too_many_arguments)]
fn render_tile<const MOTION: bool, const DOF: bool, const TEXTURES: bool>(
    tracer: &PathTracer<'_>,
    existing: &RenderBuffers,
    counts: &[u32],
    x0: u32,
    y0: u32,
    x1: u32,
    y1: u32,
) -> Option<TileSums> {
    let w = existing.width as usize;
    let mut out =
        TileSums { pixels: Vec::with_capacity(((x1 - x0) * (y1 - y0)) as usize), rays: 0, samples: 0, invalid: 0 };
    // The triangles this tile's pinhole camera rays can hit.
    let camera_tile = if DOF { None } else { tracer.camera_tile(x0, y0, x1, y1) };
    let camera_tile = camera_tile.as_ref();
    for y in y0..y1 {
        for x in x0..x1 {
            let p = y as usize * w + x as usize;
            let c = counts[p];
            if c == 0 {
                continue;
            }
            let mut s = PixelSums {
                color: existing.color_sum[p],
                color_sq: existing.color_sq_sum[p],
                albedo: existing.albedo_sum[p],
                normal: existing.normal_sum[p],
                depth: existing.depth_sum[p],
                visibility: existing.visibility_sum[p],
                emission: existing.emission_sum[p],
                spp: existing.spp[p],
            };
            let start = s.spp;
            for k in start..start + c {
                let PathSample { color, aux, rays } = tracer.sample::<MOTION, DOF, TEXTURES>(x, y, k, camera_tile);
                out.rays += rays as u64;
                if color.is_finite() && (color * color).is_finite() {
                    s.color += color;
                    s.color_sq += color * color;
                } else {
                    out.invalid += 1;
                }
                let aux = sanitize(aux);
                s.albedo += aux.albedo;
                s.normal += aux.normal;
                s.depth += aux.depth;
                s.visibility += aux.visibility;
                s.emission += aux.emission;
            }
            s.spp = start + c;
            out.samples += c as u64;
            out.pixels.push((p, s));
        }
    }
    (!out.pixels.is_empty()).then_some(out)
}

/// Auxiliary features with any non-finite component replaced by zero.
#[inline]
fn sanitize(a: AuxSample) -> AuxSample {
    let v3 = |v: Vec3| if v.is_finite() { v } else { Vec3::ZERO };
    let v1 = |v: f32| if v.is_finite() { v } else { 0.0 };
    AuxSample {
        albedo: v3(a.albedo),
        normal: v3(a.normal),
        depth: v1(a.depth),
        visibility: v1(a.visibility),
        emission: v3(a.emission),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Waves of one tile row each, of several rows, and one wave for the whole image give
    /// the same buffers and the same work counts.
    #[test]
    fn any_wave_size_renders_the_same_image() {
        let scene = PreparedScene::new(&crate::showcase::cornell_box()).unwrap();
        let (w, h) = (40u32, 37u32);
        let r = Renderer::new(&scene, RenderSettings::new(w, h).seed(3));
        let counts: Vec<u32> = (0..(w * h) as usize).map(|p| (p * 7919 % 4) as u32).collect();
        let run = |wave: usize| {
            let mut b = r.render_uniform(1).unwrap();
            let stats = r.render_more_in_waves(&mut b, &counts, wave).unwrap();
            (b, stats.samples, stats.rays)
        };
        let whole = run(usize::MAX);
        assert_eq!(whole.1, counts.iter().map(|&c| c as u64).sum::<u64>());
        for wave in [1, 16 * 40, 3 * 16 * 40] {
            assert_eq!(run(wave), whole, "waves of {wave} pixels");
        }
    }
}
