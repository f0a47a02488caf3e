//! `results.csv` through the `csv` crate, streamed: a reader that never holds more than one
//! row, torn-line recovery, the writer of rows in index order.

use super::{EngineError, Family, io_err};
use std::fs::File;
use std::io::{Read, Seek, SeekFrom};
use std::path::Path;

/// Byte length of the complete lines of a file: up to and including its last `\n` (0 when
/// it has none). What follows is a torn line a killed process left.
pub fn complete_len(path: &Path) -> Result<u64, EngineError> {
    let mut f = File::open(path).map_err(|e| io_err(path, e))?;
    let len = f.metadata().map_err(|e| io_err(path, e))?.len();
    let mut end = len;
    let mut buf = vec![0u8; 64 * 1024];
    while end > 0 {
        let start = end.saturating_sub(buf.len() as u64);
        let n = (end - start) as usize;
        f.seek(SeekFrom::Start(start))
            .map_err(|e| io_err(path, e))?;
        f.read_exact(&mut buf[..n]).map_err(|e| io_err(path, e))?;
        if let Some(k) = buf[..n].iter().rposition(|&b| b == b'\n') {
            return Ok(start + k as u64 + 1);
        }
        end = start;
    }
    Ok(0)
}

/// A streaming reader of a results.csv: its header, then one row at a time with its
/// rollout index (the `index` column). A torn last line is not read.
pub struct ResultsReader {
    path: std::path::PathBuf,
    reader: csv::Reader<std::io::Take<File>>,
    header: Vec<String>,
    index_col: usize,
    line: u64,
}

impl ResultsReader {
    /// Opens `path`; an empty file (or one without a complete line) has an empty header and
    /// no rows. A header without an `index` column is an error.
    pub fn open(path: &Path) -> Result<ResultsReader, EngineError> {
        let len = complete_len(path)?;
        let f = File::open(path).map_err(|e| io_err(path, e))?;
        let mut reader = csv::ReaderBuilder::new()
            .has_headers(false)
            .from_reader(f.take(len));
        let mut header = Vec::new();
        let mut rec = csv::StringRecord::new();
        if reader.read_record(&mut rec).map_err(|e| io_err(path, e))? {
            header = rec.iter().map(str::to_string).collect();
        }
        let index_col = if header.is_empty() {
            0
        } else {
            header
                .iter()
                .position(|h| h == "index")
                .ok_or_else(|| io_err(path, "not a results.csv of flexarm sweep (header)"))?
        };
        Ok(ResultsReader {
            path: path.to_path_buf(),
            reader,
            header,
            index_col,
            line: 1,
        })
    }

    /// The column names (empty for an empty file).
    pub fn header(&self) -> &[String] {
        &self.header
    }

    /// The position of column `name`, or an error naming the file.
    pub fn column(&self, name: &str) -> Result<usize, EngineError> {
        self.header
            .iter()
            .position(|h| h == name)
            .ok_or_else(|| io_err(&self.path, format!("no column '{name}' (header)")))
    }

    /// The line number of the row last read (the header is line 1).
    pub fn line(&self) -> u64 {
        self.line
    }

    /// An error naming the file and the line of the row last read.
    pub fn error(&self, what: impl std::fmt::Display) -> EngineError {
        io_err(&self.path, format!("line {}: {what}", self.line))
    }

    /// The next row and its rollout index (None at the end).
    pub fn next_row(&mut self) -> Result<Option<(usize, csv::StringRecord)>, EngineError> {
        if self.header.is_empty() {
            return Ok(None);
        }
        let mut rec = csv::StringRecord::new();
        let more = self
            .reader
            .read_record(&mut rec)
            .map_err(|e| io_err(&self.path, format!("line {}: {e}", self.line + 1)))?;
        if !more {
            return Ok(None);
        }
        self.line += 1;
        if rec.len() != self.header.len() {
            return Err(self.error("wrong number of fields"));
        }
        let index = rec[self.index_col]
            .parse::<usize>()
            .map_err(|_| self.error("index: not a whole number"))?;
        Ok(Some((index, rec)))
    }
}

/// A cell of results.csv that should hold a number and does not.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("'{value}' is not a number")]
pub struct NotANumber {
    /// The cell.
    pub value: String,
}

/// Calls `f` on every row of a results.csv in file order, one at a time (bounded memory);
/// returns the header. `f`'s error message is given the file and line.
pub fn for_each_row<E: std::fmt::Display>(
    path: &Path,
    mut f: impl FnMut(&ResultsReader, usize, &csv::StringRecord) -> Result<(), E>,
) -> Result<Vec<String>, EngineError> {
    let mut r = ResultsReader::open(path)?;
    while let Some((i, rec)) = r.next_row()? {
        f(&r, i, &rec).map_err(|m| r.error(m))?;
    }
    Ok(r.header().to_vec())
}

/// Checks the rows of an interrupted run's results.csv for `--resume` and drops a torn last
/// line: the header must be the family's, the rows must be rollouts lo, lo+1, … (< hi) and
/// pass [`Family::check_row`]. Returns how many rows there are. Nothing is changed on error.
pub fn recover<F: Family + ?Sized>(
    fam: &F,
    path: &Path,
    header: &[String],
    lo: usize,
    hi: usize,
) -> Result<usize, EngineError> {
    let mut r = ResultsReader::open(path)?;
    if !r.header().is_empty() && r.header() != header {
        return Err(io_err(
            path,
            "its header differs from this sweep's (different sweep file?): cannot --resume; use \
             --force to start over",
        ));
    }
    let mut k = 0usize;
    while let Some((i, rec)) = r.next_row()? {
        if i != lo + k {
            return Err(io_err(
                path,
                format!(
                    "row {} has index {i}, expected {} (another shard?): cannot --resume",
                    k + 1,
                    lo + k
                ),
            ));
        }
        fam.check_row(i, &rec).map_err(|m| io_err(path, m))?;
        k += 1;
    }
    if lo + k > hi {
        return Err(io_err(
            path,
            "more rows than this shard has rollouts: cannot --resume",
        ));
    }
    let empty = r.header().is_empty();
    drop(r);
    if empty {
        // Not even a complete header: start the file afresh.
        write_header(path, header)?;
    } else {
        let len = complete_len(path)?;
        let f = std::fs::OpenOptions::new()
            .write(true)
            .open(path)
            .map_err(|e| io_err(path, e))?;
        f.set_len(len).map_err(|e| io_err(path, e))?;
    }
    Ok(k)
}

/// Writes a results.csv that holds the header only.
pub fn write_header(path: &Path, header: &[String]) -> Result<(), EngineError> {
    RowWriter::create(path, header).map(drop)
}

/// Appends rows to a results.csv, each flushed as written (a killed process leaves at most
/// one torn line). Numbers are written as the family formats them; fields are quoted only
/// where RFC 4180 needs it.
pub struct RowWriter {
    path: std::path::PathBuf,
    w: csv::Writer<File>,
}

impl RowWriter {
    /// Creates (truncates) `path` with `header`.
    pub fn create(path: &Path, header: &[String]) -> Result<RowWriter, EngineError> {
        let f = File::create(path).map_err(|e| io_err(path, e))?;
        let mut w = RowWriter {
            path: path.to_path_buf(),
            w: csv::WriterBuilder::new().has_headers(false).from_writer(f),
        };
        w.write(header)?;
        Ok(w)
    }

    /// Opens `path` to append rows.
    pub fn append(path: &Path) -> Result<RowWriter, EngineError> {
        let f = std::fs::OpenOptions::new()
            .append(true)
            .open(path)
            .map_err(|e| io_err(path, e))?;
        Ok(RowWriter {
            path: path.to_path_buf(),
            w: csv::WriterBuilder::new().has_headers(false).from_writer(f),
        })
    }

    /// Writes one row and flushes it.
    pub fn write<S: AsRef<[u8]>>(&mut self, fields: &[S]) -> Result<(), EngineError> {
        self.w
            .write_record(fields)
            .and_then(|_| self.w.flush().map_err(csv::Error::from))
            .map_err(|e| io_err(&self.path, e))
    }

    /// Writes a row read back (merge), buffered; flushed when dropped or by
    /// [`RowWriter::flush`].
    pub fn write_record(&mut self, rec: &csv::StringRecord) -> Result<(), EngineError> {
        self.w.write_record(rec).map_err(|e| io_err(&self.path, e))
    }

    /// Flushes what is buffered.
    pub fn flush(&mut self) -> Result<(), EngineError> {
        self.w.flush().map_err(|e| io_err(&self.path, e))
    }
}

impl Drop for RowWriter {
    fn drop(&mut self) {
        let _ = self.w.flush();
    }
}

/// Copies the files of directory `from` (if it exists) into `to`.
pub fn copy_side_dir(from: &Path, to: &Path) -> Result<(), EngineError> {
    let Ok(rd) = std::fs::read_dir(from) else {
        return Ok(());
    };
    std::fs::create_dir_all(to).map_err(|e| io_err(to, e))?;
    for e in rd.flatten() {
        let dst = to.join(e.file_name());
        std::fs::copy(e.path(), &dst).map_err(|er| io_err(&dst, er))?;
    }
    Ok(())
}
