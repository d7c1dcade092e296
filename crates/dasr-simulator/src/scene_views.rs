//! Views of the user's own scene files in a dataset: `[[scenes]]` of a dataset profile
//! names a TOML scene file (with its OBJ/MTL), the split its views join, how many views it
//! gives and how far each view's camera may move from the file's. View `k` of a file has
//! its camera jittered by a seed derived from the entry's `seed` and `k` alone, so the same
//! profile gives the same views on any machine, and the seeds are in the plan
//! ([`crate::dataset::ViewSource::SceneFile`]).
//!
//! The jitter is scale-free: the eye moves by at most `position` times its distance to the
//! point it looks at (uniformly within that ball), and the view direction turns by at most
//! `angle_degrees` (uniformly over the cone's solid angle). The point looked at is then the
//! new eye plus the turned direction times the original distance, so the focus distance, the
//! field of view, the lens and the shutter are the file's. View 0 is always the file's own
//! camera: the scene as its author framed it is part of every entry.

use std::path::PathBuf;

use dasr_render::{Camera, Scene};
use glam::Vec3;
use rand::{Rng, SeedableRng};
use serde::{Deserialize, Serialize};

use crate::dataset::Split;

/// The most [`CameraJitter::position`] may be: half the distance to the point looked at.
pub const MAX_POSITION_JITTER: f32 = 0.5;
/// The most [`CameraJitter::angle_degrees`] may be.
pub const MAX_ANGLE_JITTER_DEGREES: f32 = 30.0;
/// The most views one `[[scenes]]` entry may give.
pub const MAX_VIEWS_PER_SCENE: u32 = 4096;

/// How far a view's camera may move from the scene file's.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CameraJitter {
    /// Largest move of the eye, as a share of its distance to the point it looks at, in
    /// `[0, 0.5]`.
    #[serde(default)]
    pub position: f32,
    /// Largest turn of the view direction, in degrees, in `[0, 30]`.
    #[serde(default)]
    pub angle_degrees: f32,
}

/// One `[[scenes]]` entry of a dataset profile.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SceneViews {
    /// The scene file, relative to the dataset profile's file (as written; the key hashes
    /// this text and every view's manifest the scene's content).
    pub file: PathBuf,
    /// The split its views join: `train`, `validation` or `test`.
    pub split: Split,
    /// How many views (1 to 4096); view 0 is the file's own camera.
    pub views: u32,
    /// How far the cameras of views 1 and on may move.
    #[serde(default)]
    pub jitter: CameraJitter,
    /// Seed of the entry's camera jitter and render noise.
    #[serde(default)]
    pub seed: u64,
}

impl SceneViews {
    /// What is wrong with the entry, if anything (the caller names the file).
    pub fn check(&self) -> Result<(), String> {
        let file = self.file.display();
        if !(1..=MAX_VIEWS_PER_SCENE).contains(&self.views) {
            return Err(format!("scenes: `{file}`: views = {} must be 1 to {MAX_VIEWS_PER_SCENE}", self.views));
        }
        let j = self.jitter;
        if !(j.position.is_finite() && (0.0..=MAX_POSITION_JITTER).contains(&j.position)) {
            return Err(format!(
                "scenes: `{file}`: jitter.position = {} must be in [0, {MAX_POSITION_JITTER}] (a share of the eye's \
                 distance to its target)",
                j.position
            ));
        }
        if !(j.angle_degrees.is_finite() && (0.0..=MAX_ANGLE_JITTER_DEGREES).contains(&j.angle_degrees)) {
            return Err(format!(
                "scenes: `{file}`: jitter.angle_degrees = {} must be in [0, {MAX_ANGLE_JITTER_DEGREES}]",
                j.angle_degrees
            ));
        }
        if self.views > 1 && j.position == 0.0 && j.angle_degrees == 0.0 {
            return Err(format!(
                "scenes: `{file}`: {} views with no jitter would be the same view; set jitter.position or \
                 jitter.angle_degrees",
                self.views
            ));
        }
        Ok(())
    }
}

/// The seed of view `view` of an entry seeded `seed`: the camera jitter's and, salted by the
/// split, the render's.
pub fn view_seed(seed: u64, view: u32) -> u64 {
    // SplitMix64 of the pair: neighbouring views' seeds share no bits
    let mut z = seed.wrapping_add(0x9E37_79B9_7F4A_7C15u64.wrapping_mul(view as u64 + 1));
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// `camera` moved within `jitter` by the draw of `seed` (the same seed, the same camera).
pub fn jitter_camera(camera: &Camera, jitter: CameraJitter, seed: u64) -> Camera {
    let offset = camera.target - camera.position;
    let distance = offset.length();
    if !(distance > 0.0) {
        return camera.clone();
    }
    let mut rng = rand_pcg::Pcg64::seed_from_u64(seed);
    // a point uniform in the unit ball
    let mut ball = || loop {
        let p = Vec3::new(rng.gen_range(-1.0..1.0), rng.gen_range(-1.0..1.0), rng.gen_range(-1.0..1.0));
        if p.length_squared() <= 1.0 {
            return p;
        }
    };
    let shift = ball() * (jitter.position * distance);
    let dir = offset / distance;
    // a direction uniform over the cone of half-angle `angle` around `dir`
    let max = jitter.angle_degrees.to_radians();
    let cos_theta = 1.0 - rng.gen::<f32>() * (1.0 - max.cos());
    let sin_theta = (1.0 - cos_theta * cos_theta).max(0.0).sqrt();
    let phi = rng.gen::<f32>() * std::f32::consts::TAU;
    let (u, v) = dir.any_orthonormal_pair();
    let turned = (dir * cos_theta + (u * phi.cos() + v * phi.sin()) * sin_theta).normalize();
    let position = camera.position + shift;
    Camera { position, target: position + turned * distance, ..camera.clone() }
}

/// The scene of view `view` of an entry: the file's scene, its camera jittered for views
/// after the first.
pub fn jittered_scene(mut scene: Scene, entry_seed: u64, view: u32, jitter: CameraJitter) -> Scene {
    if view > 0 {
        scene.camera = jitter_camera(&scene.camera, jitter, view_seed(entry_seed, view));
    }
    scene
}

/// The file of an entry as the dataset reads it: relative paths are relative to the
/// directory of the profile's file.
pub fn resolve(entry: &SceneViews, base: &std::path::Path) -> PathBuf {
    if entry.file.is_absolute() {
        entry.file.clone()
    } else {
        base.join(&entry.file)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn camera() -> Camera {
        Camera { position: Vec3::new(0.0, 1.0, 4.0), target: Vec3::new(0.0, 1.0, 0.0), ..Camera::default() }
    }

    #[test]
    fn jittered_cameras_stay_within_their_bounds_and_repeat_by_seed() {
        let c = camera();
        let j = CameraJitter { position: 0.1, angle_degrees: 5.0 };
        let mut moved = 0.0f32;
        for k in 1..500 {
            let s = view_seed(3, k);
            let a = jitter_camera(&c, j, s);
            assert_eq!(a, jitter_camera(&c, j, s), "the same seed, the same camera");
            let shift = (a.position - c.position).length();
            assert!(shift <= 0.1 * 4.0 + 1e-5, "view {k}: the eye moved {shift}");
            let (d0, d1) = ((c.target - c.position).normalize(), (a.target - a.position).normalize());
            let angle = d0.dot(d1).clamp(-1.0, 1.0).acos().to_degrees();
            assert!(angle <= 5.0 + 1e-2, "view {k}: turned {angle} degrees");
            assert!(((a.target - a.position).length() - 4.0).abs() < 1e-4, "the distance looked at is kept");
            assert_eq!((a.vertical_fov_deg, a.focus_distance, a.up), (c.vertical_fov_deg, c.focus_distance, c.up));
            moved = moved.max(shift);
        }
        assert!(moved > 0.3, "500 draws reach near the bound: {moved}");
        assert_ne!(view_seed(3, 1), view_seed(3, 2));
        assert_ne!(view_seed(3, 1), view_seed(4, 1));
        let still = jitter_camera(&c, CameraJitter::default(), 9);
        assert!((still.position - c.position).length() < 1e-6 && (still.target - c.target).length() < 1e-5);
    }

    #[test]
    fn an_entry_out_of_range_is_refused_naming_the_field_and_its_range() {
        let ok = SceneViews {
            file: "a.toml".into(),
            split: Split::Train,
            views: 3,
            jitter: CameraJitter { position: 0.05, angle_degrees: 2.0 },
            seed: 1,
        };
        ok.check().unwrap();
        for (bad, field) in [
            (SceneViews { views: 0, ..ok.clone() }, "views = 0 must be 1 to 4096"),
            (SceneViews { jitter: CameraJitter { position: 0.7, ..ok.jitter }, ..ok.clone() }, "jitter.position = 0.7"),
            (
                SceneViews { jitter: CameraJitter { angle_degrees: f32::NAN, ..ok.jitter }, ..ok.clone() },
                "jitter.angle_degrees = NaN must be in [0, 30]",
            ),
            (SceneViews { jitter: CameraJitter::default(), ..ok.clone() }, "would be the same view"),
        ] {
            let e = bad.check().unwrap_err();
            assert!(e.contains(field) && e.contains("a.toml"), "{e}");
        }
        SceneViews { views: 1, jitter: CameraJitter::default(), ..ok }.check().unwrap();
    }
}
