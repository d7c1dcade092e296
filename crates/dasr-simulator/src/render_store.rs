//! Rendering a view's [`PowerOfTwoRenders`] with `dasr-render`: every level
//! and alternative with its own seed (so all images are independent), and
//! the reference with another. A view with more than
//! [`MAX_INVALID_SAMPLE_FRACTION`] of its samples non-finite is an error, not a
//! stored view.

use std::time::Instant;

use dasr_render::render::{PreparedScene, RenderSettings, Renderer};

use crate::error::{Result, SimulatorError};
use crate::planar::PlanarImage;
use crate::store::{FileEntry, PowerOfTwoRenders, StoreLayout, StoredEmission, ViewManifest, FORMAT_VERSION};

/// The seed of level `level`, alternative `alternative` (`None`: the
/// reference) of a view whose base seed is `base`: a SplitMix64 mix, so seeds
/// of different images and views never coincide in practice.
pub fn image_seed(base: u64, level: Option<u32>, alternative: u32) -> u64 {
    let tag = match level {
        Some(l) => ((l as u64) << 32) | alternative as u64,
        None => u64::MAX,
    };
    let mut z = base ^ tag.wrapping_mul(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// The largest fraction of a view's samples that may have NaN or infinite radiance
/// (the renderer counts them in `RenderBuffers::invalid_samples` and gives them zero
/// radiance): one in ten thousand. Valid scenes have none (the shipped datasets have
/// none); a few can come from rare numerical corner cases, but more means a broken
/// scene (an emitter so bright that radiance overflows) or a renderer bug, and training
/// on the zeroed samples would teach the networks an image that was never rendered.
pub const MAX_INVALID_SAMPLE_FRACTION: f64 = 1e-4;

/// Checks that `invalid` of `samples` samples rendered for view `view` is at most
/// [`MAX_INVALID_SAMPLE_FRACTION`]; the error names the view and the fraction.
pub fn check_invalid_samples(view: &str, invalid: u64, samples: u64) -> Result<()> {
    let fraction = if samples == 0 { 0.0 } else { invalid as f64 / samples as f64 };
    if fraction > MAX_INVALID_SAMPLE_FRACTION {
        return Err(SimulatorError::InvalidSamples {
            view: view.to_string(),
            invalid,
            samples,
            fraction,
            max: MAX_INVALID_SAMPLE_FRACTION,
        });
    }
    Ok(())
}

/// What identifies a stored view besides its pixels.
#[derive(Clone, Debug)]
pub struct ViewSpec {
    /// View name, e.g. `train/proc-00012`.
    pub view: String,
    /// Configuration key (generator, renderer and settings).
    pub config_key: String,
    /// Base seed of the view's renders.
    pub seed: u64,
}

/// Renders every level, alternative and the reference of one view.
/// `settings` gives size and path depth; its seed is replaced per image.
/// `progress(done_spp, total_spp)` is called after each image. More than
/// [`MAX_INVALID_SAMPLE_FRACTION`] non-finite samples over the view is an error
/// ([`check_invalid_samples`]).
pub fn render_view(
    scene: &PreparedScene,
    settings: RenderSettings,
    layout: StoreLayout,
    spec: &ViewSpec,
    progress: &dyn Fn(u64, u64),
) -> Result<PowerOfTwoRenders> {
    let start = Instant::now();
    let total = layout.samples_per_view();
    let mut done = 0u64;
    let mut invalid = 0u64;
    let mut files = Vec::new();
    let mut emission = Vec::new();
    let mut render = |level: Option<u32>, alternative: u32, spp: u32| -> Result<PlanarImage> {
        let seed = image_seed(spec.seed, level, alternative);
        let buffers = Renderer::new(scene, settings.seed(seed)).render_uniform(spp)?;
        invalid += buffers.invalid_samples;
        done += spp as u64;
        progress(done, total);
        files.push(FileEntry { name: String::new(), level, alternative, spp, seed, bytes: 0, crc32: 0 });
        emission.push(PlanarImage::emission_from_buffers(&buffers));
        Ok(PlanarImage::from_buffers(&buffers))
    };
    let mut levels = Vec::with_capacity(layout.levels as usize);
    for i in 0..layout.levels {
        let mut alts = Vec::with_capacity(layout.alternatives as usize);
        for a in 0..layout.alternatives {
            alts.push(render(Some(i), a, 1 << i)?);
        }
        levels.push(alts);
    }
    let reference = render(None, 0, layout.reference_spp)?;
    check_invalid_samples(&spec.view, invalid, total * settings.width as u64 * settings.height as u64)?;
    let manifest = ViewManifest {
        format_version: FORMAT_VERSION,
        view: spec.view.clone(),
        config_key: spec.config_key.clone(),
        renderer_version: dasr_render::RENDERER_VERSION.to_string(),
        width: settings.width,
        height: settings.height,
        layout,
        files,
        render_seconds: start.elapsed().as_secs_f64(),
        invalid_samples: invalid,
        emission: true,
    };
    // the emission of each render, in the order rendered: levels (alternatives within), reference
    let mut emission = emission.into_iter();
    let emission_levels =
        levels.iter().map(|l| l.iter().map(|_| emission.next().expect("one per render")).collect()).collect();
    let emission =
        Some(StoredEmission { levels: emission_levels, reference: emission.next().expect("the reference's") });
    let renders = PowerOfTwoRenders { manifest, levels, reference, emission };
    renders.validate()?;
    Ok(renders)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn invalid_samples_up_to_the_stated_fraction_are_accepted() {
        let samples = 1_000_000;
        let at = (samples as f64 * MAX_INVALID_SAMPLE_FRACTION) as u64;
        check_invalid_samples("train/v", 0, samples).unwrap();
        check_invalid_samples("train/v", at, samples).unwrap();
        check_invalid_samples("train/v", 0, 0).unwrap();
        let e = check_invalid_samples("train/v", at + 1, samples).unwrap_err().to_string();
        assert!(
            e.contains("'train/v'")
                && e.contains("1.01e-4")
                && e.contains("fraction 1e-4")
                && e.contains(&format!("{} of {samples}", at + 1)),
            "{e}"
        );
    }
}
