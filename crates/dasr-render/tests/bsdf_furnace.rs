//! The BSDFs and environments inside the full renderer, against closed-form
//! answers: a smooth white plastic sphere and a textured white sphere in a
//! white furnace render the environment exactly; rough lobes never create
//! energy; a white floor under the sky renders h + 2(z − h)/3 for every
//! direct-light strategy (so environment sampling, its pdf and MIS agree).
//!
//! Tolerances: 5 standard errors of the image mean (from per-pixel sample
//! variances) plus a small absolute term for the tessellated sphere.

use dasr_render::render::{LightStrategy, PreparedScene, RenderSettings, Renderer};
use dasr_render::shapes::{quad, uv_sphere};
use dasr_render::{Albedo, Bsdf, Camera, Environment, Instance, Material, RenderBuffers, Scene, Texture};
use glam::{Affine3A, Vec3};

fn add(scene: &mut Scene, bsdf: Bsdf) -> u32 {
    scene.add_material(Material { name: "test".into(), bsdf, emission: Vec3::ZERO })
}

fn furnace(bsdf: Bsdf, env: f32) -> Scene {
    let mut s = Scene::default();
    let m = add(&mut s, bsdf);
    let mesh = s.add_mesh(uv_sphere(Vec3::ZERO, 1.0, 48, 24, m));
    s.add_instance(Instance::new(mesh, Affine3A::IDENTITY));
    s.environment = Some(Environment::Constant(Vec3::splat(env)));
    s.camera =
        Camera { position: Vec3::new(0.0, 0.0, 4.0), target: Vec3::ZERO, vertical_fov_deg: 30.0, ..Camera::default() };
    s
}

fn render(scene: &Scene, size: u32, spp: u32, max_depth: u32, strategy: LightStrategy) -> RenderBuffers {
    let prepared = PreparedScene::new(scene).expect("scene prepares");
    let mut settings = RenderSettings::new(size, size).max_depth(max_depth).seed(7);
    settings.strategy = strategy;
    let b = Renderer::new(&prepared, settings).render_uniform(spp).expect("render succeeds");
    assert_eq!(b.invalid_samples, 0);
    b
}

/// Per-channel image mean and its standard error.
fn mean_and_se(b: &RenderBuffers) -> (Vec3, Vec3) {
    let (mean, var) = (b.mean_color(), b.color_variance());
    let n = b.len() as f32;
    let m = mean.iter().copied().sum::<Vec3>() / n;
    let v = (0..b.len()).map(|p| var[p] / b.spp[p].max(1) as f32).sum::<Vec3>() / (n * n);
    (m, v.max(Vec3::ZERO).powf(0.5))
}

#[test]
fn smooth_white_plastic_and_textured_white_render_the_furnace() {
    let cases = [
        ("smooth white plastic", Bsdf::Glossy { albedo: Albedo::Constant(Vec3::ONE), roughness: 0.0, ior: 1.5 }),
        ("textured white diffuse", Bsdf::Diffuse { albedo: Albedo::Texture(0) }),
    ];
    for (name, bsdf) in cases {
        let mut s = furnace(bsdf, 0.7);
        s.add_texture(Texture::Noise { a: Vec3::ONE, b: Vec3::ONE, scale: 3.0, octaves: 3, seed: 1 });
        let b = render(&s, 16, 16, 64, LightStrategy::Mis);
        let (m, se) = mean_and_se(&b);
        for k in 0..3 {
            assert!((m[k] - 0.7).abs() <= 5.0 * se[k] + 4e-3, "{name}: mean {m} (se {se})");
        }
    }
}

#[test]
fn rough_lobes_never_create_energy() {
    let cases = [
        ("rough white conductor", Bsdf::Conductor { albedo: Albedo::Constant(Vec3::ONE), roughness: 0.3 }, 0.85),
        ("rough clear glass", Bsdf::Dielectric { ior: 1.5, roughness: 0.3, tint: Vec3::ONE }, 0.72),
        ("rough white plastic", Bsdf::Glossy { albedo: Albedo::Constant(Vec3::ONE), roughness: 0.3, ior: 1.5 }, 0.93),
    ];
    for (name, bsdf, low) in cases {
        let s = furnace(bsdf, 1.0);
        let b = render(&s, 16, 16, 64, LightStrategy::Mis);
        let (m, se) = mean_and_se(&b);
        // The background pixels are exactly 1; the sphere loses what
        // single-scattering microfacets lose (GGX at alpha 0.3 puts 8% of its
        // normals beyond 45°, so even normal incidence loses 12%: the image
        // mean is about 0.89), but never gains.
        assert!(m.max_element() <= 1.0 + 5.0 * se.max_element() + 2e-3, "{name}: mean {m} (se {se})");
        assert!(m.min_element() >= low, "{name}: mean {m} loses too much");
    }
}

#[test]
fn white_floor_under_the_sky_for_every_strategy() {
    let (zenith, horizon, ground) = (Vec3::new(0.2, 0.5, 1.4), Vec3::new(1.0, 0.9, 0.8), Vec3::new(0.3, 0.2, 0.1));
    let mut s = Scene::default();
    let m = add(&mut s, Bsdf::Diffuse { albedo: Albedo::Constant(Vec3::ONE) });
    let mesh = s.add_mesh(quad(Vec3::ZERO, Vec3::X * 20.0, -Vec3::Z * 20.0, m));
    s.add_instance(Instance::new(mesh, Affine3A::IDENTITY));
    s.environment = Some(Environment::Sky { zenith, horizon, ground });
    s.camera = Camera {
        position: Vec3::new(0.0, 2.0, 0.0),
        target: Vec3::ZERO,
        up: Vec3::Z,
        vertical_fov_deg: 30.0,
        ..Camera::default()
    };
    // L = (1/π) ∫ L_sky cos dω = h + (z − h) (1/π) ∫ cos² dω = h + 2 (z − h) / 3.
    let expected = horizon + (zenith - horizon) * (2.0 / 3.0);
    for strategy in [LightStrategy::Mis, LightStrategy::BsdfOnly, LightStrategy::LightOnly] {
        let b = render(&s, 12, 64, 2, strategy);
        let (m, se) = mean_and_se(&b);
        for k in 0..3 {
            assert!(
                (m[k] - expected[k]).abs() <= 5.0 * se[k] + 1e-3,
                "{strategy:?}: mean {m}, expected {expected} (se {se})"
            );
        }
    }
}
