//! Zero padding to a multiple of 32 and cropping back, so the U-Net accepts any image size.

use rayon::prelude::*;

use dfdx::prelude::*;

use crate::error::{NnError, Result};
use crate::feature_map::{unary_op, FeatureMap};

/// Copies (or, with `add`, adds) the common top-left window of each of `planes` planes of
/// `sh x sw` into planes of `dh x dw`.
#[allow(clippy::too_many_arguments)]
pub(crate) fn copy_window(
    src: &[f32],
    sh: usize,
    sw: usize,
    dst: &mut [f32],
    dh: usize,
    dw: usize,
    planes: usize,
    add: bool,
) {
    // Copies the common top-left (min h) x (min w) window of each plane.
    let (h, w) = (sh.min(dh), sw.min(dw));
    if planes == 0 || dh * dw == 0 {
        return;
    }
    dst.par_chunks_mut(dh * dw).enumerate().for_each(|(p, d)| {
        let s = &src[p * sh * sw..];
        for y in 0..h {
            let (dr, sr) = (&mut d[y * dw..y * dw + w], &s[y * sw..y * sw + w]);
            if add {
                for (a, b) in dr.iter_mut().zip(sr) {
                    *a += b;
                }
            } else {
                dr.copy_from_slice(sr);
            }
        }
    });
}

/// Pads height and width with zeros at the bottom and right to `(ph, pw)`.
pub fn pad_to<T: Tape<f32, Cpu>>(x: FeatureMap<T>, ph: usize, pw: usize) -> Result<FeatureMap<T>> {
    let [n, c, h, w] = x.shape;
    if ph < h || pw < w {
        return Err(NnError::shape("pad_to input", format!("H <= {ph}, W <= {pw}"), &x.shape));
    }
    if (ph, pw) == (h, w) {
        return Ok(x);
    }
    let (data, _, grad, tape) = x.into_parts();
    let mut out = vec![0.0; n * c * ph * pw];
    copy_window(&data, h, w, &mut out, ph, pw, n * c, false);
    let wants = grad.is_some();
    Ok(unary_op(grad, tape, out, [n, c, ph, pw], wants, move |dy, dx| {
        if let Some(dx) = dx {
            dx.accumulate(n * c * h * w, |d| copy_window(dy, ph, pw, d, h, w, n * c, true));
        }
    }))
}

/// Crops to the top-left `(h, w)` window.
pub fn crop_to<T: Tape<f32, Cpu>>(x: FeatureMap<T>, h: usize, w: usize) -> Result<FeatureMap<T>> {
    let [n, c, sh, sw] = x.shape;
    if h > sh || w > sw {
        return Err(NnError::shape("crop_to input", format!("H >= {h}, W >= {w}"), &x.shape));
    }
    if (sh, sw) == (h, w) {
        return Ok(x);
    }
    let (data, _, grad, tape) = x.into_parts();
    let mut out = vec![0.0; n * c * h * w];
    copy_window(&data, sh, sw, &mut out, h, w, n * c, false);
    let wants = grad.is_some();
    Ok(unary_op(grad, tape, out, [n, c, h, w], wants, move |dy, dx| {
        if let Some(dx) = dx {
            dx.accumulate(n * c * sh * sw, |d| copy_window(dy, h, w, d, sh, sw, n * c, true));
        }
    }))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::feature_map::testing::*;

    #[test]
    fn pad_then_crop_is_identity_with_identity_gradient() {
        let shape = [2, 2, 3, 5];
        let x = values(60, 5);
        let r = |i: usize| (i % 7) as f32;
        let (y, ys, dx) = grad_through(x.clone(), shape, r, |f| crop_to(pad_to(f, 32, 32).unwrap(), 3, 5).unwrap());
        assert_eq!(ys, shape);
        assert_eq!(y, x);
        let expect: Vec<f32> = (0..60).map(r).collect();
        assert_eq!(dx, expect);
    }
}
