//! How a models directory's denoisers are run (`DIR/inference.json`, optional): one pass, or
//! the mean over the four flips of the image (`SelfEnsemble::Flips`: each input flipped in
//! x, in y, in both, denoised, flipped back, the four averaged), the geometric self-ensemble
//! of image restoration. Flips only: they keep any image's size, and on the test views the
//! transposed inputs (which training sees as often) scored one view 2.6 times worse.
//!
//! The file belongs to the directory, so every command that loads it (Table 1, renders,
//! the bench, and `headroom` for each weight file it scores) runs the denoisers alike, and the directory's fingerprint, every cache key,
//! names the mode.

use std::path::Path;

use dasr_simulator::PlanarImage;
use serde::{Deserialize, Serialize};

use crate::error::{DasrError, Result};
use crate::image::RgbImage;

/// File name of the inference configuration in a models directory.
pub const INFERENCE_FILE: &str = "inference.json";

/// How each denoiser is evaluated.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum SelfEnsemble {
    /// One pass.
    #[default]
    None,
    /// The mean of the four flips' passes (four times the denoiser's cost).
    Flips,
    /// The mean of two passes: the input as it is and flipped in x and y (twice the cost).
    FlipPair,
}

impl SelfEnsemble {
    /// The flips (`flip`'s `k`) whose passes are averaged.
    pub fn flips(self) -> &'static [u8] {
        match self {
            SelfEnsemble::None => &[0],
            SelfEnsemble::Flips => &[0, 1, 2, 3],
            SelfEnsemble::FlipPair => &[0, 3],
        }
    }
}

/// What the kernels of a denoiser filter at pixels that see an emitter directly.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum EmissionHandling {
    /// The whole colour, emission included, divided by the albedo (as the stored training
    /// renders hold it): an emitter's black albedo makes its demodulated radiance a hundred
    /// times its radiance.
    #[default]
    Filtered,
    /// The emission kept out of the filtered signal and added back to each pixel after
    /// (the render's `emission` buffer): no light is created at an emitter's edge, but an
    /// edge pixel keeps the noise of its few samples' coverage of the emitter.
    KeptOut,
    /// The emission kept out of the demodulated signal and filtered apart by the same
    /// kernels, never divided by the albedo: an emitter's edge is smoothed like any other
    /// edge, and a neighbour receives at most its kernels' weight of the emitter's own
    /// radiance (not a hundred times it).
    FilteredApart,
}

/// `DIR/inference.json`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct InferenceConfig {
    /// How each denoiser is evaluated.
    #[serde(default)]
    pub self_ensemble: SelfEnsemble,
    /// What the kernels filter at directly seen emitters.
    #[serde(default)]
    pub emission: EmissionHandling,
    /// The arithmetic of both networks' convolutions (`dasr_nn::Precision`): `fp32` (the
    /// default) or `bf16`, which runs at f32 on a CPU without AVX-512 BF16.
    #[serde(default)]
    pub precision: dasr_nn::Precision,
    /// The sampling-map network runs on the 1-spp buffers averaged over blocks of
    /// `map_scale x map_scale` pixels, its output interpolated back to every pixel
    /// (`dasr_nn::map_resolution`): 1 to 8 (2 costs a quarter of the time); unset, the
    /// scale the network was trained at (its weight file's training profile).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub map_scale: Option<usize>,
}

impl Default for InferenceConfig {
    fn default() -> Self {
        InferenceConfig {
            self_ensemble: SelfEnsemble::default(),
            emission: EmissionHandling::default(),
            precision: dasr_nn::Precision::default(),
            map_scale: None,
        }
    }
}

impl InferenceConfig {
    /// Reads `dir/inference.json`; the default (one pass) when there is none.
    pub fn read(dir: &Path) -> Result<InferenceConfig> {
        let path = dir.join(INFERENCE_FILE);
        if !path.exists() {
            return Ok(InferenceConfig::default());
        }
        let text = std::fs::read_to_string(&path).map_err(|e| DasrError::io(&path, e))?;
        serde_json::from_str(&text).map_err(|e| DasrError::Format {
            path,
            message: format!(
                "not an inference configuration ({{\"self_ensemble\": \"none\" | \"flips\" | \"flip-pair\", \
                 \"emission\": \"filtered\" | \"kept-out\" | \"filtered-apart\", \"precision\": \"fp32\" | \"bf16\", \"map_scale\": 1..8}}): {e}"
            ),
        })
    }
}

/// Flips `planes` of `w x h` values (x when `k & 1`, y when `k & 2`); its own inverse.
pub fn flip<T: Copy>(data: &[T], w: usize, h: usize, k: u8) -> Vec<T> {
    let m = w * h;
    let mut out = Vec::with_capacity(data.len());
    if m == 0 {
        return out;
    }
    for plane in data.chunks(m) {
        for y in 0..h {
            let sy = if k & 2 != 0 { h - 1 - y } else { y };
            let row = &plane[sy * w..][..w];
            if k & 1 != 0 {
                out.extend(row.iter().rev());
            } else {
                out.extend_from_slice(row);
            }
        }
    }
    out
}

/// `denoise` run as `mode` says on an input whose pixels hold `spp` samples.
pub fn run(
    mode: SelfEnsemble,
    input: &PlanarImage,
    spp: &[u32],
    denoise: impl Fn(&PlanarImage, &[u32]) -> Result<RgbImage>,
) -> Result<RgbImage> {
    run_with_emission(mode, input, spp, None, |x, s, _| denoise(x, s))
}

/// [`run`] with the directly seen emission (`3 x H x W` planes), flipped with the input.
pub fn run_with_emission(
    mode: SelfEnsemble,
    input: &PlanarImage,
    spp: &[u32],
    emission: Option<&[f32]>,
    denoise: impl Fn(&PlanarImage, &[u32], Option<&[f32]>) -> Result<RgbImage>,
) -> Result<RgbImage> {
    if mode == SelfEnsemble::None {
        return denoise(input, spp, emission);
    }
    let (w, h) = (input.width as usize, input.height as usize);
    let mut sum = vec![0.0f64; 3 * w * h];
    let flips = mode.flips();
    for &k in flips {
        let flipped = PlanarImage { width: input.width, height: input.height, data: flip(&input.data, w, h, k) };
        let e = emission.map(|e| flip(e, w, h, k));
        let y = denoise(&flipped, &flip(spp, w, h, k), e.as_deref())?;
        for (s, v) in sum.iter_mut().zip(flip(&y.data, w, h, k)) {
            *s += v as f64;
        }
    }
    let n = flips.len() as f64;
    RgbImage::new(input.width, input.height, sum.into_iter().map(|s| (s / n) as f32).collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_flip_is_its_own_inverse_and_moves_pixels_as_named() {
        // 3 x 2, two planes
        let d: Vec<u32> = (0..12).collect();
        assert_eq!(flip(&d, 3, 2, 0), d);
        assert_eq!(&flip(&d, 3, 2, 1)[..6], &[2, 1, 0, 5, 4, 3]);
        assert_eq!(&flip(&d, 3, 2, 2)[6..], &[9, 10, 11, 6, 7, 8]);
        assert_eq!(&flip(&d, 3, 2, 3)[..6], &[5, 4, 3, 2, 1, 0]);
        for k in 0..4 {
            assert_eq!(flip(&flip(&d, 3, 2, k), 3, 2, k), d);
        }
    }

    #[test]
    fn the_flips_ensemble_is_the_mean_of_four_passes_and_commutes_with_a_flip() {
        // a "denoiser" that is not flip-symmetric: each output value is its pixel's colour
        // plus a ramp in x and the sample count, so the four passes differ
        let (w, h) = (5usize, 3usize);
        let m = w * h;
        let data: Vec<f32> = (0..dasr_simulator::CHANNELS * m).map(|i| ((i * 37) % 11) as f32 * 0.1).collect();
        let input = PlanarImage { width: w as u32, height: h as u32, data };
        let spp: Vec<u32> = (0..m as u32).map(|p| 1 + p % 4).collect();
        let net = |x: &PlanarImage, s: &[u32]| {
            let v = (0..3 * m).map(|i| x.data[i] + (i % w) as f32 + s[i % m] as f32 * 0.5).collect();
            RgbImage::new(x.width, x.height, v)
        };
        let got = run(SelfEnsemble::Flips, &input, &spp, net).unwrap();
        // by hand: the ramp averages to (w - 1) / 2 over a flip pair, the rest is equivariant
        for i in 0..3 * m {
            let want = input.data[i] + (w - 1) as f32 / 2.0 + spp[i % m] as f32 * 0.5;
            assert!((got.data[i] - want).abs() < 1e-5, "{i}: {} vs {want}", got.data[i]);
        }
        assert_eq!(run(SelfEnsemble::None, &input, &spp, net).unwrap(), net(&input, &spp).unwrap());
        // the pair (as it is, flipped in x and y) averages the ramp too, in two passes
        let calls = std::cell::Cell::new(0);
        let pair = run(SelfEnsemble::FlipPair, &input, &spp, |x, s| {
            calls.set(calls.get() + 1);
            net(x, s)
        })
        .unwrap();
        assert_eq!(calls.get(), 2);
        for (a, b) in pair.data.iter().zip(&got.data) {
            assert!((a - b).abs() < 1e-5);
        }
        // flipping the input flips the ensemble's output
        let flipped = PlanarImage { data: flip(&input.data, w, h, 1), ..input.clone() };
        let out = run(SelfEnsemble::Flips, &flipped, &flip(&spp, w, h, 1), net).unwrap();
        for (a, b) in out.data.iter().zip(flip(&got.data, w, h, 1)) {
            assert!((a - b).abs() < 1e-5);
        }
    }

    #[test]
    fn a_bad_inference_file_is_an_error_naming_it() {
        let dir = std::env::temp_dir().join(format!("dasr-inference-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        assert_eq!(InferenceConfig::read(&dir).unwrap(), InferenceConfig::default());
        std::fs::write(dir.join(INFERENCE_FILE), r#"{"self_ensemble": "flips"}"#).unwrap();
        assert_eq!(InferenceConfig::read(&dir).unwrap().self_ensemble, SelfEnsemble::Flips);
        std::fs::write(dir.join(INFERENCE_FILE), r#"{"self_ensemble": "flip-pair", "emission": "kept-out"}"#).unwrap();
        let both = InferenceConfig::read(&dir).unwrap();
        assert_eq!((both.self_ensemble, both.emission), (SelfEnsemble::FlipPair, EmissionHandling::KeptOut));
        for bad in [
            r#"{"self_ensemble": "rotations"}"#,
            r#"{"emission": "dropped"}"#,
            r#"{"self_ensemble": "flips", "x": 1}"#,
            "{",
        ] {
            std::fs::write(dir.join(INFERENCE_FILE), bad).unwrap();
            let e = InferenceConfig::read(&dir).unwrap_err().to_string();
            assert!(e.contains("inference.json") && e.contains("inference configuration"), "{e}");
        }
        let _ = std::fs::remove_dir_all(dir);
    }
}
