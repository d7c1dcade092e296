//! Adaptive rendering with the shipped networks, as a program that depends on `dasr` alone:
//! `cargo run --release -p embed-dasr -- OUT.exr [SCENE.toml]` (the Cornell box without a
//! scene file). Prints the map's range and the phase times.
use dasr::{AdaptiveRenderer, Budget, Models};
use dasr_render::{
    output::write_exr_channels, scene_file::load_scene_file, showcase, PreparedScene, RenderSettings, Renderer,
};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let out_path = args.first().ok_or("usage: embed-dasr OUT.exr [SCENE.toml]")?;
    let scene = match args.get(1) {
        Some(path) => load_scene_file(path.as_ref())?,
        None => showcase::cornell_box(),
    };
    let models_dir = concat!(env!("CARGO_MANIFEST_DIR"), "/../../models/default");
    dasr::keep_freed_memory(); // reuse freed memory across the networks' passes
    let models = Models::load(models_dir.as_ref())?; // manifests checked, inference.json applied
    let prepared = PreparedScene::new(&scene)?;
    let renderer = Renderer::new(&prepared, RenderSettings::new(128, 128).seed(7));
    let out = AdaptiveRenderer::new(&models).budget(Budget::total(4)?).render(&renderer)?;
    let max = out.additional.iter().max().unwrap_or(&0);
    let t = out.times;
    println!(
        "1 + 3 spp, map 0..{max}; render {:.2}+{:.2} s, map {:.2} s, denoise {:.2} s",
        t.render_initial, t.render_adaptive, t.map, t.denoise
    );
    write_exr_channels(out_path.as_ref(), 128, 128, out.denoised.exr_channels())?;
    Ok(())
}
