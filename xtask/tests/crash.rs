//! Crash tests with real kills: `xtask dataset`, `xtask train` and `xtask reproduce-table1`
//! run as child processes on the tiny profile and are killed with SIGKILL, both half-way
//! through chosen writes (`DASR_KILL_AT`, see `dasr-io`: the process kills itself in the
//! middle of writing that file) and at seeded random moments (the test kills it). Each is
//! then resumed by rerunning the same command, and the final files must equal those of an
//! uninterrupted run bit for bit (wall-clock timings aside), with no temporary file left
//! behind and at most the item in progress redone.
#![cfg(unix)]

use std::collections::BTreeMap;
use std::os::unix::process::ExitStatusExt;
use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::time::Duration;

use dasr_eval::Models;
use dasr_simulator::dataset::{Dataset, DatasetProfile, Shard};

fn tmpdir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("dasr-crash-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

fn command(args: &[&str], kill_at: Option<&str>) -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_xtask"));
    c.args(args).env_remove(dasr_io::KILL_AT_VAR);
    if let Some(k) = kill_at {
        c.env(dasr_io::KILL_AT_VAR, k);
    }
    c
}

fn text(o: &Output) -> String {
    format!("{}\n{}", String::from_utf8_lossy(&o.stdout), String::from_utf8_lossy(&o.stderr))
}

/// Runs to the end; must succeed.
fn finish(args: &[&str]) -> Output {
    let o = command(args, None).output().unwrap();
    assert!(o.status.success(), "{args:?}: {}", text(&o));
    o
}

/// Runs with `DASR_KILL_AT=kill_at`; the process must die of SIGKILL during that write.
fn killed_during(args: &[&str], kill_at: &str) {
    let o = command(args, Some(kill_at)).output().unwrap();
    assert_eq!(o.status.signal(), Some(SIGKILL), "{kill_at} was not reached: {}", text(&o));
}

/// Starts the command and kills it with SIGKILL after `delay` (if it is still running);
/// true when it was killed.
fn killed_after(args: &[&str], delay: Duration) -> bool {
    let mut child = command(args, None).stdout(Stdio::null()).stderr(Stdio::null()).spawn().unwrap();
    std::thread::sleep(delay);
    let killed = child.try_wait().unwrap().is_none() && child.kill().is_ok();
    let status = child.wait().unwrap();
    assert!(killed || status.success(), "{args:?} failed on its own: {status}");
    killed && status.signal() == Some(SIGKILL)
}

/// SIGKILL's number on every Unix dasr runs on.
const SIGKILL: i32 = 9;

/// Seeded delays in [lo, hi) milliseconds (a fixed LCG: the same moments on every run).
fn delays(seed: u64, n: usize, lo: u64, hi: u64) -> Vec<Duration> {
    let mut x = seed;
    (0..n)
        .map(|_| {
            x = x.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            Duration::from_millis(lo + (x >> 33) % (hi - lo))
        })
        .collect()
}

/// Removes wall-clock fields from JSON, recursively: any key containing `seconds`, the
/// evaluation's per-stage `times`, and a cache entry's `checksum` (of text with timings).
fn strip_timings(v: &mut serde_json::Value) {
    match v {
        serde_json::Value::Object(m) => {
            m.retain(|k, _| !k.contains("seconds") && k != "times" && k != "checksum");
            m.values_mut().for_each(strip_timings);
        }
        serde_json::Value::Array(a) => a.iter_mut().for_each(strip_timings),
        _ => {}
    }
}

fn json_without_timings(text: &str) -> String {
    match serde_json::from_str::<serde_json::Value>(text) {
        Ok(mut v) => {
            strip_timings(&mut v);
            v.to_string()
        }
        Err(_) => text.to_string(),
    }
}

/// A CSV without its timing columns (`seconds_*`, `t_*`).
fn csv_without_timings(path: &Path) -> Vec<Vec<String>> {
    let text = std::fs::read_to_string(path).unwrap();
    let rows: Vec<Vec<&str>> = text.lines().map(|l| l.split(',').collect()).collect();
    let keep: Vec<bool> = rows[0].iter().map(|h| !h.starts_with("seconds") && !h.starts_with("t_")).collect();
    rows.iter().map(|r| r.iter().zip(&keep).filter(|(_, k)| **k).map(|(c, _)| c.to_string()).collect()).collect()
}

/// What a file must equal between runs: its bytes, except that JSON loses its timings, a
/// loss CSV its wall-clock column, and a checkpoint the timings in its `state` metadata.
fn comparable(path: &Path) -> Vec<u8> {
    let bytes = std::fs::read(path).unwrap();
    let name = path.file_name().unwrap().to_string_lossy();
    if name.ends_with(".json") {
        return json_without_timings(&String::from_utf8(bytes).unwrap()).into_bytes();
    }
    if name == "losses.csv" {
        let t = String::from_utf8(bytes).unwrap();
        return t.lines().map(|l| l.rsplit_once(',').map_or(l, |x| x.0).to_string() + "\n").collect::<String>().into();
    }
    if name == "checkpoint.safetensors" {
        let st = safetensors::SafeTensors::deserialize(&bytes).unwrap();
        let mut out: Vec<u8> = Vec::new();
        let mut tensors = st.tensors();
        tensors.sort_by(|a, b| a.0.cmp(&b.0));
        for (n, t) in tensors {
            out.extend(n.as_bytes());
            out.extend(t.data());
        }
        let (_, header) = safetensors::SafeTensors::read_metadata(&bytes).unwrap();
        let meta: BTreeMap<String, String> = header.metadata().clone().unwrap_or_default().into_iter().collect();
        for (k, v) in meta {
            // the checksum covers the metadata, wall-clock timings included, so it differs
            // with them; each load verifies it
            if k == dasr_nn::weights::CHECKSUM_KEY {
                continue;
            }
            out.extend(k.as_bytes());
            out.extend(json_without_timings(&v).as_bytes());
        }
        return out;
    }
    bytes
}

/// Every file below `dir` by relative path, in comparable form.
fn snapshot(dir: &Path) -> BTreeMap<String, Vec<u8>> {
    fn walk(root: &Path, dir: &Path, out: &mut BTreeMap<String, Vec<u8>>) {
        for e in std::fs::read_dir(dir).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                walk(root, &p, out);
            } else {
                out.insert(p.strip_prefix(root).unwrap().to_string_lossy().into_owned(), comparable(&p));
            }
        }
    }
    let mut out = BTreeMap::new();
    walk(dir, dir, &mut out);
    out
}

fn assert_same_tree(straight: &Path, resumed: &Path) {
    let (a, b) = (snapshot(straight), snapshot(resumed));
    let names = |m: &BTreeMap<String, Vec<u8>>| m.keys().cloned().collect::<Vec<_>>();
    assert_eq!(names(&a), names(&b), "different files (a temporary left behind, or one missing)");
    let differ: Vec<&String> = a.iter().filter(|(k, v)| b[*k] != **v).map(|(k, _)| k).collect();
    assert!(differ.is_empty(), "{differ:?} differ between the uninterrupted and the killed-and-resumed run");
}

/// Views with a manifest (complete) below a dataset directory.
fn complete_views(data: &Path) -> usize {
    let mut n = 0;
    for dataset in std::fs::read_dir(data).into_iter().flatten() {
        for split in std::fs::read_dir(dataset.unwrap().path()).into_iter().flatten().flatten() {
            for view in std::fs::read_dir(split.path()).into_iter().flatten().flatten() {
                n += view.path().join("manifest.json").is_file() as usize;
            }
        }
    }
    n
}

#[test]
fn a_dataset_killed_anywhere_resumes_to_the_same_files() {
    let root = tmpdir("dataset");
    let (a, b) = (root.join("straight"), root.join("killed"));
    finish(&["dataset", "--profile", "tiny", "--root", s(&a)]);
    let args = ["dataset", "--profile", "tiny", "--root", s(&b)];
    // Half-way through: the profile, a view's first plane, a later plane, a reference, a
    // manifest (the view's last write). Each run resumes the previous one's work.
    for kill_at in ["profile.json@1", ".plane@1", ".plane@12", "reference.plane@2", "manifest.json@2"] {
        let before = complete_views(&b);
        killed_during(&args, kill_at);
        // Only the view in progress was lost: the completed ones are still complete.
        assert!(complete_views(&b) >= before, "{kill_at}: a complete view was damaged");
    }
    for d in delays(7, 6, 5, 600) {
        killed_after(&args, d);
    }
    let done = complete_views(&b);
    let o = finish(&args);
    assert!(text(&o).contains(&format!("skipped {done} complete")), "only unfinished views are redone: {}", text(&o));
    assert_same_tree(&a, &b);
    std::fs::remove_dir_all(&root).unwrap();
}

#[test]
fn a_training_run_killed_anywhere_resumes_to_the_same_weights() {
    let root = tmpdir("train");
    let data = root.join("data");
    Dataset::new(&data, DatasetProfile::tiny()).unwrap().build(Shard::ALL, &|_| {}).unwrap();
    let args = |run: &Path, models: &Path| {
        ["train", "--profile", "tiny", "--data", s(&data), "--run-dir", s(run), "--models", s(models)]
            .map(str::to_string)
            .to_vec()
    };
    let (a, b) = (root.join("straight"), root.join("killed"));
    let straight = args(&a.join("run"), &a.join("models"));
    finish(&straight.iter().map(String::as_str).collect::<Vec<_>>());
    let resumed = args(&b.join("run"), &b.join("models"));
    let resumed: Vec<&str> = resumed.iter().map(String::as_str).collect();
    // Checkpoints (the first, and mid-run), a phase's exported networks, the loss curves,
    // and the final export to the models directory.
    for kill_at in [
        "checkpoint.safetensors@1",
        "checkpoint.safetensors@3",
        "stage1-denoiser.safetensors@1",
        "losses.png@2",
        "losses.csv@2",
        "checkpoint.safetensors@2",
        "sampling-map.manifest.json@1",
    ] {
        killed_during(&resumed, kill_at);
    }
    finish(&resumed);
    assert_same_tree(&a, &b);

    // Killed at random moments from the start.
    let c = root.join("random");
    let random = args(&c.join("run"), &c.join("models"));
    let random: Vec<&str> = random.iter().map(String::as_str).collect();
    let mut kills = 0;
    for d in delays(11, 8, 20, 1500) {
        kills += killed_after(&random, d) as usize;
    }
    assert!(kills > 0, "no random kill landed");
    finish(&random);
    assert_same_tree(&a, &c);
    std::fs::remove_dir_all(&root).unwrap();
}

#[test]
fn reproduce_table1_killed_anywhere_resumes_to_the_same_cache_and_table() {
    let root = tmpdir("table1");
    let (data, models) = (root.join("data"), root.join("models"));
    Dataset::new(&data, DatasetProfile::tiny()).unwrap().build(Shard::ALL, &|_| {}).unwrap();
    Models::write_untrained(&models, 1).unwrap();
    let args = |out: &Path| {
        ["reproduce-table1", "--profile", "tiny", "--weights", s(&models), "--data", s(&data), "--out", s(out)]
            .into_iter()
            .chain(["--eq-max-spp", "3"])
            .map(str::to_string)
            .collect::<Vec<_>>()
    };
    let (a, b) = (root.join("straight"), root.join("killed"));
    let straight = args(&a);
    finish(&straight.iter().map(String::as_str).collect::<Vec<_>>());
    let resumed = args(&b);
    let resumed: Vec<&str> = resumed.iter().map(String::as_str).collect();
    // Half-way through the first view's cache entry, then the second's.
    killed_during(&resumed, "views/proc-1000000000.json@1");
    killed_during(&resumed, "views/proc-1000000001.json@1");
    for d in delays(5, 3, 50, 1500) {
        killed_after(&resumed, d);
    }
    let o = finish(&resumed);
    assert!(!text(&o).contains("damaged cache entry"), "a killed write was read back: {}", text(&o));
    assert_same_tree(&a.join("views"), &b.join("views"));
    for f in ["table1.csv", "per-view.csv"] {
        assert_eq!(csv_without_timings(&a.join(f)), csv_without_timings(&b.join(f)), "{f} differs");
    }

    // A damaged cache entry is named, not trusted, and recomputed to the same result.
    let entry = b.join("views/proc-1000000000.json");
    let good = std::fs::read(&entry).unwrap();
    let text_entry = String::from_utf8(good.clone()).unwrap();
    let at = text_entry.find("\"rmse\": ").expect("an rMSE in the entry") + 8;
    let mut bad = good.clone();
    bad[at] = if bad[at] == b'1' { b'2' } else { b'1' };
    std::fs::write(&entry, &bad).unwrap();
    let o = finish(&resumed);
    let t = text(&o);
    assert!(t.contains("proc-1000000000.json") && t.contains("damaged cache entry"), "{t}");
    assert_eq!(comparable(&entry), comparable(&a.join("views/proc-1000000000.json")));
    std::fs::remove_dir_all(&root).unwrap();
}
