//! The options every command that runs the networks takes to override the models
//! directory's `inference.json` for one run (`dasr::InferenceConfig`), and the one loader
//! that applies them.

use std::path::Path;

use anyhow::Context;
use clap::Args;
use dasr_eval::Models;

/// Overrides of `DIR/inference.json` (and the tile size); each unset option keeps the
/// file's value.
#[derive(Args, Clone, Debug, Default)]
pub struct InferenceArgs {
    /// How each denoiser is evaluated: `none` (one pass), `flips` (the mean of the four
    /// flips) or `flip-pair` (as it is and flipped in x and y).
    #[arg(long, value_parser = parse_kebab::<dasr::SelfEnsemble>)]
    pub self_ensemble: Option<dasr::SelfEnsemble>,
    /// The networks' convolutions: `fp32` or `bf16` (AVX-512 BF16; f32 on CPUs without it).
    #[arg(long, value_parser = parse_kebab::<dasr_nn::Precision>)]
    pub precision: Option<dasr_nn::Precision>,
    /// The sampling-map network on blocks of N x N pixels (1 to 8), its output interpolated
    /// back (default: the scale it was trained at).
    #[arg(long, value_parser = parse_map_scale)]
    pub map_scale: Option<usize>,
    /// Both networks run in tiles of at most (N + 96)² pixels (cores with 48 pixels of
    /// context, near-equal) on images larger than N², so memory stays bounded: a smaller N
    /// needs less memory and more time (default 768: 1920 x 1080 in four tiles).
    #[arg(long, value_parser = parse_tile)]
    pub tile: Option<usize>,
    /// What the kernels filter at directly seen emitters: `filtered`, `kept-out` or
    /// `filtered-apart`.
    #[arg(long, value_parser = parse_kebab::<dasr::EmissionHandling>)]
    pub emission: Option<dasr::EmissionHandling>,
}

fn parse_map_scale(s: &str) -> Result<usize, String> {
    match s.parse::<usize>() {
        Ok(v) if (1..=8).contains(&v) => Ok(v),
        _ => Err(format!("'{s}': a block side from 1 to 8")),
    }
}

fn parse_tile(s: &str) -> Result<usize, String> {
    match s.parse::<usize>() {
        Ok(v) if (64..=1 << 16).contains(&v) => Ok(v),
        _ => Err(format!("'{s}': a tile side of at least 64 pixels")),
    }
}

fn parse_kebab<T: serde::de::DeserializeOwned>(s: &str) -> Result<T, String> {
    serde_json::from_value(serde_json::Value::String(s.to_string())).map_err(|e| format!("'{s}': {e}"))
}

impl InferenceArgs {
    /// Loads `weights` and applies the overrides.
    pub fn load(&self, weights: &Path) -> anyhow::Result<Models> {
        let models = Models::load(weights).with_context(|| format!("loading the networks of {}", weights.display()))?;
        let mut cfg = models.inference();
        if let Some(v) = self.self_ensemble {
            cfg.self_ensemble = v;
        }
        if let Some(v) = self.precision {
            cfg.precision = v;
        }
        if let Some(v) = self.map_scale {
            cfg.map_scale = Some(v);
        }
        if let Some(v) = self.emission {
            cfg.emission = v;
        }
        let models = models.with_inference(cfg)?;
        Ok(match self.tile {
            Some(core) => models.with_tiling(dasr::Tiling { core, ..dasr::Tiling::default() }),
            None => models,
        })
    }

    /// The same overrides as command-line arguments, for a child `xtask` process.
    pub fn to_args(&self) -> Vec<String> {
        let kebab = |v: serde_json::Value| v.as_str().unwrap_or_default().to_string();
        let mut a = Vec::new();
        if let Some(v) = self.self_ensemble {
            a.extend(["--self-ensemble".into(), kebab(serde_json::json!(v))]);
        }
        if let Some(v) = self.precision {
            a.extend(["--precision".into(), kebab(serde_json::json!(v))]);
        }
        if let Some(v) = self.map_scale {
            a.extend(["--map-scale".into(), v.to_string()]);
        }
        if let Some(v) = self.emission {
            a.extend(["--emission".into(), kebab(serde_json::json!(v))]);
        }
        if let Some(v) = self.tile {
            a.extend(["--tile".into(), v.to_string()]);
        }
        a
    }
}
