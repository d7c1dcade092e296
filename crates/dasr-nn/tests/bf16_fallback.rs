//! A CPU without AVX-512 BF16 (forced here with `DASR_NO_BF16`, read once per process, so
//! this file holds one test) runs bf16 requests on the f32 path: the same values bit for bit.

use dasr_nn::{CpuKernelSppDenoiser, CpuSamplingMap, Denoiser, InputNormalisation, Precision, SamplingMapNetwork};
use dfdx::prelude::*;

#[test]
fn without_avx512_bf16_a_bf16_request_runs_the_f32_path() {
    std::env::set_var("DASR_NO_BF16", "1");
    let dev = Cpu::default();
    let d = Denoiser::<CpuKernelSppDenoiser>::new(&dev, 3, InputNormalisation::default()).unwrap();
    let m = SamplingMapNetwork::<CpuSamplingMap>::new(&dev, 4, InputNormalisation::default()).unwrap();
    let (h, w) = (24, 40);
    let x: Vec<f32> = (0..12 * h * w).map(|i| ((i * 7919) % 997) as f32 / 997.0).collect();
    let asked = d.compile(Precision::Bf16).unwrap();
    assert_eq!(asked.precision(), Precision::Fp32);
    let exact = d.compile(Precision::Fp32).unwrap();
    assert_eq!(asked.denoise(&x, [1, 12, h, w], None).unwrap(), exact.denoise(&x, [1, 12, h, w], None).unwrap());
    let map = m.compile(Precision::Bf16).unwrap();
    assert_eq!(map.precision(), Precision::Fp32);
    let want = m.compile(Precision::Fp32).unwrap().logits(&x[..11 * h * w], [1, 11, h, w]).unwrap();
    assert_eq!(map.logits(&x[..11 * h * w], [1, 11, h, w]).unwrap(), want);
}
