//! Sends a run back to the start of its current phase, or of the finished phases named on
//! the command line: their networks, Adam state and loss records are dropped; every other
//! finished phase is kept (its weights stay in the run directory). For when a phase's
//! set-up changed after it ran.
//!
//! With `ADOPT_PROFILE=<name>` the run also takes that profile's current settings (for
//! when a setting of the restarted phases changed; the kept phases' results stay as they
//! were trained), and with `SEED=<n>` that seed (a repeat of the restarted phases from the
//! same stage 1: copy the run directory first, then `cargo xtask train --seed <n>`).
//!
//! With `KEEP_CURRENT=1` the phase in progress is kept (only the named phases restart, if
//! any): with `ADOPT_PROFILE`, for a profile setting that only finished phases read (e.g.
//! `baseline_pixel_alternatives` in a run that is in its stage 2 or whose baselines are done).
//!
//! ```text
//! cargo run --release -p dasr-train --example restart_phase -- runs/default [PHASE ...]
//! ```

use std::path::PathBuf;

use dasr_train::checkpoint;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut args = std::env::args().skip(1);
    let dir = PathBuf::from(args.next().ok_or("usage: restart_phase RUN_DIR [PHASE ...]")?);
    let named: Vec<String> = args.collect();
    let path = dir.join(dasr_train::trainer::CHECKPOINT);
    let (mut state, nets) = checkpoint::load(&path)?;
    let mut drop: Vec<String> = named.clone();
    let keep_requested = std::env::var("KEEP_CURRENT").is_ok();
    if let Some(p) = state.phase.clone() {
        if !keep_requested && (named.is_empty() || named.contains(&p)) {
            drop.push(p);
        }
    }
    if drop.is_empty() && !(keep_requested && std::env::var("ADOPT_PROFILE").is_ok()) {
        return Err("no phase in progress and none named (KEEP_CURRENT needs ADOPT_PROFILE or a phase)".into());
    }
    let keep_current = state.phase.as_ref().is_some_and(|p| !drop.contains(p));
    for r in state.finished.iter().filter(|r| drop.contains(&r.phase)) {
        state.elapsed_seconds -= r.wall_seconds;
    }
    state.finished.retain(|r| !drop.contains(&r.phase));
    state.history.retain(|r| !drop.contains(&r.phase));
    if !keep_current {
        if state.phase.is_some() {
            state.elapsed_seconds -= state.phase_seconds;
        }
        state.phase = None;
        state.iteration = 0;
        state.window = (0.0, 0);
        state.skipped = 0;
        state.consecutive_skips = 0;
        state.phase_seconds = 0.0;
        state.last_validation = None;
        state.best = None;
        state.start_views.clear();
        state.adam_steps.clear();
    }
    if let Ok(name) = std::env::var("ADOPT_PROFILE") {
        state.profile = dasr_train::TrainProfile::by_name(&name).ok_or(format!("no profile `{name}`"))?;
        println!("{}: now under the current `{name}` profile", dir.display());
    }
    if let Ok(seed) = std::env::var("SEED") {
        state.profile.seed = seed.parse()?;
        println!("{}: seed {}", dir.display(), state.profile.seed);
    }
    checkpoint::save(&path, &state, if keep_current { &nets } else { &[] })?;
    if !drop.is_empty() {
        println!("{}: {} restart", dir.display(), drop.join(", "));
    }
    Ok(())
}
