//! The training record beside every shipped weight file, `<name>.manifest.json`: which
//! network it is, the profile, architecture and dataset that made it, every phase that
//! trained it, the weight file's checksum and the commit. `dasr-train`'s export writes it
//! and [`crate::Models`] reads it with this one type, so what is written is what is checked.

use std::io::Read;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::error::{DasrError, Result};

/// What `<name>.manifest.json` holds.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ModelManifest {
    /// The network's file stem (`sampling-map`, `denoiser-ours`, ...).
    pub network: String,
    /// Training profile name.
    pub profile: String,
    /// Architecture name stored in the weights (`cpu-kernel-denoiser-spp`, ...).
    pub architecture: String,
    /// Key of the dataset trained on.
    pub dataset_key: String,
    /// Keys of the datasets joined to it in training.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub extra_dataset_keys: Vec<String>,
    /// Each phase that trained it, in order.
    pub phases: Vec<PhaseResult>,
    /// Sum of the phases' iterations.
    pub iterations: u64,
    /// Training loss over the last window of its last phase (NaN, written `null`, if that
    /// phase ran no iteration).
    #[serde(with = "loss_or_null")]
    pub final_train_loss: f64,
    /// Validation loss at the end of its last phase (NaN, written `null`, if none was measured).
    #[serde(with = "loss_or_null")]
    pub final_validation_loss: f64,
    /// The validation its last phase selected these weights by.
    #[serde(default)]
    pub selected: Option<Selection>,
    /// The checksum stored in the weight file (`dasr_nn::weights::CHECKSUM_KEY`).
    #[serde(default)]
    pub checksum: Option<String>,
    /// Wall-clock seconds of its phases.
    pub wall_seconds: f64,
    /// The commit of the code that trained it.
    pub commit: Option<String>,
    /// The full training profile, as the trainer serialised it.
    pub training_profile: serde_json::Value,
}

/// A loss that may not exist (a phase that ran no iteration has no training loss): JSON has
/// no NaN, so it is written `null` and read back as NaN, never refused as a damaged record.
mod loss_or_null {
    use serde::{Deserialize, Deserializer, Serializer};

    pub fn serialize<S: Serializer>(x: &f64, s: S) -> Result<S::Ok, S::Error> {
        if x.is_finite() {
            s.serialize_f64(*x)
        } else {
            s.serialize_none()
        }
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<f64, D::Error> {
        Ok(Option::<f64>::deserialize(d)?.unwrap_or(f64::NAN))
    }
}

/// What a finished training phase left behind.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PhaseResult {
    /// Phase name (`stage1-denoiser`, `stage3-joint`, ...).
    pub phase: String,
    /// Iterations run.
    pub iterations: u64,
    /// Mean training loss over the last window (NaN, written `null`, for a phase of no
    /// iteration: `--stage2-iterations 0` and the like).
    #[serde(with = "loss_or_null")]
    pub final_train_loss: f64,
    /// Validation loss at the end (NaN, written `null`, if none was measured).
    #[serde(with = "loss_or_null")]
    pub final_validation_loss: f64,
    /// Wall-clock seconds the phase took.
    pub wall_seconds: f64,
    /// Steps skipped for non-finite loss or gradient.
    pub skipped_steps: u64,
    /// Weight files written, relative to the run directory.
    pub files: Vec<String>,
    /// The validation the exported networks were selected by.
    #[serde(default)]
    pub selected: Option<Selection>,
}

/// Where a phase that selects by validation found its best networks.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Selection {
    /// Iterations done when the networks were validated (0: the phase's start).
    pub iteration: u64,
    /// Their validation loss.
    pub validation_loss: f64,
    /// Their validation rMSE (absent in selections made before 2026-12-17, commit 80989ec).
    #[serde(default)]
    pub validation_rmse: Option<f64>,
}

impl ModelManifest {
    /// Reads the manifest beside `weights` (`None` if there is none); a file that is not a
    /// manifest is an error naming it.
    pub fn read_beside(weights: &Path) -> Result<Option<ModelManifest>> {
        let path = manifest_path(weights);
        if !path.exists() {
            return Ok(None);
        }
        let text = std::fs::read_to_string(&path).map_err(|e| DasrError::io(&path, e))?;
        serde_json::from_str(&text)
            .map(Some)
            .map_err(|e| DasrError::Format { path, message: format!("not a model manifest: {e}") })
    }

    /// Writes this manifest beside `weights`, atomically.
    pub fn write_beside(&self, weights: &Path) -> Result<PathBuf> {
        let path = manifest_path(weights);
        let json = serde_json::to_string_pretty(self).expect("plain data serialises");
        dasr_io::write_atomically(&path, json.as_bytes())
            .map_err(|e| DasrError::Format { path: path.clone(), message: e.to_string() })?;
        Ok(path)
    }

    /// Refuses a manifest that does not describe the weight file it sits beside: another
    /// network's name, another architecture, or another checksum than the file's own.
    pub fn check_describes(&self, weights: &Path, stem: &str) -> Result<()> {
        let path = manifest_path(weights);
        let header = WeightsHeader::read(weights)?;
        let mismatch = |what: &str, manifest: &str, file: &str| DasrError::NotTrainedTogether {
            first: path.clone(),
            second: weights.to_path_buf(),
            message: format!("the manifest records {what} `{manifest}`, the weight file is `{file}`"),
        };
        if self.network != stem {
            return Err(mismatch("network", &self.network, stem));
        }
        if self.architecture != header.architecture {
            return Err(mismatch("architecture", &self.architecture, &header.architecture));
        }
        if let Some(want) = &self.checksum {
            let got = header.checksum.as_deref().unwrap_or("(none)");
            if want != got {
                return Err(mismatch("checksum", want, got));
            }
            // the file against its own checksum, and the role it records
            dasr_nn::weights::verify_against_manifest(weights, want, &self.network)?;
        }
        Ok(())
    }
}

/// `DIR/name.safetensors` → `DIR/name.manifest.json`.
pub fn manifest_path(weights: &Path) -> PathBuf {
    let stem = weights.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default();
    weights.with_file_name(format!("{stem}.manifest.json"))
}

/// The metadata of a safetensors weight file that says what it is, read from its header
/// alone.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct WeightsHeader {
    /// The `architecture` metadata.
    pub architecture: String,
    /// The checksum metadata, if the file has one.
    pub checksum: Option<String>,
}

impl WeightsHeader {
    /// Reads the header of `path`, refusing a file that is not a weight file.
    pub fn read(path: &Path) -> Result<WeightsHeader> {
        if !path.exists() {
            return Err(DasrError::MissingWeights { path: path.into() });
        }
        let bad = |m: String| DasrError::Format { path: path.into(), message: m };
        let mut f = std::fs::File::open(path).map_err(|e| DasrError::io(path, e))?;
        let mut len = [0u8; 8];
        f.read_exact(&mut len).map_err(|_| bad("too short for a safetensors header".into()))?;
        let len = u64::from_le_bytes(len);
        let size = f.metadata().map_err(|e| DasrError::io(path, e))?.len();
        if len > size.saturating_sub(8) || len > 100_000_000 {
            return Err(bad(format!("safetensors header of {len} bytes in a {size}-byte file")));
        }
        let mut header = vec![0u8; len as usize];
        f.read_exact(&mut header).map_err(|e| DasrError::io(path, e))?;
        let json: serde_json::Value =
            serde_json::from_slice(&header).map_err(|e| bad(format!("safetensors header is not JSON: {e}")))?;
        let meta = json.get("__metadata__");
        let text = |key: &str| meta.and_then(|m| m.get(key)).and_then(|a| a.as_str()).map(str::to_string);
        let architecture =
            text("architecture").ok_or_else(|| bad("safetensors metadata has no `architecture`".into()))?;
        Ok(WeightsHeader { architecture, checksum: text(dasr_nn::weights::CHECKSUM_KEY) })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_committed_manifest_reads_as_the_one_type() {
        let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../models");
        let mut n = 0;
        for dir in std::fs::read_dir(&root).unwrap() {
            for f in std::fs::read_dir(dir.unwrap().path()).unwrap() {
                let p = f.unwrap().path();
                if p.extension().is_some_and(|e| e == "safetensors") {
                    let m = ModelManifest::read_beside(&p).unwrap().expect("a manifest beside every shipped file");
                    m.check_describes(&p, p.file_stem().unwrap().to_str().unwrap()).unwrap();
                    n += 1;
                }
            }
        }
        assert!(n >= 5, "{n} weight files");
    }

    /// A phase that ran no iteration has no training loss: its record is written (`null`) and
    /// read back (NaN), and a measured loss survives exactly.
    #[test]
    fn a_phase_without_a_loss_round_trips() {
        let phase = PhaseResult {
            phase: "stage2-sampling-map".into(),
            iterations: 0,
            final_train_loss: f64::NAN,
            final_validation_loss: 0.049_166_5,
            wall_seconds: 0.97,
            skipped_steps: 0,
            files: vec![],
            selected: None,
        };
        let json = serde_json::to_string(&phase).unwrap();
        assert!(json.contains("\"final_train_loss\":null"), "{json}");
        let back: PhaseResult = serde_json::from_str(&json).unwrap();
        assert!(back.final_train_loss.is_nan());
        assert_eq!(back.final_validation_loss, 0.049_166_5);
        assert_eq!((back.iterations, back.files.len()), (0, 0));
    }
}
