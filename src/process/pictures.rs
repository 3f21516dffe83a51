//! The `--png-dir` folder: written under a temporary name beside it and renamed into place
//! when complete.

use std::path::{Path, PathBuf};

use crate::error::{Error, Result};
use crate::grid::GridWindow;
use crate::png;

/// A picture folder being written.
pub struct PictureDir {
    temp: tempfile::TempDir,
    destination: PathBuf,
    written: usize,
}

impl PictureDir {
    /// Starts writing `destination`, which must not exist or be an empty folder, in a folder
    /// that exists.
    pub fn create(destination: &Path) -> Result<PictureDir> {
        let parent = crate::output::existing_parent(destination)?;
        if destination.exists() {
            let empty = std::fs::read_dir(destination)
                .map(|mut d| d.next().is_none())
                .unwrap_or(false);
            if !empty {
                return Err(Error::Output {
                    path: destination.into(),
                    message: "exists and is not an empty folder; pictures are not written over other files".into(),
                });
            }
        }
        let name = destination
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default();
        let temp = tempfile::Builder::new()
            .prefix(&format!(".{name}."))
            .suffix(".partial")
            .tempdir_in(&parent)
            .map_err(|e| Error::io(&parent, e))?;
        Ok(PictureDir {
            temp,
            destination: destination.into(),
            written: 0,
        })
    }

    fn path(&mut self, name: &str) -> PathBuf {
        self.written += 1;
        self.temp.path().join(name)
    }

    /// A grid as `NAME.png` in map_server colours.
    pub fn grid(&mut self, name: &str, window: &GridWindow, cells: &[i8]) -> Result<()> {
        let path = self.path(&format!("{name}.png"));
        png::save(&png::grid_image(window, cells).into(), &path)
    }

    /// The final map as `map.png`, plus `map.pgm` and `map.yaml` for nav2's map_server.
    pub fn final_map(&mut self, window: &GridWindow, cells: &[i8]) -> Result<()> {
        self.grid("map", window, cells)?;
        let pgm = self.path("map.pgm");
        png::save_pgm(&png::map_saver_image(window, cells), &pgm)?;
        let yaml = self.path("map.yaml");
        std::fs::write(&yaml, png::map_yaml("map.pgm", window)).map_err(|e| Error::io(&yaml, e))
    }

    /// The map cloud seen from above, coloured by height, as `map_points_top.png`.
    pub fn top_down(&mut self, window: &GridWindow, view: &png::TopView) -> Result<()> {
        let path = self.path("map_points_top.png");
        png::save(&view.image(window).into(), &path)
    }

    /// Files written so far.
    pub fn written(&self) -> usize {
        self.written
    }

    /// Renames the folder into place. Returns where it is.
    pub fn commit(self) -> Result<PathBuf> {
        if self.destination.exists() {
            std::fs::remove_dir(&self.destination).map_err(|e| Error::io(&self.destination, e))?;
        }
        let temp = self.temp.keep();
        std::fs::rename(&temp, &self.destination).map_err(|e| Error::io(&self.destination, e))?;
        Ok(self.destination)
    }
}
