"""Writes the world → sensor transforms on /tf of a log as a TUM trajectory file, every number
as Python's repr of the float64 the message holds, so that the poses read back are the log's
to the bit.

    tf_to_tum.py LOG.mcap OUT.tum
"""
import sys

from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory

with open(sys.argv[1], "rb") as f, open(sys.argv[2], "w") as out:
    reader = make_reader(f, decoder_factories=[DecoderFactory()])
    for _, _, _, m in reader.iter_decoded_messages(topics=["/tf"]):
        for t in m.transforms:
            stamp = t.header.stamp.sec + t.header.stamp.nanosec * 1e-9
            p, q = t.transform.translation, t.transform.rotation
            out.write(f"{stamp!r} {p.x!r} {p.y!r} {p.z!r} {q.x!r} {q.y!r} {q.z!r} {q.w!r}\n")
