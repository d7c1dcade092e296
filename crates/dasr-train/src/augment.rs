//! `Dihedral`: the eight flips and 90° rotations of a square patch, applied to every
//! buffer of a training input and its ground truth alike, and inverted for sampling maps
//! (a map drawn on the transformed patch is moved back before the simulator composes it).
//!
//! Normals need no rotation of their own: the normal buffer holds *world-space* normals
//! (see `dasr_render::buffers`), and a flipped or rotated image is the same world seen by
//! a mirrored or rolled camera, so every normal vector keeps its value and only moves
//! with its pixel. (Camera-space normals would have to be rotated with the image.)
//!
//! `ColourPermutation`: one of the six orders of the R, G and B channels, applied to the
//! colour and albedo buffers and the ground truth alike. The renderer treats the three
//! channels independently (every emission, reflectance and transmittance is per channel),
//! so a permuted render is a render of the same scene with every spectrum permuted: a
//! valid training input with other colours, which the stored views alone do not have.
//! (Path sampling decisions that mix channels, such as Russian roulette on luminance, are
//! unbiased whatever the colours, so the permuted input is still an unbiased estimate of
//! the permuted ground truth.)

use dasr_simulator::{PlanarImage, CHANNELS};

/// One of the eight symmetries of the square: transpose, then flip x, then flip y.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct Dihedral(pub u8);

impl Dihedral {
    /// The identity.
    pub const IDENTITY: Dihedral = Dihedral(0);

    /// All eight.
    pub fn all() -> impl Iterator<Item = Dihedral> {
        (0..8).map(Dihedral)
    }

    fn flip_x(self) -> bool {
        self.0 & 1 != 0
    }
    fn flip_y(self) -> bool {
        self.0 & 2 != 0
    }
    fn transpose(self) -> bool {
        self.0 & 4 != 0
    }

    /// For each output pixel of a `side x side` patch, the input pixel it shows.
    pub fn source_indices(self, side: usize) -> Vec<usize> {
        let mut out = Vec::with_capacity(side * side);
        for y in 0..side {
            for x in 0..side {
                let (mut u, mut v) = (x, y);
                if self.flip_x() {
                    u = side - 1 - u;
                }
                if self.flip_y() {
                    v = side - 1 - v;
                }
                if self.transpose() {
                    std::mem::swap(&mut u, &mut v);
                }
                out.push(v * side + u);
            }
        }
        out
    }

    /// Transforms a square planar image (any number of channels of `side * side`).
    pub fn apply_planes(self, data: &[f32], side: usize) -> Vec<f32> {
        if self == Self::IDENTITY {
            return data.to_vec();
        }
        let src = self.source_indices(side);
        let m = side * side;
        let mut out = vec![0.0; data.len()];
        for (o, i) in out.chunks_mut(m).zip(data.chunks(m)) {
            for (d, &s) in o.iter_mut().zip(&src) {
                *d = i[s];
            }
        }
        out
    }

    /// Transforms a square [`PlanarImage`].
    pub fn apply(self, img: &PlanarImage) -> PlanarImage {
        debug_assert_eq!(img.width, img.height);
        debug_assert_eq!(img.data.len(), CHANNELS * img.width as usize * img.height as usize);
        PlanarImage { width: img.width, height: img.height, data: self.apply_planes(&img.data, img.width as usize) }
    }

    /// Moves a per-pixel map drawn on the transformed patch back to the original layout:
    /// the inverse of [`Dihedral::apply_planes`] for one plane.
    pub fn invert_map(self, map: &[u32], side: usize) -> Vec<u32> {
        if self == Self::IDENTITY {
            return map.to_vec();
        }
        let src = self.source_indices(side);
        let mut out = vec![0; map.len()];
        for (o, &s) in src.iter().enumerate() {
            out[s] = map[o];
        }
        out
    }
}

/// One of the six orders of the colour channels: output channel `c` shows input channel
/// `order()[c]`, in the colour (0..3) and albedo (3..6) planes; the other planes are kept.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct ColourPermutation(pub u8);

impl ColourPermutation {
    /// R, G, B.
    pub const IDENTITY: ColourPermutation = ColourPermutation(0);

    const ORDERS: [[usize; 3]; 6] = [[0, 1, 2], [0, 2, 1], [1, 0, 2], [1, 2, 0], [2, 0, 1], [2, 1, 0]];

    /// All six.
    pub fn all() -> impl Iterator<Item = ColourPermutation> {
        (0..6).map(ColourPermutation)
    }

    /// A permutation drawn from a 64-bit seed (a patch's own seed, so that drawing it
    /// takes nothing from the step's random stream).
    pub fn from_seed(seed: u64) -> ColourPermutation {
        let mut h = seed ^ 0xD6E8_FEB8_6659_FD93;
        h = (h ^ (h >> 32)).wrapping_mul(0xD6E8_FEB8_6659_FD93);
        h ^= h >> 32;
        ColourPermutation((h % 6) as u8)
    }

    /// For each output channel, the input channel it shows.
    pub fn order(self) -> [usize; 3] {
        Self::ORDERS[self.0 as usize % 6]
    }

    /// Permutes, in place, the RGB triples of planes `0..3` and `3..6` of a planar image of
    /// `planes` planes of `pixels` each (the reference's 3 planes: only the first triple).
    pub fn apply_planes(self, data: &mut [f32], pixels: usize) {
        if self == Self::IDENTITY {
            return;
        }
        let order = self.order();
        let planes = data.len() / pixels.max(1);
        for base in [0, 3] {
            if base + 3 > planes {
                break;
            }
            let block = &mut data[base * pixels..(base + 3) * pixels];
            let original = block.to_vec();
            for (c, &from) in order.iter().enumerate() {
                block[c * pixels..(c + 1) * pixels].copy_from_slice(&original[from * pixels..(from + 1) * pixels]);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    #[test]
    fn the_eight_are_distinct_permutations() {
        let side = 5;
        let mut seen = std::collections::HashSet::new();
        for d in Dihedral::all() {
            let s = d.source_indices(side);
            let mut sorted = s.clone();
            sorted.sort();
            assert_eq!(sorted, (0..side * side).collect::<Vec<_>>(), "{d:?} is a permutation");
            assert!(seen.insert(s), "{d:?} repeats another");
        }
        // flip x moves pixel (0, 0) to (side - 1, 0)
        let img: Vec<f32> = (0..side * side).map(|i| i as f32).collect();
        assert_eq!(Dihedral(1).apply_planes(&img, side)[side - 1], 0.0);
        // transpose moves (x, y) to (y, x)
        assert_eq!(Dihedral(4).apply_planes(&img, side)[2 * side + 1], img[side + 2]);
    }

    proptest! {
        #[test]
        fn map_inversion_undoes_the_transform(d in 0u8..8, side in 1usize..9, seed in any::<u64>()) {
            let d = Dihedral(d);
            let map: Vec<u32> = (0..side * side).map(|i| (seed.rotate_left(i as u32 % 64) % 97) as u32).collect();
            let as_f: Vec<f32> = map.iter().map(|&v| v as f32).collect();
            let moved: Vec<u32> = d.apply_planes(&as_f, side).iter().map(|&v| v as u32).collect();
            prop_assert_eq!(d.invert_map(&moved, side), map);
        }
    }

    #[test]
    fn colour_permutations_move_colour_and_albedo_only() {
        let pixels = 4;
        let img: Vec<f32> = (0..CHANNELS * pixels).map(|i| i as f32).collect();
        let mut orders = std::collections::HashSet::new();
        for p in ColourPermutation::all() {
            let order = p.order();
            assert!(orders.insert(order), "{p:?} repeats another order");
            let mut out = img.clone();
            p.apply_planes(&mut out, pixels);
            for c in 0..CHANNELS {
                let from = if c < 6 { (c / 3) * 3 + order[c % 3] } else { c };
                assert_eq!(
                    out[c * pixels..(c + 1) * pixels],
                    img[from * pixels..(from + 1) * pixels],
                    "{p:?} plane {c}"
                );
            }
            // a 3-plane reference takes the colour's order
            let mut reference = img[..3 * pixels].to_vec();
            p.apply_planes(&mut reference, pixels);
            assert_eq!(reference, out[..3 * pixels]);
        }
        assert_eq!(orders.len(), 6);
    }

    #[test]
    fn colour_permutations_from_seeds_cover_all_six_evenly() {
        let mut counts = [0u32; 6];
        for seed in 0..6000u64 {
            counts[ColourPermutation::from_seed(seed.wrapping_mul(0x9E37_79B9_7F4A_7C15)).0 as usize] += 1;
        }
        // 1000 expected each; 5 standard deviations is about 150
        assert!(counts.iter().all(|&c| (850..=1150).contains(&c)), "{counts:?}");
    }
}
