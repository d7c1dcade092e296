//! Sends a run back to the start of its current phase: the phase's networks, Adam state
//! and loss records are dropped, everything finished before it is kept. For when a
//! phase's set-up changed (e.g. its initialisation) after it started.
//!
//! ```text
//! cargo run --release -p dasr-train --example restart_phase -- runs/default
//! ```

use std::path::PathBuf;

use dasr_train::checkpoint;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let dir = PathBuf::from(std::env::args().nth(1).ok_or("usage: restart_phase RUN_DIR")?);
    let path = dir.join(dasr_train::trainer::CHECKPOINT);
    let (mut state, _) = checkpoint::load(&path)?;
    let phase = state.phase.take().ok_or("no phase in progress")?;
    let at = state.iteration;
    state.history.retain(|r| r.phase != phase);
    state.elapsed_seconds -= state.phase_seconds;
    state.iteration = 0;
    state.window = (0.0, 0);
    state.skipped = 0;
    state.consecutive_skips = 0;
    state.phase_seconds = 0.0;
    state.last_validation = None;
    state.adam_steps.clear();
    checkpoint::save(&path, &state, &[])?;
    println!("{}: {phase} restarts (was at iteration {at})", dir.display());
    Ok(())
}
