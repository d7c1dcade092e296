//! 2x nearest-neighbour upsampling (the decoder units' first step).

use rayon::prelude::*;

use dfdx::prelude::*;

use crate::error::Result;
use crate::feature_map::{unary_op, FeatureMap};

/// Forward kernel: `out[y][x] = x[y / 2][x / 2]` on each of `planes` planes of `h x w`.
pub fn upsample2x_forward(x: &[f32], planes: usize, h: usize, w: usize, out: &mut [f32]) {
    assert_eq!(x.len(), planes * h * w);
    assert_eq!(out.len(), planes * 4 * h * w);
    if out.is_empty() {
        return;
    }
    out.par_chunks_mut(4 * h * w).enumerate().for_each(|(p, o)| {
        let src = &x[p * h * w..(p + 1) * h * w];
        for y in 0..h {
            let s = &src[y * w..][..w];
            let (r0, r1) = o[2 * y * 2 * w..(2 * y + 2) * 2 * w].split_at_mut(2 * w);
            for (xx, &v) in s.iter().enumerate() {
                r0[2 * xx] = v;
                r0[2 * xx + 1] = v;
            }
            r1.copy_from_slice(r0);
        }
    });
}

/// Backward kernel: `dx[y][x] += sum of the 2x2 block of dy`.
pub fn upsample2x_backward(dy: &[f32], planes: usize, h: usize, w: usize, dx: &mut [f32]) {
    assert_eq!(dx.len(), planes * h * w);
    if dx.is_empty() {
        return;
    }
    dx.par_chunks_mut(h * w).enumerate().for_each(|(p, d)| {
        let g = &dy[p * 4 * h * w..(p + 1) * 4 * h * w];
        for y in 0..h {
            let r0 = &g[2 * y * 2 * w..][..2 * w];
            let r1 = &g[(2 * y + 1) * 2 * w..][..2 * w];
            for xx in 0..w {
                d[y * w + xx] += (r0[2 * xx] + r0[2 * xx + 1]) + (r1[2 * xx] + r1[2 * xx + 1]);
            }
        }
    });
}

/// Doubles height and width by repeating each value in a 2x2 block.
pub fn upsample2x<T: Tape<f32, Cpu>>(x: FeatureMap<T>) -> Result<FeatureMap<T>> {
    let [n, c, h, w] = x.shape;
    let (data, _, grad, tape) = x.into_parts();
    let mut out = vec![0.0; n * c * 4 * h * w];
    upsample2x_forward(&data, n * c, h, w, &mut out);
    drop(data);
    let wants = grad.is_some();
    Ok(unary_op(grad, tape, out, [n, c, 2 * h, 2 * w], wants, move |dy, dx| {
        if let Some(dx) = dx {
            dx.accumulate(n * c * h * w, |d| upsample2x_backward(dy, n * c, h, w, d));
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
            for y in 0..2 * h {
                for xx in 0..2 * w {
                    o.push(x[p * h * w + (y / 2) * w + xx / 2]);
                }
            }
        }
        o
    }

    #[test]
    fn forward_and_backward_match_reference() {
        let shape = [2, 2, 3, 5];
        let x = values(60, 2);
        let r = |i: usize| ((i * 13) % 7) as f32 - 3.0;
        let (y, ys, dx) = grad_through(x.clone(), shape, r, |f| upsample2x(f).unwrap());
        assert_eq!(ys, [2, 2, 6, 10]);
        let x64: Vec<f64> = x.iter().map(|&v| v as f64).collect();
        assert_close(&y, &reference(&x64, shape), 0.0, "y");
        let r64: Vec<f64> = (0..y.len()).map(|i| r(i) as f64).collect();
        assert_close(&dx, &fd_grad(&x, &r64, |v| reference(v, shape)), 1e-6, "dx");
    }
}
