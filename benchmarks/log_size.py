"""Where a trial log's bytes go, and how small its values can be made without loss.

Runs one paper trial (the peg at 0.01 mm with hybrid impedance, the paper preset's 4 s hold: its
longest, 10,200 ticks), or reads the MCAP given as the first argument, and prints ``name value
unit`` lines:

- ``log_mb``, ``ticks``, ``log_bytes_per_tick``: the file as written;
- ``chunks_bytes_per_tick``, ``message_indexes_bytes_per_tick``, ``other_bytes_per_tick``: its
  records by kind (the zstd chunks holding the messages; the message indexes, 16 bytes per message
  outside the chunks, which an indexed reader such as Foxglove's uses to find each message; the
  header, schemas, metadata and summary);
- ``values_floor_bytes_per_tick`` and ``values_floor_mb``: every tick value of the log at full
  precision with nothing else (no timestamps, no framing, no index), stored column by column, each
  float column as the differences of its 64-bit patterns tick to tick, byte-shuffled, then zstd at
  level 19: what a general-purpose lossless coder leaves of the values themselves, a floor for any
  log that keeps them all;
- ``binary_chunks_bytes_per_tick``: the same messages as fixed little-endian fields (float64,
  booleans as one byte, a string as its 4-byte length and bytes; the layout of a ROS 1 message),
  framed and chunked as the log's (1000 ticks a chunk, zstd at the writer's level): what a binary
  encoding would save inside the chunks, the message indexes unchanged;
- ``target_mb 0.8``: the size asked of a paper trial's log.

Run: ``python benchmarks/log_size.py [LOG.mcap]``.
"""

from __future__ import annotations

import struct
import sys
import tempfile
from pathlib import Path

import numpy as np
import polars as pl
import zstandard

from analysis.logs import MCAP_MAGIC, read_trial
from trials.mcap_sink import _MESSAGE_HEAD, CHUNK_ZSTD_LEVEL
from trials.recorder import CHUNK_TICKS

CHUNK, MESSAGE_INDEX = 0x06, 0x07
TARGET_MB = 0.8
PAPER_TRIAL = {"scene": "peg", "controller": "hybrid_impedance", "clearance_mm": 0.01, "hold_s": 4.0}


def bytes_by_record(path: Path) -> dict[int, int]:
    """{opcode: bytes} over the file's top-level records (opcode, 8-byte length, body)."""
    data = path.read_bytes()
    at, sizes = len(MCAP_MAGIC), {}
    while at + 9 <= len(data) - len(MCAP_MAGIC):
        opcode, length = struct.unpack_from("<BQ", data, at)
        sizes[opcode] = sizes.get(opcode, 0) + 9 + length
        at += 9 + length
    return sizes


def column_floor_bytes(frames: dict[str, pl.DataFrame]) -> int:
    """The values of every tick topic, column by column, as ``values_floor`` in the docstring."""
    parts = []
    for frame in frames.values():
        for name in frame.columns:
            if name == "t":
                continue
            column = frame[name]
            if column.dtype == pl.Float64:
                bits = column.fill_null(np.nan).to_numpy().astype("<f8").view("<i8")
                steps = np.diff(bits, prepend=np.int64(0))
                parts.append(steps.view(np.uint8).reshape(-1, 8).T.tobytes())
            elif column.dtype == pl.Boolean:
                parts.append(column.to_numpy().astype(np.uint8).tobytes())
            else:
                parts.append("\0".join(column.cast(pl.Utf8).to_list()).encode())
    return len(zstandard.ZstdCompressor(level=19).compress(b"".join(parts)))


def _fixed_fields(frame: pl.DataFrame) -> list[bytes]:
    """Each row of a topic's frame as fixed little-endian fields, in column order."""
    columns = []
    for name in frame.columns:
        if name == "t":
            continue
        column = frame[name]
        if column.dtype == pl.Float64:
            columns.append([struct.pack("<d", v) for v in column.fill_null(np.nan).to_list()])
        elif column.dtype == pl.Boolean:
            columns.append([b"\1" if v else b"\0" for v in column.to_list()])
        else:
            columns.append([struct.pack("<I", len(v)) + v for v in (x.encode() for x in column.cast(pl.Utf8).to_list())])
    return [b"".join(row) for row in zip(*columns)]


def binary_chunk_bytes(frames: dict[str, pl.DataFrame], ticks: int) -> int:
    """The tick topics' messages as ``_fixed_fields``, framed as MCAP messages, in zstd chunks."""
    rows = [_fixed_fields(frame) for frame in frames.values()]
    compressor = zstandard.ZstdCompressor(level=CHUNK_ZSTD_LEVEL)
    total = 0
    for start in range(0, ticks, CHUNK_TICKS):
        body = b"".join(_MESSAGE_HEAD.pack(0x05, 22 + len(payload), channel, 0, k * 1_000_000, k * 1_000_000)
                        + payload
                        for k in range(start, min(start + CHUNK_TICKS, ticks))
                        for channel, payload in ((c + 1, topic[k]) for c, topic in enumerate(rows) if k < len(topic)))
        total += len(compressor.compress(body))
    return total


def paper_trial_log(out: Path) -> Path:
    from trials.params import TrialParams
    from trials.runner import run_trial

    params = TrialParams(**PAPER_TRIAL)
    result = run_trial(params, out, recording=False)
    if result["status"] != "ok":
        raise SystemExit(f"the paper trial ended {result['status']}: {result.get('reason')}")
    return out / "trials" / f"{params.trial_id}.mcap"


def report(path: Path) -> None:
    log = read_trial(path)
    ticks = max(frame.height for frame in log.topics.values())
    sizes = bytes_by_record(path)
    total = path.stat().st_size
    chunks, indexes = sizes.get(CHUNK, 0), sizes.get(MESSAGE_INDEX, 0)
    floor = column_floor_bytes(log.topics)
    binary = binary_chunk_bytes(log.topics, ticks)
    print(f"log_mb {total / 1e6:.3f} MB")
    print(f"ticks {ticks} ticks")
    print(f"log_bytes_per_tick {total / ticks:.1f} B")
    print(f"chunks_bytes_per_tick {chunks / ticks:.1f} B")
    print(f"message_indexes_bytes_per_tick {indexes / ticks:.1f} B")
    print(f"other_bytes_per_tick {(total - chunks - indexes) / ticks:.1f} B")
    print(f"values_floor_bytes_per_tick {floor / ticks:.1f} B")
    print(f"values_floor_mb {floor / 1e6:.3f} MB")
    print(f"binary_chunks_bytes_per_tick {binary / ticks:.1f} B")
    print(f"target_mb {TARGET_MB} MB")


def main() -> None:
    if len(sys.argv) > 1:
        report(Path(sys.argv[1]))
        return
    with tempfile.TemporaryDirectory() as scratch:
        report(paper_trial_log(Path(scratch)))


if __name__ == "__main__":
    main()
