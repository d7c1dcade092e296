//! Deep adaptive sampling of one view, end to end: render the initial uniform samples with
//! their auxiliary buffers, make the sampling map, render the additional samples where it
//! says (each pixel's sample sequence continued), and denoise the result with the denoiser
//! trained for that map. [`AdaptiveRenderer`] runs it on a `dasr_render` scene; a renderer
//! of your own calls [`Models::sampling_map`] (or [`Models::sampling_map_of`] on
//! `dasr_render` buffers) and [`Models::denoise`] between its passes.

use std::time::Instant;

use dasr_nn::SamplingMapConfig;
use dasr_render::{RenderBuffers, Renderer};
use dasr_simulator::PlanarImage;
use serde::{Deserialize, Serialize};

use crate::error::{DasrError, Result};
use crate::frame::{check_buffers, check_input};
use crate::image::RgbImage;
use crate::models::{Method, Models};

/// The sample budget of one adaptive render.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Budget {
    /// Uniform samples per pixel of the initial render (the paper: 1).
    pub initial_spp: u32,
    /// Additional samples per pixel on average, placed by the map (the paper: 3).
    pub additional_spp: u32,
    /// Optional per-pixel cap on the additional samples.
    pub cap: Option<u32>,
}

impl Budget {
    /// `total` samples per pixel on average: 1 initial and `total - 1` placed by the map.
    pub fn total(total: u32) -> Result<Budget> {
        if total < 2 {
            return Err(DasrError::Shape(format!(
                "an adaptive budget of {total} spp: it needs at least 2 (1 initial + adaptive samples)"
            )));
        }
        Ok(Budget { initial_spp: 1, additional_spp: total - 1, cap: None })
    }

    /// The sampling map's configuration for this budget.
    pub fn map_config(&self) -> SamplingMapConfig {
        SamplingMapConfig { average_samples: self.additional_spp as f64, cap: self.cap }
    }
}

impl Default for Budget {
    /// The paper's: 1 initial + 3 adaptive spp.
    fn default() -> Self {
        Budget { initial_spp: 1, additional_spp: 3, cap: None }
    }
}

/// Wall time of each phase of one adaptive render, in seconds.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct PhaseTimes {
    /// The initial uniform render.
    pub render_initial: f64,
    /// Making the sampling map (network or filter).
    pub map: f64,
    /// Rendering the additional samples.
    pub render_adaptive: f64,
    /// The denoiser.
    pub denoise: f64,
}

impl PhaseTimes {
    /// Sum of the phases.
    pub fn total(&self) -> f64 {
        self.render_initial + self.map + self.render_adaptive + self.denoise
    }
}

/// What one adaptive render produced.
#[derive(Clone, Debug)]
pub struct AdaptiveRender {
    /// Additional samples per pixel (row-major); the initial ones are not counted.
    pub additional: Vec<u32>,
    /// The combined render (initial + additional samples), every buffer.
    pub buffers: RenderBuffers,
    /// The denoised image.
    pub denoised: RgbImage,
    /// Wall time per phase.
    pub times: PhaseTimes,
}

impl AdaptiveRender {
    /// The combined render before denoising (mean colour over initial + additional samples).
    pub fn noisy(&self) -> RgbImage {
        let b = &self.buffers;
        let m = b.spp.len();
        let data = (0..3 * m).map(|j| PlanarImage::buffer_mean(b, j / m, j % m)).collect();
        RgbImage::new(b.width, b.height, data).expect("3 planes of the buffers' size")
    }

    /// The denoiser's input: the combined buffers' means (made on each call from the
    /// buffers, which are what the render keeps).
    pub fn input(&self) -> PlanarImage {
        PlanarImage::from_buffers(&self.buffers)
    }

    /// Average samples per pixel in all (initial + additional).
    pub fn mean_spp(&self) -> f64 {
        self.buffers.spp.iter().map(|&s| s as f64).sum::<f64>() / self.buffers.spp.len().max(1) as f64
    }
}

/// The directly seen emission of a render (`3 x H x W` planes of per-pixel means), the
/// denoiser's `emission` argument.
pub fn emission_planes(buffers: &RenderBuffers) -> Vec<f32> {
    use rayon::prelude::*;
    let m = buffers.len();
    let mut planes = vec![0.0f32; 3 * m];
    if m == 0 {
        return planes;
    }
    planes.par_chunks_mut(m).enumerate().for_each(|(c, plane)| {
        for (i, v) in plane.iter_mut().enumerate() {
            let n = buffers.spp[i];
            *v = RenderBuffers::mean_of(buffers.emission_sum[i][c], n);
        }
    });
    planes
}

/// The 11-channel network input of a render (its buffers' means), refusing NaN or Inf.
pub fn network_input(buffers: &RenderBuffers, what: &str) -> Result<PlanarImage> {
    let input = PlanarImage::from_buffers(buffers);
    check_input(&input, what)?;
    Ok(input)
}

impl Models {
    /// The map of additional samples (Eq. 1 of the paper: `budget.additional_spp` on
    /// average, exactly, and at most `budget.cap` in a pixel) for an initial render's
    /// network input, row-major.
    pub fn sampling_map(&self, initial: &PlanarImage, budget: &Budget) -> Result<Vec<u32>> {
        check_input(initial, "initial render")?;
        self.sampling_map.sampling_map(initial, &budget.map_config())
    }

    /// [`Models::sampling_map`] of a render's buffers, bit for bit that of
    /// `PlanarImage::from_buffers(initial)`, without that image: the network's block means
    /// come straight from the sums (at 3840 x 2160 the full input is 365 MB).
    pub fn sampling_map_of(&self, initial: &RenderBuffers, budget: &Budget) -> Result<Vec<u32>> {
        check_buffers(initial, "initial render")?;
        self.sampling_map.sampling_map_of_buffers(initial, &budget.map_config())
    }

    /// Ours' denoiser on an adaptive render's network input whose pixel `p` holds `spp[p]`
    /// samples in all, given the render's directly seen emission if the renderer keeps it
    /// (`3 x H x W` planes), run as the directory's `inference.json` says.
    pub fn denoise(&self, input: &PlanarImage, spp: &[u32], emission: Option<&[f32]>) -> Result<RgbImage> {
        self.denoise_as(Method::Ours, input, spp, emission)
    }

    /// [`Models::denoise_as`] of a render's buffers (their network input and directly seen
    /// emission), bit for bit, with the same checks; a tiled image's input is read tile by
    /// tile from the sums and never held whole ([`MethodDenoiser::denoise_buffers`]).
    ///
    /// [`MethodDenoiser::denoise_buffers`]: crate::MethodDenoiser::denoise_buffers
    pub fn denoise_buffers(&self, method: Method, buffers: &RenderBuffers) -> Result<RgbImage> {
        let what = format!("{} render", method.name());
        check_buffers(buffers, &what)?;
        let w = buffers.width as usize;
        if let Some(p) = buffers.spp.iter().position(|&s| s == 0) {
            return Err(DasrError::Shape(format!("pixel ({}, {}) has no samples", p % w, p / w)));
        }
        // the emission planes' check (Models::denoise_as), on their values read from the sums
        DasrError::first_non_finite_with("emission", 3 * buffers.spp.len(), buffers.width, buffers.height, |c, i| {
            RenderBuffers::mean_of(buffers.emission_sum[i][c], buffers.spp[i])
        })?;
        self.denoiser(method).denoise_buffers(buffers)
    }

    /// The denoiser trained for `method`'s sampling on its input.
    pub fn denoise_as(
        &self,
        method: Method,
        input: &PlanarImage,
        spp: &[u32],
        emission: Option<&[f32]>,
    ) -> Result<RgbImage> {
        check_input(input, &format!("{} render", method.name()))?;
        let m = input.width as usize * input.height as usize;
        if spp.len() != m {
            return Err(DasrError::Shape(format!(
                "{} sample counts for a {}x{} input",
                spp.len(),
                input.width,
                input.height
            )));
        }
        if let Some(p) = spp.iter().position(|&s| s == 0) {
            let w = input.width as usize;
            return Err(DasrError::Shape(format!("pixel ({}, {}) has no samples", p % w, p / w)));
        }
        if let Some(e) = emission {
            if e.len() != 3 * m {
                return Err(DasrError::Shape(format!(
                    "{} emission values for a {}x{} input",
                    e.len(),
                    input.width,
                    input.height
                )));
            }
            DasrError::first_non_finite("emission", e, input.width, input.height)?;
        }
        // each pass refuses a non-finite output itself (AnyDenoiser::denoise_with_emission)
        self.denoiser(method).denoise_with_emission(input, spp, emission)
    }
}

/// Adaptive rendering of a `dasr_render` scene with one models directory's networks.
#[derive(Clone, Copy, Debug)]
pub struct AdaptiveRenderer<'m> {
    models: &'m Models,
    budget: Budget,
}

impl<'m> AdaptiveRenderer<'m> {
    /// The paper's budget (1 + 3 spp) with `models`.
    pub fn new(models: &'m Models) -> Self {
        AdaptiveRenderer { models, budget: Budget::default() }
    }

    /// Another sample budget.
    pub fn budget(mut self, budget: Budget) -> Self {
        self.budget = budget;
        self
    }

    /// Renders `renderer`'s view adaptively: initial samples, map, additional samples,
    /// Ours' denoiser.
    pub fn render(&self, renderer: &Renderer<'_>) -> Result<AdaptiveRender> {
        let t = Instant::now();
        let initial = renderer.render_uniform(self.budget.initial_spp)?;
        let render_initial = t.elapsed().as_secs_f64();
        let t = Instant::now();
        // Models::sampling_map_of checks the buffers (size, NaN/Inf) itself
        let additional = self.models.sampling_map_of(&initial, &self.budget)?;
        let map = t.elapsed().as_secs_f64();
        let mut out = complete(renderer, self.models, Method::Ours, initial, additional)?;
        out.times.render_initial = render_initial;
        out.times.map = map;
        Ok(out)
    }
}

/// Finishes an adaptive render from its initial samples and a map of additional samples
/// (any method's): renders them, builds the denoiser input and denoises it with `method`'s
/// denoiser. Times the two phases it runs (the others are left 0).
pub fn complete(
    renderer: &Renderer<'_>,
    models: &Models,
    method: Method,
    initial: RenderBuffers,
    additional: Vec<u32>,
) -> Result<AdaptiveRender> {
    let mut times = PhaseTimes::default();
    let t = Instant::now();
    let mut buffers = initial;
    renderer.render_more(&mut buffers, &additional)?;
    times.render_adaptive = t.elapsed().as_secs_f64();
    // Models::denoise_buffers checks the buffers (NaN/Inf, pixels without samples) itself;
    // the denoiser's time includes making its input from the sums
    let t = Instant::now();
    let denoised = models.denoise_buffers(method, &buffers)?;
    times.denoise = t.elapsed().as_secs_f64();
    Ok(AdaptiveRender { additional, buffers, denoised, times })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn models() -> Models {
        let dir = std::env::temp_dir().join(format!("dasr-adaptive-{}", std::process::id()));
        Models::write_untrained(&dir, 2).unwrap();
        let m = Models::load(&dir).unwrap();
        std::fs::remove_dir_all(&dir).unwrap();
        m
    }

    #[test]
    fn bad_buffers_are_typed_errors_naming_them_never_panics() {
        let models = models();
        let (w, h) = (9u32, 7u32);
        let m = (w * h) as usize;
        let mut input = PlanarImage::zeros(w, h);
        input.data.iter_mut().enumerate().for_each(|(i, v)| *v = (i % 5) as f32 * 0.2);
        assert_eq!(models.sampling_map(&input, &Budget::default()).unwrap().iter().sum::<u32>(), 3 * m as u32);
        let spp = vec![4u32; m];
        models.denoise(&input, &spp, None).unwrap();
        // NaN in the albedo
        let mut nan = input.clone();
        nan.data[4 * m + 10] = f32::NAN;
        for e in
            [models.sampling_map(&nan, &Budget::default()).unwrap_err(), models.denoise(&nan, &spp, None).unwrap_err()]
        {
            assert!(matches!(e, DasrError::NonFinite { channel: 4, x: 1, y: 1, .. }), "{e}");
            assert!(e.to_string().contains("albedo.G"), "{e}");
        }
        // wrong sizes: the input, the counts, the emission; a pixel without samples
        let short = PlanarImage { data: input.data[1..].to_vec(), ..input.clone() };
        assert!(matches!(models.sampling_map(&short, &Budget::default()), Err(DasrError::Shape(_))));
        let e = models.denoise(&input, &spp[1..], None).unwrap_err().to_string();
        assert!(e.contains("62 sample counts"), "{e}");
        let e = models.denoise(&input, &spp, Some(&[1.0; 5])).unwrap_err().to_string();
        assert!(e.contains("5 emission values"), "{e}");
        let mut zero = spp.clone();
        zero[3] = 0;
        let e = models.denoise(&input, &zero, None).unwrap_err().to_string();
        assert!(e.contains("pixel (3, 0) has no samples"), "{e}");
        let e = models.denoise(&input, &spp, Some(&vec![f32::INFINITY; 3 * m])).unwrap_err().to_string();
        assert!(e.contains("emission"), "{e}");
        // a budget below 2 spp
        assert!(Budget::total(1).unwrap_err().to_string().contains("at least 2"));
    }

    #[test]
    fn the_map_of_a_renders_sums_is_the_map_of_its_input_image_bit_for_bit() {
        use dasr_render::{showcase, PreparedScene, RenderSettings};
        let scene = PreparedScene::new(&showcase::cornell_box()).unwrap();
        // odd sizes: partial blocks at the right and bottom edges
        let mut b = Renderer::new(&scene, RenderSettings::new(37, 23).seed(5)).render_uniform(1).unwrap();
        let budget = Budget::default();
        let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../models/default");
        let base = Models::load(&dir).unwrap();
        for (scale, tiling) in
            [(1, crate::Tiling::NONE), (2, crate::Tiling::NONE), (3, crate::Tiling { core: 8, overlap: 4 })]
        {
            let mut m = base.clone().with_tiling(tiling);
            m.sampling_map = m.sampling_map.with_scale(scale).unwrap();
            let want = m.sampling_map(&PlanarImage::from_buffers(&b), &budget).unwrap();
            assert_eq!(m.sampling_map_of(&b, &budget).unwrap(), want, "scale {scale}");
            assert!(want.iter().any(|&a| a != 3), "a map that varies");
        }
        // a non-finite sum: the error the image's check gives, naming the buffer and pixel
        b.normal_sum[2 * 37 + 4][1] = f32::INFINITY;
        let want = base.sampling_map(&PlanarImage::from_buffers(&b), &budget).unwrap_err();
        let got = base.sampling_map_of(&b, &budget).unwrap_err();
        assert!(matches!(got, DasrError::NonFinite { channel: 7, x: 4, y: 2, .. }), "{got}");
        assert_eq!(got.to_string(), want.to_string());
    }

    #[test]
    fn a_renders_tiles_read_from_its_sums_denoise_bit_for_bit_as_its_input_image() {
        use crate::self_ensemble::{EmissionHandling, InferenceConfig, SelfEnsemble};
        use dasr_render::{showcase, PreparedScene, RenderSettings};
        let scene = PreparedScene::new(&showcase::cornell_box()).unwrap();
        let mut b = Renderer::new(&scene, RenderSettings::new(41, 30).seed(3)).render_uniform(2).unwrap();
        let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../models/default");
        for emission in [EmissionHandling::FilteredApart, EmissionHandling::Filtered] {
            let inference =
                InferenceConfig { self_ensemble: SelfEnsemble::None, emission, ..InferenceConfig::default() };
            let m = Models::load(&dir).unwrap().with_tiling(crate::Tiling { core: 16, overlap: 6 });
            let m = m.with_inference(inference).unwrap();
            let want =
                m.denoise_as(Method::Ours, &PlanarImage::from_buffers(&b), &b.spp, Some(&emission_planes(&b))).unwrap();
            assert_eq!(m.denoise_buffers(Method::Ours, &b).unwrap(), want, "{emission:?}");
        }
        // the same checks as the image's
        let m = Models::load(&dir).unwrap();
        b.spp[5] = 0;
        assert!(m.denoise_buffers(Method::Ours, &b).unwrap_err().to_string().contains("pixel (5, 0) has no samples"));
        b.spp[5] = 2;
        b.emission_sum[41 + 2][2] = f32::NAN;
        let e = m.denoise_buffers(Method::Ours, &b).unwrap_err();
        assert!(matches!(e, DasrError::NonFinite { channel: 2, x: 2, y: 1, .. }), "{e}");
    }
}
