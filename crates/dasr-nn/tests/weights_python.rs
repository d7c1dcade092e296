//! Weight files load with the reference `safetensors` package (Python,
//! installed by `.ci/run`), with PyTorch's conventions: one f32 tensor per
//! conv weight in OIHW layout, named like `enc0.conv0.weight`.

use std::process::Command;

use dasr_nn::prelude::*;
use dasr_nn::InputNormalisation;
use dfdx::prelude::Cpu;

#[test]
fn reference_safetensors_reads_our_weights() {
    // removed when the test ends, however it ends
    let dir = tempfile::Builder::new().prefix("dasr-nn-py-").tempdir().unwrap();
    let path = dir.path().join("denoiser.safetensors");
    let dev = Cpu::default();
    let net = Denoiser::<PaperDenoiser>::new(
        &dev,
        1,
        InputNormalisation { mean: [0.0; 7], std: [1.0; 7], ..Default::default() },
    )
    .unwrap();
    net.save(&path, &serde_json::json!({ "profile": "test" })).unwrap();
    let script = concat!(env!("CARGO_MANIFEST_DIR"), "/../../tools/check_safetensors.py");
    let out = match Command::new("python3").arg(script).arg(&path).output() {
        Ok(o) if o.status.success() => String::from_utf8(o.stdout).unwrap(),
        Ok(o) if std::env::var_os("DASR_SKIP_PYTHON").is_some() => {
            eprintln!("skipped: {}", String::from_utf8_lossy(&o.stderr));
            return;
        }
        other => panic!("python3 tools/check_safetensors.py failed (pip install safetensors numpy, or set DASR_SKIP_PYTHON=1): {other:?}"),
    };
    let first = out
        .lines()
        .find(|l| l.starts_with("enc0.conv0.weight "))
        .unwrap_or_else(|| panic!("no enc0.conv0.weight in:\n{out}"));
    // 11 inputs (colour + 8 auxiliary channels) -> 32 channels, 3x3, OIHW.
    assert_eq!(first, "enc0.conv0.weight float32 32x11x3x3", "{out}");
    let params: usize = out
        .lines()
        .filter(|l| !l.starts_with("metadata"))
        .map(|l| l.rsplit(' ').next().unwrap().split('x').map(|d| d.parse::<usize>().unwrap()).product::<usize>())
        .sum();
    assert_eq!(params, UNet::<PaperDenoiser>::num_params(), "every parameter is in the file exactly once");
    let meta = out.lines().find(|l| l.starts_with("metadata")).unwrap();
    assert!(meta.contains("architecture"), "{meta}");
}
