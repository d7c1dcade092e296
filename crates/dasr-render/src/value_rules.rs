//! The one set of rules every scene value is checked by, whatever it came from (a TOML scene
//! file, an OBJ/MTL pair, a generator, code): colours that reflect are finite and in [0, 1],
//! radiance is finite, non-negative and at most [`MAX_RADIANCE`], roughness is in [0, 1],
//! indices of refraction are finite and in (0, [`MAX_IOR`]], texture scales, octaves and
//! turbulence are finite and capped, and geometry (vertex coordinates, shape sizes,
//! translations) is finite and within [`MAX_COORDINATE`]. Each rule returns what was wrong
//! as a sentence naming the value and the expected range; callers prefix where it was.

use glam::Vec3;

/// Largest emitted or environment radiance accepted (per channel).
pub const MAX_RADIANCE: f32 = 1.0e6;
/// Largest absolute vertex coordinate, shape size or translation accepted: far beyond any
/// scene here, far below where f32 ray arithmetic overflows.
pub const MAX_COORDINATE: f32 = 1.0e6;
/// Largest index of refraction accepted.
pub const MAX_IOR: f32 = 10.0;
/// Largest procedural-texture scale (cells, squares or veins per uv unit) accepted.
pub const MAX_TEXTURE_SCALE: f32 = 1.0e6;
/// Largest number of noise octaves accepted (the noise uses at most this many).
pub const MAX_OCTAVES: u32 = 8;
/// Largest marble turbulence accepted.
pub const MAX_TURBULENCE: f32 = 1.0e3;

/// The outcome of one rule: `Err` holds the sentence to report.
pub type Rule = std::result::Result<(), String>;

/// A reflectance (albedo, F0, tint, texture colour): each channel finite and in [0, 1].
pub fn reflectance(what: &str, c: Vec3) -> Rule {
    if c.is_finite() && c.min_element() >= 0.0 && c.max_element() <= 1.0 {
        Ok(())
    } else {
        Err(format!("{what} {c} must be finite and in [0, 1] per channel"))
    }
}

/// A radiance (emission, environment): each channel finite and in [0, MAX_RADIANCE].
pub fn radiance(what: &str, c: Vec3) -> Rule {
    if c.is_finite() && c.min_element() >= 0.0 && c.max_element() <= MAX_RADIANCE {
        Ok(())
    } else {
        Err(format!("{what} {c} must be finite and in [0, {MAX_RADIANCE:e}] per channel"))
    }
}

/// A roughness: finite, in [0, 1].
pub fn roughness(what: &str, r: f32) -> Rule {
    if r.is_finite() && (0.0..=1.0).contains(&r) {
        Ok(())
    } else {
        Err(format!("{what} {r} must be finite and in [0, 1]"))
    }
}

/// An index of refraction: finite, in (0, MAX_IOR].
pub fn ior(what: &str, n: f32) -> Rule {
    if n.is_finite() && n > 0.0 && n <= MAX_IOR {
        Ok(())
    } else {
        Err(format!("{what} {n} must be finite and in (0, {MAX_IOR}]"))
    }
}

/// A fraction (opacity, transparency): finite, in [0, 1].
pub fn fraction(what: &str, v: f32) -> Rule {
    if v.is_finite() && (0.0..=1.0).contains(&v) {
        Ok(())
    } else {
        Err(format!("{what} {v} must be finite and in [0, 1]"))
    }
}

/// A non-negative exponent (the MTL Phong exponent `Ns`): finite and at least 0.
pub fn exponent(what: &str, v: f32) -> Rule {
    if v.is_finite() && v >= 0.0 {
        Ok(())
    } else {
        Err(format!("{what} {v} must be finite and non-negative"))
    }
}

/// A procedural texture's scale: finite, in (0, MAX_TEXTURE_SCALE].
pub fn texture_scale(what: &str, s: f32) -> Rule {
    if s.is_finite() && s > 0.0 && s <= MAX_TEXTURE_SCALE {
        Ok(())
    } else {
        Err(format!("{what} {s} must be finite and in (0, {MAX_TEXTURE_SCALE:e}]"))
    }
}

/// A noise octave count: 1 to MAX_OCTAVES.
pub fn octaves(what: &str, o: u32) -> Rule {
    if (1..=MAX_OCTAVES).contains(&o) {
        Ok(())
    } else {
        Err(format!("{what} {o} must be between 1 and {MAX_OCTAVES}"))
    }
}

/// A marble turbulence: finite, in [0, MAX_TURBULENCE].
pub fn turbulence(what: &str, t: f32) -> Rule {
    if t.is_finite() && (0.0..=MAX_TURBULENCE).contains(&t) {
        Ok(())
    } else {
        Err(format!("{what} {t} must be finite and in [0, {MAX_TURBULENCE:e}]"))
    }
}

/// A point or translation: finite, each coordinate within ±MAX_COORDINATE.
pub fn coordinate(what: &str, p: Vec3) -> Rule {
    if p.is_finite() && p.abs().max_element() <= MAX_COORDINATE {
        Ok(())
    } else {
        Err(format!("{what} {p} must be finite and within ±{MAX_COORDINATE:e}"))
    }
}

/// A size or radius: finite, in (0, MAX_COORDINATE].
pub fn extent(what: &str, v: f32) -> Rule {
    if v.is_finite() && v > 0.0 && v <= MAX_COORDINATE {
        Ok(())
    } else {
        Err(format!("{what} {v} must be a positive number at most {MAX_COORDINATE:e}"))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn any_f32() -> impl Strategy<Value = f32> {
        prop_oneof![
            Just(f32::NAN),
            Just(f32::INFINITY),
            Just(f32::NEG_INFINITY),
            Just(1e38f32),
            Just(-1e38f32),
            Just(0.0f32),
            Just(1.0f32),
            -2.0f32..2.0,
            -2e6f32..2e6,
        ]
    }

    fn any_vec3() -> impl Strategy<Value = Vec3> {
        (any_f32(), any_f32(), any_f32()).prop_map(|(x, y, z)| Vec3::new(x, y, z))
    }

    fn channels(c: Vec3, ok: impl Fn(f32) -> bool) -> bool {
        c.to_array().into_iter().all(ok)
    }

    proptest! {
        #![proptest_config(ProptestConfig { cases: 1000, rng_seed: proptest::test_runner::RngSeed::Fixed(3), ..ProptestConfig::default() })]

        #[test]
        fn reflectance_accepts_exactly_finite_unit_colours(c in any_vec3()) {
            let e = reflectance("albedo", c);
            prop_assert_eq!(e.is_ok(), channels(c, |v| (0.0..=1.0).contains(&v)));
            if let Err(m) = e { prop_assert!(m.contains("albedo") && m.contains("[0, 1]"), "{}", m); }
        }

        #[test]
        fn radiance_accepts_exactly_finite_capped_non_negative_colours(c in any_vec3()) {
            prop_assert_eq!(radiance("emission", c).is_ok(), channels(c, |v| (0.0..=MAX_RADIANCE).contains(&v)));
        }

        #[test]
        fn the_scalar_rules_accept_exactly_their_ranges(v in any_f32(), o in prop_oneof![Just(0u32), 1u32..20, Just(4_000_000_000u32)]) {
            prop_assert_eq!(roughness("r", v).is_ok(), (0.0..=1.0).contains(&v));
            prop_assert_eq!(fraction("d", v).is_ok(), (0.0..=1.0).contains(&v));
            prop_assert_eq!(ior("ior", v).is_ok(), v > 0.0 && v <= MAX_IOR);
            prop_assert_eq!(exponent("Ns", v).is_ok(), v >= 0.0 && v.is_finite());
            prop_assert_eq!(texture_scale("scale", v).is_ok(), v > 0.0 && v <= MAX_TEXTURE_SCALE);
            prop_assert_eq!(turbulence("t", v).is_ok(), (0.0..=MAX_TURBULENCE).contains(&v));
            prop_assert_eq!(extent("size", v).is_ok(), v > 0.0 && v <= MAX_COORDINATE);
            prop_assert_eq!(octaves("octaves", o).is_ok(), (1..=MAX_OCTAVES).contains(&o));
        }

        #[test]
        fn coordinates_accept_exactly_finite_bounded_points(p in any_vec3()) {
            prop_assert_eq!(coordinate("p", p).is_ok(), channels(p, |v| v.abs() <= MAX_COORDINATE));
        }
    }
}
