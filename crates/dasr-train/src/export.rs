//! The shipped weights: a finished run's networks copied to `models/<profile>/` under the
//! names the evaluation reads, each with a `<name>.manifest.json` saying how it was made.

use std::path::Path;

use crate::checkpoint::{write_atomically, PhaseResult};
use crate::error::{io, Result, TrainError};
use crate::trainer::run_state;

/// (file in `models/<profile>/`, file in the run directory, phases that trained it).
pub const MODEL_FILES: [(&str, &str, &[&str]); 5] = [
    ("sampling-map", "stage3-sampling-map", &["stage2-sampling-map", "stage3-joint"]),
    ("denoiser-ours", "stage3-denoiser", &["stage1-denoiser", "stage3-joint"]),
    ("denoiser-uniform", "baseline-uniform-denoiser", &["stage1-denoiser", "baseline-uniform"]),
    ("denoiser-variance", "baseline-variance-denoiser", &["stage1-denoiser", "baseline-variance"]),
    ("denoiser-sure", "baseline-sure-denoiser", &["stage1-denoiser", "baseline-sure"]),
];

/// What `<name>.manifest.json` holds: the library's type, so what is written here is what
/// `dasr::Models::load` checks.
pub use dasr::ModelManifest;

/// The `architecture` and checksum metadata of a weight file.
fn architecture_and_checksum(path: &Path) -> Result<(String, Option<String>)> {
    let bytes = std::fs::read(path).map_err(io(path))?;
    let (_, header) = safetensors::SafeTensors::read_metadata(&bytes)
        .map_err(|e| TrainError::Checkpoint { path: path.into(), message: e.to_string() })?;
    let meta = header.metadata().clone().unwrap_or_default();
    let architecture = meta
        .get("architecture")
        .cloned()
        .ok_or_else(|| TrainError::Checkpoint { path: path.into(), message: "no `architecture` metadata".into() })?;
    Ok((architecture, meta.get(dasr_nn::weights::CHECKSUM_KEY).cloned()))
}

/// Refuses a `models_dir` that holds networks another training profile exported: the
/// shipped `models/default/` may come from a profile other than `default` (its manifests say
/// which), and exporting a different run over it would silently replace the weights every
/// table was made with. A directory without manifests, or with manifests of `profile`, is
/// fine. Unreadable manifests are an error naming the file.
pub fn check_export_target(models_dir: &Path, profile: &str) -> Result<()> {
    for (name, _, _) in MODEL_FILES {
        let path = models_dir.join(format!("{name}.manifest.json"));
        if !path.is_file() {
            continue;
        }
        let text = std::fs::read_to_string(&path).map_err(io(&path))?;
        let m: ModelManifest = serde_json::from_str(&text).map_err(|e| TrainError::Checkpoint {
            path: path.clone(),
            message: format!("not a model manifest: {e}"),
        })?;
        if m.profile != profile {
            return Err(TrainError::Config(format!(
                "{} holds networks of training profile `{}` ({}); this run is profile `{profile}`: \
                 export it elsewhere with --models DIR, or remove that directory's networks first",
                models_dir.display(),
                m.profile,
                path.display()
            )));
        }
    }
    Ok(())
}

/// Copies a finished run's networks to `models_dir` with their manifests, the run's
/// loss curves (`losses.csv`, `losses.png`, from its checkpoint's history) beside them, and
/// `inference.json`, how they run (the profile's `inference`). A `models_dir` holding another
/// profile's networks is refused ([`check_export_target`]).
pub fn export_models(run_dir: &Path, models_dir: &Path, commit: Option<String>) -> Result<Vec<ModelManifest>> {
    let state = run_state(run_dir)?
        .ok_or_else(|| TrainError::Config(format!("{} has no checkpoint: nothing to export", run_dir.display())))?;
    check_export_target(models_dir, &state.profile.name)?;
    let mut out = Vec::new();
    for (name, source, phases) in MODEL_FILES {
        let results: Vec<PhaseResult> =
            phases.iter().filter_map(|p| state.finished.iter().find(|r| r.phase == *p).cloned()).collect();
        if results.len() != phases.len() {
            return Err(TrainError::Config(format!(
                "{}: `{name}` needs phases {phases:?} finished; run training to the end first",
                run_dir.display()
            )));
        }
        let src = run_dir.join(format!("{source}.safetensors"));
        // verified before it is copied, then written with its role recorded and the full
        // checksum (tensors unchanged), which the manifest records
        dasr_nn::weights::stored_checksum(&src)
            .map_err(|e| TrainError::Checkpoint { path: src.clone(), message: e.to_string() })?;
        let bytes = std::fs::read(&src).map_err(io(&src))?;
        let bytes = dasr_nn::weights::rewrite_metadata(
            &bytes,
            dasr_nn::weights::FORMAT,
            &[(dasr_nn::weights::NETWORK_KEY, name)],
        )
        .map_err(|message| TrainError::Checkpoint { path: src.clone(), message })?;
        let dst = models_dir.join(format!("{name}.safetensors"));
        write_atomically(&dst, &bytes)?;
        let (architecture, checksum) = architecture_and_checksum(&dst)?;
        let last = results.last().expect("at least one phase");
        let m = ModelManifest {
            network: name.into(),
            profile: state.profile.name.clone(),
            architecture,
            dataset_key: state.dataset_key.clone(),
            extra_dataset_keys: state.extra_dataset_keys.clone(),
            iterations: results.iter().map(|r| r.iterations).sum(),
            final_train_loss: last.final_train_loss,
            final_validation_loss: last.final_validation_loss,
            selected: last.selected,
            checksum,
            wall_seconds: results.iter().map(|r| r.wall_seconds).sum(),
            phases: results,
            commit: commit.clone(),
            training_profile: serde_json::to_value(&state.profile).expect("a profile serialises"),
        };
        let weights = models_dir.join(format!("{name}.safetensors"));
        m.write_beside(&weights)
            .map_err(|e| TrainError::Checkpoint { path: weights.clone(), message: e.to_string() })?;
        out.push(m);
    }
    // The curves of the run that made these networks go with them, drawn again from the
    // checkpoint's history (the record losses.csv is written from) by this build's plotter.
    crate::curves::write(models_dir, &state.history)?;
    let inference = models_dir.join(dasr::INFERENCE_FILE);
    let json = serde_json::to_vec_pretty(&state.profile.inference).expect("an inference config serialises");
    write_atomically(&inference, &json)?;
    Ok(out)
}
