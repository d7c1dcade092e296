//! The baseline samplers: exact budgets (proptest), fallbacks, bad input, the
//! cross-bilateral filter's invariants, SURE's unbiasedness, and the EQ search.

use dasr_baselines::*;
use dasr_render::RenderBuffers;
use glam::Vec3;
use proptest::prelude::*;
use rand::{Rng, SeedableRng};
use rand_pcg::Pcg64;

/// A 1-spp render of `w` x `h` from per-pixel colour, albedo and depth.
fn render(w: u32, h: u32, color: impl Fn(u32, u32) -> Vec3, albedo: impl Fn(u32, u32) -> Vec3) -> RenderBuffers {
    let mut b = RenderBuffers::new(w, h);
    for y in 0..h {
        for x in 0..w {
            let i = (y * w + x) as usize;
            let c = color(x, y);
            b.spp[i] = 1;
            b.color_sum[i] = c;
            b.color_sq_sum[i] = c * c;
            b.albedo_sum[i] = albedo(x, y);
            b.normal_sum[i] = Vec3::Z;
            b.depth_sum[i] = 2.0;
        }
    }
    b
}

fn strategies() -> Vec<SamplingStrategy> {
    vec![
        SamplingStrategy::Uniform,
        SamplingStrategy::Variance(VarianceConfig::default()),
        SamplingStrategy::Variance(VarianceConfig { relative: false, per_channel: true }),
        SamplingStrategy::Sure(SureConfig::default()),
    ]
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 64, ..ProptestConfig::default() })]

    #[test]
    fn distribute_meets_the_budget_exactly_and_respects_the_cap(
        weights in prop::collection::vec(prop_oneof![Just(0.0f32), 0.0f32..1.0, 0.0f32..1.0e6], 1..200),
        per_pixel in 0u32..8, cap in prop::option::of(8u32..40),
    ) {
        let total = per_pixel as u64 * weights.len() as u64;
        let counts = distribute(&weights, total, cap).unwrap();
        prop_assert_eq!(counts.iter().map(|&c| c as u64).sum::<u64>(), total);
        if let Some(cap) = cap {
            prop_assert!(counts.iter().all(|&c| c <= cap));
        }
        // Rounding moves no pixel by more than one sample from its share
        // (without a cap, where shares are exact proportions).
        if cap.is_none() {
            let sum: f64 = weights.iter().map(|&w| w as f64).sum();
            for (c, w) in counts.iter().zip(&weights) {
                let share = if sum > 0.0 { total as f64 * *w as f64 / sum } else { total as f64 / weights.len() as f64 };
                prop_assert!((*c as f64 - share).abs() < 1.0 + 1e-6, "count {c} share {share}");
            }
        }
    }

    #[test]
    fn every_sampler_meets_the_budget_on_random_renders(seed in any::<u64>(), w in 1u32..24, h in 1u32..16, budget in 0u32..6) {
        let mut rng = Pcg64::seed_from_u64(seed);
        let vals: Vec<Vec3> = (0..w * h).map(|_| Vec3::new(rng.gen::<f32>(), rng.gen::<f32>() * 10.0, if rng.gen_bool(0.05) { 1.0e6 } else { 0.1 })).collect();
        let alb: Vec<Vec3> = (0..w * h).map(|_| Vec3::splat(rng.gen::<f32>())).collect();
        let b = render(w, h, |x, y| vals[(y * w + x) as usize], |x, y| alb[(y * w + x) as usize]);
        let input = InitialRender::from_buffers(&b).unwrap();
        for s in strategies() {
            let map = s.map(&input, budget, Some(63)).unwrap();
            prop_assert_eq!(map.len(), (w * h) as usize);
            prop_assert_eq!(map.iter().map(|&c| c as u64).sum::<u64>(), budget as u64 * (w * h) as u64, "{}", s.name());
            prop_assert!(map.iter().all(|&c| c <= 63));
        }
    }
}

#[test]
fn noise_free_images_fall_back_to_uniform() {
    let b = render(16, 8, |_, _| Vec3::splat(0.3), |_, _| Vec3::splat(0.5));
    let input = InitialRender::from_buffers(&b).unwrap();
    for s in strategies() {
        let map = s.map(&input, 3, None).unwrap();
        assert!(map.iter().all(|&c| c == 3), "{}: {map:?}", s.name());
    }
}

#[test]
fn non_finite_inputs_are_errors_naming_the_buffer() {
    let mut b = render(4, 3, |_, _| Vec3::ONE, |_, _| Vec3::ONE);
    b.color_sum[5].y = f32::NAN;
    let e = InitialRender::from_buffers(&b).unwrap_err().to_string();
    assert!(e.contains("'colour'") && e.contains("(1, 1)"), "{e}");
    let mut b = render(4, 3, |_, _| Vec3::ONE, |_, _| Vec3::ONE);
    b.depth_sum[11] = f32::INFINITY;
    assert!(InitialRender::from_buffers(&b).unwrap_err().to_string().contains("'depth'"));
    let mut b = render(4, 3, |_, _| Vec3::ONE, |_, _| Vec3::ONE);
    b.albedo_sum[0].x = f32::NEG_INFINITY;
    assert!(InitialRender::from_buffers(&b).unwrap_err().to_string().contains("'albedo'"));
    let mut b = render(4, 3, |_, _| Vec3::ONE, |_, _| Vec3::ONE);
    b.spp[2] = 0;
    assert!(matches!(InitialRender::from_buffers(&b), Err(BaselineError::Shape(_))));
    assert!(distribute(&[1.0, f32::NAN], 4, None).is_err());
    assert!(distribute(&[1.0, 1.0], 10, Some(4)).is_err(), "10 samples cannot fit 2 pixels capped at 4");
}

#[test]
fn variance_sampler_puts_samples_where_the_noise_is() {
    let mut rng = Pcg64::seed_from_u64(1);
    let noise: Vec<f32> = (0..64 * 32).map(|_| rng.gen::<f32>()).collect();
    // Right half: noisy values around 0.5; left half: a constant 0.5.
    let b = render(
        64,
        32,
        |x, y| Vec3::splat(if x >= 32 { 2.0 * noise[(y * 64 + x) as usize] * 0.5 } else { 0.5 }),
        |_, _| Vec3::splat(0.5),
    );
    let input = InitialRender::from_buffers(&b).unwrap();
    for s in [SamplingStrategy::Variance(VarianceConfig::default()), SamplingStrategy::Sure(SureConfig::default())] {
        let map = s.map(&input, 3, None).unwrap();
        let (left, right): (u32, u32) = (0..64 * 32).fold((0, 0), |(l, r), i| {
            if i % 64 < 28 {
                (l + map[i], r)
            } else if i % 64 >= 36 {
                (l, r + map[i])
            } else {
                (l, r)
            }
        });
        assert!(right > 4 * left.max(1), "{}: left {left} right {right}", s.name());
    }
}

fn guide_two_regions(w: u32, h: u32) -> Guide {
    let albedo: Vec<Vec3> =
        (0..w * h).map(|i| if i % w < w / 2 { Vec3::splat(0.1) } else { Vec3::splat(0.9) }).collect();
    let normal = vec![Vec3::Z; (w * h) as usize];
    let depth = vec![1.0; (w * h) as usize];
    Guide::new(w, h, &albedo, &normal, &depth, &BilateralParams::spatial(0.0))
}

#[test]
fn cross_bilateral_identity_constant_and_edges() {
    let (w, h) = (20u32, 10u32);
    let guide = guide_two_regions(w, h);
    let mut rng = Pcg64::seed_from_u64(2);
    let values: Vec<[f32; 1]> = (0..w * h).map(|_| [rng.gen::<f32>()]).collect();
    // Zero bandwidth: identity, self-weight 1.
    let (out, selfw) = cross_bilateral(&values, &guide, 0.0);
    assert_eq!(out, values);
    assert!(selfw.iter().all(|&s| s == 1.0));
    // A constant image stays constant (to rounding).
    let c: Vec<[f32; 1]> = vec![[0.37]; (w * h) as usize];
    let (out, selfw) = cross_bilateral(&c, &guide, 3.0);
    assert!(out.iter().all(|v| (v[0] - 0.37).abs() < 1e-6));
    assert!(selfw.iter().all(|&s| s > 0.0 && s < 1.0));
    // An edge in the guide is preserved: left values 0, right values 1.
    let step: Vec<[f32; 1]> = (0..w * h).map(|i| [if i % w < w / 2 { 0.0 } else { 1.0 }]).collect();
    let (out, _) = cross_bilateral(&step, &guide, 3.0);
    for y in 0..h {
        let (l, r) = (out[(y * w + w / 2 - 1) as usize][0], out[(y * w + w / 2) as usize][0]);
        assert!(l < 1e-6 && r > 1.0 - 1e-6, "edge blurred: {l} {r}");
    }
    // Without the guide edge the same step is blurred.
    let flat = Guide::new(
        w,
        h,
        &vec![Vec3::splat(0.5); 200],
        &vec![Vec3::Z; 200],
        &vec![1.0; 200],
        &BilateralParams::spatial(0.0),
    );
    let (out, _) = cross_bilateral(&step, &flat, 3.0);
    assert!(out[(w / 2 - 1) as usize][0] > 0.2);
}

/// SURE is an unbiased estimate of the filter's MSE: averaged over many noise
/// draws of a synthetic image with known per-pixel variance, it matches the
/// true MSE against the clean image.
#[test]
fn sure_matches_the_true_mse_on_average() {
    let (w, h) = (24u32, 16u32);
    let m = (w * h) as usize;
    let guide = guide_two_regions(w, h);
    let clean: Vec<Vec3> = (0..m)
        .map(|i| Vec3::splat(0.2 + 0.02 * (i % w as usize) as f32 + if i % w as usize >= 12 { 0.5 } else { 0.0 }))
        .collect();
    let sigma2: Vec<Vec3> = (0..m).map(|i| Vec3::splat(0.01 + 0.05 * ((i / w as usize) as f32 / h as f32))).collect();
    let mut rng = Pcg64::seed_from_u64(9);
    let draws = 400;
    let (mut sure_sum, mut mse_sum) = (vec![0.0f64; m], vec![0.0f64; m]);
    for _ in 0..draws {
        let noisy: Vec<Vec3> = (0..m)
            .map(|i| {
                let g = || {
                    // Box–Muller normal deviate.
                    let (u1, u2): (f32, f32) = (rng.gen::<f32>().max(1e-12), rng.gen());
                    (-2.0 * u1.ln()).sqrt() * (std::f32::consts::TAU * u2).cos()
                };
                let mut rng_g = g;
                clean[i] + Vec3::new(rng_g(), rng_g(), rng_g()) * sigma2[i].x.sqrt()
            })
            .collect();
        let vals: Vec<[f32; 3]> = noisy.iter().map(|c| c.to_array()).collect();
        let (f, selfw) = cross_bilateral(&vals, &guide, 2.0);
        for p in 0..m {
            let fp = Vec3::from_array(f[p]);
            let s = sure(fp, noisy[p], selfw[p], sigma2[p]);
            sure_sum[p] += (s.x + s.y + s.z) as f64;
            let e = fp - clean[p];
            mse_sum[p] += e.dot(e) as f64;
        }
    }
    let mean_sure: f64 = sure_sum.iter().sum::<f64>() / (m * draws) as f64;
    let mean_mse: f64 = mse_sum.iter().sum::<f64>() / (m * draws) as f64;
    // The per-pixel SURE has sd ~ 2σ²·√3 per draw; averaged over 400 draws and
    // 384 pixels, 3% of the MSE is several standard errors.
    assert!((mean_sure - mean_mse).abs() / mean_mse < 0.03, "SURE {mean_sure} vs true MSE {mean_mse}");
    // And per pixel it tracks the MSE (high where the variance is high).
    let top: f64 = (0..w as usize).map(|x| sure_sum[(h as usize - 1) * w as usize + x]).sum::<f64>();
    let bottom: f64 = (0..w as usize).map(|x| sure_sum[x]).sum::<f64>();
    assert!(top > 2.0 * bottom);
}

#[test]
fn the_few_spp_variant_uses_per_pixel_variance() {
    // 2 spp: per-pixel sample variance is available; pixel 5 alone is noisy.
    let mut b = render(8, 8, |_, _| Vec3::splat(0.5), |_, _| Vec3::splat(0.5));
    for i in 0..b.len() {
        b.spp[i] = 2;
        b.color_sum[i] = Vec3::splat(1.0);
        b.color_sq_sum[i] = Vec3::splat(0.5);
        b.albedo_sum[i] *= 2.0;
        b.normal_sum[i] *= 2.0;
        b.depth_sum[i] *= 2.0;
    }
    b.color_sq_sum[5] = Vec3::splat(0.5 + 0.5); // samples 0 and 1: var 0.5
    b.color_sum[5] = Vec3::splat(1.0);
    let input = InitialRender::from_buffers(&b).unwrap();
    assert_eq!(input.spp, 2);
    let map = SamplingStrategy::Variance(VarianceConfig::default()).map(&input, 2, None).unwrap();
    assert_eq!(map[5], 128, "all of the budget goes to the one noisy pixel: {map:?}");
}

#[test]
fn equal_quality_search_stops_at_the_first_count_meeting_the_target() {
    let errors = [9.0, 7.0, 6.5, 6.0, 5.9, 5.0];
    let mut rendered = 0;
    let r = equal_quality_spp::<()>(6.0, 6, |spp| {
        rendered = spp;
        Ok(errors[spp as usize - 1])
    })
    .unwrap();
    assert_eq!(r.spp, Some(4));
    assert_eq!(rendered, 4, "no count beyond the answer is rendered");
    assert_eq!(r.evaluations.len(), 4);
    let never = equal_quality_spp::<()>(1.0, 6, |spp| Ok(errors[spp as usize - 1])).unwrap();
    assert_eq!(never.spp, None);
    assert_eq!(never.evaluations.len(), 6);
}

/// Against the real renderer: the search renders exactly the answer's samples,
/// and its buffers equal a direct render at that count.
#[test]
fn equal_quality_uniform_renders_exactly_the_answer() {
    use dasr_render::{showcase, PreparedScene, RenderSettings, Renderer};
    let prepared = PreparedScene::new(&showcase::cornell_box()).unwrap();
    let settings = RenderSettings::new(16, 16).max_depth(3).seed(5);
    let renderer = Renderer::new(&prepared, settings);
    let reference = Renderer::new(&prepared, settings.seed(99)).render_uniform(256).unwrap().mean_color();
    let rmse = |b: &RenderBuffers| -> f64 {
        b.mean_color()
            .iter()
            .zip(&reference)
            .map(|(x, y)| {
                let d = *x - *y;
                ((d * d) / (*y * *y + Vec3::splat(0.01))).element_sum() as f64 / 3.0
            })
            .sum::<f64>()
            / reference.len() as f64
    };
    // Target: the error of an independent 6-spp render.
    let target = rmse(&Renderer::new(&prepared, settings.seed(1234)).render_uniform(6).unwrap());
    let (eq, buffers) = equal_quality_uniform(&renderer, target, 64, rmse).unwrap();
    let spp = eq.spp.expect("64 spp beats 6");
    assert!((2..=20).contains(&spp), "EQ spp {spp} for a 6-spp target");
    assert!(buffers.spp.iter().all(|&s| s == spp), "exactly the answer's samples were rendered");
    assert_eq!(buffers, renderer.render_uniform(spp).unwrap(), "the continued render is the direct one");
    let errors: Vec<f64> = eq.evaluations.iter().map(|e| e.1).collect();
    assert!(errors[..errors.len() - 1].iter().all(|&e| e > target) && *errors.last().unwrap() <= target);
}
