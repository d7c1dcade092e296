//! The elementwise functions of the bf16 inference path ([`crate::inference::Precision::Bf16`]),
//! branch-free so that they vectorise, and the kernels that use them compiled for AVX-512
//! (the bf16 path runs only where AVX-512 BF16 is, so AVX-512F is there too).
//!
//! The f32 path keeps the standard library's functions, so that its values equal the taped
//! training ops' bit for bit; these trade that for speed at an error far below bf16's.

#![allow(unsafe_code)]

/// `e^x` for `x <= 0` (a softmax's shifted logits): relative error below 3e-7 down to
/// `x = -87`, and 0 below it (where `e^x` is under 1.7e-38). Cephes' `expf` reduction
/// `x = k ln 2 + r`, `|r| <= ln 2 / 2`, and its degree-7 polynomial.
#[inline(always)]
pub(crate) fn exp_nonpositive(x: f32) -> f32 {
    const LOG2E: f32 = std::f32::consts::LOG2_E;
    const LN2_HI: f32 = 0.693_359_4;
    const LN2_LO: f32 = -2.121_944_4e-4;
    let under = x < -87.0;
    let x = x.max(-87.0);
    let k = (x * LOG2E + 0.5).floor();
    let r = x - k * LN2_HI - k * LN2_LO;
    let p = 1.987_569_1e-4_f32;
    let p = p * r + 1.398_199_9e-3;
    let p = p * r + 8.333_452e-3;
    let p = p * r + 4.166_579_6e-2;
    let p = p * r + 0.166_666_65;
    let p = p * r + 0.5;
    let e = p * (r * r) + r + 1.0;
    let scale = f32::from_bits(((k as i32 + 127) as u32) << 23);
    if under {
        0.0
    } else {
        e * scale
    }
}

/// `ln(1 + x)` for `x >= 0` (the preprocessing's log channels): relative error below 2e-7.
/// `1 + x` is split into `2^k m` with `m` in `[sqrt(1/2), sqrt(2))`, and `ln m` is Cephes'
/// `logf` polynomial; the rounding of `1 + x` is corrected by `(x - (u - 1)) / u`.
#[inline(always)]
pub(crate) fn ln_1p_nonnegative(x: f32) -> f32 {
    let u = 1.0 + x;
    let bits = u.to_bits();
    // exponent and mantissa of u, with the mantissa moved into [sqrt(1/2), sqrt(2))
    let mut k = ((bits >> 23) & 0xff) as i32 - 127;
    let mut m = f32::from_bits((bits & 0x007f_ffff) | 0x3f80_0000);
    let big = m > std::f32::consts::SQRT_2;
    if big {
        m *= 0.5;
        k += 1;
    }
    let f = m - 1.0;
    let z = f * f;
    let mut p = 7.037_683_6e-2_f32;
    p = p * f - 1.151_461_0e-1;
    p = p * f + 1.167_699_9e-1;
    p = p * f - 1.242_014_1e-1;
    p = p * f + 1.424_932_3e-1;
    p = p * f - 1.666_805_8e-1;
    p = p * f + 2.000_071_4e-1;
    p = p * f - 2.499_999_4e-1;
    p = p * f + 3.333_333_1e-1;
    let ln_m = f - 0.5 * z + f * z * p;
    // the part of x lost in rounding 1 + x
    let c = (x - (u - 1.0)) / u;
    let kf = k as f32;
    let v = kf * 0.693_359_4 + (kf * -2.121_944_4e-4 + ln_m) + c;
    if x == 0.0 {
        0.0
    } else if x < 1e-4 {
        // small arguments: the series, exact to f32 rounding
        x - 0.5 * x * x
    } else if !u.is_finite() {
        u
    } else {
        v
    }
}

/// `out = ln(1 + max(src, 0) / scale)` with [`ln_1p_nonnegative`], vectorised (AVX-512
/// where the CPU has it).
pub(crate) fn log1p_plane(out: &mut [f32], src: &[f32], scale: f32) {
    #[inline(always)]
    fn body(out: &mut [f32], src: &[f32], scale: f32) {
        for (o, &v) in out.iter_mut().zip(src) {
            *o = ln_1p_nonnegative(v.max(0.0) / scale);
        }
    }
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx512f")]
    unsafe fn avx512(out: &mut [f32], src: &[f32], scale: f32) {
        body(out, src, scale)
    }
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx512f") {
        // SAFETY: AVX-512F is available, checked on the line above.
        return unsafe { avx512(out, src, scale) };
    }
    body(out, src, scale)
}

/// [`crate::kernel_prediction::kernel_row`] with [`exp_nonpositive`], compiled for AVX-512.
///
/// # Safety
/// AVX-512F must be available (it is wherever the bf16 path runs).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
#[allow(clippy::too_many_arguments)]
pub(crate) unsafe fn kernel_row_avx512(
    head: &[f32],
    r: &[f32],
    y: usize,
    h: usize,
    w: usize,
    size: usize,
    wrow: &mut [f32],
    row: &mut [f32],
) {
    crate::kernel_prediction::kernel_row_with(head, r, y, h, w, size, wrow, row, exp_nonpositive)
}

/// The fast kernel row where the CPU has AVX-512F, the exact one elsewhere.
#[allow(clippy::too_many_arguments)]
pub(crate) fn kernel_row_fast(
    head: &[f32],
    r: &[f32],
    y: usize,
    h: usize,
    w: usize,
    size: usize,
    wrow: &mut [f32],
    row: &mut [f32],
) {
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx512f") {
        // SAFETY: AVX-512F is available, checked on the line above.
        return unsafe { kernel_row_avx512(head, r, y, h, w, size, wrow, row) };
    }
    crate::kernel_prediction::kernel_row(head, r, y, h, w, size, wrow, row)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ln_1p_is_accurate_on_the_log_channels_range() {
        let mut worst = 0.0f64;
        let mut x = 0.0f32;
        while x < 1e7 {
            let want = (x as f64).ln_1p();
            let got = ln_1p_nonnegative(x) as f64;
            if want > 0.0 {
                worst = worst.max(((got - want) / want).abs());
            }
            x = if x < 1e-6 { x + 1.3e-8 } else { x * 1.000_37 + 1e-9 };
        }
        assert!(worst < 2e-7, "worst relative error {worst}");
        assert_eq!(ln_1p_nonnegative(0.0), 0.0);
        assert_eq!(ln_1p_nonnegative(f32::INFINITY), f32::INFINITY);
    }

    #[test]
    fn exp_is_accurate_where_a_softmax_uses_it() {
        let mut worst = 0.0f64;
        let mut x = 0.0f32;
        while x > -87.0 {
            let want = (x as f64).exp();
            let got = exp_nonpositive(x) as f64;
            worst = worst.max(((got - want) / want).abs());
            x -= 0.000_731;
        }
        assert!(worst < 3e-7, "worst relative error {worst}");
        assert_eq!(exp_nonpositive(0.0), 1.0);
        assert_eq!(exp_nonpositive(-100.0), 0.0);
        assert_eq!(exp_nonpositive(f32::NEG_INFINITY), 0.0);
    }
}
