//! Per-call cost of the shading kernels the integrator runs at every
//! bounce: BSDF sample + eval + pdf (one bounce with NEE and MIS), the
//! environment's sample and eval, and texture lookups. Each iteration runs
//! 1024 prepared inputs, so criterion's time / 1024 is the cost per call.
//!
//! `cargo bench -p dasr-render --bench bsdf`

use std::hint::black_box;

use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use dasr_render::{Environment, ImageTexture, SurfaceBsdf, Texture};
use glam::{Vec2, Vec3};

const N: usize = 1024;

struct Inputs {
    wo: Vec<Vec3>,
    wi: Vec<Vec3>,
    u: Vec<Vec2>,
    uc: Vec<f32>,
}

fn inputs() -> Inputs {
    let mut s = 0x1234_5678u64;
    let mut f = move || {
        s = s.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        (s >> 40) as f32 / (1u64 << 24) as f32
    };
    let mut dir = |upper: bool| {
        let z = if upper { f() } else { 2.0 * f() - 1.0 };
        let phi = std::f32::consts::TAU * f();
        let r = (1.0 - z * z).max(0.0).sqrt();
        Vec3::new(r * phi.cos(), r * phi.sin(), z)
    };
    let wo = (0..N).map(|_| dir(true)).collect();
    let wi = (0..N).map(|_| dir(false)).collect();
    let mut g = move || {
        s = s.wrapping_add(0x9e37_79b9_7f4a_7c15);
        ((s >> 40) as f32) / (1u64 << 24) as f32
    };
    let u = (0..N).map(|_| Vec2::new(g(), g())).collect();
    let uc = (0..N).map(|_| g()).collect();
    Inputs { wo, wi, u, uc }
}

fn bench_bsdfs(c: &mut Criterion) {
    let inp = inputs();
    let cases = [
        ("diffuse", SurfaceBsdf::Diffuse { albedo: Vec3::splat(0.7) }),
        ("conductor_rough", SurfaceBsdf::Conductor { f0: Vec3::new(1.0, 0.8, 0.4), alpha: 0.2 }),
        ("conductor_mirror", SurfaceBsdf::Conductor { f0: Vec3::ONE, alpha: 0.0 }),
        ("dielectric_smooth", SurfaceBsdf::Dielectric { eta: 1.5, alpha: 0.0, tint: Vec3::ONE }),
        ("dielectric_rough", SurfaceBsdf::Dielectric { eta: 1.5, alpha: 0.2, tint: Vec3::ONE }),
        ("glossy_rough", SurfaceBsdf::Glossy { albedo: Vec3::splat(0.5), alpha: 0.2, eta: 1.5 }),
    ];
    let mut group = c.benchmark_group("bounce");
    group.throughput(Throughput::Elements(N as u64));
    for (name, b) in cases {
        // One bounce: eval + pdf toward a light sample, then sample the BSDF.
        group.bench_function(name, |bench| {
            bench.iter(|| {
                let mut acc = Vec3::ZERO;
                for i in 0..N {
                    let b = black_box(b);
                    acc += b.eval(inp.wo[i], inp.wi[i]) * b.pdf(inp.wo[i], inp.wi[i]);
                    if let Some(s) = b.sample(inp.wo[i], inp.u[i], inp.uc[i]) {
                        acc += s.weight * s.pdf;
                    }
                }
                acc
            })
        });
    }
    group.finish();
}

fn bench_environment_and_textures(c: &mut Criterion) {
    let inp = inputs();
    let sky = Environment::Sky { zenith: Vec3::new(0.3, 0.5, 1.5), horizon: Vec3::ONE, ground: Vec3::splat(0.2) };
    let mut group = c.benchmark_group("lookup");
    group.throughput(Throughput::Elements(N as u64));
    group.bench_function("sky_sample_eval_pdf", |bench| {
        bench.iter(|| {
            let mut acc = Vec3::ZERO;
            for i in 0..N {
                let (d, l, p) = black_box(&sky).sample(inp.u[i]);
                acc += l * p + black_box(&sky).eval(inp.wi[i]) * black_box(&sky).pdf(d);
            }
            acc
        })
    });
    let texels: Vec<Vec3> = (0..256 * 256).map(|i| Vec3::splat((i % 251) as f32 / 251.0)).collect();
    let textures = [
        ("image_bilinear", Texture::Image(ImageTexture::from_linear(256, 256, texels).unwrap())),
        ("checker", Texture::Checker { a: Vec3::ZERO, b: Vec3::ONE, scale: 8.0 }),
        ("noise_4_octaves", Texture::Noise { a: Vec3::ZERO, b: Vec3::ONE, scale: 8.0, octaves: 4, seed: 1 }),
        ("marble", Texture::Marble { a: Vec3::ZERO, b: Vec3::ONE, scale: 4.0, turbulence: 1.0, seed: 1 }),
    ];
    for (name, t) in &textures {
        group.bench_function(*name, |bench| {
            bench.iter(|| {
                let mut acc = Vec3::ZERO;
                for i in 0..N {
                    acc += black_box(t).eval(inp.u[i] * 3.0);
                }
                acc
            })
        });
    }
    group.finish();
}

criterion_group!(benches, bench_bsdfs, bench_environment_and_textures);
criterion_main!(benches);
