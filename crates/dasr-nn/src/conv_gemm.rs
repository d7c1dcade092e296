//! The portable 3x3 convolution: banded im2col + single-threaded `gemm` per band, bands in
//! parallel. Used where the AVX-512 direct kernels are not available and for rows narrower
//! than 8 pixels (where it batches pixels across rows). Deterministic: each output value
//! comes from one band, and weight-gradient partial sums use a fixed partition.

use rayon::prelude::*;

use crate::conv::{ConvShape, Nonlinearity};
use crate::parallel::{split_ranges, SharedMut};

/// Number of partial weight-gradient sums: fixed by the shape, never by the thread count.
const WEIGHT_GRAD_PARTS: usize = 16;

pub(crate) fn band_bytes() -> usize {
    static B: std::sync::OnceLock<usize> = std::sync::OnceLock::new();
    *B.get_or_init(|| std::env::var("DASR_CONV_BAND_BYTES").ok().and_then(|v| v.parse().ok()).unwrap_or(128 << 10))
}

/// Writes the im2col columns of pixels `p0..p1` of one image (`cin` planes of `h x w`):
/// `col[(ci * 9 + ky * 3 + kx) * mb + (p - p0)] = x[ci][y + ky - 1][x + kx - 1]` (0 outside).
fn im2col(src: &[f32], cin: usize, h: usize, w: usize, p0: usize, p1: usize, col: &mut [f32]) {
    let mb = p1 - p0;
    let hw = h * w;
    for ci in 0..cin {
        let plane = &src[ci * hw..(ci + 1) * hw];
        for ky in 0..3usize {
            for kx in 0..3usize {
                let row = &mut col[(ci * 9 + ky * 3 + kx) * mb..][..mb];
                let mut p = p0;
                while p < p1 {
                    let y = p / w;
                    let x0 = p % w;
                    let x1 = w.min(x0 + (p1 - p));
                    let seg = &mut row[p - p0..p - p0 + (x1 - x0)];
                    let sy = y as isize + ky as isize - 1;
                    if sy < 0 || sy >= h as isize {
                        seg.fill(0.0);
                    } else {
                        let srow = &plane[sy as usize * w..][..w];
                        // valid x: 0 <= x + kx - 1 < w
                        let lo = x0.max(1 - kx.min(1)).min(x1);
                        let hi = x1.min(w + 1 - kx).max(lo);
                        seg[..lo - x0].fill(0.0);
                        seg[lo - x0..hi - x0].copy_from_slice(&srow[lo + kx - 1..hi + kx - 1]);
                        seg[hi - x0..].fill(0.0);
                    }
                    p += x1 - x0;
                }
            }
        }
    }
}

/// The portable path of [`conv3x3_forward`]: banded im2col + gemm.
pub(crate) fn forward(
    x: &[f32],
    s: ConvShape,
    weight: &[f32],
    bias: Option<&[f32]>,
    act: Nonlinearity,
    out: &mut [f32],
    accumulate: bool,
) {
    let hw = s.hw();
    let k = s.k();
    if s.n == 0 || hw == 0 || s.cout == 0 {
        return;
    }
    if s.cin == 0 {
        if !accumulate {
            for img in out.chunks_mut(s.cout * hw) {
                for co in 0..s.cout {
                    let b = bias.map_or(0.0, |b| b[co]);
                    img[co * hw..(co + 1) * hw].fill(act.apply(b));
                }
            }
        }
        return;
    }
    let band = s.band();
    let bpi = s.bands_per_image();
    let out_ptr = SharedMut(out.as_mut_ptr());
    (0..s.n * bpi).into_par_iter().for_each_init(Vec::<f32>::new, |col, item| {
        let img = item / bpi;
        let p0 = (item % bpi) * band;
        let p1 = (p0 + band).min(hw);
        let mb = p1 - p0;
        col.resize(k * mb, 0.0);
        im2col(&x[img * s.cin * hw..(img + 1) * s.cin * hw], s.cin, s.h, s.w, p0, p1, col);
        // SAFETY: this band writes only out[img][co][p0..p1] for every co; bands are
        // disjoint pixel ranges of distinct (img, band) pairs, so no two closures alias.
        // All offsets are within `out` (checked lengths above).
        unsafe {
            let dst = out_ptr.ptr().add(img * s.cout * hw + p0);
            if let Some(b) = bias {
                for (co, &bv) in b.iter().enumerate() {
                    std::slice::from_raw_parts_mut(dst.add(co * hw), mb).fill(bv);
                }
            }
            gemm::gemm(
                mb,
                s.cout,
                k,
                dst,
                hw as isize,
                1,
                accumulate || bias.is_some(),
                col.as_ptr(),
                mb as isize,
                1,
                weight.as_ptr(),
                k as isize,
                1,
                1.0,
                1.0,
                false,
                false,
                false,
                gemm::Parallelism::None,
            );
            if act != Nonlinearity::Identity {
                for co in 0..s.cout {
                    for v in std::slice::from_raw_parts_mut(dst.add(co * hw), mb) {
                        *v = act.apply(*v);
                    }
                }
            }
        }
    });
}

/// The portable weight gradient: banded im2col + gemm.
pub(crate) fn weight_grad(x: &[f32], dpre: &[f32], s: ConvShape, dw: &mut [f32], db: &mut [f32]) {
    let hw = s.hw();
    let k = s.k();
    if s.cin == 0 {
        for (co, d) in db.iter_mut().enumerate() {
            *d += (0..s.n).map(|i| dpre[(i * s.cout + co) * hw..][..hw].iter().sum::<f32>()).sum::<f32>();
        }
        return;
    }

    let band = s.band();
    let bpi = s.bands_per_image();
    let items = s.n * bpi;
    let parts = split_ranges(items, WEIGHT_GRAD_PARTS);
    let partials: Vec<(Vec<f32>, Vec<f32>)> = parts
        .into_par_iter()
        .map(|range| {
            let mut pw = vec![0.0f32; s.cout * k];
            let mut pb = vec![0.0f32; s.cout];
            let mut col = Vec::new();
            for item in range {
                let img = item / bpi;
                let p0 = (item % bpi) * band;
                let p1 = (p0 + band).min(hw);
                let mb = p1 - p0;
                col.resize(k * mb, 0.0);
                im2col(&x[img * s.cin * hw..(img + 1) * s.cin * hw], s.cin, s.h, s.w, p0, p1, &mut col);
                let g = &dpre[img * s.cout * hw..(img + 1) * s.cout * hw];
                for (co, b) in pb.iter_mut().enumerate() {
                    *b += crate::parallel::sum_f32(&g[co * hw + p0..co * hw + p1]);
                }
                // SAFETY: pw is cout x k row-major (owned, exclusive); lhs reads g[co][p0..p1]
                // (co < cout, in bounds); rhs reads col[kk * mb + p] (kk < k, p < mb).
                unsafe {
                    gemm::gemm(
                        s.cout,
                        k,
                        mb,
                        pw.as_mut_ptr(),
                        1,
                        k as isize,
                        true,
                        g.as_ptr().add(p0),
                        1,
                        hw as isize,
                        col.as_ptr(),
                        mb as isize,
                        1,
                        1.0,
                        1.0,
                        false,
                        false,
                        false,
                        gemm::Parallelism::None,
                    );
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
