//! Training inputs from the render simulator: random patches of the stored views, drawn
//! with a seeded generator, transformed by a random [`Dihedral`] (and, if the profile asks,
//! a [`ColourPermutation`]), and composed at the per-pixel sample counts a sampling map
//! asks for.
//!
//! Every patch keeps the view, region, transform, the alternative of its initial 1-spp
//! render, and a seed for the simulator's choice of alternatives for the additional
//! samples (a fresh draw per level each time). Maps are always given in the
//! *transformed* patch's layout when they come from a network and in the view's layout
//! when they come from the view (random or baseline maps); [`compose_batch`] takes the
//! latter, and [`Batch::network_map_to_view`] converts the former.

use dasr_baselines::{distribute, InitialRender, SamplingStrategy};
use dasr_simulator::{Overflow, PlanarImage, PowerOfTwoRenders, Region, RenderSimulator, CHANNELS};
use glam::Vec3;
use rand::{Rng, SeedableRng};
use rand_distr::{Distribution, StandardNormal};
use rayon::prelude::*;

use crate::augment::{ColourPermutation, Dihedral};
use crate::error::{Result, TrainError};

/// The generator of every random choice in training.
pub type TrainRng = rand_pcg::Pcg64;

/// A generator for one step: a pure function of the run seed, the phase and the
/// iteration, so a resumed run draws exactly what an uninterrupted one would.
pub fn step_rng(seed: u64, phase: u64, iteration: u64) -> TrainRng {
    let mut h = seed ^ 0x9E37_79B9_7F4A_7C15;
    for v in [phase, iteration] {
        h = (h ^ v).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        h ^= h >> 31;
    }
    TrainRng::seed_from_u64(h)
}

/// One patch of a training input.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PatchDraw {
    /// Index of the view.
    pub view: usize,
    /// The pixels, in the view.
    pub region: Region,
    /// Applied to every buffer after composition.
    pub transform: Dihedral,
    /// Applied to the colour and albedo buffers and the ground truth after composition.
    pub colour: ColourPermutation,
    /// Alternative of level 0 used as the initial 1-spp render.
    pub initial: u32,
    /// Seed of the simulator's draw of alternatives for the additional samples.
    pub seed: u64,
}

/// Whether `side`-pixel patches fit in `view`: an error naming the view and both sizes if not.
pub fn patch_fits(view: &PowerOfTwoRenders, side: u32) -> Result<()> {
    let m = &view.manifest;
    if m.width < side || m.height < side {
        return Err(TrainError::Config(format!(
            "view {} is {}x{}, smaller than the {side}-pixel patches",
            m.view, m.width, m.height
        )));
    }
    Ok(())
}

/// Draws `n` patches of side `side` (views smaller than `side` are refused).
pub fn draw_patches(rng: &mut TrainRng, views: &[PowerOfTwoRenders], side: u32, n: usize) -> Result<Vec<PatchDraw>> {
    if views.is_empty() {
        return Err(TrainError::Config("no training views".into()));
    }
    (0..n)
        .map(|_| {
            let view = rng.gen_range(0..views.len());
            let m = &views[view].manifest;
            patch_fits(&views[view], side)?;
            let x = rng.gen_range(0..=m.width - side);
            let y = rng.gen_range(0..=m.height - side);
            Ok(PatchDraw {
                view,
                region: Region { x, y, width: side, height: side },
                transform: Dihedral(rng.gen_range(0..8)),
                colour: ColourPermutation::IDENTITY,
                initial: rng.gen_range(0..m.layout.alternatives),
                seed: rng.gen(),
            })
        })
        .collect()
}

/// Whole views, untransformed, with fixed alternatives: the validation inputs.
pub fn whole_views(views: &[PowerOfTwoRenders], seed: u64) -> Vec<PatchDraw> {
    views
        .iter()
        .enumerate()
        .map(|(i, v)| PatchDraw {
            view: i,
            region: Region::full(v.manifest.width, v.manifest.height),
            transform: Dihedral::IDENTITY,
            colour: ColourPermutation::IDENTITY,
            initial: 0,
            seed: seed ^ (i as u64).wrapping_mul(0x2545_F491_4F6C_DD1D),
        })
        .collect()
}

/// The same patches, each with a colour permutation drawn from its own seed
/// ([`ColourPermutation::from_seed`]): the step's random stream is left as it was, so a
/// profile without the augmentation draws exactly what it drew before it existed.
pub fn with_colour_permutations(draws: Vec<PatchDraw>) -> Vec<PatchDraw> {
    draws.into_iter().map(|d| PatchDraw { colour: ColourPermutation::from_seed(d.seed), ..d }).collect()
}

/// The validation views in permuted colours, view `i` in [`ColourPermutation`]`(i % 6)`, for
/// a run whose training patches are permuted ([`with_colour_permutations`]): its selection
/// then scores the distribution it trains on, every order included, rather than the stored
/// colours alone (on which a denoiser that learns the other orders has nothing to gain).
pub fn with_validation_colours(draws: Vec<PatchDraw>) -> Vec<PatchDraw> {
    draws.into_iter().enumerate().map(|(i, d)| PatchDraw { colour: ColourPermutation((i % 6) as u8), ..d }).collect()
}

/// The same patches with another draw of the simulator's alternatives for their additional
/// samples (`salt` mixed into each seed): for averaging a loss over the noise of the added
/// samples while the initial render stays fixed.
pub fn redraw(draws: &[PatchDraw], salt: u64) -> Vec<PatchDraw> {
    draws.iter().map(|d| PatchDraw { seed: d.seed ^ salt, ..*d }).collect()
}

/// A batch of patches of one size, in the networks' layout (NCHW, transformed).
#[derive(Clone, Debug)]
pub struct Batch {
    /// The patches.
    pub draws: Vec<PatchDraw>,
    /// Height of every patch.
    pub height: usize,
    /// Width of every patch.
    pub width: usize,
    /// The initial 1-spp buffers, `n x 11 x h x w`.
    pub initial: Vec<f32>,
    /// The ground-truth colour, linear, `n x 3 x h x w`.
    pub reference: Vec<f32>,
}

fn transform(d: &PatchDraw, img: &PlanarImage) -> Vec<f32> {
    let mut out = if d.transform == Dihedral::IDENTITY {
        img.data.clone()
    } else {
        d.transform.apply_planes(&img.data, img.width as usize)
    };
    d.colour.apply_planes(&mut out, img.pixels());
    out
}

impl Batch {
    /// Reads the initial renders and ground truth of `draws` (all the same size).
    pub fn new(views: &[PowerOfTwoRenders], draws: Vec<PatchDraw>) -> Result<Batch> {
        let (width, height) = match draws.first() {
            Some(d) => (d.region.width as usize, d.region.height as usize),
            None => return Err(TrainError::Config("empty batch".into())),
        };
        if draws.iter().any(|d| (d.region.width as usize, d.region.height as usize) != (width, height)) {
            return Err(TrainError::Config("patches of one batch must have one size".into()));
        }
        let m = width * height;
        let mut initial = Vec::with_capacity(draws.len() * CHANNELS * m);
        let mut reference = Vec::with_capacity(draws.len() * 3 * m);
        for d in &draws {
            let sim = RenderSimulator::new(&views[d.view]);
            initial.extend(transform(d, &sim.initial(d.region, d.initial)?));
            let r = transform(d, &sim.reference(d.region)?);
            reference.extend_from_slice(&r[..3 * m]);
        }
        Ok(Batch { draws, height, width, initial, reference })
    }

    /// Batch size.
    pub fn len(&self) -> usize {
        self.draws.len()
    }

    /// True for an empty batch (never built by [`Batch::new`]).
    pub fn is_empty(&self) -> bool {
        self.draws.is_empty()
    }

    /// The ground truth in the loss's log space.
    pub fn target_log(&self) -> Vec<f32> {
        dasr_nn::to_log_space(&self.reference)
    }

    /// A network's map of additional samples for patch `i` (transformed layout) in the
    /// view's layout.
    pub fn network_map_to_view(&self, i: usize, additional: &[u32]) -> Vec<u32> {
        self.draws[i].transform.invert_map(additional, self.width)
    }
}

/// A denoiser's inputs for a batch: the composed buffers and, when every view of the batch
/// stores it, the directly seen emission of the same samples (`n x 3 x h x w`, transformed
/// alike; `dasr_nn::Denoiser::forward_log_with_emission`).
#[derive(Clone, Debug)]
pub struct DenoiserInput {
    /// `n x c x h x w`: the 11 buffers, and the sample count when asked for.
    pub buffers: Vec<f32>,
    /// `n x 3 x h x w`, or `None` when a view of the batch stores no emission.
    pub emission: Option<Vec<f32>>,
}

/// Composes, for every patch, the initial render plus `additional[i]` samples (in the
/// view's layout, one slice per patch), transformed: the denoiser's inputs,
/// `n x 11 x h x w`. Counts above the store's capacity take the excess samples as
/// converged (`Overflow::BlendToReference`, as the authors' code does); below it the
/// composition is exact.
pub fn compose_batch(views: &[PowerOfTwoRenders], batch: &Batch, additional: &[Vec<u32>]) -> Result<Vec<f32>> {
    Ok(compose_denoiser_input(views, batch, additional, false, Alternatives::PerLevel)?.buffers)
}

/// How a composition draws the stored alternatives of its additional samples.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Alternatives {
    /// One alternative per level for the whole patch, as in the paper
    /// (`RenderSimulator::compose_adaptive`).
    PerLevel,
    /// Levels above 0 per pixel (`RenderSimulator::compose_adaptive_mixed`): many more noise
    /// realisations of one fixed map.
    PerPixel,
}

/// [`compose_batch`], with the sample-count channel after the 11 buffers when
/// `spp_channel` is set (`dasr_nn::sample_count`; the denoisers whose `IN` is 12):
/// `n x (11 + 1) x h x w`, each pixel's total count (initial sample included); the
/// additional samples' alternatives drawn as `alternatives` says.
pub fn compose_denoiser_input(
    views: &[PowerOfTwoRenders],
    batch: &Batch,
    additional: &[Vec<u32>],
    spp_channel: bool,
    alternatives: Alternatives,
) -> Result<DenoiserInput> {
    let parts: Vec<Result<(Vec<f32>, Option<Vec<f32>>)>> = batch
        .draws
        .par_iter()
        .zip(additional.par_iter())
        .map(|(d, extra)| {
            let sim = RenderSimulator::new(&views[d.view]);
            let mut rng = TrainRng::seed_from_u64(d.seed);
            let r = match alternatives {
                Alternatives::PerLevel => {
                    sim.compose_adaptive(d.initial, extra, d.region, &mut rng, Overflow::BlendToReference)?
                }
                Alternatives::PerPixel => {
                    sim.compose_adaptive_mixed(d.initial, extra, d.region, &mut rng, Overflow::BlendToReference)?
                }
            };
            let mut out = transform(d, &r.image);
            let emission = r.emission.as_ref().map(|e| transform(d, e));
            if spp_channel {
                let plane: Vec<f32> = r.counts.iter().map(|&s| dasr_nn::sample_count::spp_feature(s as f32)).collect();
                if d.transform == Dihedral::IDENTITY {
                    out.extend(plane);
                } else {
                    out.extend(d.transform.apply_planes(&plane, r.image.width as usize));
                }
            }
            Ok((out, emission))
        })
        .collect();
    let c = CHANNELS + usize::from(spp_channel);
    let m = batch.width * batch.height;
    let mut buffers = Vec::with_capacity(batch.len() * c * m);
    let mut emission = Some(Vec::with_capacity(batch.len() * 3 * m));
    for p in parts {
        let (b, e) = p?;
        buffers.extend(b);
        match (emission.as_mut(), e) {
            (Some(all), Some(e)) => all.extend(e),
            _ => emission = None,
        }
    }
    Ok(DenoiserInput { buffers, emission })
}

/// Stage 1's random sampling map for a patch: log-normal weights (spread drawn per map,
/// from uniform to strongly peaked) on a grid `downscale` times coarser, bilinearly
/// upsampled, distributed to exactly `average * pixels` additional samples, each at most
/// `cap`.
pub fn random_map(
    rng: &mut TrainRng,
    width: usize,
    height: usize,
    downscale: u32,
    average: f64,
    cap: u32,
) -> Result<Vec<u32>> {
    let f = downscale.max(1) as usize;
    let (gw, gh) = (width.div_ceil(f) + 1, height.div_ceil(f) + 1);
    let spread: f64 = rng.gen_range(0.0..1.5);
    let grid: Vec<f64> = (0..gw * gh)
        .map(|_| {
            let z: f64 = StandardNormal.sample(rng);
            (spread * z).exp()
        })
        .collect();
    let mut weights = Vec::with_capacity(width * height);
    for y in 0..height {
        let gy = (y as f64 + 0.5) / f as f64;
        let (y0, ty) = (gy.floor() as usize, gy.fract());
        for x in 0..width {
            let gx = (x as f64 + 0.5) / f as f64;
            let (x0, tx) = (gx.floor() as usize, gx.fract());
            let g = |i: usize, j: usize| grid[j.min(gh - 1) * gw + i.min(gw - 1)];
            let top = g(x0, y0) * (1.0 - tx) + g(x0 + 1, y0) * tx;
            let bottom = g(x0, y0 + 1) * (1.0 - tx) + g(x0 + 1, y0 + 1) * tx;
            weights.push((top * (1.0 - ty) + bottom * ty) as f32);
        }
    }
    let total = (average * (width * height) as f64).round() as u64;
    Ok(distribute(&weights, total, Some(cap))?)
}

/// Stage 1's average additional samples per pixel for one patch: the total spp (the
/// initial sample included) drawn log-uniformly from `[lo, hi]`, minus the initial one,
/// and at most the store's `cap`.
pub fn stage1_average(rng: &mut TrainRng, lo: f64, hi: f64, cap: u32) -> f64 {
    let (a, b) = (lo.max(1.0).ln(), hi.max(lo.max(1.0)).ln());
    let total = if b > a { rng.gen_range(a..b).exp() } else { a.exp() };
    (total - 1.0).clamp(0.0, cap as f64)
}

/// The initial render of a stored view as the baselines see it (1 spp, no per-pixel
/// variance).
pub fn initial_render(view: &PowerOfTwoRenders, alternative: u32) -> Result<InitialRender> {
    let m = &view.manifest;
    let img = RenderSimulator::new(view).initial(Region::full(m.width, m.height), alternative)?;
    img.check_finite(&m.view, "initial render")?;
    let n = img.pixels();
    let v3 = |c: usize| -> Vec<Vec3> {
        (0..n).map(|i| Vec3::new(img.data[c * n + i], img.data[(c + 1) * n + i], img.data[(c + 2) * n + i])).collect()
    };
    Ok(InitialRender {
        width: m.width,
        height: m.height,
        spp: 1,
        color: v3(0),
        sample_variance: vec![Vec3::ZERO; n],
        albedo: v3(3),
        normal: v3(6),
        depth: img.plane(9).to_vec(),
    })
}

/// A baseline strategy's maps of every view, for every initial alternative, made on the
/// whole view and without a cap, exactly as at test time, and cropped to each patch.
/// (Counts above the store's capacity are composed with the excess taken as converged;
/// the first shipped baselines were trained on maps capped at the capacity and tested on
/// uncapped ones.)
#[derive(Clone, Debug)]
pub struct StrategyMaps {
    /// `maps[view][alternative]`, view layout.
    maps: Vec<Vec<Vec<u32>>>,
    widths: Vec<u32>,
}

impl StrategyMaps {
    /// Computes the maps (in parallel over views).
    pub fn new(views: &[PowerOfTwoRenders], strategy: &SamplingStrategy, budget: u32) -> Result<Self> {
        let maps = views
            .par_iter()
            .map(|v| {
                (0..v.manifest.layout.alternatives)
                    .map(|a| Ok(strategy.map(&initial_render(v, a)?, budget, None)?))
                    .collect::<Result<Vec<_>>>()
            })
            .collect::<Result<Vec<_>>>()?;
        Ok(StrategyMaps { maps, widths: views.iter().map(|v| v.manifest.width).collect() })
    }

    /// The map of a patch, in the view's layout (cropped).
    pub fn crop(&self, d: &PatchDraw) -> Vec<u32> {
        let full = &self.maps[d.view][d.initial as usize];
        let w = self.widths[d.view] as usize;
        let r = d.region;
        let mut out = Vec::with_capacity(r.len());
        for y in r.y as usize..(r.y + r.height) as usize {
            out.extend_from_slice(&full[y * w + r.x as usize..][..r.width as usize]);
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn random_maps_have_the_budget_and_respect_the_cap() {
        let mut rng = step_rng(1, 0, 0);
        for _ in 0..20 {
            let m = random_map(&mut rng, 24, 16, 8, 3.0, 15).unwrap();
            assert_eq!(m.len(), 24 * 16);
            assert_eq!(m.iter().map(|&v| v as u64).sum::<u64>(), 3 * 24 * 16);
            assert!(m.iter().all(|&v| v <= 15));
        }
        // smooth: neighbours differ far less than the map's range, on average
        let m = random_map(&mut step_rng(2, 0, 0), 64, 64, 8, 3.0, 63).unwrap();
        let range = (*m.iter().max().unwrap() - *m.iter().min().unwrap()) as f64;
        let mean_step: f64 = (0..64 * 63).map(|i| (m[i] as f64 - m[i + 1] as f64).abs()).sum::<f64>() / (64.0 * 63.0);
        assert!(mean_step < 0.2 * range.max(1.0), "mean step {mean_step}, range {range}");
    }

    #[test]
    fn stage1_averages_span_the_range_log_uniformly() {
        let mut rng = step_rng(3, 0, 0);
        let v: Vec<f64> = (0..4000).map(|_| stage1_average(&mut rng, 1.0, 32.0, 63)).collect();
        assert!(v.iter().all(|&a| (0.0..=31.0).contains(&a)));
        // log-uniform total spp on [1, 32]: half of the draws below sqrt(32) ≈ 5.66 spp
        let below = v.iter().filter(|&&a| a + 1.0 < 32f64.sqrt()).count() as f64 / v.len() as f64;
        assert!((below - 0.5).abs() < 0.03, "{below}");
        assert!(v.iter().any(|&a| a > 20.0) && v.iter().any(|&a| a < 0.2));
        assert_eq!(stage1_average(&mut rng, 4.0, 4.0, 63), 3.0);
        assert_eq!(stage1_average(&mut rng, 64.0, 128.0, 15), 15.0);
    }

    #[test]
    fn colour_permutations_leave_every_other_choice_of_a_patch_alone() {
        let region = Region { x: 0, y: 0, width: 8, height: 8 };
        let draws: Vec<PatchDraw> = (0..14u64)
            .map(|i| PatchDraw {
                view: i as usize,
                region,
                transform: Dihedral((i % 8) as u8),
                colour: ColourPermutation::IDENTITY,
                initial: (i % 2) as u32,
                seed: i.wrapping_mul(0x9E37_79B9_7F4A_7C15),
            })
            .collect();
        let validation = with_validation_colours(draws.clone());
        let training = with_colour_permutations(draws.clone());
        for (i, d) in draws.iter().enumerate() {
            assert_eq!(validation[i], PatchDraw { colour: ColourPermutation((i % 6) as u8), ..*d });
            assert_eq!(training[i], PatchDraw { colour: ColourPermutation::from_seed(d.seed), ..*d });
        }
        assert!(training.iter().any(|d| d.colour != ColourPermutation::IDENTITY));
    }

    #[test]
    fn step_streams_are_reproducible_and_distinct() {
        let a: u64 = step_rng(5, 1, 7).gen();
        assert_eq!(a, step_rng(5, 1, 7).gen::<u64>());
        assert_ne!(a, step_rng(5, 1, 8).gen::<u64>());
        assert_ne!(a, step_rng(5, 2, 7).gen::<u64>());
    }
}
