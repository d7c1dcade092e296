//! `cargo xtask`: every project command in one place — rendering, datasets,
//! training, benchmarks and the paper's tables. It exists so that users run
//! one documented entry point (`cargo xtask --help`) instead of remembering
//! per-crate binaries; each subcommand and its help text is declared once,
//! here.

mod dataset_cmd;
mod render_cmd;
mod scene_arg;
mod train_cmd;

use clap::{Parser, Subcommand};

#[derive(Parser)]
#[command(name = "cargo xtask", about = "dasr project commands", version)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Render a scene to EXR (all auxiliary buffers) with a PNG preview beside it.
    Render(render_cmd::RenderArgs),
    /// Render the training/validation/test power-of-two stores (resumable, shardable).
    Dataset(dataset_cmd::DatasetArgs),
    /// Train every network (staged, resumable) and export them to models/<profile>/.
    Train(train_cmd::TrainArgs),
}

fn main() -> anyhow::Result<()> {
    tracing_subscriber::fmt()
        .with_env_filter(tracing_subscriber::EnvFilter::try_from_default_env().unwrap_or_else(|_| "info".into()))
        .with_writer(std::io::stderr)
        .init();
    match Cli::parse().command {
        Command::Render(args) => render_cmd::run(args),
        Command::Dataset(args) => dataset_cmd::run(args),
        Command::Train(args) => train_cmd::run(args),
    }
}
