//! How a scene is named on the command line: a TOML scene file path,
//! `showcase:NAME` (one of `dasr_render::showcase::showcase_names()`, or
//! `showcase:cornell-box`), or `procedural:SEED` (the seeded generator with
//! its default flags).

use std::path::Path;

use anyhow::Context;
use dasr_render::procedural::{generate_scene, GeneratorFlags};
use dasr_render::scene_file::{load_scene_description, RenderDefaults};
use dasr_render::{showcase, Scene};

/// A scene and the render defaults that came with it.
pub struct NamedScene {
    pub scene: Scene,
    pub defaults: RenderDefaults,
    pub label: String,
}

/// Resolves a scene argument.
pub fn load(arg: &str) -> anyhow::Result<NamedScene> {
    if let Some(name) = arg.strip_prefix("showcase:") {
        let scene = if name == "cornell-box" {
            showcase::cornell_box()
        } else {
            showcase::showcase(name).with_context(|| {
                format!(
                    "unknown showcase scene '{name}' (known: cornell-box, {})",
                    showcase::showcase_names().join(", ")
                )
            })?
        };
        return Ok(NamedScene { scene, defaults: RenderDefaults::default(), label: name.to_string() });
    }
    if let Some(seed) = arg.strip_prefix("procedural:") {
        let seed: u64 = seed.parse().with_context(|| format!("'{seed}' is not a seed (procedural:SEED)"))?;
        let scene = generate_scene(seed, &GeneratorFlags::default());
        return Ok(NamedScene { scene, defaults: RenderDefaults::default(), label: format!("procedural-{seed}") });
    }
    let path = Path::new(arg);
    let d = load_scene_description(path).with_context(|| format!("loading scene '{arg}'"))?;
    let label = path.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_else(|| arg.to_string());
    Ok(NamedScene { scene: d.scene, defaults: d.render, label })
}
