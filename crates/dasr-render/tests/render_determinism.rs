//! The sample-count contract: sample k of pixel p is a pure function of
//! (scene, seed, p, k). Bit-identical output on any thread count and tiling,
//! continuation equal to one render with the summed counts, zero-count pixels
//! untouched, independent seeds, and documented behaviour for degenerate
//! scenes and bad requests.

mod render_support;

use dasr_render::*;
use glam::Vec3;
use render_support::*;

fn small_box() -> (PreparedScene, RenderSettings) {
    let scene = cornell_box();
    (PreparedScene::new(&scene).unwrap(), RenderSettings::new(24, 20))
}

fn varied_counts(n: usize) -> Vec<u32> {
    (0..n).map(|p| ((p * 7919) % 5) as u32).collect()
}

#[test]
fn bit_identical_on_one_and_two_threads_and_any_tiling() {
    let (scene, settings) = small_box();
    let counts = varied_counts(24 * 20);
    let run = |threads: usize, tile: u32| {
        let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
        let settings = RenderSettings { tile_size: tile, ..settings };
        pool.install(|| Renderer::new(&scene, settings).render_counts(&counts).unwrap())
    };
    let a = run(1, 16);
    let b = run(2, 16);
    let c = run(2, 5);
    assert_eq!(a, b);
    assert_eq!(a, c);
    // Single-pixel and whole-image tiles: camera rays test only the
    // triangles their tile can hit, whatever the tile.
    assert_eq!(a, run(2, 1));
    assert_eq!(a, run(1, 64));
    assert!(a.color_sum.iter().any(|c| c.max_element() > 0.0));
}

#[test]
fn continuing_a_render_equals_one_render_with_summed_counts() {
    let (scene, settings) = small_box();
    let n = 24 * 20;
    let r = Renderer::new(&scene, settings);
    let more = varied_counts(n);
    let mut cont = r.render_uniform(1).unwrap();
    r.render_more(&mut cont, &more).unwrap();
    let total: Vec<u32> = more.iter().map(|c| c + 1).collect();
    let once = r.render_counts(&total).unwrap();
    assert_eq!(cont, once);
    // And 1 + 2 + (s - 2) in three steps as well, where s >= 2.
    let mut three = r.render_uniform(1).unwrap();
    let two: Vec<u32> = more.iter().map(|&c| c.min(2)).collect();
    let rest: Vec<u32> = more.iter().map(|&c| c - c.min(2)).collect();
    r.render_more(&mut three, &two).unwrap();
    r.render_more(&mut three, &rest).unwrap();
    assert_eq!(three, once);
}

#[test]
fn zero_count_pixels_stay_zero_and_cost_nothing() {
    let (scene, settings) = small_box();
    let counts = varied_counts(24 * 20);
    let mut b = RenderBuffers::new(24, 20);
    let stats = Renderer::new(&scene, settings).render_more_with_stats(&mut b, &counts).unwrap();
    assert_eq!(stats.samples, counts.iter().map(|&c| c as u64).sum::<u64>());
    for (p, &c) in counts.iter().enumerate() {
        assert_eq!(b.spp[p], c);
        if c == 0 {
            assert_eq!(b.color_sum[p], Vec3::ZERO);
            assert_eq!(b.albedo_sum[p], Vec3::ZERO);
            assert_eq!(b.depth_sum[p], 0.0);
            assert_eq!(b.visibility_sum[p], 0.0);
        }
    }
    // An all-zero map traces nothing.
    let mut z = RenderBuffers::new(24, 20);
    let stats = Renderer::new(&scene, settings).render_more_with_stats(&mut z, &vec![0; 24 * 20]).unwrap();
    assert_eq!((stats.samples, stats.rays), (0, 0));
    assert_eq!(z, RenderBuffers::new(24, 20));
}

/// Different seeds give independent noise: the correlation between the
/// per-pixel deviations from a converged reference is near zero, while the
/// same seed correlates perfectly.
#[test]
fn different_seeds_give_independent_images() {
    let (scene, settings) = small_box();
    let r0 = Renderer::new(&scene, RenderSettings { seed: 1, ..settings }).render_uniform(2).unwrap();
    let r1 = Renderer::new(&scene, RenderSettings { seed: 2, ..settings }).render_uniform(2).unwrap();
    let r0b = Renderer::new(&scene, RenderSettings { seed: 1, ..settings }).render_uniform(2).unwrap();
    assert_eq!(r0, r0b);
    let reference = Renderer::new(&scene, RenderSettings { seed: 99, ..settings }).render_uniform(64).unwrap();
    let lum = |b: &RenderBuffers| b.mean_color().iter().map(|c| (c.x + c.y + c.z) as f64 / 3.0).collect::<Vec<_>>();
    let (a, b, m) = (lum(&r0), lum(&r1), lum(&reference));
    let da: Vec<f64> = a.iter().zip(&m).map(|(x, y)| x - y).collect();
    let db: Vec<f64> = b.iter().zip(&m).map(|(x, y)| x - y).collect();
    let corr = |u: &[f64], v: &[f64]| {
        let n = u.len() as f64;
        let (mu, mv) = (u.iter().sum::<f64>() / n, v.iter().sum::<f64>() / n);
        let cov: f64 = u.iter().zip(v).map(|(x, y)| (x - mu) * (y - mv)).sum();
        let su: f64 = u.iter().map(|x| (x - mu).powi(2)).sum();
        let sv: f64 = v.iter().map(|y| (y - mv).powi(2)).sum();
        cov / (su * sv).sqrt()
    };
    let c = corr(&da, &db);
    // 480 pixels: independent noise has |r| ~ 1/sqrt(480) = 0.046 (the shared
    // reference's own noise adds a small positive bias); 0.2 is > 4 sigma.
    assert!(c.abs() < 0.2, "noise correlation between seeds {c}");
    assert!(corr(&da, &da) > 0.999);
}

#[test]
fn empty_scene_and_scene_without_lights_render_black() {
    // Documented behaviour: black colour, miss conventions in the aux buffers.
    let empty = Scene::default();
    let b = render(&empty, 8, 8, 2, |_| {});
    assert!(b.color_sum.iter().all(|c| *c == Vec3::ZERO));
    assert!(b.normal_sum.iter().all(|c| *c == Vec3::ZERO));
    assert!(b.visibility_sum.iter().all(|&v| v == 2.0));
    let mut dark = cornell_box();
    for m in &mut dark.materials {
        m.emission = Vec3::ZERO;
    }
    let b = render(&dark, 8, 8, 2, |_| {});
    assert!(b.color_sum.iter().all(|c| *c == Vec3::ZERO));
    assert!(b.depth_sum.iter().any(|&d| d > 0.0), "geometry is still seen in the aux buffers");
    assert_eq!(b.invalid_samples, 0);
}

#[test]
fn bad_requests_are_errors() {
    let (scene, settings) = small_box();
    let r = Renderer::new(&scene, settings);
    assert!(matches!(r.render_counts(&[1, 2, 3]), Err(RenderError::InvalidRequest(_))));
    let mut wrong = RenderBuffers::new(3, 3);
    assert!(r.render_more(&mut wrong, &[1; 9]).is_err());
    let mut full = RenderBuffers::new(24, 20);
    full.spp[0] = u32::MAX;
    assert!(r.render_more(&mut full, &vec![1; 24 * 20]).is_err());
    let zero = Renderer::new(&scene, RenderSettings::new(0, 0));
    assert_eq!(zero.render_uniform(3).unwrap().len(), 0);
    // A broken camera is caught at preparation.
    let mut s = cornell_box();
    s.camera.target = s.camera.position;
    assert!(matches!(PreparedScene::new(&s), Err(RenderError::InvalidScene(_))));
    // NaN vertices are an error naming the mesh.
    let mut s = cornell_box();
    s.meshes[0].positions[0].x = f32::NAN;
    let e = PreparedScene::new(&s).unwrap_err();
    assert!(matches!(e, RenderError::InvalidMesh { .. }), "{e}");
}

#[test]
fn progress_reports_every_sample() {
    use std::sync::atomic::{AtomicU64, Ordering};
    let (scene, settings) = small_box();
    let last = AtomicU64::new(0);
    let total_seen = AtomicU64::new(0);
    let r = Renderer::new(&scene, settings).with_progress(|done, total| {
        last.fetch_max(done, Ordering::Relaxed);
        total_seen.store(total, Ordering::Relaxed);
    });
    r.render_uniform(2).unwrap();
    assert_eq!(last.load(Ordering::Relaxed), 2 * 24 * 20);
    assert_eq!(total_seen.load(Ordering::Relaxed), 2 * 24 * 20);
}

/// Non-finite values from the scene data never reach a buffer: such samples
/// are counted in `invalid_samples` (and in `spp`) and contribute zero.
#[test]
fn non_finite_samples_are_counted_not_averaged() {
    let mut s = cornell_box();
    let t = s.add_texture(Texture::Image(ImageTexture {
        width: 1,
        height: 1,
        texels: vec![Vec3::new(f32::NAN, f32::INFINITY, 1.0)],
    }));
    s.materials[0].bsdf = Bsdf::Diffuse { albedo: Albedo::Texture(t) };
    // A non-finite texel is rejected when the scene is prepared, naming the texture.
    let err = PreparedScene::new(&s).unwrap_err().to_string();
    assert!(err.contains("texture"), "{err}");

    // A finite but enormous emitter: radiance squared overflows, so those
    // samples must be counted as invalid rather than put into the sums.
    let mut s = cornell_box();
    let light = s.materials.iter().position(|m| m.emission.max_element() > 0.0).unwrap();
    s.materials[light].emission = Vec3::splat(3.0e38);
    // the scene rules refuse it (no valid scene is this bright), so past them
    assert!(PreparedScene::new(&s).unwrap_err().to_string().contains("emission"));
    let prepared = PreparedScene::new_beyond_radiance_cap(&s).unwrap();
    let b = Renderer::new(&prepared, RenderSettings::new(16, 16)).render_uniform(2).unwrap();
    assert!(b.invalid_samples > 0, "overflowing samples are counted");
    assert!(b.color_sum.iter().chain(&b.color_sq_sum).all(|c| c.is_finite()));
    assert_eq!(b.spp.iter().map(|&n| n as u64).sum::<u64>(), 2 * 16 * 16);
}

/// FNV-1a over `Debug` text, as `dasr_simulator::dataset::debug_hash` does.
fn debug_hash(value: &impl std::fmt::Debug) -> u64 {
    struct Fnv(u64);
    impl std::fmt::Write for Fnv {
        fn write_str(&mut self, s: &str) -> std::fmt::Result {
            for b in s.bytes() {
                self.0 = (self.0 ^ b as u64).wrapping_mul(0x100_0000_01B3);
            }
            Ok(())
        }
    }
    let mut h = Fnv(0xCBF2_9CE4_8422_2325);
    let _ = std::fmt::Write::write_fmt(&mut h, format_args!("{value:?}"));
    h.0
}

fn buffers_hash(scene: &Scene, settings: RenderSettings, counts: &[u32]) -> u64 {
    let prepared = PreparedScene::new(scene).unwrap();
    let buffers = Renderer::new(&prepared, settings).render_counts(counts).unwrap();
    debug_hash(&dasr_render::buffers::StoredBuffers(&buffers))
}

/// The renderer's output is pinned bit for bit: rendered datasets and the
/// networks trained on them are keyed by a fingerprint of it
/// (`dasr_simulator::dataset::renderer_fingerprint`, reproduced here), so a
/// speed-up must not move a single bit. A change that alters pixels on
/// purpose updates these constants (and invalidates the datasets).
#[test]
fn output_is_pinned_bit_for_bit() {
    use dasr_render::procedural::{generate_scene, GeneratorFlags, Lighting};
    use dasr_render::showcase::{showcase, showcase_names};
    // Exactly the simulator's fingerprint.
    let on = GeneratorFlags::all_on(Lighting::Windows, 4);
    let mut fingerprint = 0u64;
    for scene in [dasr_render::showcase::cornell_box(), generate_scene(1, &on)] {
        let s = RenderSettings::new(12, 12).max_depth(6).seed(7);
        fingerprint ^= buffers_hash(&scene, s, &[2; 144]).rotate_left(17);
    }
    // More coverage: every showcase scene, generated scenes with the default
    // and all-on flags under both lightings, adaptive counts, the general
    // kernel and the test-only light strategies.
    let mut more = Vec::new();
    let adaptive: Vec<u32> = (0..16 * 12).map(|p| ((p * 7919) % 4) as u32).collect();
    let s = RenderSettings::new(16, 12).max_depth(5).seed(3);
    for name in showcase_names() {
        more.push(buffers_hash(&showcase(name).unwrap(), s, &adaptive));
    }
    for seed in [0, 2, 5] {
        more.push(buffers_hash(&generate_scene(seed, &GeneratorFlags::default()), s, &adaptive));
    }
    for lighting in [Lighting::CeilingLights, Lighting::Windows] {
        more.push(buffers_hash(&generate_scene(4, &GeneratorFlags::all_on(lighting, 6)), s, &adaptive));
    }
    let cornell = dasr_render::showcase::cornell_box();
    let deep = RenderSettings { max_depth: 9, rr_depth: 3, ..s };
    more.push(buffers_hash(&cornell, deep, &adaptive));
    more.push(buffers_hash(&cornell, RenderSettings { kernel: Kernel::General, ..s }, &adaptive));
    for strategy in [LightStrategy::BsdfOnly, LightStrategy::LightOnly] {
        more.push(buffers_hash(&cornell, RenderSettings { strategy, ..s }, &adaptive));
    }
    let got = (fingerprint, more);
    let expected: (u64, Vec<u64>) = (
        0x0c15_c4ff_86aa_27bb,
        vec![
            0x9b4121ab0338787a,
            0x1a456f07a32d7f34,
            0x41695943f8a06a78,
            0x1cf7666959814e04,
            0x32ed8df6711017cd,
            0x0cc2f4c81592ba87,
            0xcc5f9f155e352fbe,
            0xcb31cb9fd3d49cb0,
            0xed9e01891ee87172,
            0x031b39c4bba6afb5,
            0xc8dee4e55459504b,
            0xa3051acf915112b8,
            0xc046fa460c9ea7c3,
            0x653df33fda099ca7,
            0x461f0a288673c853,
            0x797a61e72e3755e7,
            0xe290ad470581d3b3,
        ],
    );
    assert_eq!(got, expected, "renderer output changed: got {got:x?}");
}

/// The emission buffer holds what an emitter at the first hit sends to the camera: on a
/// black emitter it is the whole colour, off emitters nothing, never more than the colour.
#[test]
fn the_emission_buffer_is_the_directly_seen_emission() {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../scenes/checks/emitter_edge.toml");
    let scene = dasr_render::scene_file::load_scene_file(&path).unwrap();
    let prepared = PreparedScene::new(&scene).unwrap();
    let b = Renderer::new(&prepared, RenderSettings::new(48, 48).seed(4)).render_uniform(2).unwrap();
    let (colour, emission) = (b.mean_color(), b.mean_emission());
    let (mut lamp, mut off) = (0, 0);
    for (c, e) in colour.iter().zip(&emission) {
        assert!(e.cmple(*c + glam::Vec3::splat(1e-5)).all(), "emission {e} above colour {c}");
        if *e == glam::Vec3::splat(12.0) {
            assert_eq!(*c, *e, "a black emitter reflects nothing");
            lamp += 1;
        } else if *e == glam::Vec3::ZERO {
            off += 1;
        }
    }
    assert!(lamp > 20 && off > 1000, "{lamp} lamp pixels, {off} without emission");
}
