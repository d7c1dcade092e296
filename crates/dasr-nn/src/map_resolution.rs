//! The sampling-map network at a coarser resolution than the film: its 1-spp buffers
//! averaged over blocks of `scale x scale` pixels ([`block_average`]), its output brought
//! back to every pixel by bilinear interpolation ([`upsample_bilinear`]) before the blur
//! and Eq. 1. The map is smooth on the scale of that blur anyway (`LOGIT_SMOOTHING`), and
//! the network then costs `1 / scale²` of its full-resolution time.
//!
//! Both are plain functions on planes, exact and deterministic (fixed order per value).

use dfdx::prelude::*;
use rayon::prelude::*;

use crate::error::{NnError, Result};
use crate::feature_map::Tensor4;

/// The mean of each `scale x scale` block of each of `planes` planes of `h x w` (blocks at
/// the right and bottom edges average the pixels they hold): `planes x ceil(h / scale) x
/// ceil(w / scale)`.
pub fn block_average(x: &[f32], planes: usize, h: usize, w: usize, scale: usize) -> Vec<f32> {
    assert_eq!(x.len(), planes * h * w);
    block_average_with(planes, h, w, scale, |p, i| x[p * h * w + i])
}

/// [`block_average`] of planes whose value at plane `p`, pixel `i` (row-major) is
/// `value(p, i)`, never held whole: the map's coarse input read straight from a render's
/// sums without the full-resolution input beside them (at 3840 x 2160, 365 MB). The same
/// sums in the same order, so bit for bit [`block_average`] of the planes written out.
pub fn block_average_with(
    planes: usize,
    h: usize,
    w: usize,
    scale: usize,
    value: impl Fn(usize, usize) -> f32 + Sync,
) -> Vec<f32> {
    assert!(scale >= 1);
    let (hs, ws) = (h.div_ceil(scale), w.div_ceil(scale));
    let mut out = vec![0.0f32; planes * hs * ws];
    if out.is_empty() {
        return out;
    }
    out.par_chunks_mut(hs * ws).enumerate().for_each(|(p, o)| {
        for by in 0..hs {
            let (y0, y1) = (by * scale, ((by + 1) * scale).min(h));
            for bx in 0..ws {
                let (x0, x1) = (bx * scale, ((bx + 1) * scale).min(w));
                let mut s = 0.0f64;
                for y in y0..y1 {
                    for x in x0..x1 {
                        s += value(p, y * w + x) as f64;
                    }
                }
                o[by * ws + bx] = (s / ((y1 - y0) * (x1 - x0)) as f64) as f32;
            }
        }
    });
    out
}

/// Per fine coordinate `0..n`: the two coarse neighbours (of `ns`) and the weight of the
/// second, for the pixel centre `(i + 0.5) / scale - 0.5` clamped to the coarse grid.
fn taps(n: usize, ns: usize, scale: usize) -> Vec<(usize, usize, f32)> {
    (0..n)
        .map(|i| {
            let c = ((i as f64 + 0.5) / scale as f64 - 0.5).clamp(0.0, (ns - 1) as f64);
            let i0 = c.floor() as usize;
            (i0, (i0 + 1).min(ns - 1), (c - i0 as f64) as f32)
        })
        .collect()
}

/// Bilinear interpolation of `planes` planes of `hs x ws` (the block means of
/// [`block_average`] with this `scale`) at the centres of the `h x w` pixels: a pixel's
/// position in the coarse grid is `(x + 0.5) / scale - 0.5`, clamped to the grid.
pub fn upsample_bilinear(x: &[f32], planes: usize, hs: usize, ws: usize, h: usize, w: usize, scale: usize) -> Vec<f32> {
    assert_eq!(x.len(), planes * hs * ws);
    let mut out = vec![0.0f32; planes * h * w];
    if out.is_empty() {
        return out;
    }
    let (ty, tx) = (taps(h, hs, scale), taps(w, ws, scale));
    out.par_chunks_mut(w).enumerate().for_each(|(r, row)| {
        let (p, y) = (r / h, r % h);
        let src = &x[p * hs * ws..][..hs * ws];
        let (y0, y1, fy) = ty[y];
        for (xx, o) in row.iter_mut().enumerate() {
            let (x0, x1, fx) = tx[xx];
            let top = src[y0 * ws + x0] * (1.0 - fx) + src[y0 * ws + x1] * fx;
            let bottom = src[y1 * ws + x0] * (1.0 - fx) + src[y1 * ws + x1] * fx;
            *o = top * (1.0 - fy) + bottom * fy;
        }
    });
    out
}

/// The adjoint of [`upsample_bilinear`]: each fine value's gradient added to the coarse
/// values it was interpolated from, with the same weights.
pub fn upsample_bilinear_adjoint(
    dy: &[f32],
    planes: usize,
    hs: usize,
    ws: usize,
    h: usize,
    w: usize,
    scale: usize,
) -> Vec<f32> {
    assert_eq!(dy.len(), planes * h * w);
    let mut dx = vec![0.0f32; planes * hs * ws];
    if dx.is_empty() {
        return dx;
    }
    let (ty, tx) = (taps(h, hs, scale), taps(w, ws, scale));
    // planes in parallel; within a plane the sums run in row-major order of the fine pixels
    dx.par_chunks_mut(hs * ws).enumerate().for_each(|(p, d)| {
        let g = &dy[p * h * w..][..h * w];
        for (y, &(y0, y1, fy)) in ty.iter().enumerate() {
            for (x, &(x0, x1, fx)) in tx.iter().enumerate() {
                let v = g[y * w + x];
                d[y0 * ws + x0] += v * (1.0 - fx) * (1.0 - fy);
                d[y0 * ws + x1] += v * fx * (1.0 - fy);
                d[y1 * ws + x0] += v * (1.0 - fx) * fy;
                d[y1 * ws + x1] += v * fx * fy;
            }
        }
    });
    dx
}

/// [`upsample_bilinear`] of a `N x C x hs x ws` tensor to `h x w`, differentiable.
pub fn upsample_bilinear_tensor<T: Tape<f32, Cpu>>(
    x: Tensor4<T>,
    h: usize,
    w: usize,
    scale: usize,
) -> Result<Tensor4<T>> {
    let (n, c, hs, ws) = *x.shape();
    if hs != h.div_ceil(scale) || ws != w.div_ceil(scale) || scale == 0 {
        return Err(NnError::shape(
            "bilinear upsampling input",
            format!(
                "N x C x {} x {} for {h} x {w} at scale {scale}",
                h.div_ceil(scale.max(1)),
                w.div_ceil(scale.max(1))
            ),
            &[n, c, hs, ws],
        ));
    }
    let dev = x.device().clone();
    let (x, mut tape) = x.split_tape();
    let y: Tensor4 =
        dev.try_tensor_from_vec(upsample_bilinear(&x.as_vec(), n * c, hs, ws, h, w, scale), (n, c, h, w))?;
    if T::OWNS_TAPE {
        let (xg, yg) = (x.ghost(), y.ghost());
        tape.add_backward_op(move |grads| {
            let g = grads.get_or_alloc_mut(&yg)?.to_vec();
            let dx = grads.get_or_alloc_mut(&xg)?;
            for (a, b) in dx.iter_mut().zip(upsample_bilinear_adjoint(&g, n * c, hs, ws, h, w, scale)) {
                *a += b;
            }
            Ok(())
        });
    }
    Ok(y.put_tape(tape))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// <A x, y> = <x, A^T y> on random values: the adjoint is the transpose.
    #[test]
    fn the_adjoint_is_the_transpose() {
        let (planes, hs, ws, h, w, scale) = (2, 3, 4, 6, 7, 2);
        let x: Vec<f32> = (0..planes * hs * ws).map(|i| ((i * 37) % 11) as f32 * 0.3 - 1.0).collect();
        let y: Vec<f32> = (0..planes * h * w).map(|i| ((i * 53) % 13) as f32 * 0.2 - 1.2).collect();
        let ax = upsample_bilinear(&x, planes, hs, ws, h, w, scale);
        let aty = upsample_bilinear_adjoint(&y, planes, hs, ws, h, w, scale);
        let l: f64 = ax.iter().zip(&y).map(|(a, b)| (a * b) as f64).sum();
        let r: f64 = x.iter().zip(&aty).map(|(a, b)| (a * b) as f64).sum();
        assert!((l - r).abs() < 1e-4 * l.abs().max(1.0), "{l} vs {r}");
    }

    #[test]
    fn the_tensor_op_s_gradient_is_the_adjoint() {
        let dev = Cpu::default();
        let (hs, ws, h, w) = (3, 3, 5, 6);
        let x: Tensor4 = dev.tensor_from_vec((0..hs * ws).map(|i| i as f32 * 0.1).collect(), (1, 1, hs, ws));
        let weights: Tensor4 = dev.tensor_from_vec((0..h * w).map(|i| (i % 7) as f32 - 3.0).collect(), (1, 1, h, w));
        let y = upsample_bilinear_tensor(x.leaky_trace(), h, w, 2).unwrap();
        let g = (y * weights.clone()).sum().backward();
        let want = upsample_bilinear_adjoint(&weights.as_vec(), 1, hs, ws, h, w, 2);
        for (a, b) in g.get(&x).as_vec().iter().zip(&want) {
            assert!((a - b).abs() < 1e-5, "{a} vs {b}");
        }
        assert!(upsample_bilinear_tensor(dev.zeros_like(&(1, 1, 2, 2)), h, w, 2).is_err());
    }

    #[test]
    fn block_means_include_partial_edge_blocks() {
        // 1 plane of 3 x 5, blocks of 2
        let x: Vec<f32> = (0..15).map(|v| v as f32).collect();
        let y = block_average(&x, 1, 3, 5, 2);
        assert_eq!(y.len(), 2 * 3);
        assert_eq!(y[0], (0.0 + 1.0 + 5.0 + 6.0) / 4.0);
        assert_eq!(y[2], (4.0 + 9.0) / 2.0);
        assert_eq!(y[3], (10.0 + 11.0) / 2.0);
        assert_eq!(y[5], 14.0);
        assert_eq!(block_average(&x, 1, 3, 5, 1), x);
    }

    #[test]
    fn bilinear_reproduces_constants_and_ramps() {
        let (hs, ws, scale) = (4, 5, 2);
        let c = vec![2.5f32; hs * ws];
        assert!(upsample_bilinear(&c, 1, hs, ws, 8, 10, scale).iter().all(|&v| (v - 2.5).abs() < 1e-6));
        // a ramp in x of the block means comes back as the ramp at the pixel centres
        // (inside the clamped border)
        let ramp: Vec<f32> = (0..hs * ws).map(|i| (i % ws) as f32).collect();
        let up = upsample_bilinear(&ramp, 1, hs, ws, 8, 10, scale);
        for x in 1..9 {
            let want = ((x as f32 + 0.5) / 2.0 - 0.5).clamp(0.0, 4.0);
            assert!((up[3 * 10 + x] - want).abs() < 1e-6, "{x}: {}", up[3 * 10 + x]);
        }
    }
}
