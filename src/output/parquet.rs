//! `results.parquet`: a sweep's `results.csv` as an Apache Parquet file (feature `parquet`),
//! for pandas, polars and pyarrow.
//!
//! The CSV stays the sweep's own record (streamed row by row, resumed, merged); the Parquet
//! file is written from it when a sweep or a merge completes (`flexarm sweep … --format
//! parquet`). Two passes over the CSV, each one row at a time, so memory stays bounded by one
//! row group ([`ROW_GROUP`] rows) whatever the sweep's size:
//! 1. the column types: a column whose non-empty cells all parse as `u64` becomes `UInt64`,
//!    as `true`/`false` `Boolean`, as a float `Float64`, otherwise `Utf8`; empty cells are
//!    nulls (a rollout's absent metric, the stable rows' `unstable_t_s`);
//! 2. the rows, batched into row groups of [`ROW_GROUP`] rows.
//!
//! The numbers are those of the CSV exactly: the CSV prints every `f64` in its shortest
//! round-trip form, and parsing it back gives the same bits (tested cell by cell).

use arrow_array::builder::{BooleanBuilder, Float64Builder, StringBuilder, UInt64Builder};
use arrow_array::{ArrayRef, RecordBatch};
use arrow_schema::{DataType, Field, Schema};
use parquet::arrow::ArrowWriter;
use parquet::basic::Compression;
use parquet::file::properties::WriterProperties;
use std::path::{Path, PathBuf};
use std::sync::Arc;

/// Rows per Parquet row group (and per in-memory batch while writing).
pub const ROW_GROUP: usize = 65_536;

/// The file name [`write_results_parquet`] writes beside `results.csv`.
pub const RESULTS_PARQUET: &str = "results.parquet";

/// An error converting a results.csv: the file, and what went wrong (with the line and column
/// where a cell is at fault).
#[derive(Debug, thiserror::Error)]
#[error("{}: {message}", file.display())]
pub struct ParquetError {
    /// The file read or written.
    pub file: PathBuf,
    /// What went wrong.
    pub message: String,
}

fn err(file: &Path, m: impl std::fmt::Display) -> ParquetError {
    ParquetError {
        file: file.to_path_buf(),
        message: m.to_string(),
    }
}

/// The Arrow type of a results.csv column (module docs).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ColumnType {
    /// Non-negative integers (index, grid_point, sample, seed).
    UInt64,
    /// `true` / `false` (stable).
    Boolean,
    /// Numbers (parameters, metrics, times).
    Float64,
    /// Anything else (names, e.g. `unstable_joint`).
    Utf8,
}

impl ColumnType {
    fn arrow(self) -> DataType {
        match self {
            ColumnType::UInt64 => DataType::UInt64,
            ColumnType::Boolean => DataType::Boolean,
            ColumnType::Float64 => DataType::Float64,
            ColumnType::Utf8 => DataType::Utf8,
        }
    }
    /// The narrowest type that holds both `self`'s cells and `cell`.
    fn widen(self, cell: &str) -> ColumnType {
        let fits = |t: ColumnType| match t {
            ColumnType::UInt64 => cell.parse::<u64>().is_ok(),
            ColumnType::Boolean => cell == "true" || cell == "false",
            ColumnType::Float64 => cell.parse::<f64>().is_ok(),
            ColumnType::Utf8 => true,
        };
        if fits(self) {
            return self;
        }
        match self {
            ColumnType::UInt64 if fits(ColumnType::Float64) => ColumnType::Float64,
            _ => ColumnType::Utf8,
        }
    }
}

fn reader(csv_path: &Path) -> Result<csv::Reader<std::fs::File>, ParquetError> {
    csv::ReaderBuilder::new()
        .has_headers(true)
        .from_path(csv_path)
        .map_err(|e| err(csv_path, e))
}

/// The column names and types of a results.csv (pass 1 of the module docs). A column with no
/// non-empty cell is `Float64` (all nulls).
pub fn column_types(csv_path: &Path) -> Result<Vec<(String, ColumnType)>, ParquetError> {
    let mut rd = reader(csv_path)?;
    let names: Vec<String> = rd
        .headers()
        .map_err(|e| err(csv_path, e))?
        .iter()
        .map(str::to_string)
        .collect();
    let mut types: Vec<Option<ColumnType>> = vec![None; names.len()];
    let mut rec = csv::StringRecord::new();
    while rd.read_record(&mut rec).map_err(|e| err(csv_path, e))? {
        for (t, cell) in types.iter_mut().zip(rec.iter()) {
            if cell.is_empty() {
                continue;
            }
            *t = Some(match *t {
                None => [ColumnType::UInt64, ColumnType::Boolean, ColumnType::Float64]
                    .into_iter()
                    .find(|c| c.widen(cell) == *c)
                    .unwrap_or(ColumnType::Utf8),
                Some(t) => t.widen(cell),
            });
        }
    }
    Ok(names
        .into_iter()
        .zip(types)
        .map(|(n, t)| (n, t.unwrap_or(ColumnType::Float64)))
        .collect())
}

enum Col {
    U(UInt64Builder),
    B(BooleanBuilder),
    F(Float64Builder),
    S(StringBuilder),
}

/// A cell that does not parse as its column's type (the CSV changed between the passes).
#[derive(Debug, thiserror::Error)]
#[error("'{cell}' does not parse as the column's type")]
struct BadCell {
    cell: String,
}

impl Col {
    fn new(t: ColumnType) -> Col {
        match t {
            ColumnType::UInt64 => Col::U(UInt64Builder::with_capacity(ROW_GROUP)),
            ColumnType::Boolean => Col::B(BooleanBuilder::with_capacity(ROW_GROUP)),
            ColumnType::Float64 => Col::F(Float64Builder::with_capacity(ROW_GROUP)),
            ColumnType::Utf8 => Col::S(StringBuilder::new()),
        }
    }
    /// Appends `cell` (already typed by [`column_types`]; a parse failure here means the file
    /// changed between the passes).
    fn push(&mut self, cell: &str) -> Result<(), BadCell> {
        let bad = || BadCell {
            cell: cell.to_string(),
        };
        match self {
            _ if cell.is_empty() => {
                match self {
                    Col::U(b) => b.append_null(),
                    Col::B(b) => b.append_null(),
                    Col::F(b) => b.append_null(),
                    Col::S(b) => b.append_null(),
                }
                Ok(())
            }
            Col::U(b) => {
                b.append_value(cell.parse().map_err(|_| bad())?);
                Ok(())
            }
            Col::B(b) => {
                b.append_value(cell == "true");
                Ok(())
            }
            Col::F(b) => {
                b.append_value(cell.parse().map_err(|_| bad())?);
                Ok(())
            }
            Col::S(b) => {
                b.append_value(cell);
                Ok(())
            }
        }
    }
    fn finish(&mut self) -> ArrayRef {
        match self {
            Col::U(b) => Arc::new(b.finish()),
            Col::B(b) => Arc::new(b.finish()),
            Col::F(b) => Arc::new(b.finish()),
            Col::S(b) => Arc::new(b.finish()),
        }
    }
}

/// Writes `parquet_path` from the results.csv `csv_path` (module docs; Snappy-compressed row
/// groups of [`ROW_GROUP`] rows). Returns the rows written. The file is written beside as
/// `<name>.partial` and renamed when complete, so a killed conversion leaves no torn file
/// under the final name.
pub fn csv_to_parquet(csv_path: &Path, parquet_path: &Path) -> Result<u64, ParquetError> {
    let columns = column_types(csv_path)?;
    let schema = Arc::new(Schema::new(
        columns
            .iter()
            .map(|(n, t)| Field::new(n, t.arrow(), true))
            .collect::<Vec<_>>(),
    ));
    let partial = parquet_path.with_extension("parquet.partial");
    let file = std::fs::File::create(&partial).map_err(|e| err(&partial, e))?;
    let props = WriterProperties::builder()
        .set_compression(Compression::SNAPPY)
        .set_max_row_group_row_count(Some(ROW_GROUP))
        .set_created_by(format!("flexarm {}", env!("CARGO_PKG_VERSION")))
        .build();
    let mut w =
        ArrowWriter::try_new(file, schema.clone(), Some(props)).map_err(|e| err(&partial, e))?;
    let mut cols: Vec<Col> = columns.iter().map(|(_, t)| Col::new(*t)).collect();
    let mut rd = reader(csv_path)?;
    let mut rec = csv::StringRecord::new();
    let (mut in_batch, mut rows) = (0usize, 0u64);
    let flush = |cols: &mut Vec<Col>, w: &mut ArrowWriter<std::fs::File>| {
        let arrays: Vec<ArrayRef> = cols.iter_mut().map(Col::finish).collect();
        let batch = RecordBatch::try_new(schema.clone(), arrays).map_err(|e| err(&partial, e))?;
        w.write(&batch).map_err(|e| err(&partial, e))
    };
    while rd.read_record(&mut rec).map_err(|e| err(csv_path, e))? {
        let line = rec.position().map_or(0, |p| p.line());
        if rec.len() != cols.len() {
            return Err(err(
                csv_path,
                format!(
                    "line {line}: {} fields, the header has {}",
                    rec.len(),
                    cols.len()
                ),
            ));
        }
        for (k, (c, cell)) in cols.iter_mut().zip(rec.iter()).enumerate() {
            c.push(cell).map_err(|m| {
                err(
                    csv_path,
                    format!("line {line}, column {}: {m}", columns[k].0),
                )
            })?;
        }
        in_batch += 1;
        rows += 1;
        if in_batch == ROW_GROUP {
            flush(&mut cols, &mut w)?;
            in_batch = 0;
        }
    }
    if in_batch > 0 || rows == 0 {
        flush(&mut cols, &mut w)?;
    }
    w.close().map_err(|e| err(&partial, e))?;
    std::fs::rename(&partial, parquet_path).map_err(|e| err(parquet_path, e))?;
    Ok(rows)
}

/// Writes `dir/results.parquet` from `dir/results.csv` ([`csv_to_parquet`]); returns its path.
pub fn write_results_parquet(dir: &Path) -> Result<PathBuf, ParquetError> {
    let out = dir.join(RESULTS_PARQUET);
    csv_to_parquet(&dir.join("results.csv"), &out)?;
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn types_widen_as_the_cells_require() {
        assert_eq!(ColumnType::UInt64.widen("12"), ColumnType::UInt64);
        assert_eq!(ColumnType::UInt64.widen("1.5"), ColumnType::Float64);
        assert_eq!(ColumnType::UInt64.widen("shoulder"), ColumnType::Utf8);
        assert_eq!(ColumnType::Boolean.widen("1"), ColumnType::Utf8);
        assert_eq!(ColumnType::Float64.widen("-1e-300"), ColumnType::Float64);
        assert_eq!(ColumnType::Float64.widen("NaN"), ColumnType::Float64);
    }
}
