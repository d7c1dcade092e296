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

// ---------------------------------------------------------------------------
// Ray generation
// ---------------------------------------------------------------------------

use crate::error::{RenderError, Result};

/// A [`Camera`] prepared for one image size: an orthonormal basis and the
/// film extent, so generating a ray costs a few multiply-adds.
///
/// Pixel (0, 0) is the top-left pixel; a sample at film offset `u` in
/// [0, 1)^2 within the pixel implements the box filter.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PreparedCamera {
    origin: Vec3,
    right: Vec3,
    up: Vec3,
    forward: Vec3,
    /// Film half-extent at distance 1: (tan(fov/2) * aspect, tan(fov/2)).
    half_extent: glam::Vec2,
    inv_size: glam::Vec2,
    aperture_radius: f32,
    focus_distance: f32,
    shutter_open: f32,
    shutter_close: f32,
}

impl Camera {
    /// True when the camera has a lens of non-zero aperture (depth of field).
    pub fn has_depth_of_field(&self) -> bool {
        self.aperture_radius > 0.0
    }

    /// True when the shutter is open for a non-zero interval.
    pub fn has_shutter_interval(&self) -> bool {
        self.shutter_close > self.shutter_open
    }

    /// Checks the parameters and prepares ray generation for a `width` x `height` image.
    pub fn prepare(&self, width: u32, height: u32) -> Result<PreparedCamera> {
        let bad = |what: &str| Err(RenderError::InvalidScene(format!("camera: {what}")));
        let finite = self.position.is_finite()
            && self.target.is_finite()
            && self.up.is_finite()
            && self.vertical_fov_deg.is_finite()
            && self.aperture_radius.is_finite()
            && self.focus_distance.is_finite()
            && self.shutter_open.is_finite()
            && self.shutter_close.is_finite();
        if !finite {
            return bad("parameters must be finite");
        }
        if width == 0 || height == 0 {
            return Err(RenderError::InvalidRequest(format!("image size {width}x{height} has no pixels")));
        }
        let forward = (self.target - self.position).normalize_or_zero();
        if forward == Vec3::ZERO {
            return bad("position and target coincide");
        }
        let right = forward.cross(self.up).normalize_or_zero();
        if right == Vec3::ZERO {
            return bad("up is parallel to the view direction");
        }
        let up = right.cross(forward);
        if !(self.vertical_fov_deg > 0.0 && self.vertical_fov_deg < 180.0) {
            return bad("vertical_fov_deg must be in (0, 180)");
        }
        if self.aperture_radius < 0.0 {
            return bad("aperture_radius must be >= 0");
        }
        if self.aperture_radius > 0.0 && self.focus_distance <= 0.0 {
            return bad("focus_distance must be > 0 with a non-zero aperture");
        }
        if self.shutter_close < self.shutter_open {
            return bad("shutter_close must be >= shutter_open");
        }
        let tan_half = (self.vertical_fov_deg.to_radians() * 0.5).tan();
        let aspect = width as f32 / height as f32;
        Ok(PreparedCamera {
            origin: self.position,
            right,
            up,
            forward,
            half_extent: glam::Vec2::new(tan_half * aspect, tan_half),
            inv_size: glam::Vec2::new(1.0 / width as f32, 1.0 / height as f32),
            aperture_radius: self.aperture_radius,
            focus_distance: self.focus_distance,
            shutter_open: self.shutter_open,
            shutter_close: self.shutter_close,
        })
    }
}

impl PreparedCamera {
    /// The direction (not normalised, forward component 1) through film
    /// position `pixel + u`.
    #[inline(always)]
    fn film_direction(&self, px: u32, py: u32, u: glam::Vec2) -> Vec3 {
        let sx = ((px as f32 + u.x) * self.inv_size.x * 2.0 - 1.0) * self.half_extent.x;
        let sy = (1.0 - (py as f32 + u.y) * self.inv_size.y * 2.0) * self.half_extent.y;
        self.right * sx + self.up * sy + self.forward
    }

    /// Unnormalised directions (f64) through the corners of the film
    /// rectangle of pixels `x0..x1` × `y0..y1`, widened on every side by
    /// half a pixel plus 1e-4 of the image's larger side: every
    /// [`PreparedCamera::pinhole_ray`] of those pixels points into the cone
    /// they span (the f32 rounding of a ray's film position, below 2^-24 of
    /// the image size, and of its direction, a few 2^-24 of a unit vector,
    /// is far below that margin).
    pub(crate) fn tile_corners(&self, x0: u32, y0: u32, x1: u32, y1: u32) -> [[f64; 3]; 4] {
        let corner = |x: f64, y: f64| {
            let sx = (x * f64::from(self.inv_size.x) * 2.0 - 1.0) * f64::from(self.half_extent.x);
            let sy = (1.0 - y * f64::from(self.inv_size.y) * 2.0) * f64::from(self.half_extent.y);
            let (r, u, f) = (self.right.as_dvec3(), self.up.as_dvec3(), self.forward.as_dvec3());
            (r * sx + u * sy + f).to_array()
        };
        let (w, h) = (1.0 / f64::from(self.inv_size.x), 1.0 / f64::from(self.inv_size.y));
        let pad = 0.5 + 1e-4 * w.max(h);
        let (xa, xb) = (f64::from(x0) - pad, f64::from(x1) + pad);
        let (ya, yb) = (f64::from(y0) - pad, f64::from(y1) + pad);
        [corner(xa, ya), corner(xb, ya), corner(xb, yb), corner(xa, yb)]
    }

    /// A pinhole ray through pixel (`px`, `py`) at offset `u` in [0,1)^2:
    /// (origin, unit direction).
    #[inline(always)]
    pub fn pinhole_ray(&self, px: u32, py: u32, u: glam::Vec2) -> (Vec3, Vec3) {
        (self.origin, self.film_direction(px, py, u).normalize())
    }

    /// A thin-lens ray: the lens point comes from `u_lens` in [0,1)^2
    /// (concentric disk mapping); points on the plane at `focus_distance`
    /// along the view axis are in focus.
    #[inline(always)]
    pub fn thin_lens_ray(&self, px: u32, py: u32, u: glam::Vec2, u_lens: glam::Vec2) -> (Vec3, Vec3) {
        let d = self.film_direction(px, py, u);
        let focus_point = self.origin + d * self.focus_distance;
        let disk = concentric_disk(u_lens) * self.aperture_radius;
        let lens_point = self.origin + self.right * disk.x + self.up * disk.y;
        (lens_point, (focus_point - lens_point).normalize())
    }

    /// The shutter time of a sample from `u` in [0, 1).
    #[inline(always)]
    pub fn time(&self, u: f32) -> f32 {
        self.shutter_open + (self.shutter_close - self.shutter_open) * u
    }

    /// Camera position (lens centre).
    pub fn origin(&self) -> Vec3 {
        self.origin
    }

    /// Unit view direction.
    pub fn forward(&self) -> Vec3 {
        self.forward
    }
}

/// Shirley–Chiu concentric mapping of the unit square onto the unit disk
/// (area preserving, so lens samples are uniform over the aperture).
#[inline(always)]
pub fn concentric_disk(u: glam::Vec2) -> glam::Vec2 {
    let o = u * 2.0 - glam::Vec2::ONE;
    if o.x == 0.0 && o.y == 0.0 {
        return glam::Vec2::ZERO;
    }
    let (r, theta) = if o.x.abs() > o.y.abs() {
        (o.x, std::f32::consts::FRAC_PI_4 * (o.y / o.x))
    } else {
        (o.y, std::f32::consts::FRAC_PI_2 - std::f32::consts::FRAC_PI_4 * (o.x / o.y))
    };
    let (s, c) = theta.sin_cos();
    glam::Vec2::new(c, s) * r
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn centre_pixel_looks_at_target() {
        let cam = Camera { position: Vec3::ZERO, target: Vec3::new(0.0, 0.0, -5.0), ..Camera::default() };
        let p = cam.prepare(3, 3).unwrap();
        let (o, d) = p.pinhole_ray(1, 1, glam::Vec2::splat(0.5));
        assert_eq!(o, Vec3::ZERO);
        assert!((d - Vec3::new(0.0, 0.0, -1.0)).length() < 1e-6);
        // Top-left pixel points up and left.
        let (_, d) = p.pinhole_ray(0, 0, glam::Vec2::ZERO);
        assert!(d.x < 0.0 && d.y > 0.0);
        // The top edge of the film is at half the vertical field of view.
        let (_, d) = p.pinhole_ray(1, 0, glam::Vec2::new(0.5, 0.0));
        assert!((d.y.atan2(-d.z).to_degrees() - 20.0).abs() < 1e-3);
    }

    #[test]
    fn thin_lens_rays_meet_at_the_focus_plane() {
        let cam = Camera {
            position: Vec3::ZERO,
            target: Vec3::new(0.0, 0.0, -1.0),
            aperture_radius: 0.2,
            focus_distance: 4.0,
            ..Camera::default()
        };
        let p = cam.prepare(8, 8).unwrap();
        let (o0, d0) = p.pinhole_ray(2, 5, glam::Vec2::splat(0.3));
        let focus0 = o0 + d0 * (4.0 / -d0.z);
        for u in [glam::Vec2::new(0.1, 0.9), glam::Vec2::new(0.7, 0.2)] {
            let (o, d) = p.thin_lens_ray(2, 5, glam::Vec2::splat(0.3), u);
            assert!(o.length() > 0.0 && o.length() <= 0.2 + 1e-6);
            let focus = o + d * ((4.0 + o.z) / -d.z);
            assert!((focus - focus0).length() < 1e-4, "{focus} vs {focus0}");
        }
    }

    #[test]
    fn bad_cameras_are_errors() {
        let base = Camera::default();
        let cases = [
            Camera { target: base.position, ..base.clone() },
            Camera { up: base.target - base.position, ..base.clone() },
            Camera { vertical_fov_deg: 0.0, ..base.clone() },
            Camera { vertical_fov_deg: f32::NAN, ..base.clone() },
            Camera { aperture_radius: 0.1, focus_distance: 0.0, ..base.clone() },
            Camera { shutter_open: 1.0, shutter_close: 0.0, ..base.clone() },
        ];
        for c in cases {
            assert!(c.prepare(4, 4).is_err(), "{c:?}");
        }
        assert!(base.prepare(0, 4).is_err());
    }

    #[test]
    fn concentric_disk_stays_in_disk() {
        for i in 0..16 {
            for j in 0..16 {
                let p = concentric_disk(glam::Vec2::new(i as f32 / 15.0, j as f32 / 15.0));
                assert!(p.length() <= 1.0 + 1e-6);
            }
        }
    }
}
