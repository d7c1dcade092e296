//! How a scene is named on the command line: a TOML scene file path.
//! (`showcase:NAME` and `procedural:SEED` join when their generators land.)

use std::path::Path;

use anyhow::Context;
use dasr_render::scene_file::{load_scene_description, RenderDefaults};
use dasr_render::Scene;

/// A scene and the render defaults that came with it.
pub struct NamedScene {
    pub scene: Scene,
    pub defaults: RenderDefaults,
    pub label: String,
}

/// Resolves a scene argument.
pub fn load(arg: &str) -> anyhow::Result<NamedScene> {
    let path = Path::new(arg);
    let d = load_scene_description(path).with_context(|| format!("loading scene '{arg}'"))?;
    let label = path.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_else(|| arg.to_string());
    Ok(NamedScene { scene: d.scene, defaults: d.render, label })
}
