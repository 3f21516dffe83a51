//! ROS 2 message definitions and the MCAP `Schema.data` text rosbag2 writes for them.
//!
//! The `.msg` texts live in `src/ros2/msg/` exactly as published on the ROS 2 Jazzy branches
//! of common_interfaces and geometry2. [`full_definition`] concatenates a root type and its
//! dependencies the way rosbag2 does: the root text, then each dependency once, depth first,
//! children in sorted order, each after a line of 80 `=` and a line `MSG: pkg/Type`.

use std::collections::BTreeSet;

/// Every `.msg` text scanmap knows, by `pkg/Type`.
const MSG_TEXTS: &[(&str, &str)] = &[
    (
        "builtin_interfaces/Time",
        include_str!("msg/builtin_interfaces/msg/Time.msg"),
    ),
    (
        "geometry_msgs/Point",
        include_str!("msg/geometry_msgs/msg/Point.msg"),
    ),
    (
        "geometry_msgs/Pose",
        include_str!("msg/geometry_msgs/msg/Pose.msg"),
    ),
    (
        "geometry_msgs/PoseStamped",
        include_str!("msg/geometry_msgs/msg/PoseStamped.msg"),
    ),
    (
        "geometry_msgs/PoseWithCovariance",
        include_str!("msg/geometry_msgs/msg/PoseWithCovariance.msg"),
    ),
    (
        "geometry_msgs/Quaternion",
        include_str!("msg/geometry_msgs/msg/Quaternion.msg"),
    ),
    (
        "geometry_msgs/Transform",
        include_str!("msg/geometry_msgs/msg/Transform.msg"),
    ),
    (
        "geometry_msgs/TransformStamped",
        include_str!("msg/geometry_msgs/msg/TransformStamped.msg"),
    ),
    (
        "geometry_msgs/Twist",
        include_str!("msg/geometry_msgs/msg/Twist.msg"),
    ),
    (
        "geometry_msgs/TwistWithCovariance",
        include_str!("msg/geometry_msgs/msg/TwistWithCovariance.msg"),
    ),
    (
        "geometry_msgs/Vector3",
        include_str!("msg/geometry_msgs/msg/Vector3.msg"),
    ),
    (
        "nav_msgs/MapMetaData",
        include_str!("msg/nav_msgs/msg/MapMetaData.msg"),
    ),
    (
        "nav_msgs/OccupancyGrid",
        include_str!("msg/nav_msgs/msg/OccupancyGrid.msg"),
    ),
    (
        "nav_msgs/Odometry",
        include_str!("msg/nav_msgs/msg/Odometry.msg"),
    ),
    ("nav_msgs/Path", include_str!("msg/nav_msgs/msg/Path.msg")),
    (
        "octomap_msgs/Octomap",
        include_str!("msg/octomap_msgs/msg/Octomap.msg"),
    ),
    (
        "sensor_msgs/Imu",
        include_str!("msg/sensor_msgs/msg/Imu.msg"),
    ),
    (
        "sensor_msgs/NavSatFix",
        include_str!("msg/sensor_msgs/msg/NavSatFix.msg"),
    ),
    (
        "sensor_msgs/NavSatStatus",
        include_str!("msg/sensor_msgs/msg/NavSatStatus.msg"),
    ),
    (
        "sensor_msgs/PointCloud2",
        include_str!("msg/sensor_msgs/msg/PointCloud2.msg"),
    ),
    (
        "sensor_msgs/PointField",
        include_str!("msg/sensor_msgs/msg/PointField.msg"),
    ),
    (
        "std_msgs/Header",
        include_str!("msg/std_msgs/msg/Header.msg"),
    ),
    (
        "tf2_msgs/TFMessage",
        include_str!("msg/tf2_msgs/msg/TFMessage.msg"),
    ),
    (
        "builtin_interfaces/Duration",
        include_str!("msg/builtin_interfaces/msg/Duration.msg"),
    ),
    (
        "sensor_msgs/CompressedImage",
        include_str!("msg/sensor_msgs/msg/CompressedImage.msg"),
    ),
    (
        "std_msgs/ColorRGBA",
        include_str!("msg/std_msgs/msg/ColorRGBA.msg"),
    ),
    (
        "visualization_msgs/Marker",
        include_str!("msg/visualization_msgs/msg/Marker.msg"),
    ),
    (
        "visualization_msgs/MarkerArray",
        include_str!("msg/visualization_msgs/msg/MarkerArray.msg"),
    ),
    (
        "visualization_msgs/MeshFile",
        include_str!("msg/visualization_msgs/msg/MeshFile.msg"),
    ),
    (
        "visualization_msgs/UVCoordinate",
        include_str!("msg/visualization_msgs/msg/UVCoordinate.msg"),
    ),
];

const PRIMITIVES: &[&str] = &[
    "bool", "byte", "char", "float32", "float64", "int8", "uint8", "int16", "uint16", "int32",
    "uint32", "int64", "uint64", "string", "wstring",
];

/// The `.msg` text of `pkg/Type` (without `/msg/`), if scanmap ships it.
pub fn msg_text(name: &str) -> Option<&'static str> {
    MSG_TEXTS
        .iter()
        .find(|(known, _)| *known == name)
        .map(|(_, text)| *text)
}

/// The complex field types a `.msg` text of package `package` refers to, as `pkg/Type`, sorted.
///
/// ```
/// let deps = scanmap::ros2::schema::dependencies("geometry_msgs", "Point position\nfloat64 x 0\n");
/// assert_eq!(deps, ["geometry_msgs/Point"]);
/// ```
pub fn dependencies(package: &str, text: &str) -> Vec<String> {
    let mut found = BTreeSet::new();
    for line in text.lines() {
        let code = line.split('#').next().unwrap_or("");
        let Some(field_type) = code.split_whitespace().next() else {
            continue;
        };
        let base = field_type
            .split('[')
            .next()
            .unwrap_or(field_type)
            .split("<=")
            .next()
            .unwrap_or(field_type);
        if PRIMITIVES.contains(&base) {
            continue;
        }
        let qualified = match base.split_once('/') {
            Some((pkg, name)) => format!("{pkg}/{}", name.trim_start_matches("msg/")),
            None if base == "Header" => "std_msgs/Header".to_string(),
            None => format!("{package}/{base}"),
        };
        found.insert(qualified);
    }
    found.into_iter().collect()
}

/// The full MCAP `Schema.data` text of a message type named `pkg/msg/Type` or `pkg/Type`,
/// byte-identical to what rosbag2 writes. `None` when a definition is not shipped.
pub fn full_definition(type_name: &str) -> Option<String> {
    let root = type_name.replacen("/msg/", "/", 1);
    let mut out = msg_text(&root)?.to_string();
    let mut emitted = BTreeSet::new();
    emitted.insert(root.clone());
    append_dependencies(&root, &mut emitted, &mut out)?;
    Some(out)
}

fn append_dependencies(name: &str, emitted: &mut BTreeSet<String>, out: &mut String) -> Option<()> {
    let (package, _) = name.split_once('/')?;
    for dep in dependencies(package, msg_text(name)?) {
        if !emitted.insert(dep.clone()) {
            continue;
        }
        out.push('\n');
        out.push_str(&"=".repeat(80));
        out.push_str("\nMSG: ");
        out.push_str(&dep);
        out.push('\n');
        out.push_str(msg_text(&dep)?);
        append_dependencies(&dep, emitted, out)?;
    }
    Some(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn point_field_constants_are_not_dependencies() {
        let deps = dependencies("sensor_msgs", msg_text("sensor_msgs/PointField").unwrap());
        assert!(deps.is_empty(), "{deps:?}");
    }

    #[test]
    fn transform_dependencies_are_sorted_not_declared_order() {
        let deps = dependencies(
            "geometry_msgs",
            msg_text("geometry_msgs/Transform").unwrap(),
        );
        assert_eq!(deps, ["geometry_msgs/Quaternion", "geometry_msgs/Vector3"]);
    }

    #[test]
    fn unknown_types_have_no_definition() {
        assert!(full_definition("foo_msgs/msg/Bar").is_none());
    }
}
