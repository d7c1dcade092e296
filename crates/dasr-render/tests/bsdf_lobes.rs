//! Pointwise invariants of every BSDF: the pdf reported with a sample is
//! `pdf(wo, wi)`, the weight is `eval / pdf`, reflection is reciprocal and
//! transmission obeys the η² form of reciprocity, delta lobes are invisible
//! to `eval`/`pdf`, and no input (grazing, horizon, minimum alpha, η = 1,
//! random directions) yields NaN, Inf or negative values.

mod bsdf_common;

use bsdf_common::{all_cases, alpha_of, dir, etap, outgoing_dirs, Rng};
use dasr_render::microfacet::MIN_ALPHA;
use dasr_render::SurfaceBsdf;
use glam::{Vec2, Vec3};
use proptest::prelude::*;
use std::f32::consts::{PI, TAU};

fn rel_close(a: f32, b: f32, tol: f32) -> bool {
    (a - b).abs() <= tol * a.abs().max(b.abs()) + 1e-6
}

/// Relative tolerance of f32 recomputation: very peaky lobes amplify the
/// rounding of the half vector.
fn tol_for(b: &SurfaceBsdf) -> f32 {
    if alpha_of(b) < 0.01 {
        2e-2
    } else {
        2e-3
    }
}

#[test]
fn sample_pdf_and_weight_match_pdf_and_eval() {
    let mut rng = Rng(1);
    for c in all_cases() {
        let tol = tol_for(&c.bsdf);
        for wo in outgoing_dirs(&c.bsdf) {
            let mut n_ok = 0;
            for _ in 0..2000 {
                let Some(s) = c.bsdf.sample(wo, rng.vec2(), rng.f32()) else { continue };
                n_ok += 1;
                assert!((s.wi.length() - 1.0).abs() < 1e-4, "{}: wi not unit: {}", c.name, s.wi);
                assert!(s.weight.is_finite() && s.weight.min_element() >= 0.0, "{}: weight {}", c.name, s.weight);
                assert!(s.pdf > 0.0 && s.pdf.is_finite(), "{}: pdf {}", c.name, s.pdf);
                if s.delta {
                    assert!(s.pdf <= 1.0, "{}: delta lobe probability {}", c.name, s.pdf);
                    continue;
                }
                let pdf = c.bsdf.pdf(wo, s.wi);
                assert!(
                    rel_close(s.pdf, pdf, tol),
                    "{} wo={wo} wi={}: sample pdf {} vs pdf() {pdf}",
                    c.name,
                    s.wi,
                    s.pdf
                );
                let f = c.bsdf.eval(wo, s.wi);
                let expect = f / s.pdf;
                for k in 0..3 {
                    assert!(
                        rel_close(s.weight[k], expect[k], tol),
                        "{} wo={wo} wi={}: weight {} vs eval/pdf {}",
                        c.name,
                        s.wi,
                        s.weight,
                        expect
                    );
                }
            }
            assert!(n_ok > 0 || wo.z.abs() < 0.1, "{}: no sample succeeded for wo={wo}", c.name);
        }
    }
}

#[test]
fn delta_bsdfs_have_no_eval_or_pdf() {
    let mut rng = Rng(2);
    for c in all_cases() {
        if !c.bsdf.is_delta() {
            continue;
        }
        for wo in outgoing_dirs(&c.bsdf) {
            for _ in 0..200 {
                if let Some(s) = c.bsdf.sample(wo, rng.vec2(), rng.f32()) {
                    assert!(s.delta, "{}: non-delta sample from a delta BSDF", c.name);
                    assert_eq!(c.bsdf.eval(wo, s.wi), Vec3::ZERO, "{}", c.name);
                    assert_eq!(c.bsdf.pdf(wo, s.wi), 0.0, "{}", c.name);
                }
            }
        }
    }
}

#[test]
fn which_bsdfs_are_delta() {
    let d = |b: SurfaceBsdf| b.is_delta();
    assert!(d(SurfaceBsdf::Conductor { f0: Vec3::ONE, alpha: 0.0 }));
    assert!(!d(SurfaceBsdf::Conductor { f0: Vec3::ONE, alpha: MIN_ALPHA }));
    assert!(d(SurfaceBsdf::Dielectric { eta: 1.5, alpha: 0.0, tint: Vec3::ONE }));
    assert!(d(SurfaceBsdf::Dielectric { eta: 1.0, alpha: 0.5, tint: Vec3::ONE }), "index-matched is a pass-through");
    assert!(!d(SurfaceBsdf::Dielectric { eta: 1.5, alpha: 0.1, tint: Vec3::ONE }));
    assert!(!d(SurfaceBsdf::Glossy { albedo: Vec3::ONE, alpha: 0.0, eta: 1.5 }), "glossy keeps its diffuse base");
    assert!(!d(SurfaceBsdf::Diffuse { albedo: Vec3::ONE }));
}

/// Whether a transmission pair is within a few degrees of the microfacet's
/// critical angle, where 1 − F ∝ cos θt is ill-conditioned in f32.
fn near_critical_angle(b: &SurfaceBsdf, wo: Vec3, wi: Vec3) -> bool {
    let SurfaceBsdf::Dielectric { .. } = b else { return false };
    if wo.z * wi.z >= 0.0 {
        return false;
    }
    let m = (wi * etap(b, wo, wi) + wo).normalize();
    wo.dot(m).abs() < 0.05 || wi.dot(m).abs() < 0.05
}

#[test]
fn reflection_is_reciprocal_and_transmission_obeys_eta_squared() {
    let mut rng = Rng(3);
    for c in all_cases() {
        if c.bsdf.is_delta() {
            continue;
        }
        let tol = tol_for(&c.bsdf).max(1e-3);
        for _ in 0..3000 {
            let wo = bsdf_common::dir((rng.f32() * 0.99 * PI).max(1e-3), rng.f32() * TAU);
            let wi = bsdf_common::dir((rng.f32() * 0.99 * PI).max(1e-3), rng.f32() * TAU);
            if !c.bsdf.is_transmissive() && wo.z * wi.z < 0.0 {
                assert_eq!(c.bsdf.eval(wo, wi), Vec3::ZERO, "{}: reflection-only BSDF transmits", c.name);
                continue;
            }
            if near_critical_angle(&c.bsdf, wo, wi) {
                continue;
            }
            // f(wo, wi) / η_o² = f(wi, wo) / η_i², with η of each direction's side.
            let side = |w: Vec3| match c.bsdf {
                SurfaceBsdf::Dielectric { eta, .. } if w.z < 0.0 => eta,
                _ => 1.0,
            };
            let a = c.bsdf.eval(wo, wi) / wi.z.abs() / (side(wo) * side(wo));
            let b = c.bsdf.eval(wi, wo) / wo.z.abs() / (side(wi) * side(wi));
            for k in 0..3 {
                assert!(rel_close(a[k], b[k], tol), "{} wo={wo} wi={wi}: {a} vs {b}", c.name);
            }
        }
    }
}

#[test]
fn smooth_dielectric_splits_energy_exactly() {
    for eta in [1.5f32, 1.0 / 1.5, 2.4, 1.0] {
        let b = SurfaceBsdf::Dielectric { eta, alpha: 0.0, tint: Vec3::ONE };
        for deg in [0.0f32, 20.0, 45.0, 70.0, 89.0] {
            for sign in [1.0f32, -1.0] {
                let w = dir(deg.to_radians(), 0.3);
                let wo = Vec3::new(w.x, w.y, sign * w.z);
                // uc = 0 picks reflection when R > 0; uc just below 1 picks
                // transmission unless there is total internal reflection.
                let r = b.sample(wo, Vec2::splat(0.5), 0.0).unwrap();
                let t = b.sample(wo, Vec2::splat(0.5), 0.999_999).unwrap();
                let reflect_energy = if r.wi.z * wo.z > 0.0 {
                    assert_eq!(r.wi, Vec3::new(-wo.x, -wo.y, wo.z));
                    r.weight.x * r.pdf
                } else {
                    assert_eq!(eta, 1.0, "only an index-matched interface never reflects");
                    0.0
                };
                let transmit_energy = if t.wi.z * wo.z < 0.0 {
                    let ep = etap(&b, wo, t.wi);
                    // Snell's law in the local frame.
                    let sin_o = (1.0 - wo.z * wo.z).sqrt();
                    let sin_i = (1.0 - t.wi.z * t.wi.z).sqrt();
                    assert!((sin_o - ep * sin_i).abs() < 1e-4, "Snell: {sin_o} vs {ep} * {sin_i}");
                    assert!((t.weight.x * ep * ep - 1.0).abs() < 1e-5, "radiance 1/eta'^2 factor");
                    t.weight.x * t.pdf * ep * ep
                } else {
                    assert_eq!(r.pdf, 1.0, "total internal reflection reflects everything");
                    0.0
                };
                let total = reflect_energy + transmit_energy;
                assert!((total - 1.0).abs() < 1e-5, "eta={eta} deg={deg} sign={sign}: R + T = {total}");
            }
        }
    }
    // Normal incidence Fresnel for eta 1.5 is 0.04.
    let b = SurfaceBsdf::Dielectric { eta: 1.5, alpha: 0.0, tint: Vec3::ONE };
    let r = b.sample(Vec3::Z, Vec2::ZERO, 0.0).unwrap();
    assert!((r.pdf - 0.04).abs() < 1e-6, "F(0) = {}", r.pdf);
}

#[test]
fn tint_applies_on_transmission_only() {
    let tint = Vec3::new(0.9, 0.5, 0.2);
    let b = SurfaceBsdf::Dielectric { eta: 1.5, alpha: 0.0, tint };
    let wo = dir(0.3, 0.0);
    let r = b.sample(wo, Vec2::ZERO, 0.0).unwrap();
    assert_eq!(r.weight, Vec3::ONE);
    let t = b.sample(wo, Vec2::ZERO, 0.99).unwrap();
    assert!((t.weight * 2.25 - tint).abs().max_element() < 1e-5, "{}", t.weight);
}

#[test]
fn perfect_mirror_reflects_everything() {
    let b = SurfaceBsdf::Conductor { f0: Vec3::ONE, alpha: 0.0 };
    for deg in [0.0f32, 45.0, 89.9] {
        let wo = dir(deg.to_radians(), 1.0);
        let s = b.sample(wo, Vec2::splat(0.3), 0.5).unwrap();
        assert!(s.delta);
        assert_eq!(s.weight, Vec3::ONE);
        assert!((s.wi - Vec3::new(-wo.x, -wo.y, wo.z)).length() < 1e-6);
    }
}

#[test]
fn two_sided_surfaces_mirror_the_frame() {
    let mut rng = Rng(4);
    for c in all_cases() {
        if c.bsdf.is_transmissive() {
            continue;
        }
        for _ in 0..200 {
            let wo = dir(rng.f32() * 1.5, rng.f32() * TAU);
            let wi = dir(rng.f32() * 1.5, rng.f32() * TAU);
            let flip = |w: Vec3| Vec3::new(w.x, w.y, -w.z);
            assert_eq!(c.bsdf.eval(wo, wi), c.bsdf.eval(flip(wo), flip(wi)), "{}", c.name);
            assert_eq!(c.bsdf.pdf(wo, wi), c.bsdf.pdf(flip(wo), flip(wi)), "{}", c.name);
            let (u, uc) = (rng.vec2(), rng.f32());
            let a = c.bsdf.sample(wo, u, uc).map(|s| s.wi);
            let b = c.bsdf.sample(flip(wo), u, uc).map(|s| flip(s.wi));
            assert_eq!(a, b, "{}", c.name);
        }
    }
}

fn assert_finite(c: &str, b: &SurfaceBsdf, wo: Vec3, wi: Vec3, u: Vec2, uc: f32) {
    let f = b.eval(wo, wi);
    assert!(f.is_finite() && f.min_element() >= 0.0, "{c}: eval({wo}, {wi}) = {f}");
    let p = b.pdf(wo, wi);
    assert!(p.is_finite() && p >= 0.0, "{c}: pdf({wo}, {wi}) = {p}");
    if let Some(s) = b.sample(wo, u, uc) {
        assert!(s.wi.is_finite() && (s.wi.length() - 1.0).abs() < 1e-3, "{c}: wi {}", s.wi);
        assert!(s.weight.is_finite() && s.weight.min_element() >= 0.0, "{c}: weight {}", s.weight);
        assert!(s.pdf.is_finite() && s.pdf > 0.0, "{c}: pdf {}", s.pdf);
    }
}

#[test]
fn edge_inputs_never_give_nan() {
    let zs = [0.0f32, 1e-30, 1e-12, 1e-7, 1e-6, 1e-4, 1e-2, 0.5, 1.0];
    let us = [0.0f32, 1e-7, 0.5, 0.999_999_94];
    for c in all_cases() {
        for &z in &zs {
            for sign in [1.0f32, -1.0] {
                let s = (1.0 - z * z).max(0.0).sqrt();
                let wo = Vec3::new(s, 0.0, sign * z);
                for &z2 in &zs {
                    let wi = Vec3::new(-(1.0 - z2 * z2).max(0.0).sqrt(), 0.0, z2);
                    for &ux in &us {
                        for &uy in &us {
                            for uc in [0.0, 0.5, 0.999_999_94] {
                                assert_finite(&c.name, &c.bsdf, wo, wi, Vec2::new(ux, uy), uc);
                                assert_finite(&c.name, &c.bsdf, wo, -wi, Vec2::new(ux, uy), uc);
                            }
                        }
                    }
                }
            }
        }
    }
}

#[test]
fn bad_parameters_never_give_nan() {
    let weird = [f32::NAN, -1.0, 0.0, 1e-9, 1e9, f32::INFINITY];
    let mut rng = Rng(5);
    for &a in &weird {
        for &e in &weird {
            let bsdfs = [
                SurfaceBsdf::Conductor { f0: Vec3::ONE, alpha: a },
                SurfaceBsdf::Dielectric { eta: e, alpha: a, tint: Vec3::ONE },
                SurfaceBsdf::Glossy { albedo: Vec3::ONE, alpha: a, eta: e },
            ];
            for b in bsdfs {
                for _ in 0..50 {
                    let wo = dir(rng.f32() * PI, rng.f32() * TAU);
                    let wi = dir(rng.f32() * PI, rng.f32() * TAU);
                    assert_finite(&format!("{b:?}"), &b, wo, wi, rng.vec2(), rng.f32());
                }
            }
        }
    }
}

fn any_bsdf() -> impl Strategy<Value = SurfaceBsdf> {
    let alpha = prop_oneof![Just(0.0f32), Just(MIN_ALPHA), 0.0f32..1.0];
    let eta = prop_oneof![Just(1.0f32), 0.3f32..3.0];
    let c = 0.0f32..=1.0;
    prop_oneof![
        (c.clone(), c.clone(), c.clone()).prop_map(|(r, g, b)| SurfaceBsdf::Diffuse { albedo: Vec3::new(r, g, b) }),
        (c.clone(), c.clone(), alpha.clone())
            .prop_map(|(r, g, a)| SurfaceBsdf::Conductor { f0: Vec3::new(r, g, 0.5), alpha: a }),
        (eta.clone(), alpha.clone(), c.clone()).prop_map(|(e, a, t)| SurfaceBsdf::Dielectric {
            eta: e,
            alpha: a,
            tint: Vec3::splat(t)
        }),
        (c.clone(), alpha, eta).prop_map(|(r, a, e)| SurfaceBsdf::Glossy { albedo: Vec3::splat(r), alpha: a, eta: e }),
    ]
}

fn any_dir() -> impl Strategy<Value = Vec3> {
    (-1.0f32..=1.0, 0.0f32..std::f32::consts::TAU).prop_map(|(z, phi)| {
        let s = (1.0 - z * z).max(0.0).sqrt();
        Vec3::new(s * phi.cos(), s * phi.sin(), z)
    })
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 2000, ..ProptestConfig::default() })]
    #[test]
    fn random_inputs_give_finite_non_negative_values(
        b in any_bsdf(), wo in any_dir(), wi in any_dir(),
        ux in 0.0f32..1.0, uy in 0.0f32..1.0, uc in 0.0f32..1.0,
    ) {
        assert_finite("random", &b, wo, wi, Vec2::new(ux, uy), uc);
        // Weights of non-delta samples never exceed 1 by more than rounding for
        // reflection (VNDF sampling bounds G2/G1 · F ≤ 1; diffuse weight = albedo).
        // (Glossy mixes lobes, so its one-sample weights may exceed 1.)
        if let (false, Some(s)) = (matches!(b, SurfaceBsdf::Glossy { .. }), b.sample(wo, Vec2::new(ux, uy), uc)) {
            let ep = etap(&b, wo, s.wi);
            prop_assert!(s.weight.max_element() * ep * ep <= 1.0 + 1e-3, "{b:?} {wo} -> {s:?}");
        }
    }
}

#[test]
fn microfacet_terms_match_textbook_forms() {
    use dasr_render::microfacet::{fresnel_dielectric, fresnel_schlick, Ggx};
    // Exact Fresnel against the two-ratio textbook form in f64.
    for eta in [1.0f64, 1.2, 1.5, 2.4, 1.0 / 1.5, 0.5] {
        for i in 0..=200 {
            let cos_i = -1.0 + 2.0 * i as f64 / 200.0;
            let (c, e) = if cos_i < 0.0 { (-cos_i, 1.0 / eta) } else { (cos_i, eta) };
            let sin2_t = (1.0 - c * c) / (e * e);
            let want = if sin2_t >= 1.0 {
                1.0
            } else {
                let ct = (1.0 - sin2_t).sqrt();
                let rs = (e * c - ct) / (e * c + ct);
                let rp = (c - e * ct) / (c + e * ct);
                0.5 * (rs * rs + rp * rp)
            };
            let got = fresnel_dielectric(cos_i as f32, eta as f32) as f64;
            assert!((got - want).abs() < 2e-4 || (c < 1e-3), "F({cos_i}, {eta}) = {got}, want {want}");
        }
    }
    assert!((fresnel_schlick(Vec3::splat(0.04), 1.0) - Vec3::splat(0.04)).abs().max_element() < 1e-7);
    assert_eq!(fresnel_schlick(Vec3::splat(0.04), 0.0), Vec3::ONE);
    // G1 against 1 / (1 + Λ).
    for alpha in [MIN_ALPHA, 0.1, 0.5, 1.0] {
        let g = Ggx::new(alpha).unwrap();
        for i in 1..100 {
            let w = dir(i as f32 / 100.0 * std::f32::consts::FRAC_PI_2, 0.3);
            let want = 1.0 / (1.0 + g.lambda(w));
            assert!((g.g1(w) - want).abs() < 1e-5, "G1 at alpha {alpha}, {w}: {} vs {want}", g.g1(w));
        }
    }
}
