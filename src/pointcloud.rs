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
mod tests {
    use super::*;

    fn field(name: &str, offset: u32, datatype: u8) -> PointField {
        PointField {
            name: name.into(),
            offset,
            datatype,
            count: 1,
        }
    }

    fn cloud<'a>(
        fields: Vec<PointField>,
        step: u32,
        width: u32,
        height: u32,
        data: &'a [u8],
    ) -> PointCloud2<'a> {
        PointCloud2 {
            header: Header::default(),
            height,
            width,
            fields,
            is_bigendian: false,
            point_step: step,
            row_step: step.wrapping_mul(width),
            data,
            is_dense: false,
        }
    }

    #[test]
    fn a_velodyne_driver_layout_with_ring_and_time_is_read() {
        // x y z intensity float32, ring uint16, time float32: point_step 22.
        let mut data = Vec::new();
        for (x, ring) in [(1.0f32, 3u16), (2.0, 4)] {
            for v in [x, -x, 0.5, 7.0] {
                data.extend_from_slice(&v.to_le_bytes());
            }
            data.extend_from_slice(&ring.to_le_bytes());
            data.extend_from_slice(&0.01f32.to_le_bytes());
        }
        let fields = vec![
            field("x", 0, datatype::FLOAT32),
            field("y", 4, datatype::FLOAT32),
            field("z", 8, datatype::FLOAT32),
            field("intensity", 12, datatype::FLOAT32),
            field("ring", 16, datatype::UINT16),
            field("time", 18, datatype::FLOAT32),
        ];
        let c = cloud(fields, 22, 2, 1, &data);
        assert_eq!(
            Layout::of(&c).unwrap().points(c.data),
            [[1.0, -1.0, 0.5, 7.0], [2.0, -2.0, 0.5, 7.0]]
        );
    }

    #[test]
    fn packed_clouds_drop_non_finite_points_into_a_reused_buffer_of_any_length() {
        let points: Vec<Point> = (0..40)
            .map(|k| match k % 9 {
                2 => [f32::NAN, 1.0, 1.0, 1.0],
                5 => [1.0, f32::INFINITY, 1.0, 1.0],
                7 => [1.0, 1.0, f32::NEG_INFINITY, 1.0],
                _ => [k as f32, -(k as f32), 0.5, f32::NAN],
            })
            .collect();
        let data: Vec<u8> = points
            .iter()
            .flatten()
            .flat_map(|v| v.to_le_bytes())
            .collect();
        let fields = vec![
            field("x", 0, datatype::FLOAT32),
            field("y", 4, datatype::FLOAT32),
            field("z", 8, datatype::FLOAT32),
            field("intensity", 12, datatype::FLOAT32),
        ];
        let c = cloud(fields, 16, 40, 1, &data);
        let layout = Layout::of(&c).unwrap();
        let bits = |v: &[Point]| v.iter().map(|p| p.map(f32::to_bits)).collect::<Vec<_>>();
        let finite: Vec<Point> = points
            .iter()
            .copied()
            .filter(|p| p[..3].iter().all(|v| v.is_finite()))
            .collect();
        assert_eq!(finite.len(), 40 - 13);
        for held in [0, 3, 40, 100] {
            let mut out = vec![[9.0; 4]; held];
            layout.points_into(c.data, &mut out);
            assert_eq!(bits(&out), bits(&finite), "{held} points held before");
        }
        // All finite: nothing dropped.
        let c = cloud(c.fields.clone(), 16, 2, 1, &data[..32]);
        assert_eq!(
            bits(&Layout::of(&c).unwrap().points(c.data)),
            bits(&points[..2])
        );
    }

    #[test]
    fn beams_that_saw_nothing_at_the_origin_are_dropped_with_their_times() {
        // An organized 2 × 2 cloud as Ouster's driver writes it: no return is (0, 0, 0).
        let xyz = [
            [1.0f32, 2.0, 3.0],
            [0.0, 0.0, 0.0],
            [0.0, -0.0, 0.0],
            [0.0, 0.0, 4.0],
        ];
        let packed: Vec<u8> = xyz
            .iter()
            .flat_map(|p| p.iter().chain([&1.0f32]))
            .flat_map(|v| v.to_le_bytes())
            .collect();
        let xyzi = vec![
            field("x", 0, datatype::FLOAT32),
            field("y", 4, datatype::FLOAT32),
            field("z", 8, datatype::FLOAT32),
            field("intensity", 12, datatype::FLOAT32),
        ];
        let c = cloud(xyzi.clone(), 16, 2, 2, &packed);
        let kept = [[1.0, 2.0, 3.0, 1.0], [0.0, 0.0, 4.0, 1.0]];
        assert_eq!(Layout::of(&c).unwrap().points(c.data), kept);
        // The same with a time field (not the packed layout): the times of the same points.
        let timed: Vec<u8> = packed
            .chunks(16)
            .zip([10u32, 20, 30, 40])
            .flat_map(|(p, t)| p.iter().copied().chain(t.to_le_bytes()))
            .collect();
        let mut fields = xyzi;
        fields.push(field("t", 16, datatype::UINT32));
        let c = cloud(fields, 20, 2, 2, &timed);
        let layout = Layout::of(&c).unwrap();
        assert_eq!(layout.points(c.data), kept);
        let mut times = Vec::new();
        layout.times_into(c.data, 0.0, &mut times);
        assert_eq!(times, [10e-9, 40e-9]);
    }

    #[test]
    fn float64_fields_in_any_order_in_an_organized_cloud_with_padding() {
        // z, x, y as float64, no intensity, 4 bytes of padding; 2 rows of 2, row padding of 8.
        let mut data = Vec::new();
        for row in 0..2 {
            for col in 0..2 {
                let (x, y, z) = (
                    col as f64,
                    row as f64,
                    if row == 1 && col == 1 { f64::NAN } else { 9.0 },
                );
                for v in [z, x, y] {
                    data.extend_from_slice(&v.to_le_bytes());
                }
                data.extend_from_slice(&[0; 4]);
            }
            data.extend_from_slice(&[0; 8]);
        }
        let fields = vec![
            field("z", 0, datatype::FLOAT64),
            field("x", 8, datatype::FLOAT64),
            field("y", 16, datatype::FLOAT64),
        ];
        let mut c = cloud(fields, 28, 2, 2, &data);
        c.row_step = 64;
        let points = Layout::of(&c).unwrap().points(c.data);
        assert_eq!(
            points,
            [
                [0.0, 0.0, 9.0, 0.0],
                [1.0, 0.0, 9.0, 0.0],
                [0.0, 1.0, 9.0, 0.0]
            ]
        );
    }

    #[test]
    fn big_endian_clouds_are_read() {
        let mut data = Vec::new();
        for v in [1.5f32, 2.5, 3.5] {
            data.extend_from_slice(&v.to_be_bytes());
        }
        let fields = vec![
            field("x", 0, datatype::FLOAT32),
            field("y", 4, datatype::FLOAT32),
            field("z", 8, datatype::FLOAT32),
        ];
        let mut c = cloud(fields, 12, 1, 1, &data);
        c.is_bigendian = true;
        assert_eq!(
            Layout::of(&c).unwrap().points(c.data),
            [[1.5, 2.5, 3.5, 0.0]]
        );
    }

    #[test]
    fn faults_are_named() {
        let data = [0u8; 32];
        let xyz = || {
            vec![
                field("x", 0, datatype::FLOAT32),
                field("y", 4, datatype::FLOAT32),
                field("z", 8, datatype::FLOAT32),
            ]
        };
        let short = cloud(xyz(), 16, 4, 1, &data);
        assert!(
            Layout::of(&short)
                .unwrap_err()
                .0
                .contains("less than row_step 64 x height 1")
        );
        let no_z = cloud(xyz()[..2].to_vec(), 16, 2, 1, &data);
        assert_eq!(Layout::of(&no_z).unwrap_err().0, "no \"z\" field");
        let huge = cloud(xyz(), 16, 1 << 31, 1, &data);
        assert!(Layout::of(&huge).unwrap_err().0.contains("more than"));
        let outside = cloud(
            vec![
                field("x", 14, datatype::FLOAT32),
                field("y", 4, 7),
                field("z", 8, 7),
            ],
            16,
            2,
            1,
            &data,
        );
        assert!(
            Layout::of(&outside)
                .unwrap_err()
                .0
                .contains("does not fit in point_step 16")
        );
    }

    #[test]
    fn the_packed_fast_path_agrees_with_the_general_one() {
        let points: Vec<Point> = (1..=50)
            .map(|i| [i as f32, -(i as f32), 0.5 * i as f32, 0.01 * i as f32])
            .collect();
        let c = xyzi_cloud(&points, "world", Time::default());
        let layout = Layout::of(&c).unwrap();
        assert!(layout.is_packed_xyzi_f32());
        let general = layout.clone();
        let slow: Vec<Point> = (0..50)
            .map(|i| {
                let p = &c.data[i * 16..i * 16 + 16];
                [
                    general.x.read(p, false) as f32,
                    general.y.read(p, false) as f32,
                    general.z.read(p, false) as f32,
                    general.intensity.unwrap().read(p, false) as f32,
                ]
            })
            .collect();
        assert_eq!(layout.points(c.data), slow);
        assert_eq!(slow, points);
    }
}
