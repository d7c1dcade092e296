//! Writes the best-validated denoiser of a run's phase in progress (the checkpoint's
//! `best-denoiser`, else the live one; with a third argument `live`, the live one) as a weight file, so that a long phase can be
//! scored (`cargo xtask headroom --denoiser label=FILE`) before it ends. The run is not
//! touched. The denoiser's architecture is the run's (its checkpoint's profile); every
//! kernel-predicting CPU denoiser is supported, the paper-width one is not.
//!
//! ```text
//! cargo run --release -p dasr-train --example snapshot -- runs/default /tmp/stage1-snapshot.safetensors
//! ```

use std::path::PathBuf;

use dasr_nn::{
    CpuCascadeKernelDenoiser, CpuKernelDenoiser, CpuKernelSppDenoiser, CpuWideKernelSppDenoiser, Denoiser, UNet,
};
use dasr_train::{checkpoint, ArchitectureChoice};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut args = std::env::args().skip(1);
    let usage = "usage: snapshot RUN_DIR OUT.safetensors [live]";
    let dir = PathBuf::from(args.next().ok_or(usage)?);
    let out = PathBuf::from(args.next().ok_or(usage)?);
    let live = match args.next().as_deref() {
        None => false,
        Some("live") => true,
        Some(other) => return Err(format!("unknown argument `{other}`; {usage}").into()),
    };
    let (state, nets) = checkpoint::load(&dir.join(dasr_train::trainer::CHECKPOINT))?;
    let pick = |name: &str| nets.iter().find(|n| n.name == name);
    let best = if live { None } else { pick("best-denoiser") };
    let net = best.or_else(|| pick("denoiser")).ok_or("the checkpoint holds no denoiser")?;
    let dev = dfdx::prelude::Cpu::default();
    let training = serde_json::json!({
        "snapshot_of": dir.display().to_string(),
        "phase": state.phase,
        "iteration": state.iteration,
        "network": net.name,
        "selected": state.best,
    });
    macro_rules! save {
        ($arch:ty) => {
            Denoiser::<$arch> {
                unet: UNet::from_params(&dev, net.params.clone())?,
                normalisation: state.normalisation.clone(),
            }
            .save(&out, &training)?
        };
    }
    match state.profile.architecture {
        ArchitectureChoice::CpuKernel => save!(CpuKernelDenoiser),
        ArchitectureChoice::CpuKernelCascade => save!(CpuCascadeKernelDenoiser),
        ArchitectureChoice::CpuKernelSpp => save!(CpuKernelSppDenoiser),
        ArchitectureChoice::CpuWideKernelSpp => save!(CpuWideKernelSppDenoiser),
        other => return Err(format!("{}: snapshots of {other:?} denoisers are not supported", dir.display()).into()),
    }
    println!(
        "{}: {} of {:?} at iteration {} (selection {:?})",
        out.display(),
        net.name,
        state.phase,
        state.iteration,
        state.best
    );
    Ok(())
}
