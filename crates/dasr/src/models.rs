//! A models directory (`models/default/` ships one): the sampling-map network and a
//! denoiser for each sampling strategy, checked to belong together, and run as the
//! directory's `inference.json` says.
//!
//! Layout (written by `dasr-train`'s export): `sampling-map.safetensors`, `denoiser-ours`,
//! `denoiser-uniform`, `denoiser-variance`, `denoiser-sure` (`.safetensors`), each with a
//! `<name>.manifest.json` beside it ([`ModelManifest`]), and optionally `inference.json`
//! ([`InferenceConfig`]).

use std::path::{Path, PathBuf};

use dasr_nn::{CpuDenoiser, CpuSamplingMap, Denoiser, SamplingMapNetwork};
use dasr_simulator::PlanarImage;
use dfdx::prelude::*;
use serde::{Deserialize, Serialize};

use crate::error::{DasrError, Result};
use crate::image::RgbImage;
use crate::manifest::ModelManifest;
use crate::networks::{AnyDenoiser, AnySamplingMap};
use crate::self_ensemble::{EmissionHandling, InferenceConfig, SelfEnsemble};
use crate::tiling::Tiling;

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

/// A sampling strategy, each with the denoiser a models directory trained for its inputs
/// (the paper's Table 1 compares the four).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum Method {
    /// 4x4-patch variance (Lee, Redner, Uselton 1985).
    Variance,
    /// SURE (Li, Wu, Chuang 2012).
    Sure,
    /// Uniform samples.
    Uniform,
    /// The sampling-map network (the paper's method).
    Ours,
}

impl Method {
    /// Every method, in the order of the paper's Table 1.
    pub const ALL: &'static [Method] = &[Method::Variance, Method::Sure, Method::Uniform, Method::Ours];

    /// Short lower-case name for files.
    pub fn name(self) -> &'static str {
        match self {
            Method::Variance => "variance",
            Method::Sure => "sure",
            Method::Uniform => "uniform",
            Method::Ours => "ours",
        }
    }

    /// Name for tables.
    pub fn label(self) -> &'static str {
        match self {
            Method::Variance => "Variance",
            Method::Sure => "SURE",
            Method::Uniform => "Uniform",
            Method::Ours => "Ours",
        }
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
    /// How large an image a denoiser takes in one piece ([`Models::with_tiling`]).
    tiling: Tiling,
}

/// One method's denoiser as its models directory runs it ([`InferenceConfig`]).
#[derive(Clone, Copy, Debug)]
pub struct MethodDenoiser<'a> {
    /// The network.
    pub network: &'a AnyDenoiser,
    /// How it is run.
    pub self_ensemble: SelfEnsemble,
    /// What its kernels filter at directly seen emitters.
    pub emission: EmissionHandling,
    /// How large an image it denoises in one piece.
    pub tiling: Tiling,
}

impl MethodDenoiser<'_> {
    /// [`AnyDenoiser::denoise`], run as the directory says (no emission buffer: the whole
    /// colour is filtered).
    pub fn denoise(&self, input: &PlanarImage, spp: &[u32]) -> Result<RgbImage> {
        self.denoise_with_emission(input, spp, None)
    }

    /// [`MethodDenoiser::denoise`] given the render's directly seen emission (`3 x H x W`
    /// planes), which the directory's [`EmissionHandling`] uses or ignores.
    pub fn denoise_with_emission(
        &self,
        input: &PlanarImage,
        spp: &[u32],
        emission: Option<&[f32]>,
    ) -> Result<RgbImage> {
        let emission = match self.emission {
            EmissionHandling::KeptOut | EmissionHandling::FilteredApart => emission,
            EmissionHandling::Filtered => None,
        };
        crate::self_ensemble::run_with_emission(self.self_ensemble, input, spp, emission, |x, s, e| {
            crate::tiling::denoise_tiled(self.tiling, x, s, e, |x, s, e| self.network.denoise_with_emission(x, s, e))
        })
    }

    /// [`MethodDenoiser::denoise_with_emission`] of a render's buffers (their network input
    /// and emission planes), bit for bit. When the image is tiled and run in one pass, each
    /// tile's input is read straight from the sums, so the whole input is never held (at
    /// 3840 x 2160 it is 365 MB and its emission 100 MB). The caller has checked the buffers
    /// ([`Models::denoise_buffers`] does).
    pub fn denoise_buffers(&self, buffers: &dasr_render::RenderBuffers) -> Result<RgbImage> {
        let (w, h) = (buffers.width as usize, buffers.height as usize);
        if self.self_ensemble != SelfEnsemble::None || !self.tiling.tiles_image(w, h) {
            let input = PlanarImage::from_buffers(buffers);
            return self.denoise_with_emission(&input, &buffers.spp, Some(&crate::emission_planes(buffers)));
        }
        let with_emission = self.emission != EmissionHandling::Filtered;
        let crop = |[x0, y0, x1, y1]: [usize; 4]| {
            let (tw, th) = (x1 - x0, y1 - y0);
            let pixel = |k: usize| (y0 + k / tw) * w + x0 + k % tw;
            let mut tile = PlanarImage::zeros(tw as u32, th as u32);
            for (c, plane) in tile.data.chunks_mut(tw * th).enumerate() {
                plane.iter_mut().enumerate().for_each(|(k, v)| *v = PlanarImage::buffer_mean(buffers, c, pixel(k)));
            }
            let spp: Vec<u32> = (0..tw * th).map(|k| buffers.spp[pixel(k)]).collect();
            let emission = with_emission.then(|| {
                (0..3 * tw * th)
                    .map(|j| {
                        let i = pixel(j % (tw * th));
                        dasr_render::RenderBuffers::mean_of(buffers.emission_sum[i][j / (tw * th)], buffers.spp[i])
                    })
                    .collect()
            });
            (tile, spp, emission)
        };
        crate::tiling::denoise_tiles_with(self.tiling, w, h, crop, |x, s, e| {
            self.network.denoise_with_emission(x, s, e)
        })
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
                return Err(DasrError::MissingWeights { path: p });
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
        for (stem, manifest) in &manifests {
            if let Some(m) = manifest {
                m.check_describes(&file(stem), stem)?;
            }
        }
        let inference = InferenceConfig::read(dir)?;
        let models = Models {
            dir: dir.into(),
            sampling_map,
            denoisers,
            manifests,
            one_denoiser: None,
            inference,
            tiling: Tiling::default(),
        };
        models.check_trained_together()?;
        models.with_inference(inference).map_err(|e| DasrError::Format {
            path: dir.join(crate::self_ensemble::INFERENCE_FILE),
            message: e.to_string(),
        })
    }

    /// The same networks run as `inference` says instead of the directory's
    /// `inference.json` (the denoisers' ensemble and emission handling, both networks'
    /// precision, the sampling-map network's block size).
    pub fn with_inference(mut self, inference: InferenceConfig) -> Result<Models> {
        let scale = inference.map_scale.unwrap_or(self.sampling_map.trained_scale());
        self.sampling_map =
            self.sampling_map.with_precision(inference.precision).with_scale(scale)?.with_tiling(self.tiling);
        let apart = inference.emission == EmissionHandling::FilteredApart;
        self.denoisers =
            self.denoisers.iter().map(|d| d.with_precision(inference.precision).with_emission_apart(apart)).collect();
        self.inference = inference;
        Ok(self)
    }

    /// Refuses networks that were not trained together, naming both files and what
    /// differs: when any network has a manifest every one must; every manifest must record
    /// the same dataset keys; and the sampling map and Ours' denoiser (trained jointly in
    /// stage 3) must come from the same profile and share their last phase record exactly.
    /// A directory without any manifest (bare weight files, e.g. [`Models::write_untrained`])
    /// cannot be checked and is accepted with a warning.
    pub fn check_trained_together(&self) -> Result<()> {
        let path = |name: &str| self.dir.join(format!("{name}.manifest.json"));
        let present: Vec<(&String, &ModelManifest)> =
            self.manifests.iter().filter_map(|(n, m)| m.as_ref().map(|m| (n, m))).collect();
        if present.is_empty() {
            tracing::warn!(
                "{}: no manifests; whether these networks were trained together cannot be checked",
                self.dir.display()
            );
            return Ok(());
        }
        if let Some((missing, _)) = self.manifests.iter().find(|(_, m)| m.is_none()) {
            return Err(DasrError::NotTrainedTogether {
                first: path(present[0].0),
                second: path(missing),
                message: "the first exists, the second is missing: a models directory ships a manifest beside \
                          every network, or none"
                    .into(),
            });
        }
        let (n0, m0) = present[0];
        let keys = |m: &ModelManifest| (m.dataset_key.clone(), m.extra_dataset_keys.clone());
        if let Some((n, m)) = present.iter().find(|(_, m)| keys(m) != keys(m0)) {
            return Err(DasrError::NotTrainedTogether {
                first: path(n0),
                second: path(n),
                message: format!("trained on dataset keys {:?} and {:?} respectively", keys(m0), keys(m)),
            });
        }
        let ours = denoiser_file(Method::Ours);
        let find = |name: &str| self.manifests.iter().find(|(n, _)| n == name).and_then(|(_, m)| m.as_ref());
        if let (Some(map), Some(den)) = (find(SAMPLING_MAP_FILE), find(ours)) {
            let describe = |m: &ModelManifest| match m.phases.last() {
                Some(p) => format!(
                    "profile {}, last phase {} ({} iterations, {:.1} s, selected iteration {})",
                    m.profile,
                    p.phase,
                    p.iterations,
                    p.wall_seconds,
                    p.selected.map_or("none".into(), |s| s.iteration.to_string())
                ),
                None => "no phases recorded".into(),
            };
            if map.phases.last() != den.phases.last() || map.profile != den.profile {
                return Err(DasrError::NotTrainedTogether {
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
        self.manifests.iter().find_map(|(_, m)| m.as_ref().map(|m| m.dataset_key.as_str()))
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
            emission: self.inference.emission,
            tiling: self.tiling,
        }
    }

    /// Another tiling of large images for the denoisers ([`Tiling::NONE`]: always whole,
    /// fastest, memory grows with the image).
    pub fn with_tiling(mut self, tiling: Tiling) -> Models {
        self.tiling = tiling;
        self.sampling_map = self.sampling_map.with_tiling(tiling);
        self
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
            let bytes = std::fs::read(&p).map_err(|e| DasrError::io(&p, e))?;
            for b in bytes {
                h = (h ^ b as u64).wrapping_mul(0x100_0000_01B3);
            }
        }
        let ensemble = format!(
            "{}{}{}{}",
            match self.inference.self_ensemble {
                SelfEnsemble::None => "",
                SelfEnsemble::Flips => "-flips",
                SelfEnsemble::FlipPair => "-flip-pair",
            },
            match self.inference.emission {
                EmissionHandling::Filtered => "",
                EmissionHandling::KeptOut => "-emission-kept-out",
                EmissionHandling::FilteredApart => "-emission-apart",
            },
            // the precision this CPU runs (bf16 falls back to f32 without AVX-512 BF16)
            match self.sampling_map.precision() {
                dasr_nn::Precision::Fp32 => "",
                dasr_nn::Precision::Bf16 => "-bf16",
            },
            match self.sampling_map.scale() {
                1 => String::new(),
                s => format!("-map-scale-{s}"),
            }
        );
        Ok(match self.one_denoiser {
            Some(m) => format!("{h:016x}-all-{}{ensemble}", m.name()),
            None => format!("{h:016x}{ensemble}"),
        })
    }

    /// Writes freshly initialised CPU networks (seeded) into `dir`: for tests and smoke
    /// runs before trained weights exist. Their outputs mean nothing.
    pub fn write_untrained(dir: &Path, seed: u64) -> Result<()> {
        let dev = Cpu::default();
        std::fs::create_dir_all(dir).map_err(|e| DasrError::io(dir, e))?;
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
    use dasr_nn::{Architecture, CpuKernelSppDenoiser, SamplingMapConfig};

    fn tmpdir(name: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("dasr-models-{}-{name}", std::process::id()));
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
    fn a_five_scale_denoiser_loads_by_its_name_and_runs_as_the_network_it_was() {
        use dasr_nn::CpuKernelSpp5Denoiser;
        let dir = tmpdir("five");
        let dev = Cpu::default();
        let f = dir.join("five.safetensors");
        let net = Denoiser::<CpuKernelSpp5Denoiser>::new(&dev, 4, dasr_nn::InputNormalisation::default()).unwrap();
        net.save(&f, &serde_json::json!({})).unwrap();
        let d = AnyDenoiser::load(&f, &dev).unwrap();
        assert_eq!(d.architecture(), CpuKernelSpp5Denoiser::NAME);
        // an odd size, padded to the U-Net's multiple inside
        let (w, h) = (37u32, 21u32);
        let mut input = PlanarImage::zeros(w, h);
        for (i, v) in input.data.iter_mut().enumerate() {
            *v = ((i * 13) % 7) as f32 / 7.0;
        }
        let spp = vec![4u32; (w * h) as usize];
        let ours = d.denoise(&input, &spp).unwrap();
        let planes = dasr_nn::sample_count::append_spp_channel(&input.data, 1, h as usize, w as usize, &spp).unwrap();
        let compiled = net.compile(dasr_nn::Precision::Fp32).unwrap();
        let want = compiled.denoise(&planes, [1, 12, h as usize, w as usize], None).unwrap();
        assert_eq!(ours.data, want);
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
        // bf16 convolutions and the map network on 2x2 blocks: the budget still exact, the
        // image finite and close, the cache keys naming both (bf16 where the CPU has it)
        std::fs::write(dir.join(crate::self_ensemble::INFERENCE_FILE), r#"{"precision": "bf16", "map_scale": 2}"#)
            .unwrap();
        let fast = Models::load(&dir).unwrap();
        assert_eq!(fast.sampling_map.scale(), 2);
        let bf16 = fast.sampling_map.precision() == dasr_nn::Precision::Bf16;
        let tag = if bf16 { "-bf16-map-scale-2" } else { "-map-scale-2" };
        assert_eq!(fast.fingerprint().unwrap(), format!("{f1}{tag}"));
        let map = fast.sampling_map.sampling_map(&input, &SamplingMapConfig::default()).unwrap();
        assert_eq!(map.iter().sum::<u32>(), 3 * 240);
        let y = fast.denoiser(Method::Ours).denoise_uniform(&input, 4).unwrap();
        let rms = |v: &mut dyn Iterator<Item = f32>| {
            let (s, n) = v.fold((0.0f64, 0usize), |(s, n), x| (s + (x as f64).powi(2), n + 1));
            (s / n as f64).sqrt()
        };
        let diff = rms(&mut y.data.iter().zip(&out.data).map(|(a, b)| a - b));
        assert!(y.data.iter().all(|v| v.is_finite()) && diff <= 0.01 * rms(&mut out.data.iter().copied()), "{diff}");
        for bad in [r#"{"map_scale": 0}"#, r#"{"map_scale": 9}"#, r#"{"precision": "fp16"}"#] {
            std::fs::write(dir.join(crate::self_ensemble::INFERENCE_FILE), bad).unwrap();
            let e = Models::load(&dir).unwrap_err().to_string();
            assert!(e.contains(crate::self_ensemble::INFERENCE_FILE), "{bad}: {e}");
        }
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
            Err(DasrError::UnknownArchitecture { found, .. }) => assert_eq!(found, CpuDenoiser::NAME),
            other => panic!("expected UnknownArchitecture, got {other:?}"),
        }
        std::fs::write(dir.join("sampling-map.safetensors"), b"not a weight file").unwrap();
        assert!(matches!(Models::load(&dir), Err(DasrError::Format { .. })));
        std::fs::remove_dir_all(&dir).unwrap();
    }

    /// Writes a manifest that truly describes `dir/name.safetensors`.
    fn manifest(dir: &Path, name: &str, key: &str, wall: f64, selected: u64) -> ModelManifest {
        let weights = dir.join(format!("{name}.safetensors"));
        let header = crate::manifest::WeightsHeader::read(&weights).unwrap();
        let sel = crate::manifest::Selection { iteration: selected, validation_loss: 0.1, validation_rmse: None };
        let phase = crate::manifest::PhaseResult {
            phase: "stage3-joint".into(),
            iterations: 100,
            final_train_loss: 0.2,
            final_validation_loss: 0.1,
            wall_seconds: wall,
            skipped_steps: 0,
            files: vec![],
            selected: Some(sel),
        };
        let m = ModelManifest {
            network: name.into(),
            profile: "p".into(),
            architecture: header.architecture,
            dataset_key: key.into(),
            extra_dataset_keys: vec![],
            phases: vec![phase],
            iterations: 100,
            final_train_loss: 0.2,
            final_validation_loss: 0.1,
            selected: Some(sel),
            checksum: header.checksum,
            wall_seconds: wall,
            commit: None,
            training_profile: serde_json::json!({}),
        };
        m.write_beside(&weights).unwrap();
        m
    }

    const ALL: [&str; 5] = ["sampling-map", "denoiser-ours", "denoiser-uniform", "denoiser-variance", "denoiser-sure"];

    #[test]
    fn manifests_are_read_and_must_describe_their_file() {
        let dir = tmpdir("manifest");
        Models::write_untrained(&dir, 1).unwrap();
        for n in ALL {
            manifest(&dir, n, "k1", 10.0, 50);
        }
        let models = Models::load(&dir).unwrap();
        let m = models.manifests.iter().find(|(n, _)| n == "denoiser-ours").unwrap().1.clone().unwrap();
        assert_eq!((m.iterations, m.final_validation_loss), (100, 0.1));
        // Not a manifest, or one with a field this version does not know.
        std::fs::write(dir.join("denoiser-ours.manifest.json"), "{oops").unwrap();
        assert!(matches!(Models::load(&dir), Err(DasrError::Format { .. })));
        let mut text = serde_json::to_value(&m).unwrap();
        text["surprise"] = serde_json::json!(1);
        std::fs::write(dir.join("denoiser-ours.manifest.json"), text.to_string()).unwrap();
        let e = Models::load(&dir).unwrap_err().to_string();
        assert!(e.contains("denoiser-ours.manifest.json") && e.contains("surprise"), "{e}");
        // Uniform's weights copied over Ours' (manifest kept): the checksums differ.
        manifest(&dir, "denoiser-ours", "k1", 10.0, 50);
        std::fs::copy(dir.join("denoiser-uniform.safetensors"), dir.join("denoiser-ours.safetensors")).unwrap();
        let e = Models::load(&dir).unwrap_err().to_string();
        assert!(e.contains("denoiser-ours.manifest.json") && e.contains("denoiser-ours.safetensors"), "{e}");
        assert!(e.contains("checksum"), "{e}");
        // Another network's manifest beside a file.
        Models::write_untrained(&dir, 1).unwrap();
        let uniform = std::fs::read(dir.join("denoiser-uniform.manifest.json")).unwrap();
        std::fs::write(dir.join("denoiser-ours.manifest.json"), uniform).unwrap();
        let e = Models::load(&dir).unwrap_err().to_string();
        assert!(e.contains("network `denoiser-uniform`"), "{e}");
        // One manifest deleted.
        manifest(&dir, "denoiser-ours", "k1", 10.0, 50);
        Models::load(&dir).unwrap();
        std::fs::remove_file(dir.join("denoiser-sure.manifest.json")).unwrap();
        let e = Models::load(&dir).unwrap_err().to_string();
        assert!(e.contains("denoiser-sure.manifest.json") && e.contains("missing"), "{e}");
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn networks_not_trained_together_are_refused_naming_both_sides() {
        let dir = tmpdir("pairing");
        Models::write_untrained(&dir, 1).unwrap();
        for n in ALL {
            manifest(&dir, n, "k1", 10.0, 50);
        }
        let models = Models::load(&dir).unwrap();
        assert_eq!(models.dataset_key(), Some("k1"));
        // Ours' denoiser from another selection of the joint stage.
        manifest(&dir, "denoiser-ours", "k1", 10.0, 60);
        let e = Models::load(&dir).unwrap_err().to_string();
        assert!(e.contains("sampling-map.manifest.json") && e.contains("denoiser-ours.manifest.json"), "{e}");
        assert!(e.contains("selected iteration 50") && e.contains("selected iteration 60"), "{e}");
        // ... or from another run (the phase's wall time differs).
        manifest(&dir, "denoiser-ours", "k1", 11.0, 50);
        let e = Models::load(&dir).unwrap_err().to_string();
        assert!(e.contains("10.0 s") && e.contains("11.0 s"), "{e}");
        // A baseline denoiser trained on another dataset.
        manifest(&dir, "denoiser-ours", "k1", 10.0, 50);
        manifest(&dir, "denoiser-sure", "k2", 10.0, 50);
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
