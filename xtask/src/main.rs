//! `cargo xtask`: every project command in one place — rendering, datasets,
//! training, benchmarks and the paper's tables. It exists so that users run
//! one documented entry point (`cargo xtask --help`) instead of remembering
//! per-crate binaries; each subcommand and its help text is declared once,
//! here.

mod adaptive_cmd;
mod bench_cmd;
mod dataset_cmd;
mod equal_time_cmd;
mod ground_truth_cmd;
mod headroom_cmd;
mod inference_args;
mod oracle_cmd;
mod render_cmd;
mod reproduce_cmd;
mod scene_arg;
mod train_cmd;
mod validate;

use std::io::IsTerminal;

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
    /// Train every network (staged, resumable) and export them to `models/<profile>/`.
    Train(train_cmd::TrainArgs),
    /// The paper's Table 1 on the test split with the trained networks, every method with the
    /// real renderer; writes tables, Figs. 5-8 and index.md (cached per view, resumable).
    #[command(name = "reproduce-table1")]
    ReproduceTable1(reproduce_cmd::Table1Args),
    /// Table 2: SURE from 1, 2 and 3 initial spp (4 spp in all).
    #[command(name = "reproduce-table2")]
    ReproduceTable2(reproduce_cmd::EvalArgs),
    /// Table 3: the six showcase scenes, per scene.
    #[command(name = "reproduce-table3")]
    ReproduceTable3(reproduce_cmd::EvalArgs),
    /// Fig. 10: batches of (1 spp + map + 3 adaptive), combined and denoised, against spp.
    Convergence(reproduce_cmd::ConvergenceArgs),
    /// Refine the test views' references until their own error is a tenth of the denoised
    /// 4-spp error (two independent halves; resumable).
    #[command(name = "ground-truth")]
    GroundTruth(ground_truth_cmd::GroundTruthArgs),
    /// Each denoiser's rMSE against uniform spp 1..32 on the test views (table, CSV, log-log
    /// plot), with an export of the exact inputs for outside denoisers (tools/score_oidn.py).
    Headroom(headroom_cmd::HeadroomArgs),
    /// Wall time (rendering + network or filter) against rMSE at 4, 8 and 16 spp per method on
    /// the showcase scenes, and the per-spp cost at which adaptive sampling breaks even;
    /// `--equal-time`: dasr against uniform + OIDN at equal wall time, warm and cold, at
    /// several film sizes on the showcase and outside scenes (`equal-time.md`).
    Bench(bench_cmd::BenchArgs),
    /// Diagnostic: the rMSE of sampling maps built from Ours' denoiser's own error (read from
    /// the reference) against uniform and the learned map, on the test views: the ceiling.
    #[command(name = "oracle-map")]
    OracleMap(oracle_cmd::OracleArgs),
}

/// The profile files (`dasr_train::ProfileLibrary`): `profiles/` of the working directory when
/// it has one (the checkout's root, where `cargo xtask` runs), else the checkout this tool
/// was built from.
pub fn profiles() -> dasr_train::ProfileLibrary {
    let here = std::path::Path::new("profiles");
    if here.is_dir() {
        dasr_train::ProfileLibrary::new(here)
    } else {
        dasr_train::ProfileLibrary::new(std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("..").join("profiles"))
    }
}

fn main() -> anyhow::Result<()> {
    tracing_subscriber::fmt()
        .with_env_filter(tracing_subscriber::EnvFilter::try_from_default_env().unwrap_or_else(|_| "info".into()))
        .with_writer(std::io::stderr)
        // colour codes only for a person at a terminal, never into a log file or a pipe
        .with_ansi(std::io::stderr().is_terminal())
        .init();
    // Every network op allocates its output: keep freed blocks in the heap instead of
    // returning them to the kernel, or each pass pays for fresh zeroed pages (a quarter of
    // the denoiser's time at 512², measured).
    dasr::keep_freed_memory();
    // every command's arguments are checked (validate.rs) before it does any work; `render`
    // checks its own once the scene file has given its defaults. A command that writes a
    // store holds its lock (one writer per data root, run and results directory) throughout;
    // `train` takes its run directory's once it has resolved it.
    let lock = |dir: &std::path::Path| dasr_io::lock::StoreLock::acquire(dir).map_err(anyhow::Error::from);
    match Cli::parse().command {
        Command::Render(args) => render_cmd::run(args),
        Command::Dataset(args) => args.validate().and_then(|()| {
            let _lock = lock(&args.root)?;
            dataset_cmd::run(args)
        }),
        Command::Train(args) => args.validate().and_then(|()| train_cmd::run(args)),
        Command::ReproduceTable1(args) => args.validate().and_then(|()| {
            let _lock = lock(&args.eval.out)?;
            reproduce_cmd::table1(args)
        }),
        Command::ReproduceTable2(args) => args.validate().and_then(|()| {
            let _lock = lock(&args.out)?;
            reproduce_cmd::table2(args)
        }),
        Command::ReproduceTable3(args) => args.validate().and_then(|()| {
            let _lock = lock(&args.out)?;
            reproduce_cmd::table3(args)
        }),
        Command::Convergence(args) => args.validate().and_then(|()| {
            let _lock = lock(&args.eval.out)?;
            reproduce_cmd::convergence(args)
        }),
        Command::Bench(args) => args.validate().and_then(|()| {
            let _lock = lock(&args.eval.out)?;
            bench_cmd::run(args)
        }),
        Command::GroundTruth(args) => args.validate().and_then(|()| {
            let _lock = lock(&args.data)?;
            ground_truth_cmd::run(args)
        }),
        Command::Headroom(args) => args.validate().and_then(|()| {
            let _lock = lock(&args.out)?;
            headroom_cmd::run(args)
        }),
        Command::OracleMap(args) => args.validate().and_then(|()| {
            let _lock = lock(&args.eval.out)?;
            oracle_cmd::run(args)
        }),
    }
}
