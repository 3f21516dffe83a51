"""Prints as JSON the offered QoS profiles a ROS 2 bag (folder argv[1]) stores for each topic,
read from its first storage file as it is: the `topics` table of a .db3 (Python's sqlite3), or
the channels' offered_qos_profiles metadata of an .mcap (the `mcap` package)."""
import json
import sqlite3
import sys
from pathlib import Path

from mcap.reader import make_reader

first = sorted(f for f in Path(sys.argv[1]).iterdir() if f.suffix in (".db3", ".mcap"))[0]
if first.suffix == ".db3":
    with sqlite3.connect(first) as db:
        qos = dict(db.execute("SELECT name, offered_qos_profiles FROM topics"))
else:
    with open(first, "rb") as f:
        channels = make_reader(f).get_summary().channels.values()
        qos = {c.topic: c.metadata["offered_qos_profiles"] for c in channels}
print(json.dumps(qos))
