"""Decodes every message of a processed log (argv[1]) with the decoder of its profile
(mcap-ros1-support or mcap-ros2-support), failing on any that does not decode, and prints as
JSON its grids (topics under /scanmap/grid/): topic, log time, header, map info and the CRC-32
of the cells, in file order; how many messages of each schema were decoded; and each channel's
offered_qos_profiles metadata, by topic (null where it has none)."""
import json
import sys
import zlib

from mcap.reader import make_reader
from mcap_ros1.decoder import DecoderFactory as Ros1Decoders
from mcap_ros2.decoder import DecoderFactory as Ros2Decoders

grids, decoded = [], {}
with open(sys.argv[1], "rb") as f:
    reader = make_reader(f, decoder_factories=[Ros1Decoders(), Ros2Decoders()])
    for schema, channel, message, m in reader.iter_decoded_messages(log_time_order=False):
        decoded[schema.name] = decoded.get(schema.name, 0) + 1
        if not channel.topic.startswith("/scanmap/grid/"):
            continue
        stamp = m.header.stamp
        sec = getattr(stamp, "sec", None)
        sec = stamp.secs if sec is None else sec
        nsec = getattr(stamp, "nanosec", None)
        nsec = stamp.nsecs if nsec is None else nsec
        o = m.info.origin
        grids.append([channel.topic, message.log_time, [sec, nsec], m.header.frame_id,
                      [m.info.resolution, m.info.width, m.info.height,
                       [o.position.x, o.position.y, o.position.z],
                       [o.orientation.x, o.orientation.y, o.orientation.z, o.orientation.w]],
                      zlib.crc32(bytes(bytearray(x & 0xFF for x in m.data)))])
    qos = {c.topic: c.metadata.get("offered_qos_profiles")
           for c in reader.get_summary().channels.values()}
print(json.dumps({"grids": grids, "decoded": decoded, "qos": qos}))
