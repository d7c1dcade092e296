//! Integral properties of every BSDF, checked numerically with fixed seeds:
//! - the pdf integrates over the sphere to the fraction of samples that are
//!   non-delta and succeed (1 minus delta lobes minus rejected samples);
//! - `sample()` draws from `pdf()` (chi-square test on a (θ, φ) histogram);
//! - the directional albedo ∫ f |cos| (with refraction's 1/η'² undone, i.e.
//!   in importance units) is at most 1, equals 1 where energy is conserved
//!   exactly (white diffuse, white mirror), and the grid integral of `eval`
//!   equals the Monte Carlo mean of sample weights.
//!
//! Tolerances: Monte Carlo terms use 4 standard errors of the estimate from
//! the samples themselves; the (θ, φ) midpoint grids (400², or 550² for alpha < 0.2) add 0.5%.
//! Lobes with alpha below 0.1 (0.2 at grazing angles) are too narrow for the grids and are only
//! checked by Monte Carlo.

mod bsdf_common;

use bsdf_common::{
    all_cases, alpha_of, chi_square, dir, etap, integrate_sphere, integrate_sphere3, outgoing_dirs, Rng,
};
use dasr_render::microfacet::{fresnel_dielectric, fresnel_diffuse_reflectance};
use dasr_render::SurfaceBsdf;
use glam::Vec3;

/// Grid resolution in θ and φ: finer for narrow lobes.
fn grid_for(b: &SurfaceBsdf) -> usize {
    if alpha_of(b) >= 0.2 {
        400
    } else {
        550
    }
}

/// Whether the grid resolves the lobe: narrow lobes at grazing `wo`
/// squeeze into a few cells, and rough transmission at grazing `wo` ends
/// in a tall step (where microfacets turn back-facing) along a curve the
/// (θ, φ) grid cuts at random, an O(cell) error of about 1%.
fn grid_resolvable(b: &SurfaceBsdf, wo: Vec3) -> bool {
    let a = alpha_of(b);
    let grazing = wo.z.abs() <= 0.3;
    !b.is_delta() && a >= 0.1 && (a >= 0.2 || !grazing) && !(b.is_transmissive() && grazing)
}

#[test]
fn pdf_integrates_to_the_non_delta_sample_fraction() {
    let mut rng = Rng(11);
    for c in all_cases() {
        for wo in outgoing_dirs(&c.bsdf) {
            if !grid_resolvable(&c.bsdf, wo) {
                continue;
            }
            let n_grid = grid_for(&c.bsdf);
            let integral = integrate_sphere(n_grid, n_grid, |wi| c.bsdf.pdf(wo, wi) as f64);
            let n = 20_000;
            let ok = (0..n).filter(|_| matches!(c.bsdf.sample(wo, rng.vec2(), rng.f32()), Some(s) if !s.delta)).count();
            let frac = ok as f64 / n as f64;
            let sigma = (frac * (1.0 - frac) / n as f64).sqrt();
            assert!(
                (integral - frac).abs() <= 4.0 * sigma + 0.005,
                "{} wo={wo}: ∫pdf = {integral:.4}, non-delta sample fraction = {frac:.4}",
                c.name
            );
            assert!(integral <= 1.005, "{} wo={wo}: ∫pdf = {integral}", c.name);
        }
    }
}

#[test]
fn samples_follow_the_pdf_chi_square() {
    let mut rng = Rng(12);
    for c in all_cases() {
        if c.bsdf.is_delta() || alpha_of(&c.bsdf) < 0.1 {
            continue;
        }
        let mut wos = vec![dir(0.0, 0.0), dir(45f32.to_radians(), 0.4), dir(80f32.to_radians(), 1.1)];
        if c.bsdf.is_transmissive() {
            wos.push(dir(135f32.to_radians(), 2.0));
        }
        for wo in wos {
            let b = c.bsdf;
            let (chi2, dof, z) = chi_square(
                60_000,
                16,
                32,
                12,
                || b.sample(wo, rng.vec2(), rng.f32()).filter(|s| !s.delta).map(|s| s.wi),
                |wi| b.pdf(wo, wi) as f64,
            );
            // z = 4.5 is a p-value of about 3e-6 for a correct sampler.
            assert!(z < 4.5, "{} wo={wo}: chi2 = {chi2:.1} with {dof} dof (z = {z:.2})", c.name);
        }
    }
}

/// Monte Carlo directional albedo in importance units: (non-delta mean,
/// delta mean, standard error of the total), per channel maximum.
fn mc_albedo(b: &SurfaceBsdf, wo: Vec3, n: usize, rng: &mut Rng) -> (Vec3, Vec3, f32) {
    let (mut nd, mut d) = (Vec3::ZERO, Vec3::ZERO);
    let mut sq = 0.0f64;
    for _ in 0..n {
        if let Some(s) = b.sample(wo, rng.vec2(), rng.f32()) {
            let ep = etap(b, wo, s.wi);
            let w = s.weight * ep * ep;
            if s.delta {
                d += w;
            } else {
                nd += w;
            }
            sq += (w.max_element() as f64).powi(2);
        }
    }
    let (nd, d) = (nd / n as f32, d / n as f32);
    let mean = (nd + d).max_element() as f64;
    let var = (sq / n as f64 - mean * mean).max(0.0);
    (nd, d, (var / n as f64).sqrt() as f32)
}

#[test]
fn directional_albedo_is_bounded_and_matches_eval() {
    let mut rng = Rng(13);
    for c in all_cases() {
        for wo in outgoing_dirs(&c.bsdf) {
            let (nd, d, se) = mc_albedo(&c.bsdf, wo, 20_000, &mut rng);
            let total = nd + d;
            assert!(total.max_element() <= 1.0 + 4.0 * se + 1e-3, "{} wo={wo}: albedo {total} > 1 (se {se})", c.name);
            if grid_resolvable(&c.bsdf, wo) {
                let n_grid = grid_for(&c.bsdf);
                let g = integrate_sphere3(n_grid, n_grid, |wi| {
                    let ep = etap(&c.bsdf, wo, wi);
                    c.bsdf.eval(wo, wi) * ep * ep
                });
                for k in 0..3 {
                    assert!(
                        (g[k] - nd[k] as f64).abs() <= 4.0 * se as f64 + 0.005 * g[k].max(0.02),
                        "{} wo={wo} channel {k}: ∫eval = {:.4}, mean weight = {:.4} (se {se})",
                        c.name,
                        g[k],
                        nd[k]
                    );
                }
            }
        }
    }
}

#[test]
fn energy_is_conserved_exactly_where_it_must_be() {
    let mut rng = Rng(14);
    let n = 20_000;
    for deg in [0.0f32, 40.0, 80.0, 89.5] {
        let wo = dir(deg.to_radians(), 0.2);
        let (nd, d, _) = mc_albedo(&SurfaceBsdf::Diffuse { albedo: Vec3::ONE }, wo, n, &mut rng);
        assert!(((nd + d) - Vec3::ONE).abs().max_element() < 1e-3, "white diffuse at {deg}°: {}", nd + d);
        let albedo = Vec3::new(0.5, 0.3, 0.8);
        let (nd, _, _) = mc_albedo(&SurfaceBsdf::Diffuse { albedo }, wo, n, &mut rng);
        assert!((nd - albedo).abs().max_element() < 1e-3, "diffuse albedo at {deg}°: {nd}");
        let (nd, d, _) = mc_albedo(&SurfaceBsdf::Conductor { f0: Vec3::ONE, alpha: 0.0 }, wo, n, &mut rng);
        assert_eq!(nd + d, Vec3::ONE, "white mirror at {deg}°");
        let gold = Vec3::new(1.0, 0.78, 0.34);
        let (_, d, _) = mc_albedo(&SurfaceBsdf::Conductor { f0: gold, alpha: 0.0 }, dir(0.0, 0.0), n, &mut rng);
        assert!((d - gold).abs().max_element() < 1e-4, "mirror at normal incidence reflects F0: {d}");
    }
    // Smooth dielectrics: R + T = 1 in importance units, for both sides.
    for eta in [1.5f32, 1.0 / 1.33] {
        for deg in [0.0f32, 30.0, 60.0, 85.0, 120.0, 150.0, 179.0] {
            let wo = dir(deg.to_radians(), 0.9);
            let (nd, d, se) = mc_albedo(&SurfaceBsdf::Dielectric { eta, alpha: 0.0, tint: Vec3::ONE }, wo, n, &mut rng);
            assert_eq!(nd, Vec3::ZERO);
            assert!((d.x - 1.0).abs() <= 1e-4 + se, "smooth glass eta={eta} at {deg}°: R+T = {}", d.x);
        }
    }
    // Nearly smooth rough lobes lose almost nothing to single-scattering masking.
    let wo = dir(0.2, 0.0);
    let (nd, _, _) = mc_albedo(&SurfaceBsdf::Conductor { f0: Vec3::ONE, alpha: 0.05 }, wo, n, &mut rng);
    assert!(nd.x > 0.99, "rough white conductor a=0.05: {nd}");
    let (nd, _, _) = mc_albedo(&SurfaceBsdf::Dielectric { eta: 1.5, alpha: 0.05, tint: Vec3::ONE }, wo, n, &mut rng);
    assert!(nd.x > 0.99, "rough glass a=0.05: {nd}");
    // White plastic: a smooth coating conserves energy exactly (the
    // internal bounces return what the coating's Fresnel holds back) for any
    // index; rough coatings stay within 10% of 1 up to 45°.
    for eta in [1.2f32, 1.5, 2.4, 4.0] {
        for deg in [0.0f32, 45.0, 80.0] {
            let wo = dir(deg.to_radians(), 0.1);
            let b = SurfaceBsdf::Glossy { albedo: Vec3::ONE, alpha: 0.0, eta };
            let grid = integrate_sphere(GRID_SMOOTH, GRID_SMOOTH, |wi| b.eval(wo, wi).x as f64);
            let total = grid + fresnel_dielectric(wo.z, eta) as f64;
            assert!((total - 1.0).abs() < 2e-3, "smooth white plastic eta={eta} at {deg}°: albedo {total}");
            // (Common plastics; at η = 2.4 and alpha 1 the rough lobe's
            // single-scattering loss alone is 12% at normal incidence.)
            for alpha in [0.1f32, 0.5, 1.0].into_iter().filter(|_| eta <= 1.5) {
                let b = SurfaceBsdf::Glossy { albedo: Vec3::ONE, alpha, eta };
                let (nd, d, _) = mc_albedo(&b, wo, n, &mut rng);
                // The base is weighted by the smooth transmittance 1 − F(cos θo),
                // but at grazing angles a rough coating reflects far less than
                // F(cos θo): energy is lost there (documented approximation).
                let low = if deg < 60.0 { 0.9 } else { 0.5 };
                assert!(
                    (low..1.01).contains(&(nd + d).x),
                    "rough white plastic eta={eta} a={alpha} at {deg}°: {}",
                    nd + d
                );
            }
        }
    }
}

const GRID_SMOOTH: usize = 200;

#[test]
fn diffuse_fresnel_reflectance_matches_quadrature() {
    for eta in [1.0f32, 1.05, 1.33, 1.5, 2.0, 2.4, 3.9, 1.0 / 1.5, 0.5, 0.3] {
        let n = 200_000;
        let direct: f64 = (0..n)
            .map(|k| {
                let mu = (k as f32 + 0.5) / n as f32;
                2.0 * mu as f64 * fresnel_dielectric(mu, eta) as f64
            })
            .sum::<f64>()
            / n as f64;
        let table = fresnel_diffuse_reflectance(eta) as f64;
        assert!((table - direct).abs() < 2e-4, "F̄({eta}) = {table}, quadrature {direct}");
    }
    // Glass: 9.2% of diffuse light is reflected from outside, 59.6% from inside.
    assert!((fresnel_diffuse_reflectance(1.5) - 0.0918).abs() < 2e-4);
    assert!((fresnel_diffuse_reflectance(1.0 / 1.5) - 0.5963).abs() < 2e-4);
}

#[test]
fn ggx_is_normalised_and_visible_normals_project_to_cos_theta() {
    use dasr_render::microfacet::Ggx;
    for alpha in [0.05f32, 0.2, 0.6, 1.0] {
        let g = Ggx::new(alpha).unwrap();
        let n_grid = if alpha < 0.2 { 700 } else { 300 };
        // Projected microfacet area equals the macro-surface area: ∫ D(h) cos θh dω = 1.
        let proj = integrate_sphere(n_grid, n_grid, |h| (g.d(h) * h.z.max(0.0)) as f64);
        assert!((proj - 1.0).abs() < 5e-3, "alpha {alpha}: ∫D cos = {proj}");
        for deg in [0.0f32, 45.0, 80.0] {
            let wo = dir(deg.to_radians(), 0.5);
            // Visible projected area (Heitz's weak white furnace): ∫ G1(wo) max(0, wo·h) D(h) dω = cos θo.
            let vis = integrate_sphere(n_grid, n_grid, |h| (g.g1(wo) * wo.dot(h).max(0.0) * g.d(h)) as f64);
            assert!((vis - wo.z as f64).abs() < 5e-3, "alpha {alpha} at {deg}°: {vis} vs {}", wo.z);
            // pdf_visible integrates to 1 (the same integral over cos θo).
            let p = integrate_sphere(n_grid, n_grid, |h| g.pdf_visible(wo, h) as f64);
            assert!((p - 1.0).abs() < 5e-3 / wo.z as f64, "alpha {alpha} at {deg}°: ∫pdf_visible = {p}");
        }
        assert!((g.g1(glam::Vec3::Z) - 1.0).abs() < 1e-6);
        assert_eq!(g.g1(glam::Vec3::X), 0.0);
        let (a, b) = (dir(0.3, 0.0), dir(1.2, 2.0));
        assert!(g.g2(a, b) <= g.g2_height_correlated(a, b) + 1e-7);
    }
}
