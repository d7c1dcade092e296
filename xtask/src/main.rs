//! `cargo xtask`: every project command in one place (rendering, datasets,
//! training, benchmarks, the paper's tables). It exists so that users run one
//! documented entry point instead of remembering per-crate binaries.

fn main() -> anyhow::Result<()> {
    anyhow::bail!("no commands yet")
}
