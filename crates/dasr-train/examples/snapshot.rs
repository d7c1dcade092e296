//! Writes the best-validated denoiser of a run's phase in progress (the checkpoint's
//! `best-denoiser`, else the live one; with a third argument `live`, the live one) as a weight file, so that a long phase can be
//! scored (`cargo xtask headroom --denoiser label=FILE`) before it ends. The run is not
//! touched. Only kernel-predicting CPU denoisers (the default profile's).
//!
//! ```text
//! cargo run --release -p dasr-train --example snapshot -- runs/default /tmp/stage1-snapshot.safetensors
//! ```

use std::path::PathBuf;

use dasr_nn::{CpuKernelDenoiser, Denoiser, UNet};
use dasr_train::checkpoint;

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
    let d = Denoiser::<CpuKernelDenoiser> {
        unet: UNet::from_params(&dev, net.params.clone())?,
        normalisation: state.normalisation.clone(),
    };
    let training = serde_json::json!({
        "snapshot_of": dir.display().to_string(),
        "phase": state.phase,
        "iteration": state.iteration,
        "network": net.name,
        "selected": state.best,
    });
    d.save(&out, &training)?;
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
