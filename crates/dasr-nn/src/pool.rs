//! 2x2 max-pooling with stride 2 (the encoder units' downsampling).

use rayon::prelude::*;

use dfdx::prelude::*;

use crate::error::{NnError, Result};
use crate::feature_map::{unary_op, FeatureMap};

/// Forward kernel: `out[i][c][y][x] = max` of the 2x2 block; `arg` gets the block index
/// (0..4, row-major, first maximum wins) for the backward pass. `h` and `w` must be even.
pub fn max_pool2x2_forward(x: &[f32], planes: usize, h: usize, w: usize, out: &mut [f32], arg: &mut [u8]) {
    let (ho, wo) = (h / 2, w / 2);
    assert_eq!(x.len(), planes * h * w);
    assert_eq!(out.len(), planes * ho * wo);
    assert_eq!(arg.len(), out.len());
    if out.is_empty() {
        return;
    }
    out.par_chunks_mut(ho * wo).zip(arg.par_chunks_mut(ho * wo)).enumerate().for_each(|(p, (o, a))| {
        let src = &x[p * h * w..(p + 1) * h * w];
        for y in 0..ho {
            let r0 = &src[2 * y * w..][..w];
            let r1 = &src[(2 * y + 1) * w..][..w];
            for xx in 0..wo {
                let c = [r0[2 * xx], r0[2 * xx + 1], r1[2 * xx], r1[2 * xx + 1]];
                let mut best = 0u8;
                for (i, &v) in c.iter().enumerate().skip(1) {
                    // NaN propagates: a NaN never compares greater, so pick it explicitly.
                    if v > c[best as usize] || (v.is_nan() && !c[best as usize].is_nan()) {
                        best = i as u8;
                    }
                }
                o[y * wo + xx] = c[best as usize];
                a[y * wo + xx] = best;
            }
        }
    });
}

/// Backward kernel: adds `dy` to the argmax position of each block.
pub fn max_pool2x2_backward(dy: &[f32], arg: &[u8], planes: usize, h: usize, w: usize, dx: &mut [f32]) {
    let (ho, wo) = (h / 2, w / 2);
    assert_eq!(dx.len(), planes * h * w);
    if dx.is_empty() {
        return;
    }
    dx.par_chunks_mut(h * w).enumerate().for_each(|(p, d)| {
        let g = &dy[p * ho * wo..(p + 1) * ho * wo];
        let a = &arg[p * ho * wo..(p + 1) * ho * wo];
        for y in 0..ho {
            for xx in 0..wo {
                let k = a[y * wo + xx] as usize;
                d[(2 * y + k / 2) * w + 2 * xx + k % 2] += g[y * wo + xx];
            }
        }
    });
}

/// 2x2 max-pooling of a feature map with even height and width.
pub fn max_pool2x2<T: Tape<f32, Cpu>>(x: FeatureMap<T>) -> Result<FeatureMap<T>> {
    let [n, c, h, w] = x.shape;
    if h % 2 != 0 || w % 2 != 0 {
        return Err(NnError::shape("max_pool2x2 input", "N x C x even H x even W", &x.shape));
    }
    let (data, _, grad, tape) = x.into_parts();
    let mut out = vec![0.0; n * c * (h / 2) * (w / 2)];
    let mut arg = vec![0u8; out.len()];
    max_pool2x2_forward(&data, n * c, h, w, &mut out, &mut arg);
    drop(data);
    let wants = grad.is_some();
    Ok(unary_op(grad, tape, out, [n, c, h / 2, w / 2], wants, move |dy, dx| {
        if let Some(dx) = dx {
            dx.accumulate(n * c * h * w, |d| max_pool2x2_backward(dy, &arg, n * c, h, w, d));
        }
    }))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::feature_map::testing::*;

    fn reference(x: &[f64], [n, c, h, w]: [usize; 4]) -> Vec<f64> {
        let mut o = Vec::new();
        for p in 0..n * c {
            for y in 0..h / 2 {
                for xx in 0..w / 2 {
                    let at = |dy: usize, dx: usize| x[p * h * w + (2 * y + dy) * w + 2 * xx + dx];
                    o.push(at(0, 0).max(at(0, 1)).max(at(1, 0)).max(at(1, 1)));
                }
            }
        }
        o
    }

    #[test]
    fn forward_and_backward_match_reference() {
        let shape = [2, 3, 4, 6];
        let x = values(2 * 3 * 4 * 6, 1);
        let r = |i: usize| ((i * 37) % 11) as f32 - 5.0;
        let (y, ys, dx) = grad_through(x.clone(), shape, r, |f| max_pool2x2(f).unwrap());
        assert_eq!(ys, [2, 3, 2, 3]);
        let x64: Vec<f64> = x.iter().map(|&v| v as f64).collect();
        assert_close(&y, &reference(&x64, shape), 0.0, "y");
        let r64: Vec<f64> = (0..y.len()).map(|i| r(i) as f64).collect();
        assert_close(&dx, &fd_grad(&x, &r64, |v| reference(v, shape)), 1e-6, "dx");
    }

    #[test]
    fn odd_sizes_are_an_error() {
        let f = FeatureMap::from_vec(vec![0.0; 15], [1, 1, 3, 5], NoneTape).unwrap();
        assert!(matches!(max_pool2x2(f), Err(NnError::Shape { .. })));
    }
}
