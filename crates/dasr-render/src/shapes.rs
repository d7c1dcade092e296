//! Procedural mesh primitives for the scene generators, the showcase scenes
//! and the scene file's built-in shapes: quad, box, UV sphere, cylinder,
//! cone, torus, lathe (surface of revolution), thin rod, stairs and a
//! plant-like stem-and-leaf set. Every shape has per-vertex normals and
//! texture coordinates.
//!
//! Conventions: triangles are wound counter-clockwise seen from the side the
//! normal points to (the geometric normal `(b - a) x (c - a)` agrees with the
//! shading normals), closed shapes face outwards, and zero-area triangles
//! (at the poles of a sphere, the apex of a cone) are never emitted. Every
//! triangle of a primitive gets the one material it is built with; combine
//! primitives with [`TriangleMesh::append`] and place them with
//! [`TriangleMesh::transformed`].

use std::f32::consts::{PI, TAU};

use glam::{Affine3A, Vec2, Vec3};

use crate::materials::MaterialId;
use crate::mesh::TriangleMesh;

// ---------------------------------------------------------------------------
// Building blocks
// ---------------------------------------------------------------------------

/// Incremental mesh construction that keeps windings consistent with the
/// shading normals and skips degenerate triangles.
struct MeshBuilder {
    mesh: TriangleMesh,
    material: MaterialId,
}

impl MeshBuilder {
    fn new(name: &str, material: MaterialId) -> Self {
        MeshBuilder { mesh: TriangleMesh { name: name.to_string(), ..TriangleMesh::default() }, material }
    }

    fn vertex(&mut self, p: Vec3, n: Vec3, uv: Vec2) -> u32 {
        self.mesh.positions.push(p);
        self.mesh.normals.push(n.normalize_or(Vec3::Y));
        self.mesh.uvs.push(uv);
        (self.mesh.positions.len() - 1) as u32
    }

    /// Adds triangle (a, b, c), flipping it if its winding disagrees with the
    /// vertices' shading normals; skips it if it has no area.
    fn tri(&mut self, a: u32, b: u32, c: u32) {
        let m = &self.mesh;
        let (pa, pb, pc) = (m.positions[a as usize], m.positions[b as usize], m.positions[c as usize]);
        let ng = (pb - pa).cross(pc - pa);
        let scale = (pb - pa).length_squared().max((pc - pa).length_squared()).max((pc - pb).length_squared());
        if ng.length() <= 1e-6 * scale || ng.is_nan() {
            return;
        }
        let ns = m.normals[a as usize] + m.normals[b as usize] + m.normals[c as usize];
        let tri = if ng.dot(ns) < 0.0 { [a, c, b] } else { [a, b, c] };
        self.mesh.indices.push(tri);
        self.mesh.material_ids.push(self.material);
    }

    /// A (nu+1) x (nv+1) vertex grid from `f(u, v) -> (position, normal)`
    /// over [0, 1]^2, with uv = (u, v).
    fn grid(&mut self, nu: u32, nv: u32, f: impl Fn(f32, f32) -> (Vec3, Vec3)) {
        let base = self.mesh.positions.len() as u32;
        for j in 0..=nv {
            for i in 0..=nu {
                let (u, v) = (i as f32 / nu as f32, j as f32 / nv as f32);
                let (p, n) = f(u, v);
                self.vertex(p, n, Vec2::new(u, v));
            }
        }
        let row = nu + 1;
        for j in 0..nv {
            for i in 0..nu {
                let a = base + j * row + i;
                let (b, c, d) = (a + 1, a + row + 1, a + row);
                self.tri(a, b, c);
                self.tri(a, c, d);
            }
        }
    }

    fn finish(self) -> TriangleMesh {
        self.mesh
    }
}

/// Two unit vectors orthogonal to `n` and to each other.
fn basis(n: Vec3) -> (Vec3, Vec3) {
    let n = n.normalize_or(Vec3::Y);
    let helper = if n.x.abs() > 0.9 { Vec3::Y } else { Vec3::X };
    let t = helper.cross(n).normalize();
    (t, n.cross(t))
}

// ---------------------------------------------------------------------------
// Mesh operations
// ---------------------------------------------------------------------------

impl TriangleMesh {
    /// Appends `other`'s triangles (with their own material ids). If only
    /// one of the two has normals, the other gets smooth area-weighted vertex
    /// normals; if only one has uvs, the other gets (0, 0), so the arrays
    /// stay one-per-position.
    pub fn append(&mut self, other: &TriangleMesh) {
        let offset = self.positions.len() as u32;
        let self_empty = self.positions.is_empty();
        let want_n = !self.normals.is_empty() || !other.normals.is_empty();
        let want_uv = !self.uvs.is_empty() || !other.uvs.is_empty();
        if want_n {
            if self.normals.len() != self.positions.len() {
                self.normals = if self_empty { Vec::new() } else { self.vertex_normals() };
            }
            if other.normals.len() == other.positions.len() {
                self.normals.extend_from_slice(&other.normals);
            } else {
                self.normals.extend(other.vertex_normals());
            }
        }
        if want_uv {
            self.uvs.resize(self.positions.len(), Vec2::ZERO);
            if other.uvs.len() == other.positions.len() {
                self.uvs.extend_from_slice(&other.uvs);
            } else {
                self.uvs.extend(std::iter::repeat_n(Vec2::ZERO, other.positions.len()));
            }
        }
        self.positions.extend_from_slice(&other.positions);
        self.indices.extend(other.indices.iter().map(|t| t.map(|i| i + offset)));
        self.material_ids.extend_from_slice(&other.material_ids);
    }

    /// Smooth per-vertex normals: the area-weighted sum of the geometric
    /// normals of the triangles around each vertex (+Y for a lone vertex).
    /// Out-of-range indices are skipped.
    pub fn vertex_normals(&self) -> Vec<Vec3> {
        let mut acc = vec![Vec3::ZERO; self.positions.len()];
        let n = self.positions.len();
        for t in &self.indices {
            if t.iter().any(|&i| i as usize >= n) {
                continue;
            }
            let [a, b, c] = t.map(|i| self.positions[i as usize]);
            let ng = (b - a).cross(c - a);
            if ng.is_finite() {
                t.iter().for_each(|&i| acc[i as usize] += ng);
            }
        }
        acc.into_iter().map(|v| v.normalize_or(Vec3::Y)).collect()
    }

    /// The mesh with positions and normals transformed by `m` (normals by
    /// the inverse transpose; windings flipped for a mirroring transform).
    pub fn transformed(&self, m: &Affine3A) -> TriangleMesh {
        let normal_m = m.matrix3.inverse().transpose();
        let mirror = m.matrix3.determinant() < 0.0;
        TriangleMesh {
            name: self.name.clone(),
            positions: self.positions.iter().map(|&p| m.transform_point3(p)).collect(),
            normals: self
                .normals
                .iter()
                .map(|&n| Vec3::from(normal_m * glam::Vec3A::from(n)).normalize_or(Vec3::Y))
                .collect(),
            uvs: self.uvs.clone(),
            indices: if mirror {
                self.indices.iter().map(|&[a, b, c]| [a, c, b]).collect()
            } else {
                self.indices.clone()
            },
            material_ids: self.material_ids.clone(),
        }
    }

    /// The same surface facing the other way: windings and normals flipped
    /// (turns an outward box into a room seen from inside).
    pub fn flipped(&self) -> TriangleMesh {
        let mut m = self.clone();
        m.indices.iter_mut().for_each(|t| t.swap(1, 2));
        m.normals.iter_mut().for_each(|n| *n = -*n);
        m
    }

    /// Every triangle set to `material`.
    pub fn with_material(mut self, material: MaterialId) -> TriangleMesh {
        self.material_ids.iter_mut().for_each(|m| *m = material);
        self
    }

    /// Texture coordinates multiplied by `scale` (tiling).
    pub fn with_uv_scale(mut self, scale: Vec2) -> TriangleMesh {
        self.uvs.iter_mut().for_each(|uv| *uv *= scale);
        self
    }
}

// ---------------------------------------------------------------------------
// Primitives
// ---------------------------------------------------------------------------

/// A parallelogram centred at `center` spanning `center ± u ± v`, facing
/// `u x v`; uv (0,0) at `center - u - v`, (1,1) at `center + u + v`.
pub fn quad(center: Vec3, u: Vec3, v: Vec3, material: MaterialId) -> TriangleMesh {
    let mut b = MeshBuilder::new("quad", material);
    let n = u.cross(v);
    let corners = [(-1.0, -1.0), (1.0, -1.0), (1.0, 1.0), (-1.0, 1.0)];
    let ids: Vec<u32> = corners
        .iter()
        .map(|&(s, t)| b.vertex(center + u * s + v * t, n, Vec2::new((s + 1.0) * 0.5, (t + 1.0) * 0.5)))
        .collect();
    b.tri(ids[0], ids[1], ids[2]);
    b.tri(ids[0], ids[2], ids[3]);
    b.finish()
}

/// An axis-aligned box between `min` and `max`, facing outwards, flat
/// shaded, each face with uvs over [0, 1]^2.
pub fn cuboid(min: Vec3, max: Vec3, material: MaterialId) -> TriangleMesh {
    let c = (min + max) * 0.5;
    let h = (max - min) * 0.5;
    let (x, y, z) = (Vec3::X * h.x, Vec3::Y * h.y, Vec3::Z * h.z);
    let faces = [(c + x, -z, y), (c - x, z, y), (c + y, x, -z), (c - y, x, z), (c + z, x, y), (c - z, -x, y)];
    let mut mesh = TriangleMesh { name: "box".into(), ..TriangleMesh::default() };
    for (center, u, v) in faces {
        mesh.append(&quad(center, u, v, material));
    }
    mesh
}

/// A UV sphere: `segments` around the Y axis, `rings` from pole to pole
/// (each clamped to at least 3 and 2).
pub fn uv_sphere(center: Vec3, radius: f32, segments: u32, rings: u32, material: MaterialId) -> TriangleMesh {
    let mut b = MeshBuilder::new("sphere", material);
    b.grid(segments.max(3), rings.max(2), |u, v| {
        let (phi, theta) = (u * TAU, v * PI);
        let n = Vec3::new(theta.sin() * phi.cos(), -theta.cos(), -theta.sin() * phi.sin());
        (center + n * radius, n)
    });
    b.finish()
}

/// A surface of revolution around the Y axis through `base`: `profile` is a
/// polyline of (radius, height) points from bottom to top. Normals are
/// smooth, from the profile's tangent; the side facing away from the axis
/// is the front for a profile that rises.
pub fn lathe(base: Vec3, profile: &[Vec2], segments: u32, material: MaterialId) -> TriangleMesh {
    let mut b = MeshBuilder::new("lathe", material);
    if profile.len() < 2 {
        return b.finish();
    }
    let n = profile.len() - 1;
    // Per-point 2D normal from the neighbouring segments' tangents.
    let normals2: Vec<Vec2> = (0..profile.len())
        .map(|i| {
            let prev = profile[i.saturating_sub(1)];
            let next = profile[(i + 1).min(n)];
            let t = (next - prev).normalize_or(Vec2::Y);
            Vec2::new(t.y, -t.x)
        })
        .collect();
    b.grid(segments.max(3), n as u32, |u, v| {
        let k = ((v * n as f32).round() as usize).min(n);
        let (r, h) = (profile[k].x, profile[k].y);
        let nn = normals2[k];
        let phi = u * TAU;
        let (s, c) = phi.sin_cos();
        (base + Vec3::new(r * c, h, -r * s), Vec3::new(nn.x * c, nn.y, -nn.x * s))
    });
    b.finish()
}

/// A cylinder of `radius` from `base` to `base + axis`, optionally capped
/// with flat disks.
pub fn cylinder(
    base: Vec3,
    axis: Vec3,
    radius: f32,
    segments: u32,
    capped: bool,
    material: MaterialId,
) -> TriangleMesh {
    let (t, bt) = basis(axis);
    let segments = segments.max(3);
    let mut b = MeshBuilder::new("cylinder", material);
    b.grid(segments, 1, |u, v| {
        let (s, c) = (u * TAU).sin_cos();
        let n = t * c + bt * s;
        (base + axis * v + n * radius, n)
    });
    if capped {
        let up = axis.normalize_or(Vec3::Y);
        for (center, n) in [(base, -up), (base + axis, up)] {
            let mid = b.vertex(center, n, Vec2::splat(0.5));
            let ring: Vec<u32> = (0..segments)
                .map(|i| {
                    let (s, c) = (i as f32 / segments as f32 * TAU).sin_cos();
                    b.vertex(center + (t * c + bt * s) * radius, n, Vec2::new(0.5 + 0.5 * c, 0.5 + 0.5 * s))
                })
                .collect();
            for i in 0..segments as usize {
                b.tri(mid, ring[i], ring[(i + 1) % segments as usize]);
            }
        }
    }
    b.finish()
}

/// A cone with a disk of `radius` at `base` and its tip at `apex`, with a
/// flat bottom cap.
pub fn cone(base: Vec3, apex: Vec3, radius: f32, segments: u32, material: MaterialId) -> TriangleMesh {
    let axis = apex - base;
    let h = axis.length().max(1e-6);
    let (t, bt) = basis(axis);
    let up = axis / h;
    let segments = segments.max(3);
    let mut b = MeshBuilder::new("cone", material);
    b.grid(segments, 4, |u, v| {
        let (s, c) = (u * TAU).sin_cos();
        let radial = t * c + bt * s;
        let n = (radial * h + up * radius).normalize();
        (base + axis * v + radial * radius * (1.0 - v), n)
    });
    let mid = b.vertex(base, -up, Vec2::splat(0.5));
    let ring: Vec<u32> = (0..segments)
        .map(|i| {
            let (s, c) = (i as f32 / segments as f32 * TAU).sin_cos();
            b.vertex(base + (t * c + bt * s) * radius, -up, Vec2::new(0.5 + 0.5 * c, 0.5 + 0.5 * s))
        })
        .collect();
    for i in 0..segments as usize {
        b.tri(mid, ring[i], ring[(i + 1) % segments as usize]);
    }
    b.finish()
}

/// A torus around the Y axis through `center`: tube of radius `minor`
/// around a circle of radius `major`.
pub fn torus(
    center: Vec3,
    major: f32,
    minor: f32,
    segments: u32,
    tube_segments: u32,
    material: MaterialId,
) -> TriangleMesh {
    let mut b = MeshBuilder::new("torus", material);
    b.grid(segments.max(3), tube_segments.max(3), |u, v| {
        let (sp, cp) = (u * TAU).sin_cos();
        let (st, ct) = (v * TAU).sin_cos();
        let radial = Vec3::new(cp, 0.0, -sp);
        let n = radial * ct + Vec3::Y * st;
        (center + radial * major + n * minor, n)
    });
    b.finish()
}

/// A thin capped rod (wire) of `radius` from `a` to `b`: the thin structure
/// of the generators.
pub fn rod(a: Vec3, b: Vec3, radius: f32, segments: u32, material: MaterialId) -> TriangleMesh {
    let mut m = cylinder(a, b - a, radius, segments, true, material);
    m.name = "rod".into();
    m
}

/// A straight stairway of `steps` solid steps rising along +Y and running
/// along +Z from `origin` (the front-bottom-left corner), each
/// `width` x `step_height` x `step_depth`.
pub fn stairs(
    origin: Vec3,
    steps: u32,
    width: f32,
    step_depth: f32,
    step_height: f32,
    material: MaterialId,
) -> TriangleMesh {
    let mut mesh = TriangleMesh { name: "stairs".into(), ..TriangleMesh::default() };
    for i in 0..steps {
        let min = origin + Vec3::new(0.0, 0.0, i as f32 * step_depth);
        let max = origin + Vec3::new(width, (i + 1) as f32 * step_height, (i + 1) as f32 * step_depth);
        mesh.append(&cuboid(min, max, material));
    }
    mesh
}

/// A two-sided-looking leaf: a curved blade from `base` along `dir` of
/// `length` and maximum half-width `width`, bending down by `droop`.
pub fn leaf(base: Vec3, dir: Vec3, length: f32, width: f32, droop: f32, material: MaterialId) -> TriangleMesh {
    let dir = dir.normalize_or(Vec3::X);
    let side = dir.cross(Vec3::Y).normalize_or(Vec3::Z);
    let up = side.cross(dir).normalize_or(Vec3::Y);
    let mut b = MeshBuilder::new("leaf", material);
    b.grid(6, 2, |u, v| {
        let half = width * (u * PI).sin().max(0.02);
        let s = (v * 2.0 - 1.0) * half;
        let along = dir * (u * length) - up * (droop * u * u) + up * (0.15 * s.abs());
        let n = (up + dir * (2.0 * droop * u / length.max(1e-3))).normalize_or(up);
        (base + along + side * s, n)
    });
    b.finish()
}

/// A plant: a slightly curved stem of `height` from `base` with `leaves`
/// leaves spiralling up it. Deterministic in `seed`. Stem triangles get
/// `stem_material`, leaves `leaf_material`.
pub fn plant(
    base: Vec3,
    height: f32,
    leaves: u32,
    seed: u64,
    stem_material: MaterialId,
    leaf_material: MaterialId,
) -> TriangleMesh {
    let mut rng = seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1;
    let mut next = move || {
        rng ^= rng << 13;
        rng ^= rng >> 7;
        rng ^= rng << 17;
        (rng >> 40) as f32 / (1u64 << 24) as f32
    };
    let mut mesh = TriangleMesh { name: "plant".into(), ..TriangleMesh::default() };
    let bend = Vec3::new(next() - 0.5, 0.0, next() - 0.5) * 0.3 * height;
    let stem_point = |t: f32| base + Vec3::Y * (t * height) + bend * (t * t);
    let stem_r = (height * 0.015).max(1e-3);
    let n_seg = 4;
    for i in 0..n_seg {
        let (t0, t1) = (i as f32 / n_seg as f32, (i + 1) as f32 / n_seg as f32);
        mesh.append(&rod(stem_point(t0), stem_point(t1), stem_r * (1.0 - 0.5 * t0), 6, stem_material));
    }
    let golden = PI * (3.0 - 5f32.sqrt());
    for k in 0..leaves {
        let t = 0.3 + 0.7 * (k as f32 + next() * 0.5) / leaves.max(1) as f32;
        let angle = k as f32 * golden + next() * 0.3;
        let dir = Vec3::new(angle.cos(), 0.4 + 0.4 * next(), angle.sin());
        let len = height * (0.35 + 0.2 * next()) * (1.2 - 0.5 * t);
        mesh.append(&leaf(stem_point(t.min(1.0)), dir, len, len * 0.22, len * 0.3, leaf_material));
    }
    mesh
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every triangle's geometric normal agrees with its shading normals and
    /// the arrays are consistent.
    fn check(mesh: &TriangleMesh) {
        assert!(!mesh.indices.is_empty(), "{} has no triangles", mesh.name);
        assert_eq!(mesh.normals.len(), mesh.positions.len());
        assert_eq!(mesh.uvs.len(), mesh.positions.len());
        assert_eq!(mesh.material_ids.len(), mesh.indices.len());
        for t in &mesh.indices {
            let [a, b, c] = t.map(|i| mesh.positions[i as usize]);
            let ng = (b - a).cross(c - a);
            assert!(ng.length() > 0.0, "{}: zero-area triangle", mesh.name);
            let ns: Vec3 = t.iter().map(|&i| mesh.normals[i as usize]).sum();
            assert!(ng.dot(ns) >= 0.0, "{}: winding disagrees with normals", mesh.name);
        }
    }

    /// Closed outward shapes have a positive enclosed volume (divergence
    /// theorem), which fails if they face inwards.
    fn volume(mesh: &TriangleMesh) -> f32 {
        mesh.indices
            .iter()
            .map(|t| {
                let [a, b, c] = t.map(|i| mesh.positions[i as usize]);
                a.dot(b.cross(c)) / 6.0
            })
            .sum()
    }

    #[test]
    fn primitives_are_consistent_and_face_outwards() {
        let sphere = uv_sphere(Vec3::ZERO, 1.0, 32, 16, 0);
        check(&sphere);
        assert!((volume(&sphere) - 4.0 / 3.0 * PI).abs() < 0.1, "{}", volume(&sphere));
        let bx = cuboid(Vec3::ZERO, Vec3::new(1.0, 2.0, 3.0), 0);
        check(&bx);
        assert!((volume(&bx) - 6.0).abs() < 1e-4);
        let cyl = cylinder(Vec3::ZERO, Vec3::Y * 2.0, 0.5, 32, true, 0);
        check(&cyl);
        assert!((volume(&cyl) - PI * 0.25 * 2.0).abs() < 0.05, "{}", volume(&cyl));
        let cn = cone(Vec3::ZERO, Vec3::Y * 3.0, 1.0, 48, 0);
        check(&cn);
        assert!((volume(&cn) - PI).abs() < 0.05, "{}", volume(&cn));
        let tor = torus(Vec3::ZERO, 1.0, 0.25, 48, 24, 0);
        check(&tor);
        assert!((volume(&tor) - 2.0 * PI * PI * 0.0625).abs() < 0.05, "{}", volume(&tor));
        check(&rod(Vec3::ZERO, Vec3::new(1.0, 1.0, 0.0), 0.01, 6, 0));
        let st = stairs(Vec3::ZERO, 5, 1.0, 0.3, 0.2, 0);
        check(&st);
        check(&plant(Vec3::ZERO, 1.0, 7, 3, 0, 1));
        check(&lathe(Vec3::ZERO, &[Vec2::new(0.3, 0.0), Vec2::new(0.35, 0.5), Vec2::new(0.2, 1.0)], 24, 0));
        check(&quad(Vec3::ZERO, Vec3::X, Vec3::Z, 0));
    }

    #[test]
    fn quad_faces_u_cross_v() {
        let q = quad(Vec3::ZERO, Vec3::X, Vec3::Z, 0);
        let [a, b, c] = q.indices[0].map(|i| q.positions[i as usize]);
        assert!((b - a).cross(c - a).normalize().dot(-Vec3::Y) > 0.999);
        assert!(q.flipped().normals[0].dot(Vec3::Y) > 0.999);
    }

    #[test]
    fn transforms_move_points_and_keep_orientation() {
        let s = uv_sphere(Vec3::ZERO, 1.0, 16, 8, 0);
        let m = Affine3A::from_scale_rotation_translation(
            Vec3::new(-1.0, 2.0, 1.0),
            glam::Quat::from_rotation_y(0.3),
            Vec3::X,
        );
        let t = s.transformed(&m);
        check(&t);
        assert!(volume(&t) > 0.0);
        let mut merged = s.clone();
        merged.append(&t.with_material(3));
        assert_eq!(merged.indices.len(), 2 * s.indices.len());
        assert_eq!(*merged.material_ids.last().unwrap(), 3);
        check(&merged);
    }
}
