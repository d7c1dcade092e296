//! The auxiliary buffers follow the conventions documented in `buffers.rs`
//! (albedo, camera-facing world normal, depth, first-hit visibility), and the
//! kernel specialised to a scene's features renders the same image
//! distribution as the general kernel.

mod render_support;

use dasr_render::shapes::{cuboid, quad};
use dasr_render::*;
use glam::Vec3;
use render_support::*;

/// A floor (albedo 0.25) 2 units below a camera looking straight down, a
/// downward light above, and a box casting a shadow on the left half.
fn floor_scene() -> Scene {
    let mut s = Scene::default();
    let floor = diffuse(&mut s, 0.25);
    let light = material(&mut s, Bsdf::Diffuse { albedo: Albedo::Constant(Vec3::ZERO) }, Vec3::splat(5.0));
    let blocker = diffuse(&mut s, 0.5);
    place(&mut s, quad(Vec3::ZERO, Vec3::X * 20.0, -Vec3::Z * 20.0, floor));
    place(&mut s, quad(Vec3::new(0.0, 4.0, 0.0), Vec3::X * 0.05, Vec3::Z * 0.05, light));
    // A thin slab between the light and the left part of the floor (x < 0), above the camera's view.
    place(&mut s, cuboid(Vec3::new(-3.0, 3.0, -3.0), Vec3::new(0.0, 3.1, 3.0), blocker));
    s.camera = Camera {
        position: Vec3::new(0.0, 2.0, 0.0),
        target: Vec3::ZERO,
        up: Vec3::NEG_Z,
        vertical_fov_deg: 40.0,
        ..Camera::default()
    };
    s
}

#[test]
fn aux_buffers_follow_their_conventions() {
    let (w, h) = (16u32, 16u32);
    let b = render(&floor_scene(), w, h, 8, |_| {});
    let (albedo, normal, depth, vis) = (b.mean_albedo(), b.mean_normal(), b.mean_depth(), b.mean_visibility());
    let cam = Vec3::new(0.0, 2.0, 0.0);
    let tan = 20f32.to_radians().tan();
    for y in 0..h {
        for x in 0..w {
            let p = (y * w + x) as usize;
            // Albedo: the floor's reflectance; normal: +Y (facing the camera).
            assert!((albedo[p] - Vec3::splat(0.25)).abs().max_element() < 1e-6, "albedo {}", albedo[p]);
            assert!((normal[p] - Vec3::Y).length() < 1e-5, "normal {}", normal[p]);
            // Depth: distance along the ray to the plane y = 0, within the pixel's spread.
            let sx = ((x as f32 + 0.5) / w as f32 * 2.0 - 1.0) * tan;
            let sz = ((y as f32 + 0.5) / h as f32 * 2.0 - 1.0) * tan;
            let want = (cam.y * Vec3::new(sx, 1.0, sz).length()) as f64;
            assert!((depth[p] as f64 - want).abs() < 0.02 * want, "depth {} vs {want}", depth[p]);
            // Visibility: the slab shadows x < 0 (left columns), the right is lit.
            let wx = sx * cam.y;
            if wx < -0.3 {
                assert_eq!(vis[p], 0.0, "pixel ({x}, {y}) at x = {wx} is in shadow");
            } else if wx > 0.3 {
                assert_eq!(vis[p], 1.0, "pixel ({x}, {y}) at x = {wx} is lit");
            }
        }
    }
}

#[test]
fn misses_and_emitters_follow_their_conventions() {
    let mut s = Scene::default();
    let e = material(&mut s, Bsdf::Diffuse { albedo: Albedo::Constant(Vec3::splat(0.3)) }, Vec3::ONE);
    // An emitter covering the left half of the view, nothing on the right.
    place(&mut s, quad(Vec3::new(-5.0, 0.0, -3.0), Vec3::X * 5.0, Vec3::Y * 5.0, e));
    s.environment = Some(Environment::Constant(Vec3::splat(2.0)));
    s.camera = Camera { position: Vec3::ZERO, target: Vec3::new(0.0, 0.0, -1.0), ..Camera::default() };
    let b = render(&s, 8, 8, 2, |_| {});
    let (albedo, normal, depth, vis) = (b.mean_albedo(), b.mean_normal(), b.mean_depth(), b.mean_visibility());
    let left = 8 * 4 + 1;
    let right = 8 * 4 + 6;
    assert_eq!(vis[left], 1.0, "an emitter has visibility 1");
    assert!((albedo[left] - Vec3::splat(0.3)).length() < 1e-6);
    assert!((normal[left] - Vec3::Z).length() < 1e-5);
    assert!(depth[left] > 2.9);
    // A miss: environment radiance clamped to [0, 1], zero normal and depth, visibility 1.
    assert_eq!(albedo[right], Vec3::ONE);
    assert_eq!(normal[right], Vec3::ZERO);
    assert_eq!(depth[right], 0.0);
    assert_eq!(vis[right], 1.0);
}

#[test]
fn delta_first_hits_have_zero_visibility_and_their_tint_as_albedo() {
    let mut s = Scene::default();
    let m = material(
        &mut s,
        Bsdf::Conductor { albedo: Albedo::Constant(Vec3::new(0.9, 0.5, 0.2)), roughness: 0.0 },
        Vec3::ZERO,
    );
    let l = material(&mut s, Bsdf::Diffuse { albedo: Albedo::Constant(Vec3::ZERO) }, Vec3::ONE);
    place(&mut s, quad(Vec3::new(0.0, 0.0, -3.0), Vec3::X * 10.0, Vec3::Y * 10.0, m));
    place(&mut s, quad(Vec3::new(0.0, 3.0, 0.0), Vec3::X, Vec3::Z, l));
    s.camera = Camera { position: Vec3::ZERO, target: Vec3::new(0.0, 0.0, -1.0), ..Camera::default() };
    let b = render(&s, 4, 4, 2, |_| {});
    for p in 0..b.len() {
        assert_eq!(b.mean_visibility()[p], 0.0);
        assert!((b.mean_albedo()[p] - Vec3::new(0.9, 0.5, 0.2)).length() < 1e-6);
    }
}

/// The specialised kernel (no time, lens or texture code for this scene)
/// and the general kernel draw different random numbers but estimate the
/// same image.
#[test]
fn specialised_and_general_kernels_agree() {
    let s = cornell_box();
    assert_eq!(
        PreparedScene::new(&s).unwrap().features(),
        SceneFeatures { area_lights: true, ..SceneFeatures::default() }
    );
    let a = render(&s, 24, 24, 16, |r| r.kernel = Kernel::Specialised);
    let b = render(&s, 24, 24, 16, |r| r.kernel = Kernel::General);
    assert_ne!(a, b, "the kernels draw different dimensions");
    let (ma, sa) = mean_and_stderr(&a);
    let (mb, sb) = mean_and_stderr(&b);
    assert_close("general vs specialised", mb, ma, (sa * sa + sb * sb).sqrt(), 5.0, 1e-3);
    // Same auxiliary geometry on both (depth differs only by the pixel jitter).
    let (da, db) = (a.mean_depth(), b.mean_depth());
    let mean_abs: f32 = da.iter().zip(&db).map(|(x, y)| (x - y).abs()).sum::<f32>() / da.len() as f32;
    assert!(mean_abs < 0.05, "depth differs by {mean_abs} on average");
}
