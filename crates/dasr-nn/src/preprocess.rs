//! Input preprocessing (Sec. 5): log(1 + x) for colour and depth, per-channel standardisation
//! (training-set mean and standard deviation) for albedo, normal and visibility.
//!
//! Depth is encoded as [`InputNormalisation::depth`] says: the paper's `log(1 + d)`
//! ([`DepthEncoding::Log1p`], which depends on the scene's units: a hall modelled in
//! centimetres reads 100 times deeper than the same hall in metres), or
//! [`DepthEncoding::RelativeLog1p`], `log(1 + d / d_med)` with `d_med` the median of the
//! image's positive depths (1 when it has none): the same for a scene at any scale. Misses
//! (depth 0) stay 0 under both.
//!
//! Colour likewise ([`InputNormalisation::colour`]): the paper's `log(1 + c)`
//! ([`ColourEncoding::Log1p`]; the same glass scene at a tenth of the light scored twice the
//! error) or [`ColourEncoding::Exposure`], `log(1 + k c)` with `k = 0.18 / L_geo`, `L_geo` the
//! geometric mean of the image's 16 x 16-block mean luminances (OIDN's auto-exposure): the
//! same features at any exposure, so a kernel-predicting denoiser, whose output is its
//! kernels applied to the radiance, scales exactly with the input.
//!
//! Input channel order of both networks: colour RGB (0..3), albedo RGB (3..6), shading
//! normal (6..9), depth (9), direct-illumination visibility (10).

use rayon::prelude::*;

use dfdx::prelude::*;

use crate::error::{NnError, Result};
use crate::feature_map::{unary_op, FeatureMap};

/// Number of input channels.
pub const CHANNELS: usize = 11;
/// Channels compressed with log(1 + max(x, 0)).
pub const LOG_CHANNELS: [usize; 4] = [0, 1, 2, 9];
/// Channels standardised with training-set statistics, in the order of [`InputNormalisation::mean`].
pub const STANDARDISED_CHANNELS: [usize; 7] = [3, 4, 5, 6, 7, 8, 10];

/// Depth channel index.
pub const DEPTH_CHANNEL: usize = 9;

/// How the depth channel is encoded (stored with the weights; files written before the
/// choice existed are [`DepthEncoding::Log1p`]).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum DepthEncoding {
    /// `log(1 + d)`, the paper's: depends on the scene's units.
    #[default]
    Log1p,
    /// `log(1 + d / d_med)`, `d_med` the median positive depth of each input image: invariant
    /// to the scene's scale.
    RelativeLog1p,
}

/// How the colour channels are encoded (stored with the weights; files written before the
/// choice existed are [`ColourEncoding::Log1p`]).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum ColourEncoding {
    /// `log(1 + c)`, the paper's: depends on the exposure.
    #[default]
    Log1p,
    /// `log(1 + k c)`, `k` = [`exposure_scale`] of each input image: invariant to exposure.
    Exposure,
}

/// The luminance the [`ColourEncoding::Exposure`] scale maps an image's geometric-mean
/// block luminance to.
pub const EXPOSURE_KEY: f32 = 0.18;

/// `EXPOSURE_KEY / L_geo` for one image's colour planes (`3 x h x w`): `L_geo` is the geometric
/// mean of the mean luminances of its 16 x 16 blocks (partial blocks at the borders count)
/// that are above 1e-8; 1 for an image without any, and clamped to [1e-6, 1e6].
pub fn exposure_scale(colour: &[f32], w: usize, h: usize) -> f32 {
    const B: usize = 16;
    let hw = w * h;
    if hw == 0 || colour.len() < 3 * hw {
        return 1.0;
    }
    let (bw, bh) = (w.div_ceil(B), h.div_ceil(B));
    let mut sum = vec![0.0f64; bw * bh];
    let mut count = vec![0u32; bw * bh];
    // rows of blocks in parallel; within a block the sum runs row by row, as serially
    sum.par_chunks_mut(bw).zip(count.par_chunks_mut(bw)).enumerate().for_each(|(by, (sum, count))| {
        for y in by * B..h.min((by + 1) * B) {
            for x in 0..w {
                let i = y * w + x;
                let l = 0.2126 * colour[i] as f64 + 0.7152 * colour[hw + i] as f64 + 0.0722 * colour[2 * hw + i] as f64;
                let b = x / B;
                if l.is_finite() {
                    sum[b] += l.max(0.0);
                }
                count[b] += 1;
            }
        }
    });
    let logs: Vec<f64> =
        sum.iter().zip(&count).map(|(s, &c)| s / c.max(1) as f64).filter(|&l| l > 1e-8).map(f64::ln).collect();
    if logs.is_empty() {
        return 1.0;
    }
    let geo = (logs.iter().sum::<f64>() / logs.len() as f64).exp();
    ((EXPOSURE_KEY as f64 / geo) as f32).clamp(1e-6, 1e6)
}

/// Per-channel statistics of the standardised channels, stored with the weights.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct InputNormalisation {
    /// Mean of each channel of [`STANDARDISED_CHANNELS`].
    pub mean: [f32; 7],
    /// Standard deviation of each channel (> 0).
    pub std: [f32; 7],
    /// The depth channel's encoding.
    #[serde(default)]
    pub depth: DepthEncoding,
    /// The colour channels' encoding.
    #[serde(default)]
    pub colour: ColourEncoding,
}

impl Default for InputNormalisation {
    /// The identity standardisation (mean 0, std 1), for untrained networks.
    fn default() -> Self {
        Self { mean: [0.0; 7], std: [1.0; 7], depth: DepthEncoding::Log1p, colour: ColourEncoding::Log1p }
    }
}

/// The median of the positive values of `depth` (1 when there are none): the scale
/// [`DepthEncoding::RelativeLog1p`] divides by.
pub fn median_positive_depth(depth: &[f32]) -> f32 {
    // The k-th smallest positive value, k = count / 2, by its bits (positive floats order as
    // their bits): a histogram of the upper 16 bits finds the bucket that holds it, and a
    // selection among that bucket's values finds it; exact, in two passes.
    let positive = |d: &f32| *d > 0.0 && d.is_finite();
    let mut hist = vec![0u32; 1 << 16];
    let mut count = 0usize;
    for d in depth.iter().filter(|d| positive(d)) {
        hist[(d.to_bits() >> 16) as usize] += 1;
        count += 1;
    }
    if count == 0 {
        return 1.0;
    }
    let k = count / 2;
    let mut below = 0usize;
    let mut bucket = 0usize;
    for (b, &c) in hist.iter().enumerate() {
        if below + c as usize > k {
            bucket = b;
            break;
        }
        below += c as usize;
    }
    let mut v: Vec<f32> =
        depth.iter().copied().filter(|d| positive(d) && (d.to_bits() >> 16) as usize == bucket).collect();
    let (_, m, _) = v.select_nth_unstable_by(k - below, |a, b| a.total_cmp(b));
    *m
}

/// Accumulates training-set statistics, image by image (f64 sums).
#[derive(Clone, Debug, Default)]
pub struct NormalisationStatistics {
    sum: [f64; 7],
    sum_sq: [f64; 7],
    count: u64,
}

impl NormalisationStatistics {
    /// Adds a batch of raw (linear) inputs, `n x 11 x h x w` NCHW.
    pub fn add(&mut self, buffers: &[f32], n: usize, h: usize, w: usize) -> Result<()> {
        let hw = h * w;
        if buffers.len() != n * CHANNELS * hw {
            return Err(NnError::shape(
                "normalisation statistics input",
                format!("{n} x 11 x {h} x {w}"),
                &[buffers.len()],
            ));
        }
        for i in 0..n {
            for (k, &c) in STANDARDISED_CHANNELS.iter().enumerate() {
                for &v in &buffers[(i * CHANNELS + c) * hw..][..hw] {
                    self.sum[k] += v as f64;
                    self.sum_sq[k] += v as f64 * v as f64;
                }
            }
        }
        self.count += (n * hw) as u64;
        Ok(())
    }

    /// The statistics (a std below 1e-6 is replaced by 1: constant channels).
    pub fn finish(&self) -> InputNormalisation {
        let mut out = InputNormalisation::default();
        if self.count == 0 {
            return out;
        }
        for k in 0..7 {
            let m = self.sum[k] / self.count as f64;
            let var = (self.sum_sq[k] / self.count as f64 - m * m).max(0.0);
            out.mean[k] = m as f32;
            out.std[k] = if var.sqrt() > 1e-6 { var.sqrt() as f32 } else { 1.0 };
        }
        out
    }
}

impl InputNormalisation {
    /// Checks the statistics are finite with positive deviations.
    pub fn validate(&self) -> Result<()> {
        if self.mean.iter().chain(&self.std).any(|v| !v.is_finite()) || self.std.iter().any(|&s| s <= 0.0) {
            return Err(NnError::invalid(
                "input normalisation",
                format!("needs finite means and positive deviations, got {self:?}"),
            ));
        }
        Ok(())
    }

    /// Per input channel: `Some((mean, std))` for standardised channels, `None` for log ones.
    fn channel(&self, c: usize) -> Option<(f32, f32)> {
        STANDARDISED_CHANNELS.iter().position(|&s| s == c).map(|k| (self.mean[k], self.std[k]))
    }

    /// The forward arithmetic of [`InputNormalisation::apply`] on `n` raw inputs
    /// (`n x 11 x h x w`): the preprocessed values and, per plane, the scale each log
    /// channel was divided by (1 for the others).
    pub(crate) fn forward_planes(&self, data: &[f32], n: usize, h: usize, w: usize) -> (Vec<f32>, Vec<f32>) {
        self.forward_planes_with(data, n, h, w, false)
    }

    /// [`InputNormalisation::forward_planes`]; with `fast`, the logs by the bf16 inference
    /// path's vectorised `ln(1 + x)` ([`crate::fast_math`], relative error below 2e-7).
    pub(crate) fn forward_planes_with(
        &self,
        data: &[f32],
        n: usize,
        h: usize,
        w: usize,
        fast: bool,
    ) -> (Vec<f32>, Vec<f32>) {
        let mut out = vec![0.0; data.len()];
        let scales = self.plane_scales(data, n, h, w);
        self.write_planes(&mut out, data, &scales, h * w, fast);
        (out, scales)
    }

    /// [`InputNormalisation::forward_planes_with`] in place: `data` becomes the preprocessed
    /// values (bit for bit the same), so an input needs no second copy of its size. Returns the
    /// per-plane scales.
    pub(crate) fn forward_planes_in_place(
        &self,
        data: &mut [f32],
        n: usize,
        h: usize,
        w: usize,
        fast: bool,
    ) -> Vec<f32> {
        let hw = h * w;
        let scales = self.plane_scales(data, n, h, w);
        if hw > 0 {
            // every value depends on its own raw value alone: a block of them at a time is
            // copied aside (on the stack) and written back preprocessed
            const BLOCK: usize = 4096;
            data.par_chunks_mut(hw).enumerate().for_each(|(p, plane)| {
                let mut raw = [0.0f32; BLOCK];
                for block in plane.chunks_mut(BLOCK) {
                    let raw = &mut raw[..block.len()];
                    raw.copy_from_slice(block);
                    self.write_plane(p, block, raw, &scales, fast);
                }
            });
        }
        scales
    }

    /// Per plane of `n x 11 x h x w` raw inputs, the scale a log channel is divided by.
    fn plane_scales(&self, data: &[f32], n: usize, h: usize, w: usize) -> Vec<f32> {
        let hw = h * w;
        let c = CHANNELS;
        // Per plane, the scale a log channel is divided by before log(1 + x): 1, except
        // depth under the relative encoding (a constant of the image: no gradient through it).
        // Colour under the exposure encoding: log(1 + k c) = log(1 + c / (1 / k)).
        // the images' exposures and median depths, side by side
        let (exposure, median): (Vec<f32>, Vec<f32>) = rayon::join(
            || {
                (0..n)
                    .map(|i| match self.colour {
                        ColourEncoding::Exposure if hw > 0 => {
                            1.0 / exposure_scale(&data[i * CHANNELS * hw..][..3 * hw], w, h)
                        }
                        _ => 1.0,
                    })
                    .collect()
            },
            || {
                (0..n)
                    .map(|i| match self.depth {
                        DepthEncoding::RelativeLog1p if hw > 0 => {
                            median_positive_depth(&data[(i * CHANNELS + DEPTH_CHANNEL) * hw..][..hw])
                        }
                        _ => 1.0,
                    })
                    .collect()
            },
        );
        (0..n * c)
            .map(|p| match p % CHANNELS {
                DEPTH_CHANNEL => median[p / CHANNELS],
                0..=2 => exposure[p / CHANNELS],
                _ => 1.0,
            })
            .collect()
    }

    /// Every plane of `out` preprocessed from the same plane of `data`.
    fn write_planes(&self, out: &mut [f32], data: &[f32], scales: &[f32], hw: usize, fast: bool) {
        if hw > 0 {
            out.par_chunks_mut(hw)
                .enumerate()
                .for_each(|(p, o)| self.write_plane(p, o, &data[p * hw..][..hw], scales, fast));
        }
    }

    /// Plane `p` (of `n x 11`) preprocessed from its raw values `s` into `o`.
    fn write_plane(&self, p: usize, o: &mut [f32], s: &[f32], scales: &[f32], fast: bool) {
        match self.channel(p % CHANNELS) {
            Some((m, sd)) => o.iter_mut().zip(s).for_each(|(o, &v)| *o = (v - m) / sd),
            None if fast => crate::fast_math::log1p_plane(o, s, scales[p]),
            None => {
                let k = scales[p];
                o.iter_mut().zip(s).for_each(|(o, &v)| *o = (v.max(0.0) / k).ln_1p())
            }
        }
    }

    /// Preprocesses raw (linear) network inputs, differentiably (colour gradients flow
    /// back to the rendered image in training).
    pub fn apply<T: Tape<f32, Cpu>>(&self, x: FeatureMap<T>) -> Result<FeatureMap<T>> {
        let [n, c, h, w] = x.shape();
        if c != CHANNELS {
            return Err(NnError::shape("network input buffers", format!("N x {CHANNELS} x H x W"), &x.shape()));
        }
        let hw = h * w;
        let (data, _, grad, tape) = x.into_parts();
        let (out, scales) = self.forward_planes(&data, n, h, w);
        let stats: Vec<Option<(f32, f32)>> = (0..CHANNELS).map(|c| self.channel(c)).collect();
        let wants = grad.is_some();
        Ok(unary_op(grad, tape, out, [n, c, h, w], wants, move |dy, dx| {
            if let Some(dx) = dx {
                dx.accumulate(data.len(), |d| {
                    d.par_chunks_mut(hw.max(1)).enumerate().for_each(|(p, dp)| {
                        let s = &data[p * hw..][..hw];
                        let g = &dy[p * hw..][..hw];
                        match stats[p % CHANNELS] {
                            Some((_, sd)) => dp.iter_mut().zip(g).for_each(|(d, &g)| *d += g / sd),
                            None => {
                                let k = scales[p];
                                dp.iter_mut().zip(g.iter().zip(s)).for_each(|(d, (&g, &v))| {
                                    if v > 0.0 {
                                        *d += g / (k + v);
                                    }
                                })
                            }
                        }
                    })
                })
            }
        }))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::feature_map::testing::*;
    use proptest::prelude::Just;

    proptest::proptest! {
        /// The two-pass median equals the plain selection on any plane, misses (0),
        /// negatives and non-finite values included.
        #[test]
        fn median_by_buckets_equals_the_selection(v in proptest::collection::vec(
            proptest::prop_oneof![
                Just(0.0f32), Just(f32::NAN), Just(f32::INFINITY), -10.0f32..10.0, 0.0f32..1e6, 1.0f32..1.001
            ],
            0..400,
        )) {
            let mut p: Vec<f32> = v.iter().copied().filter(|d| *d > 0.0 && d.is_finite()).collect();
            let want = if p.is_empty() {
                1.0
            } else {
                let k = p.len() / 2;
                *p.select_nth_unstable_by(k, |a, b| a.total_cmp(b)).1
            };
            proptest::prop_assert_eq!(median_positive_depth(&v).to_bits(), want.to_bits());
        }
    }

    /// The in-place preprocessing writes exactly the values (and scales) of the one that
    /// allocates, for every encoding, both log paths and a batch of two, on planes larger than
    /// the block it works in.
    #[test]
    fn preprocessing_in_place_equals_the_allocating_one_bit_for_bit() {
        let (n, h, w) = (2, 67, 71);
        let x: Vec<f32> = values(n * CHANNELS * h * w, 11).iter().map(|v| v * 3.0 + 0.2).collect();
        for depth in [DepthEncoding::Log1p, DepthEncoding::RelativeLog1p] {
            for colour in [ColourEncoding::Log1p, ColourEncoding::Exposure] {
                let norm = InputNormalisation { depth, colour, ..InputNormalisation::default() };
                for fast in [false, true] {
                    let (want, want_scales) = norm.forward_planes_with(&x, n, h, w, fast);
                    let mut got = x.clone();
                    let scales = norm.forward_planes_in_place(&mut got, n, h, w, fast);
                    let bits = |v: &[f32]| v.iter().map(|a| a.to_bits()).collect::<Vec<_>>();
                    assert_eq!(bits(&got), bits(&want), "{depth:?} {colour:?} fast {fast}");
                    assert_eq!(bits(&scales), bits(&want_scales));
                }
            }
        }
    }

    #[test]
    fn statistics_standardise_the_training_set() {
        let (n, h, w) = (2, 4, 5);
        let x: Vec<f32> = values(n * CHANNELS * h * w, 3).iter().map(|v| v * 3.0 + 1.5).collect();
        let mut st = NormalisationStatistics::default();
        st.add(&x, n, h, w).unwrap();
        let norm = st.finish();
        norm.validate().unwrap();
        let f = FeatureMap::from_vec(x, [n, CHANNELS, h, w], NoneTape).unwrap();
        let y = norm.apply(f).unwrap();
        for &c in &STANDARDISED_CHANNELS {
            let vals: Vec<f64> = (0..n)
                .flat_map(|i| y.data()[(i * CHANNELS + c) * h * w..][..h * w].to_vec())
                .map(|v| v as f64)
                .collect();
            let m = vals.iter().sum::<f64>() / vals.len() as f64;
            let v = vals.iter().map(|a| (a - m) * (a - m)).sum::<f64>() / vals.len() as f64;
            assert!(m.abs() < 1e-4 && (v - 1.0).abs() < 1e-3, "channel {c}: {m} {v}");
        }
    }

    #[test]
    fn gradient_matches_finite_differences() {
        let norm = InputNormalisation {
            mean: [0.1, 0.2, 0.3, 0.0, 0.0, 0.0, 0.5],
            std: [0.5, 2.0, 1.0, 1.0, 0.3, 1.0, 0.25],
            depth: DepthEncoding::Log1p,
            colour: ColourEncoding::Log1p,
        };
        let shape = [1, CHANNELS, 2, 3];
        let x: Vec<f32> = values(66, 8).iter().map(|v| v * 2.0 + 0.5).collect();
        let r = |i: usize| (i % 5) as f32 - 2.0;
        let (_, _, dx) = grad_through(x.clone(), shape, r, |f| norm.apply(f).unwrap());
        let r64: Vec<f64> = (0..66).map(|i| r(i) as f64).collect();
        let reference = |v: &[f64]| -> Vec<f64> {
            v.iter()
                .enumerate()
                .map(|(i, &a)| match norm.channel(i / 6 % CHANNELS) {
                    Some((m, s)) => (a - m as f64) / s as f64,
                    None => a.max(0.0).ln_1p(),
                })
                .collect()
        };
        assert_close(&dx, &fd_grad(&x, &r64, reference), 1e-4, "dx");
    }

    #[test]
    fn relative_depth_is_the_same_for_a_scene_at_any_scale_and_its_gradient_checks() {
        let (h, w) = (3, 4);
        let hw = h * w;
        let norm = InputNormalisation { depth: DepthEncoding::RelativeLog1p, ..InputNormalisation::default() };
        let mut x: Vec<f32> = values(2 * CHANNELS * hw, 5).iter().map(|v| v.abs() * 4.0 + 0.1).collect();
        // Image 1 has misses (depth 0) in its depth plane.
        for v in &mut x[(CHANNELS + DEPTH_CHANNEL) * hw..][..3] {
            *v = 0.0;
        }
        let run = |x: Vec<f32>| norm.apply(FeatureMap::from_vec(x, [2, CHANNELS, h, w], NoneTape).unwrap()).unwrap();
        let base = run(x.clone());
        let mut scaled = x.clone();
        for i in 0..2 {
            for v in &mut scaled[(i * CHANNELS + DEPTH_CHANNEL) * hw..][..hw] {
                *v *= 100.0;
            }
        }
        let y = run(scaled);
        for (a, b) in base.data().iter().zip(y.data()) {
            assert!((a - b).abs() <= 1e-5 * (1.0 + a.abs()), "{a} {b}");
        }
        // The median depth maps to log 2; misses stay 0; log1p gives something else.
        let d0 = &x[DEPTH_CHANNEL * hw..][..hw];
        let med = median_positive_depth(d0);
        let i = d0.iter().position(|&v| v == med).unwrap();
        assert!((base.data()[DEPTH_CHANNEL * hw + i] - std::f32::consts::LN_2).abs() < 1e-6);
        assert!(base.data()[(CHANNELS + DEPTH_CHANNEL) * hw..][..3].iter().all(|&v| v == 0.0));
        let old = InputNormalisation::default()
            .apply(FeatureMap::from_vec(x.clone(), [2, CHANNELS, h, w], NoneTape).unwrap());
        assert_ne!(old.unwrap().data()[DEPTH_CHANNEL * hw + i], base.data()[DEPTH_CHANNEL * hw + i]);
        assert_eq!(median_positive_depth(&[0.0, 0.0]), 1.0);
        assert_eq!(median_positive_depth(&[3.0, 0.0, 1.0, 2.0]), 2.0);
        // The gradient treats the image's median as a constant (1 / (d_med + d)).
        let shape = [1, CHANNELS, h, w];
        let one = x[..CHANNELS * hw].to_vec();
        let r = |i: usize| (i % 5) as f32 - 2.0;
        let (_, _, dx) = grad_through(one.clone(), shape, r, |f| norm.apply(f).unwrap());
        let med1 = median_positive_depth(&one[DEPTH_CHANNEL * hw..][..hw]) as f64;
        for p in 0..hw {
            let i = DEPTH_CHANNEL * hw + p;
            let want = r(i) as f64 / (med1 + one[i] as f64);
            assert!((dx[i] as f64 - want).abs() < 1e-5, "{} {want}", dx[i]);
        }
    }

    #[test]
    fn normalisation_written_before_the_depth_choice_reads_as_log1p() {
        let old = r#"{"mean":[0,0,0,0,0,0,0],"std":[1,1,1,1,1,1,1]}"#;
        let n: InputNormalisation = serde_json::from_str(old).unwrap();
        assert_eq!(n.depth, DepthEncoding::Log1p);
        let new = serde_json::to_string(&InputNormalisation { depth: DepthEncoding::RelativeLog1p, ..n }).unwrap();
        assert!(new.contains("relative-log1p"), "{new}");
    }

    #[test]
    fn exposure_encoded_colour_is_the_same_at_any_exposure_and_its_gradient_checks() {
        let (h, w) = (20, 18); // partial 16 x 16 blocks at the borders
        let hw = h * w;
        let norm = InputNormalisation { colour: ColourEncoding::Exposure, ..InputNormalisation::default() };
        let x: Vec<f32> = values(CHANNELS * hw, 9).iter().map(|v| v.abs() * 2.0).collect();
        let run = |x: Vec<f32>| norm.apply(FeatureMap::from_vec(x, [1, CHANNELS, h, w], NoneTape).unwrap()).unwrap();
        let base = run(x.clone());
        for k in [1e-3f32, 0.1, 10.0, 1e4] {
            let mut scaled = x.clone();
            for v in &mut scaled[..3 * hw] {
                *v *= k;
            }
            for (a, b) in base.data().iter().zip(run(scaled).data()) {
                assert!((a - b).abs() <= 1e-4 * (1.0 + a.abs()), "{k}: {a} {b}");
            }
        }
        // The scale maps the geometric-mean block luminance to the key; black gives 1.
        let grey = vec![0.5f32; 3 * hw];
        assert!((exposure_scale(&grey, w, h) - EXPOSURE_KEY / 0.5).abs() < 1e-5);
        assert_eq!(exposure_scale(&vec![0.0; 3 * hw], w, h), 1.0);
        let mut fire = grey.clone();
        fire[7] = f32::INFINITY;
        assert!(exposure_scale(&fire, w, h).is_finite());
        // The gradient treats k as a constant: d/dc log(1 + k c) = k / (1 + k c).
        let r = |i: usize| (i % 7) as f32 - 3.0;
        let (_, _, dx) = grad_through(x.clone(), [1, CHANNELS, h, w], r, |f| norm.apply(f).unwrap());
        let k = exposure_scale(&x[..3 * hw], w, h) as f64;
        for i in [0, 5, hw + 3, 2 * hw + 11] {
            let want = r(i) as f64 * k / (1.0 + k * x[i] as f64);
            assert!((dx[i] as f64 - want).abs() < 1e-4 * (1.0 + want.abs()), "{i}: {} {want}", dx[i]);
        }
        let old: InputNormalisation =
            serde_json::from_str(r#"{"mean":[0,0,0,0,0,0,0],"std":[1,1,1,1,1,1,1]}"#).unwrap();
        assert_eq!(old.colour, ColourEncoding::Log1p);
    }
}
