//! Logs and progress bars written into a pipe or a file carry no ANSI escape codes: the
//! tracing subscriber colours only a terminal, and indicatif draws only to one.

use std::process::Command;

#[test]
fn render_into_a_pipe_writes_no_escape_codes() {
    let dir = std::env::temp_dir().join(format!("dasr-plain-logs-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let out = Command::new(env!("CARGO_BIN_EXE_xtask"))
        .args(["render", "showcase:cornell-box", "--width", "16", "--height", "16", "--spp", "2", "--out"])
        .arg(dir.join("cb.exr"))
        .env("RUST_LOG", "info")
        .output()
        .expect("xtask runs");
    let stderr = String::from_utf8_lossy(&out.stderr);
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "{stdout}\n{stderr}");
    assert!(stderr.contains("INFO"), "the render logs at info level:\n{stderr}");
    for (name, text) in [("stderr", &stderr), ("stdout", &stdout)] {
        assert!(!text.contains('\u{1b}'), "{name} holds an escape code:\n{text:?}");
    }
    let _ = std::fs::remove_dir_all(&dir);
}
