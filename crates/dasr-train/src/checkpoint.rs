//! Checkpoints: the whole state of a run in one safetensors file — every live network's
//! parameters and Adam moments as tensors, and the rest (profile, dataset key, phase,
//! iteration, loss history, finished phases) as JSON metadata, with a checksum of all of it
//! (the weight files' [`dasr_nn::weights::CHECKSUM_KEY`], scheme
//! [`dasr_nn::weights::FULL_CHECKSUM_SCHEME`]) verified on load.
//! Written to a temporary file and renamed, so a killed run always finds either the
//! previous checkpoint or the new one, whole.

use std::collections::HashMap;
use std::path::Path;

use serde::{Deserialize, Serialize};

use dasr_nn::weights::{file_checksum, verify_checksum, CHECKSUM_KEY};

use crate::adam::{Adam, AdamConfig};
use crate::error::{io, Result, TrainError};
use crate::profile::TrainProfile;

/// Value of the `format` metadata key: checkpoints of this format carry the full checksum.
pub const FORMAT: &str = "dasr-train-checkpoint/2";

/// The format of checkpoints whose checksum covers the tensors only: still loaded.
pub const LEGACY_FORMAT: &str = "dasr-train-checkpoint/1";

/// One point of a loss curve.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct LossRecord {
    /// Phase name.
    pub phase: String,
    /// Iteration within the phase (the last of the averaged window).
    pub iteration: u64,
    /// Which network the loss trains (`denoiser` or `sampling-map`).
    pub network: String,
    /// Mean training loss over the window (NaN-free: skipped steps are not counted).
    pub train_loss: Option<f64>,
    /// Validation loss at this iteration, when measured.
    pub validation_loss: Option<f64>,
    /// The test metric on the validation views at this iteration (mean relative MSE of the
    /// denoised images against their references, as `dasr_eval::metrics::rmse`), when
    /// measured (not recorded by runs before 2026-12-17, commit 80989ec).
    #[serde(default)]
    pub validation_rmse: Option<f64>,
    /// Wall-clock seconds since the run started (summed over the processes that resumed it).
    pub elapsed_seconds: f64,
}

/// What a finished phase left behind, and where it selected its networks: the records a
/// model manifest carries too (`dasr::manifest`).
pub use dasr::manifest::{PhaseResult, Selection};

/// The JSON part of a checkpoint.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RunState {
    /// The profile the run started with.
    pub profile: TrainProfile,
    /// Key of the dataset it trains on.
    pub dataset_key: String,
    /// Keys of the datasets joined to it (`TrainProfile::extra_datasets`; absent in runs
    /// begun before they were recorded).
    #[serde(default)]
    pub extra_dataset_keys: Vec<String>,
    /// Input normalisation shared by all networks.
    pub normalisation: dasr_nn::InputNormalisation,
    /// Phases finished, in order.
    pub finished: Vec<PhaseResult>,
    /// The phase in progress and the iterations of it done.
    pub phase: Option<String>,
    /// Iterations of the current phase done.
    pub iteration: u64,
    /// Running sums of the current window: loss sum, steps.
    pub window: (f64, u64),
    /// Steps of the current phase skipped for non-finite values.
    pub skipped: u64,
    /// Consecutive skipped steps.
    pub consecutive_skips: u32,
    /// Seconds of the current phase so far.
    pub phase_seconds: f64,
    /// Seconds of the whole run so far.
    pub elapsed_seconds: f64,
    /// Adam step counts of the live networks, by network name.
    pub adam_steps: HashMap<String, u64>,
    /// The loss curves.
    pub history: Vec<LossRecord>,
    /// The last validation loss of the current phase.
    pub last_validation: Option<f64>,
    /// The best validation so far in the phase; its networks are kept in
    /// the checkpoint as `best-<network>`.
    #[serde(default)]
    pub best: Option<Selection>,
    /// The validation views' rMSE, one per view, of the phase's starting networks (for
    /// `TrainProfile::selection_resolvable`); empty in phases begun before it was recorded.
    #[serde(default)]
    pub start_views: Vec<f64>,
}

/// A live network in a checkpoint: parameters and Adam state.
#[derive(Clone, Debug, PartialEq)]
pub struct NetworkState {
    /// Network name (`denoiser`, `sampling-map`).
    pub name: String,
    /// Flat parameters.
    pub params: Vec<f32>,
    /// Optimiser state (absent for frozen networks).
    pub adam: Option<Adam>,
}

fn f32_bytes(v: &[f32]) -> Vec<u8> {
    v.iter().flat_map(|x| x.to_le_bytes()).collect()
}

/// Writes a checkpoint atomically.
pub fn save(path: &Path, state: &RunState, networks: &[NetworkState]) -> Result<()> {
    let mut bufs: Vec<(String, Vec<u8>, usize)> = Vec::new();
    for n in networks {
        bufs.push((format!("{}.params", n.name), f32_bytes(&n.params), n.params.len()));
        if let Some(a) = &n.adam {
            bufs.push((format!("{}.adam_m", n.name), f32_bytes(&a.m), a.m.len()));
            bufs.push((format!("{}.adam_v", n.name), f32_bytes(&a.v), a.v.len()));
        }
    }
    let err = |m: String| TrainError::Checkpoint { path: path.into(), message: m };
    let views = bufs
        .iter()
        .map(|(name, bytes, len)| {
            safetensors::tensor::TensorView::new(safetensors::Dtype::F32, vec![*len], bytes)
                .map(|v| (name.clone(), v))
                .map_err(|e| err(e.to_string()))
        })
        .collect::<Result<Vec<_>>>()?;
    let mut meta = HashMap::new();
    meta.insert("format".to_string(), FORMAT.to_string());
    meta.insert("state".to_string(), serde_json::to_string(state).map_err(|e| err(e.to_string()))?);
    let lr: HashMap<&str, AdamConfig> =
        networks.iter().filter_map(|n| n.adam.as_ref().map(|a| (n.name.as_str(), a.cfg))).collect();
    meta.insert("adam".to_string(), serde_json::to_string(&lr).map_err(|e| err(e.to_string()))?);
    let sum =
        file_checksum(&meta, bufs.iter().map(|(n, b, len)| (n.as_str(), "F32".to_string(), vec![*len], b.as_slice())));
    meta.insert(CHECKSUM_KEY.to_string(), sum);
    let bytes = dasr_nn::weights::serialize_canonical(views, meta).map_err(err)?;
    write_atomically(path, &bytes)
}

/// Writes `bytes` atomically ([`dasr_io::write_atomically`]), creating the directory.
pub fn write_atomically(path: &Path, bytes: &[u8]) -> Result<()> {
    dasr_io::write_atomically(path, bytes).map_err(TrainError::from)
}

/// Reads a checkpoint: its state and networks (by name), after verifying the checksum of
/// its content (a checkpoint of [`LEGACY_FORMAT`] by its tensor-only checksum, with a
/// warning; one without a checksum is refused).
pub fn load(path: &Path) -> Result<(RunState, Vec<NetworkState>)> {
    let bytes = std::fs::read(path).map_err(io(path))?;
    let err = |m: String| TrainError::Checkpoint { path: path.into(), message: m };
    let st = safetensors::SafeTensors::deserialize(&bytes).map_err(|e| err(format!("not a checkpoint: {e}")))?;
    let (_, header) = safetensors::SafeTensors::read_metadata(&bytes).map_err(|e| err(e.to_string()))?;
    let meta = header.metadata().clone().unwrap_or_default();
    let legacy = match meta.get("format").map(String::as_str) {
        Some(FORMAT) => false,
        Some(LEGACY_FORMAT) => true,
        f => return Err(err(format!("metadata `format` is {f:?}, expected `{FORMAT}` (or `{LEGACY_FORMAT}`)"))),
    };
    verify_checksum(path, &meta, &st, legacy).map_err(|e| err(e.to_string()))?;
    let state: RunState = serde_json::from_str(meta.get("state").ok_or_else(|| err("no `state` metadata".into()))?)
        .map_err(|e| err(format!("metadata `state`: {e}")))?;
    let adam: HashMap<String, AdamConfig> =
        serde_json::from_str(meta.get("adam").ok_or_else(|| err("no `adam` metadata".into()))?)
            .map_err(|e| err(format!("metadata `adam`: {e}")))?;
    let read = |name: &str| -> Result<Option<Vec<f32>>> {
        match st.tensor(name) {
            Ok(t) => {
                let v: Vec<f32> =
                    t.data().chunks_exact(4).map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]])).collect();
                if let Some(i) = v.iter().position(|x| !x.is_finite()) {
                    return Err(err(format!("tensor `{name}` has a non-finite value at index {i}")));
                }
                Ok(Some(v))
            }
            Err(_) => Ok(None),
        }
    };
    let mut names: Vec<String> =
        st.names().iter().filter_map(|n| n.strip_suffix(".params").map(str::to_string)).collect();
    names.sort();
    let mut nets = Vec::new();
    for name in names {
        let params = read(&format!("{name}.params"))?.expect("listed");
        let adam = match (read(&format!("{name}.adam_m"))?, read(&format!("{name}.adam_v"))?, adam.get(&name)) {
            (Some(m), Some(v), Some(cfg)) => {
                if m.len() != params.len() || v.len() != params.len() {
                    return Err(err(format!("Adam state of `{name}` does not match its parameter count")));
                }
                let t = *state.adam_steps.get(&name).ok_or_else(|| err(format!("no Adam step count for `{name}`")))?;
                Some(Adam { cfg: *cfg, t, m, v })
            }
            (None, None, _) => None,
            _ => return Err(err(format!("incomplete Adam state for `{name}`"))),
        };
        nets.push(NetworkState { name, params, adam });
    }
    Ok((state, nets))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn state() -> RunState {
        RunState {
            profile: TrainProfile::tiny(),
            dataset_key: "key".into(),
            extra_dataset_keys: Vec::new(),
            normalisation: dasr_nn::InputNormalisation { mean: [0.5; 7], std: [0.25; 7], ..Default::default() },
            finished: Vec::new(),
            phase: Some("stage1-denoiser".into()),
            iteration: 2,
            window: (1.5, 2),
            skipped: 0,
            consecutive_skips: 0,
            phase_seconds: 1.0,
            elapsed_seconds: 1.0,
            adam_steps: HashMap::from([("denoiser".to_string(), 2)]),
            history: Vec::new(),
            last_validation: None,
            best: None,
            start_views: vec![0.01, 0.02],
        }
    }

    fn networks() -> Vec<NetworkState> {
        let mut adam = Adam::new(64, AdamConfig::with_lr(1e-3));
        adam.t = 2;
        adam.m.iter_mut().enumerate().for_each(|(i, m)| *m = i as f32 * 0.01);
        adam.v.iter_mut().enumerate().for_each(|(i, v)| *v = i as f32 * 1e-4);
        let params = (0..64).map(|i| (i as f32).sin()).collect();
        vec![
            NetworkState { name: "denoiser".into(), params, adam: Some(adam) },
            NetworkState { name: "sampling-map".into(), params: vec![0.25; 16], adam: None },
        ]
    }

    fn tmp(name: &str) -> std::path::PathBuf {
        let d = std::env::temp_dir().join(format!("dasr-train-checkpoint-{}-{name}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        d
    }

    #[test]
    fn one_flipped_byte_in_a_checkpoint_is_damage_naming_the_file() {
        let d = tmp("flipped");
        let path = d.join("checkpoint.safetensors");
        save(&path, &state(), &networks()).unwrap();
        let (s, n) = load(&path).unwrap();
        assert_eq!((s, n), (state(), networks()));

        let mut bytes = std::fs::read(&path).unwrap();
        let (header_len, _) = safetensors::SafeTensors::read_metadata(&bytes).unwrap();
        let at = 8 + header_len + (bytes.len() - 8 - header_len) / 2;
        bytes[at - at % 4] ^= 0x01;
        std::fs::write(&path, &bytes).unwrap();
        let e = load(&path).unwrap_err().to_string();
        assert!(e.contains("checkpoint.safetensors") && e.contains("damaged"), "{e}");
        assert!(e.contains("expected crc32-v2:") && e.contains("found crc32-v2:"), "{e}");
        std::fs::remove_dir_all(&d).unwrap();
    }

    #[test]
    fn a_checkpoint_without_checksum_is_refused_and_a_legacy_one_loads() {
        let d = tmp("old");
        let path = d.join("checkpoint.safetensors");
        save(&path, &state(), &networks()).unwrap();
        let bytes = std::fs::read(&path).unwrap();
        let st = safetensors::SafeTensors::deserialize(&bytes).unwrap();
        let (_, header) = safetensors::SafeTensors::read_metadata(&bytes).unwrap();
        let mut meta = header.metadata().clone().unwrap();
        assert!(meta.remove(CHECKSUM_KEY).unwrap().starts_with("crc32-v2:"));
        std::fs::write(&path, safetensors::serialize(st.tensors(), &Some(meta.clone())).unwrap()).unwrap();
        let e = load(&path).unwrap_err().to_string();
        assert!(e.contains("checkpoint.safetensors") && e.contains("checksum"), "{e}");
        // the previous format with its tensor-only checksum
        meta.insert("format".into(), LEGACY_FORMAT.into());
        let sum = dasr_nn::weights::tensor_checksum(st.iter().map(|(n, v)| (n, v.data())));
        meta.insert(CHECKSUM_KEY.into(), sum);
        std::fs::write(&path, safetensors::serialize(st.tensors(), &Some(meta.clone())).unwrap()).unwrap();
        let (s, n) = load(&path).unwrap();
        assert_eq!((s, n), (state(), networks()));
        // an edited state in a current checkpoint is caught
        save(&path, &state(), &networks()).unwrap();
        let mut bytes = std::fs::read(&path).unwrap();
        let (hn, _) = safetensors::SafeTensors::read_metadata(&bytes).unwrap();
        let header = String::from_utf8(bytes[8..8 + hn].to_vec()).unwrap();
        let at = header.find("iteration").unwrap();
        bytes[8 + at] = b'J';
        std::fs::write(&path, &bytes).unwrap();
        assert!(load(&path).is_err());
        std::fs::remove_dir_all(&d).unwrap();
    }
}

/// Sends the run whose checkpoint is at `path` back to the start of the finished phases
/// named in `phases` and, unless `keep_current`, of the phase in progress: their networks,
/// Adam state and loss records are dropped; every other finished phase is kept (its weights
/// stay in the run directory). With `adopt`, the run takes that profile (for a setting of the
/// restarted phases that changed; the kept phases' results stay as they were trained), and
/// with `seed` that seed (a repeat of the restarted phases from the same stage 1). Returns
/// the phases restarted. For when a phase's set-up changed after it ran; the next
/// `train` of the run continues from there.
pub fn restart(
    path: &Path,
    phases: &[String],
    keep_current: bool,
    adopt: Option<TrainProfile>,
    seed: Option<u64>,
) -> Result<Vec<String>> {
    let (mut state, nets) = load(path)?;
    let err = |m: String| TrainError::Checkpoint { path: path.into(), message: m };
    let known: Vec<&str> = state.finished.iter().map(|r| r.phase.as_str()).chain(state.phase.as_deref()).collect();
    if let Some(p) = phases.iter().find(|p| !known.contains(&p.as_str())) {
        return Err(err(format!("the run has no phase `{p}` (finished or in progress: {})", known.join(", "))));
    }
    let mut drop: Vec<String> = phases.to_vec();
    if let Some(p) = state.phase.clone() {
        if !keep_current && !drop.contains(&p) {
            drop.push(p);
        }
    }
    if drop.is_empty() && adopt.is_none() && seed.is_none() {
        return Err(err("no phase in progress and none named: nothing to restart".into()));
    }
    let current_kept = state.phase.as_ref().is_some_and(|p| !drop.contains(p));
    for r in state.finished.iter().filter(|r| drop.contains(&r.phase)) {
        state.elapsed_seconds -= r.wall_seconds;
    }
    state.finished.retain(|r| !drop.contains(&r.phase));
    state.history.retain(|r| !drop.contains(&r.phase));
    if !current_kept {
        if state.phase.is_some() {
            state.elapsed_seconds -= state.phase_seconds;
        }
        state.phase = None;
        state.iteration = 0;
        state.window = (0.0, 0);
        state.skipped = 0;
        state.consecutive_skips = 0;
        state.phase_seconds = 0.0;
        state.last_validation = None;
        state.best = None;
        state.start_views.clear();
        state.adam_steps.clear();
    }
    if let Some(p) = adopt {
        p.validate()?;
        state.profile = p;
    }
    if let Some(s) = seed {
        state.profile.seed = s;
    }
    save(path, &state, if current_kept { &nets } else { &[] })?;
    Ok(drop)
}

/// Writes the best-validated denoiser of the phase in progress of the run whose checkpoint
/// is at `path` (its `best-denoiser`, else the live one; with `live`, the live one) as a
/// weight file at `out`, so that a long phase can be scored (`cargo xtask headroom
/// --denoiser label=FILE`) before it ends; the run is not touched. The denoiser's
/// architecture is the run's; every architecture of [`crate::ArchitectureChoice`] but the
/// direct-prediction ones is supported. Returns a line saying what was written.
pub fn snapshot(path: &Path, out: &Path, live: bool) -> Result<String> {
    use dasr_nn::{
        CpuCascadeKernelDenoiser, CpuKernelDenoiser, CpuKernelSpp5Denoiser, CpuKernelSppDenoiser,
        CpuWideKernelSppDenoiser,
    };
    use dasr_nn::{Denoiser, UNet};
    let (state, nets) = load(path)?;
    let err = |m: String| TrainError::Checkpoint { path: path.into(), message: m };
    let pick = |name: &str| nets.iter().find(|n| n.name == name);
    let best = if live { None } else { pick("best-denoiser") };
    let net = best.or_else(|| pick("denoiser")).ok_or_else(|| err("the checkpoint holds no denoiser".into()))?;
    let dev = dfdx::prelude::Cpu::default();
    let training = serde_json::json!({
        "snapshot_of": path.display().to_string(),
        "phase": state.phase,
        "iteration": state.iteration,
        "network": net.name,
        "selected": state.best,
    });
    macro_rules! save {
        ($arch:ty) => {
            Denoiser::<$arch> {
                unet: UNet::from_params(&dev, net.params.clone())?,
                normalisation: state.normalisation.clone(),
                emission_apart: false,
            }
            .save(out, &training)?
        };
    }
    use crate::profile::ArchitectureChoice as A;
    match state.profile.architecture {
        A::CpuKernel => save!(CpuKernelDenoiser),
        A::CpuKernelCascade => save!(CpuCascadeKernelDenoiser),
        A::CpuKernelSpp => save!(CpuKernelSppDenoiser),
        A::CpuWideKernelSpp => save!(CpuWideKernelSppDenoiser),
        A::CpuKernelSpp5 => save!(CpuKernelSpp5Denoiser),
        other => return Err(err(format!("snapshots of {other:?} denoisers are not supported"))),
    }
    Ok(format!(
        "{}: {} of {:?} at iteration {} (selection {:?})",
        out.display(),
        net.name,
        state.phase,
        state.iteration,
        state.best
    ))
}
