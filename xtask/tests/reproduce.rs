//! End to end: `cargo xtask reproduce-table1` on a tiny dataset with untrained networks
//! (the numbers mean nothing; the plumbing is what is checked), its resume from the cache,
//! the missing-weights error, and `render --adaptive`.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use dasr_eval::Models;
use dasr_simulator::dataset::{Dataset, DatasetProfile, Shard};

fn tmpdir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("dasr-xtask-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn xtask(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_xtask")).args(args).output().expect("xtask runs")
}

fn text(o: &Output) -> String {
    format!("{}\n{}", String::from_utf8_lossy(&o.stdout), String::from_utf8_lossy(&o.stderr))
}

/// Every line of a table1.csv without its s/view column (column 7, the only timing).
fn untimed(csv: &str) -> Vec<String> {
    csv.lines().map(|l| l.split(',').enumerate().filter(|(i, _)| *i != 7).map(|(_, c)| c).collect()).collect()
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

#[test]
fn reproduce_table1_runs_on_a_tiny_dataset_and_resumes_from_its_cache() {
    let root = tmpdir("table1");
    let (data, models, out) = (root.join("data"), root.join("models"), root.join("results"));
    Dataset::new(&data, DatasetProfile::tiny()).unwrap().build(Shard::ALL, &|_| {}).unwrap();
    Models::write_untrained(&models, 1).unwrap();
    let args = [
        "reproduce-table1",
        "--profile",
        "tiny",
        "--weights",
        s(&models),
        "--data",
        s(&data),
        "--out",
        s(&out),
        "--eq-max-spp",
        "3",
    ];
    let first = xtask(&args);
    assert!(first.status.success(), "{}", text(&first));
    let stdout = String::from_utf8_lossy(&first.stdout);
    assert!(stdout.contains("| Ours | 4.00 |") && stdout.contains("6.26"), "{stdout}");
    assert_eq!(stdout.matches("rMSE x1e-3 variance").count(), 2, "two test views evaluated:\n{stdout}");
    for f in ["table1.md", "table1.csv", "per-view.csv", "index.md", "fig5-relative-rmse.png", "fig6-eq-histogram.png"]
    {
        assert!(out.join(f).is_file(), "{f} missing");
    }
    assert_eq!(std::fs::read_dir(out.join("views")).unwrap().count(), 2);
    let csv = std::fs::read_to_string(out.join("table1.csv")).unwrap();
    assert_eq!(csv.lines().count(), 6, "{csv}");

    // A second run evaluates nothing and writes the same table.
    let second = xtask(&args);
    assert!(second.status.success(), "{}", text(&second));
    assert_eq!(String::from_utf8_lossy(&second.stdout).matches("rMSE x1e-3 variance").count(), 0);
    assert_eq!(std::fs::read_to_string(out.join("table1.csv")).unwrap(), csv);

    // Exporting the Uniform inputs re-evaluates the views without an export; outside
    // scores of every view make a row of Table 1, of some views a warning naming the rest.
    let inputs = root.join("inputs");
    let mut with_export = args.to_vec();
    with_export.extend(["--export-inputs", s(&inputs)]);
    let third = xtask(&with_export);
    assert!(third.status.success(), "{}", text(&third));
    let names: Vec<String> =
        std::fs::read_dir(&inputs).unwrap().map(|e| e.unwrap().file_name().into_string().unwrap()).collect();
    assert_eq!(names.len(), 2);
    for n in &names {
        for f in ["spp04.exr", "reference.exr", "view.json"] {
            assert!(inputs.join(n).join(f).is_file(), "{n}/{f} missing");
        }
    }
    let again = std::fs::read_to_string(out.join("table1.csv")).unwrap();
    assert_eq!(untimed(&again), untimed(&csv), "the same inputs, the same table (timings aside)");
    // (the tiny dataset has no ground truth: its references are the stores', tag `store`;
    // a score made against another reference does not count)
    let scores = |second: &str| {
        format!(
            "view,denoiser,spp,rmse,reference,footprint_above\n{},OIDN,4,0.001,store,2\n{},OIDN,4,0.003,{second},1\n{},OIDN,8,9,store,0\n",
            names[0], names[1], names[1]
        )
    };
    std::fs::write(out.join("table1-oidn.csv"), scores("gt16-0123abcd4567ef89")).unwrap();
    let partial = xtask(&args);
    let t = text(&partial);
    assert!(
        t.contains("no OIDN score against the current reference for 1 of the 2 views") && t.contains(&names[1]),
        "{t}"
    );
    std::fs::write(out.join("table1-oidn.csv"), scores("store")).unwrap();
    let full = xtask(&args);
    assert!(full.status.success(), "{}", text(&full));
    let md = std::fs::read_to_string(out.join("table1.md")).unwrap();
    assert!(md.contains("| OIDN on Uniform's 4-spp inputs | 4.00 | 2.00 |"), "{md}");
    // the pixels above the footprint bound: none for dasr's kernel denoisers, OIDN's summed
    assert!(md.contains("Light created") && md.contains("Ours 0 (") && md.contains("; OIDN 3."), "{md}");

    // The other tables and plots run on the same data (tiny has no showcase scenes: they use
    // its first test views).
    let common = ["--profile", "tiny", "--weights", s(&models), "--data", s(&data), "--out", s(&out)];
    for (cmd, extra, file) in [
        ("reproduce-table2", vec![], "table2.md"),
        ("reproduce-table3", vec![], "table3.md"),
        ("convergence", vec!["--batches", "2"], "fig10-convergence.png"),
        ("bench", vec!["--budgets", "2,4", "--repeats", "1"], "bench.md"),
    ] {
        let mut a = vec![cmd];
        a.extend(common);
        a.extend(extra);
        let o = xtask(&a);
        assert!(o.status.success(), "{cmd}: {}", text(&o));
        assert!(out.join(file).is_file(), "{cmd}: {file} missing");
    }
    // Table 3 shows the outside scores per scene beside the methods
    let t3 = std::fs::read_to_string(out.join("table3.md")).unwrap();
    let oidn_cells = t3.lines().filter(|l| l.ends_with("| 1.00 |") || l.ends_with("| 3.00 |")).count();
    assert!(t3.contains("| OIDN on Uniform's inputs |") && oidn_cells == 2, "{t3}");
    std::fs::remove_file(out.join("table1-oidn.csv")).unwrap();
    let bench = std::fs::read_to_string(out.join("bench.csv")).unwrap();
    assert_eq!(bench.lines().count(), 1 + 2 * 2 * 4, "{bench}"); // 2 views x 2 budgets x 4 methods

    // The control: every method with Ours' denoiser re-evaluates (its own cache keys), says
    // so under the title and in the command, and the Ours row is unchanged.
    let mut one = args.to_vec();
    one.extend(["--one-denoiser", "ours"]);
    let control = xtask(&one);
    assert!(control.status.success(), "{}", text(&control));
    assert_eq!(String::from_utf8_lossy(&control.stdout).matches("rMSE x1e-3 variance").count(), 2);
    let md = std::fs::read_to_string(out.join("table1.md")).unwrap();
    assert!(md.contains("is denoised by Ours' denoiser** (`--one-denoiser ours`)"), "{md}");
    assert!(std::fs::read_to_string(out.join("index.md")).unwrap().contains("--one-denoiser ours"));
    let ours_row = |csv: &str| csv.lines().find(|l| l.starts_with("Ours,")).map(|l| untimed(l)).unwrap();
    assert_eq!(ours_row(&std::fs::read_to_string(out.join("table1.csv")).unwrap()), ours_row(&csv));
    // the other tables made so say it too
    for (cmd, file) in [("reproduce-table2", "table2.md"), ("reproduce-table3", "table3.md")] {
        let mut a = vec![cmd];
        a.extend(["--profile", "tiny", "--weights", s(&models), "--data", s(&data), "--out", s(&out)]);
        a.extend(["--one-denoiser", "ours"]);
        let o = xtask(&a);
        assert!(o.status.success(), "{cmd}: {}", text(&o));
        let t = std::fs::read_to_string(out.join(file)).unwrap();
        assert!(t.contains("(`--one-denoiser ours`)"), "{cmd}: {t}");
    }
    let bad = xtask(&[&one[..one.len() - 1], &["best"]].concat());
    assert!(!bad.status.success() && text(&bad).contains("unknown method 'best'"), "{}", text(&bad));

    // Other weights invalidate the cache.
    Models::write_untrained(&models, 2).unwrap();
    let third = xtask(&args);
    assert!(third.status.success(), "{}", text(&third));
    assert_eq!(String::from_utf8_lossy(&third.stdout).matches("rMSE x1e-3 variance").count(), 2);
    std::fs::remove_dir_all(&root).unwrap();
}

#[test]
fn missing_weights_say_how_to_make_them() {
    let root = tmpdir("missing");
    let o = xtask(&["reproduce-table1", "--profile", "tiny", "--weights", s(&root.join("none")), "--data", s(&root)]);
    assert!(!o.status.success());
    let t = text(&o);
    assert!(t.contains("sampling-map.safetensors") && t.contains("cargo xtask train"), "{t}");
    std::fs::remove_dir_all(&root).unwrap();
}

#[test]
fn render_adaptive_writes_the_denoised_image_the_noisy_render_and_the_map() {
    let root = tmpdir("adaptive");
    Models::write_untrained(&root.join("models"), 1).unwrap();
    let out = root.join("cb.exr");
    let o = xtask(&[
        "render",
        "showcase:cornell-box",
        "--adaptive",
        "--weights",
        s(&root.join("models")),
        "--width",
        "24",
        "--height",
        "16",
        "--max-depth",
        "3",
        "--out",
        s(&out),
    ]);
    assert!(o.status.success(), "{}", text(&o));
    for f in ["cb.exr", "cb.png", "cb.noisy.exr", "cb.noisy.png", "cb.map.exr", "cb.map.png"] {
        assert!(root.join(f).is_file(), "{f} missing");
    }
    // The noisy render holds 1 + 3 spp on average, exactly.
    let noisy = dasr_render::output::read_exr_buffers(&root.join("cb.noisy.exr")).unwrap();
    assert_eq!(noisy.spp.iter().sum::<u32>(), 4 * 24 * 16);
    let map = dasr_render::output::read_exr(&root.join("cb.map.exr")).unwrap();
    let map = map.channel("Y", &root.join("cb.map.exr")).unwrap();
    assert_eq!(map.iter().sum::<f32>(), 3.0 * 24.0 * 16.0);
    // --sampler variance: the baseline's map (another map, the same budget) and its denoiser
    let models = root.join("models");
    let args = |extra: &[&str]| {
        let mut a = vec!["render", "showcase:cornell-box", "--weights", s(&models)];
        a.extend_from_slice(&["--width", "24", "--height", "16", "--max-depth", "3", "--out", s(&out)]);
        a.extend_from_slice(extra);
        xtask(&a)
    };
    let o = args(&["--adaptive", "--sampler", "variance"]);
    assert!(o.status.success() && text(&o).contains("variance's map and denoiser"), "{}", text(&o));
    let variance = dasr_render::output::read_exr(&root.join("cb.map.exr")).unwrap();
    let variance = variance.channel("Y", &root.join("cb.map.exr")).unwrap();
    assert_eq!(variance.iter().sum::<f32>(), 3.0 * 24.0 * 16.0);
    assert_ne!(variance, map);
    let o = args(&["--sampler", "variance"]);
    assert!(!o.status.success() && text(&o).contains("--adaptive"), "{}", text(&o));
    std::fs::remove_dir_all(&root).unwrap();
}

#[test]
fn render_denoise_writes_the_uniform_denoisers_output_beside_the_render() {
    let root = tmpdir("denoise");
    let models = root.join("models");
    Models::write_untrained(&models, 1).unwrap();
    let out = root.join("cb.exr");
    let args = |extra: &[&str]| {
        let mut a = vec!["render", "showcase:cornell-box", "--spp", "4", "--width", "24", "--height", "16"];
        a.extend_from_slice(&["--max-depth", "3", "--weights", s(&models), "--out", s(&out)]);
        a.extend_from_slice(extra);
        xtask(&a)
    };
    let o = args(&["--denoise"]);
    assert!(o.status.success(), "{}", text(&o));
    let d = dasr_render::output::read_exr(&root.join("cb.denoised.exr")).unwrap();
    for c in ["R", "G", "B"] {
        let v = d.channel(c, &root.join("cb.denoised.exr")).unwrap();
        assert_eq!(v.len(), 24 * 16);
        assert!(v.iter().all(|x| x.is_finite() && *x >= 0.0), "{c}");
    }
    assert!(root.join("cb.denoised.png").is_file() && out.is_file());
    // --denoiser ours: the same render through Ours' denoiser (another network, another image).
    let o = args(&["--denoise", "--denoiser", "ours"]);
    assert!(o.status.success() && text(&o).contains("ours denoiser"), "{}", text(&o));
    let ours = dasr_render::output::read_exr(&root.join("cb.denoised.exr")).unwrap();
    let p = root.join("cb.denoised.exr");
    assert_ne!(ours.channel("R", &p).unwrap(), d.channel("R", &p).unwrap());
    let o = args(&["--denoiser", "ours"]);
    assert!(!o.status.success() && text(&o).contains("--denoise"), "{}", text(&o));
    let o = args(&["--denoise", "--denoiser", "oracle"]);
    assert!(!o.status.success() && text(&o).contains("unknown method 'oracle'"), "{}", text(&o));
    // --denoise and --adaptive are two different pipelines
    let o = args(&["--denoise", "--adaptive"]);
    assert!(!o.status.success());
    assert!(text(&o).contains("--adaptive"), "{}", text(&o));
    std::fs::remove_dir_all(&root).unwrap();
}

#[test]
fn ground_truth_refines_and_headroom_scores_and_exports_on_a_tiny_dataset() {
    let root = tmpdir("headroom");
    let (data, models, out, export) = (root.join("data"), root.join("models"), root.join("out"), root.join("export"));
    Dataset::new(&data, DatasetProfile::tiny()).unwrap().build(Shard::ALL, &|_| {}).unwrap();
    Models::write_untrained(&models, 1).unwrap();
    let denoiser = models.join("denoiser-uniform.safetensors");
    let none = root.join("none.csv");
    let headroom = |extra: &[&str]| {
        let spec = format!("untrained={}", s(&denoiser));
        let mut a = vec!["headroom", "--profile", "tiny", "--data", s(&data), "--out", s(&out), "--denoiser", &spec];
        a.extend_from_slice(&["--outside", s(&none)]);
        a.extend_from_slice(extra);
        xtask(&a)
    };
    // Table 1 before any ground truth: what a fresh clone prints.
    let table1 = |out: &Path, extra: &[&str]| {
        let mut a = vec!["reproduce-table1", "--profile", "tiny", "--weights", s(&models), "--data", s(&data)];
        a.extend_from_slice(&["--out", s(out)]);
        a.extend_from_slice(extra);
        let o = xtask(&a);
        assert!(o.status.success(), "{}", text(&o));
        (
            untimed(&std::fs::read_to_string(out.join("table1.csv")).unwrap()),
            std::fs::read_to_string(out.join("table1.md")).unwrap(),
        )
    };
    let (fresh, fresh_md) = table1(&root.join("t1-fresh"), &[]);
    assert!(fresh_md.contains("each view's store reference"), "{fresh_md}");

    // Without ground truth, every view is named and left out of the means.
    let o = headroom(&[]);
    assert!(o.status.success(), "{}", text(&o));
    let md = std::fs::read_to_string(out.join("headroom.md")).unwrap();
    assert!(md.contains("no ground truth") && md.contains("| untrained |"), "{md}");
    // ... and with --store-references scored against the stores' references, saying so
    let o = headroom(&["--store-references"]);
    assert!(o.status.success(), "{}", text(&o));
    let md = std::fs::read_to_string(out.join("headroom.md")).unwrap();
    let row = md.lines().find(|l| l.starts_with("| untrained |")).unwrap_or_else(|| panic!("{md}"));
    assert!(row.ends_with("| 2 |") && !md.contains("no ground truth"), "{md}");
    assert!(md.contains("`--store-references`"), "{md}");
    // --split validation scores the validation views instead (tiny has one), naming them so
    let o = headroom(&["--store-references", "--split", "validation"]);
    assert!(o.status.success(), "{}", text(&o));
    let md = std::fs::read_to_string(out.join("headroom.md")).unwrap();
    let row = md.lines().find(|l| l.starts_with("| untrained |")).unwrap_or_else(|| panic!("{md}"));
    assert!(row.ends_with("| 1 |") && md.contains("on 1 validation views"), "{md}");
    let o = headroom(&["--split", "validate"]);
    assert_eq!(o.status.code(), Some(2), "{}", text(&o));
    assert!(text(&o).contains("unknown split 'validate'"), "{}", text(&o));

    let gt = ["ground-truth", "--profile", "tiny", "--data", s(&data), "--half-spp", "16", "--max-half-spp", "32"];
    let mut a = gt.to_vec();
    a.extend_from_slice(&["--denoiser", s(&denoiser)]);
    let o = xtask(&a);
    assert!(o.status.success(), "{}", text(&o));
    let first = String::from_utf8_lossy(&o.stdout).to_string();
    assert!(first.contains("| proc-"), "{first}");
    // A rerun renders nothing more: same table.
    let again = xtask(&a);
    assert!(again.status.success(), "{}", text(&again));
    let table = |t: &str| t.lines().filter(|l| l.starts_with("| proc-")).map(String::from).collect::<Vec<_>>();
    assert_eq!(table(&first), table(&String::from_utf8_lossy(&again.stdout)));

    // A ground truth made for another store of the view is replaced, not used.
    let gt_dir = std::fs::read_dir(
        data.join(std::fs::read_dir(&data).unwrap().next().unwrap().unwrap().file_name()).join("test"),
    )
    .unwrap()
    .next()
    .unwrap()
    .unwrap()
    .path()
    .join("ground-truth");
    let manifest = gt_dir.join("manifest.json");
    let json = std::fs::read_to_string(&manifest).unwrap();
    let mut m: serde_json::Value = serde_json::from_str(&json).unwrap();
    m["config_key"] = "another-store".into();
    std::fs::write(&manifest, serde_json::to_string(&m).unwrap()).unwrap();
    let o = xtask(&a);
    assert!(o.status.success(), "{}", text(&o));
    assert!(text(&o).contains("refining it again"), "{}", text(&o));
    assert_eq!(table(&first), table(&String::from_utf8_lossy(&o.stdout)), "the same ground truth again");

    // With ground truth, Table 1 scores against it; `--store-references` prints the fresh
    // clone's table again, bit for bit but for the timings.
    let (refined, refined_md) = table1(&root.join("t1-refined"), &[]);
    assert!(refined_md.contains("2 of 2 views use their ground truth"), "{refined_md}");
    assert_ne!(refined, fresh);
    let (store, store_md) = table1(&root.join("t1-store"), &["--store-references"]);
    assert_eq!(store, fresh, "--store-references is the table made before any ground truth");
    assert!(store_md.contains("each view's store reference"), "{store_md}");

    let o = headroom(&["--export", s(&export)]);
    assert!(o.status.success(), "{}", text(&o));
    let csv = std::fs::read_to_string(out.join("headroom.csv")).unwrap();
    // tiny stores hold 1..8 spp: four counts for each of two views
    assert_eq!(csv.lines().count(), 1 + 2 * 4, "{csv}");
    assert!(out.join("headroom.png").is_file());
    let views: Vec<_> = std::fs::read_dir(&export).unwrap().map(|e| e.unwrap().path()).collect();
    assert_eq!(views.len(), 2);
    for v in &views {
        for f in ["reference.exr", "spp01.exr", "spp08.exr", "view.json"] {
            assert!(v.join(f).is_file(), "{} has no {f}", v.display());
        }
        let meta: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(v.join("view.json")).unwrap()).unwrap();
        assert!(meta["reference_error"].as_f64().is_some_and(|e| e.is_finite() && e >= 0.0), "{meta}");
    }

    // Bias and variance from the two independent renders, with an outside denoiser's split
    // read back where it names the view's current reference.
    let bv_export = root.join("bv-export");
    let splits = root.join("oidn-splits.csv");
    let mut rows = String::from("view,denoiser,spp,bias,variance,reference\n");
    for v in &views {
        let meta: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(v.join("view.json")).unwrap()).unwrap();
        let (name, tag) = (meta["view"].as_str().unwrap(), meta["reference"].as_str().unwrap());
        for spp in [1, 2, 4, 8] {
            rows.push_str(&format!("{name},OIDN,{spp},0.002,0.001,{tag}\n"));
        }
    }
    std::fs::write(&splits, &rows).unwrap();
    let o = headroom(&["--bias-variance", "--export", s(&bv_export), "--outside-bias-variance", s(&splits)]);
    assert!(o.status.success(), "{}", text(&o));
    let md = std::fs::read_to_string(out.join("bias-variance.md")).unwrap();
    assert!(md.contains("| untrained |") && md.contains("| OIDN | 2.00 / 1.00 |"), "{md}");
    let csv = std::fs::read_to_string(out.join("bias-variance.csv")).unwrap();
    assert_eq!(csv.lines().count(), 1 + 2 * 2 * 4, "{csv}");
    for line in csv.lines().skip(1).filter(|l| l.contains(",untrained,")) {
        let f: Vec<f64> = line.split(',').skip(3).map(|x| x.parse().unwrap()).collect();
        assert!(f.iter().all(|x| x.is_finite()) && f[1] >= 0.0, "{line}");
    }
    for v in std::fs::read_dir(&bv_export).unwrap() {
        assert!(v.unwrap().path().join("spp04-alt1.exr").is_file());
    }
    // a malformed outside line is an error naming the file and line
    std::fs::write(&splits, "view,denoiser,spp,bias,variance,reference\nproc-x,OIDN,four,1,1,t\n").unwrap();
    let o = headroom(&["--bias-variance", "--outside-bias-variance", s(&splits)]);
    assert!(!o.status.success() && text(&o).contains("oidn-splits.csv:2"), "{}", text(&o));

    // A weight file whose directory runs its denoisers as the flips' mean is scored so, and
    // its row says it (another network output: other numbers).
    let one_pass = std::fs::read_to_string(out.join("headroom.csv")).unwrap();
    std::fs::write(models.join("inference.json"), r#"{"self_ensemble": "flips"}"#).unwrap();
    let o = headroom(&[]);
    assert!(o.status.success(), "{}", text(&o));
    let md = std::fs::read_to_string(out.join("headroom.md")).unwrap();
    assert!(md.contains("| untrained + flips' mean |"), "{md}");
    let flips = std::fs::read_to_string(out.join("headroom.csv")).unwrap();
    let scores = |csv: &str| csv.lines().skip(1).map(|l| l.split(',').nth(3).unwrap().to_string()).collect::<Vec<_>>();
    assert_eq!(scores(&one_pass).len(), scores(&flips).len());
    assert_ne!(scores(&one_pass), scores(&flips));
    std::fs::remove_dir_all(&root).unwrap();
}

#[test]
fn oracle_map_scores_every_test_view_and_its_uniform_row_is_table1_s_with_ours_denoiser() {
    let root = tmpdir("oracle");
    let (data, models, out) = (root.join("data"), root.join("models"), root.join("out"));
    Dataset::new(&data, DatasetProfile::tiny()).unwrap().build(Shard::ALL, &|_| {}).unwrap();
    Models::write_untrained(&models, 1).unwrap();
    let common = ["--profile", "tiny", "--weights", s(&models), "--data", s(&data), "--out", s(&out)];
    let mut a = vec!["oracle-map", "--powers", "1", "--uniform-fractions", "0.25"];
    a.extend_from_slice(&common);
    let o = xtask(&a);
    assert!(o.status.success(), "{}", text(&o));
    let csv = std::fs::read_to_string(out.join("oracle-map.csv")).unwrap();
    let rows: Vec<Vec<&str>> = csv.lines().skip(1).map(|l| l.split(',').collect()).collect();
    assert_eq!(csv.lines().next().unwrap(), "view,uniform,ours_map,oracle_p1_u0.25", "{csv}");
    assert_eq!(rows.len(), 2, "{csv}");
    let md = std::fs::read_to_string(out.join("oracle-map.md")).unwrap();
    assert!(md.contains("| uniform |") && md.contains("| oracle p = 1, u = 0.25 |"), "{md}");
    // Uniform with Ours' denoiser is Table 1's control on the same render.
    let mut t = vec!["reproduce-table1", "--one-denoiser", "ours", "--eq-max-spp", "3"];
    t.extend_from_slice(&common);
    let o = xtask(&t);
    assert!(o.status.success(), "{}", text(&o));
    let per_view = std::fs::read_to_string(out.join("per-view.csv")).unwrap();
    let header: Vec<&str> = per_view.lines().next().unwrap().split(',').collect();
    let col = header.iter().position(|h| *h == "rmse").unwrap_or_else(|| panic!("{header:?}"));
    for r in &rows {
        let prefix = format!("{},uniform,", r[0]);
        let line = per_view.lines().find(|l| l.starts_with(&prefix)).unwrap_or_else(|| panic!("{per_view}"));
        let want: f64 = line.split(',').nth(col).unwrap().parse().unwrap();
        let got: f64 = r[1].parse().unwrap();
        assert!((got - want).abs() <= 1e-6 * want.abs().max(1e-12), "{}: {got} {want}", r[0]);
    }
    std::fs::remove_dir_all(&root).unwrap();
}
