"""Check a ROS 2 MCAP log's CRCs, decode every message with mcap + mcap-ros2-support and print them as
JSON lines: {"topic", "schema", "log_time", "message"} with the message as nested dicts.

usage: decode_to_json.py LOG.mcap [TOPIC ...]

With topics, only the messages on those topics are decoded and printed.
"""

import base64
import json
import sys

from mcap.reader import NonSeekingReader, make_reader
from mcap_ros2.decoder import DecoderFactory


def plain(value):
    if hasattr(value, "__slots__"):
        return {name: plain(getattr(value, name)) for name in value.__slots__}
    if isinstance(value, (bytes, bytearray)):
        return {"base64": base64.b64encode(bytes(value)).decode()}
    if isinstance(value, (list, tuple)):
        return [plain(v) for v in value]
    return value


def main():
    # First a linear pass that checks every CRC (chunks, data section, summary).
    with open(sys.argv[1], "rb") as f:
        for _ in NonSeekingReader(f, validate_crcs=True).iter_messages():
            pass
    with open(sys.argv[1], "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        topics = sys.argv[2:] or None
        messages = reader.iter_decoded_messages(topics=topics, log_time_order=True)
        for schema, channel, message, decoded in messages:
            print(
                json.dumps(
                    {
                        "topic": channel.topic,
                        "schema": schema.name,
                        "log_time": message.log_time,
                        "message": plain(decoded),
                    }
                )
            )


if __name__ == "__main__":
    main()
