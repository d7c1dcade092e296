use std::time::Instant;
fn main() {
    for &(m, n, k) in &[(227usize, 32usize, 288usize), (512, 32, 288), (2048, 32, 288), (128, 32, 288), (512, 64, 576), (32, 288, 227), (32, 288, 2048)] {
        let a = vec![0.5f32; m * k];
        let b = vec![0.25f32; k * n];
        let mut c = vec![0.0f32; m * n];
        let reps = (2e9 / (2.0 * (m * n * k) as f64)) as usize;
        let t = Instant::now();
        for _ in 0..reps {
            unsafe {
                gemm::gemm(m, n, k, c.as_mut_ptr(), m as isize, 1, true, a.as_ptr(), m as isize, 1, b.as_ptr(), k as isize, 1, 1.0, 1.0, false, false, false, gemm::Parallelism::None);
            }
        }
        let e = t.elapsed().as_secs_f64();
        println!("m={m} n={n} k={k}: {:.1} GFLOP/s (1 thread)", 2.0 * (m * n * k * reps) as f64 / e / 1e9);
    }
}
