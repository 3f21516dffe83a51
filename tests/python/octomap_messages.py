"""The /scanmap/octomap messages of a log, decoded with mcap-ros2-support or mcap-ros1-support.

usage: octomap_messages.py LOG.mcap ros2|ros1

Prints JSON: per message its log time, frame, binary flag, tree id, resolution, and the length
and CRC-32 of its data.
"""

import json
import sys
import zlib

from mcap.reader import make_reader

if sys.argv[2] == "ros1":
    from mcap_ros1.decoder import DecoderFactory
else:
    from mcap_ros2.decoder import DecoderFactory

out = []
with open(sys.argv[1], "rb") as f:
    reader = make_reader(f, decoder_factories=[DecoderFactory()])
    for schema, _, message, m in reader.iter_decoded_messages(topics=["/scanmap/octomap"]):
        # int8[]: bytes from one reader, a sequence of signed ints from another.
        data = m.data if isinstance(m.data, bytes) else bytes(b & 0xFF for b in m.data)
        out.append({
            "schema": schema.name,
            "log_time": message.log_time,
            "frame": m.header.frame_id,
            "binary": bool(m.binary),
            "id": m.id,
            "resolution": m.resolution,
            "bytes": len(data),
            "crc": zlib.crc32(data),
        })
print(json.dumps(out))
