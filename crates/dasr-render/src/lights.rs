//! Lights for next-event estimation: emissive triangles gathered from the
//! scene's materials (world space, per instance) and the environment, picked
//! in proportion to their power from one alias table.
//!
//! - A triangle light is uniform over its area and emits only from its front
//!   face (the side of `(v1 - v0) × (v2 - v0)`), like the integrator's
//!   emission. Its solid-angle pdf is `pmf · d² / (cos θ_l · area)`.
//! - The environment's selection weight is its average radiance times the
//!   area of a disk covering the scene (`π R²`), the power it delivers into
//!   the scene's bounding sphere; its directional pdf comes from
//!   [`Environment::pdf`].
//! - **Moving emitters** are not sampled by next-event estimation (their
//!   position depends on the ray's time, which the light table does not
//!   know). They stay unbiased: BSDF-sampled rays that hit them count their
//!   emission with MIS weight 1, because their light-sampling pdf is zero.
//!
//! A scene with no emitters and no environment has an empty sampler and
//! renders black (documented behaviour, not an error).

use glam::{Vec2, Vec3};

use crate::environment::Environment;

/// Luminance of linear Rec.709 RGB.
#[inline]
pub fn luminance(c: Vec3) -> f32 {
    0.2126 * c.x + 0.7152 * c.y + 0.0722 * c.z
}

/// One emissive triangle in world space (at shutter time 0 for the static
/// instances it comes from).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TriangleLight {
    /// First vertex.
    pub p0: Vec3,
    /// `p1 - p0`.
    pub e1: Vec3,
    /// `p2 - p0`.
    pub e2: Vec3,
    /// Unit normal of the emitting (front) side.
    pub n: Vec3,
    /// Area.
    pub area: f32,
    /// Emitted radiance.
    pub radiance: Vec3,
}

impl TriangleLight {
    /// A light from three world-space vertices; `None` if it is degenerate
    /// or emits nothing.
    pub fn new(p: [Vec3; 3], radiance: Vec3) -> Option<TriangleLight> {
        let e1 = p[1] - p[0];
        let e2 = p[2] - p[0];
        let c = e1.cross(e2);
        let area = 0.5 * c.length();
        let emits = area > 0.0 && area.is_finite() && luminance(radiance) > 0.0 && radiance.is_finite();
        if !emits {
            return None;
        }
        Some(TriangleLight { p0: p[0], e1, e2, n: c / (2.0 * area), area, radiance })
    }

    /// Power up to a constant factor (π): radiance luminance times area.
    pub fn power(&self) -> f32 {
        luminance(self.radiance) * self.area
    }
}

/// A light sample as seen from a shading point.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LightSample {
    /// Unit direction from the shading point towards the light.
    pub wi: Vec3,
    /// Distance to the sampled point (infinite for the environment).
    pub dist: f32,
    /// Radiance arriving along `-wi`.
    pub radiance: Vec3,
    /// Solid-angle pdf including the probability of choosing this light.
    pub pdf: f32,
}

/// One alias-table entry: everything a draw touches, in one place.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
struct AliasEntry {
    prob: f32,
    alias: u32,
    pmf: f32,
}

/// Walker's alias table: O(1) sampling of a discrete distribution.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct AliasTable {
    entries: Vec<AliasEntry>,
}

impl AliasTable {
    /// A table for non-negative `weights` (need not be normalised). Empty or
    /// all-zero weights give an empty table.
    pub fn new(weights: &[f32]) -> AliasTable {
        let n = weights.len();
        let total: f64 = weights.iter().map(|&w| if w.is_finite() && w > 0.0 { w as f64 } else { 0.0 }).sum();
        if n == 0 || total <= 0.0 {
            return AliasTable::default();
        }
        let pmf: Vec<f32> =
            weights.iter().map(|&w| if w.is_finite() && w > 0.0 { (w as f64 / total) as f32 } else { 0.0 }).collect();
        let mut scaled: Vec<f64> =
            weights.iter().map(|&w| if w.is_finite() && w > 0.0 { w as f64 / total * n as f64 } else { 0.0 }).collect();
        let mut prob = vec![1.0f32; n];
        let mut alias: Vec<u32> = (0..n as u32).collect();
        let (mut small, mut large): (Vec<usize>, Vec<usize>) = (0..n).partition(|&i| scaled[i] < 1.0);
        while let (Some(s), Some(&l)) = (small.pop(), large.last()) {
            prob[s] = scaled[s] as f32;
            alias[s] = l as u32;
            scaled[l] -= 1.0 - scaled[s];
            if scaled[l] < 1.0 {
                large.pop();
                small.push(l);
            }
        }
        // Leftovers (rounding) keep probability 1 of choosing themselves.
        let entries = (0..n).map(|i| AliasEntry { prob: prob[i], alias: alias[i], pmf: pmf[i] }).collect();
        AliasTable { entries }
    }

    /// Number of entries.
    pub fn len(&self) -> usize {
        self.entries.len()
    }

    /// True when there is nothing to sample.
    pub fn is_empty(&self) -> bool {
        self.entries.is_empty()
    }

    /// Probability of entry `i`.
    #[inline]
    pub fn pmf(&self, i: usize) -> f32 {
        self.entries[i].pmf
    }

    /// Draws an entry from `u` in [0, 1): `(index, probability)`.
    #[inline]
    pub fn sample_with_pmf(&self, u: f32) -> (usize, f32) {
        let n = self.entries.len();
        let x = u * n as f32;
        let i = (x as usize).min(n - 1);
        let e = self.entries[i];
        // Both candidates loaded, then a select: the comparison is a coin
        // flip for uneven weights.
        let a = e.alias as usize;
        let alias_pmf = self.entries[a].pmf;
        if x - (i as f32) < e.prob {
            (i, e.pmf)
        } else {
            (a, alias_pmf)
        }
    }

    /// Draws an entry from `u` in [0, 1).
    #[inline]
    pub fn sample(&self, u: f32) -> usize {
        self.sample_with_pmf(u).0
    }
}

/// Picks a light by power and samples a direction to it.
#[derive(Clone, Debug, Default)]
pub struct LightSampler {
    triangles: Vec<TriangleLight>,
    /// Entries `0..triangles.len()` are triangles, the last (if any) the environment.
    table: AliasTable,
    environment: Option<Environment>,
    env_index: Option<usize>,
}

impl LightSampler {
    /// Builds the sampler from triangle lights and an optional environment;
    /// `scene_radius` is the radius of a sphere bounding the geometry.
    pub fn new(triangles: Vec<TriangleLight>, environment: Option<&Environment>, scene_radius: f32) -> LightSampler {
        let mut weights: Vec<f32> = triangles.iter().map(TriangleLight::power).collect();
        let mut env_index = None;
        let environment = environment.filter(|e| luminance(e.average_radiance()) > 0.0).cloned();
        if let Some(env) = &environment {
            let r = if scene_radius.is_finite() && scene_radius > 0.0 { scene_radius } else { 1.0 };
            env_index = Some(weights.len());
            weights.push(luminance(env.average_radiance()) * std::f32::consts::PI * r * r);
        }
        let table = AliasTable::new(&weights);
        LightSampler { triangles, table, environment, env_index }
    }

    /// True when there is nothing to sample (no emitters, no environment).
    pub fn is_empty(&self) -> bool {
        self.table.is_empty()
    }

    /// The triangle lights, in light-index order.
    pub fn triangles(&self) -> &[TriangleLight] {
        &self.triangles
    }

    /// Probability of choosing the environment.
    #[inline]
    pub fn environment_pmf(&self) -> f32 {
        self.env_index.map_or(0.0, |i| self.table.pmf(i))
    }

    /// Samples a light as seen from `p`: `u_select` picks the light, `u` the
    /// point on it. `None` when the sample carries no light (a triangle seen
    /// from behind, a zero pdf).
    #[inline(always)]
    pub fn sample(&self, p: Vec3, u_select: f32, u: Vec2) -> Option<LightSample> {
        if self.table.is_empty() {
            return None;
        }
        let (i, pmf) = self.table.sample_with_pmf(u_select);
        if Some(i) == self.env_index {
            let env = self.environment.as_ref()?;
            let (wi, radiance, pdf) = env.sample(u);
            let pdf = pdf * pmf;
            let valid = pdf > 0.0 && pdf.is_finite();
            if !valid {
                return None;
            }
            return Some(LightSample { wi, dist: f32::INFINITY, radiance, pdf });
        }
        let light = &self.triangles[i];
        let su = u.x.sqrt();
        let (b1, b2) = (1.0 - su, u.y * su);
        let q = light.p0 + light.e1 * b1 + light.e2 * b2;
        let d = q - p;
        let dist2 = d.length_squared();
        // One square root and one division for direction, distance and pdf.
        let inv_dist = dist2.sqrt().recip();
        if !inv_dist.is_finite() {
            return None;
        }
        let wi = d * inv_dist;
        let dist = dist2 * inv_dist;
        let cos_l = -light.n.dot(wi);
        if cos_l <= 0.0 {
            return None;
        }
        let pdf = pmf * dist2 / (cos_l * light.area);
        if !pdf.is_finite() {
            return None;
        }
        Some(LightSample { wi, dist, radiance: light.radiance, pdf })
    }

    /// Solid-angle pdf that [`LightSampler::sample`] from `p` produces the
    /// point `q` on triangle light `index` in direction `wi` (unit).
    #[inline]
    pub fn triangle_pdf(&self, index: u32, p: Vec3, q: Vec3, wi: Vec3) -> f32 {
        let Some(light) = self.triangles.get(index as usize) else { return 0.0 };
        let cos_l = -light.n.dot(wi);
        if cos_l <= 0.0 {
            return 0.0;
        }
        self.table.pmf(index as usize) * (q - p).length_squared() / (cos_l * light.area)
    }

    /// Solid-angle pdf of sampling direction `wi` towards the environment.
    #[inline]
    pub fn environment_pdf(&self, wi: Vec3) -> f32 {
        match (&self.environment, self.env_index) {
            (Some(env), Some(i)) => self.table.pmf(i) * env.pdf(wi),
            _ => 0.0,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sampler::SampleStream;

    #[test]
    fn alias_table_matches_weights() {
        let w = [1.0f32, 0.0, 3.0, 6.0];
        let t = AliasTable::new(&w);
        let n = 200_000;
        let mut counts = [0usize; 4];
        let mut s = SampleStream::new(1, 0, 0);
        for _ in 0..n {
            counts[t.sample(s.next_f32())] += 1;
        }
        for i in 0..4 {
            let p = w[i] as f64 / 10.0;
            assert!((t.pmf(i) as f64 - p).abs() < 1e-6);
            let sigma = (p * (1.0 - p) / n as f64).sqrt();
            let f = counts[i] as f64 / n as f64;
            assert!((f - p).abs() <= 5.0 * sigma + 1e-9, "entry {i}: {f} vs {p}");
        }
        assert!(AliasTable::new(&[0.0, 0.0]).is_empty());
        assert!(AliasTable::new(&[]).is_empty());
    }

    #[test]
    fn triangle_sampling_estimates_solid_angle() {
        // Integral of 1 over the solid angle of a light = E[1/pdf]; compare
        // with the pdf returned for the same point (consistency) and the
        // analytic solid angle of a small distant square (two triangles).
        let a = 0.1f32;
        let z = 2.0f32;
        let quad = [Vec3::new(-a, -a, z), Vec3::new(a, -a, z), Vec3::new(a, a, z), Vec3::new(-a, a, z)];
        // Front faces point towards -z (towards the origin).
        let t0 = TriangleLight::new([quad[0], quad[2], quad[1]], Vec3::ONE).unwrap();
        let t1 = TriangleLight::new([quad[0], quad[3], quad[2]], Vec3::ONE).unwrap();
        assert!(t0.n.z < 0.0);
        let ls = LightSampler::new(vec![t0, t1], None, 3.0);
        let mut s = SampleStream::new(2, 0, 0);
        let n = 50_000;
        let mut sum = 0.0f64;
        for _ in 0..n {
            let u = s.next_f32();
            let smp = ls.sample(Vec3::ZERO, u, s.next_2d()).unwrap();
            let idx = if ls.table.sample(u) == 0 { 0 } else { 1 };
            let q = smp.wi * smp.dist;
            let pdf2 = ls.triangle_pdf(idx, Vec3::ZERO, q, smp.wi);
            assert!((pdf2 - smp.pdf).abs() <= 1e-3 * smp.pdf);
            sum += 1.0 / smp.pdf as f64;
        }
        // Solid angle of a square of side 2a at distance z (exact formula).
        let exact = 4.0 * ((a * a) as f64 / (z as f64 * ((2.0 * a * a + z * z) as f64).sqrt())).asin();
        let est = sum / n as f64;
        assert!((est - exact).abs() < 0.01 * exact, "{est} vs {exact}");
        // Seen from behind: no light.
        assert!(ls.sample(Vec3::new(0.0, 0.0, 4.0), 0.3, Vec2::splat(0.5)).is_none());
    }

    #[test]
    fn degenerate_or_dark_triangles_are_not_lights() {
        assert!(TriangleLight::new([Vec3::ZERO, Vec3::X, Vec3::X * 2.0], Vec3::ONE).is_none());
        assert!(TriangleLight::new([Vec3::ZERO, Vec3::X, Vec3::Y], Vec3::ZERO).is_none());
        assert!(LightSampler::new(vec![], None, 1.0).is_empty());
    }
}
