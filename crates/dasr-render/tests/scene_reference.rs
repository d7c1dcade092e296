//! The Cornell box against an independent renderer: Mitsuba 3's own
//! `mi.cornell_box()` rendered at 64 x 64 with 1024 spp, max depth 5 and a
//! box filter (scenes/reference/mitsuba3_cornell_box.py) gave the image mean
//! and 4 x 4 block means below. dasr's `showcase::cornell_box()` must
//! reproduce them: this checks the scene definition (geometry, orientation,
//! materials, light, camera) and the renderer together.

use dasr_render::render::{PreparedScene, RenderSettings, Renderer};
use dasr_render::showcase::cornell_box;
use glam::Vec3;

/// Mitsuba 3.9.1 (scalar_rgb) image mean.
const MITSUBA_MEAN: [f32; 3] = [0.227182, 0.138714, 0.059552];

/// Mitsuba's 4 x 4 block means, rows from the top of the image.
const MITSUBA_BLOCKS: [[[f32; 3]; 4]; 4] = [
    [[0.10075, 0.01815, 0.00725], [0.99711, 0.70291, 0.33432], [0.96917, 0.70416, 0.33263], [0.04392, 0.03841, 0.00749]],
    [[0.17772, 0.01885, 0.00845], [0.26840, 0.12804, 0.05526], [0.27210, 0.15406, 0.06319], [0.05031, 0.07967, 0.01112]],
    [[0.10343, 0.01027, 0.00459], [0.10372, 0.04260, 0.01736], [0.17379, 0.10002, 0.04049], [0.03945, 0.06118, 0.00867]],
    [[0.10276, 0.03238, 0.01438], [0.15649, 0.07260, 0.03208], [0.02767, 0.01167, 0.00461], [0.04813, 0.04443, 0.01095]],
];

#[test]
fn cornell_box_matches_mitsuba3() {
    // 32 x 32 at 1024 spp: 1M paths. Measured over 8 seeds at a quarter of
    // that, the image mean's relative standard deviation is 0.7 %, so 0.35 %
    // here and a block's about 1.4 %; the tolerances (1.5 % and 8 % + 0.003)
    // are over 4 sigma. Mitsuba's own noise is 2x smaller still.
    let (size, spp) = (32u32, 1024u32);
    let scene = cornell_box();
    let prepared = PreparedScene::new(&scene).unwrap();
    let settings = RenderSettings::new(size, size).max_depth(5).seed(7);
    let buffers = Renderer::new(&prepared, settings).render_uniform(spp).unwrap();
    assert_eq!(buffers.invalid_samples, 0);
    let pixels = buffers.mean_color();
    let mean = pixels.iter().copied().sum::<Vec3>() / pixels.len() as f32;
    let reference = Vec3::from(MITSUBA_MEAN);
    let rel = (mean - reference).abs() / reference;
    assert!(rel.max_element() < 0.015, "image mean {mean} vs Mitsuba {reference} (relative {rel})");
    let b = (size / 4) as usize;
    for (r, row) in MITSUBA_BLOCKS.iter().enumerate() {
        for (c, &block) in row.iter().enumerate() {
            let mut sum = Vec3::ZERO;
            for y in r * b..(r + 1) * b {
                for x in c * b..(c + 1) * b {
                    sum += pixels[y * size as usize + x];
                }
            }
            let ours = sum / (b * b) as f32;
            let theirs = Vec3::from(block);
            let err = (ours - theirs).abs() - (theirs * 0.08 + Vec3::splat(0.003));
            assert!(err.max_element() < 0.0, "block ({r}, {c}): {ours} vs Mitsuba {theirs}");
        }
    }
}
