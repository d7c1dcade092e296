//! Writes freshly initialised CPU networks in the `models/<profile>/` layout, for smoke runs
//! and timings of the evaluation before trained weights exist (their images mean nothing):
//!
//!     cargo run --release -p dasr-eval --example write_untrained -- /tmp/untrained [SEED]

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut args = std::env::args().skip(1);
    let dir = args.next().ok_or("usage: write_untrained DIR [SEED]")?;
    let seed: u64 = args.next().map(|s| s.parse()).transpose()?.unwrap_or(1);
    dasr_eval::Models::write_untrained(std::path::Path::new(&dir), seed)?;
    println!("wrote untrained CPU networks (seed {seed}) to {dir}");
    Ok(())
}
