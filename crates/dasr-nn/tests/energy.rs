//! A denoiser moves light around its footprint, never creates it: every denoised value is at
//! most `FOOTPRINT_ENERGY_FACTOR` times the largest input radiance of its channel within the
//! kernels' footprint (property test over random inputs with bright black-albedo emitters),
//! and with the emission kept out of the filtered signal a dim pale pixel beside an emitter
//! stays dim whatever the kernels weigh.

use dasr_nn::kernel_prediction::FOOTPRINT_ENERGY_FACTOR;
use dasr_nn::prelude::*;
use dfdx::prelude::*;
use proptest::prelude::*;

const C: usize = 12;

/// An `h x w` 12-channel input: dim pale surfaces (albedo 0.8, colour `dim`), and an
/// emitter (albedo 0, colour and emission `radiance`) over the pixels `lamp(x, y)` says.
fn scene(h: usize, w: usize, dim: f32, radiance: f32, lamp: impl Fn(usize, usize) -> bool) -> (Vec<f32>, Vec<f32>) {
    let hw = h * w;
    let mut x = vec![0.0f32; C * hw];
    let mut emission = vec![0.0f32; 3 * hw];
    for y in 0..h {
        for xx in 0..w {
            let p = y * w + xx;
            let on = lamp(xx, y);
            for c in 0..3 {
                x[c * hw + p] = if on { radiance } else { dim };
                x[(3 + c) * hw + p] = if on { 0.0 } else { 0.8 };
                emission[c * hw + p] = if on { radiance } else { 0.0 };
            }
            x[8 * hw + p] = 1.0; // normal z
            x[9 * hw + p] = 2.0; // depth
            x[10 * hw + p] = 1.0; // visibility
            x[11 * hw + p] = dasr_nn::sample_count::spp_feature(4.0);
        }
    }
    (x, emission)
}

fn window_max(colour: &[f32], h: usize, w: usize, x0: usize, y0: usize, r: usize) -> f32 {
    let mut m = 0.0f32;
    for y in y0.saturating_sub(r)..(y0 + r + 1).min(h) {
        for x in x0.saturating_sub(r)..(x0 + r + 1).min(w) {
            m = m.max(colour[y * w + x]);
        }
    }
    m
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 12, ..ProptestConfig::default() })]

    #[test]
    fn no_denoised_value_exceeds_twice_the_brightest_input_in_its_footprint(
        seed in 0u64..1000,
        h in 8usize..40,
        w in 8usize..40,
        lamp_x in 0usize..30,
        lamp_y in 0usize..30,
        radiance in 1.0f32..200.0,
        dim in 0.0f32..0.3,
        kept_out in any::<bool>(),
    ) {
        let dev = Cpu::default();
        let den = Denoiser::<CpuKernelSppDenoiser>::new(&dev, seed, InputNormalisation::default()).unwrap();
        let (x, emission) = scene(h, w, dim, radiance, |xx, y| xx >= lamp_x && xx < lamp_x + 6 && y >= lamp_y && y < lamp_y + 3);
        let t: Tensor4 = dev.tensor_from_vec(x.clone(), (1, C, h, w));
        let out = den.denoise_with_emission(&t, kept_out.then_some(&emission[..])).unwrap().as_vec();
        let r = CpuKernelSppDenoiser::KERNELS.unwrap().footprint_radius();
        let hw = h * w;
        for c in 0..3 {
            for y in 0..h {
                for xx in 0..w {
                    let v = out[c * hw + y * w + xx];
                    let cap = FOOTPRINT_ENERGY_FACTOR * window_max(&x[c * hw..(c + 1) * hw], h, w, xx, y, r);
                    prop_assert!(v.is_finite() && v <= cap, "({xx}, {y}) channel {c}: {v} above {cap}");
                }
            }
        }
    }
}

/// A radiance-12 lamp (black albedo) beside a dim pale wall, denoised by untrained networks
/// with the emission kept out (`apart = false`) or filtered apart: `check(lamp, value)` on
/// every output value.
fn beside_a_lamp(apart: bool, check: impl Fn(bool, f32, &str)) {
    let dev = Cpu::default();
    let (h, w) = (32usize, 32usize);
    let (dim, radiance) = (0.01f32, 12.0f32);
    let (x, emission) = scene(h, w, dim, radiance, |xx, y| (10..22).contains(&xx) && (12..16).contains(&y));
    let t: Tensor4 = dev.tensor_from_vec(x.clone(), (1, C, h, w));
    let hw = h * w;
    for seed in 0..4 {
        let den = Denoiser::<CpuKernelSppDenoiser>::new(&dev, seed, InputNormalisation::default())
            .unwrap()
            .with_emission_apart(apart);
        let out = den.denoise_with_emission(&t, Some(&emission)).unwrap().as_vec();
        for p in 0..hw {
            for c in 0..3 {
                check(emission[p] > 0.0, out[c * hw + p], &format!("seed {seed}, pixel {p} channel {c}"));
            }
        }
    }
}

#[test]
fn with_the_emission_kept_out_a_dim_pixel_beside_an_emitter_stays_dim() {
    beside_a_lamp(false, |lamp, v, at| {
        if lamp {
            // the emitter keeps its own radiance (its reflected part is black)
            assert!((v - 12.0).abs() < 1e-3 * 12.0, "{at}: lamp pixel {v}");
        } else {
            // convex kernels and one blend of dim values: at most twice the dim input
            assert!(v <= 2.0 * 0.01 + 1e-6, "{at}: {v} from a 0.01 input");
        }
    });
}

#[test]
fn with_the_emission_filtered_apart_a_dim_pixel_beside_an_emitter_stays_dim() {
    beside_a_lamp(true, |lamp, v, at| {
        if lamp {
            // the emitter's filtered emission: a convex combination of its neighbourhood's
            // emission (twice it at most, with the blend of scales)
            assert!((0.0..=2.0 * 12.0 + 1e-3).contains(&v), "{at}: lamp pixel {v}");
        } else {
            // no emission reaches a pixel that sees no emitter
            assert!(v <= 2.0 * 0.01 + 1e-6, "{at}: {v} from a 0.01 input");
        }
    });
}
