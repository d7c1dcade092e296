//! Direct 3x3 convolution forward with bfloat16 products and f32 sums (AVX-512 BF16's
//! `vdpbf16ps`): the inference kernel of [`crate::inference::Precision::Bf16`].
//!
//! Inputs and weights are rounded to bfloat16 (nearest, ties to even); each instruction
//! multiplies 16 pixels by two input channels at once and adds both products to f32
//! accumulators, twice the multiply-adds of an f32 FMA. The layout follows the f32 direct
//! kernel (`conv_direct`): a work item pads `ROWS + 2` input rows into a per-thread buffer,
//! here as *channel pairs* (one `u32` per pixel holding channels `2k` and `2k + 1`, a zero
//! channel after an odd last one), and a tile is 6 output channels x up to 64 pixels of one
//! row. Every output value is computed by one tile in a fixed order of (pair, ky, kx), so
//! the result does not depend on the thread count. `DASR_NO_BF16` turns the kernel off.

#![allow(unsafe_code)]

use rayon::prelude::*;

use crate::conv::{ConvShape, Nonlinearity};
use crate::conv_direct::{channel_row, Part};
use crate::parallel::SharedMut;

/// Output channels per tile.
const COB: usize = 6;
/// Pixels per tile: 4 vectors of 16.
const TILE: usize = 64;
/// Extra zeros after the padded input so the last tile's full-width loads stay in bounds.
const SLACK: usize = 64;
/// Output rows per work item.
const ROWS: usize = 4;

/// Whether this CPU runs the kernel (AVX-512F and AVX-512 BF16, `DASR_NO_BF16` unset).
pub(crate) fn available() -> bool {
    static A: std::sync::OnceLock<bool> = std::sync::OnceLock::new();
    *A.get_or_init(|| {
        #[cfg(target_arch = "x86_64")]
        {
            std::arch::is_x86_feature_detected!("avx512f")
                && std::arch::is_x86_feature_detected!("avx512bf16")
                && std::env::var_os("DASR_NO_BF16").is_none()
        }
        #[cfg(not(target_arch = "x86_64"))]
        {
            false
        }
    })
}

/// Whether the kernel runs this shape (rows of at least 8 pixels, as the f32 direct kernel).
pub(crate) fn use_for(s: &ConvShape) -> bool {
    s.cin > 0 && s.w >= 8 && available()
}

/// f32 to bfloat16, round to nearest even (a NaN stays a quiet NaN).
#[inline]
pub(crate) fn bf16_bits(v: f32) -> u16 {
    let b = v.to_bits();
    if v.is_nan() {
        return ((b >> 16) | 0x40) as u16;
    }
    ((b + 0x7fff + ((b >> 16) & 1)) >> 16) as u16
}

/// The f32 value of a bfloat16.
#[cfg(test)]
pub(crate) fn bf16_value(b: u16) -> f32 {
    f32::from_bits((b as u32) << 16)
}

/// Weights `[cout][cin][9]` as bfloat16 channel pairs, `[cout / 6 blocks][cin / 2 pairs][9][6]`,
/// zero-filled.
#[derive(Clone, Debug)]
pub(crate) struct PackedWeights {
    pairs: usize,
    cout: usize,
    data: Vec<u32>,
}

/// Packs `[cout][cin][9]` f32 weights for [`forward`].
pub(crate) fn pack(w: &[f32], cin: usize, cout: usize) -> PackedWeights {
    let pairs = cin.div_ceil(2);
    let blocks = cout.div_ceil(COB);
    let mut data = vec![0u32; blocks * pairs * 9 * COB];
    for co in 0..cout {
        let (b, c) = (co / COB, co % COB);
        for ci in 0..cin {
            for t in 0..9 {
                let v = bf16_bits(w[(co * cin + ci) * 9 + t]) as u32;
                let slot = &mut data[((b * pairs + ci / 2) * 9 + t) * COB + c];
                *slot |= if ci % 2 == 0 { v } else { v << 16 };
            }
        }
    }
    PackedWeights { pairs, cout, data }
}

/// Copies input rows `y0 - 1 .. y0 + rows + 1` of the `cin` channels of image `img` of
/// `parts` (`h x w`) into `buf` as zero-padded rows of `w + 2` channel pairs, pair plane
/// after pair plane, then `SLACK` zeros.
#[allow(clippy::too_many_arguments)]
fn pad_rows(parts: &[Part], img: usize, cin: usize, h: usize, w: usize, y0: usize, rows: usize, buf: &mut Vec<u32>) {
    let wp = w + 2;
    let rp = rows + 2;
    let pairs = cin.div_ceil(2);
    let len = pairs * rp * wp;
    if buf.len() < len + SLACK {
        buf.resize(len + SLACK, 0);
    }
    buf[len..len + SLACK].fill(0);
    let (mut t0, mut t1) = (Vec::new(), Vec::new());
    for k in 0..pairs {
        for r in 0..rp {
            let dst = &mut buf[(k * rp + r) * wp..][..wp];
            let sy = y0 as isize + r as isize - 1;
            if sy < 0 || sy as usize >= h {
                dst.fill(0);
                continue;
            }
            let sy = sy as usize;
            let lo = channel_row(parts, img, 2 * k, sy, h, w, &mut t0);
            dst[0] = 0;
            dst[w + 1] = 0;
            if 2 * k + 1 < cin {
                let hi = channel_row(parts, img, 2 * k + 1, sy, h, w, &mut t1);
                for ((d, &a), &b) in dst[1..=w].iter_mut().zip(lo).zip(hi) {
                    *d = bf16_bits(a) as u32 | (bf16_bits(b) as u32) << 16;
                }
            } else {
                for (d, &a) in dst[1..=w].iter_mut().zip(lo) {
                    *d = bf16_bits(a) as u32;
                }
            }
        }
    }
}

#[cfg(target_arch = "x86_64")]
mod kernel {
    use super::COB;
    use crate::conv::Nonlinearity;
    use std::arch::x86_64::*;

    /// One tile: `NV` vectors of 16 pixels (the last masked by `tail`) x 6 output channels.
    ///
    /// # Safety
    /// AVX-512F and AVX-512 BF16 must be available. `src` points at padded pairs (pair plane
    /// 0, row y, column x0) and `src + k * plane + ky * row + kx + 16 * NV` must be readable
    /// for all k < pairs, ky, kx < 3. `wts` holds `pairs * 9 * 6` values. For each
    /// c < `valid`, `out[c]` must be writable for the pixels selected by the masks.
    #[target_feature(enable = "avx512f,avx512bf16")]
    #[allow(clippy::too_many_arguments, clippy::needless_range_loop)]
    pub(super) unsafe fn tile<const NV: usize>(
        src: *const u32,
        plane: usize,
        row: usize,
        pairs: usize,
        wts: *const u32,
        bias: &[f32; COB],
        out: &[*mut f32; COB],
        valid: usize,
        tail: u16,
        act: Nonlinearity,
    ) {
        let mut acc = [[_mm512_setzero_ps(); NV]; COB];
        for k in 0..pairs {
            let base = src.add(k * plane);
            let wb = wts.add(k * 9 * COB);
            for ky in 0..3 {
                for kx in 0..3 {
                    let s = base.add(ky * row + kx);
                    let mut xs = [_mm512_setzero_si512(); NV];
                    for (v, x) in xs.iter_mut().enumerate() {
                        *x = _mm512_loadu_si512(s.add(16 * v) as *const _);
                    }
                    let wv = wb.add((ky * 3 + kx) * COB);
                    for (c, a) in acc.iter_mut().enumerate() {
                        let b: __m512bh = std::mem::transmute(_mm512_set1_epi32(*wv.add(c) as i32));
                        for v in 0..NV {
                            a[v] = _mm512_dpbf16_ps(a[v], std::mem::transmute::<__m512i, __m512bh>(xs[v]), b);
                        }
                    }
                }
            }
        }
        crate::conv_direct::kernel::store_tile(&acc, bias, out, valid, tail, act, false);
    }
}

/// `out = act(conv(x, weight) + bias)` with bfloat16 products; requires [`use_for`]`(s)`.
/// `x`: `n * cin * h * w`, `out`: `n * cout * h * w`, `w` packed by [`pack`] for this
/// shape's channels.
#[cfg(test)]
pub(crate) fn forward(x: &[f32], s: ConvShape, w: &PackedWeights, bias: &[f32], act: Nonlinearity, out: &mut [f32]) {
    assert_eq!(x.len(), s.n * s.cin * s.h * s.w);
    forward_parts(&[Part { data: x, channels: s.cin, upsampled: false }], s, w, bias, act, out)
}

/// [`forward`] of the concatenated `parts` (their channels adding up to `s.cin`).
pub(crate) fn forward_parts(
    parts: &[Part],
    s: ConvShape,
    w: &PackedWeights,
    bias: &[f32],
    act: Nonlinearity,
    out: &mut [f32],
) {
    assert!(use_for(&s), "the bf16 kernel cannot run {s:?} here");
    assert_eq!(parts.iter().map(|p| p.channels).sum::<usize>(), s.cin);
    assert_eq!(out.len(), s.n * s.cout * s.h * s.w);
    assert_eq!((w.pairs, w.cout), (s.cin.div_ceil(2), s.cout));
    assert_eq!(bias.len(), s.cout);
    #[cfg(target_arch = "x86_64")]
    {
        let (h, wd) = (s.h, s.w);
        let wp = wd + 2;
        let blocks = s.cout.div_ceil(COB);
        let bands = h.div_ceil(ROWS);
        let out_ptr = SharedMut(out.as_mut_ptr());
        (0..s.n * bands).into_par_iter().for_each_init(Vec::new, |buf, item| {
            let (img, y0) = (item / bands, (item % bands) * ROWS);
            let rows = (h - y0).min(ROWS);
            pad_rows(parts, img, s.cin, h, wd, y0, rows, buf);
            let plane = (rows + 2) * wp;
            for y in y0..y0 + rows {
                let mut x0 = 0;
                while x0 < wd {
                    let len = (wd - x0).min(TILE);
                    let nv = len.div_ceil(16);
                    let rem = len - 16 * (nv - 1);
                    let tail: u16 = if rem == 16 { 0xffff } else { (1u16 << rem) - 1 };
                    for b in 0..blocks {
                        let valid = (s.cout - b * COB).min(COB);
                        let mut bs = [0.0f32; COB];
                        let mut outs = [std::ptr::null_mut(); COB];
                        for c in 0..valid {
                            let co = b * COB + c;
                            bs[c] = bias[co];
                            // SAFETY: in-bounds offset of `out` (co < cout, y < h, x0 < w).
                            outs[c] = unsafe { out_ptr.ptr().add(((img * s.cout + co) * h + y) * wd + x0) };
                        }
                        // SAFETY: `use_for` checked AVX-512F + BF16. The source is padded
                        // row y - y0 (input row y - 1), column x0 of pair plane 0 of `buf`;
                        // the kernel reads up to pair plane pairs - 1, row + 2, column
                        // x0 + 2 + 64, inside `buf` thanks to SLACK. Weights hold
                        // pairs * 9 * 6 values per block. Each item writes only its own rows
                        // of image img, and the masks keep stores within the row.
                        unsafe {
                            let src = buf.as_ptr().add((y - y0) * wp + x0);
                            let wb = w.data.as_ptr().add(b * w.pairs * 9 * COB);
                            let p = w.pairs;
                            match nv {
                                1 => kernel::tile::<1>(src, plane, wp, p, wb, &bs, &outs, valid, tail, act),
                                2 => kernel::tile::<2>(src, plane, wp, p, wb, &bs, &outs, valid, tail, act),
                                3 => kernel::tile::<3>(src, plane, wp, p, wb, &bs, &outs, valid, tail, act),
                                _ => kernel::tile::<4>(src, plane, wp, p, wb, &bs, &outs, valid, tail, act),
                            }
                        }
                    }
                    x0 += len;
                }
            }
        });
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        let _ = (parts, w, bias, act, out);
        unreachable!("the bf16 kernel needs x86_64");
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::conv::reference_conv3x3;
    use crate::feature_map::testing::values;

    #[test]
    fn rounding_is_to_nearest_even() {
        assert_eq!(bf16_bits(1.0), 0x3f80);
        // 1 + 2^-8 lies halfway between 1 and 1 + 2^-7: ties to the even 1
        assert_eq!(bf16_value(bf16_bits(1.0 + 1.0 / 256.0)), 1.0);
        assert_eq!(bf16_value(bf16_bits(1.0 + 3.0 / 256.0)), 1.0 + 4.0 / 256.0);
        assert_eq!(bf16_value(bf16_bits(-2.5)), -2.5);
        assert!(bf16_value(bf16_bits(f32::NAN)).is_nan());
        assert_eq!(bf16_value(bf16_bits(f32::INFINITY)), f32::INFINITY);
    }

    /// Against the f64 reference of the bf16-rounded inputs and weights: only the f32 sums
    /// differ, so the error is that of summation (relative 1e-5 of the sum of magnitudes).
    #[test]
    fn matches_the_reference_of_rounded_values() {
        if !available() {
            eprintln!("skipped: no AVX-512 BF16 on this CPU");
            return;
        }
        for (n, cin, cout, h, w, act) in [
            (1, 12, 16, 9, 70, Nonlinearity::LeakyRelu(0.01)),
            (2, 5, 7, 4, 8, Nonlinearity::Relu),
            (1, 40, 26, 16, 16, Nonlinearity::Identity),
            (1, 1, 3, 3, 17, Nonlinearity::Identity),
        ] {
            let s = ConvShape { n, cin, cout, h, w };
            let x = values(n * cin * h * w, 3);
            let wt = values(cout * cin * 9, 4);
            let b = values(cout, 5);
            let round = |v: &[f32]| v.iter().map(|&v| bf16_value(bf16_bits(v)) as f64).collect::<Vec<f64>>();
            let b64: Vec<f64> = b.iter().map(|&v| v as f64).collect();
            let want = reference_conv3x3(&round(&x), s, &round(&wt), &b64, act);
            let abs: Vec<f64> = reference_conv3x3(
                &round(&x).iter().map(|v| v.abs()).collect::<Vec<_>>(),
                s,
                &round(&wt).iter().map(|v| v.abs()).collect::<Vec<_>>(),
                &b64.iter().map(|v| v.abs()).collect::<Vec<_>>(),
                Nonlinearity::Identity,
            );
            let mut out = vec![f32::NAN; n * cout * h * w];
            forward(&x, s, &pack(&wt, cin, cout), &b, act, &mut out);
            for (i, ((&o, &r), &a)) in out.iter().zip(&want).zip(&abs).enumerate() {
                assert!((o as f64 - r).abs() <= 1e-5 * a + 1e-7, "{s:?} {act:?} value {i}: {o} vs {r}");
            }
        }
    }

    #[test]
    fn bit_identical_on_one_and_two_threads() {
        if !available() {
            return;
        }
        let s = ConvShape { n: 1, cin: 16, cout: 16, h: 37, w: 75 };
        let x = values(16 * 37 * 75, 8);
        let wt = pack(&values(16 * 16 * 9, 9), 16, 16);
        let b = values(16, 10);
        let run = |threads: usize| {
            let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
            let mut out = vec![0.0; 16 * 37 * 75];
            pool.install(|| forward(&x, s, &wt, &b, Nonlinearity::Relu, &mut out));
            out
        };
        assert_eq!(run(1), run(2));
    }
}
