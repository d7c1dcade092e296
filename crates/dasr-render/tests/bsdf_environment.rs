//! The environment light: radiance by elevation, and importance sampling
//! whose reported pdf is `pdf(dir)`, integrates to 1, matches the sample
//! histogram (chi-square), and gives unbiased estimates of the environment's
//! power; `average_radiance` is the true sphere average.

mod bsdf_common;

use std::f32::consts::PI;

use bsdf_common::{chi_square, integrate_sphere, integrate_sphere3, Rng};
use dasr_render::Environment;
use glam::{Vec2, Vec3};
use proptest::prelude::*;

fn sky() -> Environment {
    Environment::Sky {
        zenith: Vec3::new(0.3, 0.5, 1.6),
        horizon: Vec3::new(0.9, 0.9, 1.0),
        ground: Vec3::new(0.2, 0.15, 0.1),
    }
}

fn environments() -> Vec<(&'static str, Environment)> {
    vec![
        ("constant", Environment::Constant(Vec3::new(0.5, 1.0, 2.0))),
        ("sky", sky()),
        ("sky dark horizon", Environment::Sky { zenith: Vec3::splat(3.0), horizon: Vec3::ZERO, ground: Vec3::ZERO }),
        (
            "sky bright horizon",
            Environment::Sky { zenith: Vec3::splat(0.1), horizon: Vec3::splat(2.0), ground: Vec3::splat(0.5) },
        ),
        ("black sky", Environment::Sky { zenith: Vec3::ZERO, horizon: Vec3::ZERO, ground: Vec3::ZERO }),
    ]
}

/// Swaps y and z, so the histogram's polar axis is the sky's +Y and the
/// horizon falls on a bin boundary.
fn swap_yz(d: Vec3) -> Vec3 {
    Vec3::new(d.x, d.z, d.y)
}

#[test]
fn sky_radiance_follows_elevation() {
    let e = sky();
    let Environment::Sky { zenith, horizon, ground } = e.clone() else { unreachable!() };
    assert!((e.eval(Vec3::Y) - zenith).abs().max_element() < 1e-6);
    assert!((e.eval(Vec3::new(1.0, 1e-6, 0.0)) - horizon).abs().max_element() < 1e-5);
    assert_eq!(e.eval(-Vec3::Y), ground);
    assert_eq!(e.eval(Vec3::new(0.0, -0.1, 1.0)), ground);
    // Halfway up (y = 0.5) is halfway between horizon and zenith; length doesn't matter.
    let mid = e.eval(Vec3::new(3f32.sqrt(), 1.0, 0.0) * 7.0);
    assert!((mid - (horizon + zenith) * 0.5).abs().max_element() < 1e-5, "{mid}");
    let c = Environment::Constant(Vec3::splat(0.7));
    assert_eq!(c.eval(Vec3::new(0.3, -0.2, 0.9)), Vec3::splat(0.7));
}

#[test]
fn samples_report_their_pdf_and_radiance() {
    let mut rng = Rng(21);
    for (name, e) in environments() {
        for _ in 0..5000 {
            let (d, l, p) = e.sample(rng.vec2());
            assert!((d.length() - 1.0).abs() < 1e-5, "{name}: {d}");
            assert!(p > 0.0 && p.is_finite(), "{name}: pdf {p}");
            assert!((p - e.pdf(d)).abs() <= 1e-5 * p, "{name}: {p} vs {}", e.pdf(d));
            assert_eq!(l, e.eval(d), "{name}");
        }
    }
}

#[test]
fn pdf_integrates_to_one() {
    for (name, e) in environments() {
        let total = integrate_sphere(400, 400, |d| e.pdf(swap_yz(d)) as f64);
        assert!((total - 1.0).abs() < 2e-3, "{name}: ∫pdf = {total}");
    }
}

#[test]
fn samples_follow_the_pdf_chi_square() {
    let mut rng = Rng(22);
    for (name, e) in environments() {
        let (chi2, dof, z) =
            chi_square(100_000, 16, 32, 12, || Some(swap_yz(e.sample(rng.vec2()).0)), |d| e.pdf(swap_yz(d)) as f64);
        assert!(z < 4.5, "{name}: chi2 = {chi2:.1} with {dof} dof (z = {z:.2})");
    }
}

#[test]
fn average_radiance_is_the_sphere_mean_and_sampling_estimates_it() {
    let mut rng = Rng(23);
    for (name, e) in environments() {
        let g = integrate_sphere3(400, 400, |d| e.eval(swap_yz(d)));
        let grid_mean = Vec3::new(g[0] as f32, g[1] as f32, g[2] as f32) / (4.0 * PI);
        let avg = e.average_radiance();
        assert!(
            (grid_mean - avg).abs().max_element() < 2e-3 * avg.max_element().max(1.0),
            "{name}: {grid_mean} vs {avg}"
        );
        // Importance-sampled estimate of the sphere mean: E[L / pdf] / 4π.
        let n = 50_000;
        let mut sum = Vec3::ZERO;
        let mut sq = 0.0f64;
        for _ in 0..n {
            let (_, l, p) = e.sample(rng.vec2());
            let x = l / (p * 4.0 * PI);
            sum += x;
            sq += (x.max_element() as f64).powi(2);
        }
        let mean = sum / n as f32;
        let se = ((sq / n as f64 - (mean.max_element() as f64).powi(2)).max(0.0) / n as f64).sqrt() as f32;
        assert!((mean - avg).abs().max_element() <= 4.0 * se + 1e-4, "{name}: MC {mean} vs {avg} (se {se})");
    }
}

#[test]
fn bad_parameters_and_directions_stay_finite() {
    let bad = Environment::Sky { zenith: Vec3::NAN, horizon: Vec3::splat(f32::INFINITY), ground: Vec3::splat(-1.0) };
    let c = Environment::Constant(Vec3::new(f32::NAN, -2.0, 1.0));
    let mut rng = Rng(24);
    for e in [bad, c] {
        assert!(e.average_radiance().is_finite());
        for _ in 0..100 {
            let (d, l, p) = e.sample(rng.vec2());
            assert!(d.is_finite() && l.is_finite() && l.min_element() >= 0.0 && p > 0.0 && p.is_finite());
        }
        for d in [Vec3::ZERO, Vec3::NAN, Vec3::Y * 1e30] {
            assert!(e.eval(d).is_finite());
            assert!(e.pdf(d).is_finite());
        }
    }
}

proptest! {
    #[test]
    fn any_sample_is_finite(ux in 0.0f32..1.0, uy in 0.0f32..1.0, z in 0.0f32..10.0, h in 0.0f32..10.0, g in 0.0f32..10.0) {
        let e = Environment::Sky { zenith: Vec3::splat(z), horizon: Vec3::splat(h), ground: Vec3::splat(g) };
        let (d, l, p) = e.sample(Vec2::new(ux, uy));
        prop_assert!((d.length() - 1.0).abs() < 1e-4);
        prop_assert!(l.is_finite() && p > 0.0 && p.is_finite());
        prop_assert!((p - e.pdf(d)).abs() <= 1e-5 * p);
    }
}
