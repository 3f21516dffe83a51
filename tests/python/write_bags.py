"""Writes the messages of a ROS 2 MCAP log (argv[1]) again in the other log forms scanmap reads,
into the folder argv[2], with the Python `rosbags` and `mcap` packages:

- ros1.bag, ros1_bz2.bag, ros1_lz4.bag: ROS 1 bags (uncompressed, bz2, lz4 chunks), each
  message converted to its ROS 1 (Noetic) type, chunks of 256 KiB so there are many;
- ros1.mcap: the same ROS 1 messages in a ROS 1 profile MCAP, schemas and MD5 sums from the
  Noetic definitions;
- ros2_db3/: a ROS 2 bag, one .db3 file (rosbag2 sqlite3 storage);
- ros2_split_db3/, ros2_split_mcap/: ROS 2 bags split in two files at the middle message,
  metadata.yaml listing both, as rosbag2 writes a split bag.

The ROS 2 bags hold the CDR bytes of the input unchanged. Their topics carry offered QoS
profiles, as a recorder stores them: /tf_static transient local, the rest volatile."""
import shutil
import sys
from pathlib import Path

from mcap.reader import make_reader
from ruamel.yaml import YAML
from mcap.writer import Writer as McapWriter
from rosbags.interfaces import (Qos, QosDurability, QosHistory, QosLiveliness, QosReliability,
                                QosTime)
from rosbags.rosbag1 import Writer as Bag1Writer
from rosbags.rosbag2 import StoragePlugin, Writer as Bag2Writer
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

yaml = YAML(typ="safe")
ROS2 = get_typestore(Stores.ROS2_HUMBLE)
ROS1 = get_typestore(Stores.ROS1_NOETIC)
# rosbags' Noetic store has no tf2_msgs; its one message, as tf2_msgs defines it.
ROS1.register(get_types_from_msg("geometry_msgs/TransformStamped[] transforms",
                                 "tf2_msgs/msg/TFMessage"))


def qos(topic):
    """The QoS a publisher of `topic` offers: a latched /tf_static, a reliable stream else."""
    latched = topic == "/tf_static"
    never = QosTime(0x7FFFFFFF, 0xFFFFFFFF)
    return [Qos(QosHistory.KEEP_LAST, 1 if latched else 10, QosReliability.RELIABLE,
                QosDurability.TRANSIENT_LOCAL if latched else QosDurability.VOLATILE,
                never, never, QosLiveliness.AUTOMATIC, never, False)]


def read(path):
    with open(path, "rb") as f:
        return [(c.topic, s.name, m.log_time, bytes(m.data))
                for s, c, m in make_reader(f).iter_messages(log_time_order=True)]


def to_ros1(value, ros1_type):
    """A ROS 2 message object as the ROS 1 type `ros1_type` (Header gains seq 0)."""
    cls = ROS1.types[ros1_type]
    fields = {}
    for name, (kind, spec) in ROS1.fielddefs[ros1_type][1]:
        fields[name] = convert_field(getattr(value, name, 0), kind, spec)
    return cls(**fields)


def convert_field(value, kind, spec):
    # kind: 1 base, 2 name (message), 3 array, 4 sequence (rosbags' Nodetype values)
    if kind == 2:
        return to_ros1(value, spec)
    if kind in (3, 4):
        inner_kind, inner_spec = spec[0]
        if inner_kind == 2:
            return [to_ros1(v, inner_spec) for v in value]
        return value
    return value


def main():
    messages = read(sys.argv[1])
    out = Path(sys.argv[2])
    out.mkdir(parents=True, exist_ok=True)
    # rosbags names types pkg/msg/Type in every store.
    ros1_messages = [
        (topic, t, time, bytes(ROS1.serialize_ros1(to_ros1(ROS2.deserialize_cdr(data, t), t), t)))
        for topic, t, time, data in messages
    ]

    for name, compression in [("ros1.bag", None), ("ros1_bz2.bag", "BZ2"), ("ros1_lz4.bag", "LZ4")]:
        path = out / name
        path.unlink(missing_ok=True)
        writer = Bag1Writer(path)
        if compression:
            writer.set_compression(getattr(Bag1Writer.CompressionFormat, compression))
        writer.chunk_threshold = 256 << 10
        writer.open()
        connections = {}
        for topic, t, time, data in ros1_messages:
            if topic not in connections:
                connections[topic] = writer.add_connection(topic, t, typestore=ROS1)
            writer.write(connections[topic], time, data)
        writer.close()

    with open(out / "ros1.mcap", "wb") as f:
        writer = McapWriter(f)
        writer.start(profile="ros1", library="write_bags.py")
        channels = {}
        for topic, t, time, data in ros1_messages:
            if topic not in channels:
                msgdef, md5 = ROS1.generate_msgdef(t)
                schema = writer.register_schema(t.replace("/msg/", "/"), "ros1msg", msgdef.encode())
                channels[topic] = writer.register_channel(topic, "ros1", schema, {"md5sum": md5})
            writer.add_message(channels[topic], time, data, time)
        writer.finish()

    def ros2_bag(folder, storage, parts):
        shutil.rmtree(folder, ignore_errors=True)
        halves = [messages] if parts == 1 else [messages[: len(messages) // 2],
                                                 messages[len(messages) // 2:]]
        files, metas = [], []
        for k, part in enumerate(halves):
            tmp = out / f".part{k}"
            shutil.rmtree(tmp, ignore_errors=True)
            writer = Bag2Writer(tmp, version=8, storage_plugin=storage)
            writer.open()
            connections = {}
            # Every topic in every file, as rosbag2 does when it splits.
            for topic, t, _, _ in messages:
                if topic not in connections:
                    connections[topic] = writer.add_connection(
                        topic, t, typestore=ROS2, offered_qos_profiles=qos(topic))
            for topic, t, time, data in part:
                writer.write(connections[topic], time, data)
            writer.close()
            files.append(tmp)
            metas.append((tmp / "metadata.yaml").read_text())
        folder.mkdir(parents=True)
        names = []
        for k, tmp in enumerate(files):
            for f in tmp.iterdir():
                if f.name != "metadata.yaml":
                    name = f"{folder.name}_{k}{f.suffix}"
                    f.rename(folder / name)
                    names.append(name)
            shutil.rmtree(tmp)
        # One metadata.yaml listing every file and counting every message, as rosbag2's.
        info = [yaml.load(m)["rosbag2_bagfile_information"] for m in metas]
        merged = info[0]
        merged["relative_file_paths"] = names
        for f, name in zip((f for i in info for f in i["files"]), names):
            f["path"] = name
        merged["files"] = [f for i in info for f in i["files"]]
        merged["message_count"] = sum(i["message_count"] for i in info)
        for k, topic in enumerate(merged["topics_with_message_count"]):
            topic["message_count"] = sum(i["topics_with_message_count"][k]["message_count"]
                                         for i in info)
        with open(folder / "metadata.yaml", "w") as f:
            yaml.dump({"rosbag2_bagfile_information": merged}, f)

    ros2_bag(out / "ros2_db3", StoragePlugin.SQLITE3, 1)
    ros2_bag(out / "ros2_split_db3", StoragePlugin.SQLITE3, 2)
    ros2_bag(out / "ros2_split_mcap", StoragePlugin.MCAP, 2)


main()
