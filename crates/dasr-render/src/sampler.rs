//! Random numbers for the path tracer, as a pure function of
//! (seed, pixel, sample index, dimension).
//!
//! The renderer's central invariant is that the k-th sample of pixel p is the
//! same no matter which thread takes it, how the image is tiled, or whether it
//! is taken in one render or in a continuation (`render_more`). A stateful
//! generator shared between samples cannot give that, so every sample gets its
//! own counter-based stream: the key is a hash of (seed, pixel, k) and the d-th
//! number of the stream is a hash of (key, d). Dimensions are drawn in a fixed
//! order by the integrator. Distinct seeds give unrelated keys, hence
//! independent images.

use glam::Vec2;

/// SplitMix64's finaliser: a bijective 64-bit mixer with full avalanche.
#[inline(always)]
pub fn mix64(mut z: u64) -> u64 {
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

const GOLDEN: u64 = 0x9e37_79b9_7f4a_7c15;
/// 2^-24: maps a 24-bit integer to [0, 1) exactly in f32.
const INV_2_24: f32 = 1.0 / 16_777_216.0;

/// The random stream of one sample of one pixel: a counter-based generator.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct SampleStream {
    key: u64,
    counter: u64,
}

impl SampleStream {
    /// The stream of sample `index` of pixel `pixel` (row-major index) under `seed`.
    #[inline]
    pub fn new(seed: u64, pixel: u32, index: u32) -> Self {
        Self::from_seed_key(Self::seed_key(seed), pixel, index)
    }

    /// The part of the stream key that depends on the seed alone, so a
    /// render computes it once: `from_seed_key(seed_key(s), p, k)` is
    /// `new(s, p, k)`.
    #[inline]
    pub fn seed_key(seed: u64) -> u64 {
        mix64(seed.wrapping_mul(GOLDEN) ^ 0x5851_f42d_4c95_7f2d)
    }

    /// [`SampleStream::new`] from a precomputed [`SampleStream::seed_key`].
    #[inline(always)]
    pub fn from_seed_key(seed_key: u64, pixel: u32, index: u32) -> Self {
        let key = mix64(seed_key ^ mix64(((pixel as u64) << 32) | index as u64));
        SampleStream { key, counter: 0 }
    }

    /// The next 64 random bits.
    #[inline(always)]
    pub fn next_u64(&mut self) -> u64 {
        self.counter += 1;
        mix64(self.key.wrapping_add(self.counter.wrapping_mul(GOLDEN)))
    }

    /// The next uniform number in [0, 1).
    #[inline(always)]
    pub fn next_f32(&mut self) -> f32 {
        (self.next_u64() >> 40) as f32 * INV_2_24
    }

    /// The next two uniform numbers in [0, 1)^2, from one 64-bit draw.
    #[inline(always)]
    pub fn next_2d(&mut self) -> Vec2 {
        let h = self.next_u64();
        Vec2::new((h >> 40) as f32 * INV_2_24, ((h >> 8) & 0xff_ffff) as f32 * INV_2_24)
    }

    /// How many 64-bit draws this stream has made.
    pub fn draws(&self) -> u64 {
        self.counter
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn same_inputs_same_numbers() {
        let mut a = SampleStream::new(7, 1234, 5);
        let mut b = SampleStream::new(7, 1234, 5);
        for _ in 0..16 {
            assert_eq!(a.next_f32().to_bits(), b.next_f32().to_bits());
        }
    }

    #[test]
    fn values_in_unit_interval_and_uniform() {
        // Mean of n uniforms has standard deviation 1/sqrt(12 n); 5 sigma.
        let n = 100_000;
        let mut sum = 0.0f64;
        let mut sum2 = 0.0f64;
        for k in 0..n {
            let mut s = SampleStream::new(1, k % 97, k);
            let v = s.next_2d();
            for x in [v.x, v.y, s.next_f32()] {
                assert!((0.0..1.0).contains(&x));
                sum += x as f64;
                sum2 += (x as f64) * (x as f64);
            }
        }
        let m = sum / (3 * n) as f64;
        let var = sum2 / (3 * n) as f64 - m * m;
        let tol = 5.0 / (12.0 * 3.0 * n as f64).sqrt();
        assert!((m - 0.5).abs() < tol, "mean {m}");
        assert!((var - 1.0 / 12.0).abs() < 0.002, "variance {var}");
    }

    #[test]
    fn seeds_pixels_and_indices_decorrelated() {
        // Correlation between streams that differ in one input: |r| < 5/sqrt(n).
        let n = 20_000u32;
        for (da, db) in [((1u64, 0u32, 0u32), (2u64, 0u32, 0u32)), ((1, 0, 0), (1, 1, 0)), ((1, 0, 0), (1, 0, 1))] {
            let (mut sxy, mut sx, mut sy, mut sxx, mut syy) = (0.0f64, 0.0, 0.0, 0.0, 0.0);
            for k in 0..n {
                let x = SampleStream::new(da.0, da.1 + k * 3, da.2 + k).next_f32() as f64;
                let y = SampleStream::new(db.0, db.1 + k * 3, db.2 + k).next_f32() as f64;
                sxy += x * y;
                sx += x;
                sy += y;
                sxx += x * x;
                syy += y * y;
            }
            let nf = n as f64;
            let cov = sxy / nf - sx / nf * sy / nf;
            let r = cov / ((sxx / nf - (sx / nf).powi(2)) * (syy / nf - (sy / nf).powi(2))).sqrt();
            assert!(r.abs() < 5.0 / nf.sqrt(), "correlation {r} for {da:?} vs {db:?}");
        }
    }
}
