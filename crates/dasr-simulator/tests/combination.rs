//! Property tests of the sample-combination math (proptest) and its edge cases.

use dasr_simulator::store::{FileEntry, StoredEmission, FORMAT_VERSION};
use dasr_simulator::{
    bit, capacity, combine_two, compose_binary, levels_of, Overflow, PlanarImage, PowerOfTwoRenders, Region,
    RenderSimulator, SimulatorError, StoreLayout, ViewManifest, CHANNELS,
};
use proptest::prelude::*;
use rand::SeedableRng;
use rand_pcg::Pcg64;

/// Deterministic per-sample value of sample `k` at pixel `p`, channel `c`.
fn sample_value(p: usize, c: usize, k: usize, scale: f32) -> f32 {
    let h = (p as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15)
        ^ (c as u64).wrapping_mul(0xC2B2_AE3D_27D4_EB4F)
        ^ (k as u64).wrapping_mul(0x1656_67B1_9E37_79F9);
    let h = (h ^ (h >> 31)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    ((h >> 40) as f32 / (1u64 << 24) as f32) * scale
}

/// Level `i` holds the mean of samples `2^i − 1 .. 2^(i+1) − 1` of one stream,
/// so composing `s` is the mean of the union of the levels named by its bits.
fn stream_levels(w: u32, h: u32, levels: u32, scale: f32) -> Vec<PlanarImage> {
    (0..levels)
        .map(|i| {
            let mut img = PlanarImage::zeros(w, h);
            let m = img.pixels();
            let (k0, n) = ((1usize << i) - 1, 1usize << i);
            for c in 0..CHANNELS {
                for p in 0..m {
                    let sum: f64 = (k0..k0 + n).map(|k| sample_value(p, c, k, scale) as f64).sum();
                    img.data[c * m + p] = (sum / n as f64) as f32;
                }
            }
            img
        })
        .collect()
}

fn expected_mean(p: usize, c: usize, s: u32, scale: f32) -> f64 {
    if s == 0 {
        return 0.0;
    }
    let mut sum = 0.0;
    for i in levels_of(s) {
        let (k0, n) = ((1usize << i) - 1, 1usize << i);
        sum += (k0..k0 + n).map(|k| sample_value(p, c, k, scale) as f64).sum::<f64>();
    }
    sum / s as f64
}

fn constant(w: u32, h: u32, v: f32) -> PlanarImage {
    let mut img = PlanarImage::zeros(w, h);
    img.data.fill(v);
    img
}

/// A store of `levels` x `alternatives` in which every value of level i,
/// alternative a is `100 i + a + 1`, and the reference is `-1`.
fn tagged_store(w: u32, h: u32, levels: u32, alternatives: u32) -> PowerOfTwoRenders {
    let layout = StoreLayout { levels, alternatives, reference_spp: 1024 };
    PowerOfTwoRenders {
        manifest: ViewManifest {
            format_version: FORMAT_VERSION,
            view: "test/tagged".into(),
            config_key: "key".into(),
            renderer_version: "test".into(),
            width: w,
            height: h,
            layout,
            files: Vec::<FileEntry>::new(),
            render_seconds: 0.0,
            invalid_samples: 0,
            emission: false,
        },
        levels: (0..levels)
            .map(|i| (0..alternatives).map(|a| constant(w, h, (100 * i + a + 1) as f32)).collect())
            .collect(),
        reference: constant(w, h, -1.0),
        emission: None,
    }
}

/// [`tagged_store`] whose emission images carry the same tags (each render's emission is its
/// colour's tag in every channel).
fn tagged_store_with_emission(w: u32, h: u32, levels: u32, alternatives: u32) -> PowerOfTwoRenders {
    let mut store = tagged_store(w, h, levels, alternatives);
    let tag = |v: f32| PlanarImage { width: w, height: h, data: vec![v; 3 * (w * h) as usize] };
    store.emission = Some(StoredEmission {
        levels: (0..levels).map(|i| (0..alternatives).map(|a| tag((100 * i + a + 1) as f32)).collect()).collect(),
        reference: tag(-1.0),
    });
    store.manifest.emission = true;
    store
}

#[test]
fn the_emission_is_composed_from_the_same_samples_as_the_colour() {
    let (w, h) = (9, 7);
    let store = tagged_store_with_emission(w, h, 5, 3);
    let sim = RenderSimulator::new(&store);
    assert!(sim.has_emission() && !RenderSimulator::new(&tagged_store(w, h, 5, 3)).has_emission());
    let m = (w * h) as usize;
    let extra: Vec<u32> = (0..m as u32).map(|p| (p * 7) % 40).collect();
    let region = Region::full(w, h);
    let mut rng = Pcg64::seed_from_u64(3);
    for overflow in [Overflow::Error, Overflow::Clamp, Overflow::BlendToReference] {
        let extra: Vec<u32> =
            if overflow == Overflow::Error { extra.iter().map(|&s| s.min(30)).collect() } else { extra.clone() };
        for mixed in [false, true] {
            let r = if mixed {
                sim.compose_adaptive_mixed(1, &extra, region, &mut rng, overflow).unwrap()
            } else {
                sim.compose_adaptive(1, &extra, region, &mut rng, overflow).unwrap()
            };
            let e = r.emission.expect("a store with emission composes it");
            assert_eq!(e.channels(), 3);
            for k in 0..3 {
                assert_eq!(e.plane(k), r.image.plane(0), "{overflow:?} mixed {mixed}: channel {k}");
            }
        }
    }
    let composed = sim.compose(&vec![5; m], region, &[0, 1, 2, 0, 0], Overflow::Error).unwrap();
    assert_eq!(composed.emission.unwrap().plane(2), composed.image.plane(0));
    assert_eq!(sim.initial_emission(region, 2).unwrap().unwrap().plane(1), sim.initial(region, 2).unwrap().plane(0));
    // a store without emission composes none
    let plain = tagged_store(w, h, 5, 3);
    let r = RenderSimulator::new(&plain).compose_adaptive(0, &extra, region, &mut rng, Overflow::Clamp).unwrap();
    assert!(r.emission.is_none());
}

#[test]
fn a_store_keeps_its_emission_and_one_written_before_it_loads_without() {
    let dir = std::env::temp_dir().join(format!("dasr-emission-store-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let mut store = tagged_store_with_emission(6, 5, 3, 2);
    store.manifest.files = (0..7)
        .map(|i| FileEntry {
            name: String::new(),
            level: None,
            alternative: 0,
            spp: 0,
            seed: 40 + i,
            bytes: 0,
            crc32: 0,
        })
        .collect();
    store.save(&dir).unwrap();
    let back = PowerOfTwoRenders::load(&dir).unwrap();
    let e = back.emission.as_ref().unwrap();
    assert_eq!(e.levels[2][1].data, store.emission.as_ref().unwrap().levels[2][1].data);
    assert_eq!(back.uniform_emission(4, 1).unwrap().data[0], 202.0);
    assert_eq!(back.manifest.files.len(), 14);
    assert!(back.manifest.files[7..].iter().all(|f| f.name.ends_with(".emission")));
    // each emission file records its render's seed
    let seeds: Vec<u64> = back.manifest.files.iter().map(|f| f.seed).collect();
    assert_eq!(seeds[..7], seeds[7..]);
    // a damaged emission file is found, as any
    let f = dir.join("level01-alt0.emission");
    let mut bytes = std::fs::read(&f).unwrap();
    bytes[40] ^= 1;
    std::fs::write(&f, &bytes).unwrap();
    assert!(!PowerOfTwoRenders::is_complete(&dir, "key"));
    let err = PowerOfTwoRenders::load(&dir).unwrap_err().to_string();
    assert!(err.contains("level01-alt0.emission"), "{err}");
    // a view stored before emission was (no `emission` in its manifest) loads without it
    let _ = std::fs::remove_dir_all(&dir);
    let mut old = tagged_store(6, 5, 3, 2);
    old.save(&dir).unwrap();
    let path = dir.join("manifest.json");
    let mut json: serde_json::Value = serde_json::from_slice(&std::fs::read(&path).unwrap()).unwrap();
    json.as_object_mut().unwrap().remove("emission");
    std::fs::write(&path, serde_json::to_vec(&json).unwrap()).unwrap();
    let back = PowerOfTwoRenders::load(&dir).unwrap();
    assert!(back.emission.is_none() && !back.manifest.emission);
    assert!(PowerOfTwoRenders::is_complete(&dir, "key"));
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn binary_decomposition_is_exact_for_every_small_count() {
    for s in 0..=65_535u32 {
        let sum: u64 = (0..32).map(|i| (bit(s, i) as u64) << i).sum();
        assert_eq!(sum, s as u64);
        assert_eq!(levels_of(s).map(|i| 1u64 << i).sum::<u64>(), s as u64);
    }
    assert_eq!(capacity(6), 63);
}

proptest! {
    #[test]
    fn binary_decomposition_holds_for_any_u32(s in any::<u32>()) {
        let sum: u64 = (0..32).map(|i| (bit(s, i) as u64) << i).sum();
        prop_assert_eq!(sum, s as u64);
    }

    /// Composing from one known stream gives exactly the mean of the samples used.
    #[test]
    fn composition_is_the_mean_of_the_samples_it_names(
        w in 1u32..6, h in 1u32..5, seed in any::<u64>(), scale in prop_oneof![Just(1.0f32), Just(1.0e6f32)],
    ) {
        let levels = 6;
        let imgs = stream_levels(w, h, levels, scale);
        let refs: Vec<&PlanarImage> = imgs.iter().collect();
        let m = (w * h) as usize;
        let mut rng = Pcg64::seed_from_u64(seed);
        let counts: Vec<u32> = (0..m).map(|_| rand::Rng::gen_range(&mut rng, 0..=capacity(levels))).collect();
        let out = compose_binary(&refs, Region::full(w, h), &counts).unwrap();
        for c in 0..CHANNELS {
            for p in 0..m {
                let e = expected_mean(p, c, counts[p], scale);
                let got = out.data[c * m + p] as f64;
                prop_assert!((got - e).abs() <= 4e-7 * scale as f64 * 8.0, "p {p} c {c} s {} got {got} want {e}", counts[p]);
            }
        }
    }

    /// (a I_a + b I_b)/(a + b) is order independent (bit-exact), associative
    /// (to rounding) and lies within the per-pixel range of its inputs.
    #[test]
    fn weighted_combination_is_commutative_associative_and_bounded(
        va in prop::collection::vec(-1.0e6f32..1.0e6, 4), vb in prop::collection::vec(-1.0e6f32..1.0e6, 4),
        vc in prop::collection::vec(-1.0e6f32..1.0e6, 4),
        na in prop::collection::vec(0u32..100, 4), nb in prop::collection::vec(0u32..100, 4), nc in prop::collection::vec(0u32..100, 4),
    ) {
        let img = |v: &[f32]| {
            let mut i = PlanarImage::zeros(2, 2);
            for c in 0..CHANNELS { i.plane_mut(c).copy_from_slice(v); }
            i
        };
        let (a, b, c) = (img(&va), img(&vb), img(&vc));
        let ab = combine_two(&a, &na, &b, &nb).unwrap();
        let ba = combine_two(&b, &nb, &a, &na).unwrap();
        prop_assert_eq!(&ab.data, &ba.data);
        let nab: Vec<u32> = na.iter().zip(&nb).map(|(x, y)| x + y).collect();
        let nbc: Vec<u32> = nb.iter().zip(&nc).map(|(x, y)| x + y).collect();
        let left = combine_two(&ab, &nab, &c, &nc).unwrap();
        let bc = combine_two(&b, &nb, &c, &nc).unwrap();
        let right = combine_two(&a, &na, &bc, &nbc).unwrap();
        for p in 0..4 {
            let tol = 1e-5 * 1.0e6;
            prop_assert!((left.data[p] - right.data[p]).abs() <= tol, "{} vs {}", left.data[p], right.data[p]);
            let mut lo = f32::INFINITY;
            let mut hi = f32::NEG_INFINITY;
            for (v, n) in [(va[p], na[p]), (vb[p], nb[p])] {
                if n > 0 { lo = lo.min(v); hi = hi.max(v); }
            }
            if lo <= hi {
                let r = ab.data[p];
                prop_assert!(r >= lo - 1e-6 * lo.abs().max(1.0) && r <= hi + 1e-6 * hi.abs().max(1.0), "{r} not in [{lo}, {hi}]");
            } else {
                prop_assert_eq!(ab.data[p], 0.0);
            }
        }
    }
}

#[test]
fn zero_counts_give_zero_and_capacity_is_reachable() {
    let imgs = stream_levels(3, 2, 4, 1.0);
    let refs: Vec<&PlanarImage> = imgs.iter().collect();
    let out = compose_binary(&refs, Region::full(3, 2), &[0, 15, 0, 15, 1, 8]).unwrap();
    for c in 0..CHANNELS {
        assert_eq!(out.plane(c)[0], 0.0);
        assert_eq!(out.plane(c)[2], 0.0);
        assert!((out.plane(c)[1] as f64 - expected_mean(1, c, 15, 1.0)).abs() < 1e-6);
    }
    match compose_binary(&refs, Region::full(3, 2), &[0, 16, 0, 0, 0, 0]) {
        Err(SimulatorError::OverCapacity { x: 1, y: 0, count: 16, capacity: 15 }) => {}
        other => panic!("expected an over-capacity error at (1, 0), got {other:?}"),
    }
}

#[test]
fn single_pixel_black_images_and_fireflies() {
    let black = PlanarImage::zeros(1, 1);
    let fire = constant(1, 1, 1.0e6);
    let out = compose_binary(&[&black, &fire, &black], Region::full(1, 1), &[3]).unwrap();
    // (1·0 + 2·1e6) / 3
    assert!((out.data[0] - 2.0e6 / 3.0).abs() < 0.1, "{}", out.data[0]);
    let out = compose_binary(&[&black, &black], Region::full(1, 1), &[3]).unwrap();
    assert!(out.data.iter().all(|&v| v == 0.0));
}

#[test]
fn a_region_composes_the_same_pixels_as_the_whole_image() {
    let imgs = stream_levels(7, 5, 5, 1.0);
    let refs: Vec<&PlanarImage> = imgs.iter().collect();
    let counts: Vec<u32> = (0..35).map(|i| (i * 7 % 32) as u32).collect();
    let full = compose_binary(&refs, Region::full(7, 5), &counts).unwrap();
    let region = Region { x: 2, y: 1, width: 4, height: 3 };
    let sub_counts: Vec<u32> = (0..12).map(|i| counts[(1 + i / 4) * 7 + 2 + i % 4]).collect();
    let part = compose_binary(&refs, region, &sub_counts).unwrap();
    assert_eq!(full.crop(region).unwrap(), part);
    assert!(compose_binary(&refs, Region { x: 5, y: 0, width: 4, height: 1 }, &[0; 4]).is_err());
}

#[test]
fn adaptive_composition_never_reuses_the_initial_sample() {
    let store = tagged_store(2, 1, 3, 3);
    let sim = RenderSimulator::new(&store);
    let mut rng = Pcg64::seed_from_u64(7);
    for initial in 0..3 {
        for _ in 0..50 {
            // One extra sample: level 0 of another alternative.
            let r = sim.compose_adaptive(initial, &[1, 0], Region::full(2, 1), &mut rng, Overflow::Error).unwrap();
            let v = r.image.data[0]; // (initial + other) / 2, values a + 1
            let other = 2.0 * v - (initial + 1) as f32;
            assert!(other != (initial + 1) as f32 && (1.0..=3.0).contains(&other), "initial {initial}, other {other}");
            assert_eq!(r.image.data[1], (initial + 1) as f32, "zero extra keeps the initial sample");
            assert_eq!(r.counts, vec![2, 1]);
        }
    }
    let single = tagged_store(1, 1, 2, 1);
    assert!(RenderSimulator::new(&single)
        .compose_adaptive(0, &[1], Region::full(1, 1), &mut rng, Overflow::Error)
        .is_err());
}

#[test]
fn mixed_composition_draws_the_alternatives_above_level_0_per_pixel() {
    // 3 levels, 2 alternatives, every value of level i, alternative a is 100 i + a + 1: a
    // pixel with 3 extra samples is (initial + L0 + 2 L1) / 4, one with 5 is (initial + L0 +
    // 4 L2) / 6, so its value names the alternative of level 1 or 2 it read.
    let (w, h) = (16u32, 16u32);
    let m = (w * h) as usize;
    let region = Region::full(w, h);
    let extra: Vec<u32> = (0..m).map(|p| [3, 5, 1, 0][p % 4]).collect();
    for alternatives in [2u32, 3] {
        let store = tagged_store(w, h, 3, alternatives);
        let sim = RenderSimulator::new(&store);
        for seed in 0..8u64 {
            for initial in 0..alternatives {
                let mut rng = Pcg64::seed_from_u64(seed);
                let r = sim.compose_adaptive_mixed(initial, &extra, region, &mut rng, Overflow::Error).unwrap();
                assert_eq!(r.counts, extra.iter().map(|&s| s + 1).collect::<Vec<_>>());
                let mut again = Pcg64::seed_from_u64(seed);
                let same = sim.compose_adaptive_mixed(initial, &extra, region, &mut again, Overflow::Error).unwrap();
                assert_eq!(r.image, same.image, "deterministic for a seed");
                let i0 = (initial + 1) as f64;
                let value = |p: usize| r.image.data[p] as f64;
                let mut level_alts: [std::collections::BTreeSet<u32>; 3] = Default::default();
                for p in 0..m {
                    for c in 1..CHANNELS {
                        assert_eq!(r.image.data[c * m + p], r.image.data[p], "one composition per pixel");
                    }
                    // (initial, level 0's value, the rest's sum, the level the rest is)
                    let (l0, rest, level) = match extra[p] {
                        0 => {
                            assert_eq!(value(p), i0, "no extra samples keep the initial one");
                            continue;
                        }
                        1 => (2.0 * value(p) - i0, 0.0, 0usize),
                        // level 0 is shared by every pixel: read it at pixel 2 (one extra)
                        3 => (2.0 * value(2) - i0, 4.0 * value(p) - i0 - (2.0 * value(2) - i0), 1),
                        _ => (2.0 * value(2) - i0, 6.0 * value(p) - i0 - (2.0 * value(2) - i0), 2),
                    };
                    assert!(l0 != i0 && (1.0..=alternatives as f64).contains(&l0), "level 0 read {l0}");
                    if level == 0 {
                        level_alts[0].insert(l0 as u32 - 1);
                    } else {
                        let n = (1u32 << level) as f64;
                        let a = (rest / n - 100.0 * level as f64 - 1.0).round();
                        assert!((0.0..alternatives as f64).contains(&a), "level {level} read {rest}");
                        assert!((rest - n * (100.0 * level as f64 + a + 1.0)).abs() < 1e-3);
                        level_alts[level].insert(a as u32);
                    }
                }
                // one level-0 alternative for the whole image (the only one disjoint from
                // the initial render when there are two), two at each level above, per pixel
                assert_eq!(level_alts[0].len(), 1, "{level_alts:?}");
                assert_eq!(level_alts[1].len(), 2, "{level_alts:?}");
                assert_eq!(level_alts[2].len(), 2, "{level_alts:?}");
            }
        }
    }
    // about half the pixels take each draw
    let store = tagged_store(w, h, 3, 2);
    let r = RenderSimulator::new(&store)
        .compose_adaptive_mixed(0, &vec![3; m], region, &mut Pcg64::seed_from_u64(1), Overflow::Error)
        .unwrap();
    let first = r.image.data[..m].iter().filter(|&&v| v == r.image.data[0]).count();
    assert!((m / 3..=2 * m / 3).contains(&first), "{first} of {m} pixels read one draw");
    // the per-level composition reads one alternative per level everywhere
    let r = RenderSimulator::new(&store)
        .compose_adaptive(0, &vec![3; m], region, &mut Pcg64::seed_from_u64(1), Overflow::Error)
        .unwrap();
    assert!(r.image.data[..m].iter().all(|&v| v == r.image.data[0]));
}

#[test]
fn overflow_policies_are_as_documented() {
    let store = tagged_store(1, 1, 2, 1); // level 0 = 1, level 1 = 101, capacity 3
    let sim = RenderSimulator::new(&store);
    let full = Region::full(1, 1);
    assert!(matches!(sim.compose(&[5], full, &[0, 0], Overflow::Error), Err(SimulatorError::OverCapacity { .. })));
    let c = sim.compose(&[5], full, &[0, 0], Overflow::Clamp).unwrap();
    assert_eq!(c.counts, vec![3]);
    assert!((c.image.data[0] - (1.0 + 2.0 * 101.0) / 3.0).abs() < 1e-4);
    let b = sim.compose(&[5], full, &[0, 0], Overflow::BlendToReference).unwrap();
    assert_eq!(b.counts, vec![5]);
    assert!((b.image.data[0] - (1.0 + 202.0 - 2.0) / 5.0).abs() < 1e-4, "{}", b.image.data[0]);
}

#[test]
fn store_round_trips_and_detects_damage() {
    let dir = std::env::temp_dir().join(format!("dasr-store-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let mut store = tagged_store(5, 3, 3, 2);
    store.levels[1][0].data[7] = 1.0e30; // full range survives
    store.save(&dir).unwrap();
    assert!(PowerOfTwoRenders::is_complete(&dir, "key"));
    assert!(!PowerOfTwoRenders::is_complete(&dir, "other-key"));
    let back = PowerOfTwoRenders::load(&dir).unwrap();
    assert_eq!(back.levels, store.levels);
    assert_eq!(back.reference, store.reference);

    // A flipped byte, a truncated file and a missing manifest are all caught.
    let f = dir.join("level01-alt0.plane");
    let good = std::fs::read(&f).unwrap();
    let mut bad = good.clone();
    bad[40] ^= 0x10;
    std::fs::write(&f, &bad).unwrap();
    assert!(!PowerOfTwoRenders::is_complete(&dir, "key"));
    let err = PowerOfTwoRenders::load(&dir).unwrap_err().to_string();
    assert!(err.contains("level01-alt0.plane") && err.contains("CRC"), "{err}");
    std::fs::write(&f, &good[..good.len() - 9]).unwrap();
    assert!(PowerOfTwoRenders::load(&dir).unwrap_err().to_string().contains("bytes"));
    std::fs::write(&f, &good).unwrap();
    assert!(PowerOfTwoRenders::load(&dir).is_ok());
    std::fs::remove_file(dir.join("manifest.json")).unwrap();
    assert!(!PowerOfTwoRenders::is_complete(&dir, "key"));
    assert!(PowerOfTwoRenders::load(&dir).is_err());
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn non_finite_inputs_are_rejected_naming_view_and_level() {
    let mut store = tagged_store(4, 2, 3, 2);
    store.levels[2][1].plane_mut(9)[5] = f32::NAN;
    let err = store.validate().unwrap_err().to_string();
    assert!(
        err.contains("test/tagged")
            && err.contains("level 2 alternative 1")
            && err.contains("depth")
            && err.contains("(1, 1)"),
        "{err}"
    );
    let dir = std::env::temp_dir().join(format!("dasr-store-nan-{}", std::process::id()));
    assert!(store.save(&dir).is_err(), "a non-finite store is never written");
    let mut store = tagged_store(2, 2, 2, 2);
    store.reference.data[0] = f32::INFINITY;
    assert!(store.validate().unwrap_err().to_string().contains("reference"));
}

#[test]
fn a_uniform_render_is_the_stored_level_of_its_count() {
    let store = tagged_store(2, 2, 4, 2);
    for (spp, level) in [(1u32, 0u32), (2, 1), (4, 2), (8, 3)] {
        for a in 0..2 {
            let img = store.uniform_render(spp, a).unwrap();
            assert!(img.data.iter().all(|&v| v == (100 * level + a as u32 + 1) as f32), "{spp} spp, alternative {a}");
        }
    }
    // not a power of two, beyond the store's levels, or a missing alternative
    assert!(store.uniform_render(3, 0).is_none());
    assert!(store.uniform_render(0, 0).is_none());
    assert!(store.uniform_render(16, 0).is_none());
    assert!(store.uniform_render(4, 2).is_none());
}
