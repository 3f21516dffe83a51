//! PLY files (ascii, binary little- and big-endian): the scalar properties of the `vertex`
//! element, each a field with its type. Elements after `vertex` (faces) are left alone.

use std::path::Path;

use super::{CloudFile, push_parsed};
use crate::error::{Error, Result};
use crate::ros2::{PointField, datatype};

/// Reads the PLY file `bytes` (from `path`, named in errors).
pub fn read(bytes: &[u8], path: &Path) -> Result<CloudFile> {
    let parse = |line: usize, message: String| Error::Parse {
        path: path.into(),
        line,
        message,
    };
    let mut at = 0;
    let mut line_no = 0;
    let mut next_line = || -> Result<(usize, String)> {
        line_no += 1;
        let Some(end) = bytes[at..].iter().position(|&b| b == b'\n') else {
            return Err(parse(line_no, "the header ends before end_header".into()));
        };
        let line = String::from_utf8_lossy(&bytes[at..at + end])
            .trim()
            .to_string();
        at += end + 1;
        Ok((line_no, line))
    };
    let (_, magic) = next_line()?;
    if magic != "ply" {
        return Err(parse(
            1,
            format!("{magic:?} is not \"ply\": not a PLY file"),
        ));
    }
    let mut format = None;
    let mut vertices = None;
    let mut fields: Vec<(String, u8, usize)> = Vec::new();
    let mut in_vertex = false;
    loop {
        let (n, line) = next_line()?;
        let words: Vec<&str> = line.split_whitespace().collect();
        match words.as_slice() {
            ["end_header"] => break,
            [] | ["comment", ..] | ["obj_info", ..] => {}
            ["format", kind, _version] => format = Some((n, kind.to_string())),
            ["element", name, count] => {
                if vertices.is_some() {
                    in_vertex = false;
                    continue;
                }
                if *name != "vertex" {
                    return Err(parse(n, format!("element {name:?} before the vertices")));
                }
                let count = count
                    .parse()
                    .map_err(|_| parse(n, format!("{count:?} is not a vertex count")))?;
                vertices = Some(count);
                in_vertex = true;
            }
            ["property", "list", ..] if in_vertex => {
                return Err(parse(
                    n,
                    "a list property where a vertex takes scalars only".into(),
                ));
            }
            ["property", kind, name] if in_vertex => {
                let (datatype, size) = scalar(kind)
                    .ok_or_else(|| parse(n, format!("{kind:?} is not a PLY scalar type")))?;
                fields.push((name.to_string(), datatype, size));
            }
            ["property", ..] if in_vertex => {
                return Err(parse(n, format!("{line:?} is not `property TYPE NAME`")));
            }
            ["property", ..] => {}
            _ => return Err(parse(n, format!("{line:?} is not a PLY header line"))),
        }
    }
    let (format_line, format) =
        format.ok_or_else(|| parse(line_no, "the header has no format line".into()))?;
    let points: usize =
        vertices.ok_or_else(|| parse(line_no, "the header has no vertex element".into()))?;
    if fields.is_empty() {
        return Err(parse(
            line_no,
            "the vertex element has no properties".into(),
        ));
    }
    let step: usize = fields.iter().map(|f| f.2).sum();
    // A PointCloud2 holds at most 4 GiB of points.
    if points
        .checked_mul(step)
        .is_none_or(|total| total > u32::MAX as usize)
    {
        return Err(parse(
            line_no,
            format!("{points} vertices of {step} bytes are more than a PointCloud2 holds (4 GiB)"),
        ));
    }
    let body = &bytes[at..];
    let data = match format.as_str() {
        "ascii" => ascii(body, &fields, points, step, line_no + 1).map_err(|(l, m)| parse(l, m))?,
        "binary_little_endian" | "binary_big_endian" => {
            let Some(raw) = body.get(..points * step) else {
                return Err(Error::Dataset {
                    path: path.into(),
                    message: format!(
                        "{points} vertices of {step} bytes need {} bytes after the header at \
                         byte {at}, the file has {}",
                        points * step,
                        body.len()
                    ),
                });
            };
            let mut data = raw.to_vec();
            if format == "binary_big_endian" {
                for point in data.chunks_exact_mut(step) {
                    let mut offset = 0;
                    for &(_, _, size) in &fields {
                        point[offset..offset + size].reverse();
                        offset += size;
                    }
                }
            }
            data
        }
        other => {
            return Err(parse(
                format_line,
                format!(
                    "format {other:?} is none of ascii, binary_little_endian, binary_big_endian"
                ),
            ));
        }
    };
    let mut offset = 0;
    let fields = fields
        .iter()
        .map(|(name, datatype, size)| {
            let field = PointField {
                name: name.clone(),
                offset,
                datatype: *datatype,
                count: 1,
            };
            offset += *size as u32;
            field
        })
        .collect();
    Ok(CloudFile {
        fields,
        point_step: step,
        width: points,
        height: 1,
        data,
    })
}

/// A PLY scalar type's PointField datatype and size.
fn scalar(kind: &str) -> Option<(u8, usize)> {
    Some(match kind {
        "char" | "int8" => (datatype::INT8, 1),
        "uchar" | "uint8" => (datatype::UINT8, 1),
        "short" | "int16" => (datatype::INT16, 2),
        "ushort" | "uint16" => (datatype::UINT16, 2),
        "int" | "int32" => (datatype::INT32, 4),
        "uint" | "uint32" => (datatype::UINT32, 4),
        "float" | "float32" => (datatype::FLOAT32, 4),
        "double" | "float64" => (datatype::FLOAT64, 8),
        _ => return None,
    })
}

/// The vertices of ascii data, packed little-endian; an error names its line.
fn ascii(
    body: &[u8],
    fields: &[(String, u8, usize)],
    points: usize,
    step: usize,
    first: usize,
) -> std::result::Result<Vec<u8>, (usize, String)> {
    let text = String::from_utf8_lossy(body);
    let mut lines = text.lines().enumerate();
    // Not more than the text could hold: the count is the file's word.
    let mut out = Vec::with_capacity((points * step).min(body.len()));
    for read in 0..points {
        let Some((k, line)) = lines.next() else {
            return Err((
                first + read,
                format!("{read} vertices for the {points} the header promised"),
            ));
        };
        let words: Vec<&str> = line.split_whitespace().collect();
        if words.len() < fields.len() {
            return Err((
                first + k,
                format!("{} values for {} properties", words.len(), fields.len()),
            ));
        }
        for ((name, datatype, _), word) in fields.iter().zip(&words) {
            push_parsed(*datatype, word, &mut out)
                .map_err(|()| (first + k, format!("{word:?} is not a {name} value")))?;
        }
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn header(format: &str) -> String {
        format!(
            "ply\nformat {format} 1.0\ncomment made by hand\nelement vertex 2\n\
             property float x\nproperty float y\nproperty float z\nproperty ushort ring\n\
             element face 0\nproperty list uchar int vertex_indices\nend_header\n"
        )
    }

    fn packed(big: bool) -> Vec<u8> {
        let mut b = Vec::new();
        for (x, ring) in [(1.5f32, 3u16), (-2.0, 7)] {
            for v in [x, 2.0 * x, 0.25] {
                b.extend(if big {
                    v.to_be_bytes()
                } else {
                    v.to_le_bytes()
                });
            }
            b.extend(if big {
                ring.to_be_bytes()
            } else {
                ring.to_le_bytes()
            });
        }
        b
    }

    #[test]
    fn ascii_and_both_binary_orders_give_the_same_points() {
        let path = Path::new("a.ply");
        let with = |format: &str, body: &[u8]| {
            let mut f = header(format).into_bytes();
            f.extend_from_slice(body);
            read(&f, path).unwrap()
        };
        let little = with("binary_little_endian", &packed(false));
        let big = with("binary_big_endian", &packed(true));
        let ascii = with("ascii", b"1.5 3 0.25 3\n-2 -4 0.25 7\n");
        assert_eq!(little.data, packed(false));
        assert_eq!(big.data, little.data);
        assert_eq!(ascii.data, little.data);
        assert_eq!((little.point_step, little.width, little.height), (14, 2, 1));
        assert_eq!(little.fields[3].name, "ring");
        assert_eq!(little.fields[3].offset, 12);
    }

    #[test]
    fn bad_files_name_the_line_or_byte() {
        let path = Path::new("bad.ply");
        let err = |f: String| read(f.as_bytes(), path).unwrap_err().to_string();
        let list = header("ascii").replace("property ushort ring", "property list uchar int ring");
        let e = err(list);
        assert!(e.contains("bad.ply:8:") && e.contains("list"), "{e}");
        let e = err(format!("{}1 2 3 4\n", header("ascii")));
        assert!(e.contains("1 vertices for the 2"), "{e}");
        let e = err(format!("{}\u{1}\u{2}", header("binary_little_endian")));
        assert!(e.contains("need 28 bytes"), "{e}");
        let bare = "ply\nformat binary_little_endian 1.0\nelement vertex 2\nend_header\n";
        assert!(err(bare.into()).contains("no properties"));
        let e = err(header("ascii").replace("property float y", "property flo at y"));
        assert!(e.contains("bad.ply:6:"), "{e}");
        let e = err(header("ascii").replace("ply\n", "plx\n"));
        assert!(e.contains("bad.ply:1:"), "{e}");
    }
}
