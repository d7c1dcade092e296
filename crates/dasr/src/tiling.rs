//! Denoising in tiles, so memory stays bounded at any image size (the sampling-map network
//! tiles with square cores inside `dasr_nn::CompiledSamplingMap`): the image is cut into a
//! grid of near-equal cores, the grid of least work whose tiles are no larger than a
//! `core x core` core with its context, each denoised with `overlap` pixels of its neighbours
//! around it (clamped at the image's edges) and only its core kept. The kernels' footprint
//! (23 pixels, 47 with five scales) lies inside the overlap, so every core pixel filters the
//! same radiance as untiled. Each tile's context starts on a multiple of 32 pixels (the
//! U-Net's five poolings), so its pooling windows and the kernels' coarser scales cover the
//! same pixels as the whole image's; the U-Net's own receptive field is larger than the
//! overlap, so its kernels may differ slightly near a seam (measured and bounded by a test).
//! Tiles run one after another, each on every core; the result is the same on any thread
//! count.

use dasr_simulator::PlanarImage;

use crate::error::Result;
use crate::image::RgbImage;

/// A tile's context starts on a multiple of this many pixels: the U-Net's input multiple
/// (`dasr_nn::architecture::SIZE_MULTIPLE`), so a tile's poolings and kernel scales see the
/// blocks the whole image's do.
pub const TILE_ALIGNMENT: usize = dasr_nn::architecture::SIZE_MULTIPLE;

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
    /// Cores of at most 768 x 768 pixels' memory with 48 pixels of context: an image up to
    /// 768² pixels (512², 1024 x 576) is denoised whole, 1920 x 1080 in four tiles of
    /// 960 x 540 (with their aligned contexts 1.16x the pixels of one pass), 3840 x 2160 in
    /// fifteen of 768 x 720 (1.22x).
    fn default() -> Self {
        Tiling { core: 768, overlap: 48 }
    }
}

impl Tiling {
    /// Never tiles.
    pub const NONE: Tiling = Tiling { core: usize::MAX, overlap: 0 };

    /// The pixels `[x0, y0, x1, y1)` a core is denoised with: `overlap` pixels around it,
    /// clamped at the image's edges, the start rounded down to a multiple of
    /// [`TILE_ALIGNMENT`].
    fn extent(&self, [x0, y0, x1, y1]: [usize; 4], w: usize, h: usize) -> [usize; 4] {
        let start = |a: usize| a.saturating_sub(self.overlap) / TILE_ALIGNMENT * TILE_ALIGNMENT;
        [start(x0), start(y0), (x1 + self.overlap).min(w), (y1 + self.overlap).min(h)]
    }

    /// Whether a `w x h` image is denoised in tiles (its area above `core²`).
    pub fn tiles_image(&self, w: usize, h: usize) -> bool {
        w.saturating_mul(h) > self.core.saturating_mul(self.core)
    }

    /// The cores of a tiled `w x h` image: an `nx x ny` grid of near-equal cores, the grid
    /// of least extended area (cores and their context, the work a tiled pass does) whose
    /// largest extended tile is at most `(core + 2 overlap + 31)²` pixels, the memory of a
    /// square core's with its aligned context; on equal work, the fewer tiles.
    fn tiles(&self, w: usize, h: usize) -> Vec<[usize; 4]> {
        let core = self.core.max(1);
        let (mx, my) = (w.div_ceil(core).max(1), h.div_ceil(core).max(1));
        let side = core + 2 * self.overlap + TILE_ALIGNMENT - 1;
        let limit = side.saturating_mul(side);
        let bounds = |n: usize, len: usize| -> Vec<(usize, usize)> {
            (0..n).map(|k| (k * len / n, (k + 1) * len / n)).collect()
        };
        let extended = |b: &[(usize, usize)], len: usize| -> Vec<usize> {
            b.iter()
                .map(|&(a, z)| {
                    (z + self.overlap).min(len) - a.saturating_sub(self.overlap) / TILE_ALIGNMENT * TILE_ALIGNMENT
                })
                .collect()
        };
        // the square grid (mx x my) always fits, so the search has an answer
        let mut best = (usize::MAX, usize::MAX, mx, my);
        for nx in 1..=mx {
            let ex = extended(&bounds(nx, w), w);
            for ny in 1..=my {
                let ey = extended(&bounds(ny, h), h);
                let largest = ex.iter().max().unwrap_or(&0) * ey.iter().max().unwrap_or(&0);
                let work = ex.iter().sum::<usize>() * ey.iter().sum::<usize>();
                if largest <= limit && (work, nx * ny) < (best.0, best.1) {
                    best = (work, nx * ny, nx, ny);
                }
            }
        }
        let (xs, ys) = (bounds(best.2, w), bounds(best.3, h));
        ys.iter().flat_map(|&(y0, y1)| xs.iter().map(move |&(x0, x1)| [x0, y0, x1, y1])).collect()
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
    if !tiling.tiles_image(w, h) {
        return denoise(input, spp, emission);
    }
    let crop = |ext: [usize; 4]| {
        let tile = PlanarImage {
            width: (ext[2] - ext[0]) as u32,
            height: (ext[3] - ext[1]) as u32,
            data: crop_planes(&input.data, w, h, ext),
        };
        (tile, crop_planes(spp, w, h, ext), emission.map(|e| crop_planes(e, w, h, ext)))
    };
    denoise_tiles_with(tiling, w, h, crop, denoise)
}

/// A tile's denoiser input: its 11 planes, sample counts and optional emission planes.
pub(crate) type TileInput = (PlanarImage, Vec<u32>, Option<Vec<f32>>);

/// `denoise` of a `w x h` image core by core, each core's input with its context (the
/// pixels `[x0, y0, x1, y1)`) made by `crop`: the whole image's input is never held when
/// `crop` reads it from a renderer's sums.
pub(crate) fn denoise_tiles_with(
    tiling: Tiling,
    w: usize,
    h: usize,
    crop: impl Fn([usize; 4]) -> TileInput,
    denoise: impl Fn(&PlanarImage, &[u32], Option<&[f32]>) -> Result<RgbImage>,
) -> Result<RgbImage> {
    let mut out = vec![0.0f32; 3 * w * h];
    for core in tiling.tiles(w, h) {
        let [x0, y0, x1, y1] = core;
        let ext = tiling.extent(core, w, h);
        let (ew, eh) = (ext[2] - ext[0], ext[3] - ext[1]);
        let (tile, spp, e) = crop(ext);
        let y = denoise(&tile, &spp, e.as_deref())?;
        drop((tile, spp, e));
        for c in 0..3 {
            for yy in y0..y1 {
                let src = &y.data[c * ew * eh + (yy - ext[1]) * ew + (x0 - ext[0])..][..x1 - x0];
                out[c * w * h + yy * w + x0..][..x1 - x0].copy_from_slice(src);
            }
        }
    }
    RgbImage::new(w as u32, h as u32, out)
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
    fn the_grid_is_the_least_work_within_a_square_tiles_memory() {
        let t = Tiling { core: 768, overlap: 48 };
        let limit = (768 + 96 + 31) * (768 + 96 + 31);
        for (w, h) in [(1920, 1080), (3840, 2160), (1000, 300), (769, 769), (2000, 50)] {
            let tiles = t.tiles(w, h);
            let mut area = 0;
            let mut work = 0;
            for &core in &tiles {
                let [x0, y0, x1, y1] = core;
                area += (x1 - x0) * (y1 - y0);
                let [ex0, ey0, ex1, ey1] = t.extent(core, w, h);
                // the context: at least the overlap, starting on the alignment
                assert!(ex0 % TILE_ALIGNMENT == 0 && ey0 % TILE_ALIGNMENT == 0, "{w}x{h}: {core:?}");
                assert!(x0 - ex0 >= 48.min(x0) && y0 - ey0 >= 48.min(y0) && ex1 == (x1 + 48).min(w));
                let (ew, eh) = (ex1 - ex0, ey1 - ey0);
                assert!(ew * eh <= limit, "{w}x{h}: a tile of {ew}x{eh}");
                work += ew * eh;
            }
            assert_eq!(area, w * h, "{w}x{h}: the cores cover the image");
            // never more work than the square cores of the same side
            let (mx, my) = (w.div_ceil(768), h.div_ceil(768));
            let square: usize = (0..mx * my)
                .map(|k| {
                    let (x0, y0) = ((k % mx) * 768, (k / mx) * 768);
                    let [ex0, ey0, ex1, ey1] = t.extent([x0, y0, (x0 + 768).min(w), (y0 + 768).min(h)], w, h);
                    (ex1 - ex0) * (ey1 - ey0)
                })
                .sum();
            assert!(work <= square, "{w}x{h}: {work} > {square}");
        }
        // 1080p: four near-equal cores of 960 x 540, not six of at most 768 x 768
        assert_eq!(
            t.tiles(1920, 1080),
            vec![[0, 0, 960, 540], [960, 0, 1920, 540], [0, 540, 960, 1080], [960, 540, 1920, 1080]]
        );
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
        let tiling = Tiling { core: 96, overlap: 48 };
        assert!(tiling.tiles(320, 200).len() > 1, "the image is denoised in tiles");
        let tiled = denoise_tiled(tiling, &input, &b.spp, None, |x, s, e| den.denoise_with_emission(x, s, e)).unwrap();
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
/// (ten tiles; the default cores of 768 tile images above 768² pixels).
pub const MAP_TILED_MOVED_SAMPLES: f64 = 0.02;

/// The relative MSE between the shipped denoiser's output tiled (48 pixels of context, its
/// start aligned to [`TILE_ALIGNMENT`]) and whole, which the tiling's test bounds: measured
/// 1.4e-5 on the Cornell box at 320 x 200, 4 spp, with cores of 96 (two tiles; largest
/// relative difference of one value 0.10, at a seam), against 5.5e-5 (0.22) with the context
/// not aligned; about a five-hundredth of the denoiser's own error on the test views.
pub const TILED_RELATIVE_MSE: f64 = 3e-5;
