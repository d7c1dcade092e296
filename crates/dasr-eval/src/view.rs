//! One test view evaluated: every method of Table 1 from one shared initial render, the EQ
//! uniform search against ours, the metrics of each against the stored reference, and the
//! images kept for the figures. [`ViewResult`] is what a run caches per view (JSON);
//! [`ViewImages`] what it keeps on disk for the figures (EXR).

use std::path::Path;
use std::time::Instant;

use dasr_render::output::{read_exr, write_exr_channels};
use dasr_render::Renderer;
use serde::{Deserialize, Serialize};

use crate::error::{EvalError, Result};
use crate::method::{eq_uniform, render_initial, run_method, EqUniform, Method, MethodConfig, PhaseTimes};
use crate::metrics::Metrics;
use dasr::Models;
use dasr::RgbImage;

/// One method's scores on one view.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct MethodResult {
    /// The method.
    pub method: Method,
    /// The denoised image against the reference.
    pub metrics: Metrics,
    /// The combined render before denoising against the reference.
    pub noisy_metrics: Metrics,
    /// Average spp in all.
    pub mean_spp: f64,
    /// Wall time per phase.
    pub times: PhaseTimes,
    /// The denoised image's pixels against the footprint bound on its noisy input (absent in
    /// results cached before it was counted).
    #[serde(default)]
    pub footprint: Option<FootprintCount>,
}

/// Pixels of a denoised image against its noisy input's footprint bound: those with a channel
/// above [`dasr_nn::kernel_prediction::FOOTPRINT_ENERGY_FACTOR`] times the brightest input of
/// that channel within [`FOOTPRINT_RADIUS`] pixels (light created), and those at the bound
/// (where the kernel denoisers' clamp acted).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct FootprintCount {
    /// Pixels above the bound.
    pub above: u64,
    /// Pixels at the bound.
    pub at_bound: u64,
}

/// The footprint the energy check reads: the default kernels' (four scales of 5 x 5, 23
/// pixels either side), the shipped denoisers' and `tools/score_scene.py`'s. A five-scale
/// denoiser bounds its output within 47 pixels, so for it this count is the stricter test,
/// the same for every method and outside denoiser.
pub const FOOTPRINT_RADIUS: usize = dasr_nn::architecture::DEFAULT_KERNELS.footprint_radius();

impl FootprintCount {
    /// Counts `denoised` against `noisy` (the same size).
    pub fn of(denoised: &RgbImage, noisy: &RgbImage) -> Result<FootprintCount> {
        let dims = [1, 3, denoised.height as usize, denoised.width as usize];
        let e = dasr_nn::kernel_prediction::footprint_excess(&denoised.data, &noisy.data, dims, FOOTPRINT_RADIUS)
            .map_err(|e| EvalError::Shape(format!("footprint count: {e}")))?;
        Ok(FootprintCount { above: e.above as u64, at_bound: e.at_bound as u64 })
    }
}

/// Everything measured on one view.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ViewResult {
    /// The view's name (e.g. `proc-01000000`, `showcase-library`).
    pub view: String,
    /// Image size.
    pub width: u32,
    /// Image size.
    pub height: u32,
    /// Render seed of the evaluation (disjoint from the dataset's).
    pub seed: u64,
    /// Each method, in [`Method::ALL`] order.
    pub methods: Vec<MethodResult>,
    /// EQ uniform search against ours' rMSE.
    pub eq: EqUniform,
    /// Metrics of the uniform render where the EQ search stopped.
    pub eq_metrics: Metrics,
    /// Wall time of the whole view in seconds.
    pub seconds: f64,
    /// What the reference is: its samples per pixel and, for a ground truth of two
    /// independent halves, its estimated rMSE against the converged image (set by the
    /// caller, which chose the reference; absent in results cached before it existed).
    #[serde(default)]
    pub reference: Option<ReferenceInfo>,
}

/// The samples behind a view's reference and its estimated error.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct ReferenceInfo {
    /// Samples per pixel.
    pub spp: u64,
    /// Estimated rMSE against the converged image; `None` for a single render.
    pub error: Option<f64>,
}

impl ViewResult {
    /// The result of `method`.
    pub fn method(&self, method: Method) -> Option<&MethodResult> {
        self.methods.iter().find(|m| m.method == method)
    }
}

/// The images of one view kept for the figures.
#[derive(Clone, Debug, PartialEq)]
pub struct ViewImages {
    /// The stored reference.
    pub reference: RgbImage,
    /// The initial render's colour.
    pub initial: RgbImage,
    /// Per method in [`Method::ALL`] order: (additional samples, noisy, denoised).
    pub methods: Vec<(Method, Vec<u32>, RgbImage, RgbImage)>,
}

/// Each method's denoiser input on one view (the combined buffers' means, every channel),
/// in [`Method::ALL`] order: what an outside denoiser is given to be compared on the same
/// data.
pub type MethodInputs = Vec<(Method, dasr_simulator::PlanarImage)>;

/// Evaluates one view: the initial render at `settings` (whose seed must be the
/// evaluation's), every method, the EQ search up to `eq_max_spp`.
pub fn evaluate_view(
    name: &str,
    renderer: &Renderer<'_>,
    models: &Models,
    reference: &RgbImage,
    cfg: &MethodConfig,
    eq_max_spp: u32,
) -> Result<(ViewResult, ViewImages, MethodInputs)> {
    let start = Instant::now();
    let s = *renderer.settings();
    if (s.width, s.height) != (reference.width, reference.height) {
        return Err(EvalError::Shape(format!(
            "view {name}: render is {}x{}, its reference {}x{}",
            s.width, s.height, reference.width, reference.height
        )));
    }
    reference.check_finite(&format!("{name} reference"))?;
    let initial = render_initial(renderer, cfg.initial_spp)?;
    let initial_rgb = RgbImage::from_pixels(s.width, s.height, &initial.buffers.mean_color())?;
    let mut methods = Vec::new();
    let mut images = Vec::new();
    let mut inputs = Vec::new();
    for &m in Method::ALL {
        let out = run_method(renderer, models, m, &initial, cfg)?;
        // A render with more than a stated fraction of NaN/Inf samples (counted as zero)
        // is not the image its reference shows: an error naming the view, not a score.
        let samples = out.buffers.spp.iter().map(|&n| n as u64).sum();
        dasr_simulator::check_invalid_samples(&format!("{name} ({})", m.name()), out.buffers.invalid_samples, samples)?;
        methods.push(MethodResult {
            method: m,
            metrics: Metrics::compute(&out.denoised, reference)?,
            noisy_metrics: Metrics::compute(&out.noisy, reference)?,
            mean_spp: out.mean_spp(cfg.initial_spp),
            times: out.times,
            footprint: Some(FootprintCount::of(&out.denoised, &out.noisy)?),
        });
        images.push((m, out.additional, out.noisy, out.denoised));
        inputs.push((m, out.input));
    }
    let ours = methods.iter().find(|r| r.method == Method::Ours).expect("ours is in ALL").metrics.rmse;
    let (eq, eq_image) = eq_uniform(renderer, models, reference, ours, eq_max_spp)?;
    let eq_metrics = Metrics::compute(&eq_image, reference)?;
    let result = ViewResult {
        view: name.to_string(),
        width: s.width,
        height: s.height,
        seed: s.seed,
        methods,
        eq,
        eq_metrics,
        seconds: start.elapsed().as_secs_f64(),
        reference: None,
    };
    Ok((result, ViewImages { reference: reference.clone(), initial: initial_rgb, methods: images }, inputs))
}

/// A seed for the evaluation renders of a view: a hash of the view's base seed with a tag
/// of its own, moved on if it equals any seed in `used` (the dataset's seeds of the view),
/// so the evaluation's samples are never the dataset's.
pub fn eval_seed(view_seed: u64, used: &[u64]) -> u64 {
    let mix = |mut z: u64| {
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    };
    let mut s = mix(view_seed ^ 0xE7A1_5EED_0000_0001);
    while used.contains(&s) {
        s = mix(s);
    }
    s
}

fn read_rgb(path: &Path) -> Result<RgbImage> {
    let exr = read_exr(path)?;
    let mut data = Vec::new();
    for n in ["R", "G", "B"] {
        data.extend_from_slice(exr.channel(n, path)?);
    }
    Ok(RgbImage::new(exr.width, exr.height, data)?)
}

impl ViewImages {
    /// Writes the images as EXRs into `dir` (each atomically): `reference.exr`,
    /// `initial.exr`, and per method `noisy-M.exr`, `denoised-M.exr` and `map-M.exr`
    /// (channel `Y`: additional samples).
    pub fn save(&self, dir: &Path) -> Result<()> {
        std::fs::create_dir_all(dir).map_err(|e| EvalError::io(dir, e))?;
        let (w, h) = (self.reference.width, self.reference.height);
        write_exr_channels(&dir.join("reference.exr"), w, h, self.reference.exr_channels())?;
        write_exr_channels(&dir.join("initial.exr"), w, h, self.initial.exr_channels())?;
        for (m, map, noisy, denoised) in &self.methods {
            write_exr_channels(&dir.join(format!("noisy-{}.exr", m.name())), w, h, noisy.exr_channels())?;
            write_exr_channels(&dir.join(format!("denoised-{}.exr", m.name())), w, h, denoised.exr_channels())?;
            let map: Vec<f32> = map.iter().map(|&s| s as f32).collect();
            write_exr_channels(&dir.join(format!("map-{}.exr", m.name())), w, h, vec![("Y".into(), map)])?;
        }
        Ok(())
    }

    /// Reads images written by [`ViewImages::save`].
    pub fn load(dir: &Path) -> Result<ViewImages> {
        let reference = read_rgb(&dir.join("reference.exr"))?;
        let initial = read_rgb(&dir.join("initial.exr"))?;
        let mut methods = Vec::new();
        for &m in Method::ALL {
            let noisy = read_rgb(&dir.join(format!("noisy-{}.exr", m.name())))?;
            let denoised = read_rgb(&dir.join(format!("denoised-{}.exr", m.name())))?;
            let path = dir.join(format!("map-{}.exr", m.name()));
            let exr = read_exr(&path)?;
            let map = exr.channel("Y", &path)?.iter().map(|&v| v.max(0.0).round() as u32).collect();
            methods.push((m, map, noisy, denoised));
        }
        Ok(ViewImages { reference, initial, methods })
    }

    /// The images of `method`: (additional samples, noisy, denoised).
    pub fn method(&self, method: Method) -> Option<(&[u32], &RgbImage, &RgbImage)> {
        self.methods.iter().find(|m| m.0 == method).map(|(_, a, n, d)| (a.as_slice(), n, d))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use dasr_render::{showcase, PreparedScene, RenderSettings};

    /// A fresh temporary directory `name` with untrained models in it, loaded.
    fn untrained_models(name: &str) -> (std::path::PathBuf, Models) {
        let dir = std::env::temp_dir().join(format!("dasr-eval-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        Models::write_untrained(&dir.join("models"), 1).unwrap();
        let models = Models::load(&dir.join("models")).unwrap();
        (dir, models)
    }

    #[test]
    fn a_view_evaluates_saves_and_loads() {
        let (dir, models) = untrained_models("view");
        let prepared = PreparedScene::new(&showcase::cornell_box()).unwrap();
        let settings = RenderSettings::new(16, 16).max_depth(3);
        let reference = RgbImage::from_pixels(
            16,
            16,
            &Renderer::new(&prepared, settings.seed(99)).render_uniform(16).unwrap().mean_color(),
        )
        .unwrap();
        let renderer = Renderer::new(&prepared, settings.seed(eval_seed(99, &[])));
        let (r, images, inputs) =
            evaluate_view("cb", &renderer, &models, &reference, &MethodConfig::default(), 4).unwrap();
        assert_eq!(r.methods.iter().map(|m| m.method).collect::<Vec<_>>(), Method::ALL);
        assert!(r.methods.iter().all(|m| m.mean_spp == 4.0 && m.metrics.rmse.is_finite()));
        // Each method's exact denoiser input comes back, all channels.
        assert_eq!(inputs.iter().map(|(m, _)| *m).collect::<Vec<_>>(), Method::ALL);
        assert!(inputs.iter().all(|(_, p)| p.data.len() == dasr_simulator::CHANNELS * 16 * 16));
        // The EQ search targets ours' error.
        assert_eq!(r.eq.target, r.method(Method::Ours).unwrap().metrics.rmse);
        // JSON round trip of the cached result.
        let back: ViewResult = serde_json::from_str(&serde_json::to_string(&r).unwrap()).unwrap();
        assert_eq!(back, r);
        images.save(&dir.join("img")).unwrap();
        assert_eq!(ViewImages::load(&dir.join("img")).unwrap(), images);
        // Every figure draws from these.
        let views = vec![("showcase-cb".to_string(), images.clone()), ("other".to_string(), images)];
        crate::figures::fig7_grid(&views, &dir.join("fig7.png")).unwrap();
        crate::figures::fig8_maps(&views, &dir.join("fig8.png")).unwrap();
        let corr = crate::figures::map_vs_error(&views, &dir.join("mve.png")).unwrap();
        assert_eq!(corr.len(), 2);
        crate::figures::fig5_relative_rmse(&[r.clone(), r.clone()], &dir.join("fig5.png")).unwrap();
        crate::figures::fig6_eq_histogram(&[r.clone()], 4, &dir.join("fig6.png")).unwrap();
        for f in ["fig7.png", "fig8.png", "mve.png", "fig5.png", "fig6.png"] {
            assert!(image::open(dir.join(f)).is_ok(), "{f}");
        }
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn eval_seeds_avoid_the_datasets() {
        let s = eval_seed(7, &[]);
        assert_ne!(s, 7);
        let t = eval_seed(7, &[s]);
        assert_ne!(t, s);
        assert_eq!(eval_seed(7, &[]), s);
    }

    #[test]
    fn a_render_with_too_many_invalid_samples_is_an_error_naming_the_view() {
        let (dir, models) = untrained_models("invalid");
        // radiance squared overflows f32 for an emitter of 1e38
        let mut scene = showcase::cornell_box();
        for m in scene.materials.iter_mut().filter(|m| m.emission.max_element() > 0.0) {
            m.emission = glam::Vec3::splat(1e38);
        }
        // no valid scene is this bright: the scene rules refuse it, so past them
        assert!(PreparedScene::new(&scene).unwrap_err().to_string().contains("emission"));
        let prepared = PreparedScene::new_beyond_radiance_cap(&scene).unwrap();
        let settings = RenderSettings::new(16, 16).max_depth(3).seed(eval_seed(99, &[]));
        let renderer = Renderer::new(&prepared, settings);
        let reference = RgbImage::from_pixels(16, 16, &vec![glam::Vec3::splat(0.5); 256]).unwrap();
        let e =
            evaluate_view("hot", &renderer, &models, &reference, &MethodConfig::default(), 4).unwrap_err().to_string();
        assert!(e.contains("hot (variance)") && e.contains("NaN or infinite"), "{e}");
        let _ = std::fs::remove_dir_all(&dir);
    }
}
