//! The map's bricks, where they are kept: those a ray passed in the last [`IDLE`] scans as
//! they are, the others compressed (losslessly, with zstd) until a ray passes again. A drive
//! leaves its map behind it compressed, so memory grows with the volume mapped at a small
//! fraction of its uncompressed size, and stays flat while the drive revisits a place.

use rustc_hash::FxHashMap;

use super::{Brick, Cells, cast::BRICK_VOXELS};

/// Scans without a ray after which a brick is compressed.
const IDLE: u32 = 16;

/// A brick as it is kept.
#[derive(Debug, Clone)]
enum Stored {
    /// The log-odds, and the scan that last changed them.
    Hot(Cells, u32),
    /// The log-odds' bytes, zstd-compressed.
    Cold(Box<[u8]>),
}

/// Every brick of the map.
#[derive(Debug, Clone, Default)]
pub(super) struct Bricks {
    bricks: FxHashMap<Brick, Stored>,
    /// Scans added so far.
    scans: u32,
}

fn unknown() -> Cells {
    Box::new([f32::NAN; BRICK_VOXELS])
}

/// A brick's log-odds compressed.
fn freeze(cells: &Cells) -> Box<[u8]> {
    let bytes: &[u8] = bytemuck::cast_slice(&cells[..]);
    let packed = zstd::bulk::compress(bytes, 1).expect("compressing memory");
    packed.into_boxed_slice()
}

fn thaw(bytes: &[u8]) -> Cells {
    let mut cells = unknown();
    let out: &mut [u8] = bytemuck::cast_slice_mut(&mut cells[..]);
    let n = zstd::bulk::decompress_to_buffer(bytes, out).expect("a brick this map compressed");
    debug_assert_eq!(n, out.len());
    cells
}

impl Bricks {
    /// The log-odds of `brick`, made unknown if no ray has been there, to be changed by the
    /// scan being added.
    pub fn cells_mut(&mut self, brick: Brick) -> &mut Cells {
        let now = self.scans;
        let stored = self
            .bricks
            .entry(brick)
            .or_insert_with(|| Stored::Hot(unknown(), now));
        if let Stored::Cold(bytes) = stored {
            *stored = Stored::Hot(thaw(bytes), now);
        }
        match stored {
            Stored::Hot(cells, last) => {
                *last = now;
                cells
            }
            Stored::Cold(_) => unreachable!("thawed above"),
        }
    }

    /// Ends a scan: compresses the bricks it has been [`IDLE`] scans since a ray passed.
    pub fn end_scan(&mut self) {
        self.scans += 1;
        if self.scans % IDLE != 0 {
            return;
        }
        let now = self.scans;
        for stored in self.bricks.values_mut() {
            if let Stored::Hot(cells, last) = stored
                && now - *last >= IDLE
            {
                *stored = Stored::Cold(freeze(cells));
            }
        }
    }

    /// Calls `visit` with each brick and its log-odds, in no particular order.
    pub fn for_each(&self, mut visit: impl FnMut(&Brick, &Cells)) {
        for (brick, stored) in &self.bricks {
            match stored {
                Stored::Hot(cells, _) => visit(brick, cells),
                Stored::Cold(bytes) => visit(brick, &thaw(bytes)),
            }
        }
    }

    /// Every brick a ray has passed.
    pub fn keys(&self) -> impl Iterator<Item = &Brick> {
        self.bricks.keys()
    }

    /// `f` of the log-odds of `brick`, if a ray has passed it.
    pub fn with<R>(&self, brick: &Brick, f: impl FnOnce(&Cells) -> R) -> Option<R> {
        self.bricks.get(brick).map(|stored| match stored {
            Stored::Hot(cells, _) => f(cells),
            Stored::Cold(bytes) => f(&thaw(bytes)),
        })
    }

    /// Bytes the bricks take, compressed ones as compressed.
    pub fn bytes(&self) -> usize {
        let entry = std::mem::size_of::<(Brick, Stored)>() + 8;
        self.bricks
            .values()
            .map(|stored| match stored {
                Stored::Hot(..) => std::mem::size_of::<[f32; BRICK_VOXELS]>(),
                Stored::Cold(bytes) => bytes.len(),
            } + entry)
            .sum()
    }
}
