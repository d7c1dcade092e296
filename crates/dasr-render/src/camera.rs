//! The camera: pinhole or thin lens, with a shutter interval for motion blur.

use glam::Vec3;

/// A perspective camera. `aperture_radius == 0` is a pinhole; a shutter of
/// zero length is an instant.
#[derive(Clone, Debug, PartialEq)]
pub struct Camera {
    /// Eye position (lens centre).
    pub position: Vec3,
    /// A point the camera looks at.
    pub target: Vec3,
    /// Up direction (need not be orthogonal to the view direction).
    pub up: Vec3,
    /// Vertical field of view in degrees.
    pub vertical_fov_deg: f32,
    /// Thin-lens aperture radius in scene units (0 = pinhole).
    pub aperture_radius: f32,
    /// Distance from the lens to the plane in focus.
    pub focus_distance: f32,
    /// Shutter open time, in the normalised time of instance motion (0..1).
    pub shutter_open: f32,
    /// Shutter close time (>= open).
    pub shutter_close: f32,
}

impl Default for Camera {
    fn default() -> Self {
        Camera {
            position: Vec3::new(0.0, 1.0, 3.0),
            target: Vec3::new(0.0, 1.0, 0.0),
            up: Vec3::Y,
            vertical_fov_deg: 40.0,
            aperture_radius: 0.0,
            focus_distance: 1.0,
            shutter_open: 0.0,
            shutter_close: 0.0,
        }
    }
}
