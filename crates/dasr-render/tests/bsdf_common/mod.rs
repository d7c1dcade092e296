//! Shared helpers of the `bsdf_*` tests: a deterministic RNG, the list of
//! BSDF configurations every test runs over, outgoing directions, spherical
//! integration on a (θ, φ) grid, and a chi-square goodness-of-fit test.
#![allow(dead_code)]

use std::f32::consts::PI;

use dasr_render::microfacet::MIN_ALPHA;
use dasr_render::SurfaceBsdf;
use glam::{Vec2, Vec3};

/// SplitMix64: tiny, deterministic, good enough for test sampling.
pub struct Rng(pub u64);

impl Rng {
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^ (z >> 31)
    }
    /// Uniform in [0, 1).
    pub fn f32(&mut self) -> f32 {
        (self.next_u64() >> 40) as f32 * (1.0 / (1u64 << 24) as f32)
    }
    pub fn vec2(&mut self) -> Vec2 {
        Vec2::new(self.f32(), self.f32())
    }
}

/// A labelled BSDF configuration.
pub struct Case {
    pub name: String,
    pub bsdf: SurfaceBsdf,
}

fn case(name: impl Into<String>, bsdf: SurfaceBsdf) -> Case {
    Case { name: name.into(), bsdf }
}

/// Every BSDF over a spread of parameters, including the edge values.
pub fn all_cases() -> Vec<Case> {
    let mut v = vec![
        case("diffuse white", SurfaceBsdf::Diffuse { albedo: Vec3::ONE }),
        case("diffuse colour", SurfaceBsdf::Diffuse { albedo: Vec3::new(0.5, 0.3, 0.8) }),
    ];
    for alpha in [0.0, MIN_ALPHA, 0.05, 0.2, 0.5, 1.0] {
        v.push(case(format!("conductor white a={alpha}"), SurfaceBsdf::Conductor { f0: Vec3::ONE, alpha }));
        v.push(case(
            format!("conductor gold a={alpha}"),
            SurfaceBsdf::Conductor { f0: Vec3::new(1.0, 0.78, 0.34), alpha },
        ));
    }
    for eta in [1.5, 1.0 / 1.33, 1.0] {
        for alpha in [0.0, MIN_ALPHA, 0.1, 0.3, 0.7] {
            v.push(case(
                format!("dielectric eta={eta} a={alpha}"),
                SurfaceBsdf::Dielectric { eta, alpha, tint: Vec3::ONE },
            ));
        }
    }
    v.push(case("dielectric tinted", SurfaceBsdf::Dielectric { eta: 1.5, alpha: 0.2, tint: Vec3::new(0.9, 0.5, 0.2) }));
    for alpha in [0.0, MIN_ALPHA, 0.05, 0.3, 0.8] {
        for albedo in [Vec3::ONE, Vec3::new(0.8, 0.4, 0.1)] {
            v.push(case(format!("glossy albedo={albedo} a={alpha}"), SurfaceBsdf::Glossy { albedo, alpha, eta: 1.5 }));
        }
    }
    v.push(case("glossy eta=1", SurfaceBsdf::Glossy { albedo: Vec3::ONE, alpha: 0.3, eta: 1.0 }));
    v.push(case("glossy eta=2.4", SurfaceBsdf::Glossy { albedo: Vec3::splat(0.6), alpha: 0.2, eta: 2.4 }));
    v.push(case("glossy eta=0.7 (clamped)", SurfaceBsdf::Glossy { albedo: Vec3::ONE, alpha: 0.2, eta: 0.7 }));
    v
}

/// GGX alpha of a case (0 for diffuse).
pub fn alpha_of(b: &SurfaceBsdf) -> f32 {
    match *b {
        SurfaceBsdf::Diffuse { .. } => 1.0,
        SurfaceBsdf::Conductor { alpha, .. } | SurfaceBsdf::Glossy { alpha, .. } => alpha,
        SurfaceBsdf::Dielectric { alpha, eta, .. } => {
            if (eta - 1.0).abs() < 1e-3 {
                0.0
            } else {
                alpha
            }
        }
    }
}

/// Unit direction from polar angle θ (from +z) and azimuth φ.
pub fn dir(theta: f32, phi: f32) -> Vec3 {
    let (st, ct) = theta.sin_cos();
    let (sp, cp) = phi.sin_cos();
    Vec3::new(st * cp, st * sp, ct)
}

/// Outgoing directions to test a case with: above the surface for all,
/// also below for dielectrics.
pub fn outgoing_dirs(b: &SurfaceBsdf) -> Vec<Vec3> {
    let mut v: Vec<Vec3> = [0.0f32, 30.0, 60.0, 85.0].iter().map(|d| dir(d.to_radians(), 0.7)).collect();
    if b.is_transmissive() {
        let below: Vec<Vec3> = v.iter().map(|w| Vec3::new(w.x, w.y, -w.z)).collect();
        v.extend(below);
    }
    v
}

/// Integrates `f` over the sphere with the midpoint rule on an
/// `n_theta x n_phi` grid in (θ, φ).
pub fn integrate_sphere(n_theta: usize, n_phi: usize, mut f: impl FnMut(Vec3) -> f64) -> f64 {
    let dt = PI as f64 / n_theta as f64;
    let dp = 2.0 * PI as f64 / n_phi as f64;
    let mut sum = 0.0;
    for i in 0..n_theta {
        let theta = (i as f64 + 0.5) * dt;
        let w = theta.sin() * dt * dp;
        for j in 0..n_phi {
            let phi = (j as f64 + 0.5) * dp;
            sum += f(dir(theta as f32, phi as f32)) * w;
        }
    }
    sum
}

/// [`integrate_sphere`] for RGB-valued integrands.
pub fn integrate_sphere3(n_theta: usize, n_phi: usize, mut f: impl FnMut(Vec3) -> Vec3) -> [f64; 3] {
    let mut g = [0.0f64; 3];
    let dt = PI as f64 / n_theta as f64;
    let dp = 2.0 * PI as f64 / n_phi as f64;
    for i in 0..n_theta {
        let theta = (i as f64 + 0.5) * dt;
        let w = theta.sin() * dt * dp;
        for j in 0..n_phi {
            let phi = (j as f64 + 0.5) * dp;
            let v = f(dir(theta as f32, phi as f32));
            for k in 0..3 {
                g[k] += v[k] as f64 * w;
            }
        }
    }
    g
}

/// Relative index of the crossing from `wo`'s side to `wi`'s side.
pub fn etap(b: &SurfaceBsdf, wo: Vec3, wi: Vec3) -> f32 {
    match *b {
        SurfaceBsdf::Dielectric { eta, .. } if wo.z * wi.z < 0.0 => {
            if wo.z > 0.0 {
                eta
            } else {
                1.0 / eta
            }
        }
        _ => 1.0,
    }
}

/// Chi-square goodness of fit of samples drawn by `sample` against the
/// density `pdf` on a (θ, φ) histogram. Expected counts come from
/// integrating `pdf` over each bin on a finer grid; bins expecting fewer
/// than 5 are pooled. Returns (statistic, degrees of freedom, z-score of the
/// Wilson–Hilferty normal approximation).
pub fn chi_square(
    n_samples: usize,
    n_theta: usize,
    n_phi: usize,
    sub: usize,
    mut sample: impl FnMut() -> Option<Vec3>,
    mut pdf: impl FnMut(Vec3) -> f64,
) -> (f64, usize, f64) {
    let bin_of = |w: Vec3| {
        let theta = w.z.clamp(-1.0, 1.0).acos();
        let mut phi = w.y.atan2(w.x);
        if phi < 0.0 {
            phi += 2.0 * PI;
        }
        let i = ((theta / PI * n_theta as f32) as usize).min(n_theta - 1);
        let j = ((phi / (2.0 * PI) * n_phi as f32) as usize).min(n_phi - 1);
        i * n_phi + j
    };
    let mut observed = vec![0f64; n_theta * n_phi];
    for _ in 0..n_samples {
        if let Some(w) = sample() {
            observed[bin_of(w)] += 1.0;
        }
    }
    let mut expected = vec![0f64; n_theta * n_phi];
    let (ft, fp) = (n_theta * sub, n_phi * sub);
    let dt = PI as f64 / ft as f64;
    let dp = 2.0 * PI as f64 / fp as f64;
    for i in 0..ft {
        let theta = (i as f64 + 0.5) * dt;
        let w = theta.sin() * dt * dp;
        for j in 0..fp {
            let phi = (j as f64 + 0.5) * dp;
            let d = dir(theta as f32, phi as f32);
            expected[(i / sub) * n_phi + j / sub] += pdf(d) * w * n_samples as f64;
        }
    }
    let (mut chi2, mut dof) = (0.0, 0usize);
    let (mut pool_e, mut pool_o) = (0.0, 0.0);
    for (e, o) in expected.iter().zip(&observed) {
        if *e < 5.0 {
            pool_e += e;
            pool_o += o;
        } else {
            chi2 += (o - e) * (o - e) / e;
            dof += 1;
        }
    }
    if pool_e >= 5.0 {
        chi2 += (pool_o - pool_e) * (pool_o - pool_e) / pool_e;
        dof += 1;
    } else if pool_o > 20.0 {
        // Many samples where the pdf says there should be none.
        chi2 += 1e9;
    }
    let k = (dof.max(2) - 1) as f64;
    let z = ((chi2 / k).powf(1.0 / 3.0) - (1.0 - 2.0 / (9.0 * k))) / (2.0 / (9.0 * k)).sqrt();
    (chi2, dof, z)
}
