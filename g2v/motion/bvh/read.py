"""Reading a BVH file: the header, then the numeric block by the fast parse or, where it refuses, the careful one.

Reading is built for corpus-size files (tens of MB): the small header is parsed token by token (header.py),
the numeric block in pieces by pyarrow's CSV reader (fast.py), and every way the fast path can go wrong (odd
whitespace, ragged rows, wrong counts, NaN) sends the file to a careful line-by-line parse (careful.py) whose
only job is to either read it anyway or raise one `InputError` naming the file, the line and what was expected.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from g2v.errors import InputError
from g2v.motion.bvh.careful import parse_values_careful
from g2v.motion.bvh.fast import parse_values_fast
from g2v.motion.bvh.header import MOTION_LINE, parse_hierarchy, parse_motion_header
from g2v.motion.bvh.source import Bytes, file_bytes, room_for_rows
from g2v.motion.bvh.types import Motion


def read_bvh(path: str | Path) -> Motion:
    """Read a BVH file; any malformation raises one InputError naming the file and line."""
    path = Path(path)
    try:
        data = file_bytes(path)
    except OSError as e:
        raise InputError(path, f"cannot read BVH file: {e.strerror or e}") from None
    return _parse_bvh_bytes(data, str(path))


def parse_bvh_text(text: str, path: str = "<string>") -> Motion:
    """Parse BVH content already in memory (errors name `path`)."""
    return _parse_bvh_bytes(text.encode("utf-8"), path)


def _parse_bvh_bytes(data: Bytes, path: str) -> Motion:
    m = MOTION_LINE.search(data)
    header_end = m.start() if m else len(data)
    header = data[:header_end].decode("utf-8", errors="replace")
    skeleton = parse_hierarchy(header, path, motion_found=m is not None)
    assert m is not None  # parse_hierarchy raised otherwise
    motion_line = data[:header_end].count(b"\n") + 1
    n_frames, frame_time, block_start, block_line = parse_motion_header(data, m.end(), motion_line, path)
    values = _parse_values(data, block_start, block_line, n_frames, skeleton.n_channels, path)
    return Motion(skeleton=skeleton, frame_time=frame_time, values=values)


def _parse_values(data: Bytes, start: int, first_line: int, n_frames: int, n_channels: int,
                  path: str) -> np.ndarray:
    if n_frames <= room_for_rows(data, start, n_channels):
        values = parse_values_fast(data, start, n_frames, n_channels)
        if values is not None:
            return values
    return parse_values_careful(data, start, first_line, n_frames, n_channels, path)
