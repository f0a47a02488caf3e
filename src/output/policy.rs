//! The output-directory policy of `flexarm run`, `identify` and `reproduce`.
//!
//! * The directory is created and checked writable (its marker file is written) **before**
//!   any computation, so a bad `--out` fails at once and costs nothing.
//! * flexarm marks every directory it writes with a file [`MARKER`] listing the files it
//!   wrote there. A non-empty directory without that marker was not written by flexarm and
//!   is refused unless `--force` is given (then nothing in it is deleted).
//! * A directory flexarm wrote is first cleaned of the files its marker lists, so no stale
//!   output of an earlier run (e.g. a `controller.png` of another controller) survives;
//!   anything else in it is left alone.

use std::collections::BTreeSet;
use std::path::{Component, Path, PathBuf};

/// Name of the marker file flexarm writes in its output directories.
pub const MARKER: &str = ".flexarm-output";
const HEADER: &str = "# written by flexarm; files listed here are deleted before the next run \
                      writes this directory";

/// Error preparing an output directory; names it.
#[derive(Debug, thiserror::Error)]
#[error("output directory {dir}: {message}")]
pub struct OutputError {
    /// The directory.
    pub dir: String,
    /// What is wrong.
    pub message: String,
}

/// A prepared output directory (see the module docs).
#[derive(Debug)]
pub struct OutputDir {
    path: PathBuf,
    /// Files that were there before and are not ours (`--force`): never listed, never deleted.
    foreign: BTreeSet<PathBuf>,
}

fn files_under(dir: &Path, rel: &Path, out: &mut BTreeSet<PathBuf>, depth: usize) {
    let Ok(rd) = std::fs::read_dir(dir.join(rel)) else {
        return;
    };
    for e in rd.flatten() {
        let r = rel.join(e.file_name());
        match e.file_type() {
            Ok(t) if t.is_dir() && depth < 8 => files_under(dir, &r, out, depth + 1),
            Ok(t) if t.is_file() => {
                out.insert(r);
            }
            _ => {}
        }
    }
}

/// A listed path is only followed when it stays inside the directory.
fn safe_relative(p: &Path) -> bool {
    !p.as_os_str().is_empty() && p.components().all(|c| matches!(c, Component::Normal(_)))
}

impl OutputDir {
    /// Creates `dir` if needed and applies the policy; `force` allows a non-empty directory
    /// flexarm did not write.
    pub fn prepare(dir: &Path, force: bool) -> Result<OutputDir, OutputError> {
        let err = |m: String| OutputError {
            dir: dir.display().to_string(),
            message: m,
        };
        if dir.exists() && !dir.is_dir() {
            return Err(err("exists and is not a directory".into()));
        }
        std::fs::create_dir_all(dir).map_err(|e| err(format!("cannot create it: {e}")))?;
        let marker = dir.join(MARKER);
        let mut foreign = BTreeSet::new();
        if marker.is_file() {
            let text = crate::model::input::read_text(&marker, 1 << 20)
                .map_err(|e| err(format!("{MARKER}: {e}")))?;
            for line in text.lines().filter(|l| !l.starts_with('#')) {
                let p = Path::new(line.trim());
                let f = dir.join(p);
                if safe_relative(p) && f.is_file() {
                    std::fs::remove_file(&f)
                        .map_err(|e| err(format!("cannot remove stale {}: {e}", f.display())))?;
                }
            }
        } else {
            let mut existing = BTreeSet::new();
            files_under(dir, Path::new(""), &mut existing, 0);
            let non_empty = std::fs::read_dir(dir)
                .map_err(|e| err(format!("cannot list it: {e}")))?
                .next()
                .is_some();
            if non_empty && !force {
                return Err(err(format!(
                    "is not empty and was not written by flexarm (no {MARKER} file): choose \
                     another --out, or pass --force to write into it (nothing of it is deleted)"
                )));
            }
            foreign = existing;
        }
        // Writing the marker now is the writability check.
        std::fs::write(&marker, format!("{HEADER}\n"))
            .map_err(|e| err(format!("is not writable: {e}")))?;
        Ok(OutputDir {
            path: dir.to_path_buf(),
            foreign,
        })
    }

    /// The directory.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Records in the marker every file now in the directory (subdirectories included) that
    /// was not there before as a foreign file; call it when the command has written its
    /// outputs (or part of them).
    pub fn finish(&self) -> Result<(), OutputError> {
        let mut files = BTreeSet::new();
        files_under(&self.path, Path::new(""), &mut files, 0);
        let mut text = format!("{HEADER}\n");
        for f in files
            .iter()
            .filter(|f| !self.foreign.contains(*f) && f.as_os_str() != MARKER)
        {
            // Our file names are plain ASCII; a name that is not UTF-8 is not ours.
            if let Some(s) = f.to_str() {
                text.push_str(s);
                text.push('\n');
            }
        }
        std::fs::write(self.path.join(MARKER), text).map_err(|e| OutputError {
            dir: self.path.display().to_string(),
            message: format!("cannot write {MARKER}: {e}"),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tmp(name: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("flexarm_policy_{name}_{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        d
    }

    #[test]
    fn foreign_directory_is_refused_unless_forced_and_never_cleaned() {
        let d = tmp("foreign");
        std::fs::create_dir_all(&d).unwrap();
        std::fs::write(d.join("thesis.tex"), "mine").unwrap();
        let e = OutputDir::prepare(&d, false).unwrap_err().to_string();
        assert!(
            e.contains("not written by flexarm") && e.contains("--force"),
            "{e}"
        );
        let o = OutputDir::prepare(&d, true).unwrap();
        std::fs::write(d.join("summary.json"), "{}").unwrap();
        o.finish().unwrap();
        // Next run: ours is cleaned, the foreign file stays.
        let _o = OutputDir::prepare(&d, false).unwrap();
        assert!(d.join("thesis.tex").is_file());
        assert!(!d.join("summary.json").exists());
        let _ = std::fs::remove_dir_all(&d);
    }

    #[test]
    fn stale_files_of_an_earlier_run_are_removed() {
        let d = tmp("stale");
        let o = OutputDir::prepare(&d, false).unwrap();
        std::fs::create_dir_all(d.join("sub")).unwrap();
        std::fs::write(d.join("controller.png"), "old").unwrap();
        std::fs::write(d.join("sub/a.csv"), "old").unwrap();
        o.finish().unwrap();
        let o = OutputDir::prepare(&d, false).unwrap();
        assert!(!d.join("controller.png").exists() && !d.join("sub/a.csv").exists());
        std::fs::write(d.join("angles.png"), "new").unwrap();
        o.finish().unwrap();
        let listed = std::fs::read_to_string(d.join(MARKER)).unwrap();
        assert!(listed.contains("angles.png") && !listed.contains("controller.png"));
        let _ = std::fs::remove_dir_all(&d);
    }

    #[test]
    fn a_marker_cannot_delete_outside_its_directory() {
        let d = tmp("escape");
        std::fs::create_dir_all(&d).unwrap();
        let outside =
            std::env::temp_dir().join(format!("flexarm_policy_victim_{}", std::process::id()));
        std::fs::write(&outside, "keep").unwrap();
        std::fs::write(
            d.join(MARKER),
            format!(
                "../{}\n{}\n",
                outside.file_name().unwrap().to_string_lossy(),
                outside.display()
            ),
        )
        .unwrap();
        OutputDir::prepare(&d, false).unwrap();
        assert!(outside.is_file());
        let _ = std::fs::remove_file(&outside);
        let _ = std::fs::remove_dir_all(&d);
    }

    #[test]
    fn unwritable_places_fail_at_once() {
        let e = OutputDir::prepare(Path::new("/proc/flexarm_x"), false).unwrap_err();
        assert!(e.to_string().contains("/proc/flexarm_x"), "{e}");
    }
}
