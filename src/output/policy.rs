//! The one output-directory policy of every flexarm command that writes (`run`, `identify`,
//! `reproduce`, `sweep`, `sweep merge`, `tune`, `modes`, `piezo …`).
//!
//! * The directory is checked (and, for [`OutputDir::prepare_for`], created and its marker
//!   written) **before** any computation, so a bad `--out` fails at once and costs nothing;
//!   callers validate their inputs before they call it, so nothing is written for bad input.
//! * flexarm marks every directory it writes with a file [`MARKER`] naming the command that
//!   wrote it and listing the files **that command recorded** as written ([`OutputDir::record`]).
//!   Only recorded files are ever listed: a file flexarm did not write is never listed as its
//!   own and so never deleted.
//! * A non-empty directory without that marker was not written by flexarm and is refused unless
//!   `--force` (then nothing in it is deleted). A directory another command wrote (a sweep into a
//!   run's folder) is refused unless `--force`.
//! * [`OutputDir::prepare_for`] first removes the files its marker lists, so no stale output of
//!   an earlier run (e.g. a `controller.png` of another controller) survives; anything else is
//!   left alone. [`OutputDir::claim`] checks only, for commands that manage their earlier
//!   output themselves (`sweep --resume`); the files listed earlier that still exist stay
//!   listed.

use std::collections::BTreeSet;
use std::path::{Component, Path, PathBuf};
use std::sync::Mutex;

/// Name of the marker file flexarm writes in its output directories.
pub const MARKER: &str = ".flexarm-output";
const HEADER: &str = "# written by flexarm; files listed here are deleted before the next run \
                      writes this directory";
const COMMAND: &str = "# command: ";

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
    command: String,
    /// Files listed by the earlier marker that were not removed (claim); kept listed while they
    /// exist.
    earlier: BTreeSet<PathBuf>,
    /// Files present when the directory was prepared.
    present: BTreeSet<PathBuf>,
    /// Files this command recorded as written, relative to the directory.
    written: Mutex<BTreeSet<PathBuf>>,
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

/// What an earlier marker says: the command (None: a marker of a flexarm before commands were
/// named, i.e. `run`, `identify` or `reproduce`) and the listed files.
struct Marker {
    command: Option<String>,
    files: BTreeSet<PathBuf>,
}

fn read_marker(dir: &Path) -> Result<Option<Marker>, crate::model::input::ReadError> {
    let marker = dir.join(MARKER);
    if !marker.is_file() {
        return Ok(None);
    }
    let text = crate::model::input::read_text(&marker, 1 << 20)?;
    let mut m = Marker {
        command: None,
        files: BTreeSet::new(),
    };
    for line in text.lines() {
        if let Some(c) = line.strip_prefix(COMMAND) {
            m.command = Some(c.trim().to_string());
        } else if !line.starts_with('#') && !line.trim().is_empty() {
            let p = PathBuf::from(line.trim());
            if safe_relative(&p) && p.as_os_str() != MARKER {
                m.files.insert(p);
            }
        }
    }
    Ok(Some(m))
}

/// The command that wrote `dir` (as its marker names it), None when flexarm did not write it.
/// A marker older than command names reads as `"run"`.
pub fn written_by(dir: &Path) -> Option<String> {
    read_marker(dir)
        .ok()
        .flatten()
        .map(|m| m.command.unwrap_or_else(|| "run".into()))
}

impl OutputDir {
    /// [`OutputDir::prepare_for`] for `flexarm run` (and the commands whose output is of the
    /// same nature).
    pub fn prepare(dir: &Path, force: bool) -> Result<OutputDir, OutputError> {
        Self::prepare_for(dir, "run", force)
    }

    /// Applies the policy for `command` (e.g. `"run"`, `"sweep"`, `"piezo place"`): refuses a
    /// non-empty directory flexarm did not write, or one another command wrote, unless `force`;
    /// creates the directory, removes the files its marker lists and writes a fresh marker
    /// (the writability check).
    pub fn prepare_for(dir: &Path, command: &str, force: bool) -> Result<OutputDir, OutputError> {
        let mut od = Self::claim(dir, command, force)?;
        let err = |m: String| OutputError {
            dir: dir.display().to_string(),
            message: m,
        };
        std::fs::create_dir_all(dir).map_err(|e| err(format!("cannot create it: {e}")))?;
        for p in std::mem::take(&mut od.earlier) {
            let f = dir.join(&p);
            if f.is_file() {
                std::fs::remove_file(&f)
                    .map_err(|e| err(format!("cannot remove stale {}: {e}", f.display())))?;
                od.present.remove(&p);
            }
        }
        // Writing the marker now is the writability check.
        std::fs::write(dir.join(MARKER), od.marker_text(&BTreeSet::new()))
            .map_err(|e| err(format!("is not writable: {e}")))?;
        Ok(od)
    }

    /// Applies the policy's refusals for `command` without writing anything: for commands that
    /// manage the earlier output themselves (`sweep --resume`). [`OutputDir::finish`] then
    /// writes the marker.
    pub fn claim(dir: &Path, command: &str, force: bool) -> Result<OutputDir, OutputError> {
        let err = |m: String| OutputError {
            dir: dir.display().to_string(),
            message: m,
        };
        if dir.exists() && !dir.is_dir() {
            return Err(err("exists and is not a directory".into()));
        }
        let marker = read_marker(dir).map_err(|e| err(format!("{MARKER}: {e}")))?;
        let mut present = BTreeSet::new();
        files_under(dir, Path::new(""), &mut present, 0);
        let non_empty = std::fs::read_dir(dir)
            .map(|mut r| r.next().is_some())
            .unwrap_or(false);
        let earlier = match marker {
            None if non_empty && !force => {
                return Err(err(format!(
                    "is not empty and was not written by flexarm (no {MARKER} file): choose \
                     another --out, or pass --force to write into it (nothing of it is deleted)"
                )));
            }
            None => BTreeSet::new(),
            Some(m) => {
                let by = m.command.clone().unwrap_or_else(|| "run".into());
                if by != command && !force {
                    return Err(err(format!(
                        "holds the output of `flexarm {by}`; `flexarm {command}` would mix its \
                         files with it: choose another --out, or pass --force (then the files \
                         `flexarm {by}` listed in {MARKER} may be replaced)"
                    )));
                }
                m.files
            }
        };
        Ok(OutputDir {
            path: dir.to_path_buf(),
            command: command.to_string(),
            earlier,
            present,
            written: Mutex::new(BTreeSet::new()),
        })
    }

    /// The directory.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Records `file` (inside the directory: a path under it, or relative to it) as written by
    /// this command, so the marker lists it; a path outside the directory is ignored.
    pub fn record(&self, file: &Path) {
        let rel = file.strip_prefix(&self.path).unwrap_or(file);
        if safe_relative(rel) && rel.as_os_str() != MARKER {
            self.written
                .lock()
                .unwrap_or_else(|e| e.into_inner())
                .insert(rel.to_path_buf());
        }
    }

    /// [`OutputDir::record`] for each file.
    pub fn record_all<P: AsRef<Path>>(&self, files: impl IntoIterator<Item = P>) {
        for f in files {
            self.record(f.as_ref());
        }
    }

    /// Records every file under the directory that was not there when it was prepared: only for
    /// a command whose writer does not report its files (`reproduce`); a file present before is
    /// never recorded.
    pub fn record_new_files(&self) {
        let mut now = BTreeSet::new();
        files_under(&self.path, Path::new(""), &mut now, 0);
        for f in now.difference(&self.present) {
            self.record(f);
        }
    }

    fn marker_text(&self, files: &BTreeSet<PathBuf>) -> String {
        let mut text = format!("{HEADER}\n{COMMAND}{}\n", self.command);
        for f in files {
            // Our file names are plain ASCII; a name that is not UTF-8 is not ours.
            if let Some(s) = f.to_str() {
                text.push_str(s);
                text.push('\n');
            }
        }
        text
    }

    /// Writes the marker: the recorded files that exist, and those an earlier marker listed that
    /// still exist (after [`OutputDir::claim`]); call it when the command has written its
    /// outputs (or part of them).
    pub fn finish(&self) -> Result<(), OutputError> {
        let written = self.written.lock().unwrap_or_else(|e| e.into_inner());
        let files: BTreeSet<PathBuf> = written
            .iter()
            .chain(&self.earlier)
            .filter(|f| self.path.join(f).is_file())
            .cloned()
            .collect();
        let err = |e: std::io::Error| OutputError {
            dir: self.path.display().to_string(),
            message: format!("cannot write {MARKER}: {e}"),
        };
        std::fs::create_dir_all(&self.path).map_err(err)?;
        std::fs::write(self.path.join(MARKER), self.marker_text(&files)).map_err(err)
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
        o.record(&d.join("summary.json"));
        o.finish().unwrap();
        // Next run: ours is cleaned, the foreign file stays.
        let _o = OutputDir::prepare(&d, false).unwrap();
        assert!(d.join("thesis.tex").is_file());
        assert!(!d.join("summary.json").exists());
        let _ = std::fs::remove_dir_all(&d);
    }

    /// A user's file in a forced directory survives any number of plain reruns and is never
    /// listed (it was listed by the second run and deleted by the third).
    #[test]
    fn a_users_file_survives_reruns() {
        let d = tmp("reruns");
        std::fs::create_dir_all(&d).unwrap();
        std::fs::write(d.join("notes.txt"), "mine").unwrap();
        for k in 0..4 {
            let o = OutputDir::prepare(&d, k == 0).unwrap();
            std::fs::write(d.join("summary.json"), "{}").unwrap();
            o.record(Path::new("summary.json"));
            o.finish().unwrap();
            let listed = std::fs::read_to_string(d.join(MARKER)).unwrap();
            assert!(!listed.contains("notes.txt"), "run {k}: {listed}");
            assert!(listed.contains("\nsummary.json\n"), "run {k}: {listed}");
            assert_eq!(
                std::fs::read_to_string(d.join("notes.txt")).unwrap(),
                "mine"
            );
        }
        let _ = std::fs::remove_dir_all(&d);
    }

    #[test]
    fn stale_files_of_an_earlier_run_are_removed() {
        let d = tmp("stale");
        let o = OutputDir::prepare(&d, false).unwrap();
        std::fs::create_dir_all(d.join("sub")).unwrap();
        std::fs::write(d.join("controller.png"), "old").unwrap();
        std::fs::write(d.join("sub/a.csv"), "old").unwrap();
        o.record_all([d.join("controller.png"), d.join("sub/a.csv")]);
        o.finish().unwrap();
        let o = OutputDir::prepare(&d, false).unwrap();
        assert!(!d.join("controller.png").exists() && !d.join("sub/a.csv").exists());
        std::fs::write(d.join("angles.png"), "new").unwrap();
        o.record(&d.join("angles.png"));
        o.finish().unwrap();
        let listed = std::fs::read_to_string(d.join(MARKER)).unwrap();
        assert!(listed.contains("angles.png") && !listed.contains("controller.png"));
        let _ = std::fs::remove_dir_all(&d);
    }

    /// Another command's directory is refused unless --force; a claim keeps the earlier list
    /// and writes nothing until finish.
    #[test]
    fn another_commands_directory_is_refused_and_claims_keep_the_list() {
        let d = tmp("kinds");
        let o = OutputDir::prepare(&d, false).unwrap();
        std::fs::write(d.join("summary.json"), "{}").unwrap();
        o.record(&d.join("summary.json"));
        o.finish().unwrap();
        assert_eq!(written_by(&d).as_deref(), Some("run"));
        let e = OutputDir::claim(&d, "sweep", false)
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("flexarm run") && e.contains("flexarm sweep") && e.contains("--force"),
            "{e}"
        );
        assert!(d.join("summary.json").is_file());
        let s = tmp("claim");
        let o = OutputDir::claim(&s, "sweep", false).unwrap();
        assert!(!s.exists(), "a claim writes nothing");
        std::fs::create_dir_all(&s).unwrap();
        std::fs::write(s.join("results.csv"), "a").unwrap();
        o.record(Path::new("results.csv"));
        o.finish().unwrap();
        let o = OutputDir::claim(&s, "sweep", false).unwrap();
        std::fs::write(s.join("pareto.png"), "b").unwrap();
        o.record(Path::new("pareto.png"));
        o.finish().unwrap();
        let listed = std::fs::read_to_string(s.join(MARKER)).unwrap();
        assert!(
            listed.contains("results.csv") && listed.contains("pareto.png"),
            "{listed}"
        );
        assert_eq!(written_by(&s).as_deref(), Some("sweep"));
        let _ = std::fs::remove_dir_all(&d);
        let _ = std::fs::remove_dir_all(&s);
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
