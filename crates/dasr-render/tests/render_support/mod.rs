//! Scene builders and statistics shared by the `render_*` integration tests:
//! one place to change when the scene API changes.
#![allow(dead_code)]

use dasr_render::shapes::{cuboid, quad, uv_sphere};
use dasr_render::*;
use glam::{Affine3A, Vec3};

/// A diffuse material of constant albedo.
pub fn diffuse(scene: &mut Scene, albedo: f32) -> MaterialId {
    scene.add_material(Material {
        name: format!("diffuse {albedo}"),
        bsdf: Bsdf::Diffuse { albedo: Albedo::Constant(Vec3::splat(albedo)) },
        emission: Vec3::ZERO,
    })
}

/// A material with a BSDF and emission.
pub fn material(scene: &mut Scene, bsdf: Bsdf, emission: Vec3) -> MaterialId {
    scene.add_material(Material { name: "m".into(), bsdf, emission })
}

/// Places a world-space mesh with an identity transform.
pub fn place(scene: &mut Scene, mesh: TriangleMesh) -> usize {
    let m = scene.add_mesh(mesh);
    scene.add_instance(Instance::new(m, Affine3A::IDENTITY))
}

/// The classic Cornell box (scaled to a 2-unit room: x, z in [-1, 1], y in
/// [0, 2]), open at the front (+z), light just under the ceiling, two boxes.
pub fn cornell_box() -> Scene {
    let mut s = Scene::default();
    let white = material(&mut s, Bsdf::Diffuse { albedo: Albedo::Constant(Vec3::new(0.725, 0.71, 0.68)) }, Vec3::ZERO);
    let red = material(&mut s, Bsdf::Diffuse { albedo: Albedo::Constant(Vec3::new(0.63, 0.065, 0.05)) }, Vec3::ZERO);
    let green = material(&mut s, Bsdf::Diffuse { albedo: Albedo::Constant(Vec3::new(0.14, 0.45, 0.091)) }, Vec3::ZERO);
    let light =
        material(&mut s, Bsdf::Diffuse { albedo: Albedo::Constant(Vec3::splat(0.78)) }, Vec3::new(17.0, 12.0, 4.0));
    // Floor, ceiling, back wall face into the room; side walls red (left) and green (right).
    place(&mut s, quad(Vec3::ZERO, Vec3::X, -Vec3::Z, white));
    place(&mut s, quad(Vec3::new(0.0, 2.0, 0.0), Vec3::X, Vec3::Z, white));
    place(&mut s, quad(Vec3::new(0.0, 1.0, -1.0), Vec3::X, Vec3::Y, white));
    place(&mut s, quad(Vec3::new(-1.0, 1.0, 0.0), Vec3::Y, Vec3::Z, red));
    place(&mut s, quad(Vec3::new(1.0, 1.0, 0.0), Vec3::Z, Vec3::Y, green));
    place(&mut s, quad(Vec3::new(0.0, 1.98, 0.0), Vec3::X * 0.24, Vec3::Z * 0.19, light));
    let tall = cuboid(Vec3::new(-0.3, 0.0, -0.3), Vec3::new(0.3, 1.2, 0.3), white);
    let short = cuboid(Vec3::new(-0.3, 0.0, -0.3), Vec3::new(0.3, 0.6, 0.3), white);
    let t = s.add_mesh(tall);
    s.add_instance(Instance::new(
        t,
        Affine3A::from_rotation_translation(glam::Quat::from_rotation_y(0.3), Vec3::new(-0.33, 0.0, -0.3)),
    ));
    let sh = s.add_mesh(short);
    s.add_instance(Instance::new(
        sh,
        Affine3A::from_rotation_translation(glam::Quat::from_rotation_y(-0.3), Vec3::new(0.33, 0.0, 0.35)),
    ));
    s.camera = Camera {
        position: Vec3::new(0.0, 1.0, 3.9),
        target: Vec3::new(0.0, 1.0, 0.0),
        up: Vec3::Y,
        vertical_fov_deg: 39.3,
        ..Camera::default()
    };
    s
}

/// A sphere (inward-facing when `inward`).
pub fn sphere(scene: &mut Scene, center: Vec3, radius: f32, material: MaterialId, inward: bool) -> usize {
    let mut m = uv_sphere(center, radius, 48, 24, material);
    if inward {
        m = m.flipped();
    }
    place(scene, m)
}

/// Renders `scene` at `w` x `h` with `spp` samples and settings tweaked by `f`.
pub fn render(scene: &Scene, w: u32, h: u32, spp: u32, f: impl FnOnce(&mut RenderSettings)) -> RenderBuffers {
    let prepared = PreparedScene::new(scene).expect("scene prepares");
    let mut settings = RenderSettings::new(w, h);
    f(&mut settings);
    let renderer = Renderer::new(&prepared, settings);
    renderer.render_uniform(spp).expect("render succeeds")
}

/// Image mean of one channel-averaged colour and its standard error,
/// from the per-pixel sample variances.
pub fn mean_and_stderr(b: &RenderBuffers) -> (f64, f64) {
    mean_and_stderr_over(b, |_| true)
}

/// As [`mean_and_stderr`], over the pixels `keep` accepts.
pub fn mean_and_stderr_over(b: &RenderBuffers, keep: impl Fn(usize) -> bool) -> (f64, f64) {
    let mean = b.mean_color();
    let var = b.color_variance();
    let (mut m, mut v, mut n) = (0.0f64, 0.0f64, 0usize);
    for p in 0..b.len() {
        if !keep(p) || b.spp[p] == 0 {
            continue;
        }
        let c = mean[p];
        m += (c.x + c.y + c.z) as f64 / 3.0;
        // Variance of the channel average (channels are correlated, bound by the mean of variances).
        let vp = (var[p].x + var[p].y + var[p].z) as f64 / 3.0;
        v += vp / b.spp[p] as f64;
        n += 1;
    }
    let n = n.max(1) as f64;
    (m / n, (v / (n * n)).sqrt())
}

/// Asserts |got - want| <= k * stderr + abs.
pub fn assert_close(what: &str, got: f64, want: f64, stderr: f64, k: f64, abs: f64) {
    let tol = k * stderr + abs;
    assert!((got - want).abs() <= tol, "{what}: got {got}, expected {want} (tolerance {tol}, stderr {stderr})");
}
