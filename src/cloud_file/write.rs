//! Writing a cloud as the files other tools open: PLY (Open3D, CloudCompare, MeshLab) and PCD
//! (PCL), binary little-endian, x y z intensity as float32. Points are streamed to a scratch
//! file beside the destination as they come, and the file is put together and put in place at
//! the end, once the count its header states is known.

use std::fs::File;
use std::io::{BufWriter, Seek, Write};
use std::path::Path;

use crate::error::{Error, Result};
use crate::output::AtomicFile;
use crate::pointcloud::Point;

/// A cloud file's layout, told by its extension.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CloudFormat {
    /// `.ply`: Stanford's polygon format, vertices only.
    Ply,
    /// `.pcd`: PCL's point cloud data, version 0.7.
    Pcd,
}

impl CloudFormat {
    /// The format of `path` by its extension (any case), or an error that names the ones known.
    pub fn of(path: &Path) -> Result<CloudFormat> {
        let ext = path
            .extension()
            .map(|e| e.to_string_lossy().to_ascii_lowercase());
        match ext.as_deref() {
            Some("ply") => Ok(CloudFormat::Ply),
            Some("pcd") => Ok(CloudFormat::Pcd),
            _ => Err(Error::Output {
                path: path.to_path_buf(),
                message: "a map cloud is written as .ply or .pcd; the extension tells which".into(),
            }),
        }
    }

    fn header(self, points: usize, frame: &str) -> String {
        match self {
            CloudFormat::Ply => format!(
                "ply\nformat binary_little_endian 1.0\ncomment scanmap map cloud, frame {frame}\n\
                 element vertex {points}\nproperty float x\nproperty float y\nproperty float z\n\
                 property float intensity\nend_header\n"
            ),
            CloudFormat::Pcd => format!(
                "# .PCD v0.7 - Point Cloud Data file format (scanmap map cloud, frame {frame})\n\
                 VERSION 0.7\nFIELDS x y z intensity\nSIZE 4 4 4 4\nTYPE F F F F\n\
                 COUNT 1 1 1 1\nWIDTH {points}\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\n\
                 POINTS {points}\nDATA binary\n"
            ),
        }
    }
}

/// A cloud file being written: points in, then [`CloudWriter::finish`].
#[derive(Debug)]
pub struct CloudWriter {
    format: CloudFormat,
    file: AtomicFile,
    /// The points so far, in a scratch file of their own.
    body: BufWriter<File>,
    points: usize,
}

impl CloudWriter {
    /// Starts a cloud file at `destination`: its format told by the extension, its folder
    /// existing.
    pub fn create(destination: &Path) -> Result<CloudWriter> {
        let format = CloudFormat::of(destination)?;
        let file = AtomicFile::create(destination)?;
        let scratch = file.scratch_folder();
        let body = tempfile::tempfile_in(&scratch).map_err(|e| Error::io(&scratch, e))?;
        Ok(CloudWriter {
            format,
            file,
            body: BufWriter::with_capacity(1 << 20, body),
            points: 0,
        })
    }

    /// Adds points.
    pub fn add(&mut self, points: &[Point]) -> Result<()> {
        self.body
            .write_all(bytemuck::cast_slice(points))
            .map_err(|e| Error::io(self.file.destination(), e))?;
        self.points += points.len();
        Ok(())
    }

    /// Writes the header for the points added, in frame `frame`, and the points after it,
    /// and puts the file in place.
    pub fn finish(self, frame: &str) -> Result<()> {
        let at = |e| Error::io(self.file.destination(), e);
        let mut body = self.body.into_inner().map_err(|e| at(e.into_error()))?;
        body.rewind().map_err(at)?;
        let mut out = self.file.writer()?;
        out.write_all(self.format.header(self.points, frame).as_bytes())
            .and_then(|()| std::io::copy(&mut body, &mut out).map(drop))
            .and_then(|()| out.flush())
            .map_err(at)?;
        drop(out);
        self.file.commit()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_extension_tells_the_format() {
        assert_eq!(
            CloudFormat::of(Path::new("a/map.PLY")).unwrap(),
            CloudFormat::Ply
        );
        assert_eq!(
            CloudFormat::of(Path::new("map.pcd")).unwrap(),
            CloudFormat::Pcd
        );
        let err = CloudFormat::of(Path::new("map.las"))
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("map.las") && err.contains(".ply or .pcd"),
            "{err}"
        );
    }

    #[test]
    fn a_file_is_its_header_then_the_points() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("m.pcd");
        let mut file = CloudWriter::create(&path).unwrap();
        file.add(&[[1.0, 2.0, 3.0, 0.5]]).unwrap();
        file.add(&[[4.0, 5.0, 6.0, 1.0], [7.0, 8.0, 9.0, 0.0]])
            .unwrap();
        file.finish("map").unwrap();
        let bytes = std::fs::read(&path).unwrap();
        let header = CloudFormat::Pcd.header(3, "map");
        assert!(header.contains("WIDTH 3\n") && header.contains("POINTS 3\n"));
        assert_eq!(&bytes[..header.len()], header.as_bytes());
        let body: Vec<f32> = bytes[header.len()..]
            .chunks_exact(4)
            .map(|b| f32::from_le_bytes(b.try_into().unwrap()))
            .collect();
        assert_eq!(
            body,
            [1.0, 2.0, 3.0, 0.5, 4.0, 5.0, 6.0, 1.0, 7.0, 8.0, 9.0, 0.0]
        );
        assert_eq!(
            std::fs::read_dir(dir.path()).unwrap().count(),
            1,
            "no scratch left"
        );
    }
}
