//! `TrainProfile`: the size of a training run — architecture, patch size, iteration
//! counts per stage, validation and checkpoint cadence, and every setting of its losses and
//! selection. The schema of a training profile file (`profiles/training/*.toml`,
//! [`TrainProfile::from_toml_file`]; `crate::profiles` resolves names): every field is
//! documented here and in `profiles/README.md`, and a field this build does not know is an
//! error. The code holds one profile of its own, `tiny` (seconds, for tests and smoke runs).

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
    /// `CpuKernelSpp` with a fifth kernel scale (`dasr_nn::CpuKernelSpp5Denoiser`): a
    /// footprint of radius 47 rather than 23 at the same U-Net cost.
    #[serde(rename = "cpu-kernel-spp-5-scales")]
    CpuKernelSpp5,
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
    /// steps (the probe `sampler_probe`, `docs/study.md` §3–4).
    #[serde(default = "defaults::sampler_learning_rate")]
    pub sampler_learning_rate: f64,
    /// Weight of the penalty `mean(x^2)` on the sampling network's centred logits, added
    /// to its loss. The renderer gradient overestimates what spreading the samples gains
    /// (measured on the validation views with the probe `oracle_map` (`docs/study.md` §3): it predicts a
    /// slope 9x too steep at the uniform map and stays negative where the true loss has
    /// turned up), so without a restoring force the map keeps spreading past the optimum.
    /// With [`TrainProfile::firefly_clip`] the estimate is about 3x smaller and corrects
    /// itself past the optimum, so the penalty is lighter: 0.01 held the logits' spread at
    /// 0.05 (a uniform map), 0.003 let it reach 0.2 without running away in 600 steps
    /// (the probe `sampler_probe`; without a penalty it ran away after 450).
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
    /// with 2 it turned positive near the true minimum (the probe `oracle_map`;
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
    /// Stage 1 adds the relative MSE (`relative_mse_weight`) to its loss only from this
    /// iteration on, training with the paper's loss alone before (0: from the start). The
    /// shipped chain's stage 1 trained 50 000 iterations on the paper's loss before the
    /// relative MSE joined; the later phases always use `relative_mse_weight`.
    #[serde(default)]
    pub stage1_relative_mse_from: u64,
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
    /// How the exported networks run (`[inference]`: `self_ensemble`, `emission`,
    /// `precision`, `map_scale`), written by the export as the models directory's
    /// `inference.json`. Its `emission` is also what every phase's denoiser filters:
    /// `kept-out` trains with each render's directly seen emission kept out of the filtered
    /// signal and added back (the views must store their emission: built since it was
    /// stored), as it then runs; `filtered` (the default, the runs before the field
    /// existed) filters the whole colour.
    #[serde(default)]
    pub inference: dasr::InferenceConfig,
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
    /// The value of the profiles before the field existed.
    pub fn sampler_learning_rate() -> f64 {
        3e-5
    }
    pub fn logit_penalty() -> f64 {
        0.01 // the first runs' value
    }
    /// The value of the profiles before the field existed.
    pub fn selection_every() -> u64 {
        50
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
    /// Seconds on the `tiny` dataset, for tests and smoke runs: the one profile built into
    /// the code (every other is a file under `profiles/training/`). CPU widths, the paper's
    /// loss, end-to-end map training, every phase a few iterations.
    pub fn tiny() -> Self {
        TrainProfile {
            name: "tiny".into(),
            dataset: "tiny".into(),
            architecture: ArchitectureChoice::Cpu,
            patch: 32,
            batch: 2,
            learning_rate: 1e-3,
            stage1_iterations: 6,
            stage2_iterations: 4,
            stage3_iterations: 6,
            baseline_iterations: 3,
            average_additional: 3.0,
            random_map_downscale: 8,
            validation_every: 3,
            checkpoint_every: 2,
            seed: 2018,
            sampler_learning_rate: 3e-5,
            logit_penalty: 0.003,
            selection_every: 2,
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
            stage1_relative_mse_from: 0,
            depth_encoding: dasr_nn::DepthEncoding::Log1p,
            colour_encoding: dasr_nn::ColourEncoding::Log1p,
            stage3_frozen_map: false,
            map_objective: MapObjective::EndToEnd,
            colour_permutation: false,
            extra_datasets: Vec::new(),
            stage1_validation_maps: Stage1ValidationMaps::RandomMaps,
            map_scale: 1,
            inference: dasr::InferenceConfig::default(),
        }
    }

    /// Whether every phase's denoiser keeps the directly seen emission out of what it filters
    /// (`inference.emission` `kept-out`, or `filtered-apart`: the kernels filter it apart).
    pub fn emission_kept_out(&self) -> bool {
        self.inference.emission != dasr::EmissionHandling::Filtered
    }

    /// A profile built into the code by name: only `tiny`.
    pub fn builtin(name: &str) -> Option<Self> {
        (name == "tiny").then(Self::tiny)
    }

    /// Reads a training profile file (TOML, the fields of [`TrainProfile`]) and checks it
    /// ([`TrainProfile::validate`]). An unknown field, a missing one, a value out of range or
    /// a `name` other than the file's stem is an error naming the file and the field.
    pub fn from_toml_file(path: &std::path::Path) -> crate::Result<Self> {
        let bad = |m: String| crate::TrainError::Config(format!("training profile {}: {m}", path.display()));
        let text = std::fs::read_to_string(path).map_err(|e| bad(e.to_string()))?;
        let profile: TrainProfile = toml::from_str(&text).map_err(|e| bad(e.to_string()))?;
        let stem = path.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default();
        if profile.name != stem {
            return Err(bad(format!("name = \"{}\" must be the file's stem, \"{stem}\"", profile.name)));
        }
        profile.check().map_err(bad)?;
        Ok(profile)
    }

    /// The fields whose values differ between two profiles, by name (for messages).
    pub fn differing_fields(&self, other: &TrainProfile) -> Vec<String> {
        let (a, b) = (serde_json::to_value(self), serde_json::to_value(other));
        let (Ok(serde_json::Value::Object(a)), Ok(serde_json::Value::Object(b))) = (a, b) else {
            return Vec::new();
        };
        a.keys().chain(b.keys().filter(|k| !a.contains_key(*k))).filter(|k| a.get(*k) != b.get(*k)).cloned().collect()
    }

    /// True when a run started under `self` may continue under `other`: everything
    /// but the iteration counts and the validation and checkpoint cadence is equal, so
    /// a run can be extended (or cut short) without changing what it computes.
    pub fn same_run(&self, other: &TrainProfile) -> bool {
        // of the inference settings only the emission changes what training computes
        let strip = |p: &TrainProfile| TrainProfile {
            inference: dasr::InferenceConfig { emission: p.inference.emission, ..Default::default() },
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
        self.check().map_err(|m| crate::TrainError::Config(format!("training profile `{}`: {m}", self.name)))
    }

    /// What is out of range, naming the field and its allowed range.
    fn check(&self) -> Result<(), String> {
        let bad = |m: String| Err(m);
        if self.name.is_empty() || self.dataset.is_empty() {
            return bad("name and dataset must not be empty".into());
        }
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
        if self.stage1_relative_mse_from > self.stage1_iterations {
            return bad(format!(
                "stage1_relative_mse_from ({}) must be at most stage1_iterations ({})",
                self.stage1_relative_mse_from, self.stage1_iterations
            ));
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

    /// A profile with every optional setting of the shipped recipe on.
    fn recipe_like() -> TrainProfile {
        TrainProfile {
            name: "recipe-like".into(),
            architecture: ArchitectureChoice::CpuKernelSpp,
            relative_mse_weight: 16.0,
            depth_encoding: dasr_nn::DepthEncoding::RelativeLog1p,
            colour_encoding: dasr_nn::ColourEncoding::Exposure,
            map_objective: MapObjective::DenoiserError { power: 1.0, uniform: 0.25, blur: 2 },
            stage3_frozen_map: true,
            stage2_patch: Some((128, 2)),
            stage2_lr_floor: Some(0.05),
            stage1_validation_maps: Stage1ValidationMaps::Uniform,
            extra_datasets: vec!["lamp-lit".into()],
            map_scale: 2,
            ..TrainProfile::tiny()
        }
    }

    #[test]
    fn a_run_continues_only_under_the_same_computation() {
        let p = recipe_like();
        let longer = TrainProfile { stage3_iterations: 40_000, checkpoint_every: 10, selection_every: 7, ..p.clone() };
        assert!(p.same_run(&longer), "more iterations or another cadence continue the run");
        for other in [
            TrainProfile { learning_rate: 1e-4, ..p.clone() },
            TrainProfile { sampler_learning_rate: 1e-4, ..p.clone() },
            TrainProfile { finetune_learning_rate: 1e-3, ..p.clone() },
            TrainProfile { logit_penalty: 0.0, ..p.clone() },
            TrainProfile { firefly_clip: None, ..p.clone() },
            TrainProfile { patch: 16, ..p.clone() },
            TrainProfile { stage1_spp: None, ..p.clone() },
            TrainProfile { stage1_lr_floor: Some(0.1), ..p.clone() },
            TrainProfile { stage2_lr_floor: Some(0.1), ..p.clone() },
            TrainProfile { stage2_patch: Some((64, 2)), ..p.clone() },
            TrainProfile { gradient_clip: None, ..p.clone() },
            TrainProfile { relative_mse_weight: 1.0, ..p.clone() },
            TrainProfile { stage1_relative_mse_from: 1, ..p.clone() },
            TrainProfile { depth_encoding: dasr_nn::DepthEncoding::Log1p, ..p.clone() },
            TrainProfile { colour_encoding: dasr_nn::ColourEncoding::Log1p, ..p.clone() },
            TrainProfile { stage3_frozen_map: false, ..p.clone() },
            TrainProfile { map_objective: MapObjective::EndToEnd, ..p.clone() },
            TrainProfile { architecture: ArchitectureChoice::Cpu, ..p.clone() },
            TrainProfile { map_scale: 1, ..p.clone() },
            TrainProfile { seed: 1, ..p.clone() },
        ] {
            assert!(!p.same_run(&other), "{other:?}");
            assert!(!p.differing_fields(&other).is_empty());
        }
        assert_eq!(p.differing_fields(&TrainProfile { seed: 1, ..p.clone() }), ["seed"]);
        for q in [TrainProfile::tiny(), recipe_like()] {
            q.validate().unwrap();
        }
        assert_eq!(TrainProfile::builtin("tiny"), Some(TrainProfile::tiny()));
        assert_eq!(TrainProfile::builtin("default"), None, "every other profile is a file");
        for (power, uniform) in [(0.0, 0.25), (f64::NAN, 0.25), (1.0, 1.0), (1.0, -0.1)] {
            let bad =
                TrainProfile { map_objective: MapObjective::DenoiserError { power, uniform, blur: 2 }, ..p.clone() };
            assert!(bad.validate().unwrap_err().to_string().contains("denoiser-error"), "{power} {uniform}");
        }
        let half = TrainProfile { average_additional: 2.5, ..p.clone() };
        assert!(half.validate().unwrap_err().to_string().contains("whole number"));
        for w in [-0.5, f64::NAN, f64::INFINITY] {
            let bad = TrainProfile { relative_mse_weight: w, ..p.clone() };
            assert!(bad.validate().unwrap_err().to_string().contains("relative_mse_weight"), "{w}");
        }
        let late = TrainProfile { stage1_relative_mse_from: p.stage1_iterations + 1, ..p.clone() };
        assert!(late.validate().unwrap_err().to_string().contains("stage1_relative_mse_from"));
        TrainProfile { stage1_relative_mse_from: p.stage1_iterations, ..p.clone() }.validate().unwrap();
    }

    #[test]
    fn a_field_this_build_does_not_know_is_an_error_and_a_missing_one_its_default() {
        let p = recipe_like();
        let mut v = serde_json::to_value(&p).unwrap();
        let back: TrainProfile = serde_json::from_value(v.clone()).unwrap();
        assert_eq!(back, p);
        v["a_future_field"] = serde_json::json!(1.0);
        let e = serde_json::from_value::<TrainProfile>(v.clone()).unwrap_err().to_string();
        assert!(e.contains("a_future_field"), "{e}");
        // a checkpoint written before a field existed reads it as its default
        let mut old = serde_json::to_value(TrainProfile::tiny()).unwrap();
        for field in [
            "relative_mse_weight",
            "stage1_relative_mse_from",
            "depth_encoding",
            "map_objective",
            "colour_encoding",
            "map_scale",
        ] {
            old.as_object_mut().unwrap().remove(field);
        }
        let v = serde_json::to_value(&p).unwrap();
        assert_eq!(v["map_objective"]["type"], "denoiser-error", "{v}");
        let back = serde_json::from_value::<TrainProfile>(old).unwrap();
        assert_eq!((back.depth_encoding, back.map_objective), (dasr_nn::DepthEncoding::Log1p, MapObjective::EndToEnd));
        assert_eq!(
            (back.colour_encoding, back.relative_mse_weight, back.map_scale),
            (dasr_nn::ColourEncoding::Log1p, 0.0, 1)
        );
    }

    #[test]
    fn a_profile_file_is_read_whole_and_refused_naming_the_file_and_the_field() {
        let dir = std::env::temp_dir().join(format!("dasr-profile-file-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let text = toml::to_string(&recipe_like()).unwrap();
        let path = dir.join("recipe-like.toml");
        std::fs::write(&path, &text).unwrap();
        assert_eq!(TrainProfile::from_toml_file(&path).unwrap(), recipe_like());
        let cases = [
            (format!("{text}\nlearning_rat = 1e-3\n"), "unknown field `learning_rat`"),
            (text.replace("map_scale = 2", "map_scale = 9"), "map_scale (9) must be 1 to 8"),
            (text.replace("patch = 32\n", ""), "missing field `patch`"),
            (text.replace("batch = 2", "batch = -2"), "batch"),
        ];
        for (body, want) in cases {
            std::fs::write(&path, body).unwrap();
            let e = TrainProfile::from_toml_file(&path).unwrap_err().to_string();
            assert!(e.contains(want) && e.contains("recipe-like.toml"), "{want}: {e}");
        }
        let renamed = dir.join("other-name.toml");
        std::fs::write(&renamed, &text).unwrap();
        let e = TrainProfile::from_toml_file(&renamed).unwrap_err().to_string();
        assert!(e.contains("must be the file's stem, \"other-name\""), "{e}");
        let e = TrainProfile::from_toml_file(&dir.join("absent.toml")).unwrap_err().to_string();
        assert!(e.contains("absent.toml"), "{e}");
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn the_tiny_profile_trains_each_method_s_denoiser_equally() {
        let (ours, baseline) = TrainProfile::tiny().denoiser_updates();
        assert_eq!(ours, baseline, "tiny: stage 3 updates its denoiser {ours} times");
        let unequal = TrainProfile { stage3_iterations: 5_000, baseline_iterations: 5_000, ..TrainProfile::tiny() };
        assert_eq!(unequal.denoiser_updates(), (2_500, 5_000));
        let frozen = TrainProfile { stage3_frozen_map: true, ..unequal };
        assert_eq!(frozen.denoiser_updates(), (5_000, 5_000));
    }
}
