//! Statistical equivalence of the simulator with the real renderer: for a
//! fixed count map, simulated I_s (one per independently rendered store) and
//! I_s rendered directly by `dasr-render` have the same per-pixel mean and
//! variance. Seeds are fixed, so the test is deterministic; the tolerances
//! are stated next to each assertion.

use dasr_render::render::{PreparedScene, RenderSettings, Renderer};
use dasr_render::shapes::{cuboid, quad};
use dasr_render::{Albedo, Bsdf, Environment, Instance, Material, Scene};
use dasr_simulator::{render_view, Overflow, Region, RenderSimulator, StoreLayout, ViewSpec, CHANNELS};
use glam::{Affine3A, Vec3};
use rand::SeedableRng;

fn scene() -> Scene {
    let mut s = Scene::default();
    let diffuse = |s: &mut Scene, a: f32, e: f32| {
        s.add_material(Material {
            name: format!("d{a}"),
            bsdf: Bsdf::Diffuse { albedo: Albedo::Constant(Vec3::splat(a)) },
            emission: Vec3::splat(e),
        })
    };
    let floor = diffuse(&mut s, 0.7, 0.0);
    let light = diffuse(&mut s, 0.0, 8.0);
    let boxm = diffuse(&mut s, 0.5, 0.0);
    for mesh in [
        quad(Vec3::ZERO, Vec3::X * 2.0, -Vec3::Z * 2.0, floor),
        quad(Vec3::new(0.3, 1.5, 0.0), Vec3::X * 0.3, Vec3::Z * 0.3, light),
        cuboid(Vec3::new(-0.4, 0.0, -0.4), Vec3::new(0.2, 0.6, 0.2), boxm),
    ] {
        let m = s.add_mesh(mesh);
        s.add_instance(Instance::new(m, Affine3A::IDENTITY));
    }
    s.environment = Some(Environment::Constant(Vec3::splat(0.3)));
    s.camera.position = Vec3::new(0.0, 1.2, 2.5);
    s.camera.target = Vec3::new(0.0, 0.3, 0.0);
    s
}

#[test]
fn simulated_counts_match_direct_renders_in_mean_and_variance() {
    let (w, h) = (8u32, 6u32);
    let m = (w * h) as usize;
    let prepared = PreparedScene::new(&scene()).unwrap();
    let settings = RenderSettings::new(w, h).max_depth(3);
    let layout = StoreLayout { levels: 3, alternatives: 2, reference_spp: 2 };
    let counts: Vec<u32> = (0..m as u32).map(|p| 1 + p % 7).collect();
    const N: usize = 160;

    let mut sim = vec![Vec::with_capacity(N); CHANNELS * m];
    let mut dir = vec![Vec::with_capacity(N); CHANNELS * m];
    let mut rng = rand_pcg::Pcg64::seed_from_u64(3);
    for k in 0..N as u64 {
        let spec = ViewSpec { view: format!("eq/{k}"), config_key: "test".into(), seed: 1000 + k };
        let store = render_view(&prepared, settings, layout, &spec, &|_, _| {}).unwrap();
        let simulator = RenderSimulator::new(&store);
        let alts = simulator.draw_alternatives(&mut rng);
        let s = simulator.compose(&counts, Region::full(w, h), &alts, Overflow::Error).unwrap();
        let direct = Renderer::new(&prepared, settings.seed(0xD1EC7 + k)).render_counts(&counts).unwrap();
        let direct = dasr_simulator::PlanarImage::from_buffers(&direct);
        for i in 0..CHANNELS * m {
            sim[i].push(s.image.data[i] as f64);
            dir[i].push(direct.data[i] as f64);
        }
    }
    let stats = |v: &[f64]| {
        let mean = v.iter().sum::<f64>() / v.len() as f64;
        let var = v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (v.len() - 1) as f64;
        (mean, var)
    };
    let (mut z2, mut nz, mut log_ratio, mut nr) = (0.0, 0, 0.0, 0);
    let mut max_z: f64 = 0.0;
    for i in 0..CHANNELS * m {
        let ((ms, vs), (md, vd)) = (stats(&sim[i]), stats(&dir[i]));
        if vs + vd < 1e-12 {
            assert!((ms - md).abs() < 1e-5, "noise-free value {i}: {ms} vs {md}");
            continue;
        }
        let z = (ms - md) / ((vs + vd) / N as f64).sqrt();
        z2 += z * z;
        nz += 1;
        max_z = max_z.max(z.abs());
        if vs > 1e-9 && vd > 1e-9 {
            log_ratio += (vs / vd).ln();
            nr += 1;
        }
    }
    let mean_z2 = z2 / nz as f64;
    let mean_log_ratio = log_ratio / nr as f64;
    eprintln!("{nz} noisy values: mean z^2 {mean_z2:.3}, max |z| {max_z:.2}; {nr} variance ratios: mean ln {mean_log_ratio:.4}");
    assert!(nz > 100 && nr > 100, "the scene must be noisy at most pixels");
    // z^2 averages 1 when the means agree (z^2 is chi-square with 1 dof); with
    // ~hundreds of (correlated across channels) values, 0.6..1.6 is generous.
    assert!((0.6..1.6).contains(&mean_z2), "means differ: mean z^2 = {mean_z2}");
    assert!(max_z < 5.5, "a pixel's mean differs: max |z| = {max_z}");
    // ln(s1^2/s2^2) has sd ~ sqrt(4/N) = 0.16 per value; averaged over > 100
    // values the mean is within ±0.1 unless the variances really differ
    // (a wrong weight, e.g. 1/levels instead of 2^i/s, shifts it by > 0.3).
    assert!(mean_log_ratio.abs() < 0.1, "variances differ: mean ln ratio = {mean_log_ratio}");
}
