//! The staged trainer (Sec. 5): six phases run in order, each resumable from the last
//! checkpoint.
//!
//! | phase                 | trains                 | inputs                                   | starts from            |
//! |-----------------------|------------------------|------------------------------------------|------------------------|
//! | `stage1-denoiser`     | denoiser               | random maps, 1/8 res, upsampled, avg 1+3 | fresh                  |
//! | `stage2-sampling-map` | sampling-map network   | its own maps, denoiser frozen            | fresh                  |
//! | `stage3-joint`        | both, alternating      | the sampling network's maps              | stages 1 and 2         |
//! | `baseline-uniform`    | denoiser               | uniform 1+3 spp                          | stage 1                |
//! | `baseline-variance`   | denoiser               | 4x4-patch variance maps                  | stage 1                |
//! | `baseline-sure`       | denoiser               | SURE maps                                | stage 1                |
//!
//! Stage 2 and the sampling-map half of stage 3 send the loss gradient through the frozen
//! (or current) denoiser, the renderer gradient (the simulator composes the image for the
//! map) and Eq. 1 to the sampling network. Every baseline denoiser gets as many updates
//! after stage 1 as the stage-3 denoiser, so each method is judged with a denoiser tuned
//! to its own inputs, trained equally long.
//!
//! Every random choice of step `i` of phase `k` comes from `step_rng(seed, k, i)`, and the
//! whole state (parameters, Adam moments, loss windows, history) is in the checkpoint, so
//! a run killed at any moment and resumed ends bit-identical to an uninterrupted one.
//! A step whose loss or gradient is not finite is logged and skipped (never applied);
//! twenty in a row stop the run with an error.

use std::path::{Path, PathBuf};
use std::time::Instant;

use rayon::prelude::*;

use dasr_baselines::{SamplingStrategy, SureConfig, VarianceConfig};
use dasr_nn::prelude::*;
use dasr_nn::sample_count::with_spp_channel;
use dasr_nn::CpuKernelDenoiser;
use dasr_nn::{
    warm_start_weights, CpuCascadeKernelDenoiser, CpuKernelSpp5Denoiser, CpuKernelSppDenoiser,
    CpuWideKernelSppDenoiser, NormalisationStatistics,
};
use dasr_simulator::{PowerOfTwoRenders, Region, RenderSimulator, CHANNELS};
use dfdx::prelude::*;

use crate::adam::{Adam, AdamConfig};
use crate::checkpoint::{self, LossRecord, NetworkState, PhaseResult, RunState, Selection};
use crate::curves;
use crate::data::{
    compose_batch, compose_denoiser_input, draw_patches, random_map, stage1_average, step_rng, whole_views,
    with_colour_permutations, with_validation_colours, Alternatives, Batch, DenoiserInput, PatchDraw, StrategyMaps,
    TrainRng,
};
use crate::error::{Result, TrainError};
use crate::profile::{ArchitectureChoice, MapObjective, SelectionMetric, Stage1ValidationMaps, TrainProfile};
use crate::selection::resolvable_gain;

/// The phases, in order.
pub const PHASES: [&str; 6] = [
    "stage1-denoiser",
    "stage2-sampling-map",
    "stage3-joint",
    "baseline-uniform",
    "baseline-variance",
    "baseline-sure",
];

/// Consecutive non-finite steps that stop a run.
pub const MAX_CONSECUTIVE_SKIPS: u32 = 20;

/// File name of the checkpoint in the run directory.
pub const CHECKPOINT: &str = "checkpoint.safetensors";

/// Where a run is at, for progress bars.
#[derive(Clone, Debug)]
pub struct Progress<'a> {
    /// Phase name.
    pub phase: &'a str,
    /// Iterations of the phase done.
    pub iteration: u64,
    /// Iterations of the phase.
    pub iterations: u64,
    /// Iterations of the whole run done (all phases).
    pub run_iteration: u64,
    /// Iterations of the whole run.
    pub run_iterations: u64,
    /// Loss of the last step, when it was finite.
    pub loss: Option<f64>,
}

/// How to run.
pub struct TrainOptions<'a> {
    /// Checkpoint, intermediate weights and loss curves go here.
    pub run_dir: PathBuf,
    /// Stop, as if killed, after this many steps of this call (the steps after the last
    /// checkpoint are lost, exactly as with a kill). For tests.
    pub stop_after: Option<u64>,
    /// Called after every step.
    pub progress: Option<&'a (dyn Fn(&Progress) + Sync)>,
    /// Keys of the datasets joined to the main one (`TrainProfile::extra_datasets`, in that
    /// order; empty without them). Recorded in the checkpoint and the manifests: a run is not
    /// resumed on other data.
    pub extra_dataset_keys: Vec<String>,
}

/// How a call to [`train`] ended.
#[derive(Clone, Debug, PartialEq)]
pub enum RunOutcome {
    /// Every phase is done.
    Finished(Vec<PhaseResult>),
    /// Stopped by [`TrainOptions::stop_after`].
    Stopped {
        /// The phase at the stop.
        phase: String,
        /// Its iteration.
        iteration: u64,
    },
}

/// Iterations of a phase of `profile`.
pub fn phase_iterations(profile: &TrainProfile, phase: &str) -> u64 {
    match phase {
        "stage1-denoiser" => profile.stage1_iterations,
        "stage2-sampling-map" => profile.stage2_iterations,
        "stage3-joint" => profile.stage3_iterations,
        _ => profile.baseline_iterations,
    }
}

/// The learning rate's factor at `iteration` of `phase`: stage 1's cosine from 1 down to
/// [`TrainProfile::stage1_lr_floor`] over the phase's iterations, stage 2's down to
/// [`TrainProfile::stage2_lr_floor`], 1 elsewhere.
pub fn phase_lr_scale(profile: &TrainProfile, phase: Option<&str>, iteration: u64) -> f64 {
    let floor = match phase {
        Some("stage1-denoiser") => profile.stage1_lr_floor,
        Some("stage2-sampling-map") => profile.stage2_lr_floor,
        _ => None,
    };
    phase.zip(floor).map_or(1.0, |(p, f)| crate::adam::cosine_factor(iteration, phase_iterations(profile, p), f))
}

/// The weight of the relative MSE in a denoiser update at `iteration` of `phase`:
/// [`TrainProfile::relative_mse_weight`], but 0 in stage 1 before
/// [`TrainProfile::stage1_relative_mse_from`].
pub fn relative_mse_weight_at(profile: &TrainProfile, phase: Option<&str>, iteration: u64) -> f64 {
    if phase == Some("stage1-denoiser") && iteration < profile.stage1_relative_mse_from {
        0.0
    } else {
        profile.relative_mse_weight
    }
}

/// The loss and gradient of a batch of `n` patches as the mean of each patch's own
/// (`patch(i)`: one forward and backward pass), the patches side by side on the thread
/// pool. Exact when the loss is a mean over equally many elements per patch and nothing in
/// the networks couples a batch's images; summed in the patches' order, so the same on any
/// thread count.
fn mean_over_patches(
    n: usize,
    params: usize,
    patch: impl Fn(usize) -> Result<(f64, Vec<f32>)> + Sync + Send,
) -> Result<(f64, Vec<f32>)> {
    let per_patch: Vec<Result<(f64, Vec<f32>)>> = (0..n).into_par_iter().map(patch).collect();
    let (mut value, mut g) = (0.0, vec![0.0f32; params]);
    for r in per_patch {
        let (v, gi) = r?;
        if gi.len() != params {
            return Err(TrainError::Config(format!(
                "a patch's gradient has {} values, the network {params}",
                gi.len()
            )));
        }
        value += v;
        g.iter_mut().zip(&gi).for_each(|(a, b)| *a += b);
    }
    let scale = 1.0 / n.max(1) as f32;
    g.iter_mut().for_each(|a| *a *= scale);
    Ok((value / n.max(1) as f64, g))
}

/// The baseline strategy of a `baseline-*` phase.
pub fn baseline_strategy(phase: &str) -> Option<SamplingStrategy> {
    match phase {
        "baseline-uniform" => Some(SamplingStrategy::Uniform),
        "baseline-variance" => Some(SamplingStrategy::Variance(VarianceConfig::default())),
        "baseline-sure" => Some(SamplingStrategy::Sure(SureConfig::default())),
        _ => None,
    }
}

/// Input normalisation from the training views' initial renders (level 0, alternative 0).
pub fn normalisation_of(views: &[PowerOfTwoRenders]) -> Result<InputNormalisation> {
    let mut stats = NormalisationStatistics::default();
    for v in views {
        let img = RenderSimulator::new(v).initial(Region::full(v.manifest.width, v.manifest.height), 0)?;
        stats.add(&img.data, 1, img.height as usize, img.width as usize)?;
    }
    Ok(stats.finish())
}

/// Trains every phase of `profile` not yet finished in `opts.run_dir`, resuming from its
/// checkpoint. `dataset_key` identifies the data; a run directory of another profile or
/// dataset is refused.
pub fn train(
    profile: &TrainProfile,
    train_views: &[PowerOfTwoRenders],
    validation_views: &[PowerOfTwoRenders],
    dataset_key: &str,
    opts: &TrainOptions,
) -> Result<RunOutcome> {
    profile.validate()?;
    // every phase's patches fit every training view, checked before any phase runs (stage 2's
    // would otherwise fail only after stage 1 and the baselines)
    for side in [Some(profile.patch), profile.stage2_patch.map(|(side, _)| side)].into_iter().flatten() {
        train_views.iter().try_for_each(|v| crate::data::patch_fits(v, side))?;
    }
    macro_rules! run {
        ($sa:ty, $da:ty) => {
            Run::<$sa, $da>::start(profile, train_views, validation_views, dataset_key, opts)?.run()
        };
    }
    match profile.architecture {
        ArchitectureChoice::Cpu => run!(CpuSamplingMap, CpuDenoiser),
        ArchitectureChoice::CpuKernel => run!(CpuSamplingMap, CpuKernelDenoiser),
        ArchitectureChoice::CpuKernelCascade => run!(CpuSamplingMap, CpuCascadeKernelDenoiser),
        ArchitectureChoice::CpuKernelSpp => run!(CpuSamplingMap, CpuKernelSppDenoiser),
        ArchitectureChoice::CpuWideKernelSpp => run!(CpuSamplingMap, CpuWideKernelSppDenoiser),
        ArchitectureChoice::CpuKernelSpp5 => run!(CpuSamplingMap, CpuKernelSpp5Denoiser),
        ArchitectureChoice::Paper => run!(PaperSamplingMap, PaperDenoiser),
    }
}

/// The run directory's state, if it has a checkpoint.
pub fn run_state(run_dir: &Path) -> Result<Option<RunState>> {
    let p = run_dir.join(CHECKPOINT);
    if !p.exists() {
        return Ok(None);
    }
    Ok(Some(checkpoint::load(&p)?.0))
}

struct Run<'a, SA: Architecture, DA: Architecture> {
    profile: TrainProfile,
    train: &'a [PowerOfTwoRenders],
    val: &'a [PowerOfTwoRenders],
    dev: Cpu,
    state: RunState,
    nets: Vec<NetworkState>,
    opts: &'a TrainOptions<'a>,
    cap: u32,
    steps_this_call: u64,
    /// The checkpoint was made under other iteration counts or cadence than `profile`, or
    /// before it recorded its extra datasets' keys: saved again at once.
    profile_adopted: bool,
    _arch: std::marker::PhantomData<(SA, DA)>,
}

/// Prefix of the checkpoint's copies of a phase's best networks.
const BEST: &str = "best-";

/// Every phase ends with the networks of its best validation loss: the renderer gradient
/// can lead the sampler past the optimum (see `TrainProfile::logit_penalty`), and the
/// fine-tuned denoisers' validation loss moves by several per cent between checks. The
/// baseline denoisers are selected the same way as the stage-3 pair, so no method gets a
/// selection the others do not. Stage 1 selects too, at its validation checks: the first
/// kernel-predicting run's validation loss went from 0.0576 at iteration 9 000 to 0.248 at
/// 9 500 after a loss spike and ended at 0.119, and it exported the damaged last weights.
/// This is how often a phase validates for its selection: stage 1 at its validation checks (its
/// loss moves slowly, and a check costs about as much as ten steps), the others every
/// `selection_every` iterations.
fn selection_cadence(profile: &TrainProfile, phase: &str) -> u64 {
    if phase == "stage1-denoiser" {
        profile.validation_every
    } else {
        profile.selection_every
    }
}

/// The additional samples stage 1 validates its denoiser with, one map per validation view
/// (`TrainProfile::stage1_validation_maps`): random maps from a fixed seed, or
/// `average_additional` everywhere.
fn stage1_validation_maps(p: &TrainProfile, n: usize, w: usize, h: usize, cap: u32) -> Result<Vec<Vec<u32>>> {
    match p.stage1_validation_maps {
        // a whole number (TrainProfile::validate)
        Stage1ValidationMaps::Uniform => Ok(vec![vec![p.average_additional as u32; w * h]; n]),
        Stage1ValidationMaps::RandomMaps => {
            let mut rng = step_rng(p.seed, 1000, 0);
            (0..n).map(|_| random_map(&mut rng, w, h, p.random_map_downscale, p.average_additional, cap)).collect()
        }
    }
}

/// One validation of a phase's networks.
#[derive(Clone, Debug)]
struct Validation {
    /// The training loss.
    loss: f64,
    /// The mean relative MSE of the linear denoised images.
    rmse: f64,
    /// The relative MSE of each validation view.
    per_view_rmse: Vec<f64>,
}

/// ε of the relative MSE, as in `dasr_eval::metrics::rmse`.
const RMSE_EPSILON: f64 = 0.01;

/// The mean over values of `(x − y)² / (y² + ε)` for log(1 + x) predictions `log_prediction`
/// and linear references `reference` (the paper's rMSE; equal-sized views, so the mean over
/// all values is the mean of the per-view rMSEs). The loss's term
/// (`dasr_nn::loss::relative_mse_and_gradient`) is the same metric against the log-space
/// training target; this one reads the linear reference and rounds as every recorded
/// validation did, so selections stay comparable across runs.
fn relative_mse(log_prediction: &[f32], reference: &[f32]) -> f64 {
    let sum: f64 = log_prediction
        .iter()
        .zip(reference)
        .map(|(&p, &r)| {
            let (x, y) = (p.exp_m1().max(0.0) as f64, r as f64);
            (x - y) * (x - y) / (y * y + RMSE_EPSILON)
        })
        .sum();
    sum / log_prediction.len().max(1) as f64
}

/// The validation view with the largest rMSE and its share of the per-view sum (a
/// validation spike made by one view reads as a share near 100 %).
fn worst_view(per_view: &[f64]) -> (usize, f64) {
    let sum: f64 = per_view.iter().sum();
    let (i, w) = per_view.iter().enumerate().fold((0, 0.0), |b, (i, &r)| if r > b.1 { (i, r) } else { b });
    (i, if sum > 0.0 { w / sum } else { 0.0 })
}

fn finite(v: &[f32]) -> bool {
    v.iter().all(|x| x.is_finite())
}

impl<'a, SA: Architecture, DA: Architecture> Run<'a, SA, DA> {
    /// Whether the denoiser takes the per-pixel sample count (`dasr_nn::sample_count`).
    const SPP: bool = DA::IN > CHANNELS;

    fn start(
        profile: &TrainProfile,
        train: &'a [PowerOfTwoRenders],
        val: &'a [PowerOfTwoRenders],
        dataset_key: &str,
        opts: &'a TrainOptions<'a>,
    ) -> Result<Self> {
        if train.is_empty() || val.is_empty() {
            return Err(TrainError::Config(format!(
                "training needs training and validation views ({} and {} given)",
                train.len(),
                val.len()
            )));
        }
        if profile.emission_kept_out() {
            if let Some(v) = train.iter().chain(val).find(|v| v.emission.is_none()) {
                return Err(TrainError::Config(format!(
                    "training profile `{}` keeps the emission out of what its denoisers filter, but view {} stores \
                     no emission (rendered before stores held it): delete its dataset's directory and build it again \
                     with `cargo xtask dataset`",
                    profile.name, v.manifest.view
                )));
            }
        }
        let cap = train.iter().chain(val).map(|v| v.manifest.layout.capacity()).min().unwrap_or(0);
        if (cap as f64) < profile.average_additional {
            return Err(TrainError::Config(format!(
                "the stores hold at most {cap} additional samples per pixel, fewer than the average {}",
                profile.average_additional
            )));
        }
        let path = opts.run_dir.join(CHECKPOINT);
        let mut adopted = false;
        let (state, nets) = if path.exists() {
            let (mut state, nets) = checkpoint::load(&path)?;
            if !state.profile.same_run(profile) {
                return Err(TrainError::Checkpoint {
                    path,
                    message: format!(
                        "this run was started with {}, which computes another run than {} (they differ in {}); use \
                         another run directory or delete it",
                        if state.profile.name == profile.name {
                            format!("other settings of the training profile `{}`", profile.name)
                        } else {
                            format!("the training profile `{}`", state.profile.name)
                        },
                        if state.profile.name == profile.name {
                            "these".to_string()
                        } else {
                            format!("`{}`", profile.name)
                        },
                        state.profile.differing_fields(profile).join(", ")
                    ),
                });
            }
            if state.dataset_key != dataset_key {
                return Err(TrainError::Checkpoint {
                    path,
                    message: format!(
                        "this run trains on dataset `{}`, not `{dataset_key}`; use another run directory",
                        state.dataset_key
                    ),
                });
            }
            if state.extra_dataset_keys != opts.extra_dataset_keys {
                if state.extra_dataset_keys.is_empty()
                    && state.profile.extra_datasets.len() == opts.extra_dataset_keys.len()
                {
                    // begun before the keys were recorded: record the data it resumes on
                    tracing::warn!(
                        "{}: the run did not record its extra datasets' keys; recording {:?}",
                        path.display(),
                        opts.extra_dataset_keys
                    );
                    state.extra_dataset_keys = opts.extra_dataset_keys.clone();
                    adopted = true;
                } else {
                    return Err(TrainError::Checkpoint {
                        path,
                        message: format!(
                            "this run trains on extra datasets {:?}, not {:?}; use another run directory",
                            state.extra_dataset_keys, opts.extra_dataset_keys
                        ),
                    });
                }
            }
            if state.profile != *profile {
                tracing::info!("resuming with new iteration counts or cadence: {profile:?}");
                state.profile = profile.clone();
                adopted = true;
            }
            tracing::info!(
                "resuming {} at {} iteration {}",
                opts.run_dir.display(),
                state.phase.as_deref().unwrap_or("the next phase"),
                state.iteration
            );
            (state, nets)
        } else {
            let mut normalisation = match &profile.warm_start {
                // the warm-started weights expect the inputs standardised as they were trained
                Some(f) => warm_start_weights::<DA>(Path::new(f), &Cpu::default())?.1.normalisation,
                None => normalisation_of(train)?,
            };
            // the encodings are the profile's (a warm start may change them: stage 1 adapts)
            normalisation.depth = profile.depth_encoding;
            normalisation.colour = profile.colour_encoding;
            tracing::info!("new run in {}; input normalisation {normalisation:?}", opts.run_dir.display());
            let state = RunState {
                profile: profile.clone(),
                dataset_key: dataset_key.to_string(),
                extra_dataset_keys: opts.extra_dataset_keys.clone(),
                normalisation,
                finished: Vec::new(),
                phase: None,
                iteration: 0,
                window: (0.0, 0),
                skipped: 0,
                consecutive_skips: 0,
                phase_seconds: 0.0,
                elapsed_seconds: 0.0,
                adam_steps: Default::default(),
                history: Vec::new(),
                last_validation: None,
                best: None,
                start_views: Vec::new(),
            };
            (state, Vec::new())
        };
        Ok(Run {
            profile: profile.clone(),
            train,
            val,
            dev: Cpu::default(),
            state,
            nets,
            opts,
            cap,
            steps_this_call: 0,
            profile_adopted: adopted,
            _arch: std::marker::PhantomData,
        })
    }

    fn file(&self, name: &str) -> PathBuf {
        self.opts.run_dir.join(format!("{name}.safetensors"))
    }

    /// Eq. 1 without a cap, as at test time. (With the store's capacity as a cap, the
    /// exact gradient is zero on capped pixels, nothing pulls their logits back, and the
    /// first shipped run's network collapsed to a map that gives every sample to one
    /// pixel. Counts above the capacity are composed with the excess taken as converged.)
    fn map_config(&self) -> SamplingMapConfig {
        SamplingMapConfig { average_samples: self.profile.average_additional, cap: None }
    }

    fn adam(&self, n: usize) -> Adam {
        Adam::new(n, AdamConfig::with_lr(self.profile.learning_rate))
    }

    /// The denoiser's optimiser after stage 1 (stage 3 and the baseline denoisers).
    fn finetune_adam(&self, n: usize) -> Adam {
        Adam::new(n, AdamConfig::with_lr(self.profile.finetune_learning_rate))
    }

    fn sampler_adam(&self, n: usize) -> Adam {
        Adam::new(n, AdamConfig::with_lr(self.profile.sampler_learning_rate))
    }

    fn run_iterations(&self) -> u64 {
        PHASES.iter().map(|p| phase_iterations(&self.profile, p)).sum()
    }

    fn done_iterations(&self) -> u64 {
        let done: u64 = self.state.finished.iter().map(|r| r.iterations).sum();
        done + self.state.iteration
    }

    fn run(mut self) -> Result<RunOutcome> {
        std::fs::create_dir_all(&self.opts.run_dir).map_err(crate::error::io(&self.opts.run_dir))?;
        // what a killed process was writing: each atomic write clears its own target's, but a
        // run killed during its last write of a file (losses.png at the end) may not write it again
        dasr_io::remove_stale_temporaries(&self.opts.run_dir)?;
        if self.profile_adopted {
            // recorded now, so that an export of a run with nothing left to do names the
            // counts it was last run with
            self.save_checkpoint()?;
        }
        if self.profile.stage2_denoiser.is_some()
            && !self.state.finished.iter().any(|r| r.phase == "stage2-sampling-map")
        {
            self.stage2_denoiser()?; // a missing or mismatched file fails now, not after stage 1
        }
        for (k, phase) in PHASES.iter().enumerate() {
            if self.state.finished.iter().any(|r| r.phase == *phase) {
                continue;
            }
            if self.state.phase.as_deref() != Some(*phase) {
                self.begin_phase(phase)?;
            }
            if let Some(stop) = self.run_phase(k as u64, phase)? {
                return Ok(stop);
            }
        }
        // The curves are the checkpoint's history drawn again: a run killed between its last
        // checkpoint and its curves (or during their last write) resumes with nothing left to
        // train, and its curves must still be the finished run's.
        curves::write(&self.opts.run_dir, &self.state.history)?;
        Ok(RunOutcome::Finished(self.state.finished.clone()))
    }

    fn denoiser_from(&self, values: Vec<f32>) -> Result<Denoiser<DA>> {
        Ok(Denoiser {
            unet: UNet::from_params(&self.dev, values)?,
            normalisation: self.state.normalisation.clone(),
            emission_apart: self.profile.inference.emission == dasr::EmissionHandling::FilteredApart,
        })
    }

    fn sampler_from(&self, values: Vec<f32>) -> Result<SamplingMapNetwork<SA>> {
        Ok(SamplingMapNetwork {
            unet: UNet::from_params(&self.dev, values)?,
            normalisation: self.state.normalisation.clone(),
        })
    }

    fn load_denoiser(&self, name: &str) -> Result<Vec<f32>> {
        Ok(Denoiser::<DA>::load(&self.file(name), &self.dev)?.0.unet.params.as_vec())
    }

    /// The denoiser stage 2 holds frozen: the profile's `stage2_denoiser` file, which must
    /// standardise its inputs as this run does, else this run's stage-1 denoiser.
    fn stage2_denoiser(&self) -> Result<Vec<f32>> {
        let Some(f) = &self.profile.stage2_denoiser else { return self.load_denoiser("stage1-denoiser") };
        let (d, _) = Denoiser::<DA>::load(Path::new(f), &self.dev)
            .map_err(|e| TrainError::Config(format!("stage2_denoiser {f}: {e}")))?;
        if d.normalisation != self.state.normalisation {
            return Err(TrainError::Config(format!(
                "stage2_denoiser {f} standardises its inputs as {:?}, this run ({}) as {:?}",
                d.normalisation,
                self.opts.run_dir.display(),
                self.state.normalisation
            )));
        }
        Ok(d.unet.params.as_vec())
    }

    fn load_sampler(&self, name: &str) -> Result<Vec<f32>> {
        Ok(SamplingMapNetwork::<SA>::load(&self.file(name), &self.dev)?.0.unet.params.as_vec())
    }

    /// Sets up the live networks of a phase that has not started.
    fn begin_phase(&mut self, phase: &str) -> Result<()> {
        let seed = self.profile.seed;
        let fresh_d = || -> Result<Vec<f32>> {
            Ok(match &self.profile.warm_start {
                Some(f) => {
                    let (unet, meta) = warm_start_weights::<DA>(Path::new(f), &self.dev)?;
                    tracing::info!("stage 1 starts from {f} (`{}`)", meta.architecture);
                    unet.params.as_vec()
                }
                None => UNet::<DA>::new(&self.dev, seed ^ 0xD1)?.params.as_vec(),
            })
        };
        // The sampling network starts as the uniform sampler: its output convolution is
        // zero, so every logit is equal and Eq. 1 gives the uniform map. (From a random
        // output layer the first maps are far from uniform, and stage 2 started at a
        // higher loss than stage 1's random maps and did not recover in 500 iterations.)
        let fresh_s = || {
            UNet::<SA>::new(&self.dev, seed ^ 0x5A).map(|u| {
                let mut p = u.params.as_vec();
                let out = UNet::<SA>::layers().pop().expect("a U-Net has an output layer");
                p[out.weight_offset..out.weight_offset + out.weight_len()].fill(0.0);
                p[out.bias_offset..out.bias_offset + out.cout].fill(0.0);
                p
            })
        };
        let nd = UNet::<DA>::num_params();
        let ns = UNet::<SA>::num_params();
        let live = |name: &str, params: Vec<f32>, adam: Option<Adam>| NetworkState { name: name.into(), params, adam };
        self.nets = match phase {
            "stage1-denoiser" => vec![live("denoiser", fresh_d()?, Some(self.adam(nd)))],
            "stage2-sampling-map" => vec![
                live("denoiser", self.stage2_denoiser()?, None),
                live("sampling-map", fresh_s()?, Some(self.sampler_adam(ns))),
            ],
            "stage3-joint" => vec![
                live("denoiser", self.load_denoiser("stage1-denoiser")?, Some(self.finetune_adam(nd))),
                live("sampling-map", self.load_sampler("stage2-sampling-map")?, Some(self.sampler_adam(ns))),
            ],
            _ => vec![live("denoiser", self.load_denoiser("stage1-denoiser")?, Some(self.finetune_adam(nd)))],
        };
        self.state.phase = Some(phase.to_string());
        self.state.iteration = 0;
        self.state.window = (0.0, 0);
        self.state.skipped = 0;
        self.state.consecutive_skips = 0;
        self.state.phase_seconds = 0.0;
        self.state.last_validation = None;
        self.state.best = None;
        self.state.start_views.clear();
        tracing::info!("phase {phase}: {} iterations", phase_iterations(&self.profile, phase));
        Ok(())
    }

    fn net(&self, name: &str) -> usize {
        self.nets.iter().position(|n| n.name == name).expect("phase set up its networks")
    }

    fn save_checkpoint(&mut self) -> Result<()> {
        self.state.adam_steps =
            self.nets.iter().filter_map(|n| n.adam.as_ref().map(|a| (n.name.clone(), a.t))).collect();
        checkpoint::save(&self.opts.run_dir.join(CHECKPOINT), &self.state, &self.nets)?;
        curves::write(&self.opts.run_dir, &self.state.history)
    }

    fn run_phase(&mut self, k: u64, phase: &str) -> Result<Option<RunOutcome>> {
        let iterations = phase_iterations(&self.profile, phase);
        let strategy = baseline_strategy(phase);
        let maps = match &strategy {
            Some(s) => Some(StrategyMaps::new(self.train, s, self.profile.average_additional.round() as u32)?),
            None => None,
        };
        let val_maps = match &strategy {
            Some(s) => Some(StrategyMaps::new(self.val, s, self.profile.average_additional.round() as u32)?),
            None => None,
        };
        let record_every = (self.profile.validation_every / 10).max(1);
        if self.state.best.is_none() {
            // the phase's starting point is a candidate: selection never ends worse than it
            let t1 = Instant::now();
            let v = self.validate(phase, val_maps.as_ref())?;
            self.account(t1.elapsed().as_secs_f64());
            tracing::info!("{phase} start: validation loss {:.5}, rMSE {:.5}", v.loss, v.rmse);
            self.state.start_views = v.per_view_rmse.clone();
            self.keep_best(0, &v);
        }
        let frozen = self.profile.stage3_frozen_map;
        let network_of_step = |it: u64| match phase {
            "stage2-sampling-map" => "sampling-map",
            "stage3-joint" if it % 2 == 0 && !frozen => "sampling-map",
            _ => "denoiser",
        };
        while self.state.iteration < iterations {
            if self.opts.stop_after.is_some_and(|s| self.steps_this_call >= s) {
                return Ok(Some(RunOutcome::Stopped { phase: phase.into(), iteration: self.state.iteration }));
            }
            let it = self.state.iteration;
            let t0 = Instant::now();
            let mut rng = step_rng(self.profile.seed, k, it);
            let net = network_of_step(it);
            let loss = match (phase, net) {
                (_, "sampling-map") => self.sampler_step(&mut rng)?,
                ("stage1-denoiser", _) => {
                    let batch = self.draw(&mut rng)?;
                    let add = (0..batch.len())
                        .map(|_| self.stage1_map(&mut rng, batch.width, batch.height))
                        .collect::<Result<Vec<_>>>()?;
                    self.denoiser_step(&batch, &add, Alternatives::PerLevel)?
                }
                ("stage3-joint", _) => {
                    let batch = self.draw(&mut rng)?;
                    let s = self.sampler_from(self.nets[self.net("sampling-map")].params.clone())?;
                    let add = self.network_maps(&s, &batch)?;
                    // a fixed map is fine-tuned on as the baselines' are
                    let alternatives = if frozen && self.profile.baseline_pixel_alternatives {
                        Alternatives::PerPixel
                    } else {
                        Alternatives::PerLevel
                    };
                    self.denoiser_step(&batch, &add, alternatives)?
                }
                _ => {
                    let batch = self.draw(&mut rng)?;
                    let m = maps.as_ref().expect("baseline phase has maps");
                    let share = self.profile.baseline_random_maps;
                    let add = batch
                        .draws
                        .iter()
                        .map(|d| {
                            // (no draw without a share: runs without it stay bit-identical)
                            if share > 0.0 && rand::Rng::gen::<f64>(&mut rng) < share {
                                self.stage1_map(&mut rng, batch.width, batch.height)
                            } else {
                                Ok(m.crop(d))
                            }
                        })
                        .collect::<Result<Vec<_>>>()?;
                    let alternatives = if self.profile.baseline_pixel_alternatives {
                        Alternatives::PerPixel
                    } else {
                        Alternatives::PerLevel
                    };
                    self.denoiser_step(&batch, &add, alternatives)?
                }
            };
            match loss {
                Some(l) => {
                    self.state.consecutive_skips = 0;
                    self.state.window.0 += l;
                    self.state.window.1 += 1;
                }
                None => {
                    self.state.skipped += 1;
                    self.state.consecutive_skips += 1;
                    tracing::warn!("{phase} iteration {it}: non-finite loss or gradient; step skipped");
                    if self.state.consecutive_skips >= MAX_CONSECUTIVE_SKIPS {
                        return Err(TrainError::Diverged {
                            phase: phase.into(),
                            count: self.state.consecutive_skips,
                            iteration: it,
                        });
                    }
                }
            }
            self.state.iteration += 1;
            self.steps_this_call += 1;
            let dt = t0.elapsed().as_secs_f64();
            self.state.phase_seconds += dt;
            self.state.elapsed_seconds += dt;
            let done = self.state.iteration;
            if done % record_every == 0 || done == iterations {
                let (sum, n) = self.state.window;
                // the stage-3 window mixes both networks' losses: the same objective
                let network = if phase == "stage1-denoiser" || strategy.is_some() { "denoiser" } else { "pipeline" };
                self.state.history.push(LossRecord {
                    phase: phase.into(),
                    iteration: done,
                    network: network.into(),
                    train_loss: (n > 0).then(|| sum / n as f64),
                    validation_loss: None,
                    validation_rmse: None,
                    elapsed_seconds: self.state.elapsed_seconds,
                });
                self.state.window = (0.0, 0);
            }
            if done % self.profile.validation_every == 0
                || done == iterations
                || done % selection_cadence(&self.profile, phase) == 0
            {
                let t1 = Instant::now();
                let v = self.validate(phase, val_maps.as_ref())?;
                self.account(t1.elapsed().as_secs_f64());
                let (worst, share) = worst_view(&v.per_view_rmse);
                tracing::info!(
                    "{phase} iteration {done}: validation loss {:.5}, rMSE {:.5}; worst view {} ({:.0} % of the sum)",
                    v.loss,
                    v.rmse,
                    self.val.get(worst).map_or("-", |w| w.manifest.view.as_str()),
                    100.0 * share
                );
                let better = self.state.best.is_none_or(|b| self.score(&v) < self.selection_score(&b));
                // (a phase begun before the start's per-view scores were recorded compares means)
                let resolvable = !self.profile.selection_resolvable
                    || self.state.start_views.is_empty()
                    || resolvable_gain(&self.state.start_views, &v.per_view_rmse);
                if better && resolvable {
                    self.keep_best(done, &v);
                }
                if let Some(last) = self.state.history.last_mut().filter(|r| r.iteration == done && r.phase == phase) {
                    last.validation_loss = Some(v.loss);
                    last.validation_rmse = Some(v.rmse);
                }
                self.state.last_validation = Some(v.loss);
            }
            if done % self.profile.checkpoint_every == 0 && done < iterations {
                self.save_checkpoint()?;
            }
            if let Some(p) = self.opts.progress {
                p(&Progress {
                    phase,
                    iteration: done,
                    iterations,
                    run_iteration: self.done_iterations(),
                    run_iterations: self.run_iterations(),
                    loss,
                });
            }
        }
        self.finish_phase(phase)?;
        Ok(None)
    }

    fn account(&mut self, seconds: f64) {
        self.state.phase_seconds += seconds;
        self.state.elapsed_seconds += seconds;
    }

    /// Records the live networks as the phase's best so far (`best-<name>` copies).
    /// The selection's score of a validation.
    fn score(&self, v: &Validation) -> f64 {
        match self.profile.selection_metric {
            SelectionMetric::ValidationLoss => v.loss,
            SelectionMetric::ValidationRmse => v.rmse,
        }
    }

    /// The score of a kept selection (one made before rMSE was measured never wins).
    fn selection_score(&self, s: &Selection) -> f64 {
        match self.profile.selection_metric {
            SelectionMetric::ValidationLoss => s.validation_loss,
            SelectionMetric::ValidationRmse => s.validation_rmse.unwrap_or(f64::INFINITY),
        }
    }

    fn keep_best(&mut self, iteration: u64, v: &Validation) {
        let copies: Vec<NetworkState> = self
            .nets
            .iter()
            .filter(|n| n.adam.is_some())
            .map(|n| NetworkState { name: format!("{BEST}{}", n.name), params: n.params.clone(), adam: None })
            .collect();
        self.nets.retain(|n| !n.name.starts_with(BEST));
        self.nets.extend(copies);
        self.state.best = Some(Selection { iteration, validation_loss: v.loss, validation_rmse: Some(v.rmse) });
    }

    fn finish_phase(&mut self, phase: &str) -> Result<()> {
        let training = serde_json::json!({
            "phase": phase,
            "profile": self.profile,
            "dataset_key": self.state.dataset_key,
            "extra_dataset_keys": self.state.extra_dataset_keys,
            "iterations": self.state.iteration,
        });
        let mut files = Vec::new();
        let selected = self.state.best;
        if let Some(b) = selected {
            tracing::info!(
                "{phase}: exporting the networks of iteration {} (validation {:.5})",
                b.iteration,
                b.validation_loss
            );
        }
        for n in &self.nets {
            if n.adam.is_none() {
                continue; // frozen, or a best copy: not this phase's output as such
            }
            let best = format!("{BEST}{}", n.name);
            let params = match selected {
                Some(_) => &self.nets.iter().find(|b| b.name == best).expect("kept with the selection").params,
                None => &n.params,
            };
            let name = match phase {
                "stage1-denoiser" | "stage2-sampling-map" => phase.to_string(),
                _ => format!("{}-{}", phase.trim_end_matches("-joint"), n.name),
            };
            let path = self.file(&name);
            if n.name == "denoiser" {
                self.denoiser_from(params.clone())?.save(&path, &training)?;
            } else {
                self.sampler_from(params.clone())?.save(&path, &training)?;
            }
            files.push(format!("{name}.safetensors"));
        }
        let last_train = self.state.history.iter().rev().find(|r| r.phase == phase).and_then(|r| r.train_loss);
        let result = PhaseResult {
            phase: phase.into(),
            iterations: self.state.iteration,
            final_train_loss: last_train.unwrap_or(f64::NAN),
            final_validation_loss: self.state.last_validation.unwrap_or(f64::NAN),
            wall_seconds: self.state.phase_seconds,
            skipped_steps: self.state.skipped,
            files,
            selected,
        };
        tracing::info!(
            "phase {phase} done: {} iterations in {:.0} s, train loss {:.5}, validation loss {:.5}",
            result.iterations,
            result.wall_seconds,
            result.final_train_loss,
            result.final_validation_loss
        );
        self.state.finished.push(result);
        self.state.phase = None;
        self.state.iteration = 0;
        self.state.best = None;
        self.state.start_views.clear();
        self.nets.clear();
        self.save_checkpoint()
    }

    fn draw(&self, rng: &mut TrainRng) -> Result<Batch> {
        let (patch, batch) = match (self.state.phase.as_deref(), self.profile.stage2_patch) {
            (Some("stage2-sampling-map"), Some(sized)) => sized,
            _ => (self.profile.patch, self.profile.batch),
        };
        let draws = draw_patches(rng, self.train, patch, batch)?;
        let draws = if self.profile.colour_permutation { with_colour_permutations(draws) } else { draws };
        Batch::new(self.train, draws)
    }

    /// The emission a denoiser keeps out of what it filters: the input's, when the profile
    /// keeps it out (every view then stores it: checked when the run starts), else none.
    fn emission_of(&self, input: &DenoiserInput) -> Result<Option<std::sync::Arc<Vec<f32>>>> {
        if !self.profile.emission_kept_out() {
            return Ok(None);
        }
        match &input.emission {
            Some(e) => Ok(Some(std::sync::Arc::new(e.clone()))),
            None => Err(TrainError::Config("a batch's views store no emission".into())),
        }
    }

    fn tensor(&self, data: Vec<f32>, n: usize, c: usize, h: usize, w: usize) -> Result<Tensor4> {
        Ok(self.dev.try_tensor_from_vec(data, (n, c, h, w)).map_err(dasr_nn::NnError::from)?)
    }

    /// A stage-1 random map for one patch: its average drawn from `stage1_spp`, if set.
    fn stage1_map(&self, rng: &mut TrainRng, width: usize, height: usize) -> Result<Vec<u32>> {
        let average = match self.profile.stage1_spp {
            Some([lo, hi]) => stage1_average(rng, lo, hi, self.cap),
            None => self.profile.average_additional,
        };
        random_map(rng, width, height, self.profile.random_map_downscale, average, self.cap)
    }

    /// The sampling network's maps of a batch (no gradient), in the views' layout.
    fn network_maps(&self, s: &SamplingMapNetwork<SA>, batch: &Batch) -> Result<Vec<Vec<u32>>> {
        let x = self.tensor(batch.initial.clone(), batch.len(), CHANNELS, batch.height, batch.width)?;
        let map = s.compile(dasr_nn::Precision::Fp32)?.with_scale(self.profile.map_scale as usize)?.sampling_map(
            &x.as_vec(),
            [batch.len(), CHANNELS, batch.height, batch.width],
            &self.map_config(),
        )?;
        Ok((0..batch.len()).map(|i| batch.network_map_to_view(i, map.image(i))).collect())
    }

    /// One update of the live denoiser on inputs composed for `additional`.
    fn denoiser_step(
        &mut self,
        batch: &Batch,
        additional: &[Vec<u32>],
        alternatives: Alternatives,
    ) -> Result<Option<f64>> {
        let input = compose_denoiser_input(self.train, batch, additional, Self::SPP, alternatives)?;
        let k = self.net("denoiser");
        let (n, h, w) = (batch.len(), batch.height, batch.width);
        let emission = self.emission_of(&input)?;
        let target = batch.target_log();
        let weight = relative_mse_weight_at(&self.profile, self.state.phase.as_deref(), self.state.iteration) as f32;
        let (m_in, m_out) = (DA::IN * h * w, 3 * h * w);
        let params = &self.nets[k].params;
        let (value, g) = mean_over_patches(n, params.len(), |i| {
            let d = self.denoiser_from(params.clone())?;
            let x = self.tensor(input.buffers[i * m_in..(i + 1) * m_in].to_vec(), 1, DA::IN, h, w)?;
            let t = self.tensor(target[i * m_out..(i + 1) * m_out].to_vec(), 1, 3, h, w)?;
            let e = emission.as_ref().map(|e| std::sync::Arc::new(e[i * m_out..(i + 1) * m_out].to_vec()));
            let grads = d.unet.alloc_grads();
            let y = d.forward_log_with_emission(x.traced(grads), GradientFlow::PARAMS, e)?;
            let loss = weighted_denoising_loss(y, &t, weight)?;
            let value = loss.array() as f64;
            Ok((value, loss.backward().get(&d.unet.params).as_vec()))
        })?;
        Ok(self.apply(k, value, &g))
    }

    /// The learning rate's factor at the current iteration: stage 1's cosine from 1 down
    /// to [`TrainProfile::stage1_lr_floor`] over the phase's iterations, stage 2's down to
    /// [`TrainProfile::stage2_lr_floor`], 1 elsewhere.
    fn lr_scale(&self) -> f64 {
        phase_lr_scale(&self.profile, self.state.phase.as_deref(), self.state.iteration)
    }

    /// Applies a step to live network `k` when loss and gradient are finite.
    fn apply(&mut self, k: usize, value: f64, grad: &[f32]) -> Option<f64> {
        if !value.is_finite() || !finite(grad) {
            return None;
        }
        let (lr_scale, clip) = (self.lr_scale(), self.profile.gradient_clip);
        let net = &mut self.nets[k];
        let mut p = net.params.clone();
        if net.adam.as_mut().expect("live network").step_scaled(&mut p, grad, lr_scale, clip) {
            tracing::debug!("{} step {}: gradient clipped", net.name, self.state.iteration);
        }
        if !finite(&p) {
            return None; // an update that would poison the weights is rolled back
        }
        net.params = p;
        Some(value)
    }

    /// One update of the sampling network: loss through the denoiser, the renderer
    /// gradient (the simulator renders the map) and Eq. 1.
    fn sampler_step(&mut self, rng: &mut TrainRng) -> Result<Option<f64>> {
        if let MapObjective::DenoiserError { power, uniform, blur } = self.profile.map_objective {
            return self.sampler_error_step(rng, power as f32, uniform as f32, blur);
        }
        let batch = self.draw(rng)?;
        let (n, h, w) = (batch.len(), batch.height, batch.width);
        let ks = self.net("sampling-map");
        let s = self.sampler_from(self.nets[ks].params.clone())?;
        let d = self.denoiser_from(self.nets[self.net("denoiser")].params.clone())?;
        let x = self.tensor(batch.initial.clone(), n, CHANNELS, h, w)?;
        let converged = self.tensor(batch.reference.clone(), n, 3, h, w)?;
        let target = self.tensor(batch.target_log(), n, 3, h, w)?;
        let grads = s.unet.alloc_grads();
        let logits = s.logits_at_scale(x.traced(grads), GradientFlow::PARAMS, self.profile.map_scale as usize)?;
        let penalty = logits.with_empty_tape().square().mean() * self.profile.logit_penalty as f32;
        let (map, samples) = sampling_map(logits, &self.map_config())?;
        // a denoiser that takes the sample count sees the same samples tensor: the loss
        // reaches the map through the count channel as well as through the renderer gradient
        let (samples, counts) = if Self::SPP {
            let (t, tape) = samples.split_tape();
            let copy = t.clone().retaped();
            (t.put_tape(tape), Some(copy))
        } else {
            (samples, None)
        };
        let mut failure = None;
        // the emission of the samples rendered, kept out of the filtered signal as a constant
        // (Eq. 8's gradient is the colour's)
        let mut emission = None;
        let kept_out = self.profile.emission_kept_out();
        let mut renderer = |total: &[u32]| -> Vec<f32> {
            let m = h * w;
            let add: Vec<Vec<u32>> = (0..n)
                .map(|i| {
                    batch.network_map_to_view(i, &total[i * m..(i + 1) * m].iter().map(|&t| t - 1).collect::<Vec<_>>())
                })
                .collect();
            let composed = if kept_out {
                compose_denoiser_input(self.train, &batch, &add, false, Alternatives::PerLevel).map(|input| {
                    emission = input.emission;
                    input.buffers
                })
            } else {
                compose_batch(self.train, &batch, &add)
            };
            match composed {
                Ok(v) => v,
                Err(e) => {
                    failure = Some(e);
                    vec![0.0; n * CHANNELS * m]
                }
            }
        };
        let clip = self.profile.firefly_clip.unwrap_or(f32::INFINITY);
        let image = renderer_gradient_clipped(samples, &map, &converged, CHANNELS, &mut renderer, clip)?;
        if let Some(e) = failure {
            return Err(e);
        }
        let image = match counts {
            Some(c) => with_spp_channel(image, c)?,
            None => image,
        };
        let emission = self.emission_of(&DenoiserInput { buffers: Vec::new(), emission })?;
        let y = d.forward_log_with_emission(image, GradientFlow::INPUT, emission)?;
        let loss = weighted_denoising_loss(y, &target, self.profile.relative_mse_weight as f32)?;
        // the recorded loss is the denoiser's; the penalty only shapes the update
        let value = loss.array() as f64;
        let g = (loss + penalty).backward().get(&s.unet.params).as_vec();
        Ok(self.apply(ks, value, &g))
    }

    /// One update of the sampling network under [`MapObjective::DenoiserError`]: the live
    /// denoiser's per-pixel error on the patch's uniform render (1 + `average_additional`
    /// spp, the simulator's alternatives) against the reference becomes target logits
    /// ([`crate::error_target::target_logits`]); the network's logits of the 1-spp input
    /// regress onto them (mean squared error, the recorded loss).
    fn sampler_error_step(&mut self, rng: &mut TrainRng, power: f32, uniform: f32, blur: usize) -> Result<Option<f64>> {
        let batch = self.draw(rng)?;
        let (n, h, w) = (batch.len(), batch.height, batch.width);
        let ks = self.net("sampling-map");
        let params = &self.nets[ks].params;
        let d = self.denoiser_from(self.nets[self.net("denoiser")].params.clone())?;
        // a constant map is the same in the view's layout and the patch's
        let extra = self.profile.average_additional.round() as u32;
        let add: Vec<Vec<u32>> = (0..n).map(|_| vec![extra; h * w]).collect();
        let input = compose_denoiser_input(self.train, &batch, &add, Self::SPP, Alternatives::PerLevel)?;
        let emission = self.emission_of(&input)?;
        let (m_in, m, hw) = (DA::IN * h * w, 3 * h * w, h * w);
        let (value, g) = mean_over_patches(n, params.len(), |i| {
            let x = self.tensor(input.buffers[i * m_in..(i + 1) * m_in].to_vec(), 1, DA::IN, h, w)?;
            let e = emission.as_ref().map(|e| std::sync::Arc::new(e[i * m..(i + 1) * m].to_vec()));
            let y = d.forward_log_with_emission(x, GradientFlow::PARAMS, e)?.as_vec();
            let linear: Vec<f32> = y.iter().map(|v| v.exp_m1()).collect();
            let err = crate::error_target::per_pixel_error(&linear, &batch.reference[i * m..(i + 1) * m], hw);
            let target =
                self.tensor(crate::error_target::target_logits(&err, w, h, power, uniform, blur), 1, 1, h, w)?;
            let s = self.sampler_from(params.clone())?;
            let x =
                self.tensor(batch.initial[i * CHANNELS * hw..(i + 1) * CHANNELS * hw].to_vec(), 1, CHANNELS, h, w)?;
            let grads = s.unet.alloc_grads();
            let logits = s.logits_at_scale(x.traced(grads), GradientFlow::PARAMS, self.profile.map_scale as usize)?;
            let loss = (logits - target).square().mean();
            let value = loss.array() as f64;
            Ok((value, loss.backward().get(&s.unet.params).as_vec()))
        })?;
        Ok(self.apply(ks, value, &g))
    }

    /// Validation loss and rMSE of the phase's pipeline on the whole validation views: one
    /// batch per film size (views of one size, the usual case, are one batch), the loss and
    /// rMSE the means over every value of every view.
    fn validate(&self, phase: &str, maps: Option<&StrategyMaps>) -> Result<Validation> {
        let draws = whole_views(self.val, self.profile.seed ^ 0x7A11);
        let draws = if self.profile.colour_permutation { with_validation_colours(draws) } else { draws };
        let mut sizes: Vec<(u32, u32)> = Vec::new();
        for d in &draws {
            if !sizes.contains(&(d.region.width, d.region.height)) {
                sizes.push((d.region.width, d.region.height));
            }
        }
        if sizes.len() == 1 {
            return self.validate_batch(phase, maps, draws);
        }
        let mut per_view_rmse = vec![0.0; draws.len()];
        let (mut loss, mut rmse, mut values) = (0.0, 0.0, 0.0);
        for size in sizes {
            let (index, group): (Vec<usize>, Vec<PatchDraw>) = draws
                .iter()
                .enumerate()
                .filter(|(_, d)| (d.region.width, d.region.height) == size)
                .map(|(i, d)| (i, d.clone()))
                .unzip();
            let m = (group.len() * size.0 as usize * size.1 as usize) as f64;
            let v = self.validate_batch(phase, maps, group)?;
            for (&i, r) in index.iter().zip(v.per_view_rmse) {
                per_view_rmse[i] = r;
            }
            loss += v.loss * m;
            rmse += v.rmse * m;
            values += m;
        }
        Ok(Validation { loss: loss / values, rmse: rmse / values, per_view_rmse })
    }

    /// [`Self::validate`] on one batch of whole views of one size.
    fn validate_batch(&self, phase: &str, maps: Option<&StrategyMaps>, draws: Vec<PatchDraw>) -> Result<Validation> {
        let batch = Batch::new(self.val, draws)?;
        let (n, h, w) = (batch.len(), batch.height, batch.width);
        let add: Vec<Vec<u32>> = match (phase, maps) {
            (_, Some(m)) => batch.draws.iter().map(|d| m.crop(d)).collect(),
            ("stage1-denoiser", _) => stage1_validation_maps(&self.profile, n, w, h, self.cap)?,
            _ => {
                let s = self.sampler_from(self.nets[self.net("sampling-map")].params.clone())?;
                self.network_maps(&s, &batch)?
            }
        };
        let input = compose_denoiser_input(self.val, &batch, &add, Self::SPP, Alternatives::PerLevel)?;
        let d = self.denoiser_from(self.nets[self.net("denoiser")].params.clone())?;
        let emission = self.emission_of(&input)?;
        let y =
            d.forward_log_with_emission(self.tensor(input.buffers, n, DA::IN, h, w)?, GradientFlow::PARAMS, emission)?;
        let target = self.tensor(batch.target_log(), n, 3, h, w)?;
        let (prediction, m) = (y.as_vec(), 3 * h * w);
        let per_view_rmse: Vec<f64> =
            prediction.chunks(m).zip(batch.reference.chunks(m)).map(|(p, r)| relative_mse(p, r)).collect();
        // the mean over all values, not of the per-view scores: the same number up to
        // rounding, and bit-identical to what runs recorded before per-view scores existed
        let rmse = relative_mse(&prediction, &batch.reference);
        Ok(Validation { loss: denoising_loss(y, &target)?.array() as f64, rmse, per_view_rmse })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn each_stage_follows_its_own_learning_rate_schedule() {
        let p = TrainProfile {
            stage1_iterations: 10_000,
            stage2_iterations: 12_000,
            stage2_lr_floor: Some(0.05),
            ..TrainProfile::tiny()
        };
        let (s1, s2) = (p.stage1_iterations, p.stage2_iterations);
        assert!(s1 != s2, "the test needs phases of different lengths");
        for (phase, n, floor) in [("stage1-denoiser", s1, 0.05), ("stage2-sampling-map", s2, 0.05)] {
            assert!((phase_lr_scale(&p, Some(phase), 0) - 1.0).abs() < 1e-12);
            assert!((phase_lr_scale(&p, Some(phase), n) - floor).abs() < 1e-9, "{phase}");
            let mid = phase_lr_scale(&p, Some(phase), n / 2);
            assert!((mid - (1.0 + floor) / 2.0).abs() < 1e-3, "{phase}: {mid}");
        }
        // stage 3, the baselines and a profile without a floor keep the rate constant
        for phase in [Some("stage3-joint"), Some("baseline-uniform"), None] {
            assert_eq!(phase_lr_scale(&p, phase, 100), 1.0);
        }
        let flat = TrainProfile { stage2_lr_floor: None, ..p.clone() };
        assert_eq!(phase_lr_scale(&flat, Some("stage2-sampling-map"), 2_500), 1.0);
    }

    #[test]
    fn stage1_adds_the_relative_mse_from_its_iteration_and_every_later_phase_throughout() {
        let p = TrainProfile {
            stage1_iterations: 1_000,
            relative_mse_weight: 16.0,
            stage1_relative_mse_from: 400,
            ..TrainProfile::tiny()
        };
        let stage1 = Some("stage1-denoiser");
        assert_eq!(relative_mse_weight_at(&p, stage1, 0), 0.0);
        assert_eq!(relative_mse_weight_at(&p, stage1, 399), 0.0);
        assert_eq!(relative_mse_weight_at(&p, stage1, 400), 16.0);
        assert_eq!(relative_mse_weight_at(&p, stage1, 999), 16.0);
        for phase in [Some("stage2-sampling-map"), Some("stage3-joint"), Some("baseline-uniform"), None] {
            assert_eq!(relative_mse_weight_at(&p, phase, 0), 16.0, "{phase:?}");
        }
        let throughout = TrainProfile { stage1_relative_mse_from: 0, ..p.clone() };
        assert_eq!(relative_mse_weight_at(&throughout, stage1, 0), 16.0);
    }

    #[test]
    fn stage1_validates_on_random_maps_or_on_the_uniform_budget_as_the_profile_says() {
        let p = TrainProfile::tiny();
        let random = stage1_validation_maps(&p, 3, 24, 16, 15).unwrap();
        // the runs before the choice: the seed's random maps, each view its own
        let mut rng = step_rng(p.seed, 1000, 0);
        for m in &random {
            assert_eq!(m, &random_map(&mut rng, 24, 16, p.random_map_downscale, 3.0, 15).unwrap());
        }
        assert!(random.iter().any(|m| m.iter().any(|&a| a != 3)) && random[0] != random[1]);
        let select = TrainProfile { stage1_validation_maps: Stage1ValidationMaps::Uniform, ..TrainProfile::tiny() };
        let uniform = stage1_validation_maps(&select, 3, 24, 16, 15).unwrap();
        assert_eq!(uniform, vec![vec![3u32; 24 * 16]; 3]);
        // the same budget in total
        let total = |v: &[Vec<u32>]| v.iter().flatten().map(|&a| a as u64).sum::<u64>();
        assert_eq!(total(&uniform), total(&random));
        let half = TrainProfile { average_additional: 2.5, ..select };
        assert!(half.validate().unwrap_err().to_string().contains("whole number"));
    }

    #[test]
    fn the_worst_validation_view_and_its_share_of_the_sum() {
        assert_eq!(worst_view(&[1.0, 6.0, 3.0]), (1, 0.6));
        assert_eq!(worst_view(&[0.0, 0.0]), (0, 0.0));
        assert_eq!(worst_view(&[]), (0, 0.0));
    }

    #[test]
    fn the_validation_rmse_is_the_papers_relative_mse_of_the_linear_images() {
        // prediction 2 (log 3) against 1: (2 − 1)² / (1 + 0.01); prediction 0 against 0: 0;
        // a negative log prediction reads as 0
        let p = [3.0f32.ln(), 0.0, -1.0];
        let r = [1.0f32, 0.0, 0.5];
        let want = (1.0 / 1.01 + 0.0 + 0.25 / 0.26) / 3.0;
        assert!((relative_mse(&p, &r) - want).abs() < 1e-6, "{}", relative_mse(&p, &r));
    }
}
