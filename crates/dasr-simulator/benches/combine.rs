//! The combiner against a plain copy of the same data, in megapixels per
//! second (`cargo bench -p dasr-simulator`). The combiner must never be the
//! bottleneck of a training step.

use criterion::{black_box, criterion_group, criterion_main, Criterion, Throughput};
use dasr_simulator::{compose_binary, PlanarImage, Region};

fn levels(w: u32, h: u32, n: usize) -> Vec<PlanarImage> {
    (0..n)
        .map(|i| {
            let mut img = PlanarImage::zeros(w, h);
            for (k, v) in img.data.iter_mut().enumerate() {
                *v = ((k * 31 + i * 7) % 97) as f32 * 0.01;
            }
            img
        })
        .collect()
}

fn bench(c: &mut Criterion) {
    for (w, h) in [(256u32, 256u32), (1024, 1024)] {
        let imgs = levels(w, h, 6);
        let refs: Vec<&PlanarImage> = imgs.iter().collect();
        let m = (w * h) as usize;
        let counts: Vec<u32> = (0..m).map(|i| ((i * 2654435761) % 64) as u32).collect();
        let mut g = c.benchmark_group(format!("combine_{w}x{h}"));
        g.throughput(Throughput::Elements(m as u64));
        g.bench_function("copy_one_image", |b| b.iter(|| black_box(imgs[0].clone())));
        g.bench_function("compose_6_levels", |b| {
            b.iter(|| black_box(compose_binary(&refs, Region::full(w, h), black_box(&counts)).unwrap()))
        });
        let patch = Region { x: 64, y: 64, width: 128, height: 128 };
        let pc: Vec<u32> = counts[..patch.len()].to_vec();
        g.bench_function("compose_6_levels_128_patch", |b| {
            b.iter(|| black_box(compose_binary(&refs, patch, black_box(&pc)).unwrap()))
        });
        g.finish();
    }
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(20).measurement_time(std::time::Duration::from_secs(3)).warm_up_time(std::time::Duration::from_secs(1));
    targets = bench
}
criterion_main!(benches);
