//! Denoising in tiles, so memory stays bounded at any image size (the sampling-map network
//! tiles the same way, inside `dasr_nn::CompiledSamplingMap`): the image is cut into
//! cores of `core x core` pixels, each denoised with `overlap` pixels of its neighbours
//! around it (clamped at the image's edges) and only its core kept. The kernels' footprint
//! (23 pixels) lies inside the overlap, so every core pixel filters the same radiance as
//! untiled; the U-Net's own receptive field is larger, so its kernels may differ slightly
//! near a seam (measured and bounded by a test). Tiles run one after another, each on every
//! core; the result is the same on any thread count.

use dasr_simulator::PlanarImage;

use crate::error::Result;
use crate::image::RgbImage;

/// How large an image is denoised in one piece, and the tiles beyond that.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Tiling {
    /// Side of a tile's core in pixels; an image of at most `core x core` pixels' area is
    /// denoised whole.
    pub core: usize,
    /// Pixels of context around each core.
    pub overlap: usize,
}

impl Default for Tiling {
    /// Cores of 1536 x 1536 with 48 pixels of context: up to 1920 x 1080 an image is
    /// denoised whole (tiling there costs a fifth more time for a fifth less memory,
    /// measured), a 3840 x 2160 one in six tiles.
    fn default() -> Self {
        Tiling { core: 1536, overlap: 48 }
    }
}

impl Tiling {
    /// Never tiles.
    pub const NONE: Tiling = Tiling { core: usize::MAX, overlap: 0 };

    fn tiles(&self, w: usize, h: usize) -> Vec<[usize; 4]> {
        let core = self.core.max(1);
        let mut out = Vec::new();
        for y0 in (0..h).step_by(core) {
            for x0 in (0..w).step_by(core) {
                out.push([x0, y0, (x0 + core).min(w), (y0 + core).min(h)]);
            }
        }
        out
    }
}

fn crop_planes<T: Copy>(data: &[T], w: usize, h: usize, [x0, y0, x1, y1]: [usize; 4]) -> Vec<T> {
    let (cw, m) = (x1 - x0, w * h);
    let mut out = Vec::with_capacity(data.len() / m.max(1) * cw * (y1 - y0));
    for plane in data.chunks(m.max(1)) {
        for y in y0..y1 {
            out.extend_from_slice(&plane[y * w + x0..y * w + x1]);
        }
    }
    out
}

/// `denoise` of `input` (pixel `p` holding `spp[p]` samples, optional emission planes) as
/// `tiling` says: whole when its area is at most `core²`, else core by core.
pub fn denoise_tiled(
    tiling: Tiling,
    input: &PlanarImage,
    spp: &[u32],
    emission: Option<&[f32]>,
    denoise: impl Fn(&PlanarImage, &[u32], Option<&[f32]>) -> Result<RgbImage>,
) -> Result<RgbImage> {
    let (w, h) = (input.width as usize, input.height as usize);
    if w.saturating_mul(h) <= tiling.core.saturating_mul(tiling.core) {
        return denoise(input, spp, emission);
    }
    let mut out = vec![0.0f32; 3 * w * h];
    for core in tiling.tiles(w, h) {
        let [x0, y0, x1, y1] = core;
        let o = tiling.overlap;
        let ext = [x0.saturating_sub(o), y0.saturating_sub(o), (x1 + o).min(w), (y1 + o).min(h)];
        let (ew, eh) = (ext[2] - ext[0], ext[3] - ext[1]);
        let tile = PlanarImage { width: ew as u32, height: eh as u32, data: crop_planes(&input.data, w, h, ext) };
        let e = emission.map(|e| crop_planes(e, w, h, ext));
        let y = denoise(&tile, &crop_planes(spp, w, h, ext), e.as_deref())?;
        for c in 0..3 {
            for yy in y0..y1 {
                let src = &y.data[c * ew * eh + (yy - ext[1]) * ew + (x0 - ext[0])..][..x1 - x0];
                out[c * w * h + yy * w + x0..][..x1 - x0].copy_from_slice(src);
            }
        }
    }
    RgbImage::new(input.width, input.height, out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tiles_cover_the_image_once_and_a_local_filter_is_unchanged() {
        let t = Tiling { core: 7, overlap: 2 };
        let (w, h) = (23usize, 10usize);
        let mut seen = vec![0u32; w * h];
        for [x0, y0, x1, y1] in t.tiles(w, h) {
            for y in y0..y1 {
                for x in x0..x1 {
                    seen[y * w + x] += 1;
                }
            }
        }
        assert!(seen.iter().all(|&n| n == 1));
        // a 3x3 box filter (radius 1 <= overlap) gives the same image tiled and whole
        let mut input = PlanarImage::zeros(w as u32, h as u32);
        input.data.iter_mut().enumerate().for_each(|(i, v)| *v = ((i * 37) % 11) as f32);
        let spp = vec![1u32; w * h];
        let boxf = |x: &PlanarImage, _: &[u32], _: Option<&[f32]>| {
            let (w, h) = (x.width as usize, x.height as usize);
            let mut o = vec![0.0f32; 3 * w * h];
            for c in 0..3 {
                for y in 0..h {
                    for xx in 0..w {
                        let mut s = 0.0;
                        for dy in -1i64..=1 {
                            for dx in -1i64..=1 {
                                let (yy, xq) =
                                    ((y as i64 + dy).clamp(0, h as i64 - 1), (xx as i64 + dx).clamp(0, w as i64 - 1));
                                s += x.data[c * w * h + yy as usize * w + xq as usize];
                            }
                        }
                        o[c * w * h + y * w + xx] = s;
                    }
                }
            }
            RgbImage::new(x.width, x.height, o)
        };
        let whole = boxf(&input, &spp, None).unwrap();
        assert_eq!(denoise_tiled(t, &input, &spp, None, boxf).unwrap(), whole);
        assert_eq!(denoise_tiled(Tiling::NONE, &input, &spp, None, boxf).unwrap(), whole);
    }

    #[test]
    fn the_shipped_sampling_map_tiled_matches_it_whole_within_the_stated_tolerance() {
        use dasr_render::{showcase, PreparedScene, RenderSettings, Renderer};
        let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../models/default");
        let models = crate::Models::load(&dir).unwrap();
        let scene = PreparedScene::new(&showcase::cornell_box()).unwrap();
        let b = Renderer::new(&scene, RenderSettings::new(320, 200).seed(9)).render_uniform(1).unwrap();
        let input = crate::network_input(&b, "test render").unwrap();
        let budget = crate::Budget::default();
        let whole = models.clone().with_tiling(Tiling::NONE).sampling_map(&input, &budget).unwrap();
        let tiled = models.with_tiling(Tiling { core: 128, overlap: 48 }).sampling_map(&input, &budget).unwrap();
        let total: u32 = whole.iter().sum();
        assert_eq!(tiled.iter().sum::<u32>(), total, "Eq. 1 holds the budget either way");
        let moved: u32 = whole.iter().zip(&tiled).map(|(a, b)| a.abs_diff(*b)).sum::<u32>() / 2;
        let share = moved as f64 / total as f64;
        eprintln!("tiled against whole: {moved} of {total} additional samples placed elsewhere ({share:.4})");
        assert!(share < MAP_TILED_MOVED_SAMPLES, "{share}");
    }

    #[test]
    fn the_shipped_denoiser_tiled_matches_it_whole_within_the_stated_tolerance() {
        use dasr_render::{showcase, PreparedScene, RenderSettings, Renderer};
        let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../models/default");
        let models = crate::Models::load(&dir).unwrap();
        let scene = PreparedScene::new(&showcase::cornell_box()).unwrap();
        let b = Renderer::new(&scene, RenderSettings::new(320, 200).seed(9)).render_uniform(4).unwrap();
        let input = crate::network_input(&b, "test render").unwrap();
        let den = models.denoiser(crate::Method::Uniform).network;
        let whole = den.denoise(&input, &b.spp).unwrap();
        let tiled = denoise_tiled(Tiling { core: 128, overlap: 48 }, &input, &b.spp, None, |x, s, e| {
            den.denoise_with_emission(x, s, e)
        })
        .unwrap();
        let (mut se, mut worst) = (0.0f64, 0.0f32);
        for (a, b) in tiled.data.iter().zip(&whole.data) {
            let d = (a - b) / (b.abs() + 0.01);
            se += (d * d) as f64;
            worst = worst.max(d.abs());
        }
        let rmse = se / whole.data.len() as f64;
        eprintln!("tiled against whole: relative MSE {rmse:.3e}, largest relative difference {worst:.3e}");
        assert!(rmse < TILED_RELATIVE_MSE, "{rmse}");
    }
}

/// How many of the additional samples the shipped sampling map places differently when its
/// network runs in tiles (48 pixels of context) than whole, as a share of the budget, which
/// the tiling's test bounds: measured 1.3 % on the Cornell box at 320 x 200 with cores of 128
/// (ten tiles; the default cores of 1536 tile only images above 1920 x 1080).
pub const MAP_TILED_MOVED_SAMPLES: f64 = 0.02;

/// The relative MSE between the shipped denoiser's output tiled (48 pixels of context) and
/// whole, which the tiling's test bounds: measured 7.0e-5 on the Cornell box at 320 x 200,
/// 4 spp, with cores of 128 (largest relative difference of one value 0.26, at a seam), about
/// a hundredth of the denoiser's own error on the test views.
pub const TILED_RELATIVE_MSE: f64 = 1e-4;
