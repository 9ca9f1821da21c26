//! Parquet tables as LeRobot's `datasets`/pandas write them, through Apache Arrow's crates: a
//! vector feature of shape (n,) is a `fixed_size_list<float>[n]` column (Hugging Face's
//! `Sequence(length=n)`), a scalar a plain column.

use std::collections::HashMap;
use std::fs::File;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use arrow_array::builder::{ListBuilder, StringBuilder};
use arrow_array::{Array, ArrayRef, FixedSizeListArray, Float32Array, Int64Array, ListArray, RecordBatch, StringArray};
use arrow_schema::{DataType, Field, Schema};
use parquet::arrow::ArrowWriter;
use parquet::basic::Compression;
use parquet::file::properties::WriterProperties;

#[derive(Debug, thiserror::Error)]
#[error("{path}: {detail}")]
pub struct TableError {
    pub path: String,
    pub detail: String,
}

/// One column's values, row by row.
#[derive(Debug, Clone)]
pub enum Column {
    F32(Vec<f32>),
    I64(Vec<i64>),
    /// `width` values per row.
    F32s {
        width: usize,
        values: Vec<f32>,
    },
    /// A variable-length list of doubles per row (episode statistics).
    F64Lists(Vec<Vec<f64>>),
    Str(Vec<String>),
    StrLists(Vec<Vec<String>>),
}

impl Column {
    fn rows(&self) -> usize {
        match self {
            Column::F32(v) => v.len(),
            Column::I64(v) => v.len(),
            Column::F32s { width, values } => values.len() / (*width).max(1),
            Column::F64Lists(v) => v.len(),
            Column::Str(v) => v.len(),
            Column::StrLists(v) => v.len(),
        }
    }

    fn array(&self) -> (DataType, ArrayRef) {
        match self {
            Column::F32(v) => (DataType::Float32, Arc::new(Float32Array::from(v.clone()))),
            Column::I64(v) => (DataType::Int64, Arc::new(Int64Array::from(v.clone()))),
            Column::F32s { width, values } => {
                let item = Arc::new(Field::new("item", DataType::Float32, true));
                let a = FixedSizeListArray::new(
                    item.clone(),
                    *width as i32,
                    Arc::new(Float32Array::from(values.clone())),
                    None,
                );
                (DataType::FixedSizeList(item, *width as i32), Arc::new(a))
            }
            Column::F64Lists(rows) => {
                let a = ListArray::from_iter_primitive::<arrow_array::types::Float64Type, _, _>(
                    rows.iter().map(|r| Some(r.iter().map(|v| Some(*v)).collect::<Vec<_>>())),
                );
                (a.data_type().clone(), Arc::new(a))
            }
            Column::Str(v) => (DataType::Utf8, Arc::new(StringArray::from(v.clone()))),
            Column::StrLists(rows) => {
                let mut b = ListBuilder::new(StringBuilder::new());
                for r in rows {
                    for s in r {
                        b.values().append_value(s);
                    }
                    b.append(true);
                }
                let a = b.finish();
                (a.data_type().clone(), Arc::new(a))
            }
        }
    }
}

/// Named columns of equal length.
#[derive(Debug, Clone, Default)]
pub struct Table {
    pub columns: Vec<(String, Column)>,
}

impl Table {
    pub fn push(&mut self, name: &str, column: Column) {
        self.columns.push((name.to_string(), column));
    }

    pub fn rows(&self) -> usize {
        self.columns.first().map_or(0, |(_, c)| c.rows())
    }

    fn batch(&self, metadata: &HashMap<String, String>) -> Result<RecordBatch, String> {
        let mut fields = Vec::new();
        let mut arrays = Vec::new();
        for (name, column) in &self.columns {
            let (t, a) = column.array();
            fields.push(Field::new(name, t, true));
            arrays.push(a);
        }
        RecordBatch::try_new(Arc::new(Schema::new_with_metadata(fields, metadata.clone())), arrays)
            .map_err(|e| e.to_string())
    }
}

/// A parquet file written a table at a time (each a row group), readable once finished.
pub struct ParquetFile {
    writer: ArrowWriter<File>,
    pub path: PathBuf,
    metadata: HashMap<String, String>,
}

fn properties() -> WriterProperties {
    WriterProperties::builder().set_compression(Compression::SNAPPY).build()
}

impl ParquetFile {
    /// A file whose schema is `first`'s (with `metadata` in it, e.g. pandas' index).
    pub fn create(path: &Path, first: &Table, metadata: HashMap<String, String>) -> Result<Self, TableError> {
        let err = |d: String| TableError { path: path.display().to_string(), detail: d };
        let schema = first.batch(&metadata).map_err(err)?.schema();
        let file = File::create(path).map_err(|e| err(e.to_string()))?;
        let writer = ArrowWriter::try_new(file, schema, Some(properties())).map_err(|e| err(e.to_string()))?;
        Ok(ParquetFile { writer, path: path.to_path_buf(), metadata })
    }

    pub fn append(&mut self, table: &Table) -> Result<(), TableError> {
        let err = |d: String| TableError { path: self.path.display().to_string(), detail: d };
        let batch = table.batch(&self.metadata).map_err(err)?;
        self.writer.write(&batch).map_err(|e| err(e.to_string()))?;
        self.writer.flush().map_err(|e| err(e.to_string()))
    }

    /// Bytes on disk so far.
    pub fn size(&self) -> usize {
        self.writer.bytes_written()
    }

    /// Writes the footer: the file is readable from here on.
    pub fn finish(self) -> Result<(), TableError> {
        let path = self.path.display().to_string();
        self.writer.close().map(|_| ()).map_err(|e| TableError { path, detail: e.to_string() })
    }
}

/// Writes a whole table as one file.
pub fn write(path: &Path, table: &Table, metadata: HashMap<String, String>) -> Result<(), TableError> {
    let mut f = ParquetFile::create(path, table, metadata)?;
    f.append(table)?;
    f.finish()
}

/// pandas' schema metadata for a frame whose index is the string column `index` (so that
/// `pd.read_parquet` gives back that index, as LeRobot's `tasks.parquet` needs).
pub fn pandas_index(index: &str, columns: &[(&str, &str)]) -> HashMap<String, String> {
    let mut cols: Vec<serde_json::Value> = columns
        .iter()
        .map(|(name, dtype)| serde_json::json!({"name": name, "field_name": name, "pandas_type": dtype, "numpy_type": dtype, "metadata": null}))
        .collect();
    cols.push(serde_json::json!({"name": null, "field_name": index, "pandas_type": "unicode", "numpy_type": "object", "metadata": null}));
    let meta = serde_json::json!({
        "index_columns": [index],
        "column_indexes": [{"name": null, "field_name": null, "pandas_type": "unicode", "numpy_type": "object", "metadata": {"encoding": "UTF-8"}}],
        "columns": cols,
        "creator": {"library": "libero-integral", "version": env!("CARGO_PKG_VERSION")},
        "pandas_version": "2.2.0",
    });
    HashMap::from([("pandas".to_string(), meta.to_string())])
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tables_are_written_as_row_groups_and_read_back() {
        let dir = std::env::temp_dir().join(format!("table-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("t.parquet");
        let table = |from: i64| {
            let mut t = Table::default();
            t.push("index", Column::I64(vec![from, from + 1]));
            t.push("action", Column::F32s { width: 3, values: vec![0.0, 1.0, 2.0, 3.0, 4.0, f32::NAN] });
            t.push("stats", Column::F64Lists(vec![vec![1.0], vec![2.0, 3.0]]));
            t.push("tasks", Column::StrLists(vec![vec!["a".into()], vec!["b".into(), "c".into()]]));
            t
        };
        let mut f = ParquetFile::create(&path, &table(0), HashMap::new()).unwrap();
        f.append(&table(0)).unwrap();
        f.append(&table(2)).unwrap();
        f.finish().unwrap();
        let reader =
            parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder::try_new(File::open(&path).unwrap()).unwrap();
        assert_eq!(reader.metadata().num_row_groups(), 2);
        let schema = reader.schema().clone();
        assert_eq!(
            schema.field_with_name("action").unwrap().data_type(),
            &DataType::FixedSizeList(Arc::new(Field::new("item", DataType::Float32, true)), 3)
        );
        let rows: usize = reader.build().unwrap().map(|b| b.unwrap().num_rows()).sum();
        assert_eq!(rows, 4);
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
