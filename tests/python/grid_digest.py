"""Prints, as JSON, every grid message of a processed log (topics under /scanmap/grid/):
topic, log time and the CRC-32 of its bytes, in file order."""
import json
import sys
import zlib

from mcap.reader import make_reader

with open(sys.argv[1], "rb") as f:
    grids = [[c.topic, m.log_time, zlib.crc32(m.data)]
             for _, c, m in make_reader(f).iter_messages()
             if c.topic.startswith("/scanmap/grid/")]
print(json.dumps(grids))
