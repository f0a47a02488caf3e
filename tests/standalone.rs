//! The repository stands alone: nothing in it may send the reader to files outside it (the
//! development digest of the thesis, the sibling `shared` folder), to issue numbers of the
//! development tracker, or to paths of a development machine. Cite the thesis (e.g. "thesis
//! ch.3 eq.29") or a page of the guide (`docs/`) instead.

use std::path::{Path, PathBuf};

/// Folders and files that are checked, relative to the repository root.
const CHECKED: &[&str] = &[
    "src",
    "tests",
    "shaders",
    "docs",
    "examples",
    "python",
    "benches",
    "scenarios",
    "urdf",
    "fuzz",
    "README.md",
    "CHANGELOG.md",
];

/// Built from pieces so that this file does not match itself.
fn patterns() -> Vec<(String, &'static str)> {
    vec![
        (
            ["SPEC", " §"].concat(),
            "a section of the private thesis digest",
        ),
        (["SPEC", ".md"].concat(), "the private thesis digest"),
        (
            ["..", "/shared"].concat(),
            "a folder outside the repository",
        ),
        (["/work", "/"].concat(), "a development-machine path"),
        (["/home", "/"].concat(), "a development-machine path"),
    ]
}

fn files(p: &Path, out: &mut Vec<PathBuf>) {
    let name = p.file_name().and_then(|n| n.to_str()).unwrap_or("");
    if p.is_dir() {
        // build output of the guide, cargo and Python caches
        if ["target", "book", "__pycache__", ".venv", "node_modules"].contains(&name) {
            return;
        }
        for e in std::fs::read_dir(p).unwrap().flatten() {
            files(&e.path(), out);
        }
    } else if p.is_file() {
        out.push(p.to_path_buf());
    }
}

/// The word for a tracker entry followed by its number ("… 15", "…-10").
fn issue_number(line: &str) -> bool {
    let lower = line.to_lowercase();
    let mut rest = lower.as_str();
    while let Some(i) = rest.find("issue") {
        let after = &rest[i + 5..];
        let after = after.strip_prefix([' ', '-', '#']).unwrap_or(after);
        if after.starts_with(|c: char| c.is_ascii_digit()) {
            return true;
        }
        rest = &rest[i + 5..];
    }
    false
}

#[test]
fn no_references_outside_the_repository() {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    let mut all = Vec::new();
    for c in CHECKED {
        files(&root.join(c), &mut all);
    }
    assert!(all.len() > 50, "found only {} files to check", all.len());
    let pats = patterns();
    let mut bad = Vec::new();
    for f in &all {
        let Ok(text) = std::fs::read_to_string(f) else {
            continue; // binary (images, fonts)
        };
        let rel = f.strip_prefix(&root).unwrap_or(f).display().to_string();
        for (n, line) in text.lines().enumerate() {
            for (p, what) in &pats {
                if line.contains(p.as_str()) {
                    bad.push(format!("{rel}:{}: {what} ({p:?})", n + 1));
                }
            }
            if issue_number(line) {
                bad.push(format!("{rel}:{}: an issue number", n + 1));
            }
        }
    }
    assert!(
        bad.is_empty(),
        "{} reference(s) outside the repository; cite the thesis (\"thesis ch.3 eq.29\") or a \
         guide page instead:\n{}",
        bad.len(),
        bad.join("\n")
    );
}

#[test]
fn the_issue_detector_detects() {
    let word = ["iss", "ue"].concat();
    assert!(issue_number(&format!("see {word} 15 part 6")));
    assert!(issue_number(&format!("({} 5)", word.to_uppercase())));
    assert!(issue_number(&format!("{word}-10-fast.md")));
    assert!(!issue_number(&format!("the {word} is the step size")));
    assert!(!issue_number(&format!("no {word}s")));
}
