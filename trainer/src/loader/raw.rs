//! The two largest columns of a row group, `actions` and the point-cloud blobs, decoded straight from their
//! Parquet pages with the `parquet` crate's column reader rather than through Arrow arrays: the blobs stay
//! slices of the decompressed pages (no copy into an Arrow buffer), and the per-joint trajectories are
//! checked against their repetition levels in one pass (no Arrow list offsets and validity built level by
//! level). Every read is checked against the column's Parquet layout and the dataset's shape, so a file
//! that differs is an error naming the column, never a misread.

use std::sync::Arc;

use arrow_buffer::ScalarBuffer;
use parquet::basic::Type as PhysicalType;
use parquet::column::reader::ColumnReaderImpl;
use parquet::data_type::{FixedLenByteArray, FixedLenByteArrayType, FloatType};
use parquet::file::metadata::{ColumnChunkMetaData, ParquetMetaData};
use parquet::file::reader::Length;
use parquet::file::serialized_reader::SerializedPageReader;

use satdata_format::shard::RowGroupBytes;

use super::block::Lists;

/// The metadata of column chunk `column` (a root column name or a leaf path) of row group `group`, after
/// checking that its bytes lie inside the file (a footer could claim any range).
fn chunk<'m>(
    file_len: u64,
    meta: &'m ParquetMetaData,
    group: usize,
    column: &str,
) -> Result<&'m ColumnChunkMetaData, String> {
    let chunk = meta
        .row_group(group)
        .columns()
        .iter()
        .find(|c| {
            c.column_descr()
                .path()
                .parts()
                .first()
                .is_some_and(|p| p == column)
        })
        .ok_or_else(|| format!("no column `{column}`"))?;
    let (start, len) = chunk.byte_range();
    match start.checked_add(len) {
        Some(end) if end <= file_len => Ok(chunk),
        _ => Err(format!(
            "column `{column}` claims bytes {start}..{} of a {file_len}-byte file",
            start.saturating_add(len)
        )),
    }
}

/// A nullable fixed-size binary column (`points`, `colors`): per row, its value as a slice of a
/// decompressed page, or none.
pub(crate) struct Blobs {
    values: Vec<FixedLenByteArray>,
    /// Per row: index into `values`, or `u32::MAX` for a null.
    index: Vec<u32>,
    width: usize,
}

impl Blobs {
    /// Row `i`'s bytes, or `None` where it is null.
    pub(crate) fn value(&self, i: usize) -> Option<&[u8]> {
        let k = *self.index.get(i)?;
        self.values.get(k as usize).map(|v| v.data())
    }
    /// Bytes per value.
    pub(crate) fn width(&self) -> usize {
        self.width
    }
}

/// The column chunks of one row group, read from its shard in one piece.
pub(crate) struct RowGroupFile<'a> {
    bytes: Arc<RowGroupBytes>,
    len: u64,
    meta: &'a ParquetMetaData,
    group: usize,
    rows: usize,
}

impl<'a> RowGroupFile<'a> {
    /// Reads row group `group` of `meta` from `bytes` (which must hold the columns read).
    pub(crate) fn new(
        bytes: RowGroupBytes,
        meta: &'a ParquetMetaData,
        group: usize,
    ) -> Result<RowGroupFile<'a>, String> {
        let rows = usize::try_from(meta.row_group(group).num_rows())
            .map_err(|_| "a negative row count in the footer".to_string())?;
        Ok(RowGroupFile {
            len: bytes.len(),
            bytes: Arc::new(bytes),
            meta,
            group,
            rows,
        })
    }

    /// Reads the fixed-size binary column `column`, whose values must be `width` bytes.
    pub(crate) fn blobs(&mut self, column: &str, width: usize) -> Result<Blobs, String> {
        let chunk = chunk(self.len, self.meta, self.group, column)?;
        let d = chunk.column_descr_ptr();
        if d.physical_type() != PhysicalType::FIXED_LEN_BYTE_ARRAY
            || d.max_rep_level() != 0
            || d.max_def_level() > 1
            || d.type_length() as usize != width
        {
            return Err(format!(
                "`{column}` is {} of {} bytes (repetition {}, definition {}), expected a \
                 FIXED_LEN_BYTE_ARRAY of {width} bytes",
                d.physical_type(),
                d.type_length(),
                d.max_rep_level(),
                d.max_def_level()
            ));
        }
        let pages = SerializedPageReader::new(self.bytes.clone(), chunk, self.rows, None)
            .map_err(|e| format!("`{column}`: {e}"))?;
        let mut reader = ColumnReaderImpl::<FixedLenByteArrayType>::new(d.clone(), Box::new(pages));
        let mut def = Vec::with_capacity(self.rows);
        let mut values = Vec::with_capacity(self.rows);
        let (records, _, _) = reader
            .read_records(self.rows, Some(&mut def), None, &mut values)
            .map_err(|e| format!("`{column}`: {e}"))?;
        if records != self.rows {
            return Err(format!(
                "`{column}` holds {records} rows, the footer says {}",
                self.rows
            ));
        }
        let index: Vec<u32> = if d.max_def_level() == 0 {
            (0..self.rows as u32).collect()
        } else {
            let mut next = 0u32;
            def.iter()
                .map(|&l| {
                    if l == 1 {
                        next += 1;
                        next - 1
                    } else {
                        u32::MAX
                    }
                })
                .collect()
        };
        if index.len() != self.rows
            || values.len() != index.iter().filter(|&&k| k != u32::MAX).count()
            || values.iter().any(|v| v.data().len() != width)
        {
            return Err(format!("`{column}`: values and nulls disagree"));
        }
        Ok(Blobs {
            values,
            index,
            width,
        })
    }

    /// Reads `list<list<float32>>` column `column` whose inner lists must hold `width` values: per row its
    /// tokens, each `width` values.
    pub(crate) fn nested_f32(&mut self, column: &str, width: usize) -> Result<Lists<f32>, String> {
        let chunk = chunk(self.len, self.meta, self.group, column)?;
        let d = chunk.column_descr_ptr();
        if d.physical_type() != PhysicalType::FLOAT
            || d.max_rep_level() != 2
            || d.max_def_level() != 2
        {
            return Err(format!(
                "`{column}` is {} (repetition {}, definition {}), expected a required \
                 list<fixed_size_list<float32>>",
                d.physical_type(),
                d.max_rep_level(),
                d.max_def_level()
            ));
        }
        // The footer's level count sizes the buffers, capped so that a hostile footer cannot ask for an
        // allocation the data does not back (the buffers grow past it if the pages really hold more).
        let levels = (chunk.num_values().max(0) as usize).min(self.rows.saturating_mul(4096));
        let pages = SerializedPageReader::new(self.bytes.clone(), chunk, self.rows, None)
            .map_err(|e| format!("`{column}`: {e}"))?;
        let mut reader = ColumnReaderImpl::<FloatType>::new(d.clone(), Box::new(pages));
        let mut def = Vec::with_capacity(levels);
        let mut rep = Vec::with_capacity(levels);
        let mut values = Vec::with_capacity(levels);
        let (records, _, _) = reader
            .read_records(self.rows, Some(&mut def), Some(&mut rep), &mut values)
            .map_err(|e| format!("`{column}`: {e}"))?;
        if records != self.rows || rep.len() != def.len() {
            return Err(format!(
                "`{column}` holds {records} rows, the footer says {}",
                self.rows
            ));
        }
        let offsets =
            token_offsets(&rep, &def, self.rows, width).map_err(|m| format!("`{column}`: {m}"))?;
        if offsets.last().copied().unwrap_or(0) as usize * width != values.len() {
            return Err(format!("`{column}`: values and levels disagree"));
        }
        Ok(Lists::new(
            ScalarBuffer::from(offsets),
            ScalarBuffer::from(values),
            width,
        ))
    }
}

/// The token offsets of `rows` rows of a `list<list<T>>` leaf from its repetition and definition levels
/// (maximum 2 each): a row starts at repetition 0, a token at repetition 0 or 1; an empty row is one level of
/// definition 0. Every token must hold exactly `width` values (definition 2, repetition 2 after its first).
fn token_offsets(rep: &[i16], def: &[i16], rows: usize, width: usize) -> Result<Vec<i32>, String> {
    let n = rep.len();
    let mut offsets = Vec::with_capacity(rows + 1);
    offsets.push(0i32);
    let (mut pos, mut tokens) = (0usize, 0i32);
    for row in 0..rows {
        if pos >= n || rep[pos] != 0 {
            return Err(format!("row {row} does not start where its levels say"));
        }
        if def[pos] == 0 {
            pos += 1;
            offsets.push(tokens);
            continue;
        }
        loop {
            let end = pos + width;
            // Folds without an early exit, so that the compiler vectorizes the checks.
            let whole = width > 0
                && end <= n
                && def[pos..end].iter().fold(true, |ok, &l| ok & (l == 2))
                && rep[pos + 1..end].iter().fold(true, |ok, &l| ok & (l == 2))
                && (end == n || rep[end] != 2);
            if !whole {
                return Err(format!(
                    "row {row}: a joint trajectory that is not {width} steps"
                ));
            }
            tokens = tokens
                .checked_add(1)
                .ok_or_else(|| "too many tokens".to_string())?;
            pos = end;
            if pos == n || rep[pos] == 0 {
                break;
            }
        }
        offsets.push(tokens);
    }
    if pos != n {
        return Err(format!("{} levels after the last row", n - pos));
    }
    Ok(offsets)
}

#[cfg(test)]
mod tests {
    use super::token_offsets;

    #[test]
    fn token_offsets_follow_the_levels() {
        // Row 0: two tokens of 3; row 1: empty; row 2: one token.
        let rep = [0, 2, 2, 1, 2, 2, 0, 0, 2, 2];
        let def = [2, 2, 2, 2, 2, 2, 0, 2, 2, 2];
        assert_eq!(token_offsets(&rep, &def, 3, 3).unwrap(), vec![0, 2, 2, 3]);
        // A token of 2 values where 3 are expected, one of 4, a missing row, an extra level, a null.
        assert!(token_offsets(&[0, 2, 1, 2, 2], &[2; 5], 1, 3).is_err());
        assert!(token_offsets(&[0, 2, 2, 2], &[2; 4], 1, 3).is_err());
        assert!(token_offsets(&[0, 2, 2], &[2; 3], 2, 3).is_err());
        assert!(token_offsets(&[0, 2, 2, 0], &[2; 4], 1, 3).is_err());
        assert!(token_offsets(&[0, 2, 2], &[2, 1, 2], 1, 3).is_err());
        assert!(token_offsets(&[0, 2, 2], &[2; 3], 1, 0).is_err());
    }
}
