//! The environment light: radiance for rays that escape the scene, with
//! importance sampling for next-event estimation.

use glam::Vec3;

/// Radiance arriving from infinitely far away, for rays that miss everything.
#[derive(Clone, Debug, PartialEq)]
pub enum Environment {
    /// The same radiance from every direction.
    Constant(Vec3),
    /// A smooth sky: `zenith` straight up (+Y), `horizon` at the horizon,
    /// `ground` below it, blended by elevation.
    Sky {
        /// Radiance straight up.
        zenith: Vec3,
        /// Radiance at the horizon.
        horizon: Vec3,
        /// Radiance from below the horizon.
        ground: Vec3,
    },
}
