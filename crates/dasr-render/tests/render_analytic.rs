//! Scenes with a known answer, in the manner of pbrt-v4's integrator tests:
//! white furnaces (energy-conserving materials in a uniform environment
//! render the environment) and closed-form radiance, for every direct-light
//! strategy (MIS, BSDF sampling alone, light sampling alone).

mod render_support;

use dasr_render::shapes::{cuboid, quad};
use dasr_render::*;
use glam::Vec3;
use render_support::*;

const STRATEGIES: [LightStrategy; 3] = [LightStrategy::Mis, LightStrategy::BsdfOnly, LightStrategy::LightOnly];

fn furnace_scene(bsdf: Bsdf, env: f32) -> Scene {
    let mut s = Scene::default();
    let m = material(&mut s, bsdf, Vec3::ZERO);
    sphere(&mut s, Vec3::ZERO, 1.0, m, false);
    s.environment = Some(Environment::Constant(Vec3::splat(env)));
    s.camera =
        Camera { position: Vec3::new(0.0, 0.0, 4.0), target: Vec3::ZERO, vertical_fov_deg: 30.0, ..Camera::default() };
    s
}

/// A diffuse object of albedo 1 inside a uniform environment renders the
/// environment everywhere, whatever the strategy, including interreflection
/// between a sphere, a box and a (two-sided) floor.
#[test]
fn white_furnace_diffuse_with_interreflection() {
    let mut s = furnace_scene(Bsdf::Diffuse { albedo: Albedo::Constant(Vec3::ONE) }, 0.5);
    let m = 0;
    place(&mut s, cuboid(Vec3::new(1.05, -1.0, -0.5), Vec3::new(1.6, 0.2, 0.5), m));
    s.camera.vertical_fov_deg = 45.0;
    place(&mut s, quad(Vec3::new(0.0, -1.0, 0.0), Vec3::X * 3.0, -Vec3::Z * 3.0, m));
    for strategy in STRATEGIES {
        let b = render(&s, 24, 24, 16, |r| {
            r.max_depth = 64;
            r.strategy = strategy;
        });
        assert_eq!(b.invalid_samples, 0);
        let (mean, se) = mean_and_stderr(&b);
        // Paths longer than 64 segments are cut: their share is below 1e-4 here.
        assert_close(&format!("furnace {strategy:?}"), mean, 0.5, se, 5.0, 2e-3);
        if strategy == LightStrategy::BsdfOnly {
            // With albedo 1 every BSDF-sampled path keeps throughput 1 and ends in
            // the environment: each sample is exactly 0.5, unless it is cut at depth
            // 64 (rare: a shading-normal sample that enters a smooth sphere is
            // trapped inside). Allow that in at most 1% of pixels, one sample each.
            let off: Vec<usize> = (0..b.len()).filter(|&p| (b.mean_color()[p].x - 0.5).abs() > 1e-4).collect();
            assert!(off.len() <= b.len() / 100, "{} pixels differ from 0.5", off.len());
            for p in off {
                assert!((b.mean_color()[p].x - 0.5 * 15.0 / 16.0).abs() < 1e-4, "pixel {p}: {}", b.mean_color()[p]);
            }
        }
    }
}

/// A perfect mirror (conductor with F0 = 1) and smooth clear glass conserve
/// energy: each renders the environment.
#[test]
fn white_furnace_mirror_and_glass() {
    let cases = [
        ("mirror", Bsdf::Conductor { albedo: Albedo::Constant(Vec3::ONE), roughness: 0.0 }),
        ("glass", Bsdf::Dielectric { ior: 1.5, roughness: 0.0, tint: Vec3::ONE }),
    ];
    for (name, bsdf) in cases {
        let s = furnace_scene(bsdf, 0.8);
        let b = render(&s, 16, 16, 16, |r| r.max_depth = 64);
        assert_eq!(b.invalid_samples, 0);
        let (mean, se) = mean_and_stderr(&b);
        assert_close(name, mean, 0.8, se, 5.0, 4e-3);
    }
}

/// A diffuse surface of albedo 0.5 lining the inside of a closed emitter of
/// radiance 1: L = Le + ρ L, so L = 1 / (1 - ρ) = 2 at every pixel, for any
/// closed shape. With max_depth D the series stops: L = 2 (1 - 0.5^D).
#[test]
fn inside_an_emissive_sphere() {
    let mut s = Scene::default();
    let m = material(&mut s, Bsdf::Diffuse { albedo: Albedo::Constant(Vec3::splat(0.5)) }, Vec3::ONE);
    sphere(&mut s, Vec3::ZERO, 1.0, m, true);
    s.camera = Camera { position: Vec3::new(0.1, 0.2, 0.3), target: Vec3::new(0.0, 0.0, -1.0), ..Camera::default() };
    for strategy in STRATEGIES {
        for (depth, rr) in [(3u32, 100u32), (40, 3)] {
            let b = render(&s, 12, 12, 32, |r| {
                r.max_depth = depth;
                r.rr_depth = rr;
                r.strategy = strategy;
            });
            let want = 2.0 * (1.0 - 0.5f64.powi(depth as i32));
            let (mean, se) = mean_and_stderr(&b);
            assert_close(&format!("{strategy:?} depth {depth}"), mean, want, se, 5.0, 2e-3);
        }
    }
}

/// Radiance leaving the centre of a diffuse floor (albedo ρ) under a
/// parallel, downward-facing square emitter of radiance Le and half-size a at
/// height h (a black ceiling): L = ρ Le F, F the view factor of the square.
#[test]
fn floor_under_a_square_light() {
    let (rho, le, a, h) = (0.5f32, 2.0f32, 1.5f32, 1.0f32);
    let mut s = Scene::default();
    let floor = diffuse(&mut s, rho);
    let light = material(&mut s, Bsdf::Diffuse { albedo: Albedo::Constant(Vec3::ZERO) }, Vec3::splat(le));
    place(&mut s, quad(Vec3::ZERO, Vec3::X * 50.0, -Vec3::Z * 50.0, floor));
    place(&mut s, quad(Vec3::new(0.0, h, 0.0), Vec3::X * a, Vec3::Z * a, light));
    // A narrow camera looking straight down at the floor's centre from under the light.
    s.camera = Camera {
        position: Vec3::new(0.0, 0.9, 0.0),
        target: Vec3::ZERO,
        up: Vec3::Z,
        vertical_fov_deg: 2.0,
        ..Camera::default()
    };
    // View factor from a point to a parallel coaxial square (four corner rectangles).
    let x = (a / h) as f64;
    let k = x / (1.0 + x * x).sqrt();
    let f = 4.0 / (2.0 * std::f64::consts::PI) * 2.0 * k * (x / (1.0 + x * x).sqrt()).atan();
    let want = (rho * le) as f64 * f;
    for strategy in STRATEGIES {
        // max_depth 2: direct light only (the black light reflects nothing anyway).
        let b = render(&s, 8, 8, 64, |r| {
            r.max_depth = 2;
            r.strategy = strategy;
        });
        let (mean, se) = mean_and_stderr(&b);
        assert_close(&format!("{strategy:?}"), mean, want, se, 5.0, 2e-3);
    }
}

/// The three strategies agree on a Cornell box (all light paths, depth 5).
#[test]
fn strategies_agree_on_the_cornell_box() {
    let s = cornell_box();
    let results: Vec<(f64, f64)> = STRATEGIES
        .iter()
        .map(|&strategy| {
            let b = render(&s, 32, 32, 32, |r| r.strategy = strategy);
            assert_eq!(b.invalid_samples, 0);
            mean_and_stderr(&b)
        })
        .collect();
    let (m0, s0) = results[0];
    assert!(m0 > 0.05, "the box is lit: {m0}");
    for (i, &(m, se)) in results.iter().enumerate().skip(1) {
        let joint = (s0 * s0 + se * se).sqrt();
        assert_close(&format!("{:?} vs MIS", STRATEGIES[i]), m, m0, joint, 5.0, 1e-3);
    }
}
