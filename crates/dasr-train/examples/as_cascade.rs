//! Writes a kernel-predicting denoiser's weights as the same parameters under the
//! filtered-pyramid architecture (`cpu-kernel-denoiser-cascade`, the same layout), so the
//! effect of the pyramid alone can be scored (`cargo xtask headroom --denoiser label=FILE`)
//! or fine-tuned from.
//!
//! ```text
//! cargo run --release -p dasr-train --example as_cascade -- runs/default/stage1-denoiser.safetensors /tmp/cascade.safetensors
//! ```

use std::path::PathBuf;

use dasr_nn::{CpuCascadeKernelDenoiser, CpuKernelDenoiser, Denoiser, UNet};
use dfdx::prelude::*;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut args = std::env::args().skip(1);
    let usage = "usage: as_cascade IN.safetensors OUT.safetensors";
    let input = PathBuf::from(args.next().ok_or(usage)?);
    let out = PathBuf::from(args.next().ok_or(usage)?);
    let dev = Cpu::default();
    let (d, training) = Denoiser::<CpuKernelDenoiser>::load(&input, &dev)?;
    let c = Denoiser::<CpuCascadeKernelDenoiser> {
        unet: UNet::from_params(&dev, d.unet.params.as_vec())?,
        normalisation: d.normalisation.clone(),
    };
    let training = serde_json::json!({ "weights_of": input.display().to_string(), "training": training });
    c.save(&out, &training)?;
    println!("{}: the parameters of {} with a filtered pyramid", out.display(), input.display());
    Ok(())
}
