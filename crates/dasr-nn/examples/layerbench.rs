//! Per-layer conv timing of the paper U-Net (CPU time, tuning aid).
use dasr_nn::architecture::*;
use dasr_nn::conv::*;
use std::time::Instant;
#[path = "support/cpu_time.rs"]
mod cpu_time;
use cpu_time::cpu_ns;
fn main() {
    let size: usize = std::env::args().nth(1).map(|s| s.parse().unwrap()).unwrap_or(64);
    let ls = layers(11, 3, PAPER_WIDTHS);
    let lv = |i: usize| {
        if i < 10 {
            i / 2
        } else if i < 12 {
            5
        } else if i < 22 {
            4 - (i - 12) / 2
        } else {
            0
        }
    };
    let (mut tf, mut tb) = (0.0, 0.0);
    for (i, l) in ls.iter().enumerate() {
        let hw = size >> lv(i);
        let s = ConvShape { n: 6, cin: l.cin, cout: l.cout, h: hw, w: hw };
        let x = vec![0.5f32; s.n * s.cin * hw * hw];
        let w = vec![0.01f32; s.cout * s.cin * 9];
        let b = vec![0.0f32; s.cout];
        let mut y = vec![0.0f32; s.n * s.cout * hw * hw];
        conv3x3_forward(&x, s, &w, Some(&b), Nonlinearity::Relu, &mut y, false);
        let (c0, _t) = (cpu_ns(), Instant::now());
        for _ in 0..5 {
            conv3x3_forward(&x, s, &w, Some(&b), Nonlinearity::Relu, &mut y, false);
        }
        let f = (cpu_ns() - c0) as f64 / 5e6;
        let mut dx = vec![0.0f32; x.len()];
        let (mut dw, mut db) = (vec![0.0f32; w.len()], vec![0.0f32; b.len()]);
        let c0 = cpu_ns();
        for _ in 0..5 {
            conv3x3_backward(&x, &y, &y, s, &w, Nonlinearity::Relu, Some(&mut dx), &mut dw, &mut db);
        }
        let bt = (cpu_ns() - c0) as f64 / 5e6;
        tf += f;
        tb += bt;
        println!(
            "{:18} {:3}->{:3} {:3}x{:3}: fwd {:6.2} ms ({:5.1} GFLOP/s)  bwd {:6.2} ms ({:5.1})",
            l.name,
            l.cin,
            l.cout,
            hw,
            hw,
            f,
            s.forward_flops() / f / 1e6,
            bt,
            2.0 * s.forward_flops() / bt / 1e6
        );
    }
    println!("total fwd {tf:.1} ms bwd {tb:.1} ms (CPU time)");
}
