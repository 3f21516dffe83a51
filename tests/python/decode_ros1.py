"""Decodes the PointCloud2 and TFMessage messages of a ROS 1 MCAP log with mcap-ros1-support,
and prints what scanmap must read from them, as JSON: per cloud its log time, header, shape,
fields and the CRC-32 of its data; per TF message its transforms; and the points with a
return (finite, not at the origin) over all clouds."""
import zlib

import numpy as np
import json
import sys

from mcap.reader import make_reader
from mcap_ros1.decoder import DecoderFactory

clouds, tfs, returns = [], [], 0
with open(sys.argv[1], "rb") as f:
    reader = make_reader(f, decoder_factories=[DecoderFactory()])
    for schema, channel, message, m in reader.iter_decoded_messages():
        if schema.name == "sensor_msgs/PointCloud2":
            clouds.append({
                "log_time": message.log_time,
                "stamp": [m.header.stamp.secs, m.header.stamp.nsecs],
                "frame_id": m.header.frame_id,
                "shape": [m.height, m.width, m.point_step, m.row_step],
                "fields": [[p.name, p.offset, p.datatype, p.count] for p in m.fields],
                "flags": [bool(m.is_bigendian), bool(m.is_dense)],
                "data_crc": zlib.crc32(bytes(m.data)),
            })
            # The returns: x, y, z (float32 at 0, 4, 8) finite and not all zero.
            raw = np.frombuffer(bytes(m.data), dtype=np.uint8).reshape(-1, m.point_step)
            xyz = raw[:, :12].copy().view("<f4")
            returns += int((np.isfinite(xyz).all(axis=1) & (xyz != 0).any(axis=1)).sum())
        elif schema.name in ("tf2_msgs/TFMessage", "tf/tfMessage"):
            tfs.append([[t.header.frame_id, t.child_frame_id,
                         [t.transform.translation.x, t.transform.translation.y, t.transform.translation.z],
                         [t.transform.rotation.x, t.transform.rotation.y, t.transform.rotation.z, t.transform.rotation.w]]
                        for t in m.transforms])
print(json.dumps({"clouds": clouds, "tf": tfs, "returns": returns}))
