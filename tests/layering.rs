//! The files of `src/` form layers: a file that uses another is not used by it. A pair of
//! files that import each other (through `crate::…`, `super::…` or `self::…` paths, `use` trees
//! included) is an import circle; this test lists them and allows at most the one that is left
//! (`dynamics::compiled` ↔ `dynamics::flexible`: the compiled model's flexible-link block and
//! the flexible-link model that builds on the compiled model's layout). Parent ↔ child
//! references (a `mod.rs` and the files it declares) are not circles.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

/// Module path (`batch::gpu::pack`, "" for the crate root) → file.
fn modules(root: &Path) -> BTreeMap<String, PathBuf> {
    fn walk(dir: &Path, root: &Path, out: &mut BTreeMap<String, PathBuf>) {
        let mut entries: Vec<_> = std::fs::read_dir(dir)
            .unwrap_or_else(|e| panic!("{}: {e}", dir.display()))
            .flatten()
            .map(|e| e.path())
            .collect();
        entries.sort();
        for p in entries {
            if p.is_dir() {
                walk(&p, root, out);
            } else if p.extension().is_some_and(|e| e == "rs") {
                let rel = p.strip_prefix(root).expect("under root").with_extension("");
                let mut segs: Vec<String> = rel
                    .components()
                    .map(|c| c.as_os_str().to_string_lossy().to_string())
                    .collect();
                if matches!(
                    segs.last().map(String::as_str),
                    Some("mod" | "lib" | "main")
                ) {
                    segs.pop();
                }
                out.insert(segs.join("::"), p);
            }
        }
    }
    let mut out = BTreeMap::new();
    walk(root, root, &mut out);
    out
}

/// The source without comments and with string literals emptied (a path in a message or a
/// doc comment is no import).
fn code_of(src: &str) -> String {
    let mut out = String::with_capacity(src.len());
    let b: Vec<char> = src.chars().collect();
    let mut i = 0;
    while i < b.len() {
        let c = b[i];
        let next = b.get(i + 1).copied();
        if c == '/' && next == Some('/') {
            while i < b.len() && b[i] != '\n' {
                i += 1;
            }
        } else if c == '/' && next == Some('*') {
            i += 2;
            while i + 1 < b.len() && !(b[i] == '*' && b[i + 1] == '/') {
                i += 1;
            }
            i += 2;
        } else if c == '"' {
            out.push_str("\"\"");
            i += 1;
            while i < b.len() && b[i] != '"' {
                if b[i] == '\\' {
                    i += 1;
                }
                i += 1;
            }
            i += 1;
        } else if c == '\'' && b.get(i + 2) == Some(&'\'') {
            // A char literal such as '{' (lifetimes have no closing quote).
            out.push_str("' '");
            i += 3;
        } else if c == '\'' && next == Some('\\') {
            out.push_str("' '");
            i += 2;
            while i < b.len() && b[i] != '\'' {
                i += 1;
            }
            i += 1;
        } else {
            out.push(c);
            i += 1;
        }
    }
    out
}

/// The paths of a `use` tree (`a::{b, c::{d, e as f}}` → `a::b`, `a::c::d`, `a::c::e`).
fn expand(tree: &str) -> Vec<String> {
    let tree: String = tree.chars().filter(|c| !c.is_whitespace()).collect();
    let Some(open) = tree.find('{') else {
        return vec![tree.split("as").next().unwrap_or("").to_string()];
    };
    let close = tree.rfind('}').unwrap_or(tree.len());
    let (prefix, inner) = (&tree[..open], &tree[open + 1..close]);
    let mut parts = vec![String::new()];
    let mut depth = 0;
    for ch in inner.chars() {
        match ch {
            '{' => depth += 1,
            '}' => depth -= 1,
            _ => {}
        }
        if ch == ',' && depth == 0 {
            parts.push(String::new());
        } else if let Some(p) = parts.last_mut() {
            p.push(ch);
        }
    }
    parts
        .iter()
        .filter(|p| !p.is_empty())
        .flat_map(|p| expand(p))
        .map(|p| format!("{prefix}{p}"))
        .collect()
}

/// Every `crate`/`super`/`self` path of a file's code: `use` trees expanded, plus the paths
/// written in place (`crate::a::b::f(…)`).
fn paths_of(code: &str) -> Vec<String> {
    let mut out = Vec::new();
    let mut rest = code;
    while let Some(k) = rest.find("use ") {
        let before = rest[..k].chars().last();
        let after = &rest[k + 4..];
        if before.is_none_or(|c| !(c.is_alphanumeric() || c == '_'))
            && let Some(end) = after.find(';')
        {
            out.extend(expand(&after[..end]));
        }
        rest = after;
    }
    let chars: Vec<char> = code.chars().collect();
    let word = |c: char| c.is_alphanumeric() || c == '_';
    let mut i = 0;
    while i < chars.len() {
        let starts = ["crate::", "super::", "self::"].iter().find(|s| {
            let s: Vec<char> = s.chars().collect();
            chars[i..].starts_with(&s) && (i == 0 || !word(chars[i - 1]))
        });
        if starts.is_some() {
            let mut j = i;
            while j < chars.len() && (word(chars[j]) || chars[j] == ':') {
                j += 1;
            }
            out.push(chars[i..j].iter().collect::<String>());
            i = j;
        } else {
            i += 1;
        }
    }
    out
}

/// The import circles of `src/` (pairs of files, each using the other).
fn circles(root: &Path) -> BTreeSet<(String, String)> {
    let mods = modules(root);
    let mut edges: BTreeSet<(String, String)> = BTreeSet::new();
    for (m, file) in &mods {
        let cur: Vec<&str> = if m.is_empty() {
            vec![]
        } else {
            m.split("::").collect()
        };
        let code = code_of(&std::fs::read_to_string(file).expect("readable"));
        for path in paths_of(&code) {
            let mut segs: Vec<&str> = path.split("::").filter(|s| !s.is_empty()).collect();
            let mut base: Vec<&str> = match segs.first() {
                Some(&"crate") => {
                    segs.remove(0);
                    vec![]
                }
                Some(&"self") => {
                    segs.remove(0);
                    cur.clone()
                }
                Some(&"super") => cur.clone(),
                _ => continue,
            };
            while segs.first() == Some(&"super") {
                segs.remove(0);
                base.pop();
            }
            base.extend(segs);
            // The longest prefix that is a file.
            let target = (1..=base.len())
                .rev()
                .map(|k| base[..k].join("::"))
                .find(|t| mods.contains_key(t));
            if let Some(t) = target {
                let related = t == *m
                    || m.starts_with(&format!("{t}::"))
                    || t.starts_with(&format!("{m}::"))
                    || m.is_empty();
                if !related {
                    edges.insert((m.clone(), t));
                }
            }
        }
    }
    edges
        .iter()
        .filter(|(a, b)| a < b && edges.contains(&(b.clone(), a.clone())))
        .cloned()
        .collect()
}

#[test]
fn at_most_one_import_circle_in_src() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("src");
    let found = circles(&root);
    println!("import circles in src/: {found:?}");
    let allowed: BTreeSet<(String, String)> = [(
        "dynamics::compiled".to_string(),
        "dynamics::flexible".to_string(),
    )]
    .into();
    let new: Vec<_> = found.difference(&allowed).collect();
    assert!(
        new.is_empty(),
        "files that import each other (move what both need to a file below them): {new:?}"
    );
}

#[test]
fn the_circle_finder_finds_circles() {
    // Two sibling files that name each other through a `use` tree and a path in place, and a
    // third that only uses one of them.
    let dir = std::env::temp_dir().join(format!("flexarm_layering_{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(dir.join("a")).unwrap();
    std::fs::write(dir.join("lib.rs"), "pub mod a;\n").unwrap();
    std::fs::write(dir.join("a/mod.rs"), "pub mod x;\npub mod y;\npub mod z;\n").unwrap();
    std::fs::write(
        dir.join("a/x.rs"),
        "use super::{z, y::{Y as W}};\n// super::z in a comment\npub struct X;\n",
    )
    .unwrap();
    std::fs::write(
        dir.join("a/y.rs"),
        "pub struct Y;\nfn f() -> crate::a::x::X { crate::a::x::X }\n",
    )
    .unwrap();
    std::fs::write(dir.join("a/z.rs"), "const S: &str = \"super::x\";\n").unwrap();
    let found = circles(&dir);
    let _ = std::fs::remove_dir_all(&dir);
    assert_eq!(
        found,
        [("a::x".to_string(), "a::y".to_string())].into(),
        "x ↔ y only: z's string and x's comment are no imports"
    );
}
