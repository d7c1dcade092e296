//! Profiles as files: where the command line finds a training or dataset profile by name,
//! and the datasets a training profile names.
//!
//! A profile is named either by a bare name, read from `ROOT/training/NAME.toml` or
//! `ROOT/datasets/NAME.toml` (`ROOT` is `profiles/` of the checkout by default; `tiny` is
//! built into the code), or by a path to its file (anything with a `/` or ending in
//! `.toml`). A training profile's `dataset` and `extra_datasets` are resolved the same way,
//! a path relative to the training profile's own file, so a researcher's profiles can live
//! beside their scenes.

use std::path::{Path, PathBuf};

use dasr_simulator::dataset::DatasetProfile;

use crate::{Result, TrainError, TrainProfile};

/// Where profiles are looked up.
#[derive(Clone, Debug)]
pub struct ProfileLibrary {
    /// The directory holding `training/` and `datasets/`.
    pub root: PathBuf,
}

/// A training profile and the file it came from (`None`: built in).
#[derive(Clone, Debug)]
pub struct LoadedTraining {
    /// The profile.
    pub profile: TrainProfile,
    /// Its file.
    pub file: Option<PathBuf>,
}

/// True when `name` is a path to a file rather than a bare name.
fn is_path(name: &str) -> bool {
    name.contains('/') || name.contains('\\') || name.ends_with(".toml")
}

impl ProfileLibrary {
    /// Profiles under `root`.
    pub fn new(root: impl Into<PathBuf>) -> Self {
        ProfileLibrary { root: root.into() }
    }

    fn names_in(&self, kind: &str, builtin: &str) -> Vec<String> {
        let mut names: Vec<String> = std::fs::read_dir(self.root.join(kind))
            .into_iter()
            .flatten()
            .filter_map(|e| {
                let p = e.ok()?.path();
                if p.extension()? != "toml" {
                    return None;
                }
                Some(p.file_stem()?.to_string_lossy().into_owned())
            })
            .collect();
        names.push(builtin.into());
        names.sort();
        names.dedup();
        names
    }

    /// Every training profile name the library knows.
    pub fn training_names(&self) -> Vec<String> {
        self.names_in("training", "tiny")
    }

    /// Every dataset profile name the library knows.
    pub fn dataset_names(&self) -> Vec<String> {
        self.names_in("datasets", "tiny")
    }

    /// The training profile `name` (a bare name or a file).
    pub fn training(&self, name: &str) -> Result<LoadedTraining> {
        let file =
            if is_path(name) { PathBuf::from(name) } else { self.root.join("training").join(format!("{name}.toml")) };
        if !is_path(name) && !file.exists() {
            if let Some(profile) = TrainProfile::builtin(name) {
                return Ok(LoadedTraining { profile, file: None });
            }
            return Err(TrainError::Config(format!(
                "unknown training profile `{name}`: no file {} (known: {})",
                file.display(),
                self.training_names().join(", ")
            )));
        }
        Ok(LoadedTraining { profile: TrainProfile::from_toml_file(&file)?, file: Some(file) })
    }

    /// The dataset profile `name` (a bare name or a file; a relative path is taken relative
    /// to `relative_to` when given).
    pub fn dataset_from(&self, name: &str, relative_to: Option<&Path>) -> Result<DatasetProfile> {
        let file = if is_path(name) {
            match relative_to {
                Some(dir) if Path::new(name).is_relative() => dir.join(name),
                _ => PathBuf::from(name),
            }
        } else {
            self.root.join("datasets").join(format!("{name}.toml"))
        };
        if !is_path(name) && !file.exists() {
            if let Some(profile) = DatasetProfile::builtin(name) {
                return Ok(profile);
            }
            return Err(TrainError::Config(format!(
                "unknown dataset profile `{name}`: no file {} (known: {})",
                file.display(),
                self.dataset_names().join(", ")
            )));
        }
        Ok(DatasetProfile::from_toml_file(&file)?)
    }

    /// The dataset profile `name` (a bare name or a file).
    pub fn dataset(&self, name: &str) -> Result<DatasetProfile> {
        self.dataset_from(name, None)
    }

    /// The main and the extra dataset profiles a training profile names; an extra dataset
    /// whose layout (levels, alternatives, reference spp) is not the main one's is refused.
    /// Film sizes may differ: patches are drawn from each view at its own size, and views
    /// of several sizes validate one batch per size.
    pub fn datasets_of(&self, training: &LoadedTraining) -> Result<(DatasetProfile, Vec<DatasetProfile>)> {
        let dir = training.file.as_deref().and_then(Path::parent);
        let p = &training.profile;
        let main = self.dataset_from(&p.dataset, dir)?;
        let mut extra = Vec::new();
        for name in &p.extra_datasets {
            let e = self.dataset_from(name, dir)?;
            if e.layout != main.layout {
                return Err(TrainError::Config(format!(
                    "training profile `{}`: extra dataset `{name}` has the layout {:?}, the dataset `{}` {:?}; \
                     a random map composes the same levels in every view, so they must agree",
                    p.name, e.layout, main.name, main.layout
                )));
            }
            let side = p.patch.max(p.stage2_patch.map_or(0, |(s, _)| s));
            if e.width.min(e.height) < side {
                return Err(TrainError::Config(format!(
                    "training profile `{}`: extra dataset `{name}` has {}x{} views, smaller than its {side}-pixel patches",
                    p.name, e.width, e.height
                )));
            }
            extra.push(e);
        }
        Ok((main, extra))
    }
}

impl Default for ProfileLibrary {
    /// `profiles/` of the working directory (the checkout, for `cargo xtask`).
    fn default() -> Self {
        ProfileLibrary::new("profiles")
    }
}
