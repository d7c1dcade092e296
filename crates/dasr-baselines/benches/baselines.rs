//! Each baseline map at 256x256 and at 1 megapixel (`cargo bench -p
//! dasr-baselines`); the cross-bilateral filter is the cost to watch, so it
//! is also timed alone, against a plain copy of the colour buffer.

use criterion::{black_box, criterion_group, criterion_main, Criterion, Throughput};
use dasr_baselines::*;
use dasr_render::RenderBuffers;
use glam::Vec3;

fn noisy_render(w: u32, h: u32) -> RenderBuffers {
    let mut b = RenderBuffers::new(w, h);
    let mut state = 0x1234_5678u32;
    let mut rnd = || {
        state ^= state << 13;
        state ^= state >> 17;
        state ^= state << 5;
        state as f32 / u32::MAX as f32
    };
    for i in 0..b.len() {
        let x = (i as u32 % w) as f32 / w as f32;
        let c = Vec3::new(rnd(), rnd(), rnd()) * (0.2 + x);
        b.spp[i] = 1;
        b.color_sum[i] = c;
        b.color_sq_sum[i] = c * c;
        b.albedo_sum[i] = Vec3::splat(if x < 0.5 { 0.2 } else { 0.8 });
        b.normal_sum[i] = Vec3::Z;
        b.depth_sum[i] = 1.0 + x;
    }
    b
}

fn bench(c: &mut Criterion) {
    for (w, h) in [(256u32, 256u32), (1024, 1024)] {
        let input = InitialRender::from_buffers(&noisy_render(w, h)).unwrap();
        let mut g = c.benchmark_group(format!("baselines_{w}x{h}"));
        g.throughput(Throughput::Elements((w * h) as u64));
        g.sample_size(10);
        g.bench_function("copy_colour", |b| b.iter(|| black_box(input.color.clone())));
        for s in [
            SamplingStrategy::Uniform,
            SamplingStrategy::Variance(VarianceConfig::default()),
            SamplingStrategy::Sure(SureConfig::default()),
        ] {
            g.bench_function(format!("{}_map", s.name()), |b| {
                b.iter(|| black_box(s.map(&input, 3, Some(63)).unwrap()))
            });
        }
        let guide = Guide::new(w, h, &input.albedo, &input.normal, &input.depth, &BilateralParams::spatial(0.0));
        let vals: Vec<[f32; 3]> = input.color.iter().map(|c| c.to_array()).collect();
        for sigma in [1.0f32, 2.0, 4.0] {
            g.bench_function(format!("cross_bilateral_rgb_sigma{sigma}"), |b| {
                b.iter(|| black_box(cross_bilateral(&vals, &guide, sigma)))
            });
        }
        g.finish();
    }
}

criterion_group! {
    name = benches;
    config = Criterion::default().measurement_time(std::time::Duration::from_secs(3)).warm_up_time(std::time::Duration::from_secs(1));
    targets = bench
}
criterion_main!(benches);
