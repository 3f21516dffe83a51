//! Tests of the cloud layouts and encodings.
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
