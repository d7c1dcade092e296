//! Camera effects: the thin lens keeps its focal plane sharp and blurs what
//! is off it; motion blur renders the time average of a moving object.

mod render_support;

use dasr_render::shapes::quad;
use dasr_render::*;
use glam::Vec3;
use render_support::*;

/// Columns of row `y` whose value is strictly between dark and bright.
fn transition_width(b: &RenderBuffers, y: u32) -> usize {
    let c = b.mean_color();
    (0..b.width)
        .filter(|&x| {
            let v = c[(y * b.width + x) as usize].x;
            v > 0.08 && v < 0.92
        })
        .count()
}

/// Two emissive half-planes with vertical edges at x = 0: the top one at the
/// focus distance 5, the bottom one at 10. Direct emission only.
fn edges_scene(aperture: f32) -> Scene {
    let mut s = Scene::default();
    let e = material(&mut s, Bsdf::Diffuse { albedo: Albedo::Constant(Vec3::ZERO) }, Vec3::ONE);
    place(&mut s, quad(Vec3::new(-10.0, 10.0, -5.0), Vec3::X * 10.0, Vec3::Y * 10.0, e));
    place(&mut s, quad(Vec3::new(-20.0, -20.0, -10.0), Vec3::X * 20.0, Vec3::Y * 20.0, e));
    s.camera = Camera {
        position: Vec3::ZERO,
        target: Vec3::new(0.0, 0.0, -1.0),
        vertical_fov_deg: 30.0,
        aperture_radius: aperture,
        focus_distance: 5.0,
        ..Camera::default()
    };
    s
}

#[test]
fn depth_of_field_keeps_the_focal_plane_sharp() {
    let (w, h) = (48u32, 48u32);
    let pinhole = render(&edges_scene(0.0), w, h, 64, |r| r.max_depth = 1);
    let lens = render(&edges_scene(0.4), w, h, 64, |r| r.max_depth = 1);
    let (top, bottom) = (12, 36);
    // Pinhole: both edges fall inside one column.
    assert!(transition_width(&pinhole, top) <= 1 && transition_width(&pinhole, bottom) <= 1);
    // Lens focused at 5: the edge at 5 stays within a column or two...
    assert!(transition_width(&lens, top) <= 2, "focal plane blurred: {}", transition_width(&lens, top));
    // ...while the edge at 10 spreads over the circle of confusion: diameter
    // 2 * 0.4 * (10 - 5) / 10 = 0.4 units at the focal plane, 0.4 / (2 * 5 tan 15°) * 48 ≈ 7 px.
    let blurred = transition_width(&lens, bottom);
    assert!((4..=9).contains(&blurred), "off-focus edge width {blurred}");
    // The lens moves light around but keeps the mean (half the image is lit).
    let (m_pin, _) = mean_and_stderr(&pinhole);
    let (m_lens, se) = mean_and_stderr(&lens);
    assert_close("mean brightness", m_lens, m_pin, se, 5.0, 0.01);
}

fn moving_quad_scene(open: f32, close: f32) -> Scene {
    let mut s = Scene::default();
    let e = material(&mut s, Bsdf::Diffuse { albedo: Albedo::Constant(Vec3::ZERO) }, Vec3::ONE);
    // The quad spans x in [-1, 0] at t = 0 and [0, 1] at t = 1.
    let i = place(&mut s, quad(Vec3::new(-0.5, 0.0, 0.0), Vec3::X * 0.5, Vec3::Y * 2.0, e));
    s.instances[i].motion = Some(Motion { translation: Vec3::X });
    s.camera = Camera {
        position: Vec3::new(0.0, 0.0, 20.0),
        target: Vec3::ZERO,
        vertical_fov_deg: 2.0 * (0.3f32 / 20.0).atan().to_degrees(),
        shutter_open: open,
        shutter_close: close,
        ..Camera::default()
    };
    s
}

/// World x at the centre of column `c` on the plane z = 0.
fn column_x(c: u32, w: u32, h: u32) -> f32 {
    ((c as f32 + 0.5) / w as f32 * 2.0 - 1.0) * 0.3 * w as f32 / h as f32
}

#[test]
fn moving_object_renders_the_average_of_its_positions() {
    let (w, h, spp) = (64u32, 16u32, 32u32);
    let s = moving_quad_scene(0.0, 1.0);
    assert!(PreparedScene::new(&s).unwrap().features().motion);
    let b = render(&s, w, h, spp, |r| r.max_depth = 1);
    let c = b.mean_color();
    for x in 0..w {
        let wx = column_x(x, w, h);
        // Fraction of the shutter during which the quad covers wx.
        let want = (1.0 - wx.abs()).max(0.0) as f64;
        let got: f64 = (0..h).map(|y| c[(y * w + x) as usize].x as f64).sum::<f64>() / h as f64;
        let n = (h * spp) as f64;
        let se = (want * (1.0 - want) / n).sqrt();
        assert_close(&format!("column {x} (x = {wx})"), got, want, se, 5.0, 0.03);
    }
}

#[test]
fn an_instant_shutter_freezes_motion_at_its_time() {
    let (w, h) = (64u32, 4u32);
    let b = render(&moving_quad_scene(0.5, 0.5), w, h, 4, |r| r.max_depth = 1);
    let c = b.mean_color();
    for x in 0..w {
        let wx = column_x(x, w, h);
        let pixel = 0.6 / h as f32;
        if (wx.abs() - 0.5).abs() < 0.5 * pixel + 1e-4 {
            continue; // a pixel the edge crosses
        }
        let want = if wx.abs() < 0.5 { 1.0 } else { 0.0 };
        assert_eq!(c[x as usize].x, want, "column {x} at x = {wx}");
    }
}
