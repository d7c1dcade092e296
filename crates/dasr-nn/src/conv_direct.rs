//! Direct 3x3 convolution (AVX-512 or AVX2 + FMA): the hot kernel of the forward pass, of
//! the input gradient and of the weight gradient. No im2col: the input is copied once into a
//! zero-padded buffer and the micro-kernel reads shifted rows of it directly. A forward tile
//! is 6 output channels x up to 64 (AVX-512) or 16 (AVX2) pixels of one output row (24 or
//! 12 accumulators in vector registers); each of the `9 * cin` steps loads up to 4 (2) input
//! vectors and broadcasts 6 weights.
//!
//! Every output value is computed by one tile in a fixed order of (ci, ky, kx), so the
//! result does not depend on the thread count (it does depend on the instruction set: the
//! AVX-512 and AVX2 kernels sum in different orders). The safe reference is the im2col +
//! gemm path in `conv_gemm.rs` (and `reference_conv3x3`); the tests compare all of them.
//! `DASR_NO_AVX512` and `DASR_NO_AVX2` turn a kernel off (AVX2 off also means AVX-512 off).

#![allow(unsafe_code)]

use rayon::prelude::*;

use crate::conv::{ConvShape, Nonlinearity};
use crate::parallel::SharedMut;

/// Output channels per tile.
const COB: usize = 6;
/// Extra zeros after the padded input so the last tile's full-width loads stay in bounds.
const SLACK: usize = 64;

/// The vector instruction set of a direct kernel.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Isa {
    /// AVX-512F: 16 floats per vector, masked tails.
    Avx512,
    /// AVX2 with FMA: 8 floats per vector.
    Avx2,
}

impl Isa {
    /// Pixels per forward tile: 4 vectors of 16, or 2 of 8.
    fn tile_pixels(self) -> usize {
        match self {
            Isa::Avx512 => 64,
            Isa::Avx2 => 16,
        }
    }
}

/// Whether this CPU can run a direct kernel.
pub(crate) fn available() -> bool {
    isa().is_some()
}

/// The direct kernels this CPU supports, best first (the tests run each).
pub(crate) fn supported() -> Vec<Isa> {
    let mut v = Vec::new();
    #[cfg(target_arch = "x86_64")]
    {
        let avx2 = std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma");
        if avx2 && std::env::var_os("DASR_NO_AVX2").is_none() {
            if std::arch::is_x86_feature_detected!("avx512f") && std::env::var_os("DASR_NO_AVX512").is_none() {
                v.push(Isa::Avx512);
            }
            v.push(Isa::Avx2);
        }
    }
    v
}

/// The best direct kernel of this CPU, if any.
pub(crate) fn isa() -> Option<Isa> {
    static ISA: std::sync::OnceLock<Option<Isa>> = std::sync::OnceLock::new();
    *ISA.get_or_init(|| supported().first().copied())
}

/// Whether the direct kernels are used for this shape: they vectorise along image rows, so
/// rows narrower than 8 pixels go to the im2col + gemm path, which batches pixels across
/// rows.
pub(crate) fn use_for(s: &crate::conv::ConvShape) -> bool {
    s.cin > 0 && s.w >= 8 && available()
}

/// Weights `[cout][cin][9]` repacked as `[cout / 6 blocks][cin][9][6]`, zero-filled.
pub(crate) fn pack_weights(w: &[f32], cin: usize, cout: usize) -> Vec<f32> {
    let blocks = cout.div_ceil(COB);
    let mut p = vec![0.0; blocks * cin * 9 * COB];
    for co in 0..cout {
        let (b, c) = (co / COB, co % COB);
        for ci in 0..cin {
            for t in 0..9 {
                p[((b * cin + ci) * 9 + t) * COB + c] = w[(co * cin + ci) * 9 + t];
            }
        }
    }
    p
}

/// Output rows per work item: the item pads `ROWS + 2` input rows of every channel into a
/// per-thread buffer (reused, so no fresh pages), then runs the tiles of its rows.
const ROWS: usize = 4;

/// One part of a convolution's input channels, which are the parts' channels in order:
/// `channels` planes per image at the convolution's size, or, `upsampled`, at half its size
/// and read through a 2x nearest-neighbour upsampling (a decoder unit's input, without
/// the upsampled and concatenated copy).
#[derive(Clone, Copy, Debug)]
pub(crate) struct Part<'a> {
    /// `n * channels` planes.
    pub data: &'a [f32],
    /// Channels per image.
    pub channels: usize,
    /// Planes are `h/2 x w/2`, upsampled 2x.
    pub upsampled: bool,
}

/// Row `sy` of input channel `ci` of image `img` of the concatenated `parts` (the
/// convolution's size `h x w`): a slice of a part, or `tmp` filled with an upsampled row.
#[allow(clippy::too_many_arguments)]
pub(crate) fn channel_row<'a>(
    parts: &[Part<'a>],
    img: usize,
    ci: usize,
    sy: usize,
    h: usize,
    w: usize,
    tmp: &'a mut Vec<f32>,
) -> &'a [f32] {
    let mut c = ci;
    for p in parts {
        if c < p.channels {
            if !p.upsampled {
                return &p.data[((img * p.channels + c) * h + sy) * w..][..w];
            }
            let (sh, sw) = (h / 2, w / 2);
            let src = &p.data[((img * p.channels + c) * sh + sy / 2) * sw..][..sw];
            tmp.resize(2 * sw, 0.0);
            for (pair, &v) in tmp.chunks_exact_mut(2).zip(src) {
                pair[0] = v;
                pair[1] = v;
            }
            return &tmp[..w];
        }
        c -= p.channels;
    }
    unreachable!("channel {ci} beyond the parts' channels")
}

/// Copies input rows `y0 - 1 .. y0 + rows + 1` of the `cin` channels of image `img` of
/// `parts` (`h x w`) into `buf` as zero-padded rows of `w + 2`, plane after plane, followed
/// by `SLACK` zeros.
#[allow(clippy::too_many_arguments)]
fn pad_rows(parts: &[Part], img: usize, cin: usize, h: usize, w: usize, y0: usize, rows: usize, buf: &mut Vec<f32>) {
    let wp = w + 2;
    let rp = rows + 2;
    let len = cin * rp * wp;
    // Every value of buf[..len] is written below, and the slack is zeroed, so the buffer
    // is only grown (never cleared): no memset of the whole buffer per work item.
    if buf.len() < len + SLACK {
        buf.resize(len + SLACK, 0.0);
    }
    buf[len..len + SLACK].fill(0.0);
    let mut tmp = Vec::new();
    for ci in 0..cin {
        for r in 0..rp {
            let dst = &mut buf[(ci * rp + r) * wp..][..wp];
            let sy = y0 as isize + r as isize - 1;
            if sy >= 0 && (sy as usize) < h {
                dst[0] = 0.0;
                dst[1..=w].copy_from_slice(channel_row(parts, img, ci, sy as usize, h, w, &mut tmp));
                dst[w + 1] = 0.0;
            } else {
                dst.fill(0.0);
            }
        }
    }
}

#[cfg(target_arch = "x86_64")]
pub(crate) mod kernel {
    use super::COB;
    use crate::conv::Nonlinearity;
    use std::arch::x86_64::*;

    /// One tile: `NV` vectors of 16 pixels (the last masked by `tail`) x 6 output channels.
    ///
    /// # Safety
    /// AVX-512F must be available. `src` points at padded input (plane 0, row y, column x0)
    /// and `src + ci * plane + ky * row + kx + 16 * NV` must be readable for all ci < cin,
    /// ky, kx < 3. `wts` holds `cin * 9 * 6` values. For each c < `valid`, `out[c]` must be
    /// writable for the pixels selected by the masks.
    #[target_feature(enable = "avx512f")]
    #[allow(clippy::too_many_arguments, clippy::needless_range_loop)]
    pub(super) unsafe fn tile<const NV: usize>(
        src: *const f32,
        plane: usize,
        row: usize,
        cin: usize,
        wts: *const f32,
        bias: &[f32; COB],
        out: &[*mut f32; COB],
        valid: usize,
        tail: u16,
        act: Nonlinearity,
        accumulate: bool,
    ) {
        let mut acc = [[_mm512_setzero_ps(); NV]; COB];
        for ci in 0..cin {
            let base = src.add(ci * plane);
            let wb = wts.add(ci * 9 * COB);
            for ky in 0..3 {
                for kx in 0..3 {
                    let s = base.add(ky * row + kx);
                    let mut xs = [_mm512_setzero_ps(); NV];
                    for (v, x) in xs.iter_mut().enumerate() {
                        *x = _mm512_loadu_ps(s.add(16 * v));
                    }
                    let wv = wb.add((ky * 3 + kx) * COB);
                    for (c, a) in acc.iter_mut().enumerate() {
                        let b = _mm512_set1_ps(*wv.add(c));
                        for v in 0..NV {
                            a[v] = _mm512_fmadd_ps(xs[v], b, a[v]);
                        }
                    }
                }
            }
        }
        store_tile(&acc, bias, out, valid, tail, act, accumulate);
    }

    /// A tile's epilogue: `act(acc + bias)` (plus what `out` holds, with `accumulate`)
    /// stored to the first `valid` channels, the last vector masked by `tail`. Shared by
    /// the f32 and the bf16 (`conv_bf16`) kernels.
    ///
    /// # Safety
    /// AVX-512F must be available; for each c < `valid`, `out[c]` must be readable (with
    /// `accumulate`) and writable for the pixels selected by the masks.
    #[target_feature(enable = "avx512f")]
    #[inline]
    #[allow(clippy::needless_range_loop)]
    pub(crate) unsafe fn store_tile<const NV: usize>(
        acc: &[[__m512; NV]; COB],
        bias: &[f32; COB],
        out: &[*mut f32; COB],
        valid: usize,
        tail: u16,
        act: Nonlinearity,
        accumulate: bool,
    ) {
        let zero = _mm512_setzero_ps();
        for c in 0..valid {
            let bv = _mm512_set1_ps(bias[c]);
            for v in 0..NV {
                let m: u16 = if v + 1 == NV { tail } else { 0xffff };
                let p = out[c].add(16 * v);
                let mut r = _mm512_add_ps(acc[c][v], bv);
                if accumulate {
                    r = _mm512_add_ps(r, _mm512_maskz_loadu_ps(m, p));
                }
                r = match act {
                    Nonlinearity::Identity => r,
                    Nonlinearity::Relu => _mm512_max_ps(r, zero),
                    Nonlinearity::LeakyRelu(sl) => {
                        let neg = _mm512_cmp_ps_mask::<_CMP_GT_OQ>(r, zero);
                        _mm512_mask_blend_ps(neg, _mm512_mul_ps(r, _mm512_set1_ps(sl)), r)
                    }
                };
                _mm512_mask_storeu_ps(p, m, r);
            }
        }
    }

    /// Weight-gradient tile: for 3 output channels and one input channel, the 27 sums
    /// `sum_{y, x} dy[c][y][x] * xpad[y + ky][x + kx]` over `rows` rows of width `w`,
    /// added to `acc_out[c * 9 + ky * 3 + kx]`.
    ///
    /// # Safety
    /// AVX-512F must be available. `dy[c]` (c < `valid`) points at `rows` rows of `w`
    /// values (stride `w`); `xp` at a padded plane with row stride `row` holding `rows + 2`
    /// rows, readable 16 values past each row's `w + 2` (slack).
    #[target_feature(enable = "avx512f")]
    pub(super) unsafe fn weight_grad_tile(
        dy: &[*const f32; 3],
        valid: usize,
        xp: *const f32,
        row: usize,
        rows: usize,
        w: usize,
        acc_out: &mut [f32; 27],
    ) {
        let mut acc = [[_mm512_setzero_ps(); 9]; 3];
        for y in 0..rows {
            let mut x0 = 0;
            while x0 < w {
                let rem = w - x0;
                let m: u16 = if rem >= 16 { 0xffff } else { (1u16 << rem) - 1 };
                let mut d = [_mm512_setzero_ps(); 3];
                for c in 0..valid {
                    d[c] = _mm512_maskz_loadu_ps(m, dy[c].add(y * w + x0));
                }
                for ky in 0..3 {
                    for kx in 0..3 {
                        let xv = _mm512_maskz_loadu_ps(m, xp.add((y + ky) * row + x0 + kx));
                        for c in 0..3 {
                            acc[c][ky * 3 + kx] = _mm512_fmadd_ps(d[c], xv, acc[c][ky * 3 + kx]);
                        }
                    }
                }
                x0 += 16;
            }
        }
        for c in 0..valid {
            for t in 0..9 {
                acc_out[c * 9 + t] += _mm512_reduce_add_ps(acc[c][t]);
            }
        }
    }

    /// Lanes `0..n` of a 256-bit mask (n <= 8).
    #[target_feature(enable = "avx2")]
    unsafe fn lanes(n: usize) -> __m256i {
        _mm256_cmpgt_epi32(_mm256_set1_epi32(n as i32), _mm256_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7))
    }

    /// The sum of a vector's 8 lanes, in a fixed order.
    #[target_feature(enable = "avx2")]
    unsafe fn hsum(v: __m256) -> f32 {
        let s = _mm_add_ps(_mm256_castps256_ps128(v), _mm256_extractf128_ps::<1>(v));
        let s = _mm_add_ps(s, _mm_movehl_ps(s, s));
        let s = _mm_add_ss(s, _mm_movehdup_ps(s));
        _mm_cvtss_f32(s)
    }

    /// The AVX2 forward tile: `NV` vectors of 8 pixels (the last holding `rem` of them,
    /// 1..=8) x 6 output channels.
    ///
    /// # Safety
    /// AVX2 and FMA must be available; otherwise as [`tile`], with `8 * NV` for `16 * NV`.
    #[target_feature(enable = "avx2,fma")]
    #[allow(clippy::too_many_arguments, clippy::needless_range_loop)]
    pub(super) unsafe fn tile_avx2<const NV: usize>(
        src: *const f32,
        plane: usize,
        row: usize,
        cin: usize,
        wts: *const f32,
        bias: &[f32; COB],
        out: &[*mut f32; COB],
        valid: usize,
        rem: usize,
        act: Nonlinearity,
        accumulate: bool,
    ) {
        let mut acc = [[_mm256_setzero_ps(); NV]; COB];
        for ci in 0..cin {
            let base = src.add(ci * plane);
            let wb = wts.add(ci * 9 * COB);
            for ky in 0..3 {
                for kx in 0..3 {
                    let s = base.add(ky * row + kx);
                    let mut xs = [_mm256_setzero_ps(); NV];
                    for (v, x) in xs.iter_mut().enumerate() {
                        *x = _mm256_loadu_ps(s.add(8 * v));
                    }
                    let wv = wb.add((ky * 3 + kx) * COB);
                    for (c, a) in acc.iter_mut().enumerate() {
                        let b = _mm256_broadcast_ss(&*wv.add(c));
                        for v in 0..NV {
                            a[v] = _mm256_fmadd_ps(xs[v], b, a[v]);
                        }
                    }
                }
            }
        }
        let zero = _mm256_setzero_ps();
        let tail = lanes(rem);
        for c in 0..valid {
            let bv = _mm256_set1_ps(bias[c]);
            for v in 0..NV {
                let full = v + 1 < NV || rem == 8;
                let p = out[c].add(8 * v);
                let mut r = _mm256_add_ps(acc[c][v], bv);
                if accumulate {
                    let prev = if full { _mm256_loadu_ps(p) } else { _mm256_maskload_ps(p, tail) };
                    r = _mm256_add_ps(r, prev);
                }
                r = match act {
                    Nonlinearity::Identity => r,
                    Nonlinearity::Relu => _mm256_max_ps(r, zero),
                    Nonlinearity::LeakyRelu(sl) => {
                        let pos = _mm256_cmp_ps::<_CMP_GT_OQ>(r, zero);
                        _mm256_blendv_ps(_mm256_mul_ps(r, _mm256_set1_ps(sl)), r, pos)
                    }
                };
                if full {
                    _mm256_storeu_ps(p, r);
                } else {
                    _mm256_maskstore_ps(p, tail, r);
                }
            }
        }
    }

    /// The AVX2 weight-gradient tile: the contract of [`weight_grad_tile`], reading 8 values
    /// past each padded row's `w + 2` at most. One kernel row `ky` at a time (9 accumulators
    /// for 3 channels x 3 columns), so the registers hold it.
    ///
    /// # Safety
    /// AVX2 and FMA must be available; otherwise as [`weight_grad_tile`].
    #[target_feature(enable = "avx2,fma")]
    pub(super) unsafe fn weight_grad_tile_avx2(
        dy: &[*const f32; 3],
        valid: usize,
        xp: *const f32,
        row: usize,
        rows: usize,
        w: usize,
        acc_out: &mut [f32; 27],
    ) {
        for ky in 0..3 {
            let mut acc = [[_mm256_setzero_ps(); 3]; 3];
            for y in 0..rows {
                let mut x0 = 0;
                while x0 < w {
                    let rem = (w - x0).min(8);
                    let m = lanes(rem);
                    let mut d = [_mm256_setzero_ps(); 3];
                    for c in 0..valid {
                        let p = dy[c].add(y * w + x0);
                        d[c] = if rem == 8 { _mm256_loadu_ps(p) } else { _mm256_maskload_ps(p, m) };
                    }
                    for kx in 0..3 {
                        let p = xp.add((y + ky) * row + x0 + kx);
                        let xv = if rem == 8 { _mm256_loadu_ps(p) } else { _mm256_maskload_ps(p, m) };
                        for c in 0..3 {
                            acc[c][kx] = _mm256_fmadd_ps(d[c], xv, acc[c][kx]);
                        }
                    }
                    x0 += 8;
                }
            }
            for c in 0..valid {
                for kx in 0..3 {
                    acc_out[c * 9 + ky * 3 + kx] += hsum(acc[c][kx]);
                }
            }
        }
    }
}

/// Same contract as [`crate::conv::conv3x3_forward`]; requires [`available`].
pub(crate) fn forward(
    x: &[f32],
    s: ConvShape,
    weight: &[f32],
    bias: Option<&[f32]>,
    act: Nonlinearity,
    out: &mut [f32],
    accumulate: bool,
) {
    let isa = isa().expect("direct kernel requested on a CPU without one");
    forward_with(isa, x, s, weight, bias, act, out, accumulate)
}

/// [`forward`] with the kernel of `isa`, which must be in [`supported`].
#[allow(clippy::too_many_arguments)]
pub(crate) fn forward_with(
    isa: Isa,
    x: &[f32],
    s: ConvShape,
    weight: &[f32],
    bias: Option<&[f32]>,
    act: Nonlinearity,
    out: &mut [f32],
    accumulate: bool,
) {
    let packed = pack_weights(weight, s.cin, s.cout);
    forward_parts(isa, &[Part { data: x, channels: s.cin, upsampled: false }], s, &packed, bias, act, out, accumulate)
}

/// [`forward_with`] of the concatenated `parts` (their channels adding up to `s.cin`), with
/// the weights already packed by [`pack_weights`] (a compiled network packs them once).
#[allow(clippy::too_many_arguments)]
pub(crate) fn forward_parts(
    isa: Isa,
    parts: &[Part],
    s: ConvShape,
    wts: &[f32],
    bias: Option<&[f32]>,
    act: Nonlinearity,
    out: &mut [f32],
    accumulate: bool,
) {
    assert_eq!(parts.iter().map(|p| p.channels).sum::<usize>(), s.cin);
    assert_eq!(wts.len(), s.cout.div_ceil(COB) * s.cin * 9 * COB);
    #[cfg(target_arch = "x86_64")]
    {
        assert!(supported().contains(&isa), "{isa:?} is not supported here");
        let (h, w) = (s.h, s.w);
        let wp = w + 2;
        let blocks = s.cout.div_ceil(COB);
        let bands = h.div_ceil(ROWS);
        let out_ptr = SharedMut(out.as_mut_ptr());
        (0..s.n * bands).into_par_iter().for_each_init(Vec::new, |buf, item| {
            let (img, y0) = (item / bands, (item % bands) * ROWS);
            let rows = (h - y0).min(ROWS);
            pad_rows(parts, img, s.cin, h, w, y0, rows, buf);
            let plane = (rows + 2) * wp;
            for y in y0..y0 + rows {
                let mut x0 = 0;
                while x0 < w {
                    let len = (w - x0).min(isa.tile_pixels());
                    let lane = isa.tile_pixels() / if isa == Isa::Avx512 { 4 } else { 2 };
                    let nv = len.div_ceil(lane);
                    let rem = len - lane * (nv - 1);
                    let tail: u16 = if rem == 16 { 0xffff } else { (1u16 << rem) - 1 };
                    for b in 0..blocks {
                        let valid = (s.cout - b * COB).min(COB);
                        let mut bs = [0.0f32; COB];
                        let mut outs = [std::ptr::null_mut(); COB];
                        for c in 0..valid {
                            let co = b * COB + c;
                            bs[c] = bias.map_or(0.0, |bb| bb[co]);
                            // SAFETY: in-bounds offset of `out` (co < cout, y < h, x0 < w).
                            outs[c] = unsafe { out_ptr.ptr().add(((img * s.cout + co) * h + y) * w + x0) };
                        }
                        // SAFETY: the instruction set is checked against `supported`.
                        // The source is padded row y - y0 (input row y - 1), column x0 of
                        // plane 0 of `buf`; the kernel reads up to plane cin - 1, row + 2,
                        // column x0 + 2 + 64, inside `buf` thanks to SLACK. Weights hold
                        // cin * 9 * 6 values per block. Each item writes only its own rows
                        // of image img, and the masks keep stores within the row, so items
                        // never alias.
                        unsafe {
                            let src = buf.as_ptr().add((y - y0) * wp + x0);
                            let wb = wts.as_ptr().add(b * s.cin * 9 * COB);
                            if isa == Isa::Avx2 {
                                if nv == 1 {
                                    kernel::tile_avx2::<1>(
                                        src, plane, wp, s.cin, wb, &bs, &outs, valid, rem, act, accumulate,
                                    );
                                } else {
                                    kernel::tile_avx2::<2>(
                                        src, plane, wp, s.cin, wb, &bs, &outs, valid, rem, act, accumulate,
                                    );
                                }
                                continue;
                            }
                            match nv {
                                1 => kernel::tile::<1>(
                                    src, plane, wp, s.cin, wb, &bs, &outs, valid, tail, act, accumulate,
                                ),
                                2 => kernel::tile::<2>(
                                    src, plane, wp, s.cin, wb, &bs, &outs, valid, tail, act, accumulate,
                                ),
                                3 => kernel::tile::<3>(
                                    src, plane, wp, s.cin, wb, &bs, &outs, valid, tail, act, accumulate,
                                ),
                                _ => kernel::tile::<4>(
                                    src, plane, wp, s.cin, wb, &bs, &outs, valid, tail, act, accumulate,
                                ),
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
        let _ = (isa, parts, s, wts, bias, act, out, accumulate);
        unreachable!("direct kernel requested on a CPU without one");
    }
}

/// Rows per work item of the weight gradient (longer pixel loops per horizontal sum).
const ROWS_DW: usize = 16;
/// Number of partial weight-gradient sums: fixed by the shape, never by the thread count.
const PARTS: usize = 16;

/// Adds the weight and bias gradients of a conv with input `x` and pre-activation output
/// gradient `dpre` to `dw` (`[cout][cin][9]`) and `db`; requires [`available`].
pub(crate) fn weight_grad(x: &[f32], dpre: &[f32], s: ConvShape, dw: &mut [f32], db: &mut [f32]) {
    let isa = isa().expect("direct kernel requested on a CPU without one");
    weight_grad_with(isa, x, dpre, s, dw, db)
}

/// [`weight_grad`] with the kernel of `isa`, which must be in [`supported`].
pub(crate) fn weight_grad_with(isa: Isa, x: &[f32], dpre: &[f32], s: ConvShape, dw: &mut [f32], db: &mut [f32]) {
    #[cfg(target_arch = "x86_64")]
    {
        assert!(supported().contains(&isa), "{isa:?} is not supported here");
        let (h, w) = (s.h, s.w);
        let wp = w + 2;
        let bands = h.div_ceil(ROWS_DW);
        let items = s.n * bands;
        let parts = crate::parallel::split_ranges(items, PARTS);
        let partials: Vec<(Vec<f32>, Vec<f32>)> = parts
            .into_par_iter()
            .map(|range| {
                let mut pw = vec![0.0f32; s.cout * s.cin * 9];
                let mut pb = vec![0.0f32; s.cout];
                let mut buf = Vec::new();
                for item in range {
                    let (img, y0) = (item / bands, (item % bands) * ROWS_DW);
                    let rows = (h - y0).min(ROWS_DW);
                    pad_rows(
                        &[Part { data: x, channels: s.cin, upsampled: false }],
                        img,
                        s.cin,
                        h,
                        w,
                        y0,
                        rows,
                        &mut buf,
                    );
                    let plane = (rows + 2) * wp;
                    let g = &dpre[img * s.cout * h * w..(img + 1) * s.cout * h * w];
                    for (co, b) in pb.iter_mut().enumerate() {
                        *b += crate::parallel::sum_f32(&g[co * h * w + y0 * w..co * h * w + (y0 + rows) * w]);
                    }
                    for ci in 0..s.cin {
                        for cb in (0..s.cout).step_by(3) {
                            let valid = (s.cout - cb).min(3);
                            let mut dys = [std::ptr::null(); 3];
                            for c in 0..valid {
                                dys[c] = g[(cb + c) * h * w + y0 * w..].as_ptr();
                            }
                            let mut acc = [0.0f32; 27];
                            // SAFETY: the instruction set is checked; dys[c] points at `rows` rows of
                            // channel cb + c starting at row y0 (in bounds of `g`); the
                            // padded plane ci of `buf` holds rows + 2 rows of w + 2 values
                            // and SLACK zeros after the last plane cover the 16- (8-) wide reads.
                            unsafe {
                                let xp = buf.as_ptr().add(ci * plane);
                                match isa {
                                    Isa::Avx512 => kernel::weight_grad_tile(&dys, valid, xp, wp, rows, w, &mut acc),
                                    Isa::Avx2 => kernel::weight_grad_tile_avx2(&dys, valid, xp, wp, rows, w, &mut acc),
                                }
                            }
                            for c in 0..valid {
                                for t in 0..9 {
                                    pw[((cb + c) * s.cin + ci) * 9 + t] += acc[c * 9 + t];
                                }
                            }
                        }
                    }
                }
                (pw, pb)
            })
            .collect();
        for (pw, pb) in &partials {
            for (d, v) in dw.iter_mut().zip(pw) {
                *d += v;
            }
            for (d, v) in db.iter_mut().zip(pb) {
                *d += v;
            }
        }
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        let _ = (isa, x, dpre, s, dw, db);
        unreachable!("direct kernel requested on a CPU without one");
    }
}
