//! The trained networks of one profile, read from `models/<profile>/`: the sampling map
//! and the four denoisers (one per sampling strategy), whichever architecture they were
//! trained with (the CPU variants or the paper's), detected from each file's
//! `architecture` metadata.
//!
//! Layout (written by the trainer): `sampling-map.safetensors`, `denoiser-ours`,
//! `denoiser-uniform`, `denoiser-variance`, `denoiser-sure` (`.safetensors`), each with a
//! `<name>.manifest.json` beside it describing its training.

use std::io::Read;
use std::path::{Path, PathBuf};

use dasr_nn::{
    Architecture, CpuCascadeKernelDenoiser, CpuDenoiser, CpuKernelDenoiser, CpuKernelSppDenoiser, CpuSamplingMap,
    CpuWideKernelSppDenoiser, Denoiser, PaperDenoiser, PaperSamplingMap, SamplingMapConfig, SamplingMapNetwork,
    Tensor4,
};
use dasr_simulator::PlanarImage;
use dfdx::prelude::*;
use serde::{Deserialize, Serialize};

use crate::error::{EvalError, Result};
use crate::method::Method;
use crate::rgb::RgbImage;
use crate::self_ensemble::{InferenceConfig, SelfEnsemble};

/// File stem of the sampling-map network.
pub const SAMPLING_MAP_FILE: &str = "sampling-map";

/// File stem of the denoiser trained for `method`'s inputs.
pub fn denoiser_file(method: Method) -> &'static str {
    match method {
        Method::Ours => "denoiser-ours",
        Method::Uniform => "denoiser-uniform",
        Method::Variance => "denoiser-variance",
        Method::Sure => "denoiser-sure",
    }
}

/// The training record beside a weight file (`<name>.manifest.json`). Fields the trainer
/// did not write are `None`.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct ModelManifest {
    /// Which network (`sampling-map`, `denoiser-ours`, ...).
    #[serde(default)]
    pub network: Option<String>,
    /// The training profile that made it (`dasr_train::TrainProfile::by_name`).
    #[serde(default)]
    pub profile: Option<String>,
    /// Architecture name.
    #[serde(default)]
    pub architecture: Option<String>,
    /// The dataset's configuration key.
    #[serde(default)]
    pub dataset_key: Option<String>,
    /// Training iterations.
    #[serde(default)]
    pub iterations: Option<u64>,
    /// Training loss at the end.
    #[serde(default)]
    pub final_train_loss: Option<f64>,
    /// Validation loss at the end.
    #[serde(default)]
    pub final_validation_loss: Option<f64>,
    /// Training wall time.
    #[serde(default)]
    pub wall_seconds: Option<f64>,
    /// Git commit of the trainer.
    #[serde(default)]
    pub commit: Option<String>,
    /// The phases that trained it, in order (the trainer writes every one).
    #[serde(default)]
    pub phases: Option<Vec<PhaseRecord>>,
}

/// One training phase as a manifest records it: the part that identifies the phase (the
/// sampling map and Ours' denoiser of one run share their last phase record exactly).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct PhaseRecord {
    /// Phase name (`stage3-joint`, ...).
    pub phase: String,
    /// Iterations run.
    #[serde(default)]
    pub iterations: Option<u64>,
    /// Wall time of the phase (distinguishes two runs of one profile).
    #[serde(default)]
    pub wall_seconds: Option<f64>,
    /// The iteration validation selected.
    #[serde(default)]
    pub selected: Option<SelectedRecord>,
}

/// The selection of a phase.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct SelectedRecord {
    /// Selected iteration.
    pub iteration: u64,
}

impl ModelManifest {
    /// Reads the manifest beside `weights` (`None` if there is none).
    pub fn read_beside(weights: &Path) -> Result<Option<ModelManifest>> {
        let path = manifest_path(weights);
        if !path.exists() {
            return Ok(None);
        }
        let text = std::fs::read_to_string(&path).map_err(|e| EvalError::io(&path, e))?;
        serde_json::from_str(&text)
            .map(Some)
            .map_err(|e| EvalError::Format { path, message: format!("not a model manifest: {e}") })
    }
}

/// `DIR/name.safetensors` → `DIR/name.manifest.json`.
pub fn manifest_path(weights: &Path) -> PathBuf {
    let stem = weights.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default();
    weights.with_file_name(format!("{stem}.manifest.json"))
}

/// The `architecture` metadata of a safetensors weight file, reading only its header.
pub fn read_architecture(path: &Path) -> Result<String> {
    if !path.exists() {
        return Err(EvalError::MissingWeights { path: path.into() });
    }
    let bad = |m: String| EvalError::Format { path: path.into(), message: m };
    let mut f = std::fs::File::open(path).map_err(|e| EvalError::io(path, e))?;
    let mut len = [0u8; 8];
    f.read_exact(&mut len).map_err(|_| bad("too short for a safetensors header".into()))?;
    let len = u64::from_le_bytes(len);
    let size = f.metadata().map_err(|e| EvalError::io(path, e))?.len();
    if len > size.saturating_sub(8) || len > 100_000_000 {
        return Err(bad(format!("safetensors header of {len} bytes in a {size}-byte file")));
    }
    let mut header = vec![0u8; len as usize];
    f.read_exact(&mut header).map_err(|e| EvalError::io(path, e))?;
    let json: serde_json::Value =
        serde_json::from_slice(&header).map_err(|e| bad(format!("safetensors header is not JSON: {e}")))?;
    json.get("__metadata__")
        .and_then(|m| m.get("architecture"))
        .and_then(|a| a.as_str())
        .map(str::to_string)
        .ok_or_else(|| bad("safetensors metadata has no `architecture`".into()))
}

fn tensor_of(dev: &Cpu, input: &PlanarImage) -> Result<Tensor4> {
    let (h, w) = (input.height as usize, input.width as usize);
    if input.data.len() != dasr_simulator::CHANNELS * h * w {
        return Err(EvalError::Shape(format!("{} values for an 11-channel {w}x{h} input", input.data.len())));
    }
    Ok(dev.tensor_from_vec(input.data.clone(), (1, dasr_simulator::CHANNELS, h, w)))
}

fn unknown(path: &Path, found: String, expected: &[&'static str]) -> EvalError {
    EvalError::UnknownArchitecture { path: path.into(), found, expected: expected.to_vec() }
}

/// A denoiser of either architecture.
#[derive(Clone, Debug)]
pub enum AnyDenoiser {
    /// The CPU-sized network (default profile).
    Cpu(Denoiser<CpuDenoiser>),
    /// The paper's widths.
    Paper(Denoiser<PaperDenoiser>),
    /// The kernel-predicting CPU-sized network (default profile).
    CpuKernel(Denoiser<CpuKernelDenoiser>),
    /// The kernel-predicting CPU-sized network with a filtered pyramid.
    CpuCascadeKernel(Denoiser<CpuCascadeKernelDenoiser>),
    /// The kernel-predicting CPU-sized network that takes the per-pixel sample count.
    CpuKernelSpp(Denoiser<CpuKernelSppDenoiser>),
    /// [`AnyDenoiser::CpuKernelSpp`] half as wide again.
    CpuWideKernelSpp(Denoiser<CpuWideKernelSppDenoiser>),
}

impl AnyDenoiser {
    /// Loads a weight file, choosing the type from its `architecture` metadata.
    pub fn load(path: &Path, dev: &Cpu) -> Result<Self> {
        let arch = read_architecture(path)?;
        Ok(if arch == CpuDenoiser::NAME {
            AnyDenoiser::Cpu(Denoiser::load(path, dev)?.0)
        } else if arch == PaperDenoiser::NAME {
            AnyDenoiser::Paper(Denoiser::load(path, dev)?.0)
        } else if arch == CpuKernelDenoiser::NAME {
            AnyDenoiser::CpuKernel(Denoiser::load(path, dev)?.0)
        } else if arch == CpuCascadeKernelDenoiser::NAME {
            AnyDenoiser::CpuCascadeKernel(Denoiser::load(path, dev)?.0)
        } else if arch == CpuKernelSppDenoiser::NAME {
            AnyDenoiser::CpuKernelSpp(Denoiser::load(path, dev)?.0)
        } else if arch == CpuWideKernelSppDenoiser::NAME {
            AnyDenoiser::CpuWideKernelSpp(Denoiser::load(path, dev)?.0)
        } else {
            let known = [
                CpuDenoiser::NAME,
                PaperDenoiser::NAME,
                CpuKernelDenoiser::NAME,
                CpuCascadeKernelDenoiser::NAME,
                CpuKernelSppDenoiser::NAME,
                CpuWideKernelSppDenoiser::NAME,
            ];
            return Err(unknown(path, arch, &known));
        })
    }

    /// The architecture's name.
    pub fn architecture(&self) -> &'static str {
        match self {
            AnyDenoiser::Cpu(_) => CpuDenoiser::NAME,
            AnyDenoiser::Paper(_) => PaperDenoiser::NAME,
            AnyDenoiser::CpuKernel(_) => CpuKernelDenoiser::NAME,
            AnyDenoiser::CpuCascadeKernel(_) => CpuCascadeKernelDenoiser::NAME,
            AnyDenoiser::CpuKernelSpp(_) => CpuKernelSppDenoiser::NAME,
            AnyDenoiser::CpuWideKernelSpp(_) => CpuWideKernelSppDenoiser::NAME,
        }
    }

    /// Denoises one 11-channel input (averaged colour and auxiliary buffers) whose pixels
    /// hold `spp[p]` samples each (row-major; read by the denoisers that take the count).
    pub fn denoise(&self, input: &PlanarImage, spp: &[u32]) -> Result<RgbImage> {
        let dev = Cpu::default();
        let x = tensor_of(&dev, input)?;
        let (h, w) = (input.height as usize, input.width as usize);
        if spp.len() != h * w {
            return Err(EvalError::Shape(format!("{} sample counts for a {w}x{h} input", spp.len())));
        }
        // the denoisers that also take the sample count, as a 12th channel
        let with_spp = || -> Result<Tensor4> {
            let data = dasr_nn::sample_count::append_spp_channel(&input.data, 1, h, w, spp)?;
            Ok(dev.tensor_from_vec(data, (1, dasr_simulator::CHANNELS + 1, h, w)))
        };
        let y = match self {
            AnyDenoiser::CpuKernelSpp(d) => d.denoise(&with_spp()?)?,
            AnyDenoiser::CpuWideKernelSpp(d) => d.denoise(&with_spp()?)?,
            AnyDenoiser::Cpu(d) => d.denoise(&x)?,
            AnyDenoiser::Paper(d) => d.denoise(&x)?,
            AnyDenoiser::CpuKernel(d) => d.denoise(&x)?,
            AnyDenoiser::CpuCascadeKernel(d) => d.denoise(&x)?,
        };
        let out = RgbImage::new(input.width, input.height, y.as_vec())?;
        out.check_finite("denoiser output")?;
        Ok(out)
    }

    /// [`AnyDenoiser::denoise`] of an input with `spp` samples in every pixel.
    pub fn denoise_uniform(&self, input: &PlanarImage, spp: u32) -> Result<RgbImage> {
        self.denoise(input, &vec![spp; input.width as usize * input.height as usize])
    }
}

/// A sampling-map network of either architecture.
#[derive(Clone, Debug)]
pub enum AnySamplingMap {
    /// The CPU-sized network (default profile).
    Cpu(SamplingMapNetwork<CpuSamplingMap>),
    /// The paper's widths.
    Paper(SamplingMapNetwork<PaperSamplingMap>),
}

impl AnySamplingMap {
    /// Loads a weight file, choosing the type from its `architecture` metadata.
    pub fn load(path: &Path, dev: &Cpu) -> Result<Self> {
        let arch = read_architecture(path)?;
        Ok(if arch == CpuSamplingMap::NAME {
            AnySamplingMap::Cpu(SamplingMapNetwork::load(path, dev)?.0)
        } else if arch == PaperSamplingMap::NAME {
            AnySamplingMap::Paper(SamplingMapNetwork::load(path, dev)?.0)
        } else {
            return Err(unknown(path, arch, &[CpuSamplingMap::NAME, PaperSamplingMap::NAME]));
        })
    }

    /// The architecture's name.
    pub fn architecture(&self) -> &'static str {
        match self {
            AnySamplingMap::Cpu(_) => CpuSamplingMap::NAME,
            AnySamplingMap::Paper(_) => PaperSamplingMap::NAME,
        }
    }

    /// The map of additional samples (Eq. 1) for one 1-spp input, row-major.
    pub fn sampling_map(&self, input: &PlanarImage, cfg: &SamplingMapConfig) -> Result<Vec<u32>> {
        let dev = Cpu::default();
        let x = tensor_of(&dev, input)?;
        let map = match self {
            AnySamplingMap::Cpu(n) => n.sampling_map(&x, cfg)?,
            AnySamplingMap::Paper(n) => n.sampling_map(&x, cfg)?,
        };
        Ok(map.additional)
    }
}

/// Every network of one profile.
#[derive(Clone, Debug)]
pub struct Models {
    /// The directory they came from.
    pub dir: PathBuf,
    /// The sampling-map network.
    pub sampling_map: AnySamplingMap,
    /// Denoisers, in [`Method::ALL`] order.
    denoisers: Vec<AnyDenoiser>,
    /// The manifests (sampling map first, then the denoisers in [`Method::ALL`] order).
    pub manifests: Vec<(String, Option<ModelManifest>)>,
    /// Set by [`Models::with_one_denoiser`]: the method whose denoiser every method uses.
    one_denoiser: Option<Method>,
    /// How the denoisers are run (`DIR/inference.json`; one pass without it).
    inference: InferenceConfig,
}

/// One method's denoiser as its models directory runs it ([`InferenceConfig`]).
#[derive(Clone, Copy, Debug)]
pub struct MethodDenoiser<'a> {
    /// The network.
    pub network: &'a AnyDenoiser,
    /// How it is run.
    pub self_ensemble: SelfEnsemble,
}

impl MethodDenoiser<'_> {
    /// [`AnyDenoiser::denoise`], run as the directory says.
    pub fn denoise(&self, input: &PlanarImage, spp: &[u32]) -> Result<RgbImage> {
        crate::self_ensemble::run(self.self_ensemble, input, spp, |x, s| self.network.denoise(x, s))
    }

    /// [`MethodDenoiser::denoise`] of an input with `spp` samples in every pixel.
    pub fn denoise_uniform(&self, input: &PlanarImage, spp: u32) -> Result<RgbImage> {
        self.denoise(input, &vec![spp; input.width as usize * input.height as usize])
    }

    /// The network's architecture name.
    pub fn architecture(&self) -> &'static str {
        self.network.architecture()
    }
}

impl Models {
    /// Loads `DIR/sampling-map.safetensors` and the four denoisers; a missing file is an
    /// error naming it and saying how to make it.
    pub fn load(dir: &Path) -> Result<Models> {
        let dev = Cpu::default();
        let file = |stem: &str| dir.join(format!("{stem}.safetensors"));
        let sm_path = file(SAMPLING_MAP_FILE);
        // Check every file first, so one error lists the first missing one before any load.
        for stem in std::iter::once(SAMPLING_MAP_FILE).chain(Method::ALL.iter().map(|&m| denoiser_file(m))) {
            let p = file(stem);
            if !p.exists() {
                return Err(EvalError::MissingWeights { path: p });
            }
        }
        let sampling_map = AnySamplingMap::load(&sm_path, &dev)?;
        let mut manifests = vec![(SAMPLING_MAP_FILE.to_string(), ModelManifest::read_beside(&sm_path)?)];
        let mut denoisers = Vec::new();
        for &m in Method::ALL {
            let p = file(denoiser_file(m));
            denoisers.push(AnyDenoiser::load(&p, &dev)?);
            manifests.push((denoiser_file(m).to_string(), ModelManifest::read_beside(&p)?));
        }
        let inference = InferenceConfig::read(dir)?;
        let models = Models { dir: dir.into(), sampling_map, denoisers, manifests, one_denoiser: None, inference };
        models.check_trained_together()?;
        Ok(models)
    }

    /// Refuses networks that were not trained together, naming both manifests and what
    /// differs: every manifest that records a dataset key must record the same one, and the
    /// sampling map and Ours' denoiser (trained jointly in stage 3) must share their last
    /// phase (name, iterations, wall time and selected iteration). Networks without
    /// manifests cannot be checked and are accepted (with a warning when only some have one).
    pub fn check_trained_together(&self) -> Result<()> {
        let path = |name: &str| self.dir.join(format!("{name}.manifest.json"));
        let present: Vec<(&String, &ModelManifest)> =
            self.manifests.iter().filter_map(|(n, m)| m.as_ref().map(|m| (n, m))).collect();
        if !present.is_empty() && present.len() < self.manifests.len() {
            let missing: Vec<&str> =
                self.manifests.iter().filter(|(_, m)| m.is_none()).map(|(n, _)| n.as_str()).collect();
            tracing::warn!(
                "{}: no manifest for {missing:?}; whether those networks were trained with the others cannot be checked",
                self.dir.display()
            );
        }
        let keyed: Vec<(&String, &String)> =
            present.iter().filter_map(|(n, m)| m.dataset_key.as_ref().map(|k| (*n, k))).collect();
        if let Some((n0, k0)) = keyed.first() {
            if let Some((n, k)) = keyed.iter().find(|(_, k)| k != k0) {
                return Err(EvalError::NotTrainedTogether {
                    first: path(n0),
                    second: path(n),
                    message: format!("trained on dataset key {k0} and {k} respectively"),
                });
            }
        }
        let ours = denoiser_file(Method::Ours);
        let find = |name: &str| self.manifests.iter().find(|(n, _)| n == name).and_then(|(_, m)| m.as_ref());
        if let (Some(map), Some(den)) = (find(SAMPLING_MAP_FILE), find(ours)) {
            let last = |m: &ModelManifest| m.phases.as_ref().and_then(|p| p.last().cloned());
            let describe = |m: &ModelManifest| match last(m) {
                Some(p) => format!(
                    "profile {}, last phase {} ({} iterations, {:.1} s, selected iteration {})",
                    m.profile.as_deref().unwrap_or("?"),
                    p.phase,
                    p.iterations.map_or("?".into(), |i| i.to_string()),
                    p.wall_seconds.unwrap_or(f64::NAN),
                    p.selected.map_or("none".into(), |s| s.iteration.to_string())
                ),
                None => "no phases recorded".into(),
            };
            let comparable = last(map).is_some() && last(den).is_some();
            if comparable && (last(map) != last(den) || map.profile != den.profile) {
                return Err(EvalError::NotTrainedTogether {
                    first: path(SAMPLING_MAP_FILE),
                    second: path(ours),
                    message: format!(
                        "the sampling map comes from {}, Ours' denoiser from {}; the two are trained jointly \
                         (stage 3) and must be exported from the same run and selection",
                        describe(map),
                        describe(den)
                    ),
                });
            }
        }
        Ok(())
    }

    /// The dataset key the networks were trained on, if their manifests record one.
    pub fn dataset_key(&self) -> Option<&str> {
        self.manifests.iter().find_map(|(_, m)| m.as_ref()?.dataset_key.as_deref())
    }

    /// Every method denoised by `method`'s denoiser: the control that compares sampling
    /// maps alone (with each method's own denoiser, a table also compares how well each
    /// denoiser was trained). The fingerprint, and so every cache key, says so.
    pub fn with_one_denoiser(mut self, method: Method) -> Models {
        let k = Method::ALL.iter().position(|&m| m == method).expect("every method is in ALL");
        let d = self.denoisers[k].clone();
        let manifest = self.manifests[1 + k].clone();
        for (i, slot) in self.denoisers.iter_mut().enumerate() {
            *slot = d.clone();
            self.manifests[1 + i] = manifest.clone();
        }
        self.one_denoiser = Some(method);
        self
    }

    /// The method whose denoiser every method uses ([`Models::with_one_denoiser`]), if any.
    pub fn one_denoiser(&self) -> Option<Method> {
        self.one_denoiser
    }

    /// The denoiser trained for `method`'s inputs, run as the directory's `inference.json` says.
    pub fn denoiser(&self, method: Method) -> MethodDenoiser<'_> {
        MethodDenoiser {
            network: &self.denoisers[Method::ALL.iter().position(|&m| m == method).expect("every method is in ALL")],
            self_ensemble: self.inference.self_ensemble,
        }
    }

    /// How the directory's denoisers are run.
    pub fn inference(&self) -> InferenceConfig {
        self.inference
    }

    /// A stable text that changes whenever any weight file does (sizes and modification
    /// times are not used: the bytes' hash is), for cache keys.
    pub fn fingerprint(&self) -> Result<String> {
        let mut h: u64 = 0xCBF2_9CE4_8422_2325;
        for stem in std::iter::once(SAMPLING_MAP_FILE).chain(Method::ALL.iter().map(|&m| denoiser_file(m))) {
            let p = self.dir.join(format!("{stem}.safetensors"));
            let bytes = std::fs::read(&p).map_err(|e| EvalError::io(&p, e))?;
            for b in bytes {
                h = (h ^ b as u64).wrapping_mul(0x100_0000_01B3);
            }
        }
        let ensemble = match self.inference.self_ensemble {
            SelfEnsemble::None => "",
            SelfEnsemble::Flips => "-flips",
        };
        Ok(match self.one_denoiser {
            Some(m) => format!("{h:016x}-all-{}{ensemble}", m.name()),
            None => format!("{h:016x}{ensemble}"),
        })
    }

    /// Writes freshly initialised CPU networks (seeded) into `dir`: for tests and smoke
    /// runs before trained weights exist. Their outputs mean nothing.
    pub fn write_untrained(dir: &Path, seed: u64) -> Result<()> {
        let dev = Cpu::default();
        std::fs::create_dir_all(dir).map_err(|e| EvalError::io(dir, e))?;
        let norm = dasr_nn::InputNormalisation::default();
        let training = serde_json::json!({ "untrained": true, "seed": seed });
        SamplingMapNetwork::<CpuSamplingMap>::new(&dev, seed, norm.clone())?
            .save(&dir.join(format!("{SAMPLING_MAP_FILE}.safetensors")), &training)?;
        for (k, &m) in Method::ALL.iter().enumerate() {
            Denoiser::<CpuDenoiser>::new(&dev, seed + 1 + k as u64, norm.clone())?
                .save(&dir.join(format!("{}.safetensors", denoiser_file(m))), &training)?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tmpdir(name: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("dasr-eval-models-{}-{name}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).unwrap();
        d
    }

    #[test]
    fn a_sample_count_denoiser_reads_the_counts_it_is_given() {
        let dir = tmpdir("spp");
        let dev = Cpu::default();
        let f = dir.join("spp.safetensors");
        Denoiser::<CpuKernelSppDenoiser>::new(&dev, 3, dasr_nn::InputNormalisation::default())
            .unwrap()
            .save(&f, &serde_json::json!({}))
            .unwrap();
        let d = AnyDenoiser::load(&f, &dev).unwrap();
        assert_eq!(d.architecture(), CpuKernelSppDenoiser::NAME);
        let (w, h) = (8u32, 6u32);
        let mut input = PlanarImage::zeros(w, h);
        for (i, v) in input.data.iter_mut().enumerate() {
            *v = ((i * 13) % 7) as f32 / 7.0;
        }
        let a = d.denoise_uniform(&input, 1).unwrap();
        let b = d.denoise_uniform(&input, 64).unwrap();
        assert!(a.data.iter().chain(&b.data).all(|v| v.is_finite()));
        assert_ne!(a.data, b.data, "the count channel reaches the output");
        let e = d.denoise(&input, &[4; 7]).unwrap_err().to_string();
        assert!(e.contains("7 sample counts"), "{e}");
        let _ = std::fs::remove_dir_all(dir);
    }

    #[test]
    fn loads_untrained_cpu_networks_and_detects_their_architecture() {
        let dir = tmpdir("load");
        Models::write_untrained(&dir, 5).unwrap();
        let models = Models::load(&dir).unwrap();
        assert_eq!(models.sampling_map.architecture(), CpuSamplingMap::NAME);
        for &m in Method::ALL {
            assert_eq!(models.denoiser(m).architecture(), CpuDenoiser::NAME);
        }
        assert!(models.manifests.iter().all(|(_, m)| m.is_none()));
        // A 1-spp input gives a map of exactly 3 additional spp on average and a finite image.
        let mut input = PlanarImage::zeros(20, 12);
        for (i, v) in input.data.iter_mut().enumerate() {
            *v = (i % 7) as f32 * 0.1;
        }
        let map = models.sampling_map.sampling_map(&input, &SamplingMapConfig::default()).unwrap();
        assert_eq!(map.iter().sum::<u32>(), 3 * 240);
        let out = models.denoiser(Method::Ours).denoise_uniform(&input, 4).unwrap();
        assert_eq!((out.width, out.height), (20, 12));
        // Different seeds give different files, so the fingerprint follows the weights.
        let f1 = models.fingerprint().unwrap();
        // One denoiser for every method: each denoises as Ours' does, and the cache keys
        // change with it.
        let one = models.clone().with_one_denoiser(Method::Ours);
        assert_eq!(one.one_denoiser(), Some(Method::Ours));
        assert_ne!(one.fingerprint().unwrap(), f1);
        for &m in Method::ALL {
            assert_eq!(one.denoiser(m).denoise_uniform(&input, 4).unwrap(), out, "{m:?}");
        }
        assert_ne!(models.denoiser(Method::Uniform).denoise_uniform(&input, 4).unwrap(), out);
        // The directory's inference.json runs every denoiser as the flips' mean, and the
        // cache keys say so.
        std::fs::write(dir.join(crate::self_ensemble::INFERENCE_FILE), r#"{"self_ensemble": "flips"}"#).unwrap();
        let flips = Models::load(&dir).unwrap();
        assert_eq!(flips.inference().self_ensemble, SelfEnsemble::Flips);
        assert_eq!(flips.fingerprint().unwrap(), format!("{f1}-flips"));
        let ensembled = flips.denoiser(Method::Ours).denoise_uniform(&input, 4).unwrap();
        let by_hand = crate::self_ensemble::run(SelfEnsemble::Flips, &input, &[4; 240], |x, s| {
            flips.denoiser(Method::Ours).network.denoise(x, s)
        })
        .unwrap();
        assert_eq!(ensembled, by_hand);
        assert_ne!(ensembled, out, "an untrained network is not flip-symmetric");
        std::fs::remove_file(dir.join(crate::self_ensemble::INFERENCE_FILE)).unwrap();
        Models::write_untrained(&dir, 6).unwrap();
        assert_ne!(Models::load(&dir).unwrap().fingerprint().unwrap(), f1);
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn a_missing_file_names_its_path_and_the_command() {
        let dir = tmpdir("missing");
        Models::write_untrained(&dir, 1).unwrap();
        std::fs::remove_file(dir.join("denoiser-sure.safetensors")).unwrap();
        let e = Models::load(&dir).unwrap_err();
        let text = e.to_string();
        assert!(text.contains("denoiser-sure.safetensors") && text.contains("cargo xtask train"), "{text}");
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn an_unknown_architecture_is_an_error_and_a_wrong_type_is_refused() {
        let dir = tmpdir("arch");
        Models::write_untrained(&dir, 1).unwrap();
        // A denoiser file where the sampling map belongs.
        std::fs::copy(dir.join("denoiser-ours.safetensors"), dir.join("sampling-map.safetensors")).unwrap();
        match Models::load(&dir) {
            Err(EvalError::UnknownArchitecture { found, .. }) => assert_eq!(found, CpuDenoiser::NAME),
            other => panic!("expected UnknownArchitecture, got {other:?}"),
        }
        std::fs::write(dir.join("sampling-map.safetensors"), b"not a weight file").unwrap();
        assert!(matches!(Models::load(&dir), Err(EvalError::Format { .. })));
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn manifests_are_read_when_present() {
        let dir = tmpdir("manifest");
        Models::write_untrained(&dir, 1).unwrap();
        std::fs::write(
            dir.join("denoiser-ours.manifest.json"),
            r#"{"network":"denoiser-ours","profile":"default","iterations":12,"final_validation_loss":0.25}"#,
        )
        .unwrap();
        let models = Models::load(&dir).unwrap();
        let m = models.manifests.iter().find(|(n, _)| n == "denoiser-ours").unwrap().1.clone().unwrap();
        assert_eq!((m.iterations, m.final_validation_loss), (Some(12), Some(0.25)));
        std::fs::write(dir.join("denoiser-ours.manifest.json"), "{oops").unwrap();
        assert!(matches!(Models::load(&dir), Err(EvalError::Format { .. })));
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn networks_not_trained_together_are_refused_naming_both_sides() {
        let dir = tmpdir("pairing");
        Models::write_untrained(&dir, 1).unwrap();
        let manifest = |name: &str, key: &str, wall: f64, selected: u64| {
            let text = format!(
                r#"{{"network":"{name}","profile":"p","dataset_key":"{key}","phases":[{{"phase":"stage3-joint",
                "iterations":100,"wall_seconds":{wall},"files":[],"selected":{{"iteration":{selected},
                "validation_loss":0.1}}}}]}}"#
            );
            std::fs::write(dir.join(format!("{name}.manifest.json")), text).unwrap();
        };
        let all = ["sampling-map", "denoiser-ours", "denoiser-uniform", "denoiser-variance", "denoiser-sure"];
        for n in all {
            manifest(n, "k1", 10.0, 50);
        }
        let models = Models::load(&dir).unwrap();
        assert_eq!(models.dataset_key(), Some("k1"));
        // Ours' denoiser from another selection of the joint stage.
        manifest("denoiser-ours", "k1", 10.0, 60);
        let e = Models::load(&dir).unwrap_err().to_string();
        assert!(e.contains("sampling-map.manifest.json") && e.contains("denoiser-ours.manifest.json"), "{e}");
        assert!(e.contains("selected iteration 50") && e.contains("selected iteration 60"), "{e}");
        // ... or from another run (the phase's wall time differs).
        manifest("denoiser-ours", "k1", 11.0, 50);
        let e = Models::load(&dir).unwrap_err().to_string();
        assert!(e.contains("10.0 s") && e.contains("11.0 s"), "{e}");
        // A baseline denoiser trained on another dataset.
        manifest("denoiser-ours", "k1", 10.0, 50);
        manifest("denoiser-sure", "k2", 10.0, 50);
        let e = Models::load(&dir).unwrap_err().to_string();
        assert!(e.contains("denoiser-sure.manifest.json") && e.contains("k1") && e.contains("k2"), "{e}");
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn every_committed_model_directory_is_consistent() {
        let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../models");
        for entry in std::fs::read_dir(&root).unwrap() {
            let dir = entry.unwrap().path();
            if dir.join("sampling-map.safetensors").is_file() {
                let models = Models::load(&dir).unwrap_or_else(|e| panic!("{}: {e}", dir.display()));
                assert!(models.manifests.iter().all(|(_, m)| m.is_some()), "{}", dir.display());
            }
        }
    }
}
