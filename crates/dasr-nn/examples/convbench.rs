//! Tuning harness: per-op CPU time (immune to other processes' load when single-threaded).
use dasr_nn::conv::*;
use std::time::Instant;

#[path = "support/cpu_time.rs"]
mod cpu_time;
use cpu_time::cpu_ns;

fn main() {
    let s = ConvShape { n: 6, cin: 32, cout: 32, h: 128, w: 128 };
    let x: Vec<f32> = (0..s.n * s.cin * s.h * s.w).map(|i| ((i * 7919) % 1000) as f32 / 1000.0 - 0.5).collect();
    let wt: Vec<f32> = (0..s.cout * s.cin * 9).map(|i| ((i * 31) % 100) as f32 / 1000.0 - 0.05).collect();
    let b = vec![0.01f32; s.cout];
    let mut y = vec![0.0f32; s.n * s.cout * s.h * s.w];
    for _ in 0..3 {
        conv3x3_forward(&x, s, &wt, Some(&b), Nonlinearity::Relu, &mut y, false);
    }
    let (mut best, mut bestc) = (f64::MAX, f64::MAX);
    for _ in 0..10 {
        let (t, c) = (Instant::now(), cpu_ns());
        conv3x3_forward(&x, s, &wt, Some(&b), Nonlinearity::Relu, &mut y, false);
        best = best.min(t.elapsed().as_secs_f64());
        bestc = bestc.min((cpu_ns() - c) as f64 * 1e-9);
    }
    println!(
        "fwd wall {:.2} ms ({:.1} GFLOP/s), cpu {:.2} ms",
        best * 1e3,
        s.forward_flops() / best / 1e9,
        bestc * 1e3
    );
    let dy = y.clone();
    let mut dx = vec![0.0f32; x.len()];
    let mut dw = vec![0.0f32; wt.len()];
    let mut db = vec![0.0f32; s.cout];
    let (mut bestb, mut bestbc) = (f64::MAX, f64::MAX);
    for _ in 0..10 {
        let (t, c) = (Instant::now(), cpu_ns());
        conv3x3_backward(&x, &y, &dy, s, &wt, Nonlinearity::Relu, Some(&mut dx), &mut dw, &mut db);
        bestb = bestb.min(t.elapsed().as_secs_f64());
        bestbc = bestbc.min((cpu_ns() - c) as f64 * 1e-9);
    }
    println!("bwd wall {:.2} ms, cpu {:.2} ms; fwd+bwd wall {:.2} ms", bestb * 1e3, bestbc * 1e3, (best + bestb) * 1e3);
}
