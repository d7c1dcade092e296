//! `cargo xtask bench --equal-time` end to end at a tiny size: every method measured warm and
//! cold, the verdicts, the three files; and with OIDN unavailable, the rest still measured and
//! the install command named.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

fn bench(out: &Path, python: &str) -> Output {
    Command::new(env!("CARGO_BIN_EXE_xtask"))
        .current_dir(root())
        .args(["bench", "--equal-time", "--quick", "--sizes", "32x24", "--ref-spp", "16", "--python", python])
        .arg("--out")
        .arg(out)
        .output()
        .expect("xtask runs")
}

fn oidn_installed() -> bool {
    Command::new("python3").args(["-c", "import pyoidn"]).output().is_ok_and(|o| o.status.success())
}

#[test]
fn the_equal_time_bench_measures_dasr_and_oidn_warm_and_cold() {
    if !oidn_installed() {
        eprintln!("skipping: pyoidn is not installed (pip install pyoidn)");
        return;
    }
    let dir = std::env::temp_dir().join(format!("dasr-equal-time-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let out = bench(&dir, "python3");
    let (stdout, stderr) = (String::from_utf8_lossy(&out.stdout), String::from_utf8_lossy(&out.stderr));
    assert!(out.status.success(), "{stdout}\n{stderr}");
    let md = std::fs::read_to_string(dir.join("equal-time.md")).unwrap();
    assert!(md.contains("measured in one run"), "{md}");
    assert!(md.contains("| 32x24 | 2 |"), "two cells (budgets 4 and 8) at 32x24:\n{md}");
    let csv = std::fs::read_to_string(dir.join("equal-time.csv")).unwrap();
    let rows: Vec<Vec<&str>> = csv.lines().skip(1).map(|l| l.split(',').collect()).collect();
    for method in ["dasr adaptive", "uniform + dasr denoiser", "uniform + OIDN"] {
        let r: Vec<_> = rows.iter().filter(|r| r[3] == method).collect();
        assert!(!r.is_empty(), "no {method} rows:\n{csv}");
        for row in r {
            let rmse: f64 = row[5].parse().unwrap();
            let warm: f64 = row[6].parse().unwrap();
            assert!(rmse > 0.0 && rmse.is_finite() && warm > 0.0, "{row:?}");
            if method != "uniform + dasr denoiser" {
                let cold: f64 = row[7].parse().unwrap_or_else(|_| panic!("no cold time: {row:?}"));
                assert!(cold > 0.0, "{row:?}");
            }
        }
    }
    // the uniform levels bracket dasr's largest time (or reach the cap)
    let max_dasr =
        rows.iter().filter(|r| r[3] == "dasr adaptive").map(|r| r[6].parse::<f64>().unwrap()).fold(0.0, f64::max);
    let max_oidn =
        rows.iter().filter(|r| r[3] == "uniform + OIDN").map(|r| r[6].parse::<f64>().unwrap()).fold(0.0, f64::max);
    assert!(max_oidn > max_dasr, "uniform + OIDN stops at {max_oidn}s before dasr's {max_dasr}s:\n{csv}");
    let png = std::fs::read(dir.join("equal-time.png")).unwrap();
    assert_eq!(&png[1..4], b"PNG");
    // the references are cached: a second run renders none
    let again = bench(&dir, "python3");
    assert!(again.status.success());
    assert!(!String::from_utf8_lossy(&again.stdout).contains("  reference "), "the references were rendered again");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn without_oidn_the_bench_names_the_install_and_measures_the_rest() {
    let dir = std::env::temp_dir().join(format!("dasr-equal-time-no-oidn-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let out = bench(&dir, "/nonexistent/python3");
    let (stdout, stderr) = (String::from_utf8_lossy(&out.stdout), String::from_utf8_lossy(&out.stderr));
    assert!(out.status.success(), "{stdout}\n{stderr}");
    assert!(stderr.contains("pip install pyoidn"), "{stderr}");
    let csv = std::fs::read_to_string(dir.join("equal-time.csv")).unwrap();
    assert!(csv.contains("dasr adaptive") && csv.contains("uniform + dasr denoiser"), "{csv}");
    assert!(!csv.contains("uniform + OIDN"), "{csv}");
    let md = std::fs::read_to_string(dir.join("equal-time.md")).unwrap();
    assert!(md.contains("not installed: `pip install pyoidn`"), "{md}");
    let _ = std::fs::remove_dir_all(&dir);
}
