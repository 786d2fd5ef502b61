"""The numeric block of a BVH file line by line: reads what the fast parse refused, or names the first problem."""
from __future__ import annotations

import math

import numpy as np

from g2v.errors import InputError
from g2v.motion.bvh.source import Bytes, room_for_rows


def parse_values_careful(data: Bytes, start: int, first_line: int, n_frames: int, n_channels: int,
                         path: str) -> np.ndarray:
    """Line by line: returns the values if the block is valid after all, else raises the first problem.

    Lines are taken one at a time from the bytes, so memory stays at the values array however bad the file.
    """
    out = np.empty((min(n_frames, room_for_rows(data, start, n_channels)), n_channels), dtype=np.float64)
    row = 0
    lineno = first_line - 1
    pos = start
    while pos < len(data):
        nl = data.find(b"\n", pos)
        nl = len(data) if nl < 0 else nl
        toks = data[pos:nl].split()  # the CR of CRLF is whitespace to split()
        pos = nl + 1
        lineno += 1
        if not toks:
            continue
        if row >= n_frames:
            raise InputError(path, f"more motion rows than 'Frames: {n_frames}' declares", line=lineno,
                             frame=row)
        if len(toks) != n_channels:
            raise InputError(path, f"row has {len(toks)} values, expected {n_channels} (one per channel)",
                             line=lineno, frame=row)
        for k, tok in enumerate(toks):
            try:
                v = float(tok)
            except ValueError:
                raise InputError(path, f"value {k + 1} of {n_channels} is {_text(tok)!r}, expected a number",
                                 line=lineno, frame=row) from None
            if not math.isfinite(v):
                raise InputError(path, f"value {k + 1} of {n_channels} is {_text(tok)!r}, expected a finite "
                                 f"number", line=lineno, frame=row)
            out[row, k] = v
        row += 1
    if row < n_frames:
        raise InputError(path, f"motion is truncated: 'Frames: {n_frames}' but only {row} rows found",
                         line=max(lineno, 1))  # the last line there is
    return out


def _text(token: bytes) -> str:
    return token.decode("utf-8", errors="replace")
