//! `sensor_msgs/PointCloud2` layouts: find x, y, z (and intensity) in any field order, offset,
//! point step and row step, float32 or float64 (or any numeric type), either byte order,
//! organized or not; skip points whose x, y or z is not finite, and those at the origin (no return).

use std::fmt;

use crate::ros2::{Header, PointCloud2, PointField, Time, datatype};

/// A point: x, y, z, intensity (0 where the cloud has none).
pub type Point = [f32; 4];

/// Why a cloud cannot be read.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct CloudFault(pub String);

impl fmt::Display for CloudFault {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for CloudFault {}

/// Most points one cloud may hold; more is taken for a corrupt header.
pub const MAX_POINTS: u64 = 1 << 26;

#[derive(Debug, Clone, Copy)]
struct Field {
    offset: usize,
    datatype: u8,
}

impl Field {
    fn read(self, point: &[u8], big_endian: bool) -> f64 {
        let at = |n: usize| -> [u8; 8] {
            let mut b = [0u8; 8];
            b[..n].copy_from_slice(&point[self.offset..self.offset + n]);
            if big_endian {
                b[..n].reverse();
            }
            b
        };
        match self.datatype {
            datatype::INT8 => point[self.offset] as i8 as f64,
            datatype::UINT8 => point[self.offset] as f64,
            datatype::INT16 => i16::from_le_bytes(at(2)[..2].try_into().unwrap()) as f64,
            datatype::UINT16 => u16::from_le_bytes(at(2)[..2].try_into().unwrap()) as f64,
            datatype::INT32 => i32::from_le_bytes(at(4)[..4].try_into().unwrap()) as f64,
            datatype::UINT32 => u32::from_le_bytes(at(4)[..4].try_into().unwrap()) as f64,
            datatype::FLOAT32 => f32::from_le_bytes(at(4)[..4].try_into().unwrap()) as f64,
            _ => f64::from_le_bytes(at(8)),
        }
    }
}

/// How a cloud gives each point's capture time, found by field name and type.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PointTime {
    /// `t`, uint32 nanoseconds after the stamp (Ouster).
    Nanoseconds,
    /// `time`, float32 seconds after the stamp (the Velodyne driver; negative: before).
    Seconds,
    /// `timestamp`, float64 seconds since the epoch (Hesai, Livox and others).
    Absolute,
}

/// Where a cloud's values are, checked against its data.
#[derive(Debug, Clone)]
pub struct Layout {
    x: Field,
    y: Field,
    z: Field,
    intensity: Option<Field>,
    time: Option<(Field, PointTime)>,
    point_step: usize,
    row_step: usize,
    width: usize,
    height: usize,
    big_endian: bool,
}

fn find(
    fields: &[PointField],
    names: &[&str],
    point_step: usize,
) -> Result<Option<Field>, CloudFault> {
    let Some(field) = names
        .iter()
        .find_map(|n| fields.iter().find(|f| f.name == *n))
    else {
        return Ok(None);
    };
    let size = datatype::size(field.datatype).ok_or_else(|| {
        CloudFault(format!(
            "field {:?} has unknown datatype {}",
            field.name, field.datatype
        ))
    })?;
    if field.count == 0 {
        return Err(CloudFault(format!("field {:?} has count 0", field.name)));
    }
    if field.offset as usize + size > point_step {
        return Err(CloudFault(format!(
            "field {:?} at offset {} ({size} bytes) does not fit in point_step {point_step}",
            field.name, field.offset
        )));
    }
    Ok(Some(Field {
        offset: field.offset as usize,
        datatype: field.datatype,
    }))
}

/// The per-point time field of `fields`: `t` as uint32, `time` as float32 or `timestamp` as
/// float64; a field of one of these names but another type is not taken for a time.
fn point_time(
    fields: &[PointField],
    point_step: usize,
) -> Result<Option<(Field, PointTime)>, CloudFault> {
    let kinds = [
        ("t", datatype::UINT32, PointTime::Nanoseconds),
        ("time", datatype::FLOAT32, PointTime::Seconds),
        ("timestamp", datatype::FLOAT64, PointTime::Absolute),
    ];
    for (name, wanted, kind) in kinds {
        if fields
            .iter()
            .any(|f| f.name == name && f.datatype == wanted)
            && let Some(field) = find(fields, &[name], point_step)?
        {
            return Ok(Some((field, kind)));
        }
    }
    Ok(None)
}

impl Layout {
    /// Checks `cloud`'s header against its data: x, y, z present; every field inside the point;
    /// rows inside the data; no more than [`MAX_POINTS`].
    pub fn of(cloud: &PointCloud2) -> Result<Layout, CloudFault> {
        let (width, height) = (cloud.width as u64, cloud.height as u64);
        let points = width * height;
        if points > MAX_POINTS {
            return Err(CloudFault(format!(
                "{width} x {height} points is more than the {MAX_POINTS} a cloud may hold"
            )));
        }
        let point_step = cloud.point_step as usize;
        let row_step = cloud.row_step as u64;
        if points > 0 && point_step == 0 {
            return Err(CloudFault("point_step is 0".into()));
        }
        if row_step < width * point_step as u64 {
            return Err(CloudFault(format!(
                "row_step {row_step} is less than width {width} x point_step {point_step}"
            )));
        }
        let needed = row_step * height;
        if (cloud.data.len() as u64) < needed {
            return Err(CloudFault(format!(
                "data is {} bytes, less than row_step {row_step} x height {height} = {needed}",
                cloud.data.len()
            )));
        }
        let axis = |name: &str| {
            find(&cloud.fields, &[name], point_step)?
                .ok_or_else(|| CloudFault(format!("no {name:?} field")))
        };
        Ok(Layout {
            x: axis("x")?,
            y: axis("y")?,
            z: axis("z")?,
            intensity: find(
                &cloud.fields,
                &["intensity", "reflectance", "i"],
                point_step,
            )?,
            time: point_time(&cloud.fields, point_step)?,
            point_step,
            row_step: row_step as usize,
            width: width as usize,
            height: height as usize,
            big_endian: cloud.is_bigendian,
        })
    }

    /// How the cloud gives its points' capture times, if it does.
    pub fn point_time(&self) -> Option<PointTime> {
        self.time.map(|(_, kind)| kind)
    }

    /// Each point's capture time in seconds after `stamp_s` (the cloud's stamp), for the same
    /// points, in the same order, as [`points_into`](Self::points_into) gives; into `out`
    /// (emptied first). Empty if the cloud has no times.
    pub fn times_into(&self, data: &[u8], stamp_s: f64, out: &mut Vec<f32>) {
        out.clear();
        let Some((field, kind)) = self.time else {
            return;
        };
        let be = self.big_endian;
        out.reserve_exact(self.width * self.height);
        for row in 0..self.height {
            let row_data = &data[row * self.row_step..];
            for col in 0..self.width {
                let p = &row_data[col * self.point_step..(col + 1) * self.point_step];
                let (x, y, z) = (self.x.read(p, be), self.y.read(p, be), self.z.read(p, be));
                if !is_return(x, y, z) {
                    continue;
                }
                let value = field.read(p, be);
                let seconds = match kind {
                    PointTime::Nanoseconds => value * 1e-9,
                    PointTime::Seconds => value,
                    PointTime::Absolute => value - stamp_s,
                };
                out.push(if seconds.is_finite() {
                    seconds as f32
                } else {
                    0.0
                });
            }
        }
    }

    /// Whether this is the layout KITTI and scanmap write: little-endian float32 x, y, z,
    /// intensity at 0, 4, 8, 12, point_step 16, rows packed.
    fn is_packed_xyzi_f32(&self) -> bool {
        let f32_at = |f: Field, o| f.datatype == datatype::FLOAT32 && f.offset == o;
        !self.big_endian
            && self.point_step == 16
            && self.row_step == 16 * self.width
            && f32_at(self.x, 0)
            && f32_at(self.y, 4)
            && f32_at(self.z, 8)
            && self.intensity.is_some_and(|i| f32_at(i, 12))
    }

    /// The points of `data` that are returns (finite, not at the origin), in order.
    pub fn points(&self, data: &[u8]) -> Vec<Point> {
        let mut out = Vec::new();
        self.points_into(data, &mut out);
        out
    }

    /// Like [`points`](Self::points), into `out` (emptied first), reusing its memory.
    pub fn points_into(&self, data: &[u8], out: &mut Vec<Point>) {
        let n = self.width * self.height;
        let finite = |p: &Point| {
            let finite = p[0].is_finite() & p[1].is_finite() & p[2].is_finite();
            finite & ((p[0] != 0.0) | (p[1] != 0.0) | (p[2] != 0.0))
        };
        if self.is_packed_xyzi_f32() && cfg!(target_endian = "little") {
            // The bytes are the points: one copy (over what `out` held, so only what it grows
            // by is zeroed first), then the non-returns, if any, are dropped.
            out.reserve_exact(n.saturating_sub(out.len()));
            out.resize(n, [0.0; 4]);
            bytemuck::cast_slice_mut::<Point, u8>(out).copy_from_slice(&data[..16 * n]);
            if !out.iter().fold(true, |all, p| all & finite(p)) {
                out.retain(finite);
            }
            return;
        }
        out.clear();
        out.reserve_exact(n);
        for row in 0..self.height {
            let row_data = &data[row * self.row_step..];
            for col in 0..self.width {
                let p = &row_data[col * self.point_step..(col + 1) * self.point_step];
                let be = self.big_endian;
                let (x, y, z) = (self.x.read(p, be), self.y.read(p, be), self.z.read(p, be));
                if !is_return(x, y, z) {
                    continue;
                }
                let i = self.intensity.map_or(0.0, |f| f.read(p, be));
                out.push([x as f32, y as f32, z as f32, i as f32]);
            }
        }
    }
}

/// Every point of `cloud`, returns or not, with every numeric field as float32: the field
/// names (a field of count c gives `name_0` … `name_{c-1}`) and the values, a row of
/// `names.len()` per point, in row-major order. The layout is checked as [`Layout::of`]
/// checks it, and every field must fit in a point.
pub fn columns(cloud: &PointCloud2) -> Result<(Vec<String>, Vec<f32>), CloudFault> {
    let layout = Layout::of(cloud)?;
    let mut columns = Vec::new();
    for f in &cloud.fields {
        let size = datatype::size(f.datatype).ok_or_else(|| {
            CloudFault(format!(
                "field {:?} has unknown datatype {}",
                f.name, f.datatype
            ))
        })?;
        for k in 0..f.count.max(1) as usize {
            let offset = f.offset as usize + k * size;
            if offset + size > layout.point_step {
                return Err(CloudFault(format!(
                    "field {:?} (value {k} at offset {offset}) does not fit in point_step {}",
                    f.name, layout.point_step
                )));
            }
            let name = if f.count > 1 {
                format!("{}_{k}", f.name)
            } else {
                f.name.clone()
            };
            let field = Field {
                offset,
                datatype: f.datatype,
            };
            columns.push((name, field));
        }
    }
    let step = layout.point_step;
    let mut values = Vec::with_capacity(layout.width * layout.height * columns.len());
    for row in 0..layout.height {
        let row_data = &cloud.data[row * layout.row_step..];
        for col in 0..layout.width {
            let p = &row_data[col * step..(col + 1) * step];
            values.extend(
                columns
                    .iter()
                    .map(|(_, f)| f.read(p, layout.big_endian) as f32),
            );
        }
    }
    Ok((columns.into_iter().map(|(name, _)| name).collect(), values))
}

/// Whether a point is a return: finite, and not at the sensor's origin, where drivers of
/// organized clouds (Ouster's, among others) put the beams that saw nothing.
fn is_return(x: f64, y: f64, z: f64) -> bool {
    x.is_finite() && y.is_finite() && z.is_finite() && (x != 0.0 || y != 0.0 || z != 0.0)
}

/// The fields of scanmap's clouds: x, y, z, intensity as float32 at 0, 4, 8, 12.
pub fn xyzi_fields() -> Vec<PointField> {
    ["x", "y", "z", "intensity"]
        .iter()
        .enumerate()
        .map(|(i, name)| PointField {
            name: name.to_string(),
            offset: 4 * i as u32,
            datatype: datatype::FLOAT32,
            count: 1,
        })
        .collect()
}

/// `points` as an unorganized x, y, z, intensity float32 cloud in `frame_id`.
pub fn xyzi_cloud<'a>(points: &'a [Point], frame_id: &str, stamp: Time) -> PointCloud2<'a> {
    let data: &[u8] = bytemuck::cast_slice(points);
    PointCloud2 {
        header: Header {
            stamp,
            frame_id: frame_id.into(),
        },
        height: 1,
        width: points.len() as u32,
        fields: xyzi_fields(),
        is_bigendian: false,
        point_step: 16,
        row_step: data.len() as u32,
        data,
        is_dense: true,
    }
}

/// Four points at a time in vector registers, for the stages that work on them lane by lane.
#[cfg(target_arch = "x86_64")]
pub(crate) mod lanes {
    use std::arch::x86_64::*;

    use super::Point;

    /// Four points' x, y, z and intensity, each in a register (a 4 × 4 transpose).
    #[inline]
    #[target_feature(enable = "avx2")]
    pub(crate) fn columns(four: &[Point; 4]) -> [__m128; 4] {
        // SAFETY: each point is 4 f32, read unaligned.
        let [mut a, mut b, mut c, mut d] =
            four.each_ref().map(|p| unsafe { _mm_loadu_ps(p.as_ptr()) });
        _MM_TRANSPOSE4_PS(&mut a, &mut b, &mut c, &mut d);
        [a, b, c, d]
    }

    /// The four points whose x, y, z and intensity `columns` holds, into `four`.
    #[inline]
    #[target_feature(enable = "avx2")]
    pub(crate) fn store(columns: [__m128; 4], four: &mut [Point; 4]) {
        let [mut a, mut b, mut c, mut d] = columns;
        _MM_TRANSPOSE4_PS(&mut a, &mut b, &mut c, &mut d);
        for (p, v) in four.iter_mut().zip([a, b, c, d]) {
            // SAFETY: each point is 4 f32, written unaligned.
            unsafe { _mm_storeu_ps(p.as_mut_ptr(), v) };
        }
    }
}

#[cfg(test)]
mod tests;
