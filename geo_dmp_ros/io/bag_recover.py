"""Turn a killed recording into a complete bag.

A recorder killed with SIGKILL (or a power cut) leaves an MCAP file without summary and footer,
possibly ending in a half-written chunk, and no ``metadata.yaml``. :func:`recover_bag` reads
every complete record with mcap's stream reader (framing checked against the file size first, so
a cut record is never parsed; a chunk whose CRC or compression is damaged is skipped and
counted), and writes what it read as a new, complete bag (MCAP with summary +
``metadata.yaml``) in another folder. The original is never modified.
"""
from __future__ import annotations

import io
import os
import struct
from dataclasses import dataclass, field
from pathlib import Path

from mcap.exceptions import McapError
from mcap.opcode import Opcode
from mcap.records import Channel, Chunk, Message, Schema
from mcap.stream_reader import StreamReader, breakup_chunk
from rosbags.rosbag2.metadata import parse_qos

from .bag_reader import CorruptBagError, IncompleteBagError, open_bag
from .bag_writer import BagWriter

_MAGIC = b"\x89MCAP0\r\n"
#: Records longer than this are taken as garbage (a cut or damaged length field).
_MAX_RECORD = 1 << 32


@dataclass
class RecoveryReport:
    """What :func:`recover_bag` did.

    Attributes
    ----------
    source : Path
        The damaged bag (folder or ``.mcap``), left untouched.
    output : Path
        The new bag folder.
    counts : dict of str to int
        Messages recovered per topic.
    start_ns, end_ns : int
        Log-time span of the recovered messages, nanoseconds since the epoch.
    bytes_read, bytes_total : int
        Bytes of the source file that formed complete records, and its size.
    skipped_chunks : int
        Complete but damaged chunks that were skipped.
    note : str
        Why reading stopped (end of file, cut record, ...).
    """

    source: Path
    output: Path
    counts: dict[str, int] = field(default_factory=dict)
    start_ns: int = 0
    end_ns: int = 0
    bytes_read: int = 0
    bytes_total: int = 0
    skipped_chunks: int = 0
    note: str = ""

    @property
    def message_count(self) -> int:
        """Messages recovered over all topics."""
        return sum(self.counts.values())


class _Bounded(io.RawIOBase):
    """Read-only view of the first ``limit`` bytes of a file (what ends in complete records)."""

    def __init__(self, fh: io.BufferedReader, limit: int) -> None:
        self._fh = fh
        self._left = limit

    def readable(self) -> bool:
        return True

    def readinto(self, buf: memoryview) -> int:  # type: ignore[override]
        n = min(len(buf), self._left)
        if n <= 0:
            return 0
        data = self._fh.read(n)
        buf[: len(data)] = data
        self._left -= len(data)
        return len(data)


def _complete_prefix(fh: io.BufferedReader, size: int) -> tuple[int, str]:
    """Length of the file prefix that consists of whole records, and why the scan stopped."""
    pos = len(_MAGIC)
    fh.seek(pos)
    while True:
        head = fh.read(9)
        if len(head) == 0:
            return pos, "end of file"
        if len(head) < 9:
            return pos, f"cut record header at byte {pos}"
        opcode, length = struct.unpack("<BQ", head)
        if opcode == 0 or length > _MAX_RECORD:
            return pos, f"garbage at byte {pos} (opcode {opcode:#x}, length {length})"
        end = pos + 9 + length
        if end > size:
            return pos, f"cut record (opcode {opcode:#x}) at byte {pos}: {end - size} bytes missing"
        if opcode == Opcode.FOOTER:
            return end, "footer"
        fh.seek(end)
        pos = end


def _mcap_of(path: Path) -> Path:
    if path.is_file():
        return path
    files = sorted(path.glob("*.mcap"))
    if not files:
        raise ValueError(f"{path}: no .mcap file to recover")
    if len(files) > 1:
        raise ValueError(f"{path}: several .mcap files ({', '.join(f.name for f in files)}); recover them one by one")
    return files[0]


def recover_bag(path: str | os.PathLike[str], out: str | os.PathLike[str] | None = None) -> RecoveryReport:
    """Rewrite a killed recording as a complete bag.

    Parameters
    ----------
    path : str or PathLike
        A bag folder without ``metadata.yaml`` (or with a damaged MCAP), or a lone ``.mcap``.
    out : str or PathLike, optional
        New bag folder; default ``<bag>_recovered`` beside the source (``<stem>_recovered``
        for a lone ``.mcap``). Must not exist.

    Returns
    -------
    RecoveryReport

    Raises
    ------
    FileNotFoundError
        If the source does not exist.
    FileExistsError
        If the output exists.
    ValueError
        If the source is already a complete bag (nothing to recover), is not an MCAP file,
        or holds no readable message.
    """
    src = Path(path)
    if not src.exists():
        raise FileNotFoundError(f"{src}: no such bag")
    try:
        info = open_bag(src)
    except (IncompleteBagError, CorruptBagError):
        pass
    else:
        raise ValueError(f"{src}: bag is complete ({info.message_count} messages), nothing to recover")
    mcap_path = _mcap_of(src)
    if out is None:
        base = src.parent / (src.stem if src.is_file() else src.name)
        out = base.with_name(base.name + "_recovered")
    dst = Path(out)
    if dst.exists():
        raise FileExistsError(f"{dst}: exists already, not overwriting")

    size = mcap_path.stat().st_size
    with mcap_path.open("rb") as fh:
        if fh.read(len(_MAGIC)) != _MAGIC:
            raise ValueError(f"{mcap_path}: not an MCAP file (bad magic)")
        limit, note = _complete_prefix(fh, size)
        fh.seek(0)
        report = RecoveryReport(src, dst, bytes_read=limit, bytes_total=size, note=note)
        reader = StreamReader(io.BufferedReader(_Bounded(fh, limit)), emit_chunks=True)
        # Stream record by record into the new bag (a long recording need not fit in memory);
        # MCAP puts a channel's schema and channel records before its first message.
        bag = BagWriter(dst, custom_data={"recovered_from": str(src)})
        try:
            _copy_records(reader, bag, report)
        finally:
            summary = bag.close()
    if summary.message_count == 0:
        _remove_empty_bag(dst)
        raise ValueError(f"{mcap_path}: no readable message ({note})")
    report.counts = {k: v for k, v in summary.counts.items() if v}
    report.start_ns, report.end_ns = summary.start_ns, summary.end_ns
    return report


def _copy_records(reader: StreamReader, bag: BagWriter, report: RecoveryReport) -> None:
    schemas: dict[int, Schema] = {}
    ids: dict[int, int] = {}  # old channel id -> new
    try:
        for rec in reader.records:
            inner: list[object]
            if isinstance(rec, Chunk):
                try:
                    inner = list(breakup_chunk(rec, validate_crc=True))
                except Exception:  # CRC, zstd or lz4 errors
                    report.skipped_chunks += 1  # complete but damaged: its messages are lost
                    continue
            else:
                inner = [rec]
            for r in inner:
                if isinstance(r, Schema):
                    schemas[r.id] = r
                elif isinstance(r, Channel) and r.id not in ids:
                    schema = schemas.get(r.schema_id)
                    if schema is None:
                        continue  # a channel without its type can be neither decoded nor replayed
                    try:
                        qos = parse_qos(r.metadata.get("offered_qos_profiles", "")) or []
                    except Exception:  # stored QoS is advisory: keep the data without it
                        qos = []
                    ids[r.id] = bag.add_topic(
                        r.topic,
                        schema.name,
                        msgdef=schema.data.decode("utf-8"),
                        rihs01=r.metadata.get("topic_type_hash", ""),
                        offered_qos=qos,
                        serialization_format=r.message_encoding,
                    )
                elif isinstance(r, Message):
                    new = ids.get(r.channel_id)
                    if new is not None:
                        bag.write(new, r.data, r.log_time, r.publish_time, r.sequence)
    except (McapError, struct.error, EOFError):
        pass  # the bounded view ends right after the last whole record


def _remove_empty_bag(dst: Path) -> None:
    """Remove the output of a recovery that found nothing (only files this module wrote)."""
    for name in ("metadata.yaml", f"{dst.name}_0.mcap"):
        (dst / name).unlink(missing_ok=True)
    try:
        dst.rmdir()
    except OSError:
        pass
