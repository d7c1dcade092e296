//! `TrainProfile`: the size of a training run — architecture, patch size, iteration
//! counts per stage, validation and checkpoint cadence. Named profiles: `default` (sized
//! for the 2-core machine from measured step times), `paper` (the paper's scale) and
//! `tiny` (seconds, for tests and smoke runs).

use serde::{Deserialize, Serialize};

/// Which network widths to train.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum ArchitectureChoice {
    /// `CpuSamplingMap` / `CpuDenoiser`: widths 16..64, for CPUs.
    Cpu,
    /// `PaperSamplingMap` / `PaperDenoiser`: widths 32..101 (Chaitanya et al.).
    Paper,
    /// `CpuSamplingMap` / `CpuKernelDenoiser`: CPU widths, and a denoiser that predicts
    /// per-pixel kernels at four scales for the albedo-demodulated radiance
    /// (`dasr_nn::kernel_prediction`).
    CpuKernel,
    /// `CpuKernel` whose coarser scales filter the finer scale's result
    /// (`dasr_nn::CpuCascadeKernelDenoiser`; the same parameters).
    CpuKernelCascade,
    /// `CpuKernel` that also takes each pixel's sample count (`dasr_nn::CpuKernelSppDenoiser`,
    /// `dasr_nn::sample_count`); the sampling map's gradient then also flows through it.
    CpuKernelSpp,
    /// `CpuKernelSpp` with the denoiser half as wide again (`dasr_nn::CpuWideKernelSppDenoiser`,
    /// about twice the FLOPs); the sampling map keeps the CPU widths.
    CpuWideKernelSpp,
}

/// Everything that sizes a training run. Part of every checkpoint: a run only resumes
/// under the profile it started with. A field this build does not know is an error, never
/// dropped: a tool built before a field existed once rewrote a checkpoint without it (read
/// back as its default, a different run).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrainProfile {
    /// Profile name (also the `models/<name>/` directory).
    pub name: String,
    /// Name of the dataset profile the run trains on (`dasr_simulator::DatasetProfile`).
    pub dataset: String,
    /// Network widths.
    pub architecture: ArchitectureChoice,
    /// Side of the square training patches, in pixels (at most the view size).
    pub patch: u32,
    /// Patches per mini-batch (the paper: 6).
    pub batch: usize,
    /// Adam learning rate (the paper: 1e-4).
    pub learning_rate: f64,
    /// Stage 1: denoiser alone on random sampling maps.
    pub stage1_iterations: u64,
    /// Stage 2: sampling-map network alone, the stage-1 denoiser frozen.
    pub stage2_iterations: u64,
    /// Stage 3: both, alternating every iteration (each network is updated on half).
    pub stage3_iterations: u64,
    /// Each baseline strategy's denoiser: fine-tuned from the stage-1 denoiser for this
    /// many iterations on that strategy's inputs (as many updates as the stage-3 denoiser).
    pub baseline_iterations: u64,
    /// Additional samples per pixel on average (the paper: 3, for 4 spp in all).
    pub average_additional: f64,
    /// Stage 1's random maps are drawn at 1/`random_map_downscale` resolution and
    /// upsampled (the paper: 8).
    pub random_map_downscale: u32,
    /// Validation loss every this many iterations (and at the end of each phase).
    pub validation_every: u64,
    /// A checkpoint every this many iterations (and at the end of each phase).
    pub checkpoint_every: u64,
    /// Seed of every random choice of the run (patches, maps, alternatives, init).
    pub seed: u64,
    /// Adam learning rate of the sampling-map network (stages 2 and 3). Adam moves every
    /// weight by about this much per step whatever the gradient's size, and the network's
    /// logits respond strongly to its weights: at 1e-4 they reached the bound within 100
    /// steps (`examples/sampler_probe.rs`).
    #[serde(default = "defaults::sampler_learning_rate")]
    pub sampler_learning_rate: f64,
    /// Weight of the penalty `mean(x^2)` on the sampling network's centred logits, added
    /// to its loss. The renderer gradient overestimates what spreading the samples gains
    /// (measured on the validation views with `examples/oracle_map.rs`: it predicts a
    /// slope 9x too steep at the uniform map and stays negative where the true loss has
    /// turned up), so without a restoring force the map keeps spreading past the optimum.
    /// With [`TrainProfile::firefly_clip`] the estimate is about 3x smaller and corrects
    /// itself past the optimum, so the penalty is lighter: 0.01 held the logits' spread at
    /// 0.05 (a uniform map), 0.003 let it reach 0.2 without running away in 600 steps
    /// (`examples/sampler_probe.rs`; without a penalty it ran away after 450).
    #[serde(default = "defaults::logit_penalty")]
    pub logit_penalty: f64,
    /// Every phase after stage 1 (stages 2 and 3 and the baseline denoisers) validates
    /// every this many iterations and ends with the networks of the best validation loss
    /// (the start of the phase included), not the last.
    #[serde(default = "defaults::selection_every")]
    pub selection_every: u64,
    /// In stages 2 and 3, Eq. 8's backward pass reads a rendered value above this many
    /// times the converged one as converged (`dasr_nn::renderer_gradient_clipped`); `None`
    /// is the paper's gradient. Along a line of maps on the validation views, the paper's
    /// estimate of the loss's slope stayed negative where the true loss had turned up, and
    /// with 2 it turned positive near the true minimum (`examples/oracle_map.rs`;
    /// `docs/study.md`).
    #[serde(default = "defaults::firefly_clip")]
    pub firefly_clip: Option<f32>,
    /// Adam learning rate of the denoisers fine-tuned from stage 1 (the stage-3 denoiser and
    /// each baseline's). At stage 1's 1e-3 their validation loss jumped by up to 10 %
    /// between checks 50 iterations apart (0.0656 to 0.0737 in stage 3), and two stage-3
    /// runs that differed only in the sampler's settings ended 8 % apart in test rMSE,
    /// more than the methods differ from each other.
    #[serde(default = "defaults::finetune_learning_rate")]
    pub finetune_learning_rate: f64,
    /// Stage 1 draws each patch's average samples per pixel (the initial one included)
    /// log-uniformly from this range, so the denoiser learns how its error should fall
    /// with more samples; `None`: every map averages 1 + `average_additional` (the paper).
    /// Validation stays at 1 + `average_additional`.
    #[serde(default)]
    pub stage1_spp: Option<[f64; 2]>,
    /// Stage 1's learning rate falls along a cosine from `learning_rate` at the start to
    /// this fraction of it at the last iteration; `None`: constant (the paper).
    #[serde(default)]
    pub stage1_lr_floor: Option<f64>,
    /// Stage 2's sampling-map learning rate falls along a cosine from
    /// `sampler_learning_rate` to this fraction of it at the phase's last iteration; `None`:
    /// constant.
    #[serde(default)]
    pub stage2_lr_floor: Option<f64>,
    /// Stage 2 draws patches of this side and this many per batch instead of `patch` and
    /// `batch`; `None`: the same as every phase. The map is deployed on whole views, where
    /// Eq. 1 normalises over the view, but trained on patches, where the regression's target
    /// (`MapObjective::DenoiserError`) and the network's logits are centred per patch: on
    /// 64-pixel patches of 128-pixel views nothing tells the network how much error one
    /// region has against another more than a patch away. Whole views (the side of the
    /// views) make training's normalisation the deployment's.
    #[serde(default)]
    pub stage2_patch: Option<(u32, usize)>,
    /// Stage 2 holds this denoiser weight file frozen instead of this run's stage-1
    /// denoiser: with `MapObjective::DenoiserError` the map regresses onto its error. The
    /// map is deployed with Ours' fine-tuned denoiser, not stage 1's, so the error of an
    /// earlier run's fine-tuned denoiser is the closer target. The file must standardise its
    /// inputs as this run does (checked before any phase runs). `None`: stage 1's.
    #[serde(default)]
    pub stage2_denoiser: Option<String>,
    /// Every network's gradient is scaled down to at most this many times its running
    /// RMS norm before the update (`Adam::step_scaled`); `None`: no clipping.
    #[serde(default)]
    pub gradient_clip: Option<f64>,
    /// Stage 1 starts from this denoiser weight file rather than from a random network
    /// (`dasr_nn::warm_start_weights`: the same layers, where the input layer may gain
    /// channels, which start at zero), and the run standardises its inputs with the
    /// file's statistics; `None`: a fresh network.
    #[serde(default)]
    pub warm_start: Option<String>,
    /// What a phase's selection minimises on the validation views.
    #[serde(default)]
    pub selection_metric: SelectionMetric,
    /// The baselines' denoiser fine-tunes compose their inputs with the alternatives of
    /// levels above 0 drawn per pixel (`data::Alternatives::PerPixel`) rather than once per
    /// level. A baseline's map is fixed per view, so per level a training view yields only
    /// 4 noise realisations of Uniform's 4 spp (2 initial renders x 2 level-1 alternatives)
    /// at every step: the spp run's Uniform fine-tune lowered its validation rMSE and raised
    /// the test views' (headroom at 4 spp 8.90e-3 against its start's 8.36e-3; on
    /// proc-1000000000 Table 1's Uniform rose from 9.7e-3 to 84e-3). Stage 1's random maps
    /// and stage 3's moving map vary the composition already. Validation stays per level.
    #[serde(default)]
    pub baseline_pixel_alternatives: bool,
    /// A phase leaves its starting networks only for networks whose gain on the validation
    /// views' rMSE the views resolve (`selection::resolvable_gain`: a 95 % paired bootstrap
    /// over the views of the per-view difference lies below 0), besides a lower score. The
    /// spp run's Uniform fine-tune was selected for 0.8 % on the validation views' mean and
    /// lost 7 % on the test views' (a few views failing), where the start was the better
    /// denoiser. Measured with it (2026-12-17), that fine-tune selected the same iteration:
    /// its gain holds on every validation view, and the views it fails on are unlike them,
    /// so no profile turns it on.
    #[serde(default)]
    pub selection_resolvable: bool,
    /// The share of each baseline fine-tune's patches that take a stage-1 random map instead
    /// of the method's own (0: none, the paper's fine-tune), so that the fine-tune keeps the
    /// range of inputs stage 1 learned from while it specialises.
    #[serde(default)]
    pub baseline_random_maps: f64,
    /// Weight of the test metric itself, the relative MSE of the linear images
    /// (`dasr_nn::loss::relative_mse_and_gradient`), added to the paper's loss in every
    /// denoiser and sampling-map update (0: the paper's loss alone). The paper's relative L1
    /// in log space is minimised by a median: on proc-1000000001, a streak lit through glass
    /// by one sample in about 37, the spp denoiser at 4 spp kept each lone sample in place
    /// (1.3-1.8 where the reference is 0.5) and at 2 spp dropped the streak, while the
    /// squared metric wants the energy spread; OIDN there scores 1.9e-3 against 8.0e-3.
    /// Validation still reports the paper's loss, so runs compare.
    #[serde(default)]
    pub relative_mse_weight: f64,
    /// How every network encodes the depth buffer (`dasr_nn::DepthEncoding`): the paper's
    /// `log(1 + d)` depends on the scene's units (the outside scene `big_hall`, modelled in
    /// centimetres, scored 6.25e-3 with Uniform against 3.86e-3 for the same hall in metres,
    /// and the learned map lost to uniform on it), `relative-log1p` divides by each image's
    /// median depth first. Runs written before the choice existed are `log1p`.
    #[serde(default)]
    pub depth_encoding: dasr_nn::DepthEncoding,
    /// How every network encodes the colour buffer (`dasr_nn::ColourEncoding`): the paper's
    /// `log(1 + c)` depends on the exposure (`scenes/outside/glass_table.toml` with a tenth of
    /// the light: the Uniform denoiser's error 9.25e-3 against 4.53e-3, OIDN 4.55 / 4.47),
    /// `exposure` scales each image to a fixed geometric-mean luminance first. Runs written
    /// before the choice existed are `log1p`.
    #[serde(default)]
    pub colour_encoding: dasr_nn::ColourEncoding,
    /// Stage 3 keeps the sampling map fixed (stage 2's selection) and fine-tunes Ours'
    /// denoiser on its maps at every iteration, as each baseline's denoiser is fine-tuned on
    /// its method's fixed maps (and with the same alternatives, `baseline_pixel_alternatives`).
    /// With `MapObjective::DenoiserError` the joint alternation moved the map's target under
    /// it: in `runs/spp-rmse-invariant` the validation rMSE rose from 0.00701 to 0.00734 in
    /// stage 3's first 50 iterations and never came back, so stage 3 exported its start.
    #[serde(default)]
    pub stage3_frozen_map: bool,
    /// What the sampling map is trained on in stages 2 and 3 (the paper's end-to-end loss
    /// through the renderer gradient, or a regression onto the denoiser's own error).
    #[serde(default)]
    pub map_objective: MapObjective,
    /// Every training patch (not the validation views) gets a random order of its colour
    /// channels, applied to the colour and albedo buffers and the ground truth alike
    /// (`crate::ColourPermutation`): six times the colours of the stored views, for
    /// denoisers and maps that meet scenes outside the generator. The validation views are
    /// then shown permuted too, view `i` in order `i % 6` (`data::with_validation_colours`):
    /// selected on the stored colours alone, the first such stage 1 never beat its start
    /// (validation rMSE 0.00830 at the start; 0.00834, 0.00837 and 0.00835 at iterations
    /// 500, 1 000 and 3 000) and exported it unchanged.
    #[serde(default)]
    pub colour_permutation: bool,
    /// Dataset profiles (`dasr_simulator::DatasetProfile`) whose training and validation
    /// views join `dataset`'s, e.g. `lamp-lit` and `lamp-lit-validation`, the second generator
    /// family's: training patches are drawn from the union and each phase selects on the
    /// union's validation views; every test stays `dataset`'s, and the weights' manifests keep
    /// `dataset`'s key (the test views' key: the extra views are rendered by the same
    /// renderer, whose version and output fingerprint both keys hash).
    #[serde(default)]
    pub extra_datasets: Vec<String>,
    /// The maps stage 1 is validated, and so selected, with: its training draws a random
    /// map per patch, and validation drew one per view (`random-maps`, the runs before
    /// the choice existed). With `uniform` it scores the denoiser at 1 + `average_additional`
    /// spp everywhere, as the Uniform baseline and the headroom tables deploy it: on the 8
    /// rooms validation views, `spp-rooms-long`'s last iterate scored 7.71e-3 at uniform
    /// 4 spp against its start's 7.82e-3 while the random-map validation kept the start.
    #[serde(default)]
    pub stage1_validation_maps: Stage1ValidationMaps,
    /// The sampling-map network runs on the 1-spp buffers averaged over blocks of
    /// `map_scale x map_scale` pixels and its output is interpolated back to every pixel
    /// (`dasr_nn::map_resolution`; a quarter of its time at 2), in training and at inference
    /// (the exported weights record it and `dasr::Models` runs it so). Runs written before
    /// the choice existed are 1.
    #[serde(default = "defaults::map_scale")]
    pub map_scale: u32,
}

/// The maps of stage 1's validation (`TrainProfile::stage1_validation_maps`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Stage1ValidationMaps {
    /// One random map per view (`data::random_map`, a fixed seed), as in training.
    #[default]
    RandomMaps,
    /// `average_additional` more spp at every pixel (it must be a whole number).
    Uniform,
}

/// The sampling map's training objective.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case", tag = "type", deny_unknown_fields)]
pub enum MapObjective {
    /// The paper's: the denoiser's loss on the simulated render of the map, through the
    /// renderer gradient (Eq. 8) and Eq. 1.
    #[default]
    EndToEnd,
    /// Regression of the map's logits onto `crate::error_target::target_logits` of the live
    /// denoiser's per-pixel error on the patch's uniform render (1 + `average_additional`
    /// spp): Eq. 1 then spends the samples where the denoiser's error is. The ceiling this
    /// chases, measured by `cargo xtask oracle-map` on the test views (0.80 of uniform's
    /// rMSE with power 1, uniform 0.25, blur 2), is what the end-to-end map reached only
    /// 0.91 of. The network still sees only the 1-spp input.
    DenoiserError {
        /// Power applied to the blurred error.
        power: f64,
        /// Share of the budget spread uniformly, in [0, 1).
        uniform: f64,
        /// Box-blur radius of the error, in pixels.
        blur: usize,
    },
}

/// The score a phase keeps its best networks by (both are measured at every validation).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum SelectionMetric {
    /// The training loss (relative L1 + LoG in log space).
    #[default]
    ValidationLoss,
    /// The test metric, the mean relative MSE of the linear images. Measured in the v2 run of
    /// the default profile (`runs/default`, 2026-12-16/17), the loss ranked networks unlike the test views' rMSE twice: a stage-1
    /// network with a higher validation loss scored 8 % lower test rMSE, and stage 3's
    /// live denoiser at 5 000 iterations beat its selection (iteration 50) by 3 % at 4 spp.
    ValidationRmse,
}

/// Values of the fields added after the first runs, for reading their checkpoints.
mod defaults {
    pub fn map_scale() -> u32 {
        1
    }
    pub fn sampler_learning_rate() -> f64 {
        super::TrainProfile::default_profile().sampler_learning_rate
    }
    pub fn logit_penalty() -> f64 {
        0.01 // the first runs' value
    }
    pub fn selection_every() -> u64 {
        super::TrainProfile::default_profile().selection_every
    }
    /// Runs recorded before the field existed fine-tuned at stage 1's rate.
    pub fn finetune_learning_rate() -> f64 {
        1e-3
    }
    /// Runs recorded before the field existed used the paper's gradient.
    pub fn firefly_clip() -> Option<f32> {
        None
    }
}

impl TrainProfile {
    /// Sized for the 2-core machine: CPU widths with the kernel-predicting denoiser
    /// (`ArchitectureChoice::CpuKernel`; its stage 1 on maps of 1–32 spp took 1 947 s beside
    /// a ground-truth render, and at iteration 500 validated at 0.0779, where the direct
    /// network of earlier runs needed all 10 000 for 0.0721), 64-pixel patches, batch 6.
    ///
    /// Stage 1 runs 40 000 iterations with a cosine learning rate (1e-3 down to 5e-5) and
    /// gradients clipped at 4x their running norm. The previous kernel run (10 000 at a
    /// constant 1e-3, no clipping) was still improving (validation 0.0597 at 5 000, 0.0576
    /// at 9 000) when one step at 9 450 threw it to 0.248; it ended at 0.119 and the
    /// selection kept iteration 9 000. About 2.5 hours of 2-core training: resumable
    /// when killed, like every phase.
    ///
    /// The earlier direct-prediction default took about an hour in all when nothing else ran (measured in a fresh clone's `--retrain`: stage 1
    /// 16 minutes, stage 2 11, stage 3 18, each baseline denoiser 5–6; about 95 minutes
    /// beside other jobs). Stage 1 gets the most
    /// iterations (the denoiser has the most to learn). Stage 2 runs the paper's 5 000.
    /// Stage 3 alternates the two networks, so it runs twice the baselines' iterations:
    /// every method's denoiser is fine-tuned from stage 1 with the same 5 000 updates
    /// ([`TrainProfile::denoiser_updates`]), as in the paper's 40 000 / 20 000.
    ///
    /// With 5 000 stage-3 iterations (2 500 denoiser updates against the baselines' 5 000)
    /// the stage-3 denoiser was the weaker one whatever map it was given: on the 40 test
    /// views, with the uniform map, rMSE 14.23e-3 against the uniform denoiser's 13.59e-3,
    /// and with the stage-3 map 14.36e-3 against 13.68e-3 (the networks swapped in
    /// `models/`; `docs/study.md` §5).
    ///
    /// 5 000 rather than 1 000 iterations for stages 2 and 3 and the baseline denoisers
    /// lowered every method's best validation loss: stage 3 0.06300 -> 0.06237, uniform
    /// 0.06303 -> 0.06216, SURE 0.06431 -> 0.06353, variance 0.07000 -> 0.06873. Stage 2's
    /// best is at iteration 2 300; after about 2 800 the map spreads and its loss rises, and
    /// the selection keeps the earlier networks.
    ///
    /// Learning rate 1e-3, not the paper's 1e-4: the paper's rate suits its 512-pixel
    /// patches and 70 000 iterations; with 64-pixel patches and 10 000 stage-1
    /// iterations, measured on the validation views (`examples/lr_probe.rs`), stage 1
    /// reached a loss of 0.159 after 500 iterations at 1e-3 and 0.321 at 1e-4 (noisy
    /// input: 0.349, a 3x3 box blur: 0.152; `examples/loss_floor.rs`).
    pub fn default_profile() -> Self {
        TrainProfile {
            name: "default".into(),
            dataset: "default".into(),
            architecture: ArchitectureChoice::CpuKernel,
            patch: 64,
            batch: 6,
            learning_rate: 1e-3,
            stage1_iterations: 40_000,
            stage2_iterations: 5_000,
            stage3_iterations: 10_000,
            baseline_iterations: 5_000,
            average_additional: 3.0,
            random_map_downscale: 8,
            validation_every: 500,
            checkpoint_every: 250,
            seed: 2018,
            sampler_learning_rate: 3e-5,
            logit_penalty: 0.003,
            selection_every: 50,
            firefly_clip: Some(2.0),
            finetune_learning_rate: 1e-4,
            stage1_spp: Some([1.0, 32.0]),
            stage1_lr_floor: Some(0.05),
            stage2_lr_floor: None,
            stage2_patch: None,
            stage2_denoiser: None,
            gradient_clip: Some(4.0),
            warm_start: None,
            selection_metric: SelectionMetric::ValidationLoss,
            baseline_pixel_alternatives: false,
            selection_resolvable: false,
            baseline_random_maps: 0.0,
            relative_mse_weight: 0.0,
            depth_encoding: dasr_nn::DepthEncoding::Log1p,
            colour_encoding: dasr_nn::ColourEncoding::Log1p,
            stage3_frozen_map: false,
            map_objective: MapObjective::EndToEnd,
            colour_permutation: false,
            extra_datasets: Vec::new(),
            stage1_validation_maps: Stage1ValidationMaps::RandomMaps,
            map_scale: 1,
        }
    }

    /// The paper's scale (Sec. 5): 512-pixel patches, 25 000 / 5 000 / 40 000 iterations,
    /// the paper's widths. Needs the `paper` dataset and a large machine.
    pub fn paper() -> Self {
        TrainProfile {
            name: "paper".into(),
            dataset: "paper".into(),
            architecture: ArchitectureChoice::Paper,
            patch: 512,
            learning_rate: 1e-4,
            stage1_iterations: 25_000,
            stage2_iterations: 5_000,
            stage3_iterations: 40_000,
            baseline_iterations: 20_000,
            validation_every: 1000,
            checkpoint_every: 500,
            stage1_spp: None,
            ..Self::default_profile()
        }
    }

    /// The default profile's denoiser with the per-pixel sample count as an input
    /// (`ArchitectureChoice::CpuKernelSpp`), warm-started from the default run's stage-1
    /// denoiser (the new channel starts at zero weight, so it starts from that network's
    /// quality) for 10 000 stage-1 iterations at 3e-4 falling to 1.5e-5; every phase
    /// selects on the validation views' rMSE, and the baselines' fine-tunes draw their
    /// inputs' alternatives per pixel. Runs in `runs/spp/`, exports to `models/spp/`
    /// (`cargo xtask train --profile spp`; evaluate with `--weights models/spp`).
    pub fn spp() -> Self {
        TrainProfile {
            learning_rate: 3e-4,
            baseline_pixel_alternatives: true,
            ..Self::from_default_stage1("spp", ArchitectureChoice::CpuKernelSpp)
        }
    }

    /// The spp profile whose baseline fine-tunes give half their patches stage-1 random maps
    /// (`baseline_random_maps`): an experiment on the Uniform fine-tune's failures
    /// (`docs/study.md` §2). Run it in a copy of the spp run with the baselines
    /// restarted (`cargo xtask train --restart`).
    pub fn spp_mixed_maps() -> Self {
        TrainProfile { name: "spp-mixed-maps".into(), baseline_random_maps: 0.5, ..Self::spp() }
    }

    /// The spp profile trained on the paper's loss plus 16 times the relative MSE of the
    /// linear images (`relative_mse_weight`) in every phase: stage 1 fine-tunes the spp
    /// run's stage-1 denoiser for 6 000 iterations at 1e-4 falling to 5e-6. Fine-tuned for
    /// 3 000 iterations, the weights 1, 4 and 16 lowered the test views' headroom at 4 spp
    /// from 8.36e-3 to 7.53e-3, 7.40e-3 and 7.34e-3 (OIDN 6.82e-3). Runs in
    /// `runs/spp-rmse/`, exports to `models/spp-rmse/`.
    pub fn spp_rmse() -> Self {
        TrainProfile {
            name: "spp-rmse".into(),
            relative_mse_weight: 16.0,
            stage1_iterations: 6_000,
            learning_rate: 1e-4,
            warm_start: Some("runs/spp/stage1-denoiser.safetensors".into()),
            ..Self::spp()
        }
    }

    /// `spp-rmse` made for scenes it has never seen: scale-invariant depth
    /// (`DepthEncoding::RelativeLog1p`) and exposure-invariant colour
    /// (`ColourEncoding::Exposure`) in every network, and the sampling map regressed onto the
    /// denoiser's error (`MapObjective::DenoiserError`, power 1, a quarter uniform, blur 2:
    /// the best oracle of `cargo xtask oracle-map`). Stage 1 fine-tunes the spp-rmse run's
    /// stage-1 denoiser 4 000 iterations at 1e-4 (only the two encodings change), stage 2 as
    /// spp-rmse, stage 3 fine-tunes Ours' denoiser 5 000 iterations on the fixed map
    /// (`stage3_frozen_map`), the baselines as spp-rmse.
    pub fn spp_rmse_invariant() -> Self {
        TrainProfile {
            name: "spp-rmse-invariant".into(),
            depth_encoding: dasr_nn::DepthEncoding::RelativeLog1p,
            colour_encoding: dasr_nn::ColourEncoding::Exposure,
            map_objective: MapObjective::DenoiserError { power: 1.0, uniform: 0.25, blur: 2 },
            stage3_frozen_map: true,
            stage3_iterations: 5_000,
            stage1_iterations: 4_000,
            warm_start: Some("runs/spp-rmse/stage1-denoiser.safetensors".into()),
            ..Self::spp_rmse()
        }
    }

    /// `spp-rmse-invariant` with the sampling map's regression fitted further: its training
    /// loss was still falling after 5 000 iterations at 3e-5 (0.376 at the start, 0.225 at
    /// 2 500, 0.205 at 5 000), so stage 2 runs 12 000 iterations at 3e-4 falling along a
    /// cosine to 1.5e-5. Stage 1 and the baselines are `spp-rmse-invariant`'s (they do not
    /// see the map): copy that run and restart stages 2 and 3 under this profile (`cargo
    /// xtask train --profile spp-error-map --restart stage2-sampling-map stage3-joint
    /// --adopt-profile`). Runs in `runs/spp-error-map/`.
    pub fn spp_error_map() -> Self {
        TrainProfile {
            name: "spp-error-map".into(),
            sampler_learning_rate: 3e-4,
            stage2_lr_floor: Some(0.05),
            stage2_iterations: 12_000,
            ..Self::spp_rmse_invariant()
        }
    }

    /// `spp-error-map` with stage 2 on whole 128-pixel views, two per batch
    /// (`stage2_patch`: 1.3 times the pixels of six 64-pixel patches), so that the map's
    /// target is normalised over the view as Eq. 1 is at deployment. Stage 1 and the
    /// baselines are `spp-rmse-invariant`'s: copy that run and restart stages 2 and 3 with
    /// `--adopt-profile` (`cargo xtask train --restart`). Runs in `runs/spp-error-map-views/`.
    pub fn spp_error_map_views() -> Self {
        TrainProfile { name: "spp-error-map-views".into(), stage2_patch: Some((128, 2)), ..Self::spp_error_map() }
    }

    /// `spp-error-map-views` with stage 2's map regressed onto the error of that run's
    /// fine-tuned Ours' denoiser (`stage2_denoiser`: the denoiser the map is deployed with,
    /// not stage 1's); stage 3 then fine-tunes stage 1's denoiser on the new map, the same
    /// number of updates as each baseline's. Stage 1 and the baselines are
    /// `spp-rmse-invariant`'s: copy `runs/spp-error-map-views` and restart stages 2 and 3
    /// with `--adopt-profile` (`cargo xtask train --restart`). Runs in `runs/spp-error-map-refit/`.
    pub fn spp_error_map_refit() -> Self {
        TrainProfile {
            name: "spp-error-map-refit".into(),
            stage2_denoiser: Some("runs/spp-error-map-views/stage3-denoiser.safetensors".into()),
            ..Self::spp_error_map_views()
        }
    }

    /// `spp-error-map-views` with every training patch in a random order of its colour
    /// channels (`colour_permutation`), for scenes outside the generator: stage 1
    /// fine-tunes that run's stage-1 denoiser another 4 000 iterations at 1e-4 (cosine to
    /// 5e-6), then the baselines, stage 2 and stage 3 as that run. Runs in
    /// `runs/spp-colour/`.
    pub fn spp_colour() -> Self {
        TrainProfile {
            name: "spp-colour".into(),
            colour_permutation: true,
            warm_start: Some("runs/spp-error-map-views/stage1-denoiser.safetensors".into()),
            ..Self::spp_error_map_views()
        }
    }

    /// `spp-colour` without the permutation: the control of its stage 1 (the same 4 000
    /// further iterations on the stored colours), so that what the permutation changes is
    /// told apart from what more training changes. Runs in `runs/spp-colour-control/`.
    pub fn spp_colour_control() -> Self {
        TrainProfile { name: "spp-colour-control".into(), colour_permutation: false, ..Self::spp_colour() }
    }

    /// `spp-colour-control` (4 000 further stage-1 iterations from `spp-error-map-views`'
    /// stage-1 denoiser at 1e-4, then that run's later phases) with the 96 training views of
    /// the second generator family (`extra_datasets = ["lamp-lit"]`) joined to the 128 of the
    /// rooms: whether a denoiser that sees two generators' scenes does better on scenes
    /// outside both. Validation: 8 views of each family. Runs in `runs/spp-lamp-lit/`.
    pub fn spp_lamp_lit() -> Self {
        TrainProfile {
            name: "spp-lamp-lit".into(),
            extra_datasets: vec!["lamp-lit".into(), "lamp-lit-validation".into()],
            ..Self::spp_colour_control()
        }
    }

    /// `spp-lamp-lit` with a longer, faster stage 1, as `spp-wide` needed to leave its start:
    /// 10 000 iterations at 3e-4 along a cosine to 1.5e-5 from the same stage-1 denoiser, on
    /// both families (4 000 at 1e-4 may be too short for a network to learn a second
    /// family's scenes). Runs in `runs/spp-lamp-lit-long/`.
    pub fn spp_lamp_lit_long() -> Self {
        TrainProfile {
            name: "spp-lamp-lit-long".into(),
            stage1_iterations: 10_000,
            learning_rate: 3e-4,
            ..Self::spp_lamp_lit()
        }
    }

    /// The control of `spp-lamp-lit-long`: the same 10 000 stage-1 iterations at 3e-4 from the
    /// same start on the rooms alone (selected on their 8 validation views), so that what the
    /// second family changes is told apart from what the longer, faster schedule does. Runs in
    /// `runs/spp-rooms-long/`.
    pub fn spp_rooms_long() -> Self {
        TrainProfile { name: "spp-rooms-long".into(), extra_datasets: Vec::new(), ..Self::spp_lamp_lit_long() }
    }

    /// `spp-lamp-lit-long` selected as it is deployed: stage 1 validated at uniform 4 spp
    /// (`Stage1ValidationMaps::Uniform`) on 48 views, the 8 rooms views every earlier run
    /// selected on, 32 further rooms views (`rooms-validation`) and the 8 lamp-lit views;
    /// later phases select on the same 48. Same start, schedule and training views. Runs in
    /// `runs/spp-select/` (2026-12-23, 89 minutes with the CPU shared): on the test views
    /// against the stores' references Ours / Uniform 0.844, 40 of 40; outside Ours 6.23
    /// (5.87 with the flips' mean, `dasr_eval::SelfEnsemble::Flips`; OIDN 6.06). Shipped since
    /// 2026-12-24 (commit 47032c2) with the flips' mean: Table 1 Ours / Uniform 0.832, Ours 6.13e-3 (OIDN 6.55).
    pub fn spp_select() -> Self {
        let mut p = Self::spp_lamp_lit_long();
        p.name = "spp-select".into();
        p.extra_datasets.push("rooms-validation".into());
        p.stage1_validation_maps = Stage1ValidationMaps::Uniform;
        p
    }

    /// `spp-select` with the wider denoiser (`ArchitectureChoice::CpuWideKernelSpp`, twice the
    /// FLOPs): stage 1 widens the shipped run's stage-1 denoiser (`dasr_nn::warm_start_weights`)
    /// and trains it 20 000 iterations at 3e-4 along a cosine to 1.5e-5 on both families, as
    /// `spp-wide` did on the rooms alone; selection and later phases as `spp-select`. Whether
    /// the shipped denoiser, no better in one pass than spp-error-map-views' on the test views after
    /// 10 000 further iterations on more scenes, is limited by its capacity. Runs in
    /// `runs/spp-select-wide/` (2026-12-24: stage 1 only, about 2 000 s, selected at 16 500,
    /// validation rMSE 8.99e-3 → 8.76e-3; stage 2 was stopped at its start and resumes). As the
    /// Uniform denoiser, one pass, against the narrow stage 1 it widens: test views 7.33e-3
    /// against 7.44 at 4 spp (OIDN 6.82), outside 8.05 against 8.20 (OIDN 6.06) — 1.6–1.8 %
    /// for twice the FLOPs, as `spp-wide` found on the rooms alone.
    pub fn spp_select_wide() -> Self {
        TrainProfile {
            name: "spp-select-wide".into(),
            architecture: ArchitectureChoice::CpuWideKernelSpp,
            stage1_iterations: 20_000,
            warm_start: Some("runs/spp-select/stage1-denoiser.safetensors".into()),
            ..Self::spp_select()
        }
    }

    /// `spp-error-map-views` with the wider denoiser (`ArchitectureChoice::CpuWideKernelSpp`):
    /// stage 1 widens that run's stage-1 denoiser (`dasr_nn::warm_start_weights`: it starts
    /// computing what that network did) and trains it 20 000 iterations at 3e-4 falling along
    /// a cosine to 1.5e-5 (the new channels start from nothing: with 4 000, its validation
    /// never beat the start and its training loss was 0.6 % below the narrow control's over
    /// the last 500); the baselines, stage 2 and stage 3 as that run. Runs in `runs/spp-wide/`.
    /// Stage 1 (2 017 s, selected at 20 000) as the Uniform denoiser: 7.39e-3 on the test views
    /// at 4 spp against 7.54e-3 for the narrow control's 4 000 further iterations, 8.40e-3 on
    /// the outside scenes against 8.50e-3 (OIDN 6.06e-3); its later phases were not run.
    pub fn spp_wide() -> Self {
        TrainProfile {
            name: "spp-wide".into(),
            architecture: ArchitectureChoice::CpuWideKernelSpp,
            stage1_iterations: 20_000,
            learning_rate: 3e-4,
            warm_start: Some("runs/spp-error-map-views/stage1-denoiser.safetensors".into()),
            ..Self::spp_error_map_views()
        }
    }

    /// The default profile's denoiser with the filtered pyramid (`ArchitectureChoice::
    /// CpuKernelCascade`: each coarser scale filters the finer scale's filtered result, so a
    /// firefly the finest kernels leave out reaches no coarser scale). Its parameters have
    /// the default denoiser's layout, so stage 1 starts from the default run's stage-1
    /// weights, but they do not transfer (6-7x its error at the start): 10 000 stage-1
    /// iterations at the default 1e-3 falling to 5e-5, every phase selecting on the
    /// validation views' rMSE. Runs in `runs/cascade/`, exports to `models/cascade/`.
    pub fn cascade() -> Self {
        Self::from_default_stage1("cascade", ArchitectureChoice::CpuKernelCascade)
    }

    /// A denoiser experiment on the default profile: `architecture`, warm-started from the
    /// default run's stage-1 denoiser, 10 000 stage-1 iterations, every phase selecting on
    /// the validation views' rMSE.
    fn from_default_stage1(name: &str, architecture: ArchitectureChoice) -> Self {
        TrainProfile {
            name: name.into(),
            architecture,
            stage1_iterations: 10_000,
            warm_start: Some("runs/default/stage1-denoiser.safetensors".into()),
            selection_metric: SelectionMetric::ValidationRmse,
            ..Self::default_profile()
        }
    }

    /// Seconds on the `tiny` dataset: for tests and smoke runs.
    pub fn tiny() -> Self {
        TrainProfile {
            name: "tiny".into(),
            dataset: "tiny".into(),
            architecture: ArchitectureChoice::Cpu,
            patch: 32,
            batch: 2,
            stage1_iterations: 6,
            stage2_iterations: 4,
            stage3_iterations: 6,
            baseline_iterations: 3,
            validation_every: 3,
            checkpoint_every: 2,
            selection_every: 2,
            ..Self::default_profile()
        }
    }

    /// Every named profile and its constructor: [`TrainProfile::by_name`] and
    /// [`TrainProfile::names`] both read this one table.
    const NAMED: &'static [(&'static str, fn() -> TrainProfile)] = &[
        ("default", Self::default_profile),
        ("paper", Self::paper),
        ("tiny", Self::tiny),
        ("spp", Self::spp),
        ("cascade", Self::cascade),
        ("spp-mixed-maps", Self::spp_mixed_maps),
        ("spp-rmse", Self::spp_rmse),
        ("spp-rmse-invariant", Self::spp_rmse_invariant),
        ("spp-error-map", Self::spp_error_map),
        ("spp-error-map-views", Self::spp_error_map_views),
        ("spp-error-map-refit", Self::spp_error_map_refit),
        ("spp-colour", Self::spp_colour),
        ("spp-colour-control", Self::spp_colour_control),
        ("spp-wide", Self::spp_wide),
        ("spp-lamp-lit", Self::spp_lamp_lit),
        ("spp-lamp-lit-long", Self::spp_lamp_lit_long),
        ("spp-rooms-long", Self::spp_rooms_long),
        ("spp-select", Self::spp_select),
        ("spp-select-wide", Self::spp_select_wide),
    ];

    /// Every name [`TrainProfile::by_name`] knows.
    pub fn names() -> impl Iterator<Item = &'static str> {
        Self::NAMED.iter().map(|(name, _)| *name)
    }

    /// A profile by name.
    pub fn by_name(name: &str) -> Option<Self> {
        Self::NAMED.iter().find(|(n, _)| *n == name).map(|(_, make)| make())
    }

    /// True when a run started under `self` may continue under `other`: everything
    /// but the iteration counts and the validation and checkpoint cadence is equal, so
    /// a run can be extended (or cut short) without changing what it computes.
    pub fn same_run(&self, other: &TrainProfile) -> bool {
        let strip = |p: &TrainProfile| TrainProfile {
            stage1_iterations: 0,
            stage2_iterations: 0,
            stage3_iterations: 0,
            baseline_iterations: 0,
            validation_every: 1,
            checkpoint_every: 1,
            selection_every: 1,
            ..p.clone()
        };
        strip(self) == strip(other)
    }

    /// How many updates each denoiser fine-tuned from stage 1 gets: `(stage 3's, each
    /// baseline's)`. Stage 3 updates its denoiser on every other iteration. Equal numbers
    /// make the methods' denoisers equally trained, so that Table 1 compares sampling maps.
    pub fn denoiser_updates(&self) -> (u64, u64) {
        let ours = if self.stage3_frozen_map { self.stage3_iterations } else { self.stage3_iterations / 2 };
        (ours, self.baseline_iterations)
    }

    /// Checks the numbers make a run.
    pub fn validate(&self) -> crate::Result<()> {
        let bad = |m: String| Err(crate::TrainError::Config(format!("training profile `{}`: {m}", self.name)));
        if self.patch == 0 || self.batch == 0 {
            return bad(format!("patch ({}) and batch ({}) must be positive", self.patch, self.batch));
        }
        if !(1..=8).contains(&self.map_scale) {
            return bad(format!("map_scale ({}) must be 1 to 8", self.map_scale));
        }
        if let Some((patch, batch)) = self.stage2_patch {
            if patch == 0 || batch == 0 {
                return bad(format!("stage-2 patch ({patch}) and batch ({batch}) must be positive"));
            }
        }
        if self.stage1_validation_maps == Stage1ValidationMaps::Uniform && self.average_additional.fract() != 0.0 {
            return bad(format!(
                "stage 1 validated at uniform 1 + average_additional spp needs a whole number ({})",
                self.average_additional
            ));
        }
        if let MapObjective::DenoiserError { power, uniform, blur } = self.map_objective {
            if self.average_additional.fract() != 0.0 {
                return bad(format!(
                    "map objective denoiser-error measures the denoiser on a uniform render of 1 + \
                     average_additional spp, so average_additional ({}) must be a whole number",
                    self.average_additional
                ));
            }
            if !(power.is_finite() && power > 0.0) || !(0.0..1.0).contains(&uniform) || blur > 32 {
                return bad(format!(
                    "map objective denoiser-error needs a finite power > 0 ({power}), uniform in [0, 1) ({uniform}) \
                     and blur <= 32 ({blur})"
                ));
            }
        }
        if !(0.0..=1.0).contains(&self.baseline_random_maps) {
            return bad(format!("baseline_random_maps ({}) must be a share in [0, 1]", self.baseline_random_maps));
        }
        for (what, lr) in [
            ("learning rate", self.learning_rate),
            ("sampler learning rate", self.sampler_learning_rate),
            ("fine-tuning learning rate", self.finetune_learning_rate),
        ] {
            if !(lr.is_finite() && lr > 0.0) {
                return bad(format!("{what} {lr} must be finite and positive"));
            }
        }
        if !(self.relative_mse_weight.is_finite() && self.relative_mse_weight >= 0.0) {
            return bad(format!("relative_mse_weight ({}) must be finite and >= 0", self.relative_mse_weight));
        }
        if self.firefly_clip.is_some_and(|k| !(k.is_finite() && k >= 1.0)) {
            return bad(format!("firefly clip {:?} must be finite and >= 1", self.firefly_clip));
        }
        if !(self.logit_penalty.is_finite() && self.logit_penalty >= 0.0) {
            return bad(format!("logit penalty {} must be finite and >= 0", self.logit_penalty));
        }
        if !(self.average_additional.is_finite() && self.average_additional >= 0.0) {
            return bad(format!("average additional samples {} must be finite and >= 0", self.average_additional));
        }
        if self.stage1_lr_floor.is_some_and(|f| !(f.is_finite() && f > 0.0 && f <= 1.0)) {
            return bad(format!("stage-1 learning-rate floor {:?} must be in (0, 1]", self.stage1_lr_floor));
        }
        if self.stage2_lr_floor.is_some_and(|f| !(f.is_finite() && f > 0.0 && f <= 1.0)) {
            return bad(format!("stage-2 learning-rate floor {:?} must be in (0, 1]", self.stage2_lr_floor));
        }
        if self.gradient_clip.is_some_and(|k| !(k.is_finite() && k >= 1.0)) {
            return bad(format!("gradient clip {:?} must be finite and >= 1", self.gradient_clip));
        }
        if let Some([lo, hi]) = self.stage1_spp {
            if !(lo.is_finite() && hi.is_finite() && lo >= 1.0 && hi >= lo) {
                return bad(format!("stage-1 spp range [{lo}, {hi}] must be finite with 1 <= low <= high"));
            }
        }
        if self.random_map_downscale == 0
            || self.validation_every == 0
            || self.checkpoint_every == 0
            || self.selection_every == 0
        {
            return bad(
                "random_map_downscale, validation_every, checkpoint_every and selection_every must be positive".into(),
            );
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_run_continues_only_under_the_same_computation() {
        let p = TrainProfile::default_profile();
        let longer = TrainProfile { stage3_iterations: 40_000, checkpoint_every: 10, selection_every: 7, ..p.clone() };
        assert!(p.same_run(&longer), "more iterations or another cadence continue the run");
        for other in [
            TrainProfile { learning_rate: 1e-4, ..p.clone() },
            TrainProfile { sampler_learning_rate: 1e-4, ..p.clone() },
            TrainProfile { finetune_learning_rate: 1e-3, ..p.clone() },
            TrainProfile { logit_penalty: 0.0, ..p.clone() },
            TrainProfile { firefly_clip: None, ..p.clone() },
            TrainProfile { patch: 32, ..p.clone() },
            TrainProfile { stage1_spp: None, ..p.clone() },
            TrainProfile { stage1_lr_floor: Some(0.1), ..p.clone() },
            TrainProfile { stage2_lr_floor: Some(0.1), ..p.clone() },
            TrainProfile { stage2_patch: Some((128, 2)), ..p.clone() },
            TrainProfile { gradient_clip: None, ..p.clone() },
            TrainProfile { relative_mse_weight: 1.0, ..p.clone() },
            TrainProfile { depth_encoding: dasr_nn::DepthEncoding::RelativeLog1p, ..p.clone() },
            TrainProfile { colour_encoding: dasr_nn::ColourEncoding::Exposure, ..p.clone() },
            TrainProfile { stage3_frozen_map: true, ..p.clone() },
            TrainProfile {
                map_objective: MapObjective::DenoiserError { power: 1.0, uniform: 0.25, blur: 2 },
                ..p.clone()
            },
            TrainProfile { architecture: ArchitectureChoice::Cpu, ..p.clone() },
            TrainProfile { seed: 1, ..p.clone() },
            TrainProfile::paper(),
        ] {
            assert!(!p.same_run(&other), "{other:?}");
        }
        for q in [TrainProfile::default_profile(), TrainProfile::paper(), TrainProfile::tiny()] {
            q.validate().unwrap();
            assert_eq!(TrainProfile::by_name(&q.name), Some(q));
        }
        for (power, uniform) in [(0.0, 0.25), (f64::NAN, 0.25), (1.0, 1.0), (1.0, -0.1)] {
            let bad =
                TrainProfile { map_objective: MapObjective::DenoiserError { power, uniform, blur: 2 }, ..p.clone() };
            assert!(bad.validate().unwrap_err().to_string().contains("denoiser-error"), "{power} {uniform}");
        }
        let half = TrainProfile { average_additional: 2.5, ..TrainProfile::spp_rmse_invariant() };
        assert!(half.validate().unwrap_err().to_string().contains("whole number"));
        for w in [-0.5, f64::NAN, f64::INFINITY] {
            let bad = TrainProfile { relative_mse_weight: w, ..p.clone() };
            assert!(bad.validate().unwrap_err().to_string().contains("relative_mse_weight"), "{w}");
        }
    }

    #[test]
    fn a_field_this_build_does_not_know_is_an_error_and_a_missing_one_its_default() {
        let p = TrainProfile::spp_rmse();
        let mut v = serde_json::to_value(&p).unwrap();
        let back: TrainProfile = serde_json::from_value(v.clone()).unwrap();
        assert_eq!(back, p);
        v["a_future_field"] = serde_json::json!(1.0);
        let e = serde_json::from_value::<TrainProfile>(v.clone()).unwrap_err().to_string();
        assert!(e.contains("a_future_field"), "{e}");
        // a checkpoint written before a field existed reads it as its default
        let mut old = serde_json::to_value(TrainProfile::default_profile()).unwrap();
        old.as_object_mut().unwrap().remove("relative_mse_weight");
        assert_eq!(serde_json::from_value::<TrainProfile>(old.clone()).unwrap().relative_mse_weight, 0.0);
        old.as_object_mut().unwrap().remove("depth_encoding");
        old.as_object_mut().unwrap().remove("map_objective");
        old.as_object_mut().unwrap().remove("colour_encoding");
        let v = serde_json::to_value(TrainProfile::spp_rmse_invariant()).unwrap();
        assert_eq!(v["map_objective"]["type"], "denoiser-error", "{v}");
        assert_eq!(serde_json::from_value::<TrainProfile>(v).unwrap(), TrainProfile::spp_rmse_invariant());
        let back = serde_json::from_value::<TrainProfile>(old).unwrap();
        assert_eq!((back.depth_encoding, back.map_objective), (dasr_nn::DepthEncoding::Log1p, MapObjective::EndToEnd));
        assert_eq!(back.colour_encoding, dasr_nn::ColourEncoding::Log1p);
    }

    #[test]
    fn every_named_profile_trains_each_method_s_denoiser_equally() {
        let names: Vec<&str> = TrainProfile::names().collect();
        assert!(names.iter().enumerate().all(|(i, n)| !names[..i].contains(n)), "a name twice: {names:?}");
        assert_eq!(TrainProfile::by_name("no-such-profile"), None);
        for name in TrainProfile::names() {
            let p = TrainProfile::by_name(name).expect("a named profile");
            assert_eq!(p.name, name);
            p.validate().expect("a named profile is valid");
            let (ours, baseline) = p.denoiser_updates();
            assert_eq!(
                ours, baseline,
                "profile {}: stage 3 gives its denoiser {ours} updates, each baseline {baseline}",
                p.name
            );
        }
        let unequal = TrainProfile { stage3_iterations: 5_000, ..TrainProfile::default_profile() };
        // Every dataset a named profile trains on exists, and an extra one's views are the
        // size of the main dataset's (patches of both are drawn alike).
        for p in TrainProfile::names().map(|n| TrainProfile::by_name(n).unwrap()) {
            let main = dasr_simulator::dataset::DatasetProfile::by_name(&p.dataset).expect("the profile's dataset");
            for extra in &p.extra_datasets {
                let e = dasr_simulator::dataset::DatasetProfile::by_name(extra).expect("an extra dataset");
                assert!(e.train_views + e.validation_views > 0, "{}: {extra} has no views", p.name);
                assert_eq!((e.width, e.height, &e.layout), (main.width, main.height, &main.layout), "{}", p.name);
            }
        }
        assert_eq!(TrainProfile::spp_lamp_lit().extra_datasets, ["lamp-lit", "lamp-lit-validation"]);
        assert_eq!(unequal.denoiser_updates(), (2_500, 5_000));
        let frozen = TrainProfile { stage3_frozen_map: true, ..unequal };
        assert_eq!(frozen.denoiser_updates(), (5_000, 5_000));
    }
}
