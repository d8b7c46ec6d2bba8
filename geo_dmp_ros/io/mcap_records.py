"""MCAP record layouts shared by the writer (:mod:`.mcap_writer`) and the fast reader
(:mod:`.mcap_chunks`): the file magic, the record opcodes and the fixed-size parts of the
records both handle (https://mcap.dev/spec; every integer little-endian)."""
from __future__ import annotations

import struct

#: The 8 bytes an MCAP file begins and ends with.
MAGIC = b"\x89MCAP0\r\n"

OP_HEADER, OP_FOOTER, OP_SCHEMA, OP_CHANNEL, OP_MESSAGE, OP_CHUNK, OP_MESSAGE_INDEX = range(0x01, 0x08)
OP_CHUNK_INDEX, OP_STATISTICS, OP_METADATA, OP_METADATA_INDEX = 0x08, 0x0B, 0x0C, 0x0D
OP_SUMMARY_OFFSET, OP_DATA_END = 0x0E, 0x0F

#: Every record's head: opcode, length of the content that follows.
RECORD = struct.Struct("<BQ")
#: A Message Index record's head: opcode, length, channel_id, byte length of its
#: (log_time, offset) entries, which follow as u64 pairs.
MESSAGE_INDEX_HEAD = struct.Struct("<BQHI")
U32 = struct.Struct("<I")
U64 = struct.Struct("<Q")

__all__ = ["MAGIC", "MESSAGE_INDEX_HEAD", "OP_CHANNEL", "OP_CHUNK", "OP_CHUNK_INDEX", "OP_DATA_END", "OP_FOOTER",
           "OP_HEADER", "OP_MESSAGE", "OP_MESSAGE_INDEX", "OP_METADATA", "OP_METADATA_INDEX", "OP_SCHEMA",
           "OP_STATISTICS", "OP_SUMMARY_OFFSET", "RECORD", "U32", "U64"]
