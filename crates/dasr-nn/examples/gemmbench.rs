use std::time::Instant;
fn cpu_ns() -> u64 {
    std::fs::read_to_string("/proc/thread-self/schedstat").unwrap().split_whitespace().next().unwrap().parse().unwrap()
}
fn main() {
    for &(m, n, k) in &[
        (96usize, 32usize, 288usize),
        (112usize, 32usize, 288usize),
        (128usize, 32usize, 288usize),
        (144usize, 32usize, 288usize),
        (160usize, 32usize, 288usize),
        (192usize, 32usize, 288usize),
        (256usize, 32usize, 288usize),
        (384usize, 32usize, 288usize),
        (128usize, 32usize, 99usize),
        (256usize, 32usize, 99usize),
        (64usize, 101usize, 909usize),
        (128usize, 101usize, 909usize),
        (256usize, 101usize, 909usize),
        (128usize, 32usize, 675usize),
        (256usize, 32usize, 675usize),
        (128usize, 3usize, 288usize),
        (256usize, 3usize, 288usize),
        (32usize, 288usize, 128usize),
        (32usize, 288usize, 256usize),
        (32usize, 288usize, 512usize),
        (32usize, 288usize, 1024usize),
    ] {
        let a = vec![0.5f32; m * k];
        let b = vec![0.25f32; k * n];
        let mut c = vec![0.0f32; m * n];
        let reps = (2e9 / (2.0 * (m * n * k) as f64)) as usize;
        let t = Instant::now();
        let c0 = cpu_ns();
        for _ in 0..reps {
            unsafe {
                gemm::gemm(
                    m,
                    n,
                    k,
                    c.as_mut_ptr(),
                    m as isize,
                    1,
                    true,
                    a.as_ptr(),
                    m as isize,
                    1,
                    b.as_ptr(),
                    k as isize,
                    1,
                    1.0,
                    1.0,
                    false,
                    false,
                    false,
                    gemm::Parallelism::None,
                );
            }
        }
        let _ = t.elapsed().as_secs_f64();
        let e = (cpu_ns() - c0) as f64 * 1e-9;
        println!("m={m} n={n} k={k}: {:.1} GFLOP/s (1 thread)", 2.0 * (m * n * k * reps) as f64 / e / 1e9);
    }
}
