use dasr_nn::conv::*;
use std::time::Instant;
fn main() {
    let s = ConvShape { n: 6, cin: 32, cout: 32, h: 128, w: 128 };
    let x: Vec<f32> = (0..s.n * s.cin * s.h * s.w).map(|i| ((i * 7919) % 1000) as f32 / 1000.0 - 0.5).collect();
    let wt: Vec<f32> = (0..s.cout * s.cin * 9).map(|i| ((i * 31) % 100) as f32 / 1000.0 - 0.05).collect();
    let b = vec![0.01f32; s.cout];
    let mut y = vec![0.0f32; s.n * s.cout * s.h * s.w];
    for _ in 0..3 { conv3x3_forward(&x, s, &wt, Some(&b), Nonlinearity::Relu, &mut y, false); }
    let mut best = f64::MAX;
    for _ in 0..10 {
        let t = Instant::now();
        conv3x3_forward(&x, s, &wt, Some(&b), Nonlinearity::Relu, &mut y, false);
        best = best.min(t.elapsed().as_secs_f64());
    }
    println!("fwd {:.2} ms {:.1} GFLOP/s", best * 1e3, s.forward_flops() / best / 1e9);
    let dy = y.clone();
    let mut dx = vec![0.0f32; x.len()];
    let mut dw = vec![0.0f32; wt.len()];
    let mut db = vec![0.0f32; s.cout];
    let mut bestb = f64::MAX;
    for _ in 0..10 {
        let t = Instant::now();
        conv3x3_backward(&x, &y, &dy, s, &wt, Nonlinearity::Relu, Some(&mut dx), &mut dw, &mut db);
        bestb = bestb.min(t.elapsed().as_secs_f64());
    }
    println!("bwd {:.2} ms; fwd+bwd {:.2} ms", bestb * 1e3, (best + bestb) * 1e3);
}

#[allow(dead_code)]
fn unet_step() {}
