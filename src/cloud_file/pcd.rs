//! PCD files (PCL's Point Cloud Data, version 0.7): the header, then `DATA ascii`, `binary`
//! (points packed, field after field) or `binary_compressed` (LZF, each field's values for all
//! points together). Every field is kept with its type and count; PCL's padding fields (`_`)
//! keep their bytes but get no name.

use std::path::Path;

use super::{CloudFile, lzf, push_parsed};
use crate::error::{Error, Result};
use crate::ros2::{PointField, datatype};

/// Reads the PCD file `bytes` (from `path`, named in errors).
pub fn read(bytes: &[u8], path: &Path) -> Result<CloudFile> {
    let parse = |line: usize, message: String| Error::Parse {
        path: path.into(),
        line,
        message,
    };
    let header = Header::read(bytes, path)?;
    let step = header.point_step();
    let n = header.points;
    let data = &bytes[header.data_at..];
    let bad = |message: String| Error::Dataset {
        path: path.into(),
        message,
    };
    let packed = match header.data.as_str() {
        "ascii" => ascii(data, &header, header.data_line + 1).map_err(|(l, m)| parse(l, m))?,
        "binary" => {
            if data.len() < n * step {
                return Err(bad(format!(
                    "POINTS {n} of {step} bytes need {} bytes after the header at byte {}, \
                     the file has {}",
                    n * step,
                    header.data_at,
                    data.len()
                )));
            }
            data[..n * step].to_vec()
        }
        "binary_compressed" => {
            let word = |at: usize| {
                data.get(at..at + 4)
                    .map(|b| u32::from_le_bytes(b.try_into().expect("4 bytes")) as usize)
            };
            let (Some(compressed), Some(size)) = (word(0), word(4)) else {
                return Err(bad(format!(
                    "binary_compressed data at byte {} is too short for its two sizes",
                    header.data_at
                )));
            };
            if size != n * step {
                return Err(bad(format!(
                    "binary_compressed data holds {size} bytes, POINTS {n} of {step} bytes \
                     are {}",
                    n * step
                )));
            }
            let Some(input) = data.get(8..8 + compressed) else {
                return Err(bad(format!(
                    "{compressed} bytes of compressed data promised at byte {}, {} there",
                    header.data_at + 8,
                    data.len().saturating_sub(8)
                )));
            };
            let columns = lzf::decompress(input, size)
                .map_err(|e| bad(format!("binary_compressed data: {e}")))?;
            header.rows_from_columns(&columns)
        }
        other => {
            return Err(parse(
                header.data_line,
                format!("DATA {other:?} is none of ascii, binary, binary_compressed"),
            ));
        }
    };
    Ok(CloudFile {
        fields: header.point_fields(),
        point_step: step,
        width: header.width,
        height: header.height,
        data: packed,
    })
}

/// One PCD field.
#[derive(Debug, Clone)]
struct Field {
    name: String,
    size: usize,
    kind: u8,
    count: usize,
}

impl Field {
    fn bytes(&self) -> usize {
        self.size * self.count
    }

    /// The PointField datatype, if PointCloud2 has one.
    fn datatype(&self) -> Option<u8> {
        Some(match (self.kind, self.size) {
            (b'I', 1) => datatype::INT8,
            (b'U', 1) => datatype::UINT8,
            (b'I', 2) => datatype::INT16,
            (b'U', 2) => datatype::UINT16,
            (b'I', 4) => datatype::INT32,
            (b'U', 4) => datatype::UINT32,
            (b'F', 4) => datatype::FLOAT32,
            (b'F', 8) => datatype::FLOAT64,
            _ => return None,
        })
    }
}

#[derive(Debug)]
struct Header {
    fields: Vec<Field>,
    width: usize,
    height: usize,
    points: usize,
    data: String,
    /// The 1-based line of `DATA`.
    data_line: usize,
    /// Where the data starts.
    data_at: usize,
}

impl Header {
    fn read(bytes: &[u8], path: &Path) -> Result<Header> {
        let parse = |line: usize, message: String| Error::Parse {
            path: path.into(),
            line,
            message,
        };
        let mut keys: std::collections::HashMap<String, (usize, Vec<String>)> = Default::default();
        let mut at = 0;
        let mut line_no = 0;
        let (data, data_line) = loop {
            line_no += 1;
            let Some(end) = bytes[at..].iter().position(|&b| b == b'\n') else {
                return Err(parse(
                    line_no,
                    "the header ends before its DATA line".into(),
                ));
            };
            let line = std::str::from_utf8(&bytes[at..at + end])
                .map_err(|_| parse(line_no, "the header is not text".into()))?
                .trim();
            at += end + 1;
            if line.is_empty() || line.starts_with('#') {
                continue;
            }
            let mut words = line.split_whitespace();
            let key = words.next().expect("a non-empty line").to_ascii_uppercase();
            let values: Vec<String> = words.map(str::to_string).collect();
            if key == "DATA" {
                let [kind] = values.as_slice() else {
                    return Err(parse(line_no, "DATA takes one word".into()));
                };
                break (kind.to_ascii_lowercase(), line_no);
            }
            keys.insert(key, (line_no, values));
        };
        let get = |key: &str| {
            keys.get(key)
                .ok_or_else(|| parse(data_line, format!("the header has no {key} line")))
        };
        let number = |key: &str| -> Result<usize> {
            let (line, values) = get(key)?;
            match values.as_slice() {
                [v] => v
                    .parse()
                    .map_err(|_| parse(*line, format!("{key} {v:?} is not a count"))),
                _ => Err(parse(*line, format!("{key} takes one number"))),
            }
        };
        let (fields_line, names) = get("FIELDS")?;
        let (size_line, sizes) = get("SIZE")?;
        let (type_line, types) = get("TYPE")?;
        let counts = match keys.get("COUNT") {
            Some((line, counts)) => (*line, counts.clone()),
            None => (*fields_line, vec!["1".to_string(); names.len()]),
        };
        for (line, what, list) in [
            (*size_line, "SIZE", sizes),
            (*type_line, "TYPE", types),
            (counts.0, "COUNT", &counts.1),
        ] {
            if list.len() != names.len() {
                return Err(parse(
                    line,
                    format!(
                        "{what} has {} entries for {} FIELDS",
                        list.len(),
                        names.len()
                    ),
                ));
            }
        }
        if names.is_empty() {
            return Err(parse(*fields_line, "FIELDS names no field".into()));
        }
        let mut fields = Vec::with_capacity(names.len());
        for (k, name) in names.iter().enumerate() {
            let size: usize = sizes[k]
                .parse()
                .map_err(|_| parse(*size_line, format!("SIZE {:?} is not a size", sizes[k])))?;
            let count: usize = counts.1[k]
                .parse()
                .ok()
                .filter(|&n: &usize| n > 0)
                .ok_or_else(|| {
                    parse(counts.0, format!("COUNT {:?} is not a count", counts.1[k]))
                })?;
            let kind = types[k].to_ascii_uppercase().into_bytes();
            let field = Field {
                name: name.clone(),
                size,
                kind: kind.first().copied().unwrap_or(b'?'),
                count,
            };
            if kind.len() != 1 || field.datatype().is_none() {
                return Err(parse(
                    *type_line,
                    format!(
                        "field {name:?}: TYPE {} of SIZE {size} has no PointCloud2 datatype \
                         (I or U of 1, 2, 4 bytes, F of 4 or 8)",
                        types[k]
                    ),
                ));
            }
            fields.push(field);
        }
        let width = number("WIDTH")?;
        let height = keys
            .contains_key("HEIGHT")
            .then(|| number("HEIGHT"))
            .transpose()?;
        let height = height.unwrap_or(1);
        let points = match keys.get("POINTS") {
            Some(_) => number("POINTS")?,
            None => width.saturating_mul(height),
        };
        if width.checked_mul(height) != Some(points) {
            let line = keys.get("POINTS").map_or(data_line, |p| p.0);
            return Err(parse(
                line,
                format!("POINTS {points} is not WIDTH × HEIGHT = {width} × {height}"),
            ));
        }
        // A PointCloud2 holds at most 4 GiB of points.
        let step = fields.iter().try_fold(0usize, |sum, f| {
            f.size.checked_mul(f.count)?.checked_add(sum)
        });
        let small = |n: usize| n <= u32::MAX as usize;
        let fits = step
            .filter(|&step| small(step) && small(width) && small(height))
            .and_then(|step| step.checked_mul(points))
            .is_some_and(small);
        if !fits {
            return Err(parse(
                data_line,
                format!(
                    "{points} points of these fields are more than a PointCloud2 holds (4 GiB)"
                ),
            ));
        }
        Ok(Header {
            fields,
            width,
            height,
            points,
            data,
            data_line,
            data_at: at,
        })
    }

    fn point_step(&self) -> usize {
        self.fields.iter().map(Field::bytes).sum()
    }

    /// The fields as PointCloud2 fields, at their offsets; padding (`_`) left out.
    fn point_fields(&self) -> Vec<PointField> {
        let mut offset = 0;
        let mut out = Vec::new();
        for f in &self.fields {
            if f.name != "_" {
                out.push(PointField {
                    name: f.name.clone(),
                    offset: offset as u32,
                    datatype: f.datatype().expect("checked in the header"),
                    count: f.count as u32,
                });
            }
            offset += f.bytes();
        }
        out
    }

    /// Points packed row by row from `columns`, each field's values for all points together.
    fn rows_from_columns(&self, columns: &[u8]) -> Vec<u8> {
        let (n, step) = (self.points, self.point_step());
        let mut rows = vec![0u8; n * step];
        let (mut column_at, mut offset) = (0, 0);
        for f in &self.fields {
            let b = f.bytes();
            for (i, value) in columns[column_at..column_at + n * b]
                .chunks_exact(b)
                .enumerate()
            {
                rows[i * step + offset..i * step + offset + b].copy_from_slice(value);
            }
            column_at += n * b;
            offset += b;
        }
        rows
    }
}

/// The points of `DATA ascii` text, packed; an error names its line (`first` is the first
/// data line's number).
fn ascii(
    data: &[u8],
    header: &Header,
    first: usize,
) -> std::result::Result<Vec<u8>, (usize, String)> {
    let text = std::str::from_utf8(data).map_err(|_| (first, "the data is not text".into()))?;
    // Not more than the text could hold: the count is the file's word.
    let mut out = Vec::with_capacity((header.points * header.point_step()).min(data.len()));
    let per_point: usize = header.fields.iter().map(|f| f.count).sum();
    let mut read = 0;
    for (k, line) in text.lines().enumerate() {
        let line_no = first + k;
        let words: Vec<&str> = line.split_whitespace().collect();
        if words.is_empty() {
            continue;
        }
        if read == header.points {
            return Err((
                line_no,
                format!("more points than POINTS {}", header.points),
            ));
        }
        if words.len() != per_point {
            return Err((
                line_no,
                format!("{} values for {per_point} per point", words.len()),
            ));
        }
        let mut values = words.iter();
        for f in &header.fields {
            let datatype = f.datatype().expect("checked in the header");
            for _ in 0..f.count {
                let word = values.next().expect("counted above");
                push_parsed(datatype, word, &mut out)
                    .map_err(|()| (line_no, format!("{word:?} is not a {} value", f.name)))?;
            }
        }
        read += 1;
    }
    if read != header.points {
        return Err((
            first + text.lines().count(),
            format!("{read} points for POINTS {}", header.points),
        ));
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    const HEAD: &str = "# .PCD v0.7 - Point Cloud Data file format\nVERSION 0.7\n\
        FIELDS x y z _ ring\nSIZE 4 4 4 1 2\nTYPE F F F U U\nCOUNT 1 1 1 1 1\n\
        WIDTH 2\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS 2\n";

    fn packed() -> Vec<u8> {
        let mut b = Vec::new();
        for (x, ring) in [(1.5f32, 3u16), (-2.0, 7)] {
            for v in [x, 2.0 * x, 0.25] {
                b.extend(v.to_le_bytes());
            }
            b.push(0);
            b.extend(ring.to_le_bytes());
        }
        b
    }

    fn file(data: &str, body: &[u8]) -> Vec<u8> {
        let mut f = format!("{HEAD}DATA {data}\n").into_bytes();
        f.extend_from_slice(body);
        f
    }

    #[test]
    fn ascii_binary_and_compressed_data_give_the_same_points() {
        let path = Path::new("a.pcd");
        let ascii = read(&file("ascii", b"1.5 3 0.25 0 3\n-2 -4 0.25 0 7\n"), path).unwrap();
        let binary = read(&file("binary", &packed()), path).unwrap();
        // Column by column, all literal runs.
        let rows = packed();
        let mut columns = Vec::new();
        for (offset, len) in [(0, 4), (4, 4), (8, 4), (12, 1), (13, 2)] {
            for i in 0..2 {
                columns.extend_from_slice(&rows[i * 15 + offset..i * 15 + offset + len]);
            }
        }
        let mut lzf = Vec::new();
        for run in columns.chunks(32) {
            lzf.push(run.len() as u8 - 1);
            lzf.extend_from_slice(run);
        }
        let mut body = (lzf.len() as u32).to_le_bytes().to_vec();
        body.extend((columns.len() as u32).to_le_bytes());
        body.extend(lzf);
        let compressed = read(&file("binary_compressed", &body), path).unwrap();
        assert_eq!(binary.data, packed());
        assert_eq!(ascii.data, binary.data);
        assert_eq!(compressed.data, binary.data);
        assert_eq!(binary.point_step, 15);
        let names: Vec<_> = binary
            .fields
            .iter()
            .map(|f| (f.name.as_str(), f.offset))
            .collect();
        assert_eq!(names, [("x", 0), ("y", 4), ("z", 8), ("ring", 13)]);
        assert_eq!(binary.fields[3].datatype, datatype::UINT16);
    }

    #[test]
    fn bad_files_name_the_file_and_the_line_or_byte() {
        let path = Path::new("bad.pcd");
        let err = |bytes: Vec<u8>| read(&bytes, path).unwrap_err().to_string();
        let e = err(file("lzma", b""));
        assert!(e.contains("bad.pcd:11:") && e.contains("lzma"), "{e}");
        let e = err(file("binary", &packed()[..20]));
        assert!(e.contains("need 30 bytes") && e.contains("byte"), "{e}");
        let e = err(file("ascii", b"1 2 3 0 1\n"));
        assert!(e.contains("1 points for POINTS 2"), "{e}");
        let e = err(file("ascii", b"1 2 3 0 1\n1 2 x 0 1\n"));
        assert!(e.contains("bad.pcd:13:") && e.contains("\"x\""), "{e}");
        let e = err(HEAD.replace("POINTS 2", "POINTS 3").into_bytes());
        assert!(e.contains("header ends"), "{e}");
        let e = err(format!("{}DATA binary\n", HEAD.replace("POINTS 2", "POINTS 3")).into_bytes());
        assert!(
            e.contains("bad.pcd:10:") && e.contains("WIDTH × HEIGHT"),
            "{e}"
        );
        let e = err(format!(
            "{}DATA binary\n",
            HEAD.replace("TYPE F F F U U", "TYPE F F F U I8")
        )
        .into_bytes());
        assert!(e.contains("bad.pcd:5:"), "{e}");
        let e = err(format!(
            "{}DATA binary\n",
            HEAD.replace("COUNT 1 1 1 1 1", "COUNT 1 1 1 0 1")
        )
        .into_bytes());
        assert!(e.contains("bad.pcd:6:") && e.contains("COUNT \"0\""), "{e}");
        let huge = HEAD
            .replace("WIDTH 2", "WIDTH 4000000000")
            .replace("POINTS 2", "POINTS 4000000000");
        let e = err(format!("{huge}DATA ascii\n1 2 3 0 1\n").into_bytes());
        assert!(e.contains("4 GiB"), "{e}");
    }
}
