//! The second family of generated scenes, [`SceneFamily::LampLit`](super::SceneFamily):
//! furnished interiors lit the way lived-in rooms are, by small and hidden lights rather than
//! ceiling panels or a sky. Rooms run from corridors to halls (2.5-10 x 2.2-5 x 2.5-12 m) with
//! walls from near-black to white; tables carry objects at their own height; wall stubs
//! partition the room and cast large shadows. The lights, one to four of:
//!
//! - a bare bulb (a small, very bright sphere) hanging on a cord;
//! - a shaded lamp (a bulb inside an open shade that lets light out only above and below) on
//!   a stand, or on a table;
//! - a cove light, an emitter on a ledge near the ceiling facing up, seen only through the
//!   ceiling it lights;
//! - a wall washer, an emitter facing a wall from close by, seen only through that wall;
//!
//! and, when the seed's lighting roll says windows, an opening of any size from a slot to a
//! doorway with a bright light beyond it (and 30 % of the time a dim sky). Each light's power
//! is drawn over a factor of 15, so scenes range from dim to bright. Every effect flag of
//! [`GeneratorFlags`](super::GeneratorFlags) means what it means for the rooms.
//!
//! This family exists so that a denoiser trained on generated scenes sees more than one
//! generator's idea of a scene; it is not shaped after any test or outside scene.

use glam::{Affine3A, Quat, Vec2, Vec3};

use super::{window_frame, Generator, Named};
use crate::environment::Environment;
use crate::materials::MaterialId;
use crate::scene_builder::Window;
use crate::shapes;

/// A light's emitted power is drawn log-uniformly in this range (the rooms' ceiling lights
/// emit about 12-47 in the same units).
const POWER: (f32, f32) = (4.0, 60.0);

impl Generator {
    /// Emitted power of one light, log-uniform in [`POWER`].
    fn light_power(&mut self) -> f32 {
        (POWER.0.ln() + self.rng.f32() * (POWER.1 / POWER.0).ln()).exp()
    }

    /// A light's colour: warm, neutral or cool white, jittered.
    fn light_colour(&mut self) -> Vec3 {
        let base = *self.rng.pick(&[Vec3::new(1.0, 0.78, 0.55), Vec3::ONE, Vec3::new(0.8, 0.9, 1.0)]);
        base * (Vec3::ONE - self.rng.colour(0.0, 0.15))
    }

    /// An emitter of `power` spread over `area` one-sided square metres (radiance = power
    /// / (pi area)).
    fn emitter_of_power(&mut self, name: &str, power: f32, area: f32) -> MaterialId {
        let colour = self.light_colour();
        self.b.emitter(name, colour * (power / (std::f32::consts::PI * area.max(1e-6))))
    }

    /// A bulb of radius `r` at `c`.
    fn bulb(&mut self, c: Vec3, r: f32) {
        let power = self.light_power();
        let lamp = self.emitter_of_power("bulb", power, 4.0 * std::f32::consts::PI * r * r);
        self.b.add(shapes::uv_sphere(c, r, 16, 8, lamp).named("bulb"));
    }

    /// An open lamp shade around a bulb at `c` (light leaves through its open ends only).
    fn shade(&mut self, c: Vec3) {
        let colour = self.rng.colour(0.4, 0.9);
        let mat = self.b.diffuse("shade", colour);
        let (bottom, top, h) = (self.rng.range(0.12, 0.25), self.rng.range(0.05, 0.12), self.rng.range(0.15, 0.3));
        let profile = [Vec2::new(bottom, 0.0), Vec2::new(top, h)];
        self.b.add(shapes::lathe(c - Vec3::Y * (h * 0.6), &profile, 24, mat).named("shade"));
    }

    /// A thin dark cord or stand between two points (not a thin structure of the effect flag:
    /// it is named apart).
    fn stand(&mut self, a: Vec3, b: Vec3, radius: f32) {
        let mat = self.b.diffuse("stand", Vec3::splat(self.rng.range(0.03, 0.3)));
        self.b.add(shapes::cylinder(a, b - a, radius, 8, true, mat).named("stand"));
    }

    /// A table at `p` of footprint radius `r`; returns the height of its top.
    fn table(&mut self, p: Vec2, r: f32) -> f32 {
        let top = self.rng.range(0.55, 1.0);
        let mat = self.object_material(Some(0));
        let (hx, hz) = (r * self.rng.range(0.6, 0.7), r * self.rng.range(0.6, 0.7));
        let spin = Quat::from_rotation_y(self.rng.range(0.0, std::f32::consts::TAU));
        let at = Affine3A::from_rotation_translation(spin, Vec3::new(p.x, 0.0, p.y));
        let mut m = shapes::cuboid(Vec3::new(-hx, top - 0.04, -hz), Vec3::new(hx, top, hz), mat);
        let leg = 0.025;
        for (sx, sz) in [(-1.0, -1.0), (1.0, -1.0), (-1.0, 1.0), (1.0, 1.0)] {
            let c = Vec3::new(sx * (hx - 0.06), 0.0, sz * (hz - 0.06));
            m.append(&shapes::cuboid(c - Vec3::new(leg, 0.0, leg), c + Vec3::new(leg, top - 0.04, leg), mat));
        }
        self.b.add(m.transformed(&at).named("table"));
        top
    }

    /// One light of a random kind; returns a point worth looking at near it.
    fn lamp(&mut self, size: Vec3, usable: Vec2, tables: &[(Vec2, f32, f32)]) -> Option<Vec3> {
        let half = Vec2::new(size.x, size.z) * 0.5;
        match self.rng.int(0, 3) {
            0 => {
                // A bare bulb hanging on a cord.
                let r = self.rng.range(0.02, 0.08);
                let c = Vec3::new(
                    self.rng.range(-usable.x, usable.x),
                    size.y - self.rng.range(0.4, 1.2).min(size.y * 0.5),
                    self.rng.range(-usable.y, usable.y),
                );
                self.bulb(c, r);
                self.stand(c + Vec3::Y * r, Vec3::new(c.x, size.y, c.z), 0.004);
                Some(c)
            }
            1 => {
                // A shaded lamp: on a table when there is one (half the time), else on a stand.
                let on_table = !tables.is_empty() && self.rng.chance(0.5);
                let c = if on_table {
                    let &(p, r, top) = self.rng.pick(tables);
                    let q = p + Vec2::new(self.rng.range(-0.3, 0.3), self.rng.range(-0.3, 0.3)) * r;
                    let c = Vec3::new(q.x, top + self.rng.range(0.3, 0.5), q.y);
                    self.stand(Vec3::new(q.x, top, q.y), c, 0.01);
                    c
                } else {
                    let p = self.free_spot(usable, 0.25)?;
                    let c = Vec3::new(p.x, self.rng.range(1.0, 1.7).min(size.y - 0.4), p.y);
                    self.stand(Vec3::new(p.x, 0.0, p.y), c, 0.015);
                    c
                };
                let r = self.rng.range(0.025, 0.05);
                self.bulb(c, r);
                self.shade(c);
                Some(c)
            }
            2 => {
                // A cove light: a ledge along a wall near the ceiling, an emitter on it facing up,
                // a lip in front that hides it from below.
                let wall = self.rng.int(0, 3);
                let (along, out) = wall_axes(wall);
                let wall_len = if wall < 2 { size.z } else { size.x };
                let len = wall_len * self.rng.range(0.4, 0.95) * 0.5;
                let depth = self.rng.range(0.15, 0.3);
                let y = size.y - self.rng.range(0.25, 0.7).min(size.y * 0.3);
                let dist = if wall < 2 { half.x } else { half.y };
                let at_wall = -out * dist + Vec3::Y * y;
                let mat = self.b.diffuse("ledge", Vec3::splat(self.rng.range(0.3, 0.8)));
                let centre = at_wall + out * (depth * 0.5);
                let extent = along * len + out * (depth * 0.5);
                let (lo, hi) = (centre - extent.abs() - Vec3::Y * 0.03, centre + extent.abs());
                let mut ledge = shapes::cuboid(lo, hi, mat);
                let lip = at_wall + out * (depth - 0.01);
                let lip_extent = along.abs() * len + out.abs() * 0.01;
                ledge.append(&shapes::cuboid(lip - lip_extent, lip + lip_extent + Vec3::Y * 0.1, mat));
                self.b.add(ledge.named("ledge"));
                let (eu, ev) = (along * (len * 0.95), out * (depth * 0.3));
                let power = self.light_power();
                let lamp = self.emitter_of_power("cove light", power, 4.0 * eu.length() * ev.length());
                let c = at_wall + out * (depth * 0.45) + Vec3::Y * 0.002;
                let q = shapes::quad(c, eu, ev, lamp);
                let q = if eu.cross(ev).y > 0.0 { q } else { q.flipped() };
                self.b.add(q.named("cove light"));
                Some(Vec3::new(c.x, y - 0.5, c.z))
            }
            _ => {
                // A wall washer: an emitter facing a wall from close by, on a backing plate.
                let wall = self.rng.int(0, 3);
                let (along, out) = wall_axes(wall);
                let wall_half = if wall < 2 { half.y } else { half.x };
                let dist = if wall < 2 { half.x } else { half.y };
                let s = self.rng.range(-0.6, 0.6) * wall_half;
                let (w, h) = (self.rng.range(0.1, 0.4), self.rng.range(0.05, 0.2));
                let gap = self.rng.range(0.05, 0.2);
                let y = self.rng.range(0.3, 0.85) * size.y;
                let c = -out * (dist - gap) + along * s + Vec3::Y * y;
                let mat = self.b.diffuse("washer", Vec3::splat(self.rng.range(0.05, 0.5)));
                let plate = along.abs() * w + Vec3::Y * h + out.abs() * 0.01;
                let back = c + out * 0.012;
                self.b.add(shapes::cuboid(back - plate, back + plate, mat).named("washer"));
                let power = self.light_power();
                let lamp = self.emitter_of_power("wall washer", power, 4.0 * w * h);
                let q = shapes::quad(c, along * w, Vec3::Y * h, lamp);
                let q = if (along * w).cross(Vec3::Y * h).dot(-out) > 0.0 { q } else { q.flipped() };
                self.b.add(q.named("wall washer"));
                Some(c - out * (gap * 0.5))
            }
        }
    }

    /// An opening in a wall or the ceiling with a bright light beyond it (and, 30 % of the
    /// time, a dim sky).
    fn opening(&mut self, size: Vec3) -> Window {
        let wall = self.rng.int(0, 4) as u8;
        let (wu, wv) = (self.rng.range(0.03, 0.4), self.rng.range(0.03, 0.6));
        let (u0, v0) = (self.rng.range(0.05, 0.95 - wu), self.rng.range(0.05, 0.95 - wv));
        let w = Window { wall, u: (u0, u0 + wu), v: (v0, v0 + wv) };
        let (ulen, vlen) = match wall {
            0 | 1 => (size.z, size.y),
            2 | 3 => (size.x, size.y),
            _ => (size.x, size.z),
        };
        let opening = Vec2::new(wu * ulen, wv * vlen);
        let (centre, outward) = window_frame(size, &w);
        let dist = self.rng.range(0.2, 2.0);
        let e = opening.max_element() * 0.5 * self.rng.range(1.5, 4.0) + dist * 0.5;
        let power = self.light_power() * self.rng.range(1.0, 4.0);
        let light = self.emitter_of_power("light beyond", power, opening.x * opening.y);
        let (t, bt) = super::ortho(outward);
        let q = shapes::quad(centre + outward * dist, t * e, bt * e, light);
        let q = if t.cross(bt).dot(-outward) > 0.0 { q } else { q.flipped() };
        self.b.add(q.named("light beyond"));
        if self.rng.chance(0.3) {
            let k = self.rng.range(0.05, 0.4);
            self.b.environment(Environment::Sky {
                zenith: Vec3::new(0.5, 0.7, 1.2) * k,
                horizon: Vec3::new(1.2, 1.15, 1.05) * k,
                ground: Vec3::splat(0.1 * k),
            });
        }
        w
    }

    /// A wall stub from wall `side` reaching into the room, unless it would come within
    /// 0.6 m of `keep` (the camera).
    fn partition(&mut self, size: Vec3, keep: Vec2, mat: MaterialId) {
        let half = Vec2::new(size.x, size.z) * 0.5;
        let side = self.rng.int(0, 3);
        let reach = self.rng.range(0.25, 0.55);
        let at = self.rng.range(-0.6, 0.6);
        let height = if self.rng.chance(0.5) { size.y } else { self.rng.range(1.0, 0.8 * size.y.max(1.25)) };
        let (a, b) = match side {
            0 => (Vec2::new(-half.x, at * half.y), Vec2::new(-half.x + reach * size.x, at * half.y)),
            1 => (Vec2::new(half.x, at * half.y), Vec2::new(half.x - reach * size.x, at * half.y)),
            2 => (Vec2::new(at * half.x, -half.y), Vec2::new(at * half.x, -half.y + reach * size.z)),
            _ => (Vec2::new(at * half.x, half.y), Vec2::new(at * half.x, half.y - reach * size.z)),
        };
        let ab = b - a;
        let t = ((keep - a).dot(ab) / ab.length_squared()).clamp(0.0, 1.0);
        if (a + ab * t).distance(keep) < 0.6 {
            return;
        }
        let thick = Vec2::splat(0.05);
        let (lo, hi) = (a.min(b) - thick, a.max(b) + thick);
        self.b.add(shapes::cuboid(Vec3::new(lo.x, 0.0, lo.y), Vec3::new(hi.x, height, hi.y), mat).named("partition"));
        let steps = (ab.length() / 0.3).ceil() as usize;
        for k in 0..=steps {
            self.occupied.push((a + ab * (k as f32 / steps.max(1) as f32), 0.15));
        }
    }

    /// Builds a lamp-lit interior (see the module docs).
    pub(super) fn build_lamp_lit(&mut self, max_objects: u32) {
        let size = Vec3::new(self.rng.range(2.5, 10.0), self.rng.range(2.2, 5.0), self.rng.range(2.5, 12.0));
        let half = Vec2::new(size.x, size.z) * 0.5;
        let walls = self.b.diffuse("walls", self.rng.colour(0.05, 0.9));
        let ceiling = self.b.diffuse("ceiling", Vec3::splat(self.rng.range(0.3, 0.9)));
        let floor = self.floor_material();
        let usable = (half - Vec2::splat(0.4)).max(Vec2::splat(0.5));
        // The camera's spot first, so that nothing is placed on it.
        let camera = self.free_spot(usable, 0.3).unwrap_or(Vec2::ZERO);
        for _ in 0..self.rng.int(0, 2) {
            self.partition(size, camera, walls);
        }
        let windows = if self.fx.windows { vec![self.opening(size)] } else { Vec::new() };
        self.b.room(size, floor, walls, ceiling, &windows, self.rng.range(0.3, 1.5));
        let mut forced = Vec::new();
        for (on, kind) in [(self.fx.glossy, 1), (self.fx.glass, 2), (self.fx.textures, 3)] {
            if on {
                forced.push(kind);
            }
        }
        let (mut centres, mut placed, mut moving) = (Vec::new(), 0, 0);
        // Tables, each with a few small objects on top.
        let mut tables = Vec::new();
        for _ in 0..self.rng.int(0, 2) {
            let r = self.rng.range(0.4, 0.8);
            let Some(p) = self.free_spot(usable, r) else { continue };
            let top = self.table(p, r);
            tables.push((p, r, top));
            centres.push(Vec3::new(p.x, top, p.y));
            let mut spots: Vec<(Vec2, f32)> = Vec::new();
            for _ in 0..self.rng.int(1, 3) {
                let s = self.rng.range(0.06, 0.16);
                let q = p + Vec2::new(self.rng.range(-0.35, 0.35), self.rng.range(-0.35, 0.35)) * r;
                if spots.iter().any(|&(o, so)| o.distance(q) < s + so + 0.02) {
                    continue;
                }
                spots.push((q, s));
                centres.push(self.place_object(Vec3::new(q.x, top, q.y), s, &forced, &mut placed, &mut moving));
            }
        }
        // The lights: at least one unless light comes in through the opening.
        let lamps = if self.fx.windows { self.rng.int(0, 2) } else { self.rng.int(1, 4) };
        let mut lit = self.fx.windows;
        for _ in 0..lamps {
            if let Some(c) = self.lamp(size, usable, &tables) {
                centres.push(c);
                lit = true;
            }
        }
        if !lit {
            // Every stand found the floor taken: a bare bulb under the ceiling.
            let c = Vec3::new(0.0, size.y * 0.75, 0.0);
            self.bulb(c, 0.05);
            self.stand(c + Vec3::Y * 0.05, Vec3::new(0.0, size.y, 0.0), 0.004);
        }
        // Objects on the floor.
        for _ in 0..self.rng.int(1, max_objects.max(2)) {
            let r = self.rng.range(0.15, 0.6);
            let Some(p) = self.free_spot(usable, r) else { continue };
            centres.push(self.place_object(Vec3::new(p.x, 0.0, p.y), r, &forced, &mut placed, &mut moving));
        }
        self.forced_leftovers(&forced[placed.min(forced.len())..], usable, size, &mut centres);
        self.thin_structures(usable, half, size);
        self.motion_leftover(moving, size, &mut centres);
        // The camera on its spot, at any height, looking at something (or across the room).
        let position = Vec3::new(camera.x, self.rng.range(0.3, (size.y - 0.3).min(2.4)), camera.y);
        let target = if centres.is_empty() || self.rng.chance(0.15) {
            Vec3::new(-camera.x, self.rng.range(0.3, 0.8) * size.y, -camera.y)
        } else {
            *self.rng.pick(&centres)
        };
        let target = if target.distance(position) < 0.3 { position - Vec3::Z } else { target };
        let fov = self.rng.range(25.0, 75.0);
        self.b.camera(position, target, fov);
        self.lens_and_shutter(position, target);
    }
}

/// The directions along wall `wall` (0: -x, 1: +x, 2: -z, 3: +z) and out of it into the room.
fn wall_axes(wall: u32) -> (Vec3, Vec3) {
    match wall {
        0 => (Vec3::Z, Vec3::X),
        1 => (Vec3::Z, -Vec3::X),
        2 => (Vec3::X, Vec3::Z),
        _ => (Vec3::X, -Vec3::Z),
    }
}

#[cfg(test)]
mod tests {
    use super::super::{generate_family_scene, GeneratorFlags, SceneFamily};
    use glam::Vec3;

    /// Every emitter triangle of a lamp-lit scene faces into the room (its front is towards
    /// the room's centre side of its own plane, or it is a bulb).
    #[test]
    fn emitters_face_where_their_light_goes() {
        for seed in 0..60 {
            let (scene, _) = generate_family_scene(SceneFamily::LampLit, seed, &GeneratorFlags::default());
            let room = scene.meshes.iter().find(|m| m.name == "room").expect("a room");
            let (lo, hi) = room.bounds().unwrap();
            for m in &scene.meshes {
                let emits = m.material_ids.iter().any(|&id| scene.materials[id as usize].emission.max_element() > 0.0);
                if !emits || m.name == "bulb" {
                    continue;
                }
                for t in &m.indices {
                    let [p0, p1, p2] = t.map(|i| m.positions[i as usize]);
                    let n = (p1 - p0).cross(p2 - p0).normalize();
                    let c = (p0 + p1 + p2) / 3.0;
                    match m.name.as_str() {
                        "cove light" => assert!(n.y > 0.99, "seed {seed}: a cove light faces {n}"),
                        "wall washer" => {
                            // towards the nearest wall
                            let to_wall = if (c.x - lo.x).min(hi.x - c.x) < (c.z - lo.z).min(hi.z - c.z) {
                                Vec3::X * if c.x - lo.x < hi.x - c.x { -1.0 } else { 1.0 }
                            } else {
                                Vec3::Z * if c.z - lo.z < hi.z - c.z { -1.0 } else { 1.0 }
                            };
                            assert!(n.dot(to_wall) > 0.99, "seed {seed}: a washer faces {n}, its wall {to_wall}");
                        }
                        "light beyond" => {
                            let centre = (lo + hi) * 0.5;
                            assert!(n.dot(centre - c) > 0.0, "seed {seed}: the light beyond faces away");
                        }
                        other => panic!("seed {seed}: unexpected emitter {other}"),
                    }
                }
            }
        }
    }
}
