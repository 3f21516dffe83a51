//! Pictures of grids and clouds: PNGs in map_server colours (occupied black, free white,
//! unknown grey 205), nav2 map_server's `map.yaml` + `map.pgm`, and a top-down image of a
//! cloud coloured by height. Images are north up: the grid's last row is the image's first.

use std::path::Path;

use image::{GrayImage, Luma, Rgb, RgbImage};

use crate::error::{Error, Result};
use crate::grid::GridWindow;
use crate::pointcloud::Point;

/// Grey of unknown cells.
pub const UNKNOWN_GREY: u8 = 205;
/// map_server's default thresholds, written into `map.yaml`.
pub const OCCUPIED_THRESH: f64 = 0.65;
/// See [`OCCUPIED_THRESH`].
pub const FREE_THRESH: f64 = 0.25;

/// A grid as a picture: more likely occupied than not black, more likely free white, unknown
/// (or even odds) grey.
pub fn grid_image(window: &GridWindow, cells: &[i8]) -> GrayImage {
    GrayImage::from_fn(window.width as u32, window.height as u32, |x, y| {
        let row = window.height - 1 - y as usize;
        Luma([match cells[row * window.width + x as usize] {
            v if v > 50 => 0,
            v if (0..50).contains(&v) => 255,
            _ => UNKNOWN_GREY,
        }])
    })
}

/// A grid as map_saver writes it: occupied (≥ 65) 0, free (≤ 25) 254, else 205.
pub fn map_saver_image(window: &GridWindow, cells: &[i8]) -> GrayImage {
    let occupied = (OCCUPIED_THRESH * 100.0).round() as i8;
    let free = (FREE_THRESH * 100.0).round() as i8;
    GrayImage::from_fn(window.width as u32, window.height as u32, |x, y| {
        let row = window.height - 1 - y as usize;
        Luma([match cells[row * window.width + x as usize] {
            v if v >= occupied => 0,
            v if (0..=free).contains(&v) => 254,
            _ => UNKNOWN_GREY,
        }])
    })
}

/// The `map.yaml` nav2's map_server loads beside `image`.
pub fn map_yaml(image: &str, window: &GridWindow) -> String {
    format!(
        "image: {image}\nmode: trinary\nresolution: {}\norigin: [{}, {}, 0.0]\nnegate: 0\noccupied_thresh: {OCCUPIED_THRESH}\nfree_thresh: {FREE_THRESH}\n",
        window.resolution,
        window.origin.0 as f64 * window.resolution,
        window.origin.1 as f64 * window.resolution,
    )
}

/// A colour ramp from blue (low) through green and yellow to red (high), `t` in 0..=1.
pub fn ramp(t: f32) -> Rgb<u8> {
    let t = t.clamp(0.0, 1.0);
    let (r, g, b) = if t < 0.5 {
        let u = t * 2.0;
        (0.0, u, 1.0 - u)
    } else {
        let u = (t - 0.5) * 2.0;
        (u, 1.0 - 0.5 * u, 0.0)
    };
    Rgb([(r * 255.0) as u8, (g * 255.0) as u8, (b * 255.0) as u8])
}

/// The highest point seen in each cell, for a picture of a cloud from above. Memory grows
/// with the area covered, not with the points.
#[derive(Debug, Clone)]
pub struct TopView {
    resolution: f64,
    top: rustc_hash::FxHashMap<crate::grid::Cell, f32>,
}

impl TopView {
    /// An empty view with `resolution`-metre pixels.
    pub fn new(resolution: f64) -> Self {
        TopView {
            resolution,
            top: Default::default(),
        }
    }

    /// Adds world-frame points.
    pub fn add(&mut self, points: &[Point]) {
        for p in points {
            let cell = crate::grid::cell_of(p[0] as f64, p[1] as f64, self.resolution);
            let z = self.top.entry(cell).or_insert(f32::NEG_INFINITY);
            *z = z.max(p[2]);
        }
    }

    /// The view on `window` (at the view's resolution), coloured from blue (low) to red (high)
    /// between the 2nd and 98th percentile of the heights; black where nothing was seen.
    pub fn image(&self, window: &GridWindow) -> RgbImage {
        let mut heights: Vec<f32> = self.top.values().copied().collect();
        heights.sort_by(f32::total_cmp);
        let pick = |q: f64| {
            heights
                .get(((heights.len() as f64 - 1.0).max(0.0) * q) as usize)
                .copied()
                .unwrap_or(0.0)
        };
        let (z_low, z_high) = (pick(0.02), pick(0.98));
        RgbImage::from_fn(window.width as u32, window.height as u32, |x, y| {
            let cell = (
                window.origin.0 + x as i64,
                window.origin.1 + (window.height - 1 - y as usize) as i64,
            );
            match self.top.get(&cell) {
                Some(&z) => ramp((z - z_low) / (z_high - z_low).max(1e-3)),
                None => Rgb([0, 0, 0]),
            }
        })
    }
}

/// Saves an image, naming the file in errors.
pub fn save(image: &image::DynamicImage, path: &Path) -> Result<()> {
    image.save(path).map_err(|e| Error::Io {
        path: path.to_path_buf(),
        source: std::io::Error::other(e.to_string()),
    })
}

/// Saves a grey image as binary PGM (P5), the format map_server reads.
pub fn save_pgm(image: &GrayImage, path: &Path) -> Result<()> {
    let mut bytes = format!("P5\n{} {}\n255\n", image.width(), image.height()).into_bytes();
    bytes.extend_from_slice(image.as_raw());
    std::fs::write(path, bytes).map_err(|e| Error::io(path, e))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_first_grid_row_is_the_bottom_of_the_image() {
        let window = GridWindow::spanning((0, 0), (1, 1), 0.5);
        let img = grid_image(&window, &[100, 0, -1, 50]);
        assert_eq!(img.get_pixel(0, 1).0, [0]);
        assert_eq!(img.get_pixel(1, 1).0, [255]);
        assert_eq!(img.get_pixel(0, 0).0, [UNKNOWN_GREY]);
        assert_eq!(img.get_pixel(1, 0).0, [UNKNOWN_GREY]);
        let pgm = map_saver_image(&window, &[97, 12, -1, 40]);
        assert_eq!(
            [
                pgm.get_pixel(0, 1).0[0],
                pgm.get_pixel(1, 1).0[0],
                pgm.get_pixel(1, 0).0[0]
            ],
            [0, 254, UNKNOWN_GREY]
        );
    }

    #[test]
    fn map_yaml_names_origin_and_thresholds() {
        let window = GridWindow::spanning((-10, 5), (9, 14), 0.2);
        let yaml = map_yaml("map.pgm", &window);
        assert!(yaml.contains("origin: [-2, 1, 0.0]"), "{yaml}");
        assert!(yaml.contains("occupied_thresh: 0.65") && yaml.contains("resolution: 0.2"));
    }
}
