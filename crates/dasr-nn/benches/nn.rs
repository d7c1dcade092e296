//! Benchmarks of dasr-nn: GFLOP/s of the 3x3 conv, throughput of the other ops, ms per Adam
//! training step of the paper's U-Net (batch 6, 64x64 and 128x128), ms to infer one
//! 256x256 image with both networks, and the shipped pair through the taped ops against the
//! compiled networks at f32 and bf16 (`shipped_pair_256x256`). Run with
//! `CARGO_TARGET_DIR=/work/target-nn cargo bench -p dasr-nn --bench nn`.
//!
//! PyTorch on the same 2-core machine (measured 2026-12-13, when these ops were written): conv 32->32 on 6x32x128x128 13-15 ms
//! forward and 41-43 ms forward+backward; U-Net step 196 ms (64x64) and 622 ms (128x128);
//! inference of one 256x256 image 123 ms.
//!
//! The shipped pair (`inference_256x256/shipped pair`; the target is 120 ms on 2 threads):
//! since 2026-12-25 the sample-count kernel denoiser with five scales, 42.1 ms through the taped
//! ops, 36.6 ms compiled at f32 and 22.2 ms at bf16 (`shipped_pair_256x256`, criterion means,
//! one run on an idle AVX-512 BF16 machine; the four-scale `spp pair` 42.1 ms taped in the same
//! run). From 2026-12-17 (`runs/spp`, commit 6befbda) the sample-count kernel denoiser (12 inputs,
//! the count channel's assembly timed too), 104-107 ms in two runs with the other jobs stopped
//! (124 ms in a third, where the pair shipped before it, `v2 pair`, also read 124 ms against
//! 96 ms in another). The v2 pair (`runs/default`, shipped 2026-12-17 in commit 1d05e90) on the
//! same AVX2-only 2-vCPU EPYC: 108-110 ms (criterion means of two runs; upper bounds 117-120
//! ms), 136 ms with `DASR_NO_AVX2=1` (the im2col + gemm path). Earlier the same day, before the
//! logit blur, the remodulation and the denoiser's output ran in parallel, it measured 137 ms
//! (183 ms without AVX2). That
//! machine's timings drift by +-15 % within minutes, and its two threads scale the conv by
//! only about 1.6x (they seem to share one core's FMA units): compare within one run.

use std::time::Duration;

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion, Throughput};
use dasr_nn::architecture::*;
use dasr_nn::concat::concat_channels;
use dasr_nn::conv::*;
use dasr_nn::feature_map::{FeatureMap, Tensor4};
use dasr_nn::loss::denoising_loss;
use dasr_nn::networks::{Denoiser, SamplingMapNetwork};
use dasr_nn::pool::max_pool2x2;
use dasr_nn::preprocess::InputNormalisation;
use dasr_nn::unet::GradientFlow;
use dasr_nn::upsample::upsample2x;
use dfdx::prelude::*;

fn data(n: usize, seed: u32) -> Vec<f32> {
    (0..n)
        .map(|i| ((i as u32).wrapping_mul(2654435761).wrapping_add(seed) >> 8) as f32 / (1u32 << 24) as f32 - 0.5)
        .collect()
}

fn ops(c: &mut Criterion) {
    let s = ConvShape { n: 6, cin: 32, cout: 32, h: 128, w: 128 };
    let x = data(s.n * s.cin * s.h * s.w, 1);
    let w: Vec<f32> = data(s.cout * s.cin * 9, 2).iter().map(|v| v * 0.1).collect();
    let b = data(s.cout, 3);
    let mut y = vec![0.0f32; s.n * s.cout * s.h * s.w];
    let mut g = c.benchmark_group("ops");
    g.sample_size(20).warm_up_time(Duration::from_secs(1)).measurement_time(Duration::from_secs(4));
    g.throughput(Throughput::Elements(s.forward_flops() as u64));
    g.bench_function("conv3x3 32->32 6x128x128 forward (elements = FLOP)", |bch| {
        bch.iter(|| conv3x3_forward(&x, s, &w, Some(&b), Nonlinearity::Relu, &mut y, false))
    });
    let dy = data(y.len(), 4);
    let (mut dx, mut dw, mut db) = (vec![0.0; x.len()], vec![0.0; w.len()], vec![0.0; b.len()]);
    g.throughput(Throughput::Elements(3 * s.forward_flops() as u64));
    g.bench_function("conv3x3 32->32 6x128x128 forward+backward (elements = FLOP)", |bch| {
        bch.iter(|| {
            conv3x3_forward(&x, s, &w, Some(&b), Nonlinearity::Relu, &mut y, false);
            conv3x3_backward(&x, &y, &dy, s, &w, Nonlinearity::Relu, Some(&mut dx), &mut dw, &mut db);
        })
    });
    let bytes = (x.len() * 4) as u64;
    g.throughput(Throughput::Bytes(bytes));
    g.bench_function("max_pool2x2 6x32x128x128 (bytes read)", |bch| {
        bch.iter(|| max_pool2x2(FeatureMap::from_vec(x.clone(), [6, 32, 128, 128], NoneTape).unwrap()).unwrap())
    });
    g.bench_function("upsample2x 6x32x64x64 -> 128x128 (bytes written / 4)", |bch| {
        bch.iter(|| {
            upsample2x(FeatureMap::from_vec(x[..x.len() / 4].to_vec(), [6, 32, 64, 64], NoneTape).unwrap()).unwrap()
        })
    });
    let skip = FeatureMap::from_vec(x.clone(), [6, 32, 128, 128], NoneTape).unwrap();
    g.bench_function("concat 6x(32+32)x128x128 (bytes per input)", |bch| {
        bch.iter(|| {
            concat_channels(FeatureMap::from_vec(x.clone(), [6, 32, 128, 128], NoneTape).unwrap(), &skip).unwrap()
        })
    });
    g.finish();
}

fn bench_step<A: Architecture>(
    g: &mut criterion::BenchmarkGroup<'_, criterion::measurement::WallTime>,
    name: &str,
    size: usize,
) {
    let dev = Cpu::default();
    let mut net = Denoiser::<A>::new(&dev, 1, InputNormalisation::default()).unwrap();
    let mut opt = dfdx::optim::Adam::new(&net.unet, AdamConfig { lr: 1e-4, ..Default::default() });
    let x: Tensor4 =
        dev.tensor_from_vec(data(6 * 11 * size * size, 5).iter().map(|v| v + 0.5).collect(), (6, 11, size, size));
    let t: Tensor4 =
        dev.tensor_from_vec(data(6 * 3 * size * size, 6).iter().map(|v| v + 0.5).collect(), (6, 3, size, size));
    let mut grads = Some(net.unet.alloc_grads());
    g.bench_function(BenchmarkId::new(name, format!("{size}x{size}")), |bch| {
        bch.iter(|| {
            let gr = grads.take().unwrap();
            let y = net.forward_log(x.clone().traced(gr), GradientFlow::PARAMS).unwrap();
            let loss = denoising_loss(y, &t).unwrap();
            let mut gr = loss.backward();
            opt.update(&mut net.unet, &gr).unwrap();
            net.unet.zero_grads(&mut gr);
            grads = Some(gr);
        })
    });
}

/// One Adam step of a denoiser on a batch of 6: the paper's U-Net at 64² and 128², and the
/// default profile's networks (CPU widths, direct and kernel-predicting) at its 64² patches.
fn train_step(c: &mut Criterion) {
    let mut g = c.benchmark_group("train_step_batch6");
    g.sample_size(10).warm_up_time(Duration::from_secs(2)).measurement_time(Duration::from_secs(8));
    for size in [64usize, 128] {
        bench_step::<PaperDenoiser>(&mut g, "paper denoiser", size);
    }
    bench_step::<CpuDenoiser>(&mut g, "cpu denoiser", 64);
    bench_step::<CpuKernelDenoiser>(&mut g, "cpu kernel denoiser", 64);
    g.finish();
}

fn inference(c: &mut Criterion) {
    let dev = Cpu::default();
    let x: Tensor4 = dev.tensor_from_vec(data(11 * 256 * 256, 7).iter().map(|v| v + 0.5).collect(), (1, 11, 256, 256));
    let mut g = c.benchmark_group("inference_256x256");
    g.sample_size(10).warm_up_time(Duration::from_secs(1)).measurement_time(Duration::from_secs(5));
    let norm = InputNormalisation::default();
    let ps = SamplingMapNetwork::<PaperSamplingMap>::new(&dev, 1, norm.clone()).unwrap();
    let pd = Denoiser::<PaperDenoiser>::new(&dev, 2, norm.clone()).unwrap();
    let cs = SamplingMapNetwork::<CpuSamplingMap>::new(&dev, 3, norm.clone()).unwrap();
    let cd = Denoiser::<CpuDenoiser>::new(&dev, 4, norm.clone()).unwrap();
    let kd = Denoiser::<CpuKernelDenoiser>::new(&dev, 5, norm.clone()).unwrap();
    let sd = Denoiser::<CpuKernelSppDenoiser>::new(&dev, 6, norm.clone()).unwrap();
    // the shipped denoiser's architecture: the sample-count kernel denoiser with five scales
    let shipped = Denoiser::<CpuKernelSpp5Denoiser>::new(&dev, 7, norm).unwrap();
    let (x_host, counts) = (x.as_vec(), vec![4u32; 256 * 256]);
    g.bench_function("paper sampling-map network", |b| b.iter(|| ps.logits(x.clone(), GradientFlow::PARAMS).unwrap()));
    g.bench_function("paper denoiser", |b| b.iter(|| pd.denoise(&x).unwrap()));
    g.bench_function("cpu sampling-map network", |b| b.iter(|| cs.logits(x.clone(), GradientFlow::PARAMS).unwrap()));
    g.bench_function("cpu denoiser", |b| b.iter(|| cd.denoise(&x).unwrap()));
    g.bench_function("cpu kernel denoiser", |b| b.iter(|| kd.denoise(&x).unwrap()));
    // the pair shipped before the sample-count denoiser (`runs/default`, the v2 run)
    g.bench_function("v2 pair: cpu sampling map + cpu kernel denoiser", |b| {
        b.iter(|| {
            let logits = cs.logits(x.clone(), GradientFlow::PARAMS).unwrap();
            (logits, kd.denoise(&x).unwrap())
        })
    });
    // the shipped pair (the target: at most 120 ms on 2 threads), the sample-count
    // channel's assembly included
    g.bench_function("spp pair: cpu sampling map + sample-count kernel denoiser", |b| {
        b.iter(|| {
            let logits = cs.logits(x.clone(), GradientFlow::PARAMS).unwrap();
            let x12 = dasr_nn::sample_count::append_spp_channel(&x_host, 1, 256, 256, &counts).unwrap();
            (logits, sd.denoise(&dev.tensor_from_vec(x12, (1, 12, 256, 256))).unwrap())
        })
    });
    g.bench_function("shipped pair: cpu sampling map + five-scale sample-count kernel denoiser", |b| {
        b.iter(|| {
            let logits = cs.logits(x.clone(), GradientFlow::PARAMS).unwrap();
            let x12 = dasr_nn::sample_count::append_spp_channel(&x_host, 1, 256, 256, &counts).unwrap();
            (logits, shipped.denoise(&dev.tensor_from_vec(x12, (1, 12, 256, 256))).unwrap())
        })
    });
    g.finish();

    // The same pair three ways, in one run: through the taped training ops (the baseline),
    // compiled at f32 (the same values bit for bit) and compiled with bf16 convolutions
    // (f32 on a CPU without AVX-512 BF16). The ratios are the speed-up of compiling and of bf16.
    let mut g = c.benchmark_group("shipped_pair_256x256");
    g.sample_size(10).warm_up_time(Duration::from_secs(1)).measurement_time(Duration::from_secs(5));
    let x12 = dasr_nn::sample_count::append_spp_channel(&x_host, 1, 256, 256, &counts).unwrap();
    let t12: Tensor4 = dev.tensor_from_vec(x12.clone(), (1, 12, 256, 256));
    g.bench_function("taped ops (baseline)", |b| {
        b.iter(|| {
            let logits = cs.logits(x.clone(), GradientFlow::PARAMS).unwrap();
            (logits, shipped.forward_log(t12.clone(), GradientFlow::PARAMS).unwrap())
        })
    });
    for precision in [dasr_nn::Precision::Fp32, dasr_nn::Precision::Bf16] {
        let (m, d) = (cs.compile(precision).unwrap(), shipped.compile(precision).unwrap());
        let label = format!("compiled, {:?} (runs {:?})", precision, d.precision());
        g.bench_function(label, |b| {
            b.iter(|| {
                let logits = m.logits(&x_host, [1, 11, 256, 256]).unwrap();
                (logits, d.denoise(&x12, [1, 12, 256, 256], None).unwrap())
            })
        });
    }
    g.finish();

    // What filtering the emission apart costs, on a 960 x 540 tile (a quarter of 1920 x
    // 1080) with the compiled bf16 denoiser, four and five kernel scales: no pixel sees an
    // emitter (the filtering skipped), a ceiling lamp's 24 rows see one, every row does.
    // Measured 2026-12-24 (two runs, the other jobs paused): 141-149 / 148-151 / 153-172 ms
    // with four scales, 136-142 / 153-161 / 154-157 ms with five: the emission's filtering
    // is 5-15 % of a tile, and filtering only the rows that need it (tried) saved nothing
    // measurable; the fifth scale costs nothing measurable.
    let (w, h) = (960, 540);
    let mut g = c.benchmark_group("emission_filtered_apart_960x540");
    g.sample_size(10).warm_up_time(Duration::from_secs(1)).measurement_time(Duration::from_secs(8));
    let sd5 = Denoiser::<CpuKernelSpp5Denoiser>::new(&dev, 8, InputNormalisation::default()).unwrap();
    let x12: Vec<f32> = data(12 * w * h, 9).iter().map(|v| v + 0.5).collect();
    let compiled = [
        ("four scales", sd.clone().with_emission_apart(true).compile(dasr_nn::Precision::Bf16).unwrap()),
        ("five scales", sd5.with_emission_apart(true).compile(dasr_nn::Precision::Bf16).unwrap()),
    ];
    for (name, d) in compiled {
        for (label, rows) in [("none seen", 0..0), ("24 rows seen", 40..64), ("every row seen", 0..h)] {
            let e: Vec<f32> = (0..3 * w * h).map(|i| if rows.contains(&((i / w) % h)) { 4.0 } else { 0.0 }).collect();
            g.bench_function(format!("{name}, {label}"), |b| {
                b.iter(|| d.denoise(&x12, [1, 12, h, w], Some(&e)).unwrap())
            });
        }
    }
    g.finish();
}

fn setup() -> Criterion {
    dasr_nn::allocator::keep_freed_memory();
    Criterion::default()
}

criterion_group! { name = benches; config = setup(); targets = ops, train_step, inference }
criterion_main!(benches);
