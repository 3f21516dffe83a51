//! `visualization_msgs/Marker` and `MarkerArray`, in ROS 2's layout and in ROS 1's (which
//! lacks the texture and mesh-file fields and has a ROS 1 `duration`): what `process` draws
//! its loop closures with.
#![allow(missing_docs)]

use serde::{Deserialize, Serialize};

use super::msgs::{Header, Point, Pose, RosMessage, Vector3};

/// `std_msgs/ColorRGBA`.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct ColorRGBA {
    pub r: f32,
    pub g: f32,
    pub b: f32,
    pub a: f32,
}

/// `builtin_interfaces/Duration` (and ROS 1's `duration`, laid out alike for what scanmap
/// writes: whole seconds and a non-negative remainder).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Duration {
    pub sec: i32,
    pub nanosec: u32,
}

/// `sensor_msgs/CompressedImage`.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct CompressedImage {
    pub header: Header,
    pub format: String,
    pub data: Vec<u8>,
}

/// `visualization_msgs/UVCoordinate`.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct UVCoordinate {
    pub u: f32,
    pub v: f32,
}

/// `visualization_msgs/MeshFile`.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct MeshFile {
    pub filename: String,
    pub data: Vec<u8>,
}

/// `visualization_msgs/Marker`'s `LINE_LIST`: a line between each two points.
pub const LINE_LIST: i32 = 5;

/// `visualization_msgs/msg/Marker`, ROS 2 (Jazzy).
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct Marker {
    pub header: Header,
    pub ns: String,
    pub id: i32,
    #[serde(rename = "type")]
    pub kind: i32,
    pub action: i32,
    pub pose: Pose,
    pub scale: Vector3,
    pub color: ColorRGBA,
    pub lifetime: Duration,
    pub frame_locked: bool,
    pub points: Vec<Point>,
    pub colors: Vec<ColorRGBA>,
    pub texture_resource: String,
    pub texture: CompressedImage,
    pub uv_coordinates: Vec<UVCoordinate>,
    pub text: String,
    pub mesh_resource: String,
    pub mesh_file: MeshFile,
    pub mesh_use_embedded_materials: bool,
}

/// `visualization_msgs/msg/MarkerArray`, ROS 2.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct MarkerArray {
    pub markers: Vec<Marker>,
}

/// `visualization_msgs/Marker`, ROS 1 (Noetic).
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct Ros1Marker {
    pub header: Header,
    pub ns: String,
    pub id: i32,
    #[serde(rename = "type")]
    pub kind: i32,
    pub action: i32,
    pub pose: Pose,
    pub scale: Vector3,
    pub color: ColorRGBA,
    pub lifetime: Duration,
    pub frame_locked: bool,
    pub points: Vec<Point>,
    pub colors: Vec<ColorRGBA>,
    pub text: String,
    pub mesh_resource: String,
    pub mesh_use_embedded_materials: bool,
}

/// `visualization_msgs/MarkerArray`, ROS 1.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct Ros1MarkerArray {
    pub markers: Vec<Ros1Marker>,
}

impl RosMessage for MarkerArray {
    const TYPE_NAME: &'static str = "visualization_msgs/msg/MarkerArray";
}
impl RosMessage for Ros1MarkerArray {
    const TYPE_NAME: &'static str = "visualization_msgs/msg/MarkerArray";
}

impl From<&Marker> for Ros1Marker {
    fn from(m: &Marker) -> Self {
        Ros1Marker {
            header: m.header.clone(),
            ns: m.ns.clone(),
            id: m.id,
            kind: m.kind,
            action: m.action,
            pose: m.pose,
            scale: m.scale,
            color: m.color,
            lifetime: m.lifetime,
            frame_locked: m.frame_locked,
            points: m.points.clone(),
            colors: m.colors.clone(),
            text: m.text.clone(),
            mesh_resource: m.mesh_resource.clone(),
            mesh_use_embedded_materials: m.mesh_use_embedded_materials,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ros2::Time;

    fn marker() -> Marker {
        Marker {
            header: Header {
                stamp: Time { sec: 3, nanosec: 9 },
                frame_id: "map".into(),
            },
            ns: "loop_closures".into(),
            id: 2,
            kind: LINE_LIST,
            points: vec![
                Point {
                    x: 1.0,
                    y: 2.0,
                    z: 3.0,
                },
                Point {
                    x: -4.0,
                    y: 5.0,
                    z: 0.5,
                },
            ],
            ..Marker::default()
        }
    }

    #[test]
    fn markers_decode_as_encoded_in_both_profiles() {
        let ros2 = MarkerArray {
            markers: vec![marker(), marker()],
        };
        let bytes = crate::ros2::cdr::encode(&ros2).unwrap();
        let back: MarkerArray = crate::ros2::cdr::decode(&bytes, "markers").unwrap();
        assert_eq!(back, ros2);
        let ros1 = Ros1MarkerArray {
            markers: ros2.markers.iter().map(Ros1Marker::from).collect(),
        };
        let bytes = crate::ros1::encode(&ros1).unwrap();
        let back: Ros1MarkerArray = crate::ros1::decode(&bytes, "markers").unwrap();
        assert_eq!(back, ros1);
        // ROS 1 has no texture or mesh file: its encoding is the shorter.
        assert!(bytes.len() < crate::ros2::cdr::encode(&ros2).unwrap().len());
    }
}
