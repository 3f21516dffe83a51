//! ROS 1 message definitions: the MCAP `Schema.data` text rosbag writes (the "full text" of
//! genmsg) and the MD5 sum of each type, which ROS 1 tools check a connection against.
//!
//! The `.msg` texts live in `src/ros1/msg/` as ROS 1 (Noetic) publishes them. The full text is
//! the root's text, then each dependency once, depth first in field order, each after a line
//! of 80 `=` and a line `MSG: pkg/Type`.

/// Every ROS 1 `.msg` text scanmap knows, by `pkg/Type`.
const MSG_TEXTS: &[(&str, &str)] = &[
    (
        "geometry_msgs/Point",
        include_str!("msg/geometry_msgs/Point.msg"),
    ),
    (
        "geometry_msgs/Pose",
        include_str!("msg/geometry_msgs/Pose.msg"),
    ),
    (
        "geometry_msgs/PoseStamped",
        include_str!("msg/geometry_msgs/PoseStamped.msg"),
    ),
    (
        "geometry_msgs/PoseWithCovariance",
        include_str!("msg/geometry_msgs/PoseWithCovariance.msg"),
    ),
    (
        "geometry_msgs/Quaternion",
        include_str!("msg/geometry_msgs/Quaternion.msg"),
    ),
    (
        "geometry_msgs/Transform",
        include_str!("msg/geometry_msgs/Transform.msg"),
    ),
    (
        "geometry_msgs/TransformStamped",
        include_str!("msg/geometry_msgs/TransformStamped.msg"),
    ),
    (
        "geometry_msgs/Twist",
        include_str!("msg/geometry_msgs/Twist.msg"),
    ),
    (
        "geometry_msgs/TwistWithCovariance",
        include_str!("msg/geometry_msgs/TwistWithCovariance.msg"),
    ),
    (
        "geometry_msgs/Vector3",
        include_str!("msg/geometry_msgs/Vector3.msg"),
    ),
    (
        "nav_msgs/MapMetaData",
        include_str!("msg/nav_msgs/MapMetaData.msg"),
    ),
    (
        "nav_msgs/OccupancyGrid",
        include_str!("msg/nav_msgs/OccupancyGrid.msg"),
    ),
    (
        "nav_msgs/Odometry",
        include_str!("msg/nav_msgs/Odometry.msg"),
    ),
    ("nav_msgs/Path", include_str!("msg/nav_msgs/Path.msg")),
    (
        "octomap_msgs/Octomap",
        include_str!("msg/octomap_msgs/Octomap.msg"),
    ),
    (
        "sensor_msgs/PointCloud2",
        include_str!("msg/sensor_msgs/PointCloud2.msg"),
    ),
    (
        "sensor_msgs/PointField",
        include_str!("msg/sensor_msgs/PointField.msg"),
    ),
    ("std_msgs/Header", include_str!("msg/std_msgs/Header.msg")),
    (
        "tf2_msgs/TFMessage",
        include_str!("msg/tf2_msgs/TFMessage.msg"),
    ),
    (
        "std_msgs/ColorRGBA",
        include_str!("msg/std_msgs/ColorRGBA.msg"),
    ),
    (
        "visualization_msgs/Marker",
        include_str!("msg/visualization_msgs/Marker.msg"),
    ),
    (
        "visualization_msgs/MarkerArray",
        include_str!("msg/visualization_msgs/MarkerArray.msg"),
    ),
];

const PRIMITIVES: &[&str] = &[
    "bool", "byte", "char", "float32", "float64", "int8", "uint8", "int16", "uint16", "int32",
    "uint32", "int64", "uint64", "string", "time", "duration",
];

/// One line of a `.msg` text that declares something.
enum Line<'a> {
    /// `type NAME=value`: written as it is into the MD5 text (value trimmed).
    Constant {
        field_type: &'a str,
        name: &'a str,
        value: &'a str,
    },
    /// `type name`, the type with its array suffix.
    Field { field_type: &'a str, name: &'a str },
}

/// The declarations of a `.msg` text, in order.
fn declarations(text: &str) -> impl Iterator<Item = Line<'_>> {
    text.lines().filter_map(|line| {
        let (field_type, rest) = line.trim_start().split_once(char::is_whitespace)?;
        if field_type.starts_with('#') {
            return None;
        }
        if let Some((name, value)) = rest.split_once('=') {
            // A string constant's value runs to the end of the line, `#` included.
            let value = if field_type == "string" {
                value.trim()
            } else {
                value.split('#').next().unwrap_or("").trim()
            };
            let name = name.trim();
            return Some(Line::Constant {
                field_type,
                name,
                value,
            });
        }
        let name = rest.split('#').next()?.trim();
        Some(Line::Field { field_type, name })
    })
}

/// `field_type` without its array suffix, as `pkg/Type` if it is a message, else `None`.
fn message_type(package: &str, field_type: &str) -> Option<String> {
    let base = field_type.split('[').next().unwrap_or(field_type);
    if PRIMITIVES.contains(&base) {
        return None;
    }
    Some(match base {
        "Header" => "std_msgs/Header".to_string(),
        _ if base.contains('/') => base.to_string(),
        _ => format!("{package}/{base}"),
    })
}

fn msg_text(name: &str) -> Option<&'static str> {
    MSG_TEXTS
        .iter()
        .find(|(known, _)| *known == name)
        .map(|(_, text)| *text)
}

/// The message types `name`'s fields have, in field order, each once.
fn direct_dependencies(name: &str) -> Option<Vec<String>> {
    let (package, _) = name.split_once('/')?;
    let mut found: Vec<String> = Vec::new();
    for line in declarations(msg_text(name)?) {
        if let Line::Field { field_type, .. } = line
            && let Some(dep) = message_type(package, field_type)
            && !found.contains(&dep)
        {
            found.push(dep);
        }
    }
    Some(found)
}

fn all_dependencies(name: &str, out: &mut Vec<String>) -> Option<()> {
    for dep in direct_dependencies(name)? {
        if !out.contains(&dep) {
            out.push(dep.clone());
        }
        all_dependencies(&dep, out)?;
    }
    Some(())
}

/// The full `ros1msg` text of `pkg/Type` (or `pkg/msg/Type`) as rosbag writes it in a
/// connection's `message_definition`. `None` when a definition is not shipped.
pub fn full_definition(type_name: &str) -> Option<String> {
    let root = super::type_name(type_name);
    let mut dependencies = Vec::new();
    all_dependencies(&root, &mut dependencies)?;
    let mut out = String::from(msg_text(&root)?);
    out.push('\n');
    for dep in &dependencies {
        out.push_str(&"=".repeat(80));
        out.push_str("\nMSG: ");
        out.push_str(dep);
        out.push('\n');
        out.push_str(msg_text(dep)?);
        out.push('\n');
    }
    out.pop();
    Some(out)
}

/// The MD5 sum of `pkg/Type` (or `pkg/msg/Type`) as ROS 1 computes it: over the constants and
/// fields without comments, each message-typed field by its own type's sum.
pub fn md5sum(type_name: &str) -> Option<String> {
    use md5::{Digest, Md5};
    let name = super::type_name(type_name);
    let (package, _) = name.split_once('/')?;
    let text = msg_text(&name)?;
    let (mut constants, mut fields) = (Vec::new(), Vec::new());
    for line in declarations(text) {
        match line {
            Line::Constant {
                field_type,
                name,
                value,
            } => constants.push(format!("{field_type} {name}={value}")),
            Line::Field { field_type, name } => match message_type(package, field_type) {
                Some(dep) => fields.push(format!("{} {name}", md5sum(&dep)?)),
                None => fields.push(format!("{field_type} {name}")),
            },
        }
    }
    constants.append(&mut fields);
    let digest = Md5::digest(constants.join("\n").as_bytes());
    Some(digest.iter().map(|b| format!("{b:02x}")).collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The sums ROS 1 publishes for these types (`rosmsg md5`), as rosbag records them.
    #[test]
    fn md5_sums_are_those_of_ros_1() {
        for (name, sum) in [
            (
                "sensor_msgs/PointCloud2",
                "1158d486dd51d683ce2f1be655c3c181",
            ),
            ("tf2_msgs/TFMessage", "94810edda583a504dfda3829e70d7eec"),
            ("nav_msgs/OccupancyGrid", "3381f2d731d4076ec5c71b0759edbe4e"),
            ("nav_msgs/Path", "6227e2b7e9cce15051f669a5e197bbf7"),
            ("nav_msgs/Odometry", "cd5e73d190d741a2f92e81eda573aca7"),
            (
                "geometry_msgs/PoseStamped",
                "d3812c3cbc69362b77dc0b19b345f8f5",
            ),
            ("std_msgs/Header", "2176decaecbce78abc3b96ef049fabed"),
            ("std_msgs/ColorRGBA", "a29a96539573343b1310c73607334b00"),
            (
                "visualization_msgs/Marker",
                "4048c9de2a16f4ae8e0538085ebf1b97",
            ),
            (
                "visualization_msgs/MarkerArray",
                "d155b9ce5188fbaf89745847fd5882d7",
            ),
            ("octomap_msgs/Octomap", "9a45536b45c5e409cd49f04bb2d9999f"),
        ] {
            assert_eq!(md5sum(name).as_deref(), Some(sum), "{name}");
        }
    }

    #[test]
    fn dependencies_follow_field_order_depth_first() {
        let text = full_definition("tf2_msgs/msg/TFMessage").unwrap();
        let order: Vec<&str> = text
            .lines()
            .filter_map(|l| l.strip_prefix("MSG: "))
            .collect();
        assert_eq!(
            order,
            [
                "geometry_msgs/TransformStamped",
                "std_msgs/Header",
                "geometry_msgs/Transform",
                "geometry_msgs/Vector3",
                "geometry_msgs/Quaternion"
            ]
        );
        assert!(text.starts_with("geometry_msgs/TransformStamped[] transforms\n\n===="));
    }

    #[test]
    fn unknown_types_have_no_definition() {
        assert!(full_definition("foo_msgs/Bar").is_none());
        assert!(md5sum("foo_msgs/Bar").is_none());
    }
}
