//! The report: `index.md` showing Table 1, the figures and the per-view numbers together,
//! plus the helpers every results file goes through (atomic text writes).

use std::fmt::Write as _;
use std::path::Path;

use crate::error::{EvalError, Result};
use crate::method::Method;
use crate::table::Table1;
use crate::view::ViewResult;

/// Writes text to `path` through a temporary file and a rename.
pub fn write_text(path: &Path, text: &str) -> Result<()> {
    dasr_io::write_atomically(path, text.as_bytes()).map_err(|e| EvalError::io(e.path, e.source))
}

/// What the report says about how it was made.
#[derive(Clone, Debug, Default)]
pub struct RunInfo {
    /// The command line that reproduces it.
    pub command: String,
    /// Weights directory and their architectures.
    pub models: String,
    /// Dataset directory.
    pub dataset: String,
    /// Wall time of the run (this invocation; cached views cost nothing).
    pub seconds: f64,
    /// Machine notes (threads, load).
    pub machine: String,
}

/// `index.md`: Table 1, the figures (relative links to the PNGs in the same directory, each
/// listed only if present), the correlation of our map with the uniform denoiser's error,
/// and a per-view table.
pub fn write_index(
    dir: &Path,
    table: &Table1,
    results: &[ViewResult],
    map_correlation: &[(String, f64)],
    info: &RunInfo,
) -> Result<()> {
    let mut s = String::new();
    let _ = writeln!(s, "# Deep Adaptive Sampling: Table 1 and figures\n");
    let _ = writeln!(s, "Reproduce: `{}`\n", info.command);
    let _ = writeln!(
        s,
        "Weights: {}. Dataset: {}. This run: {:.0} s. {}\n",
        info.models, info.dataset, info.seconds, info.machine
    );
    let _ = writeln!(s, "## Table 1\n\n{}", table.to_markdown());
    let figures = [
        ("fig5-relative-rmse.png", "Fig. 5: each test view's rMSE relative to ours (above 1: ours is better)."),
        ("fig6-eq-histogram.png", "Fig. 6: uniform spp needed to match ours' rMSE (equal quality)."),
        ("fig7-grid.png", "Fig. 7: showcase scenes denoised by each method, with zoomed insets of the window where uniform errs most."),
        ("fig8-maps.png", "Fig. 8: sampling maps (additional spp) of each method on the showcase scenes."),
        (
            "map-vs-error.png",
            "Our trained sampling map beside the per-pixel rMSE of the uniform-input denoiser at 4 spp: the network \
             should put samples where that error is high.",
        ),
    ];
    let _ = writeln!(s, "## Figures\n");
    for (file, caption) in figures {
        if dir.join(file).exists() {
            let _ = writeln!(s, "{caption}\n\n![{caption}]({file})\n");
        }
    }
    let extras = [
        ("table2.md", "Table 2 (SURE from 1, 2, 3 initial spp): `cargo xtask reproduce-table2`"),
        ("table3.md", "Table 3 (the six showcase scenes): `cargo xtask reproduce-table3`"),
        ("fig10-convergence.png", "Fig. 10 (convergence in batches of 4 spp): `cargo xtask convergence`"),
        ("bench.md", "Run time against error and the break-even cost of one spp: `cargo xtask bench`"),
    ];
    let present: Vec<_> = extras.iter().filter(|(f, _)| dir.join(f).exists()).collect();
    if !present.is_empty() {
        let _ = writeln!(s, "Also in this directory:\n");
        for (f, what) in present {
            let _ = writeln!(s, "- [{f}]({f}): {what}");
        }
        s.push('\n');
    }
    if !map_correlation.is_empty() {
        let _ = writeln!(s, "Correlation of our map with log(1 + uniform error / mean error):\n");
        let _ = writeln!(s, "| view | correlation |\n|---|---:|");
        for (v, c) in map_correlation {
            let _ = writeln!(s, "| {v} | {c:.3} |");
        }
        s.push('\n');
    }
    let _ = writeln!(s, "## Per view (rMSE × 1e-3; EQ = uniform spp matching ours)\n");
    let _ =
        writeln!(s, "| view | Variance | SURE | Uniform | Ours | EQ spp | s |\n|---|---:|---:|---:|---:|---:|---:|");
    for r in results {
        let e = |m: Method| r.method(m).map(|x| format!("{:.2}", x.metrics.rmse * 1e3)).unwrap_or_default();
        let eq = match r.eq.spp {
            Some(n) => n.to_string(),
            None => format!(">{}", r.eq.stopped_at),
        };
        let _ = writeln!(
            s,
            "| {} | {} | {} | {} | {} | {} | {:.1} |",
            r.view,
            e(Method::Variance),
            e(Method::Sure),
            e(Method::Uniform),
            e(Method::Ours),
            eq,
            r.seconds
        );
    }
    write_text(&dir.join("index.md"), &s)
}
