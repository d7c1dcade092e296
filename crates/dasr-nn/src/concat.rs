//! Channel concatenation (the skip connections into the decoder units).

use rayon::prelude::*;

use dfdx::prelude::*;

use crate::error::{NnError, Result};
use crate::feature_map::{unary_op, FeatureMap};

/// Forward kernel: per image, the `ca` planes of `a` then the `cb` planes of `b`.
pub fn concat_channels_forward(a: &[f32], ca: usize, b: &[f32], cb: usize, n: usize, hw: usize, out: &mut [f32]) {
    assert_eq!(a.len(), n * ca * hw);
    assert_eq!(b.len(), n * cb * hw);
    assert_eq!(out.len(), n * (ca + cb) * hw);
    if out.is_empty() {
        return;
    }
    out.par_chunks_mut(hw).enumerate().for_each(|(p, o)| {
        let (i, c) = (p / (ca + cb), p % (ca + cb));
        if c < ca {
            o.copy_from_slice(&a[(i * ca + c) * hw..][..hw]);
        } else {
            o.copy_from_slice(&b[(i * cb + c - ca) * hw..][..hw]);
        }
    });
}

/// Backward kernel: adds the first `ca` planes of each image of `dy` to `da` (and the rest to `db`).
pub fn concat_channels_backward(
    dy: &[f32],
    ca: usize,
    cb: usize,
    n: usize,
    hw: usize,
    da: Option<&mut [f32]>,
    db: Option<&mut [f32]>,
) {
    assert_eq!(dy.len(), n * (ca + cb) * hw);
    let add = |d: &mut [f32], c0: usize, cc: usize| {
        if hw == 0 {
            return;
        }
        d.par_chunks_mut(hw).enumerate().for_each(|(p, dp)| {
            let (i, c) = (p / cc, p % cc);
            let g = &dy[(i * (ca + cb) + c0 + c) * hw..][..hw];
            for (x, y) in dp.iter_mut().zip(g) {
                *x += y;
            }
        });
    };
    if let Some(da) = da {
        add(da, 0, ca);
    }
    if let Some(db) = db {
        add(db, ca, cb);
    }
}

/// Concatenates `a` (which carries the tape) and `b` (a [`FeatureMap::branch`] of an
/// earlier activation, typically an encoder output) along channels.
pub fn concat_channels<T: Tape<f32, Cpu>, U>(a: FeatureMap<T>, b: &FeatureMap<U>) -> Result<FeatureMap<T>> {
    let [n, ca, h, w] = a.shape;
    let [nb, cb, hb, wb] = b.shape;
    if (nb, hb, wb) != (n, h, w) {
        return Err(NnError::shape("concat_channels second input", format!("{n} x C x {h} x {w}"), &b.shape));
    }
    let (adata, _, agrad, tape) = a.into_parts();
    let mut out = vec![0.0; n * (ca + cb) * h * w];
    concat_channels_forward(&adata, ca, &b.data, cb, n, h * w, &mut out);
    drop(adata);
    let bgrad = b.grad.clone();
    let wants = agrad.is_some() || bgrad.is_some();
    Ok(unary_op(agrad, tape, out, [n, ca + cb, h, w], wants, move |dy, da| {
        let hw = h * w;
        if let Some(da) = da {
            da.accumulate(n * ca * hw, |d| concat_channels_backward(dy, ca, cb, n, hw, Some(d), None));
        }
        if let Some(db) = bgrad {
            db.accumulate(n * cb * hw, |d| concat_channels_backward(dy, ca, cb, n, hw, None, Some(d)));
        }
    }))
}

/// Concatenates `a` and `b` along channels when both carry taped histories of their own
/// (the denoiser input of stages 2 and 3: the rendered buffers and the sample-count
/// channel): the tapes are merged and each input's gradient goes to its cell.
pub fn concat_taped<T: Tape<f32, Cpu>>(a: FeatureMap<T>, b: FeatureMap<T>) -> Result<FeatureMap<T>> {
    let [n, ca, h, w] = a.shape;
    let [nb, cb, hb, wb] = b.shape;
    if (nb, hb, wb) != (n, h, w) {
        return Err(NnError::shape("concat_taped second input", format!("{n} x C x {h} x {w}"), &b.shape));
    }
    let (adata, _, agrad, atape) = a.into_parts();
    let (bdata, _, bgrad, btape) = b.into_parts();
    let mut out = vec![0.0; n * (ca + cb) * h * w];
    concat_channels_forward(&adata, ca, &bdata, cb, n, h * w, &mut out);
    drop((adata, bdata));
    let wants = agrad.is_some() || bgrad.is_some();
    Ok(unary_op(agrad, atape.merge(btape), out, [n, ca + cb, h, w], wants, move |dy, da| {
        let hw = h * w;
        if let Some(da) = da {
            da.accumulate(n * ca * hw, |d| concat_channels_backward(dy, ca, cb, n, hw, Some(d), None));
        }
        if let Some(db) = bgrad {
            db.accumulate(n * cb * hw, |d| concat_channels_backward(dy, ca, cb, n, hw, None, Some(d)));
        }
    }))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::feature_map::testing::*;

    #[test]
    fn forward_and_backward_match_reference() {
        // a = x (3 channels, carries the tape); b = a fixed second map with 2 channels
        // whose gradient is checked through its cell.
        let (n, h, w) = (2, 3, 4);
        let x = values(n * 3 * h * w, 3);
        let bv = values(n * 2 * h * w, 4);
        let b = FeatureMap::from_vec(bv.clone(), [n, 2, h, w], OwnedTape::<f32, Cpu>::default()).unwrap();
        let bb = b.branch();
        let r = |i: usize| ((i * 5) % 9) as f32 - 4.0;
        let (y, ys, dx) = grad_through(x.clone(), [n, 3, h, w], r, |f| concat_channels(f, &bb).unwrap());
        assert_eq!(ys, [n, 5, h, w]);
        let reference = |a: &[f64], b: &[f64]| -> Vec<f64> {
            let hw = h * w;
            (0..n)
                .flat_map(|i| {
                    a[i * 3 * hw..(i + 1) * 3 * hw]
                        .iter()
                        .chain(&b[i * 2 * hw..(i + 1) * 2 * hw])
                        .copied()
                        .collect::<Vec<_>>()
                })
                .collect()
        };
        let b64: Vec<f64> = bv.iter().map(|&v| v as f64).collect();
        let x64: Vec<f64> = x.iter().map(|&v| v as f64).collect();
        assert_close(&y, &reference(&x64, &b64), 0.0, "y");
        let r64: Vec<f64> = (0..y.len()).map(|i| r(i) as f64).collect();
        assert_close(&dx, &fd_grad(&x, &r64, |v| reference(v, &b64)), 1e-6, "da");
        let db = b.grad.as_ref().unwrap().take();
        assert_close(&db, &fd_grad(&bv, &r64, |v| reference(&x64, v)), 1e-6, "db");
    }

    #[test]
    fn mismatched_sizes_are_an_error() {
        let a = FeatureMap::from_vec(vec![0.0; 4], [1, 1, 2, 2], NoneTape).unwrap();
        let b = FeatureMap::from_vec(vec![0.0; 6], [1, 1, 2, 3], NoneTape).unwrap();
        assert!(matches!(concat_channels(a, &b), Err(NnError::Shape { .. })));
    }
}
