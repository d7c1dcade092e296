//! Tidy checks, run as ordinary tests under `cargo test`: formatting, crate
//! docs, and no stray debugging or unfinished code in the libraries.

use std::path::{Path, PathBuf};
use std::process::Command;

fn workspace_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).parent().expect("xtask sits in the workspace root").to_path_buf()
}

fn rust_files(dir: &Path, out: &mut Vec<PathBuf>) {
    for entry in std::fs::read_dir(dir).expect("readable source dir").flatten() {
        let path = entry.path();
        if path.is_dir() {
            rust_files(&path, out);
        } else if path.extension().is_some_and(|e| e == "rs") {
            out.push(path);
        }
    }
}

fn library_sources() -> Vec<PathBuf> {
    let mut files = Vec::new();
    for krate in std::fs::read_dir(workspace_root().join("crates")).unwrap().flatten() {
        let src = krate.path().join("src");
        if src.is_dir() {
            rust_files(&src, &mut files);
        }
    }
    files
}

#[test]
fn code_is_formatted() {
    let out = Command::new(env!("CARGO"))
        .args(["fmt", "--all", "--", "--check", "-l"])
        .current_dir(workspace_root())
        .output()
        .expect("cargo fmt runs");
    if !out.status.success() && String::from_utf8_lossy(&out.stderr).contains("not installed") {
        eprintln!("rustfmt is not installed; skipping");
        return;
    }
    assert!(
        out.status.success(),
        "run `cargo fmt --all`; unformatted files:\n{}",
        String::from_utf8_lossy(&out.stdout)
    );
}

#[test]
fn every_library_states_its_job_in_a_crate_doc() {
    for krate in std::fs::read_dir(workspace_root().join("crates")).unwrap().flatten() {
        let lib = krate.path().join("src/lib.rs");
        let text = std::fs::read_to_string(&lib).unwrap();
        assert!(
            text.starts_with("//!"),
            "{} must open with a `//!` doc stating its job, inputs and outputs",
            lib.display()
        );
        assert!(text.contains(" know"), "{} must say what the crate deliberately does not know", lib.display());
    }
}

#[test]
fn libraries_have_no_debug_output_or_unfinished_code() {
    let banned = ["dbg!(", "todo!(", "unimplemented!(", "println!(", "eprintln!("];
    let mut offences = Vec::new();
    for file in library_sources() {
        let text = std::fs::read_to_string(&file).unwrap();
        let mut in_tests = false;
        for (i, line) in text.lines().enumerate() {
            if line.trim_start().starts_with("#[cfg(test)]") {
                in_tests = true;
            }
            let code = line.split("//").next().unwrap_or("");
            if !in_tests && banned.iter().any(|b| code.contains(b)) {
                offences.push(format!("{}:{}: {}", file.display(), i + 1, line.trim()));
            }
        }
    }
    assert!(
        offences.is_empty(),
        "libraries report through return values and `tracing`, not prints:\n{}",
        offences.join("\n")
    );
}
