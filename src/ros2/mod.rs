//! ROS 2 messages: definitions, the schema text rosbag2 writes, and CDR encoding.

pub mod cdr;
mod convert;
pub mod markers;
pub mod msgs;
pub mod schema;

pub use msgs::*;

/// MCAP schema encoding of ROS 2 message definitions.
pub const SCHEMA_ENCODING: &str = "ros2msg";
/// MCAP message encoding of ROS 2 messages.
pub const MESSAGE_ENCODING: &str = "cdr";
/// MCAP profile of ROS 2 logs.
pub const PROFILE: &str = "ros2";

#[cfg(test)]
mod tests {
    use super::*;

    fn header() -> Header {
        Header {
            stamp: Time {
                sec: 12,
                nanosec: 345_678_901,
            },
            frame_id: "velodyne".into(),
        }
    }

    fn round_trip<'a, T>(message: &T, buffer: &'a mut Vec<u8>) -> T
    where
        T: serde::Serialize + serde::Deserialize<'a> + RosMessage,
    {
        *buffer = cdr::encode(message).unwrap();
        assert_eq!(buffer[..4], cdr::CDR_LE_HEADER);
        cdr::decode(buffer, T::TYPE_NAME).unwrap()
    }

    fn pose() -> Pose {
        Pose {
            position: Point {
                x: 1.0,
                y: -2.5,
                z: 3.25,
            },
            orientation: Quaternion {
                x: 0.0,
                y: 0.0,
                z: 0.6,
                w: 0.8,
            },
        }
    }

    #[test]
    fn point_cloud_round_trips_with_its_bytes_untouched() {
        let data: Vec<u8> = (0..=255).cycle().take(16 * 7).collect();
        let cloud = PointCloud2 {
            header: header(),
            height: 1,
            width: 7,
            fields: vec![PointField {
                name: "x".into(),
                offset: 0,
                datatype: datatype::FLOAT32,
                count: 1,
            }],
            is_bigendian: false,
            point_step: 16,
            row_step: 112,
            data: &data,
            is_dense: true,
        };
        let mut buf = Vec::new();
        assert_eq!(round_trip(&cloud, &mut buf), cloud);
    }

    #[test]
    fn tf_message_round_trips() {
        let tf = TFMessage {
            transforms: vec![TransformStamped {
                header: header(),
                child_frame_id: "camera_0".into(),
                transform: Transform {
                    translation: Vector3 {
                        x: 0.1,
                        y: 0.2,
                        z: 0.3,
                    },
                    rotation: Quaternion::default(),
                },
            }],
        };
        let mut buf = Vec::new();
        assert_eq!(round_trip(&tf, &mut buf), tf);
    }

    #[test]
    fn pose_stamped_round_trips() {
        let message = PoseStamped {
            header: header(),
            pose: pose(),
        };
        let mut buf = Vec::new();
        assert_eq!(round_trip(&message, &mut buf), message);
    }

    #[test]
    fn occupancy_grid_round_trips_with_unknown_cells() {
        let grid = OccupancyGrid {
            header: header(),
            info: MapMetaData {
                map_load_time: Time::default(),
                resolution: 0.2,
                width: 3,
                height: 2,
                origin: pose(),
            },
            data: vec![-1, 0, 100, 50, -1, 0],
        };
        let mut buf = Vec::new();
        assert_eq!(round_trip(&grid, &mut buf), grid);
    }

    #[test]
    fn path_round_trips() {
        let path = Path {
            header: header(),
            poses: vec![
                PoseStamped {
                    header: header(),
                    pose: pose(),
                };
                3
            ],
        };
        let mut buf = Vec::new();
        assert_eq!(round_trip(&path, &mut buf), path);
    }

    #[test]
    fn a_header_has_the_byte_layout_ros_writes() {
        let bytes = cdr::encode(&header()).unwrap();
        let mut expected = vec![0, 1, 0, 0];
        expected.extend_from_slice(&12i32.to_le_bytes());
        expected.extend_from_slice(&345_678_901u32.to_le_bytes());
        expected.extend_from_slice(&9u32.to_le_bytes());
        expected.extend_from_slice(b"velodyne\0");
        assert_eq!(bytes, expected);
    }

    #[test]
    fn a_length_past_the_end_is_an_error_naming_the_type() {
        let mut bytes = cdr::encode(&OccupancyGrid::default()).unwrap();
        let n = bytes.len();
        bytes[n - 4..].copy_from_slice(&u32::MAX.to_le_bytes());
        let err = cdr::decode::<OccupancyGrid>(&bytes, OccupancyGrid::TYPE_NAME).unwrap_err();
        assert!(
            err.to_string().contains("nav_msgs/msg/OccupancyGrid"),
            "{err}"
        );
    }

    #[test]
    fn a_truncated_cloud_is_an_error() {
        let data = [0u8; 64];
        let cloud = PointCloud2 {
            header: header(),
            height: 1,
            width: 4,
            fields: vec![],
            is_bigendian: false,
            point_step: 16,
            row_step: 64,
            data: &data,
            is_dense: true,
        };
        let bytes = cdr::encode(&cloud).unwrap();
        for cut in [0, 3, 10, bytes.len() / 2, bytes.len() - 2] {
            assert!(
                cdr::decode::<PointCloud2>(&bytes[..cut], "sensor_msgs/msg/PointCloud2").is_err()
            );
        }
    }

    #[test]
    fn a_big_endian_payload_decodes() {
        let mut bytes = vec![0x00, 0x00, 0x00, 0x00];
        bytes.extend_from_slice(&7i32.to_be_bytes());
        bytes.extend_from_slice(&8u32.to_be_bytes());
        bytes.extend_from_slice(&2u32.to_be_bytes());
        bytes.extend_from_slice(b"w\0");
        let h: Header = cdr::decode(&bytes, "std_msgs/msg/Header").unwrap();
        assert_eq!(
            (h.stamp.sec, h.stamp.nanosec, h.frame_id.as_str()),
            (7, 8, "w")
        );
    }

    #[test]
    fn schemas_match_what_rosbag2_writes() {
        let fixtures = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/fixtures/ros2-schemas");
        for type_name in [
            PointCloud2::TYPE_NAME,
            TFMessage::TYPE_NAME,
            PoseStamped::TYPE_NAME,
            OccupancyGrid::TYPE_NAME,
            Path::TYPE_NAME,
        ] {
            let file = format!("{fixtures}/{}.ros2msg", type_name.replace('/', "__"));
            let expected = std::fs::read_to_string(&file).unwrap();
            let ours = schema::full_definition(type_name).unwrap();
            assert!(ours == expected, "{type_name} differs from {file}");
        }
    }
}
