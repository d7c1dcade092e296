//! `RenderSimulator`: any per-pixel sample count, composed from a view's
//! [`PowerOfTwoRenders`] (Sec. 4.1, Eq. 2) instead of rendered live.
//!
//! One alternative is drawn per level for each composition (a seeded draw),
//! the same alternative for every pixel of that level, as in the paper.
//!
//! The adaptive case (1 spp, then s(p) more) is composed as two disjoint
//! renders: the initial 1-spp image is level 0 of one alternative, and the
//! additional samples are composed from levels whose level-0 alternative is a
//! *different* one, so the two never share samples. Their sample-weighted
//! combination is distributed like 1 + s(p) spp rendered at once.

use rand::Rng;

use crate::combine::{combine_two, compose_binary};
use crate::error::{Result, SimulatorError};
use crate::planar::{PlanarImage, Region};
use crate::store::PowerOfTwoRenders;

/// What to do with counts above the store's capacity (2^levels − 1).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Overflow {
    /// An error naming the pixel (the default).
    #[default]
    Error,
    /// Counts are clamped to the capacity; the clamped counts are reported.
    Clamp,
    /// Up to the capacity as usual; the excess samples are taken as converged,
    /// i.e. weighted with the reference: `(c I_c + (s − c) I_ref) / s`. This is
    /// what the authors' public code does above its largest level.
    BlendToReference,
}

/// An image composed by the simulator and the per-pixel counts it stands for.
#[derive(Clone, Debug)]
pub struct SimulatedRender {
    /// Per-pixel means over the composed samples.
    pub image: PlanarImage,
    /// Samples per pixel the image stands for (after any clamping).
    pub counts: Vec<u32>,
    /// The directly seen emission of the same samples ([`crate::planar::EMISSION_CHANNELS`]
    /// planes, composed with the same weights), when the view stores emission.
    pub emission: Option<PlanarImage>,
}

/// Composes images of any per-pixel sample count from one stored view.
#[derive(Clone, Copy, Debug)]
pub struct RenderSimulator<'a> {
    renders: &'a PowerOfTwoRenders,
}

impl<'a> RenderSimulator<'a> {
    /// A simulator over one view's renders.
    pub fn new(renders: &'a PowerOfTwoRenders) -> Self {
        RenderSimulator { renders }
    }

    /// The view's renders.
    pub fn renders(&self) -> &'a PowerOfTwoRenders {
        self.renders
    }

    /// Largest count composable without overflow.
    pub fn capacity(&self) -> u32 {
        self.renders.manifest.layout.capacity()
    }

    /// Image size of the view.
    pub fn size(&self) -> (u32, u32) {
        (self.renders.manifest.width, self.renders.manifest.height)
    }

    /// Draws one alternative per level.
    pub fn draw_alternatives(&self, rng: &mut impl Rng) -> Vec<u32> {
        let a = self.renders.manifest.layout.alternatives;
        (0..self.renders.levels.len()).map(|_| rng.gen_range(0..a)).collect()
    }

    /// Whether the view stores each render's emission (every composition then carries it).
    pub fn has_emission(&self) -> bool {
        self.renders.emission.is_some()
    }

    fn pick(levels: &'a [Vec<PlanarImage>], alternatives: &[u32]) -> Result<Vec<&'a PlanarImage>> {
        if alternatives.len() != levels.len() {
            return Err(SimulatorError::Shape(format!(
                "{} alternatives given for {} levels",
                alternatives.len(),
                levels.len()
            )));
        }
        alternatives
            .iter()
            .enumerate()
            .map(|(i, &a)| {
                levels[i]
                    .get(a as usize)
                    .ok_or_else(|| SimulatorError::Shape(format!("level {i} has no alternative {a}")))
            })
            .collect()
    }

    /// `I_s` over `region` for per-pixel `counts` (row-major over the region),
    /// from the given alternative of each level. Zero counts give zero pixels.
    pub fn compose(
        &self,
        counts: &[u32],
        region: Region,
        alternatives: &[u32],
        overflow: Overflow,
    ) -> Result<SimulatedRender> {
        let image =
            self.compose_one(&self.renders.levels, &self.renders.reference, counts, region, alternatives, overflow)?;
        let emission = match &self.renders.emission {
            Some(e) => Some(self.compose_one(&e.levels, &e.reference, counts, region, alternatives, overflow)?.image),
            None => None,
        };
        Ok(SimulatedRender { emission, ..image })
    }

    /// [`RenderSimulator::compose`] of one kind of image: the renders' buffers or their emission.
    fn compose_one(
        &self,
        levels: &'a [Vec<PlanarImage>],
        reference: &PlanarImage,
        counts: &[u32],
        region: Region,
        alternatives: &[u32],
        overflow: Overflow,
    ) -> Result<SimulatedRender> {
        let levels = Self::pick(levels, alternatives)?;
        let cap = self.capacity();
        if overflow == Overflow::Error || counts.iter().all(|&s| s <= cap) {
            let image = compose_binary(&levels, region, counts)?;
            return Ok(SimulatedRender { image, counts: counts.to_vec(), emission: None });
        }
        let clamped: Vec<u32> = counts.iter().map(|&s| s.min(cap)).collect();
        let image = compose_binary(&levels, region, &clamped)?;
        match overflow {
            Overflow::Clamp => Ok(SimulatedRender { image, counts: clamped, emission: None }),
            _ => {
                let excess: Vec<u32> = counts.iter().map(|&s| s.saturating_sub(cap)).collect();
                let reference = reference.crop(region)?;
                let image = combine_two(&image, &clamped, &reference, &excess)?;
                Ok(SimulatedRender { image, counts: counts.to_vec(), emission: None })
            }
        }
    }

    /// The emission of the initial 1-spp render over `region`, when the view stores emission.
    pub fn initial_emission(&self, region: Region, alternative: u32) -> Result<Option<PlanarImage>> {
        let Some(e) = &self.renders.emission else { return Ok(None) };
        let level0 = e.levels.first().ok_or_else(|| SimulatorError::Shape("store has no levels".into()))?;
        let img = level0
            .get(alternative as usize)
            .ok_or_else(|| SimulatorError::Shape(format!("level 0 has no alternative {alternative}")))?;
        Ok(Some(img.crop(region)?))
    }

    /// The initial 1-spp render over `region`: level 0 of `alternative`.
    pub fn initial(&self, region: Region, alternative: u32) -> Result<PlanarImage> {
        let level0 = self.renders.levels.first().ok_or_else(|| SimulatorError::Shape("store has no levels".into()))?;
        level0
            .get(alternative as usize)
            .ok_or_else(|| SimulatorError::Shape(format!("level 0 has no alternative {alternative}")))?
            .crop(region)
    }

    /// The initial 1 spp (level 0, `initial_alternative`) plus `extra[p]`
    /// additional samples, composed from renders disjoint from the initial
    /// one. The result stands for `1 + extra[p]` samples. Needs at least two
    /// alternatives.
    pub fn compose_adaptive(
        &self,
        initial_alternative: u32,
        extra: &[u32],
        region: Region,
        rng: &mut impl Rng,
        overflow: Overflow,
    ) -> Result<SimulatedRender> {
        let alternatives = self.adaptive_alternatives(initial_alternative, rng)?;
        self.compose_after_initial(initial_alternative, extra, region, &alternatives, overflow)
    }

    /// The initial render (level 0 of `initial_alternative`) combined with `extra[p]` samples
    /// composed from `alternatives`.
    fn compose_after_initial(
        &self,
        initial_alternative: u32,
        extra: &[u32],
        region: Region,
        alternatives: &[u32],
        overflow: Overflow,
    ) -> Result<SimulatedRender> {
        let initial = self.initial(region, initial_alternative)?;
        let extra_render = self.compose(extra, region, alternatives, overflow)?;
        let ones = vec![1u32; region.len()];
        let image = combine_two(&initial, &ones, &extra_render.image, &extra_render.counts)?;
        let emission = match (self.initial_emission(region, initial_alternative)?, &extra_render.emission) {
            (Some(a), Some(b)) => Some(combine_two(&a, &ones, b, &extra_render.counts)?),
            _ => None,
        };
        let counts = extra_render.counts.iter().map(|&s| s + 1).collect();
        Ok(SimulatedRender { image, counts, emission })
    }

    /// [`RenderSimulator::compose_adaptive`], with the alternative of the additional samples'
    /// levels 1 and up drawn per pixel rather than once per level: one draw of alternatives,
    /// and a second that differs from it at every level above 0 (level 0 keeps its one
    /// alternative disjoint from the initial render, as both must), composed each, and every
    /// pixel takes one of the two images by a fair coin. Each pixel is still a correct
    /// 1 + `extra[p]`-spp estimate disjoint from its initial sample, and pixels stay
    /// independent, but a view no longer yields only (alternatives)^(levels) noise
    /// realisations of a fixed map: a denoiser fine-tuned on one fixed map (a baseline's)
    /// would otherwise see the same few realisations of every training view at every step.
    /// Pixels whose extra count is below 2 read level 0 only and are the same in both.
    pub fn compose_adaptive_mixed(
        &self,
        initial_alternative: u32,
        extra: &[u32],
        region: Region,
        rng: &mut impl Rng,
        overflow: Overflow,
    ) -> Result<SimulatedRender> {
        let a = self.renders.manifest.layout.alternatives;
        let first = self.adaptive_alternatives(initial_alternative, rng)?;
        // the second draw: level 0 as the first, another alternative at every level above
        let second: Vec<u32> = first
            .iter()
            .enumerate()
            .map(|(l, &f)| if l == 0 { f } else { (f + 1 + rng.gen_range(0..a - 1)) % a })
            .collect();
        let compose = |alternatives: &[u32]| {
            self.compose_after_initial(initial_alternative, extra, region, alternatives, overflow)
        };
        let (mut mixed, other) = (compose(&first)?, compose(&second)?);
        let m = region.len();
        let coins: Vec<bool> = (0..m).map(|_| rng.gen()).collect();
        let pick = |mine: &mut PlanarImage, theirs: &PlanarImage| {
            for (plane, plane_other) in mine.data.chunks_mut(m).zip(theirs.data.chunks(m)) {
                for ((v, &o), &c) in plane.iter_mut().zip(plane_other).zip(&coins) {
                    if c {
                        *v = o;
                    }
                }
            }
        };
        pick(&mut mixed.image, &other.image);
        if let (Some(e), Some(o)) = (mixed.emission.as_mut(), other.emission.as_ref()) {
            pick(e, o);
        }
        Ok(mixed)
    }

    /// One alternative per level for the additional samples of an adaptive composition:
    /// level 0 any alternative but the initial render's.
    fn adaptive_alternatives(&self, initial_alternative: u32, rng: &mut impl Rng) -> Result<Vec<u32>> {
        let a = self.renders.manifest.layout.alternatives;
        if a < 2 {
            return Err(SimulatorError::Shape(
                "adaptive composition needs at least 2 alternatives per level (the initial 1 spp must not be reused)"
                    .into(),
            ));
        }
        let mut alternatives = self.draw_alternatives(rng);
        let k = rng.gen_range(0..a - 1);
        alternatives[0] = if k >= initial_alternative { k + 1 } else { k };
        Ok(alternatives)
    }

    /// The ground truth over `region`.
    pub fn reference(&self, region: Region) -> Result<PlanarImage> {
        self.renders.reference.crop(region)
    }
}
