//! Tidy checks of the tree as a whole, run as ordinary tests under `cargo test`:
//! the project speaks of itself alone (history is told by date, run name or commit id),
//! `docs/results/` holds exactly what `tools/regenerate_results.sh` remakes, and
//! `docs/ARCHITECTURE.md` names every command and crate with each crate's true edges.
//!
//! Each test skips (with a message) only when a file it reads is absent; a violation fails.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};
use std::process::Command;

fn workspace_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).parent().expect("xtask sits in the workspace root").to_path_buf()
}

/// The word the tree must not use, built from pieces so that this file does not hold it.
fn forbidden_word() -> String {
    ["ses", "sion"].concat()
}

/// The tracked files (`git ls-files`), or, without git, every file under the root but
/// `target/` and `.git/`.
fn tracked_files(root: &Path) -> Vec<PathBuf> {
    if let Ok(out) = Command::new("git").args(["ls-files", "-z"]).current_dir(root).output() {
        if out.status.success() {
            return out
                .stdout
                .split(|&b| b == 0)
                .filter(|p| !p.is_empty())
                .map(|p| PathBuf::from(String::from_utf8_lossy(p).into_owned()))
                .collect();
        }
    }
    fn walk(root: &Path, dir: &Path, out: &mut Vec<PathBuf>) {
        for entry in std::fs::read_dir(dir).expect("readable dir").flatten() {
            let path = entry.path();
            let name = entry.file_name();
            if path.is_dir() {
                if name != "target" && name != ".git" {
                    walk(root, &path, out);
                }
            } else {
                out.push(path.strip_prefix(root).unwrap().to_path_buf());
            }
        }
    }
    let mut out = Vec::new();
    walk(root, root, &mut out);
    out
}

/// The first offence in `text` (ASCII case-insensitive): the forbidden word, or "issue"
/// followed (after spaces or `#`) by a digit. Returns the line number and the line.
fn offence(text: &[u8], word: &[u8]) -> Option<(usize, String)> {
    let lower: Vec<u8> = text.iter().map(u8::to_ascii_lowercase).collect();
    let issue = b"issue";
    let mut hit = None;
    for i in 0..lower.len() {
        if lower[i..].starts_with(word) {
            hit = Some(i);
            break;
        }
        if lower[i..].starts_with(issue) {
            let mut j = i + issue.len();
            while j < lower.len() && (lower[j] == b' ' || lower[j] == b'#') {
                j += 1;
            }
            if j < lower.len() && lower[j].is_ascii_digit() {
                hit = Some(i);
                break;
            }
        }
    }
    let i = hit?;
    let line_no = text[..i].iter().filter(|&&b| b == b'\n').count() + 1;
    let start = text[..i].iter().rposition(|&b| b == b'\n').map_or(0, |p| p + 1);
    let end = text[i..].iter().position(|&b| b == b'\n').map_or(text.len(), |p| i + p);
    let line = String::from_utf8_lossy(&text[start..end.min(start + 200)]).into_owned();
    Some((line_no, line))
}

#[test]
fn the_offence_finder_finds_both_forms_and_nothing_else() {
    let word = forbidden_word();
    let w = word.as_bytes();
    let issue = ["Iss", "ue"].concat();
    assert_eq!(offence(format!("a\nthe {} of x\n", word.to_uppercase()).as_bytes(), w).unwrap().0, 2);
    assert_eq!(offence(format!("see {issue} 15 there").as_bytes(), w).unwrap().0, 1);
    assert_eq!(offence(format!("see {issue} #4").as_bytes(), w).unwrap().0, 1);
    assert_eq!(offence(format!("a\nb\nsee {}7", issue.to_lowercase()).as_bytes(), w).unwrap().0, 3);
    assert!(offence(format!("an {issue} with 2 views; {issue}s: none").as_bytes(), w).is_none());
}

#[test]
fn the_tree_speaks_of_itself_alone() {
    let root = workspace_root();
    let word = forbidden_word();
    let mut offences = Vec::new();
    for file in tracked_files(&root) {
        if file.to_string_lossy().to_ascii_lowercase().contains(&word) {
            offences.push(format!("{}: the file name", file.display()));
        }
        let Ok(bytes) = std::fs::read(root.join(&file)) else { continue };
        if let Some((line, text)) = offence(&bytes, word.as_bytes()) {
            offences.push(format!("{}:{line}: {}", file.display(), text.trim()));
        }
    }
    assert!(
        offences.is_empty(),
        "tell history by date, run name (`runs/NAME`) or commit id, and name no issue numbers:\n{}",
        offences.join("\n")
    );
}

/// The file names on the script's `# writes:` lines.
fn names_the_script_writes(script: &str) -> BTreeSet<String> {
    script
        .lines()
        .filter_map(|l| l.trim_start().strip_prefix("# writes:"))
        .flat_map(|l| l.split_whitespace())
        .map(|t| t.trim_matches(|c: char| "(),;`".contains(c)))
        .filter(|t| t.contains('.') && t.chars().all(|c| c.is_ascii_alphanumeric() || c == '-' || c == '.' || c == '_'))
        .map(str::to_string)
        .collect()
}

fn rust_sources(dir: &Path, out: &mut Vec<PathBuf>) {
    let Ok(entries) = std::fs::read_dir(dir) else { return };
    for entry in entries.flatten() {
        let path = entry.path();
        if path.is_dir() {
            rust_sources(&path, out);
        } else if path.extension().is_some_and(|e| e == "rs") {
            out.push(path);
        }
    }
}

#[test]
fn docs_results_holds_exactly_what_the_regeneration_script_writes() {
    let root = workspace_root();
    let Ok(script) = std::fs::read_to_string(root.join("tools/regenerate_results.sh")) else {
        eprintln!("tools/regenerate_results.sh is absent; skipping");
        return;
    };
    let results = root.join("docs/results");
    if !results.is_dir() {
        eprintln!("docs/results is absent; skipping");
        return;
    }
    let written = names_the_script_writes(&script);
    assert!(!written.is_empty(), "tools/regenerate_results.sh has no `# writes:` lines");

    // what docs/results holds: its tracked files (or, without git, the directory)
    let tracked: Vec<String> = tracked_files(&root)
        .iter()
        .filter_map(|p| p.strip_prefix("docs/results").ok().map(|r| r.to_string_lossy().into_owned()))
        .collect();
    let held: BTreeSet<String> = if tracked.is_empty() {
        std::fs::read_dir(&results).unwrap().flatten().map(|e| e.file_name().to_string_lossy().into_owned()).collect()
    } else {
        tracked.into_iter().collect()
    };
    let unwritten: Vec<_> = held.difference(&written).collect();
    assert!(
        unwritten.is_empty(),
        "docs/results holds files tools/regenerate_results.sh does not remake (move a snapshot into \
         docs/study.md with its commit, or add the step that writes it and its `# writes:` line): {unwritten:?}"
    );
    let missing: Vec<_> = written.difference(&held).collect();
    assert!(missing.is_empty(), "`# writes:` lines name files docs/results does not hold: {missing:?}");

    // each listed name is written by the script's own code or by a command's source
    let code: String = script.lines().filter(|l| !l.trim_start().starts_with('#')).collect::<Vec<_>>().join("\n");
    let mut sources = Vec::new();
    rust_sources(&root.join("xtask/src"), &mut sources);
    for krate in std::fs::read_dir(root.join("crates")).into_iter().flatten().flatten() {
        rust_sources(&krate.path().join("src"), &mut sources);
    }
    let source_text: String = sources.iter().filter_map(|p| std::fs::read_to_string(p).ok()).collect();
    for name in &written {
        let templated: String = {
            // outside-8spp.md is written as outside-${spp}spp.md
            let mut t = String::new();
            let mut in_digits = false;
            for c in name.chars() {
                if c.is_ascii_digit() && name.contains("spp") {
                    if !in_digits {
                        t.push_str("${spp}");
                    }
                    in_digits = true;
                } else {
                    t.push(c);
                    in_digits = false;
                }
            }
            t
        };
        assert!(
            code.contains(name.as_str())
                || code.contains(templated.as_str())
                || source_text.contains(&format!("\"{name}\"")),
            "{name} is on a `# writes:` line, but neither the script nor a command's source writes it"
        );
    }
}

/// `[dependencies]` of a Cargo.toml: the keys of that table.
fn dependencies(manifest: &str) -> BTreeSet<String> {
    let mut in_deps = false;
    let mut out = BTreeSet::new();
    for line in manifest.lines() {
        let line = line.trim();
        if line.starts_with('[') {
            in_deps = line == "[dependencies]";
            continue;
        }
        if in_deps && !line.is_empty() && !line.starts_with('#') {
            let key = line.split(['=', '.']).next().unwrap().trim();
            out.insert(key.to_string());
        }
    }
    out
}

fn package_name(manifest: &str) -> Option<String> {
    let mut in_package = false;
    for line in manifest.lines() {
        let line = line.trim();
        if line.starts_with('[') {
            in_package = line == "[package]";
        } else if in_package && line.starts_with("name") {
            return line.split('"').nth(1).map(str::to_string);
        }
    }
    None
}

/// The workspace members' directories, from the root Cargo.toml's `members = [...]`.
fn members(root_manifest: &str) -> Vec<String> {
    let start = root_manifest.find("members").expect("a [workspace] members list");
    let list = &root_manifest[start..];
    let list = &list[list.find('[').unwrap() + 1..list.find(']').unwrap()];
    list.split(',').map(|m| m.trim().trim_matches('"').to_string()).filter(|m| !m.is_empty()).collect()
}

/// The subcommands clap derives from `enum Command` in xtask/src/main.rs: a variant's
/// `#[command(name = "...")]`, else its name in kebab case.
fn xtask_commands(main_rs: &str) -> Vec<String> {
    let start = main_rs.find("enum Command {").expect("xtask's `enum Command`");
    let body = &main_rs[start..];
    let body = &body[..body.find("\n}").unwrap()];
    let mut commands = Vec::new();
    let mut pending_name = None;
    for line in body.lines().skip(1) {
        let line = line.trim();
        if let Some(rest) = line.strip_prefix("#[command(name = \"") {
            pending_name = rest.split('"').next().map(str::to_string);
        } else if line.starts_with(|c: char| c.is_ascii_uppercase()) {
            let ident: String = line.chars().take_while(|c| c.is_ascii_alphanumeric()).collect();
            let kebab = ident.chars().enumerate().fold(String::new(), |mut s, (i, c)| {
                if c.is_ascii_uppercase() && i > 0 {
                    s.push('-');
                }
                s.push(c.to_ascii_lowercase());
                s
            });
            commands.push(pending_name.take().unwrap_or(kebab));
        }
    }
    commands
}

#[test]
fn architecture_names_every_command_and_crate_with_its_true_edges() {
    let root = workspace_root();
    let (Ok(arch), Ok(main_rs), Ok(root_manifest)) = (
        std::fs::read_to_string(root.join("docs/ARCHITECTURE.md")),
        std::fs::read_to_string(root.join("xtask/src/main.rs")),
        std::fs::read_to_string(root.join("Cargo.toml")),
    ) else {
        eprintln!("docs/ARCHITECTURE.md, xtask/src/main.rs or Cargo.toml is absent; skipping");
        return;
    };

    let commands = xtask_commands(&main_rs);
    assert!(commands.len() >= 10 && commands.contains(&"reproduce-table1".to_string()), "parsed {commands:?}");
    let unnamed: Vec<_> = commands.iter().filter(|c| !arch.contains(&format!("`{c}`"))).collect();
    assert!(unnamed.is_empty(), "docs/ARCHITECTURE.md does not name these xtask commands: {unnamed:?}");

    let members = members(&root_manifest);
    let mut packages = BTreeMap::new();
    for member in &members {
        let manifest = std::fs::read_to_string(root.join(member).join("Cargo.toml")).expect("member manifest");
        packages.insert(member.clone(), (package_name(&manifest).expect("package name"), dependencies(&manifest)));
    }
    let workspace_names: BTreeSet<String> = packages.values().map(|(n, _)| n.clone()).collect();

    // the sections: "### `<member dir>`" up to the next heading of level 2 or 3
    let mut problems = Vec::new();
    for (member, (name, deps)) in &packages {
        let header = format!("### `{member}`");
        let Some(start) = arch.lines().position(|l| l.trim() == header) else {
            problems.push(format!("{name}: no section headed {header}"));
            continue;
        };
        let section: Vec<&str> =
            arch.lines().skip(start + 1).take_while(|l| !l.starts_with("## ") && !l.starts_with("### ")).collect();
        let stated: Vec<&str> = section.iter().filter_map(|l| l.trim().strip_prefix("Depends on:")).collect();
        let [stated] = stated[..] else {
            problems.push(format!("{name}: its section needs exactly one `Depends on: ...` line"));
            continue;
        };
        let stated = stated.trim().trim_end_matches('.');
        let stated: BTreeSet<String> = if stated == "no other workspace crate" {
            BTreeSet::new()
        } else {
            stated.split(',').map(|d| d.trim().to_string()).collect()
        };
        let actual: BTreeSet<String> = deps.intersection(&workspace_names).cloned().collect();
        if stated != actual {
            problems.push(format!("{name}: ARCHITECTURE says it depends on {stated:?}, Cargo.toml on {actual:?}"));
        }
    }
    assert!(problems.is_empty(), "docs/ARCHITECTURE.md against the code:\n{}", problems.join("\n"));
}
