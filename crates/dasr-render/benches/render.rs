//! Renderer throughput and the cost of each feature.
//!
//! Prints samples/s and rays/s for a Cornell box at 256x256, max depth 5,
//! on 2 threads (the performance target is 5 M samples/s; the box is the
//! showcase's copy of Mitsuba 3's `cornell_box()`), and for every showcase
//! scene; then, for each
//! feature, the render time of the same scene with the feature enabled over
//! without it, measured interleaved in the same run (best of several
//! repeats), then runs criterion on the headline case.
//!
//! `cargo bench -p dasr-render --bench render` (set `DASR_BENCH_QUICK=1` to
//! skip criterion, `DASR_BENCH_PROFILE=1` to run only a longer Cornell box).

use std::time::{Duration, Instant};

use criterion::{criterion_group, Criterion};
use dasr_render::showcase::{cornell_box, showcase, showcase_names};
use dasr_render::*;
use glam::Vec3;

const SIZE: u32 = 256;
const DEPTH: u32 = 5;

fn pool() -> rayon::ThreadPool {
    rayon::ThreadPoolBuilder::new().num_threads(2).build().expect("thread pool")
}

fn settings(kernel: Kernel) -> RenderSettings {
    RenderSettings { kernel, ..RenderSettings::new(SIZE, SIZE).max_depth(DEPTH) }
}

/// Renders `spp` samples per pixel; returns (seconds, stats).
fn time_render(scene: &PreparedScene, settings: RenderSettings, spp: u32) -> (f64, RenderStats) {
    let r = Renderer::new(scene, settings);
    let mut b = RenderBuffers::new(settings.width, settings.height);
    let counts = vec![spp; (settings.width * settings.height) as usize];
    let t = Instant::now();
    let stats = r.render_more_with_stats(&mut b, &counts).expect("render");
    (t.elapsed().as_secs_f64(), stats)
}

/// CPU time of this process so far: the sum over its threads of the
/// nanosecond run time in /proc/self/task/*/schedstat (Linux; 0 elsewhere).
/// The machine may be shared, so the report gives work per CPU-second too,
/// and feature costs are ratios of CPU time.
fn cpu_seconds() -> f64 {
    let Ok(tasks) = std::fs::read_dir("/proc/self/task") else { return 0.0 };
    let mut ns = 0u64;
    for t in tasks.flatten() {
        if let Ok(s) = std::fs::read_to_string(t.path().join("schedstat")) {
            ns += s.split_whitespace().next().and_then(|v| v.parse::<u64>().ok()).unwrap_or(0);
        }
    }
    ns as f64 * 1e-9
}

fn throughput(name: &str, scene: &Scene, spp: u32, repeats: usize) {
    let prepared = PreparedScene::new(scene).expect("scene");
    let pool = pool();
    pool.install(|| {
        time_render(&prepared, settings(Kernel::Specialised), 1); // warm-up
        let mut best = f64::INFINITY;
        let mut stats = RenderStats::default();
        let (cpu0, mut all_samples) = (cpu_seconds(), 0u64);
        for _ in 0..repeats {
            let (t, s) = time_render(&prepared, settings(Kernel::Specialised), spp);
            all_samples += s.samples;
            if t < best {
                best = t;
                stats = s;
            }
        }
        let cpu = cpu_seconds() - cpu0;
        println!(
            "{name:<24} {SIZE}x{SIZE} depth {DEPTH} 2 threads: {:>6.2} M samples/s, {:>6.2} M rays/s, {:.2} rays/sample; \
             {:>5.2} M samples per CPU-second ({} triangles, features: {})",
            stats.samples as f64 / best / 1e6,
            stats.rays as f64 / best / 1e6,
            stats.rays as f64 / stats.samples.max(1) as f64,
            if cpu > 0.0 { all_samples as f64 / cpu / 1e6 } else { f64::NAN },
            prepared.triangle_count(),
            prepared.features(),
        );
    });
}

/// Best-of-`repeats` CPU time of each of two renders, interleaved (CPU time,
/// not wall time, so other processes on the machine matter less).
fn ratio(
    a: (&PreparedScene, RenderSettings),
    b: (&PreparedScene, RenderSettings),
    spp: u32,
    repeats: usize,
) -> (f64, f64) {
    let cpu = |s: (&PreparedScene, RenderSettings)| {
        let c0 = cpu_seconds();
        let (wall, _) = time_render(s.0, s.1, spp);
        let c = cpu_seconds() - c0;
        if c > 0.0 {
            c
        } else {
            wall
        }
    };
    let (mut ta, mut tb) = (f64::INFINITY, f64::INFINITY);
    for _ in 0..repeats {
        ta = ta.min(cpu(a));
        tb = tb.min(cpu(b));
    }
    (ta, tb)
}

fn feature_costs() {
    let base_scene = cornell_box();
    let base = PreparedScene::new(&base_scene).expect("scene");
    let spec = settings(Kernel::Specialised);
    let mut variants: Vec<(&str, Scene)> = Vec::new();

    let mut s = base_scene.clone();
    let last = s.instances.len() - 1;
    s.instances[last].motion = Some(Motion { translation: Vec3::new(0.05, 0.0, 0.0) });
    s.camera.shutter_close = 1.0;
    variants.push(("motion", s));

    let mut s = base_scene.clone();
    s.camera.aperture_radius = 0.02;
    s.camera.focus_distance = 3.9;
    variants.push(("depth of field", s));

    let mut s = base_scene.clone();
    let white = Vec3::new(0.725, 0.71, 0.68);
    let t = s.add_texture(Texture::Checker { a: white, b: white, scale: 4.0 });
    s.materials[0].bsdf = Bsdf::Diffuse { albedo: Albedo::Texture(t) };
    variants.push(("textures", s));

    let mut s = base_scene.clone();
    s.materials[0].bsdf = Bsdf::Glossy { albedo: Albedo::Constant(Vec3::splat(0.7)), roughness: 0.1, ior: 1.5 };
    variants.push(("glossy", s));

    let mut s = base_scene.clone();
    let glass = s.add_material(Material {
        name: "glass".into(),
        bsdf: Bsdf::Dielectric { ior: 1.5, roughness: 0.0, tint: Vec3::ONE },
        emission: Vec3::ZERO,
    });
    let last = s.instances.len() - 1;
    s.instances[last].material_override = Some(glass);
    variants.push(("glass", s));

    let mut s = base_scene.clone();
    s.environment = Some(Environment::Constant(Vec3::splat(0.05)));
    variants.push(("environment", s));

    let pool = pool();
    pool.install(|| {
        println!("feature cost on the Cornell box (CPU time with / without, best of 5, 2 spp at 256x256):");
        let (tg, ts) = ratio((&base, settings(Kernel::General)), (&base, spec), 2, 5);
        println!(
            "  {:<34} {:>5.3}  ({:.0} vs {:.0} CPU-ms)",
            "general kernel vs specialised",
            tg / ts,
            tg * 1e3,
            ts * 1e3
        );
        for (name, scene) in &variants {
            let p = PreparedScene::new(scene).expect("scene");
            let (tw, to) = ratio((&p, spec), (&base, spec), 2, 5);
            println!(
                "  {:<34} {:>5.3}  ({:.0} vs {:.0} CPU-ms)",
                format!("{name} on vs off"),
                tw / to,
                tw * 1e3,
                to * 1e3
            );
        }
    });
}

fn bench_cornell(c: &mut Criterion) {
    let prepared = PreparedScene::new(&cornell_box()).expect("scene");
    let pool = pool();
    let mut g = c.benchmark_group("cornell_256_depth5_2threads");
    g.sample_size(10).measurement_time(Duration::from_secs(5)).warm_up_time(Duration::from_secs(1));
    for kernel in [Kernel::Specialised, Kernel::General] {
        g.bench_function(format!("{kernel:?} 1spp"), |b| {
            b.iter(|| pool.install(|| time_render(&prepared, settings(kernel), 1)))
        });
    }
    g.finish();
}

criterion_group!(benches, bench_cornell);

fn main() {
    // The headline: best of 4 renders of 16 spp (about 0.2 s each at the target). Three
    // renders of 8 spp, as before, spread over 3.7-5.3 M samples/s on a quiet machine.
    throughput("cornell-box (Mitsuba's)", &cornell_box(), 16, 4);
    if std::env::var_os("DASR_BENCH_PROFILE").is_some() {
        // The Cornell box alone, for `perf record`.
        return;
    }
    for name in showcase_names().iter().filter(|n| **n != "cornell-box") {
        throughput(name, &showcase(name).expect("showcase scene"), 1, 2);
    }
    feature_costs();
    if std::env::var_os("DASR_BENCH_QUICK").is_none() {
        benches();
        Criterion::default().configure_from_args().final_summary();
    }
}
