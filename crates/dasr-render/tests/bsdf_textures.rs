//! Textures and the material → shading-point BSDF lookup: image textures
//! interpolate bilinearly between texel centres and wrap, with OBJ's
//! bottom-left uv origin; sRGB bytes decode to linear; procedural textures
//! are deterministic, bounded and seed-dependent; no uv makes a lookup
//! non-finite; materials sanitise their parameters.

use dasr_render::microfacet::MIN_ALPHA;
use dasr_render::textures::srgb_to_linear;
use dasr_render::{Albedo, Bsdf, ImageTexture, SurfaceBsdf, Texture};
use glam::{Vec2, Vec3};
use proptest::prelude::*;

fn close(a: Vec3, b: Vec3, tol: f32) -> bool {
    (a - b).abs().max_element() <= tol
}

/// A 3 x 2 image whose texel (x, y) is (x, y, 1), rows from the top.
fn ramp() -> ImageTexture {
    let texels = (0..2).flat_map(|y| (0..3).map(move |x| Vec3::new(x as f32, y as f32, 1.0))).collect();
    ImageTexture::from_linear(3, 2, texels).unwrap()
}

/// uv of the centre of texel (x, y) of a w x h image.
fn centre(x: u32, y: u32, w: u32, h: u32) -> Vec2 {
    Vec2::new((x as f32 + 0.5) / w as f32, 1.0 - (y as f32 + 0.5) / h as f32)
}

#[test]
fn srgb_decodes_to_linear() {
    assert_eq!(srgb_to_linear(0.0), 0.0);
    assert!((srgb_to_linear(1.0) - 1.0).abs() < 1e-6);
    assert!((srgb_to_linear(0.5) - 0.214_041).abs() < 1e-5);
    assert!((srgb_to_linear(0.04) - 0.04 / 12.92).abs() < 1e-7);
    let t = ImageTexture::from_srgb8(2, 1, &[0, 128, 255, 255, 255, 255]).unwrap();
    assert_eq!(t.texels[0].x, 0.0);
    assert!((t.texels[0].y - srgb_to_linear(128.0 / 255.0)).abs() < 1e-6);
    assert_eq!(t.texels[1], Vec3::ONE);
}

#[test]
fn wrong_sizes_are_errors_not_panics() {
    assert!(ImageTexture::from_srgb8(2, 2, &[0; 11]).is_err());
    assert!(ImageTexture::from_srgb8(0, 2, &[]).is_err());
    assert!(ImageTexture::from_linear(2, 2, vec![Vec3::ONE; 3]).is_err());
    let msg = ImageTexture::from_srgb8(2, 2, &[0; 5]).unwrap_err().to_string();
    assert!(msg.contains("2x2") && msg.contains("12"), "{msg}");
    // A hand-built inconsistent image is looked up without panicking.
    let broken = ImageTexture { width: 4, height: 4, texels: vec![Vec3::ONE; 3] };
    assert!(broken.eval(Vec2::new(0.3, 0.3)).is_finite());
    let linear = ImageTexture::from_linear(1, 1, vec![Vec3::new(f32::NAN, -1.0, 2.0)]).unwrap();
    assert_eq!(linear.texels[0], Vec3::new(0.0, 0.0, 2.0));
}

#[test]
fn image_lookup_hits_texel_centres_and_interpolates() {
    let t = ramp();
    for y in 0..2 {
        for x in 0..3 {
            let c = t.eval(centre(x, y, 3, 2));
            assert!(close(c, Vec3::new(x as f32, y as f32, 1.0), 1e-5), "texel ({x},{y}): {c}");
        }
    }
    // v = 1 is the top row: halfway between the centres of texels (0,0) and (1,0).
    let c = t.eval(Vec2::new(1.0 / 3.0, 0.75));
    assert!(close(c, Vec3::new(0.5, 0.0, 1.0), 1e-5), "{c}");
    // Between the two rows.
    let c = t.eval(Vec2::new(0.5, 0.5));
    assert!(close(c, Vec3::new(1.0, 0.5, 1.0), 1e-5), "{c}");
}

#[test]
fn image_lookup_wraps() {
    let t = ramp();
    for uv in [Vec2::new(0.1, 0.2), Vec2::new(0.77, 0.9), Vec2::new(0.5, 0.01)] {
        for shift in [Vec2::new(1.0, 0.0), Vec2::new(-3.0, 2.0), Vec2::new(0.0, -1.0)] {
            assert!(close(t.eval(uv), t.eval(uv + shift), 1e-4), "{uv} + {shift}");
        }
    }
    // Across the left edge, texel 0 blends with texel 2 of the same row.
    let c = t.eval(Vec2::new(0.0, 0.75));
    assert!(close(c, Vec3::new(1.0, 0.0, 1.0), 1e-5), "{c}");
}

#[test]
fn checker_alternates() {
    let t = Texture::Checker { a: Vec3::ZERO, b: Vec3::ONE, scale: 2.0 };
    assert_eq!(t.eval(Vec2::new(0.1, 0.1)), Vec3::ZERO);
    assert_eq!(t.eval(Vec2::new(0.6, 0.1)), Vec3::ONE);
    assert_eq!(t.eval(Vec2::new(0.6, 0.6)), Vec3::ZERO);
    assert_eq!(t.eval(Vec2::new(-0.1, 0.1)), Vec3::ONE);
    assert_eq!(t.eval(Vec2::new(-0.1, -0.1)), Vec3::ZERO);
}

fn noise(seed: u32) -> Texture {
    Texture::Noise { a: Vec3::new(0.1, 0.2, 0.3), b: Vec3::new(0.9, 0.8, 0.7), scale: 8.0, octaves: 4, seed }
}

#[test]
fn noise_is_bounded_deterministic_continuous_and_seeded() {
    let (t, t2) = (noise(1), noise(2));
    let n = 200;
    let (mut sum, mut differs) = (0.0f32, 0);
    for i in 0..n {
        for j in 0..n {
            let uv = Vec2::new(i as f32 / n as f32, j as f32 / n as f32) * 3.0 - 1.0;
            let c = t.eval(uv);
            assert!(
                c.cmpge(Vec3::new(0.1, 0.2, 0.3) - 1e-6).all() && c.cmple(Vec3::new(0.9, 0.8, 0.7) + 1e-6).all(),
                "{c}"
            );
            assert_eq!(c, t.eval(uv));
            assert!(close(c, t.eval(uv + Vec2::splat(1e-4)), 0.02), "not continuous at {uv}");
            sum += (c.x - 0.1) / 0.8;
            if (c - t2.eval(uv)).abs().max_element() > 0.05 {
                differs += 1;
            }
        }
    }
    let mean = sum / (n * n) as f32;
    assert!((0.35..0.65).contains(&mean), "noise mean {mean}");
    assert!(differs > n * n / 2, "seeds 1 and 2 give nearly the same noise");
}

#[test]
fn marble_without_turbulence_is_stripes_along_u() {
    let a = Vec3::ZERO;
    let b = Vec3::ONE;
    let t = Texture::Marble { a, b, scale: 4.0, turbulence: 0.0, seed: 3 };
    for i in 0..50 {
        let u = i as f32 / 50.0;
        let c = t.eval(Vec2::new(u, 0.1));
        assert!(close(c, t.eval(Vec2::new(u, 0.83)), 1e-6), "depends on v");
        assert!(close(c, t.eval(Vec2::new(u + 0.25, 0.1)), 1e-4), "period is not 1/scale");
        assert!(c.cmpge(a).all() && c.cmple(b).all());
    }
    let swirled = Texture::Marble { a, b, scale: 4.0, turbulence: 1.5, seed: 3 };
    let mut moved = 0;
    for i in 0..40 {
        for j in 0..40 {
            let uv = Vec2::new(i as f32 / 40.0, j as f32 / 40.0);
            moved += ((swirled.eval(uv) - t.eval(uv)).abs().max_element() > 0.1) as usize;
        }
    }
    let varies = moved > 40 * 40 / 5;
    assert!(varies, "turbulence does not displace the veins");
}

#[test]
fn albedo_lookup_clamps_and_survives_missing_textures() {
    let textures = vec![Texture::Checker { a: Vec3::splat(2.0), b: Vec3::splat(-1.0), scale: 1.0 }];
    assert_eq!(Albedo::Texture(0).eval(Vec2::new(0.5, 0.5), &textures), Vec3::ONE);
    assert_eq!(Albedo::Texture(0).eval(Vec2::new(1.5, 0.5), &textures), Vec3::ZERO);
    let missing = Albedo::Texture(7).eval(Vec2::ZERO, &textures);
    assert!(missing.is_finite() && missing.cmple(Vec3::ONE).all());
    assert_eq!(Albedo::Constant(Vec3::new(f32::NAN, 0.5, 3.0)).eval(Vec2::ZERO, &[]), Vec3::new(0.0, 0.5, 1.0));
}

#[test]
fn materials_become_sane_shading_point_bsdfs() {
    let tex = vec![Texture::Checker { a: Vec3::splat(0.2), b: Vec3::splat(0.8), scale: 1.0 }];
    let uv = Vec2::new(0.25, 0.25);
    assert_eq!(
        Bsdf::Diffuse { albedo: Albedo::Texture(0) }.at(uv, &tex),
        SurfaceBsdf::Diffuse { albedo: Vec3::splat(0.2) }
    );
    let SurfaceBsdf::Conductor { alpha, .. } =
        (Bsdf::Conductor { albedo: Albedo::Constant(Vec3::ONE), roughness: 1e-6 }).at(uv, &tex)
    else {
        panic!()
    };
    assert_eq!(alpha, MIN_ALPHA, "tiny roughness is clamped, not delta");
    let SurfaceBsdf::Conductor { alpha, .. } =
        (Bsdf::Conductor { albedo: Albedo::Constant(Vec3::ONE), roughness: f32::NAN }).at(uv, &tex)
    else {
        panic!()
    };
    assert_eq!(alpha, 0.0, "NaN roughness is a mirror");
    let SurfaceBsdf::Dielectric { eta, alpha, tint } =
        (Bsdf::Dielectric { ior: -3.0, roughness: 7.0, tint: Vec3::splat(2.0) }).at(uv, &tex)
    else {
        panic!()
    };
    assert_eq!((eta, alpha, tint), (1.0, 1.0, Vec3::ONE));
    let g = Bsdf::Glossy { albedo: Albedo::Constant(Vec3::splat(0.5)), roughness: 0.3, ior: 1.5 };
    assert_eq!(g.at(uv, &tex), SurfaceBsdf::Glossy { albedo: Vec3::splat(0.5), alpha: 0.3, eta: 1.5 });
    assert!(!g.is_textured() && (Bsdf::Diffuse { albedo: Albedo::Texture(0) }).is_textured());
}

fn any_texture() -> impl Strategy<Value = Texture> {
    prop_oneof![
        Just(Texture::Image(ramp())),
        (0.01f32..100.0).prop_map(|scale| Texture::Checker { a: Vec3::ZERO, b: Vec3::ONE, scale }),
        (0.01f32..100.0, 0u32..12, any::<u32>()).prop_map(|(scale, octaves, seed)| Texture::Noise {
            a: Vec3::ZERO,
            b: Vec3::ONE,
            scale,
            octaves,
            seed
        }),
        (0.01f32..100.0, -5.0f32..5.0, any::<u32>()).prop_map(|(scale, turbulence, seed)| Texture::Marble {
            a: Vec3::ZERO,
            b: Vec3::ONE,
            scale,
            turbulence,
            seed
        }),
    ]
}

fn any_coord() -> impl Strategy<Value = f32> {
    prop_oneof![
        -10.0f32..10.0,
        Just(f32::NAN),
        Just(f32::INFINITY),
        Just(f32::NEG_INFINITY),
        Just(1e30f32),
        Just(-1e30f32),
        any::<f32>(),
    ]
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 1000, ..ProptestConfig::default() })]
    #[test]
    fn any_uv_gives_a_finite_colour_in_range(t in any_texture(), u in any_coord(), v in any_coord()) {
        let c = t.eval(Vec2::new(u, v));
        prop_assert!(c.is_finite(), "{t:?} at ({u}, {v}) = {c}");
        prop_assert!(c.min_element() >= -1e-6 && c.max_element() <= 2.0 + 1e-5, "{c}");
    }
}

/// Straightforward bilinear lookup with modular wrapping, to check the
/// optimised one against.
fn reference_bilinear(t: &ImageTexture, uv: Vec2) -> Vec3 {
    let (w, h) = (t.width as i64, t.height as i64);
    let x = uv.x as f64 * w as f64 - 0.5;
    let y = (1.0 - uv.y as f64) * h as f64 - 0.5;
    let (x0, y0) = (x.floor(), y.floor());
    let (fx, fy) = ((x - x0) as f32, (y - y0) as f32);
    let at = |i: i64, j: i64| t.texels[(j.rem_euclid(h) * w + i.rem_euclid(w)) as usize];
    let (i, j) = (x0 as i64, y0 as i64);
    let top = at(i, j) * (1.0 - fx) + at(i + 1, j) * fx;
    let bottom = at(i, j + 1) * (1.0 - fx) + at(i + 1, j + 1) * fx;
    top * (1.0 - fy) + bottom * fy
}

proptest! {
    #[test]
    fn image_lookup_matches_the_reference(u in -3.0f32..3.0, v in -3.0f32..3.0, w in 1u32..6, h in 1u32..6, seed in any::<u64>()) {
        let mut s = seed;
        let texels = (0..w * h)
            .map(|_| {
                s = s.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
                Vec3::new((s >> 40) as f32 / (1u64 << 24) as f32, (s >> 20 & 0xff) as f32 / 255.0, 0.5)
            })
            .collect();
        let t = ImageTexture::from_linear(w, h, texels).unwrap();
        let (got, want) = (t.eval(Vec2::new(u, v)), reference_bilinear(&t, Vec2::new(u, v)));
        prop_assert!(close(got, want, 1e-4), "{got} vs {want}");
    }
}
