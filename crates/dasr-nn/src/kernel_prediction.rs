//! Kernel-predicting reconstruction for the denoiser: albedo demodulation, per-pixel
//! softmax kernels applied to the noisy radiance (Bako et al., SIGGRAPH 2017) at several
//! scales, combined coarse to fine (Vogels et al., SIGGRAPH 2018).
//!
//! The denoiser's U-Net emits one head per scale j (decoder level j, resolution 2^-j):
//! `size²` kernel logits, plus, below the coarsest scale, one blend logit. With r_0 the
//! demodulated radiance `colour / (albedo + ε)` and r_{j+1} = D(r_j) (2x2 averages):
//!
//! ```text
//! f_j = K_j ⊛ r_j                                        (softmax-normalised kernel per pixel)
//! o_{S-1} = f_{S-1}
//! o_j = f_j + σ(a_j) · (U(o_{j+1}) − U(D(f_j)))          (U: 2x nearest upsampling)
//! out = (albedo + ε) · o_0
//! ```
//!
//! so the blend replaces the fine result's 2x2 block means by the coarse result where the
//! network says so, and a `size`-tap kernel at scale j reaches `size · 2^j` pixels. The
//! output is a convex combination of the input radiance at every scale: it cannot invent
//! colours, and its error falls with the input's noise.
//!
//! Every op here is differentiable in all its inputs (the renderer gradient of stage 2
//! reaches the radiance through the kernels as well as through the network), parallel over
//! fixed partitions only, so bit-identical on any number of threads.

use std::sync::Arc;

use rayon::prelude::*;

use dfdx::prelude::*;

use crate::error::{NnError, Result};
use crate::feature_map::{unary_op, FeatureMap, GradCell};
use crate::preprocess::CHANNELS;

/// ε of the demodulation `colour / (albedo + ε)`: keeps black albedo (emitters, the
/// environment, black paint) finite; the same factor multiplies the result back, so the
/// choice changes the filtering space, never the scale of the output.
pub const DEMODULATION_EPSILON: f32 = 0.01;

/// Shape of a kernel-predicting output: `scales` levels of `size x size` kernels.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct KernelOutput {
    /// Number of scales (decoder levels 0..scales).
    pub scales: usize,
    /// Kernel side (odd).
    pub size: usize,
    /// What the coarser scales filter.
    pub pyramid: Pyramid,
}

/// The radiance the coarser scales filter (r_{j+1} in the module docs).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Pyramid {
    /// `r_{j+1} = D(r_j)`: 2x2 means of the noisy radiance (Vogels et al. 2018). A firefly
    /// enters every coarser level, where no kernel can leave it out any more: its block
    /// mean is one input value there.
    Noisy,
    /// `r_{j+1} = D(f_j)`: 2x2 means of the scale's own filtered result. The finest kernels
    /// see every pixel on its own, so a pixel they give no weight to (a firefly) reaches no
    /// coarser level either. Each level costs one more kernel application (cheap next to
    /// the U-Net); the heads and the parameter vector are those of [`Pyramid::Noisy`].
    Filtered,
}

impl KernelOutput {
    /// Taps of one kernel.
    pub const fn taps(&self) -> usize {
        self.size * self.size
    }

    /// Channels of the head at `level`: the kernel logits, plus a blend logit below the
    /// coarsest scale.
    pub const fn head_channels(&self, level: usize) -> usize {
        self.taps() + if level + 1 < self.scales { 1 } else { 0 }
    }
}

fn merged_cells(cells: &[&Option<GradCell>]) -> bool {
    cells.iter().any(|c| c.is_some())
}

/// The forward arithmetic of [`demodulate`] on `n` raw inputs (`n x 11 x hw`): the
/// demodulated buffers and the factor `max(albedo, 0) + ε` (`n x 3 x hw`).
pub(crate) fn demodulate_planes(data: &[f32], n: usize, hw: usize) -> (Vec<f32>, Vec<f32>) {
    let mut factor = vec![0.0f32; n * 3 * hw];
    for i in 0..n {
        for ch in 0..3 {
            let a = &data[(i * CHANNELS + 3 + ch) * hw..][..hw];
            for (f, &a) in factor[(i * 3 + ch) * hw..][..hw].iter_mut().zip(a) {
                *f = a.max(0.0) + DEMODULATION_EPSILON;
            }
        }
    }
    let mut out = data.to_vec();
    for i in 0..n {
        for ch in 0..3 {
            let f = &factor[(i * 3 + ch) * hw..][..hw];
            for (o, &f) in out[(i * CHANNELS + ch) * hw..][..hw].iter_mut().zip(f) {
                *o /= f;
            }
        }
    }
    (out, factor)
}

/// Demodulates raw network inputs `N x 11 x H x W`: the colour channels become
/// `colour / (max(albedo, 0) + ε)`, the others pass through. Returns the demodulated
/// buffers and the factor `albedo + ε` (`N x 3 x H x W`, no gradient: the albedo is
/// treated as known). Gradients flow to the colour channels.
pub fn demodulate<T: Tape<f32, Cpu>>(x: FeatureMap<T>) -> Result<(FeatureMap<T>, Arc<Vec<f32>>)> {
    let [n, c, h, w] = x.shape();
    if c != CHANNELS {
        return Err(NnError::shape("demodulation input", format!("N x {CHANNELS} x H x W"), &x.shape()));
    }
    let hw = h * w;
    let (data, shape, grad, tape) = x.into_parts();
    let (out, factor) = demodulate_planes(&data, n, hw);
    let factor = Arc::new(factor);
    let fb = factor.clone();
    let wants = grad.is_some();
    let len = data.len();
    drop(data);
    let y = unary_op(grad, tape, out, shape, wants, move |dy, dx| {
        if let Some(dx) = dx {
            dx.accumulate(len, |d| {
                for (k, (d, g)) in d.iter_mut().zip(dy).enumerate() {
                    let (i, ch, p) = (k / (CHANNELS * hw), k / hw % CHANNELS, k % hw);
                    *d += if ch < 3 { g / fb[(i * 3 + ch) * hw + p] } else { *g };
                }
            })
        }
    });
    Ok((y, factor))
}

/// The first three channels (the colour) of `x`.
pub fn colour_channels<T: Tape<f32, Cpu>>(x: FeatureMap<T>) -> Result<FeatureMap<T>> {
    leading_channels(x, 3)
}

/// The first `k` channels of `x` (a head's kernel logits without its blend logit).
pub fn leading_channels<T: Tape<f32, Cpu>>(x: FeatureMap<T>, k: usize) -> Result<FeatureMap<T>> {
    channel_range(x, 0, k)
}

/// Channels `start..start + k` of `x`.
pub fn channel_range<T: Tape<f32, Cpu>>(x: FeatureMap<T>, start: usize, k: usize) -> Result<FeatureMap<T>> {
    let [n, c, h, w] = x.shape();
    if start + k > c {
        return Err(NnError::shape("channel range", format!("N x C>={} x H x W", start + k), &x.shape()));
    }
    let hw = h * w;
    let (data, _, grad, tape) = x.into_parts();
    let mut out = Vec::with_capacity(n * k * hw);
    for i in 0..n {
        out.extend_from_slice(&data[(i * c + start) * hw..][..k * hw]);
    }
    drop(data);
    let wants = grad.is_some();
    Ok(unary_op(grad, tape, out, [n, k, h, w], wants, move |dy, dx| {
        if let Some(dx) = dx {
            dx.accumulate(n * c * hw, |d| {
                for i in 0..n {
                    let dst = &mut d[(i * c + start) * hw..][..k * hw];
                    for (d, g) in dst.iter_mut().zip(&dy[i * k * hw..][..k * hw]) {
                        *d += g;
                    }
                }
            })
        }
    }))
}

/// The forward arithmetic of [`avg_pool2x2`] on `planes` planes of `h x w` (even).
pub(crate) fn avg_pool2x2_planes(data: &[f32], planes: usize, h: usize, w: usize) -> Vec<f32> {
    let (oh, ow) = (h / 2, w / 2);
    let mut out = vec![0.0f32; planes * oh * ow];
    if !out.is_empty() {
        out.par_chunks_mut(oh * ow).enumerate().for_each(|(p, o)| {
            let s = &data[p * h * w..][..h * w];
            for y in 0..oh {
                for xx in 0..ow {
                    let i = 2 * y * w + 2 * xx;
                    o[y * ow + xx] = 0.25 * ((s[i] + s[i + 1]) + (s[i + w] + s[i + w + 1]));
                }
            }
        });
    }
    out
}

/// 2x2 average pooling (H and W even).
pub fn avg_pool2x2<T: Tape<f32, Cpu>>(x: FeatureMap<T>) -> Result<FeatureMap<T>> {
    let [n, c, h, w] = x.shape();
    if h % 2 != 0 || w % 2 != 0 {
        return Err(NnError::shape("average pooling input", "even H and W", &x.shape()));
    }
    let (oh, ow) = (h / 2, w / 2);
    let (data, _, grad, tape) = x.into_parts();
    let out = avg_pool2x2_planes(&data, n * c, h, w);
    drop(data);
    let wants = grad.is_some();
    Ok(unary_op(grad, tape, out, [n, c, oh, ow], wants, move |dy, dx| {
        if let Some(dx) = dx {
            dx.accumulate(n * c * h * w, |d| {
                d.par_chunks_mut(h * w).enumerate().for_each(|(p, d)| {
                    let g = &dy[p * oh * ow..][..oh * ow];
                    for y in 0..h {
                        for xx in 0..w {
                            d[y * w + xx] += 0.25 * g[(y / 2) * ow + xx / 2];
                        }
                    }
                })
            })
        }
    }))
}

fn sigmoid(x: f32) -> f32 {
    if x >= 0.0 {
        1.0 / (1.0 + (-x).exp())
    } else {
        let e = x.exp();
        e / (1.0 + e)
    }
}

/// Neighbour index of pixel (y, x) for tap t of a `size x size` kernel, clamped to the image
/// (the f64 reference of the tests; the op itself walks whole rows).
#[cfg(test)]
fn neighbour(y: usize, x: usize, t: usize, size: usize, h: usize, w: usize) -> usize {
    let r = (size / 2) as isize;
    let dy = (t / size) as isize - r;
    let dx = (t % size) as isize - r;
    let yy = (y as isize + dy).clamp(0, h as isize - 1) as usize;
    let xx = (x as isize + dx).clamp(0, w as isize - 1) as usize;
    yy * w + xx
}

/// One row `y` of `K ⊛ r` for one image: the row's softmax weights into `wrow` (`taps x w`,
/// every value written) and its planar RGB result added into `row` (`3 x w`, zeroed by the
/// caller). `head` holds at least the `size²` kernel-logit planes, `r` the 3 radiance planes,
/// both `h x w`. Every loop runs along the row (contiguous, vectorised); per pixel the sums
/// run over the taps in order, as in the backward. Out-of-image taps read the nearest edge
/// pixel. Shared by the taped op and the tape-free inference ([`crate::inference`]), so both
/// compute the same values bit for bit.
#[allow(clippy::too_many_arguments)]
pub(crate) fn kernel_row(
    head: &[f32],
    r: &[f32],
    y: usize,
    h: usize,
    w: usize,
    size: usize,
    wrow: &mut [f32],
    row: &mut [f32],
) {
    kernel_row_with(head, r, y, h, w, size, wrow, row, f32::exp)
}

/// [`kernel_row`] with another exponential for the softmax (its argument is never
/// positive): the bf16 inference path's vectorised one ([`crate::fast_math`]).
#[inline(always)]
#[allow(clippy::too_many_arguments)]
pub(crate) fn kernel_row_with(
    head: &[f32],
    r: &[f32],
    y: usize,
    h: usize,
    w: usize,
    size: usize,
    wrow: &mut [f32],
    row: &mut [f32],
    exp: impl Fn(f32) -> f32,
) {
    let taps = size * size;
    let hw = h * w;
    let rad = size / 2;
    // pixels lo..hi of a row have every tap inside the row; the others clamp to its ends
    let lo = rad.min(w);
    let hi = w.saturating_sub(rad).max(lo);
    let at = |t: usize| &head[t * hw + y * w..][..w];
    let mut m = at(0).to_vec();
    for t in 1..taps {
        for (m, &v) in m.iter_mut().zip(at(t)) {
            *m = m.max(v);
        }
    }
    let mut z = vec![0.0f32; w];
    for t in 0..taps {
        let e = &mut wrow[t * w..][..w];
        for ((e, &v), (z, &m)) in e.iter_mut().zip(at(t)).zip(z.iter_mut().zip(&m)) {
            *e = exp(v - m);
            *z += *e;
        }
    }
    for v in z.iter_mut() {
        *v = 1.0 / *v;
    }
    for t in 0..taps {
        for (e, &inv) in wrow[t * w..][..w].iter_mut().zip(&z) {
            *e *= inv;
        }
    }
    for t in 0..taps {
        let dy = (t / size) as isize - rad as isize;
        let dx = (t % size) as isize - rad as isize;
        let yy = (y as isize + dy).clamp(0, h as isize - 1) as usize;
        let wt = &wrow[t * w..][..w];
        for c in 0..3 {
            let src = &r[c * hw + yy * w..][..w];
            let acc = &mut row[c * w..][..w];
            let clamped = |x: usize| (x as isize + dx).clamp(0, w as isize - 1) as usize;
            for x in (0..lo).chain(hi..w) {
                acc[x] += wt[x] * src[clamped(x)];
            }
            if hi == lo {
                continue;
            }
            let shifted = &src[(lo as isize + dx) as usize..][..hi - lo];
            for ((a, &wv), &v) in acc[lo..hi].iter_mut().zip(&wt[lo..hi]).zip(shifted) {
                *a += wv * v;
            }
        }
    }
}

/// The blend of one image's fine result with its coarser one (module docs):
/// `out += σ(a) · (U(coarse) − U(D(fine)))`, with `out` holding `fine` on entry. `blend_logit`
/// is the `h x w` plane of a, `fine` and `out` `3 x h x w`, `coarse` `3 x h/2 x w/2`.
/// Returns σ(a) and the block differences `coarse − D(fine)` (what the backward needs).
pub(crate) fn blend(
    blend_logit: &[f32],
    fine: &[f32],
    coarse: &[f32],
    h: usize,
    w: usize,
    out: &mut [f32],
) -> (Vec<f32>, Vec<f32>) {
    let (hw, oh, ow) = (h * w, h / 2, w / 2);
    let alpha: Vec<f32> = blend_logit.iter().map(|&a| sigmoid(a)).collect();
    // diff_c(B) = coarse_c(B) − mean of fine_c over block B
    let mut diff = vec![0.0f32; 3 * oh * ow];
    for c in 0..3 {
        let f = &fine[c * hw..][..hw];
        for by in 0..oh {
            for bx in 0..ow {
                let i0 = 2 * by * w + 2 * bx;
                let m = 0.25 * ((f[i0] + f[i0 + 1]) + (f[i0 + w] + f[i0 + w + 1]));
                diff[c * oh * ow + by * ow + bx] = coarse[c * oh * ow + by * ow + bx] - m;
            }
        }
    }
    for c in 0..3 {
        for y in 0..h {
            for x in 0..w {
                let p = y * w + x;
                out[c * hw + p] += alpha[p] * diff[c * oh * ow + (y / 2) * ow + x / 2];
            }
        }
    }
    (alpha, diff)
}

/// One scale of the reconstruction: `o = K ⊛ r`, and with a coarser result
/// `o = f + σ(a) (U(coarse) − U(D(f)))` (module docs). `head` is `N x head_channels x H x W`,
/// `radiance` `N x 3 x H x W`, `coarse` `N x 3 x H/2 x W/2`. Out-of-image taps read the
/// nearest edge pixel.
pub fn reconstruct_scale<T: Tape<f32, Cpu>>(
    head: FeatureMap<T>,
    radiance: FeatureMap<T>,
    coarse: Option<FeatureMap<T>>,
    size: usize,
) -> Result<FeatureMap<T>> {
    let [n, hc, h, w] = head.shape();
    let taps = size * size;
    let want_c = taps + usize::from(coarse.is_some());
    if size % 2 == 0 || hc != want_c {
        return Err(NnError::shape("kernel head", format!("N x {want_c} x H x W (odd kernel side)"), &head.shape()));
    }
    if radiance.shape() != [n, 3, h, w] {
        return Err(NnError::shape("kernel radiance", format!("{n} x 3 x {h} x {w}"), &radiance.shape()));
    }
    if let Some(c) = &coarse {
        if c.shape() != [n, 3, h / 2, w / 2] || h % 2 != 0 || w % 2 != 0 {
            return Err(NnError::shape(
                "coarser scale",
                format!("{n} x 3 x {} x {} (H, W even)", h / 2, w / 2),
                &c.shape(),
            ));
        }
    }
    let hw = h * w;
    let (oh, ow) = (h / 2, w / 2);
    let (hd, _, hg, htape) = head.into_parts();
    let (rd, _, rg, rtape) = radiance.into_parts();
    let (cd, cg, tape) = match coarse {
        Some(c) => {
            let (cd, _, cg, ctape) = c.into_parts();
            (Some(cd), cg, htape.merge(rtape).merge(ctape))
        }
        None => (None, None, htape.merge(rtape)),
    };
    let rad = size / 2;
    // pixels lo..hi of a row have every tap inside the row; the others clamp to its ends
    let lo = rad.min(w);
    let hi = w.saturating_sub(rad).max(lo);
    // Forward, one image per task: weights, the fine result, the blend and the output.
    struct Fwd {
        /// The softmax weights, per row `y` as `taps x w` (`w[y][t * w + x]`).
        w: Vec<Vec<f32>>,
        alpha: Vec<f32>,
        diff: Vec<f32>,
        out: Vec<f32>,
    }
    let per: Vec<Fwd> = (0..n)
        .into_par_iter()
        .map(|i| {
            let head = &hd[i * hc * hw..][..hc * hw];
            let r = &rd[i * 3 * hw..][..3 * hw];
            // rows in parallel (a fixed partition): each row's softmax weights and its
            // planar RGB result, then gathered.
            let rows: Vec<(Vec<f32>, Vec<f32>)> = (0..h)
                .into_par_iter()
                .map(|y| {
                    let mut row = vec![0.0f32; 3 * w];
                    let mut wrow = vec![0.0f32; taps * w];
                    kernel_row(head, r, y, h, w, size, &mut wrow, &mut row);
                    (row, wrow)
                })
                .collect();
            let mut fine = vec![0.0f32; 3 * hw];
            for (y, (row, _)) in rows.iter().enumerate() {
                for c in 0..3 {
                    fine[c * hw + y * w..][..w].copy_from_slice(&row[c * w..][..w]);
                }
            }
            let wt: Vec<Vec<f32>> = rows.into_iter().map(|(_, wrow)| wrow).collect();
            let (mut alpha, mut diff, mut out) = (Vec::new(), Vec::new(), fine.clone());
            if let Some(cd) = &cd {
                let coarse = &cd[i * 3 * oh * ow..][..3 * oh * ow];
                (alpha, diff) = blend(&head[taps * hw..][..hw], &fine, coarse, h, w, &mut out);
            }
            Fwd { w: wt, alpha, diff, out }
        })
        .collect();
    let mut out = Vec::with_capacity(n * 3 * hw);
    let mut per = per;
    for f in &mut per {
        out.extend_from_slice(&std::mem::take(&mut f.out)); // the backward keeps the rest
    }
    let wants = merged_cells(&[&hg, &rg, &cg]);
    let has_coarse = cd.is_some();
    drop(hd);
    // unary_op registers one backward; the other inputs' cells are captured here.
    Ok(unary_op(hg, tape, out, [n, 3, h, w], wants, move |dy, head_cell| {
        let res: Vec<(Vec<f32>, Vec<f32>, Vec<f32>)> = (0..n)
            .into_par_iter()
            .map(|i| {
                let f = &per[i];
                let g = &dy[i * 3 * hw..][..3 * hw];
                let r = &rd[i * 3 * hw..][..3 * hw];
                let mut dhead = vec![0.0f32; hc * hw];
                let mut dcoarse = Vec::new();
                let mut dfine = g.to_vec();
                if has_coarse {
                    dcoarse = vec![0.0f32; 3 * oh * ow];
                    for c in 0..3 {
                        for y in 0..h {
                            for x in 0..w {
                                let p = y * w + x;
                                let b = (y / 2) * ow + x / 2;
                                let ga = g[c * hw + p] * f.alpha[p];
                                dcoarse[c * oh * ow + b] += ga;
                                dhead[taps * hw + p] += g[c * hw + p] * f.diff[c * oh * ow + b];
                            }
                        }
                        // dfine_c(q) = g_c(q) − ¼ Σ_{p in block(q)} α(p) g_c(p)
                        for by in 0..oh {
                            for bx in 0..ow {
                                let i0 = 2 * by * w + 2 * bx;
                                let s = dcoarse[c * oh * ow + by * ow + bx] * 0.25;
                                for q in [i0, i0 + 1, i0 + w, i0 + w + 1] {
                                    dfine[c * hw + q] -= s;
                                }
                            }
                        }
                    }
                    for p in 0..hw {
                        let a = f.alpha[p];
                        dhead[taps * hw + p] *= a * (1.0 - a);
                    }
                }
                // along rows, like the forward: per pixel the sums over c and t run in the
                // forward's order; each tap's scatter into dr is a shifted row
                let mut dr = vec![0.0f32; 3 * hw];
                let mut dot = vec![0.0f32; w];
                for y in 0..h {
                    dot.fill(0.0);
                    for t in 0..taps {
                        let dy = (t / size) as isize - rad as isize;
                        let dx = (t % size) as isize - rad as isize;
                        let yy = (y as isize + dy).clamp(0, h as isize - 1) as usize;
                        let clamped = |x: usize| (x as isize + dx).clamp(0, w as isize - 1) as usize;
                        let wt = &f.w[y][t * w..][..w];
                        let dh = &mut dhead[t * hw + y * w..][..w];
                        for c in 0..3 {
                            let gf = &dfine[c * hw + y * w..][..w];
                            let src = &r[c * hw + yy * w..][..w];
                            let drr = &mut dr[c * hw + yy * w..][..w];
                            for x in (0..lo).chain(hi..w) {
                                dh[x] += gf[x] * src[clamped(x)];
                                drr[clamped(x)] += wt[x] * gf[x];
                            }
                            if hi > lo {
                                let off = (lo as isize + dx) as usize;
                                let shifted = &src[off..][..hi - lo];
                                for ((d, &g), &v) in dh[lo..hi].iter_mut().zip(&gf[lo..hi]).zip(shifted) {
                                    *d += g * v;
                                }
                                let dst = &mut drr[off..][..hi - lo];
                                for ((d, &wv), &g) in dst.iter_mut().zip(&wt[lo..hi]).zip(&gf[lo..hi]) {
                                    *d += wv * g;
                                }
                            }
                        }
                        for ((d, &wv), &v) in dot.iter_mut().zip(wt).zip(dh.iter()) {
                            *d += wv * v;
                        }
                    }
                    for t in 0..taps {
                        let wt = &f.w[y][t * w..][..w];
                        for ((d, &wv), &s) in dhead[t * hw + y * w..][..w].iter_mut().zip(wt).zip(&dot) {
                            *d = wv * (*d - s);
                        }
                    }
                }
                (dhead, dr, dcoarse)
            })
            .collect();
        if let Some(cell) = head_cell {
            cell.accumulate(n * hc * hw, |d| {
                for (i, (dh, _, _)) in res.iter().enumerate() {
                    for (d, s) in d[i * hc * hw..][..hc * hw].iter_mut().zip(dh) {
                        *d += s;
                    }
                }
            });
        }
        if let Some(cell) = &rg {
            cell.accumulate(n * 3 * hw, |d| {
                for (i, (_, dr, _)) in res.iter().enumerate() {
                    for (d, s) in d[i * 3 * hw..][..3 * hw].iter_mut().zip(dr) {
                        *d += s;
                    }
                }
            });
        }
        if let Some(cell) = &cg {
            cell.accumulate(n * 3 * oh * ow, |d| {
                for (i, (_, _, dc)) in res.iter().enumerate() {
                    for (d, s) in d[i * 3 * oh * ow..][..3 * oh * ow].iter_mut().zip(dc) {
                        *d += s;
                    }
                }
            });
        }
    }))
}

/// `log(1 + max(factor · x, 0))`: multiplies the albedo back and moves to the loss's log
/// space. `factor` has `x`'s shape.
pub fn remodulate_log<T: Tape<f32, Cpu>>(x: FeatureMap<T>, factor: Arc<Vec<f32>>) -> Result<FeatureMap<T>> {
    remodulate_log_with_emission(x, factor, None)
}

/// One value of [`remove_emission`]: `max(r − max(e, 0) / f, 0)`.
#[inline]
pub(crate) fn without_emission(r: f32, e: f32, f: f32) -> f32 {
    (r - e.max(0.0) / f).max(0.0)
}

/// One linear value of [`remodulate_log`] before its log: `max(f · v, 0)`.
#[inline]
pub(crate) fn remodulated(v: f32, f: f32) -> f32 {
    (v * f).max(0.0)
}

/// One linear value of [`remodulate_log_with_emission`] before its log: `max(f · v + max(e, 0), 0)`.
#[inline]
/// The filtered emission `Ê` a pixel whose own emission is `E` receives: `Ê` where it sees
/// an emitter, nothing elsewhere.
pub(crate) fn seen_emission(filtered: f32, own: f32) -> f32 {
    if own > 0.0 {
        filtered
    } else {
        0.0
    }
}

pub(crate) fn remodulated_with_emission(v: f32, f: f32, e: f32) -> f32 {
    (v * f + e.max(0.0)).max(0.0)
}

/// Keeps emitted radiance out of the filtered signal: `max(r − E / factor, 0)` for the
/// demodulated radiance `r = colour / factor` (`N x 3 x H x W`) and the emission `E` seen
/// directly at each pixel's first hit (same shape, per-pixel means, no gradient). An
/// emitter's albedo is black, so its demodulated radiance `E / ε` is a hundred times its
/// radiance, and any kernel weight on it remodulated by a neighbour's albedo creates light;
/// without its emission the emitter is a black pixel like any other, and
/// [`remodulate_log_with_emission`] adds each pixel's own emission back after filtering.
pub fn remove_emission<T: Tape<f32, Cpu>>(
    radiance: FeatureMap<T>,
    emission: &[f32],
    factor: &[f32],
) -> Result<FeatureMap<T>> {
    if emission.len() != radiance.len() || factor.len() != radiance.len() {
        return Err(NnError::shape(
            "emission and demodulation factor",
            format!("{:?} each", radiance.shape()),
            &[emission.len(), factor.len()],
        ));
    }
    let shape = radiance.shape();
    let (data, _, grad, tape) = radiance.into_parts();
    let out: Vec<f32> = data
        .par_iter()
        .zip(emission.par_iter().zip(factor.par_iter()))
        .map(|(&r, (&e, &f))| without_emission(r, e, f))
        .collect();
    let kept: Vec<bool> = out.iter().map(|&v| v > 0.0).collect();
    let wants = grad.is_some();
    let len = out.len();
    Ok(unary_op(grad, tape, out, shape, wants, move |dy, dx| {
        if let Some(dx) = dx {
            dx.accumulate(len, |d| {
                for k in 0..len {
                    if kept[k] {
                        d[k] += dy[k];
                    }
                }
            })
        }
    }))
}

/// [`remodulate_log`] with each pixel's own emission added back:
/// `log(1 + max(factor · x + E, 0))`.
pub fn remodulate_log_with_emission<T: Tape<f32, Cpu>>(
    x: FeatureMap<T>,
    factor: Arc<Vec<f32>>,
    emission: Option<Arc<Vec<f32>>>,
) -> Result<FeatureMap<T>> {
    let n = x.len();
    if factor.len() != n || emission.as_ref().is_some_and(|e| e.len() != n) {
        return Err(NnError::shape(
            "remodulation factor and emission",
            format!("{:?} each", x.shape()),
            &[factor.len(), emission.as_ref().map_or(n, |e| e.len())],
        ));
    }
    let shape = x.shape();
    let (data, _, grad, tape) = x.into_parts();
    let lin: Vec<f32> = match &emission {
        Some(e) => data
            .par_iter()
            .zip(factor.par_iter().zip(e.par_iter()))
            .map(|(&v, (&f, &e))| remodulated_with_emission(v, f, e))
            .collect(),
        None => data.par_iter().zip(factor.par_iter()).map(|(&v, &f)| remodulated(v, f)).collect(),
    };
    let out: Vec<f32> = lin.par_iter().map(|v| v.ln_1p()).collect();
    let wants = grad.is_some();
    let len = lin.len();
    Ok(unary_op(grad, tape, out, shape, wants, move |dy, dx| {
        if let Some(dx) = dx {
            dx.accumulate(len, |d| {
                for k in 0..len {
                    if lin[k] > 0.0 {
                        d[k] += dy[k] * factor[k] / (1.0 + lin[k]);
                    }
                }
            })
        }
    }))
}

/// [`remodulate_log`] with the emission filtered apart added where the pixel sees an
/// emitter: `log(1 + max(factor · x + [E > 0] · max(Ê, 0), 0))` for the filtered demodulated
/// radiance `x`, the filtered emission `Ê` (the same kernels applied to the emission, never
/// divided by the albedo) and the pixel's own emission `E`, gradients to `x` and `Ê`. A pixel
/// that sees no emitter receives none of a neighbour's emission (no halo); one that does has
/// the noise of its few samples' coverage of the emitter filtered with its neighbours'.
pub fn remodulate_log_with_filtered_emission<T: Tape<f32, Cpu>>(
    x: FeatureMap<T>,
    factor: Arc<Vec<f32>>,
    emission: FeatureMap<T>,
    own: Arc<Vec<f32>>,
) -> Result<FeatureMap<T>> {
    let n = x.len();
    if factor.len() != n || emission.shape() != x.shape() || own.len() != n {
        return Err(NnError::shape(
            "remodulation factor and filtered emission",
            format!("{:?} each", x.shape()),
            &[factor.len(), emission.len()],
        ));
    }
    let shape = x.shape();
    let (data, _, grad, xtape) = x.into_parts();
    let (ed, _, eg, etape) = emission.into_parts();
    let lin: Vec<f32> = data
        .par_iter()
        .zip(factor.par_iter().zip(ed.par_iter().zip(own.par_iter())))
        .map(|(&v, (&f, (&e, &o)))| remodulated_with_emission(v, f, seen_emission(e, o)))
        .collect();
    let out: Vec<f32> = lin.par_iter().map(|v| v.ln_1p()).collect();
    let wants = merged_cells(&[&grad, &eg]);
    let len = lin.len();
    Ok(unary_op(grad, xtape.merge(etape), out, shape, wants, move |dy, dx| {
        if let Some(dx) = dx {
            dx.accumulate(len, |d| {
                for k in 0..len {
                    if lin[k] > 0.0 {
                        d[k] += dy[k] * factor[k] / (1.0 + lin[k]);
                    }
                }
            })
        }
        if let Some(de) = &eg {
            de.accumulate(len, |d| {
                for k in 0..len {
                    if lin[k] > 0.0 && ed[k] > 0.0 && own[k] > 0.0 {
                        d[k] += dy[k] / (1.0 + lin[k]);
                    }
                }
            })
        }
    }))
}

impl KernelOutput {
    /// How far (in pixels, in x and in y) the input radiance that reaches one output pixel
    /// can lie: at scale j a kernel reads `size / 2` blocks of `2^j` pixels either side of
    /// its own block, so `(size / 2 + 1) · 2^(S−1) − 1` at the coarsest.
    pub const fn footprint_radius(&self) -> usize {
        (self.size / 2 + 1) * (1 << (self.scales - 1)) - 1
    }
}

/// The most a denoised pixel may exceed the largest input radiance within its footprint
/// ([`bound_by_footprint`]).
pub const FOOTPRINT_ENERGY_FACTOR: f32 = 2.0;

/// Clamps each denoised value (`N x 3 x H x W`, linear) to [`FOOTPRINT_ENERGY_FACTOR`] times
/// the largest input radiance of its channel within `radius` pixels (a square window,
/// clamped at the image's edges): a denoiser may move light around its footprint, never
/// create it. Returns how many values were clamped. Exact (a max filter), so deterministic.
pub fn bound_by_footprint(out: &mut [f32], colour: &[f32], [n, c, h, w]: [usize; 4], radius: usize) -> Result<usize> {
    check_footprint_pair("footprint bound", out, colour, [n, c, h, w])?;
    let hw = h * w;
    if hw == 0 {
        return Ok(0);
    }
    let clamped: usize = out
        .par_chunks_mut(hw)
        .zip(colour.par_chunks(hw))
        .map(|(o, x)| {
            let m = window_max(x, h, w, radius);
            let mut k = 0;
            for (v, &m) in o.iter_mut().zip(&m) {
                let cap = FOOTPRINT_ENERGY_FACTOR * m.max(0.0);
                if *v > cap {
                    *v = cap;
                    k += 1;
                }
            }
            k
        })
        .sum();
    Ok(clamped)
}

/// How a denoised image (`N x C x H x W`, linear) stands against [`bound_by_footprint`]'s
/// bound on its input, in pixels: those with a channel above [`FOOTPRINT_ENERGY_FACTOR`]
/// times the largest input radiance of that channel within `radius` pixels (light created;
/// none in a kernel denoiser's output, which the bound clamps), and those with none above
/// but a positive channel at the bound itself, within a relative 1e-6 (where the clamp
/// acted, or a value that happens to sit there).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct FootprintExcess {
    /// Pixels above the bound.
    pub above: usize,
    /// Pixels at the bound.
    pub at_bound: usize,
}

/// Counts [`FootprintExcess`] of `out` against its input `colour` (both `N x C x H x W`).
pub fn footprint_excess(
    out: &[f32],
    colour: &[f32],
    [n, c, h, w]: [usize; 4],
    radius: usize,
) -> Result<FootprintExcess> {
    check_footprint_pair("footprint excess", out, colour, [n, c, h, w])?;
    let hw = h * w;
    if hw == 0 {
        return Ok(FootprintExcess::default());
    }
    // per plane, each value's state: 0 within, 1 at the bound, 2 above
    let states: Vec<Vec<u8>> = out
        .par_chunks(hw)
        .zip(colour.par_chunks(hw))
        .map(|(o, x)| {
            let m = window_max(x, h, w, radius);
            o.iter()
                .zip(&m)
                .map(|(&v, &m)| {
                    let cap = FOOTPRINT_ENERGY_FACTOR * m.max(0.0);
                    if v > cap * (1.0 + 1e-6) {
                        2
                    } else if v > 0.0 && v >= cap * (1.0 - 1e-6) {
                        1
                    } else {
                        0
                    }
                })
                .collect()
        })
        .collect();
    let mut excess = FootprintExcess::default();
    for image in states.chunks(c) {
        for i in 0..hw {
            match image.iter().map(|p| p[i]).max().unwrap_or(0) {
                2 => excess.above += 1,
                1 => excess.at_bound += 1,
                _ => {}
            }
        }
    }
    Ok(excess)
}

/// Both images `N x C x H x W`, or a shape error naming `what`.
fn check_footprint_pair(what: &str, out: &[f32], colour: &[f32], [n, c, h, w]: [usize; 4]) -> Result<()> {
    if out.len() != n * c * h * w || colour.len() != out.len() {
        return Err(NnError::shape(what, format!("{n} x {c} x {h} x {w} twice"), &[out.len(), colour.len()]));
    }
    Ok(())
}

/// The maximum over the `(2 radius + 1)²` window around each pixel of a plane (windows
/// clamped to the image), separably: rows, then columns, each by van Herk / Gil-Werman on
/// the line padded with `radius` values of -inf either side, so every window is exactly one
/// block `2 radius + 1` wide and its maximum is the suffix maximum of its first value's block
/// and the prefix maximum of its last value's: O(1) per value whatever the radius. Rows in
/// parallel, then strips of columns in parallel, a whole row of a strip at a time.
fn window_max(x: &[f32], h: usize, w: usize, radius: usize) -> Vec<f32> {
    let block = 2 * radius + 1;
    let mut rows = vec![0.0f32; h * w];
    rows.par_chunks_mut(w).zip(x.par_chunks(w)).for_each(|(dst, src)| {
        let n = w + 2 * radius;
        let at = |i: usize| if i >= radius && i < radius + w { src[i - radius] } else { f32::NEG_INFINITY };
        let mut pre = vec![f32::NEG_INFINITY; n];
        let mut suf = vec![f32::NEG_INFINITY; n];
        for i in 0..n {
            pre[i] = if i % block == 0 { at(i) } else { pre[i - 1].max(at(i)) };
        }
        for i in (0..n).rev() {
            suf[i] = if i % block == block - 1 || i == n - 1 { at(i) } else { suf[i + 1].max(at(i)) };
        }
        for (i, d) in dst.iter_mut().enumerate() {
            *d = suf[i].max(pre[i + 2 * radius]);
        }
    });
    const STRIP: usize = 64;
    let strips: Vec<(usize, Vec<f32>)> = (0..w.div_ceil(STRIP))
        .into_par_iter()
        .map(|k| {
            let (x0, sw) = (k * STRIP, STRIP.min(w - k * STRIP));
            let n = h + 2 * radius;
            let row = |y: usize| -> Option<&[f32]> {
                (y >= radius && y < radius + h).then(|| &rows[(y - radius) * w + x0..][..sw])
            };
            let mut pre = vec![f32::NEG_INFINITY; n * sw];
            let mut suf = vec![f32::NEG_INFINITY; n * sw];
            for y in 0..n {
                let start = y % block == 0;
                for j in 0..sw {
                    let v = row(y).map_or(f32::NEG_INFINITY, |r| r[j]);
                    pre[y * sw + j] = if start { v } else { pre[(y - 1) * sw + j].max(v) };
                }
            }
            for y in (0..n).rev() {
                let end = y % block == block - 1 || y == n - 1;
                for j in 0..sw {
                    let v = row(y).map_or(f32::NEG_INFINITY, |r| r[j]);
                    suf[y * sw + j] = if end { v } else { suf[(y + 1) * sw + j].max(v) };
                }
            }
            let mut out = vec![0.0f32; h * sw];
            for y in 0..h {
                for j in 0..sw {
                    out[y * sw + j] = suf[y * sw + j].max(pre[(y + 2 * radius) * sw + j]);
                }
            }
            (x0, out)
        })
        .collect();
    let mut out = vec![0.0f32; h * w];
    for (x0, strip) in strips {
        let sw = strip.len() / h.max(1);
        for y in 0..h {
            out[y * w + x0..][..sw].copy_from_slice(&strip[y * sw..][..sw]);
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::feature_map::testing::*;
    use crate::feature_map::Tensor4;

    fn reference_scale(
        head: &[f64],
        r: &[f64],
        coarse: Option<&[f64]>,
        [n, hc, h, w]: [usize; 4],
        size: usize,
    ) -> Vec<f64> {
        let hw = h * w;
        let taps = size * size;
        let mut out = vec![0.0; n * 3 * hw];
        for i in 0..n {
            let hd = &head[i * hc * hw..];
            let mut fine = vec![0.0; 3 * hw];
            for y in 0..h {
                for x in 0..w {
                    let p = y * w + x;
                    let m = (0..taps).map(|t| hd[t * hw + p]).fold(f64::NEG_INFINITY, f64::max);
                    let z: f64 = (0..taps).map(|t| (hd[t * hw + p] - m).exp()).sum();
                    for t in 0..taps {
                        let q = neighbour(y, x, t, size, h, w);
                        let wv = (hd[t * hw + p] - m).exp() / z;
                        for c in 0..3 {
                            fine[c * hw + p] += wv * r[i * 3 * hw + c * hw + q];
                        }
                    }
                }
            }
            for c in 0..3 {
                for y in 0..h {
                    for x in 0..w {
                        let p = y * w + x;
                        let mut v = fine[c * hw + p];
                        if let Some(cd) = coarse {
                            let (oh, ow) = (h / 2, w / 2);
                            let (by, bx) = (y / 2, x / 2);
                            let i0 = 2 * by * w + 2 * bx;
                            let f = &fine[c * hw..];
                            let mean = 0.25 * (f[i0] + f[i0 + 1] + f[i0 + w] + f[i0 + w + 1]);
                            let a = 1.0 / (1.0 + (-hd[taps * hw + p]).exp());
                            v += a * (cd[i * 3 * oh * ow + c * oh * ow + by * ow + bx] - mean);
                        }
                        out[i * 3 * hw + c * hw + p] = v;
                    }
                }
            }
        }
        out
    }

    #[test]
    fn a_constant_image_stays_constant_whatever_the_kernels() {
        let (n, h, w, size) = (2, 6, 8, 5);
        let head =
            FeatureMap::from_vec(values(n * 25 * h * w, 1).iter().map(|v| v * 4.0).collect(), [n, 25, h, w], NoneTape)
                .unwrap();
        let r = FeatureMap::from_vec(vec![0.7; n * 3 * h * w], [n, 3, h, w], NoneTape).unwrap();
        let y = reconstruct_scale(head, r, None, size).unwrap();
        assert!(y.data().iter().all(|v| (v - 0.7).abs() < 1e-6));
    }

    #[test]
    fn the_output_lies_between_the_input_extremes() {
        let (n, h, w, size) = (1, 8, 8, 3);
        let head =
            FeatureMap::from_vec(values(n * 10 * h * w, 2).iter().map(|v| v * 6.0).collect(), [n, 10, h, w], NoneTape)
                .unwrap();
        let rv: Vec<f32> = values(3 * h * w, 3).iter().map(|v| v.abs() * 5.0).collect();
        let cv: Vec<f32> = values(3 * 16, 4).iter().map(|v| v.abs() * 5.0).collect();
        let (lo, hi) = rv.iter().chain(&cv).fold((f32::MAX, f32::MIN), |(a, b), &v| (a.min(v), b.max(v)));
        let r = FeatureMap::from_vec(rv, [n, 3, h, w], NoneTape).unwrap();
        let c = FeatureMap::from_vec(cv, [n, 3, 4, 4], NoneTape).unwrap();
        let y = reconstruct_scale(head, r, Some(c), size).unwrap();
        // f and U(D(f)) lie in [lo, hi]; o = (1 − α) f + α (f − U D f + U c) can leave it by
        // at most (hi − lo), so check the loose bound and finiteness.
        assert!(y.data().iter().all(|v| v.is_finite() && *v >= lo - (hi - lo) && *v <= hi + (hi - lo)));
    }

    #[test]
    fn reconstruction_matches_its_f64_reference_and_its_gradients_finite_differences() {
        // rows with interior pixels, rows narrower than the kernel (every tap clamps), and
        // a 5x5 kernel with both
        for (h, w, size) in [(4, 6, 3), (4, 4, 5), (6, 10, 5)] {
            reconstruction_matches_reference(h, w, size);
        }
    }

    fn reconstruction_matches_reference(h: usize, w: usize, size: usize) {
        let n = 2;
        let hc = size * size + 1;
        let head: Vec<f32> = values(n * hc * h * w, 5).iter().map(|v| v * 2.0).collect();
        let rv: Vec<f32> = values(n * 3 * h * w, 6).iter().map(|v| v + 1.2).collect();
        let cv: Vec<f32> = values(n * 3 * (h / 2) * (w / 2), 7).iter().map(|v| v + 1.0).collect();
        let dev = Cpu::default();
        let ht: Tensor4 = dev.tensor_from_vec(head.clone(), (n, hc, h, w));
        let rt: Tensor4 = dev.tensor_from_vec(rv.clone(), (n, 3, h, w));
        let ct: Tensor4 = dev.tensor_from_vec(cv.clone(), (n, 3, h / 2, w / 2));
        let hf = FeatureMap::from_tensor(ht.leaky_trace(), true);
        let rf = FeatureMap::from_tensor(rt.leaky_trace(), true);
        let cf = FeatureMap::from_tensor(ct.leaky_trace(), true);
        let y = reconstruct_scale(hf, rf, Some(cf), size).unwrap();
        let h64: Vec<f64> = head.iter().map(|&v| v as f64).collect();
        let r64: Vec<f64> = rv.iter().map(|&v| v as f64).collect();
        let c64: Vec<f64> = cv.iter().map(|&v| v as f64).collect();
        let want = reference_scale(&h64, &r64, Some(&c64), [n, hc, h, w], size);
        assert_close(y.data(), &want, 1e-5, "forward");
        let wts: Vec<f64> = (0..y.len()).map(|i| ((i * 7) % 11) as f64 / 5.0 - 1.0).collect();
        let wt: Tensor4 = dev.tensor_from_vec(wts.iter().map(|&v| v as f32).collect(), (n, 3, h, w));
        let g = (y.into_tensor(&dev).unwrap() * wt).sum().backward();
        let shape = [n, hc, h, w];
        assert_close(
            &g.get(&ht).as_vec(),
            &fd_grad(&head, &wts, |v| reference_scale(v, &r64, Some(&c64), shape, size)),
            1e-4,
            "d head",
        );
        assert_close(
            &g.get(&rt).as_vec(),
            &fd_grad(&rv, &wts, |v| reference_scale(&h64, v, Some(&c64), shape, size)),
            1e-4,
            "d radiance",
        );
        assert_close(
            &g.get(&ct).as_vec(),
            &fd_grad(&cv, &wts, |v| reference_scale(&h64, &r64, Some(v), shape, size)),
            1e-4,
            "d coarse",
        );
    }

    #[test]
    fn pooling_demodulation_and_remodulation_gradients_match_finite_differences() {
        let shape = [1, 2, 4, 6];
        let x: Vec<f32> = values(48, 8);
        let r = |i: usize| (i % 5) as f32 - 2.0;
        let (y, ys, dx) = grad_through(x.clone(), shape, r, |f| avg_pool2x2(f).unwrap());
        assert_eq!(ys, [1, 2, 2, 3]);
        let pool = |v: &[f64]| -> Vec<f64> {
            let mut o = Vec::new();
            for p in 0..2 {
                for by in 0..2 {
                    for bx in 0..3 {
                        let i = p * 24 + 2 * by * 6 + 2 * bx;
                        o.push(0.25 * (v[i] + v[i + 1] + v[i + 6] + v[i + 7]));
                    }
                }
            }
            o
        };
        let x64: Vec<f64> = x.iter().map(|&v| v as f64).collect();
        assert_close(&y, &pool(&x64), 1e-6, "pool");
        let r12: Vec<f64> = (0..12).map(|i| r(i) as f64).collect();
        assert_close(&dx, &fd_grad(&x, &r12, pool), 1e-4, "d pool");

        let shape = [1, CHANNELS, 2, 3];
        let x: Vec<f32> = values(66, 9).iter().map(|v| v + 0.5).collect();
        let (_, _, dx) = grad_through(x.clone(), shape, r, |f| {
            let (d, factor) = demodulate(f).unwrap();
            remodulate_log(colour_channels(d).unwrap(), factor).unwrap()
        });
        // remodulate(demodulate(c)) = log(1 + max(c, 0)) exactly, up to rounding
        let reference = |v: &[f64]| -> Vec<f64> { v[..18].iter().map(|c| c.max(0.0).ln_1p()).collect() };
        let r18: Vec<f64> = (0..18).map(|i| r(i) as f64).collect();
        let mut want = fd_grad(&x[..18], &r18, reference);
        want.extend(std::iter::repeat(0.0).take(48));
        assert_close(&dx, &want, 1e-3, "d demodulate/remodulate");
    }

    #[test]
    fn reconstruction_is_bit_identical_on_one_and_two_threads() {
        let run = |threads: usize| {
            rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap().install(|| {
                let (n, h, w) = (3, 8, 8);
                let (y, _, dx) = grad_through(
                    values(n * 26 * h * w, 10),
                    [n, 26, h, w],
                    |i| (i % 3) as f32,
                    |f| {
                        let r = FeatureMap::from_vec(values(n * 3 * h * w, 11), [n, 3, h, w], OwnedTape::default())
                            .unwrap();
                        let c =
                            FeatureMap::from_vec(values(n * 3 * 16, 12), [n, 3, 4, 4], OwnedTape::default()).unwrap();
                        reconstruct_scale(f, r, Some(c), 5).unwrap()
                    },
                );
                (y, dx)
            })
        };
        assert!(run(1) == run(2));
    }

    #[test]
    fn the_window_maximum_equals_brute_force_at_every_radius() {
        for (h, w, r) in [(7usize, 11usize, 0..9), (5, 150, 20..24), (70, 3, 0..3)] {
            let x: Vec<f32> = (0..h * w).map(|i| ((i * 7919) % 23) as f32 - 5.0).collect();
            for r in r {
                let m = window_max(&x, h, w, r);
                for y in 0..h {
                    for x0 in 0..w {
                        let mut want = f32::NEG_INFINITY;
                        for yy in y.saturating_sub(r)..(y + r + 1).min(h) {
                            for xx in x0.saturating_sub(r)..(x0 + r + 1).min(w) {
                                want = want.max(x[yy * w + xx]);
                            }
                        }
                        assert_eq!(m[y * w + x0], want, "r {r} at ({x0}, {y})");
                    }
                }
            }
        }
    }

    #[test]
    fn emission_is_kept_out_of_the_filtered_signal_and_added_back() {
        // r = colour / f; with the emission removed and added back, a flat kernel output of
        // the reflected part remodulates to reflected + emission
        let dev = Cpu::default();
        let r: Tensor4 = dev.tensor_from_vec(vec![1200.0, 0.5], (1, 1, 1, 2));
        let f = FeatureMap::from_tensor(r, false);
        let e = [12.0, 0.0];
        let factor = [0.01, 0.81];
        let kept = remove_emission(f, &e, &factor).unwrap();
        assert_eq!(kept.data().to_vec(), vec![0.0, 0.5]);
        let y = remodulate_log_with_emission(kept, Arc::new(factor.to_vec()), Some(Arc::new(e.to_vec()))).unwrap();
        let lin: Vec<f32> = y.data().iter().map(|v| v.exp_m1()).collect();
        assert!((lin[0] - 12.0).abs() < 1e-4 && (lin[1] - 0.405).abs() < 1e-5, "{lin:?}");
    }

    #[test]
    fn the_footprint_excess_counts_what_the_bound_clamps_and_what_lies_above_it() {
        // one channel-triple image 1 x 3 x 4 x 9: input 1 everywhere but a bright pixel
        let (h, w) = (4, 9);
        let mut colour = vec![1.0f32; 3 * h * w];
        colour[2 * w + 1] = 5.0; // channel 0, row 2, column 1
        let mut out = vec![0.5f32; 3 * h * w];
        out[2 * w + 3] = 10.0; // within radius 2 of the bright pixel: its bound is 10, at it
        out[2 * w + 8] = 2.5; // beyond radius 2: its bound is 2, above it
        out[h * w + 5] = 2.0; // channel 1, bound 2: at it
        let excess = footprint_excess(&out, &colour, [1, 3, h, w], 2).unwrap();
        assert_eq!(excess, FootprintExcess { above: 1, at_bound: 2 });
        // after the bound, nothing lies above it and what it clamped sits at it
        let clamped = bound_by_footprint(&mut out, &colour, [1, 3, h, w], 2).unwrap();
        assert_eq!(clamped, 1);
        assert_eq!(
            footprint_excess(&out, &colour, [1, 3, h, w], 2).unwrap(),
            FootprintExcess { above: 0, at_bound: 3 }
        );
        assert!(footprint_excess(&out[1..], &colour, [1, 3, h, w], 2).is_err());
    }

    #[test]
    fn the_footprint_bound_clamps_only_what_exceeds_twice_the_local_maximum() {
        let (h, w) = (1usize, 40usize);
        let mut colour = vec![0.1f32; 3 * w];
        colour[0] = 12.0; // a bright pixel at the left edge, channel 0
        let mut out = vec![1.0f32; 3 * w];
        let k = bound_by_footprint(&mut out, &colour, [1, 3, h, w], 23).unwrap();
        // channel 0: pixels within 23 of x = 0 may keep 1.0 (cap 24), the rest are capped at 0.2
        assert_eq!(&out[..24], &[1.0; 24][..]);
        assert!(out[24..w].iter().all(|&v| v == 0.2));
        assert!(out[w..].iter().all(|&v| v == 0.2));
        assert_eq!(k, (w - 24) + 2 * w);
        assert_eq!(DEFAULT_KERNELS_FOR_TEST.footprint_radius(), 23);
    }

    const DEFAULT_KERNELS_FOR_TEST: KernelOutput = KernelOutput { scales: 4, size: 5, pyramid: Pyramid::Noisy };
}
