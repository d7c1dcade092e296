//! Hostile but honest use of the command line, as child processes of the release or test
//! build: the broken render arguments, tampered weight files and two writers on one
//! dataset root. Every case must end in a clear error naming what was wrong (never a panic,
//! exit 101, or an abort, 134; never a message naming a `.PID.tmp.` temporary; no temporary
//! left behind) or in finite, readable output.
#![cfg(unix)]

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn tmpdir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("dasr-hostile-cli-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn xtask(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_xtask"))
        .args(args)
        .env("RUST_BACKTRACE", "0")
        .env("RUST_LOG", "warn")
        .env_remove(dasr_io::KILL_AT_VAR)
        .current_dir(env!("CARGO_MANIFEST_DIR").to_string() + "/..")
        .output()
        .unwrap()
}

fn text(o: &Output) -> String {
    format!("{}\n{}", String::from_utf8_lossy(&o.stdout), String::from_utf8_lossy(&o.stderr))
}

/// No temporary file anywhere below `dir`.
fn no_temporaries(dir: &Path) {
    for e in std::fs::read_dir(dir).unwrap().flatten() {
        let name = e.file_name().to_string_lossy().into_owned();
        assert!(!name.contains(".tmp."), "temporary {name} left in {}", dir.display());
        if e.path().is_dir() {
            no_temporaries(&e.path());
        }
    }
}

/// Runs `args`; it must fail cleanly with a message containing `expect` and write nothing.
fn refused(args: &[&str], expect: &str, out_dir: &Path) {
    let before = std::fs::read_dir(out_dir).unwrap().count();
    let o = xtask(args);
    let t = text(&o);
    assert_eq!(o.status.code(), Some(1), "{args:?} did not fail cleanly: {t}");
    assert!(!t.contains("panicked") && !t.contains(".tmp."), "{args:?}: {t}");
    assert!(t.contains(expect), "{args:?}: expected `{expect}` in: {t}");
    assert_eq!(std::fs::read_dir(out_dir).unwrap().count(), before, "{args:?} wrote files before failing");
}

/// Every channel of an EXR is finite.
fn finite_exr(path: &Path) {
    let img = dasr_render::output::read_exr(path).unwrap();
    for (name, c) in &img.channels {
        assert!(c.iter().all(|v| v.is_finite()), "{}: channel {name} is not finite", path.display());
    }
}

/// `inference.json` overrides the parser refuses: a usage error (exit 2) naming the value.
#[test]
fn bad_inference_overrides_are_usage_errors() {
    let d = tmpdir("inference");
    let o = d.join("x.exr").display().to_string();
    for (extra, expect) in [
        (["--map-scale", "0"], "from 1 to 8"),
        (["--map-scale", "9"], "from 1 to 8"),
        (["--precision", "fp16"], "fp16"),
        (["--self-ensemble", "all"], "all"),
        (["--emission", "kept"], "kept"),
        (["--tile", "10"], "at least 64"),
    ] {
        let mut args = vec!["render", "showcase:cornell-box", "--adaptive", "--out", &o];
        args.extend(extra);
        let out = xtask(&args);
        let t = text(&out);
        assert_eq!(out.status.code(), Some(2), "{args:?}: {t}");
        assert!(t.contains(expect) && !t.contains("panicked"), "{args:?}: {t}");
    }
    assert_eq!(std::fs::read_dir(&d).unwrap().count(), 0);
    std::fs::remove_dir(&d).unwrap();
}

#[test]
fn the_broken_render_arguments_fail_cleanly_before_any_work() {
    let d = tmpdir("render");
    let out = d.join("x.exr");
    let o = out.to_str().unwrap();
    let base = ["render", "showcase:cornell-box", "--out", o];
    let with = |extra: &[&'static str]| -> Vec<String> {
        base.iter().map(|s| s.to_string()).chain(extra.iter().map(|s| s.to_string())).collect()
    };
    let cases: Vec<(Vec<String>, &str)> = vec![
        (with(&["--width", "0"]), "at least 1"),
        (with(&["--height", "0"]), "at least 1"),
        (with(&["--width", "0", "--adaptive"]), "at least 1"),
        (with(&["--height", "0", "--denoise"]), "at least 1"),
        (with(&["--width", "100000", "--height", "100000"]), "GiB"),
        (with(&["--width", "100000", "--height", "100000", "--adaptive"]), "GiB"),
        (with(&["--width", "64", "--height", "64", "--spp", "4294967295"]), "over the cap"),
        (with(&["--width", "2048", "--height", "2048", "--spp", "60000"]), "hours"),
        (with(&["--spp", "0"]), "at least 1"),
        (with(&["--spp", "0", "--denoise"]), "at least 1"),
        (with(&["--spp", "1", "--adaptive"]), "at least 2"),
        (with(&["--max-depth", "0"]), "--max-depth"),
        (with(&["--max-depth", "4294967295"]), "--max-depth"),
        (with(&["--exposure", "NaN"]), "--exposure"),
        (with(&["--exposure", "inf"]), "--exposure"),
        (with(&["--denoise", "--weights", "/nonexistent"]), "/nonexistent"),
        (with(&["--adaptive", "--weights", "/nonexistent"]), "/nonexistent"),
        (with(&["--denoise", "--weights", "/tmp"]), "/tmp"),
        (
            vec!["render".into(), "showcase:cornell-box".into(), "--out".into(), d.join("x.png").display().to_string()],
            "ending in .exr",
        ),
        (
            vec!["render".into(), "showcase:cornell-box".into(), "--out".into(), d.display().to_string()],
            "ending in .exr",
        ),
        (vec!["render".into(), "showcase:nope".into(), "--out".into(), o.into()], "unknown showcase scene"),
        (vec!["render".into(), "procedural:x".into(), "--out".into(), o.into()], "is not a seed"),
        (vec!["render".into(), "/nonexistent.toml".into(), "--out".into(), o.into()], "/nonexistent.toml"),
        (
            vec![
                "dataset".into(),
                "--shard".into(),
                "1/0".into(),
                "--root".into(),
                d.join("data").display().to_string(),
            ],
            "--shard",
        ),
        (
            vec![
                "dataset".into(),
                "--shard".into(),
                "3/2".into(),
                "--root".into(),
                d.join("data").display().to_string(),
            ],
            "--shard",
        ),
        (vec!["dataset".into(), "--root".into(), out.display().to_string() + ".file"], "not a directory"),
        (
            vec![
                "reproduce-table1".into(),
                "--eq-max-spp".into(),
                "0".into(),
                "--out".into(),
                d.join("r").display().to_string(),
            ],
            "--eq-max-spp",
        ),
        (
            vec![
                "reproduce-table2".into(),
                "--limit".into(),
                "0".into(),
                "--out".into(),
                d.join("r").display().to_string(),
            ],
            "--limit",
        ),
        (
            vec![
                "convergence".into(),
                "--batches".into(),
                "0".into(),
                "--out".into(),
                d.join("r").display().to_string(),
            ],
            "--batches",
        ),
        (
            vec!["bench".into(), "--budgets".into(), "1".into(), "--out".into(), d.join("r").display().to_string()],
            "--budgets",
        ),
        (
            vec!["bench".into(), "--repeats".into(), "0".into(), "--out".into(), d.join("r").display().to_string()],
            "--repeats",
        ),
        (
            vec![
                "oracle-map".into(),
                "--powers".into(),
                "NaN".into(),
                "--out".into(),
                d.join("r").display().to_string(),
            ],
            "--powers",
        ),
        (
            vec![
                "oracle-map".into(),
                "--uniform-fractions".into(),
                "2".into(),
                "--out".into(),
                d.join("r").display().to_string(),
            ],
            "--uniform-fractions",
        ),
        (vec!["ground-truth".into(), "--half-spp".into(), "0".into()], "--half-spp"),
        (vec!["ground-truth".into(), "--fraction".into(), "NaN".into()], "--fraction"),
        (
            vec!["ground-truth".into(), "--half-spp".into(), "9000".into(), "--max-half-spp".into(), "10".into()],
            "--max-half-spp",
        ),
        (
            vec!["ground-truth".into(), "--denoiser".into(), "/nonexistent.safetensors".into()],
            "/nonexistent.safetensors",
        ),
        (
            vec![
                "train".into(),
                "--stage2-iterations".into(),
                "999999999999".into(),
                "--run-dir".into(),
                d.join("run").display().to_string(),
            ],
            "--stage2-iterations",
        ),
    ];
    std::fs::write(out.display().to_string() + ".file", "").unwrap();
    let n = cases.len();
    for (args, expect) in &cases {
        let args: Vec<&str> = args.iter().map(String::as_str).collect();
        refused(&args, expect, &d);
    }
    assert!(n >= 35, "{n} cases");
    // where a write fails the error names the user's path, not the temporary
    let o = xtask(&[
        "render",
        "showcase:cornell-box",
        "--width",
        "8",
        "--height",
        "8",
        "--spp",
        "1",
        "--out",
        "/proc/x.exr",
    ]);
    let t = text(&o);
    assert_eq!(o.status.code(), Some(1), "{t}");
    assert!(t.contains("/proc") && !t.contains(".tmp."), "{t}");
    // the smallest valid images render, finite, with every network
    for extra in [&[][..], &["--denoise"], &["--adaptive"], &["--adaptive", "--sampler", "sure"]] {
        let mut args =
            vec!["render", "showcase:cornell-box", "--width", "1", "--height", "3", "--spp", "2", "--out", o_str(&out)];
        args.extend_from_slice(extra);
        let r = xtask(&args);
        assert!(r.status.success(), "{args:?}: {}", text(&r));
        finite_exr(&out);
        // the preview sits beside the EXR and did not overwrite it
        assert!(out.with_extension("png").is_file());
    }
    no_temporaries(&d);
    let _ = std::fs::remove_dir_all(&d);
}

fn o_str(p: &Path) -> &str {
    p.to_str().unwrap()
}

/// A copy of models/default in `dir`.
fn copy_models(dir: &Path) -> PathBuf {
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("../models/default");
    let dst = dir.join("models");
    std::fs::create_dir_all(&dst).unwrap();
    for e in std::fs::read_dir(&src).unwrap().flatten() {
        std::fs::copy(e.path(), dst.join(e.file_name())).unwrap();
    }
    dst
}

/// Replaces the first `from` in the safetensors header of `path` by `to` (same length).
fn edit_header(path: &Path, from: &str, to: &str) {
    let mut bytes = std::fs::read(path).unwrap();
    let n = u64::from_le_bytes(bytes[..8].try_into().unwrap()) as usize;
    let header = String::from_utf8(bytes[8..8 + n].to_vec()).unwrap();
    let at = header.find(from).unwrap_or_else(|| panic!("`{from}` not in the header of {}", path.display()));
    bytes[8 + at..8 + at + to.len()].copy_from_slice(to.as_bytes());
    std::fs::write(path, bytes).unwrap();
}

#[test]
fn edited_weight_files_are_refused_before_rendering() {
    let d = tmpdir("weights");
    let out = d.join("out");
    std::fs::create_dir_all(&out).unwrap();
    let x = out.join("x.exr");
    for (file, from, to) in [
        // one character of the normalisation statistics
        ("sampling-map.safetensors", "\\\"mean\\\":[0.", "\\\"mean\\\":[1."),
        ("denoiser-ours.safetensors", "\\\"std\\\":[0.", "\\\"std\\\":[1."),
        // the checksum key renamed
        ("sampling-map.safetensors", "\"checksum\"", "\"checksuM\""),
        // the format tag edited to the legacy one
        ("denoiser-ours.safetensors", "dasr-nn/2", "dasr-nn/1"),
    ] {
        let models = copy_models(&d.join(format!("m-{file}-{}", from.len() + to.len())));
        edit_header(&models.join(file), from, to);
        let args = [
            "render",
            "showcase:cornell-box",
            "--width",
            "8",
            "--height",
            "8",
            "--adaptive",
            "--weights",
            o_str(&models),
            "--out",
            o_str(&x),
        ];
        refused(&args, file, &out);
    }
    let _ = std::fs::remove_dir_all(&d);
}

fn json_without_timings(v: &mut serde_json::Value) {
    match v {
        serde_json::Value::Object(m) => {
            m.retain(|k, _| !(k.contains("second") || k.contains("time") || k.contains("wall")));
            m.values_mut().for_each(json_without_timings);
        }
        serde_json::Value::Array(a) => a.iter_mut().for_each(json_without_timings),
        _ => {}
    }
}

/// Every file below `dir` by relative path (JSON without timings).
fn snapshot(dir: &Path) -> BTreeMap<String, Vec<u8>> {
    fn walk(root: &Path, dir: &Path, out: &mut BTreeMap<String, Vec<u8>>) {
        for e in std::fs::read_dir(dir).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                walk(root, &p, out);
            } else {
                let mut bytes = std::fs::read(&p).unwrap();
                if p.extension().is_some_and(|e| e == "json") {
                    let mut v: serde_json::Value = serde_json::from_slice(&bytes).unwrap();
                    json_without_timings(&mut v);
                    bytes = v.to_string().into_bytes();
                }
                out.insert(p.strip_prefix(root).unwrap().to_string_lossy().into_owned(), bytes);
            }
        }
    }
    let mut out = BTreeMap::new();
    walk(dir, dir, &mut out);
    out
}

#[test]
fn two_dataset_writers_on_one_root_one_fails_naming_the_holder_and_the_files_are_a_single_runs() {
    let d = tmpdir("lock");
    let (single, shared) = (d.join("single"), d.join("shared"));
    let a = xtask(&["dataset", "--profile", "tiny", "--root", o_str(&single)]);
    assert!(a.status.success(), "{}", text(&a));
    let args = ["dataset", "--profile", "tiny", "--root", o_str(&shared)];
    let first = Command::new(env!("CARGO_BIN_EXE_xtask"))
        .args(args)
        .env("RUST_BACKTRACE", "0")
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let pid = first.id();
    // the second starts once the first holds the lock (its lock file records its pid)
    let lock = dasr_io::lock::lock_path(&shared);
    let t0 = std::time::Instant::now();
    while std::fs::read_to_string(&lock).map(|t| t.trim() != pid.to_string()).unwrap_or(true) {
        assert!(t0.elapsed().as_secs() < 60, "the first writer never took the lock");
        std::thread::sleep(std::time::Duration::from_millis(5));
    }
    let second = xtask(&args);
    let first = first.wait_with_output().unwrap();
    assert!(first.status.success(), "{}", text(&first));
    assert_eq!(second.status.code(), Some(1), "{}", text(&second));
    let t = text(&second);
    assert!(t.contains("in use by another process") && t.contains(&format!("pid {pid}")), "{t}");
    assert_eq!(snapshot(&single), snapshot(&shared), "two writers left other files than a single run");
    // a lock file a killed writer left behind is taken over
    std::fs::write(&lock, "999999999\n").unwrap();
    let again = xtask(&args);
    assert!(again.status.success(), "{}", text(&again));
    assert!(text(&again).contains("taking over the lock of process 999999999"), "{}", text(&again));
    let _ = std::fs::remove_dir_all(&d);
}
