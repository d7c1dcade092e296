//! The methods of Table 1, each run end to end with the real renderer: render the initial
//! uniform samples with auxiliary buffers, make the method's sampling map (network,
//! variance, SURE or uniform), render the additional samples where it says, build the
//! denoiser input from the combined buffers and denoise it with that method's denoiser.
//! Also the equal-quality (EQ) uniform search and the batched convergence run of Fig. 10.

use std::time::Instant;

use dasr_baselines::{InitialRender, SamplingStrategy, SureConfig, VarianceConfig};
use dasr_render::{RenderBuffers, Renderer};
use dasr_simulator::PlanarImage;
use serde::{Deserialize, Serialize};

use dasr::{Models, RgbImage};

use crate::error::{EvalError, Result};
use crate::metrics::rmse;

pub use dasr::Method;

/// How a method is run.
#[derive(Clone, Debug, PartialEq)]
pub struct MethodConfig {
    /// Uniform spp of the initial render (the paper: 1; Table 2 also 2 and 3).
    pub initial_spp: u32,
    /// Additional spp on average (the paper: 3, so 4 in all).
    pub additional_spp: u32,
    /// Optional per-pixel cap on additional samples.
    pub cap: Option<u32>,
    /// Parameters of the variance baseline.
    pub variance: VarianceConfig,
    /// Parameters of the SURE baseline.
    pub sure: SureConfig,
}

impl Default for MethodConfig {
    fn default() -> Self {
        MethodConfig {
            initial_spp: 1,
            additional_spp: 3,
            cap: None,
            variance: VarianceConfig::default(),
            sure: SureConfig::default(),
        }
    }
}

pub use dasr::PhaseTimes;

/// The initial uniform render, shared by every method of a view.
#[derive(Clone, Debug)]
pub struct InitialSamples {
    /// Its buffers (sums over samples, with auxiliary features).
    pub buffers: RenderBuffers,
    /// Its wall time in seconds.
    pub seconds: f64,
}

/// Renders `spp` uniform samples per pixel.
pub fn render_initial(renderer: &Renderer<'_>, spp: u32) -> Result<InitialSamples> {
    let t = Instant::now();
    let buffers = renderer.render_uniform(spp)?;
    Ok(InitialSamples { buffers, seconds: t.elapsed().as_secs_f64() })
}

/// What one method produced on one view.
#[derive(Clone, Debug)]
pub struct MethodOutput {
    /// The method.
    pub method: Method,
    /// Additional samples per pixel (row-major); the initial ones are not counted.
    pub additional: Vec<u32>,
    /// The combined render before denoising (mean colour over initial + additional).
    pub noisy: RgbImage,
    /// The denoiser's input: the combined buffers' means.
    pub input: PlanarImage,
    /// The combined render (initial + additional samples), every buffer.
    pub buffers: RenderBuffers,
    /// The denoised image.
    pub denoised: RgbImage,
    /// Wall time per phase.
    pub times: PhaseTimes,
}

impl MethodOutput {
    /// Average samples per pixel in all (initial + additional).
    pub fn mean_spp(&self, initial_spp: u32) -> f64 {
        initial_spp as f64
            + self.additional.iter().map(|&s| s as f64).sum::<f64>() / self.additional.len().max(1) as f64
    }
}

/// The map of additional samples `method` asks for after the initial render.
pub fn sampling_map(models: &Models, method: Method, initial: &RenderBuffers, cfg: &MethodConfig) -> Result<Vec<u32>> {
    Ok(match method {
        Method::Ours => {
            let budget =
                dasr::Budget { initial_spp: cfg.initial_spp, additional_spp: cfg.additional_spp, cap: cfg.cap };
            models.sampling_map_of(initial, &budget)?
        }
        Method::Uniform => {
            SamplingStrategy::Uniform.map(&InitialRender::from_buffers(initial)?, cfg.additional_spp, cfg.cap)?
        }
        Method::Variance => SamplingStrategy::Variance(cfg.variance).map(
            &InitialRender::from_buffers(initial)?,
            cfg.additional_spp,
            cfg.cap,
        )?,
        Method::Sure => SamplingStrategy::Sure(cfg.sure.clone()).map(
            &InitialRender::from_buffers(initial)?,
            cfg.additional_spp,
            cfg.cap,
        )?,
    })
}

/// The 11-channel denoiser input of a render, refusing NaN or Inf.
pub fn denoiser_input(buffers: &RenderBuffers, what: &str) -> Result<PlanarImage> {
    Ok(dasr::network_input(buffers, what)?)
}

/// Runs one method end to end from a shared initial render: map, additional samples with
/// the real renderer (`render_more` continues each pixel's sample sequence), denoiser
/// ([`dasr::complete`], the library's own path).
pub fn run_method(
    renderer: &Renderer<'_>,
    models: &Models,
    method: Method,
    initial: &InitialSamples,
    cfg: &MethodConfig,
) -> Result<MethodOutput> {
    let t = Instant::now();
    let additional = sampling_map(models, method, &initial.buffers, cfg)?;
    let map = t.elapsed().as_secs_f64();
    let out = dasr::complete(renderer, models, method, initial.buffers.clone(), additional)?;
    let times = PhaseTimes { render_initial: initial.seconds, map, ..out.times };
    let (noisy, input) = (out.noisy(), out.input());
    Ok(MethodOutput {
        method,
        additional: out.additional,
        noisy,
        input,
        buffers: out.buffers,
        denoised: out.denoised,
        times,
    })
}

/// The result of the equal-quality uniform search on one view.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct EqUniform {
    /// The rMSE to match (ours).
    pub target: f64,
    /// The smallest uniform spp whose denoised rMSE (uniform denoiser) is at most the
    /// target; `None` if even `max_spp` did not reach it.
    pub spp: Option<u32>,
    /// The spp the search stopped at (the answer, or `max_spp`).
    pub stopped_at: u32,
    /// The rMSE at `stopped_at`.
    pub rmse: f64,
    /// Every (spp, rMSE) tried.
    pub evaluations: Vec<(u32, f64)>,
}

/// EQ uniform: renders 1, 2, 3, … uniform spp (each step adds one sample per pixel to the
/// previous render), denoises each with the uniform denoiser and stops at the first whose
/// rMSE against `reference` is at most `target`, or at `max_spp`. Returns the search and
/// the denoised image where it stopped.
pub fn eq_uniform(
    renderer: &Renderer<'_>,
    models: &Models,
    reference: &RgbImage,
    target: f64,
    max_spp: u32,
) -> Result<(EqUniform, RgbImage)> {
    let mut failure: Option<EvalError> = None;
    let mut last: Option<RgbImage> = None;
    let denoiser = models.denoiser(Method::Uniform);
    let (eq, _) = dasr_baselines::equal_quality_uniform(renderer, target, max_spp.max(1), |buffers| {
        if failure.is_some() {
            return f64::INFINITY;
        }
        let result = denoiser_input(buffers, "EQ uniform render")
            .and_then(|input| {
                Ok(denoiser.denoise_with_emission(&input, &buffers.spp, Some(&dasr::emission_planes(buffers)))?)
            })
            .and_then(|img| Ok((rmse(&img, reference)?, img)));
        match result {
            Ok((e, img)) => {
                last = Some(img);
                e
            }
            Err(e) => {
                failure = Some(e);
                f64::INFINITY
            }
        }
    })?;
    if let Some(e) = failure {
        return Err(e);
    }
    let &(stopped_at, rmse) = eq.evaluations.last().expect("max_spp >= 1 evaluates at least once");
    let image = last.expect("at least one evaluation");
    Ok((EqUniform { target, spp: eq.spp, stopped_at, rmse, evaluations: eq.evaluations }, image))
}

/// One step of the convergence run of Fig. 10.
#[derive(Clone, Debug)]
pub struct BatchStep {
    /// Batches combined so far.
    pub batches: u32,
    /// Average spp of the combined render.
    pub mean_spp: f64,
    /// The denoised combined render.
    pub denoised: RgbImage,
}

/// Fig. 10: `batches` rounds of (initial spp + `method`'s map + additional samples), each
/// round with its own seed (`seed_of(round)`, independent samples), combined by adding the
/// buffers, and the combination denoised after every round with `method`'s denoiser.
pub fn run_batches(
    prepared: &dasr_render::PreparedScene,
    settings: dasr_render::RenderSettings,
    seed_of: impl Fn(u32) -> u64,
    models: &Models,
    method: Method,
    cfg: &MethodConfig,
    batches: u32,
) -> Result<Vec<BatchStep>> {
    let mut combined = RenderBuffers::new(settings.width, settings.height);
    let mut steps = Vec::new();
    for b in 0..batches {
        let mut s = settings;
        s.seed = seed_of(b);
        let renderer = Renderer::new(prepared, s);
        let initial = renderer.render_uniform(cfg.initial_spp)?;
        let additional = sampling_map(models, method, &initial, cfg)?;
        let mut buffers = initial;
        renderer.render_more(&mut buffers, &additional)?;
        combined.accumulate(&buffers)?;
        let input = denoiser_input(&combined, "combined batches")?;
        let denoised = models.denoise_as(method, &input, &combined.spp, Some(&dasr::emission_planes(&combined)))?;
        let mean_spp = combined.spp.iter().map(|&s| s as f64).sum::<f64>() / combined.len().max(1) as f64;
        steps.push(BatchStep { batches: b + 1, mean_spp, denoised });
    }
    Ok(steps)
}

#[cfg(test)]
mod tests {
    use super::*;
    use dasr_render::{showcase, PreparedScene, RenderSettings};

    fn models(name: &str) -> (Models, std::path::PathBuf) {
        let dir = std::env::temp_dir().join(format!("dasr-eval-method-{}-{name}", std::process::id()));
        Models::write_untrained(&dir, 3).unwrap();
        (Models::load(&dir).unwrap(), dir)
    }

    #[test]
    fn every_method_spends_exactly_its_budget_with_the_real_renderer() {
        let (models, dir) = models("budget");
        let prepared = PreparedScene::new(&showcase::cornell_box()).unwrap();
        let renderer = Renderer::new(&prepared, RenderSettings::new(16, 12).max_depth(3).seed(11));
        let initial = render_initial(&renderer, 1).unwrap();
        let cfg = MethodConfig::default();
        for &m in Method::ALL {
            let out = run_method(&renderer, &models, m, &initial, &cfg).unwrap();
            assert_eq!(out.additional.iter().sum::<u32>(), 3 * 16 * 12, "{m:?}");
            assert_eq!(out.mean_spp(1), 4.0);
            assert_eq!((out.denoised.width, out.denoised.height), (16, 12));
            // The noisy image is the mean over exactly 1 + s(p) samples: rendering the same
            // counts in one go gives the same buffers.
            let counts: Vec<u32> = out.additional.iter().map(|s| s + 1).collect();
            let direct = renderer.render_counts(&counts).unwrap();
            assert_eq!(out.noisy, RgbImage::from_planar(&PlanarImage::from_buffers(&direct)), "{m:?}");
            if m == Method::Uniform {
                assert!(out.additional.iter().all(|&s| s == 3));
            }
        }
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn runs_are_identical_on_any_thread_count() {
        let (models, dir) = models("determinism");
        let prepared = PreparedScene::new(&showcase::cornell_box()).unwrap();
        let renderer = Renderer::new(&prepared, RenderSettings::new(20, 12).max_depth(3).seed(2));
        let cfg = MethodConfig::default();
        let run = |threads: usize| {
            let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
            pool.install(|| {
                let initial = render_initial(&renderer, 1).unwrap();
                [Method::Sure, Method::Ours, Method::Variance]
                    .map(|m| run_method(&renderer, &models, m, &initial, &cfg).unwrap())
                    .map(|o| (o.additional, o.denoised))
            })
        };
        let one = run(1);
        assert_eq!(run(3), one);
        assert_eq!(run(1), one);
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn eq_search_stops_at_the_first_spp_meeting_the_target() {
        let (models, dir) = models("eq");
        let prepared = PreparedScene::new(&showcase::cornell_box()).unwrap();
        let renderer = Renderer::new(&prepared, RenderSettings::new(12, 12).max_depth(3).seed(5));
        let reference = RgbImage::new(12, 12, vec![0.5; 3 * 144]).unwrap();
        // An unreachable target runs to the cap; a trivial one stops at 1 spp.
        let (eq, _) = eq_uniform(&renderer, &models, &reference, -1.0, 3).unwrap();
        assert_eq!((eq.spp, eq.stopped_at, eq.evaluations.len()), (None, 3, 3));
        let (eq, img) = eq_uniform(&renderer, &models, &reference, f64::MAX, 3).unwrap();
        assert_eq!((eq.spp, eq.stopped_at), (Some(1), 1));
        assert_eq!(eq.rmse, rmse(&img, &reference).unwrap());
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn batches_add_four_spp_each() {
        let (models, dir) = models("batches");
        let prepared = PreparedScene::new(&showcase::cornell_box()).unwrap();
        let steps = run_batches(
            &prepared,
            RenderSettings::new(12, 12).max_depth(3),
            |b| 100 + b as u64,
            &models,
            Method::Variance,
            &MethodConfig::default(),
            3,
        )
        .unwrap();
        let spp: Vec<f64> = steps.iter().map(|s| s.mean_spp).collect();
        assert_eq!(spp, vec![4.0, 8.0, 12.0]);
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
