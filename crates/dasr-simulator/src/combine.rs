//! Sample-weighted combination, the math of the render simulator (Eq. 2).
//!
//! Two independent renders of a and b samples combine exactly into a + b:
//! `I_{a+b} = (a I_a + b I_b) / (a + b)`. A count `s` is composed from
//! power-of-two renders by its binary decomposition:
//! `I_s = Σ_i bit_i(s) 2^i I_{2^i} / s`, separately at every pixel.
//!
//! Convention: a pixel with zero samples is zero in every channel.

use rayon::prelude::*;

use crate::error::{Result, SimulatorError};
use crate::planar::{PlanarImage, Region};

/// Bit `level` of `s` (the paper's g(s, 2^level)): 1 when the
/// 2^level-sample render takes part in composing `s` samples.
#[inline]
pub fn bit(s: u32, level: u32) -> u32 {
    (s >> level) & 1
}

/// The power-of-two levels whose renders compose `s` samples, lowest first.
pub fn levels_of(s: u32) -> impl Iterator<Item = u32> {
    (0..32).filter(move |&i| bit(s, i) == 1)
}

/// Largest count composable from levels 0..`levels`: 2^levels − 1.
pub fn capacity(levels: u32) -> u32 {
    if levels >= 32 {
        u32::MAX
    } else {
        (1u32 << levels) - 1
    }
}

/// `(na I_a + nb I_b) / (na + nb)` per pixel, for disjoint renders `a` (with
/// `na` samples per pixel) and `b` (with `nb`). Zero where both counts are 0.
pub fn combine_two(a: &PlanarImage, na: &[u32], b: &PlanarImage, nb: &[u32]) -> Result<PlanarImage> {
    let m = a.pixels();
    if (a.width, a.height, a.channels()) != (b.width, b.height, b.channels()) || na.len() != m || nb.len() != m {
        return Err(SimulatorError::Shape(format!(
            "combine_two: images {}x{}x{} and {}x{}x{}, counts {} and {}",
            a.width,
            a.height,
            a.channels(),
            b.width,
            b.height,
            b.channels(),
            na.len(),
            nb.len()
        )));
    }
    // Weights in f64 so that huge counts do not lose the smaller side.
    let (wa, wb): (Vec<f32>, Vec<f32>) = na
        .iter()
        .zip(nb)
        .map(|(&x, &y)| {
            let t = x as f64 + y as f64;
            if t == 0.0 {
                (0.0, 0.0)
            } else {
                ((x as f64 / t) as f32, (y as f64 / t) as f32)
            }
        })
        .unzip();
    let mut out = PlanarImage::zeros_with(a.width, a.height, a.channels());
    out.data.par_chunks_mut(m.max(1)).enumerate().for_each(|(c, dst)| {
        let (pa, pb) = (a.plane(c), b.plane(c));
        for i in 0..dst.len() {
            dst[i] = wa[i] * pa[i] + wb[i] * pb[i];
        }
    });
    Ok(out)
}

/// Composes per-pixel counts from power-of-two renders: `level_images[i]` is
/// a 2^i-sample render of the whole view, `region` the part wanted and
/// `counts` (row-major over the region) the samples wanted at each of its
/// pixels, each below 2^levels. Returns `I_s` over the region.
///
/// The weights `bit_i(s) 2^i / s` are computed once per pixel and level, then
/// every channel is a branch-free weighted sum, so the cost is
/// levels × channels multiply-adds per pixel. Each output value is summed in
/// level order, so the result does not depend on the thread count.
pub fn compose_binary(level_images: &[&PlanarImage], region: Region, counts: &[u32]) -> Result<PlanarImage> {
    let Some(first) = level_images.first() else {
        return Err(SimulatorError::Shape("compose_binary: no levels".into()));
    };
    let (w, h) = (first.width, first.height);
    region.check_inside(w, h)?;
    let m = region.len();
    let channels = first.channels();
    if counts.len() != m || level_images.iter().any(|l| (l.width, l.height, l.channels()) != (w, h, channels)) {
        return Err(SimulatorError::Shape(format!(
            "compose_binary: {} counts for a {}x{} region of {w}x{h} levels",
            counts.len(),
            region.width,
            region.height
        )));
    }
    let levels = level_images.len() as u32;
    if let Some(p) = counts.iter().position(|&s| s > capacity(levels)) {
        return Err(SimulatorError::OverCapacity {
            x: region.x + (p % region.width as usize) as u32,
            y: region.y + (p / region.width as usize) as u32,
            count: counts[p],
            capacity: capacity(levels),
        });
    }
    let mut out = PlanarImage::zeros_with(region.width, region.height, channels);
    if m == 0 {
        return Ok(out);
    }
    // weights[i * m + p] = bit_i(s_p) * 2^i / s_p
    let mut weights = vec![0.0f32; levels as usize * m];
    weights.par_chunks_mut(m).enumerate().for_each(|(i, wl)| {
        for (wp, &s) in wl.iter_mut().zip(counts) {
            *wp = if s == 0 { 0.0 } else { (bit(s, i as u32) << i) as f32 / s as f32 };
        }
    });
    // Parallel over channels and bands of rows, so small images still use both cores.
    let rw = region.width as usize;
    let rows_per_band = (4096 / rw).max(1);
    out.data.par_chunks_mut(m).enumerate().for_each(|(c, plane)| {
        plane.par_chunks_mut(rows_per_band * rw).enumerate().for_each(|(band, dst)| {
            for (k, drow) in dst.chunks_mut(rw).enumerate() {
                let row = band * rows_per_band + k;
                let src0 = (region.y as usize + row) * w as usize + region.x as usize;
                let p0 = row * rw;
                for (i, level) in level_images.iter().enumerate() {
                    let src = &level.plane(c)[src0..src0 + rw];
                    let wl = &weights[i * m + p0..i * m + p0 + rw];
                    for ((d, &v), &wt) in drow.iter_mut().zip(src).zip(wl) {
                        *d += wt * v;
                    }
                }
            }
        });
    });
    Ok(out)
}
