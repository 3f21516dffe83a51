//! Parsers for the KITTI odometry text and binary files. Each takes the file's bytes or text and
//! the path (for messages only), so tests run on in-memory data.

use std::path::Path;

use crate::error::{Error, Result};
use crate::math::{Isometry, isometry_from_row_major_3x4};

/// Bytes of one KITTI point: float32 x, y, z, reflectance.
pub const POINT_BYTES: usize = 16;

pub(crate) fn parse_error(path: &Path, line: usize, message: impl Into<String>) -> Error {
    Error::Parse {
        path: path.to_path_buf(),
        line,
        message: message.into(),
    }
}

/// Lines of `text` numbered from 1, with trailing blank lines dropped (a final newline, or
/// several, is not a frame). A blank line before the last non-blank one is kept and rejected by
/// the caller as a malformed entry.
pub(crate) fn numbered_lines(text: &str) -> impl Iterator<Item = (usize, &str)> {
    let last = text
        .lines()
        .enumerate()
        .filter(|(_, l)| !l.trim().is_empty())
        .map(|(i, _)| i + 1)
        .last()
        .unwrap_or(0);
    text.lines().enumerate().take(last).map(|(i, l)| (i + 1, l))
}

/// The numbers of `fields`, exactly `N` of them, or an error naming line `line` of `path`.
pub(crate) fn parse_numbers<const N: usize>(
    fields: &str,
    path: &Path,
    line: usize,
    what: &str,
) -> Result<[f64; N]> {
    let mut out = [0.0; N];
    let mut count = 0;
    for (column, token) in fields.split_whitespace().enumerate() {
        if count == N {
            let total = fields.split_whitespace().count();
            return Err(parse_error(
                path,
                line,
                format!("{what}: expected {N} numbers, found {total}"),
            ));
        }
        let value: f64 = token.parse().map_err(|_| {
            parse_error(
                path,
                line,
                format!("{what}: field {} is {token:?}, not a number", column + 1),
            )
        })?;
        if !value.is_finite() {
            return Err(parse_error(
                path,
                line,
                format!(
                    "{what}: field {} is {token}, not a finite number",
                    column + 1
                ),
            ));
        }
        out[count] = value;
        count += 1;
    }
    if count != N {
        return Err(parse_error(
            path,
            line,
            format!("{what}: expected {N} numbers, found {count}"),
        ));
    }
    Ok(out)
}

/// A 3×4 `[R|t]` line as a rigid transform, or an error naming the line.
fn parse_transform(fields: &str, path: &Path, line: usize, what: &str) -> Result<Isometry> {
    let numbers = parse_numbers::<12>(fields, path, line, what)?;
    isometry_from_row_major_3x4(&numbers)
        .map_err(|m| parse_error(path, line, format!("{what}: {m}")))
}

/// Parses a KITTI poses file: line `i` is the 3×4 `[R|t]` of camera 0 at frame `i` in camera 0
/// at frame 0 (`cam0_from_cam`).
///
/// ```
/// let text = "1 0 0 0 0 1 0 0 0 0 1 0\n1 0 0 0.5 0 1 0 0 0 0 1 2\n";
/// let poses = scanmap::kitti::parse_poses(text, "poses.txt".as_ref()).unwrap();
/// assert_eq!(poses.len(), 2);
/// assert_eq!(poses[1].translation.vector.z, 2.0);
/// ```
pub fn parse_poses(text: &str, path: &Path) -> Result<Vec<Isometry>> {
    numbered_lines(text)
        .map(|(line, fields)| parse_transform(fields, path, line, "pose"))
        .collect()
}

/// Parses a KITTI `times.txt`: one time in seconds from the sequence start per line.
pub fn parse_times(text: &str, path: &Path) -> Result<Vec<f64>> {
    numbered_lines(text)
        .map(|(line, fields)| {
            let [seconds] = parse_numbers::<1>(fields, path, line, "time")?;
            if seconds < 0.0 {
                return Err(parse_error(
                    path,
                    line,
                    format!("time {seconds} s is negative"),
                ));
            }
            Ok(seconds)
        })
        .collect()
}

/// The `Tr:` transform of a KITTI `calib.txt` (velodyne → camera 0, `cam0_from_lidar`), or
/// `None` if the file has no `Tr:` line.
pub fn parse_calib(text: &str, path: &Path) -> Result<Option<Isometry>> {
    for (index, raw) in text.lines().enumerate() {
        if let Some(fields) = raw.trim_start().strip_prefix("Tr:") {
            return parse_transform(fields, path, index + 1, "Tr").map(Some);
        }
    }
    Ok(None)
}

/// Checks that `bytes` is a whole number of KITTI points and returns how many.
pub fn check_scan(bytes: &[u8], path: &Path) -> Result<usize> {
    if !bytes.len().is_multiple_of(POINT_BYTES) {
        return Err(Error::BinSize {
            path: path.to_path_buf(),
            len: bytes.len() as u64,
        });
    }
    Ok(bytes.len() / POINT_BYTES)
}

/// The points of a KITTI scan as `[x, y, z, reflectance]`; a trailing partial point is ignored
/// (use [`check_scan`] first to reject it).
pub fn scan_points(bytes: &[u8]) -> impl Iterator<Item = [f32; 4]> + '_ {
    bytes.chunks_exact(POINT_BYTES).map(|p| {
        let f = |i: usize| f32::from_le_bytes([p[i], p[i + 1], p[i + 2], p[i + 3]]);
        [f(0), f(4), f(8), f(12)]
    })
}

/// The frame number of a scan file name `NNNNNN.bin`, `None` for any other name.
///
/// ```
/// assert_eq!(scanmap::kitti::frame_number("000042.bin"), Some(42));
/// assert_eq!(scanmap::kitti::frame_number("notes.txt"), None);
/// ```
pub fn frame_number(file_name: &str) -> Option<usize> {
    let stem = file_name.strip_suffix(".bin")?;
    if stem.is_empty() || stem.len() > 9 || !stem.bytes().all(|b| b.is_ascii_digit()) {
        return None;
    }
    stem.parse().ok()
}

#[cfg(test)]
mod tests {
    use super::*;

    const IDENTITY: &str = "1 0 0 0 0 1 0 0 0 0 1 0";

    fn p() -> &'static Path {
        Path::new("poses.txt")
    }

    #[test]
    fn a_pose_line_with_eleven_numbers_names_its_line() {
        let text = format!("{IDENTITY}\n1 0 0 0 0 1 0 0 0 0 1\n");
        let err = parse_poses(&text, p()).unwrap_err().to_string();
        assert_eq!(err, "poses.txt:2: pose: expected 12 numbers, found 11");
    }

    #[test]
    fn a_pose_line_with_thirteen_numbers_is_rejected() {
        let err = parse_poses(&format!("{IDENTITY} 7\n"), p())
            .unwrap_err()
            .to_string();
        assert_eq!(err, "poses.txt:1: pose: expected 12 numbers, found 13");
    }

    #[test]
    fn a_non_number_in_a_pose_names_line_and_field() {
        let err = parse_poses("1 0 0 0 0 1 0 x 0 0 1 0\n", p())
            .unwrap_err()
            .to_string();
        assert_eq!(err, "poses.txt:1: pose: field 8 is \"x\", not a number");
    }

    #[test]
    fn nan_in_a_pose_is_rejected() {
        let err = parse_poses("1 0 0 nan 0 1 0 0 0 0 1 0\n", p())
            .unwrap_err()
            .to_string();
        assert!(err.contains("not a finite number"), "{err}");
    }

    #[test]
    fn a_blank_line_inside_the_poses_is_an_error_but_trailing_ones_are_not() {
        assert_eq!(
            parse_poses(&format!("{IDENTITY}\n\n\n"), p())
                .unwrap()
                .len(),
            1
        );
        let err = parse_poses(&format!("{IDENTITY}\n\n{IDENTITY}\n"), p()).unwrap_err();
        assert!(err.to_string().starts_with("poses.txt:2:"), "{err}");
    }

    #[test]
    fn times_must_be_numbers() {
        let err = parse_times("0.0\n0.1 0.2\n", Path::new("times.txt")).unwrap_err();
        assert_eq!(
            err.to_string(),
            "times.txt:2: time: expected 1 numbers, found 2"
        );
        assert_eq!(
            parse_times("0\n1.5e-1\n", Path::new("t")).unwrap(),
            [0.0, 0.15]
        );
    }

    #[test]
    fn calib_without_tr_is_none_and_a_short_tr_is_an_error() {
        let path = Path::new("calib.txt");
        assert!(parse_calib("P0: 1 2 3\n", path).unwrap().is_none());
        let err = parse_calib("P0: 1\nTr: 1 0 0\n", path)
            .unwrap_err()
            .to_string();
        assert_eq!(err, "calib.txt:2: Tr: expected 12 numbers, found 3");
    }

    #[test]
    fn an_odd_sized_scan_reports_where_the_last_whole_point_ends() {
        let err = check_scan(&[0u8; 40], Path::new("000000.bin"))
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("size 40 bytes is not a multiple of 16"),
            "{err}"
        );
        assert!(err.contains("byte offset 32"), "{err}");
    }

    #[test]
    fn scan_points_read_little_endian_floats() {
        let mut bytes = Vec::new();
        for v in [1.0f32, -2.0, 3.5, 0.25] {
            bytes.extend_from_slice(&v.to_le_bytes());
        }
        assert_eq!(
            scan_points(&bytes).collect::<Vec<_>>(),
            [[1.0, -2.0, 3.5, 0.25]]
        );
    }
}
