"""The numeric block of a BVH file by pyarrow's CSV reader, in pieces: the path a clean corpus file takes.

Every way this can go wrong (odd whitespace it cannot mend, ragged rows, wrong counts, NaN) returns None, and
the careful parse (careful.py) then reads the file anyway or says what is wrong with it.
"""
from __future__ import annotations

from collections import deque
from concurrent.futures import ThreadPoolExecutor

import numpy as np

from g2v.motion.bvh.source import Bytes

# Pieces of about this many bytes are parsed at a time: memory stays near the file plus the values array.
PIECE_BYTES = 4 << 20
# Pieces parsed concurrently. pyarrow releases the GIL; its own thread pool is left off because it can
# abort the interpreter at exit ("terminate called without an active exception", apache/arrow#34314).
WORKERS = 2



def _normalise_whitespace(piece: bytes) -> bytes:
    """Single spaces between values, "\\n" between rows, none at either end of a row."""
    piece = piece.replace(b"\r\n", b"\n").replace(b"\r", b"\n").replace(b"\t", b" ")
    while b"  " in piece:
        piece = piece.replace(b"  ", b" ")
    piece = piece.replace(b"\n ", b"\n").replace(b" \n", b"\n")
    return piece.strip(b" ")


def _piece_bounds(data: Bytes, start: int) -> list[tuple[int, int]]:
    bounds = []
    pos = start
    while pos < len(data):
        end = data.find(b"\n", min(pos + PIECE_BYTES, len(data)))
        end = len(data) if end < 0 else end + 1
        bounds.append((pos, end))
        pos = end
    return bounds


def _parse_piece(data: Bytes, pos: int, end: int, n_channels: int) -> np.ndarray | None:
    """(rows, n_channels) finite values of data[pos:end], or None if the piece is not clean rows of them."""
    first_end = data.find(b"\n", pos, end)
    last = (end if first_end < 0 else first_end) - 1
    if data[last:last + 1] == b"\r":
        last -= 1
    table = _read_piece(memoryview(data)[pos:end], n_channels, pad=data[last:last + 1] == b" ")
    if table is None:
        table = _read_piece(memoryview(_normalise_whitespace(data[pos:end])), n_channels, pad=False)
    if table is None:
        return None
    # One row-major tensor per record batch, built in C++: far cheaper in time and memory than 200-odd
    # column conversions.
    blocks = [np.asarray(batch.to_tensor(row_major=True)) for batch in table.to_batches()]
    block = blocks[0] if len(blocks) == 1 else np.concatenate(blocks) if blocks else \
        np.empty((0, n_channels))
    return block if np.isfinite(block).all() else None


def parse_values_fast(data: Bytes, start: int, n_frames: int, n_channels: int) -> np.ndarray | None:
    """Values (F, C), or None where anything is off (the careful parse then decides and explains).

    pyarrow's reader is strict (every row must have the same number of fields, every field must convert),
    so a piece it accepts with no nulls is well formed; a piece it rejects is retried once with its
    whitespace normalised, which costs copies, so clean files never pay for it.
    """
    if n_channels == 0:
        return None
    out = np.empty((n_frames, n_channels), dtype=np.float64)
    row = 0
    bounds = _piece_bounds(data, start)
    if len(bounds) == 1:
        block = _parse_piece(data, *bounds[0], n_channels)
        ok = block is not None and block.shape[0] == n_frames
        return np.array(block, dtype=np.float64) if ok else None  # arrow memory is read-only: copy
    with ThreadPoolExecutor(max_workers=WORKERS) as pool:
        pending: deque = deque()
        for k in range(len(bounds)):
            # A short window of pieces in flight keeps memory bounded.
            while len(pending) < WORKERS + 1 and k + len(pending) < len(bounds):
                a, b = bounds[k + len(pending)]
                pending.append(pool.submit(_parse_piece, data, a, b, n_channels))
            block = pending.popleft().result()
            if block is None or row + block.shape[0] > n_frames:
                for f in pending:
                    f.cancel()
                return None
            out[row:row + block.shape[0]] = block
            row += block.shape[0]
    if row != n_frames:
        return None
    return out


def _read_piece(buf: memoryview, n_channels: int, pad: bool):
    """A pyarrow Table of n_channels float64 columns, or None if the piece is not exactly that."""
    import pyarrow as pa
    import pyarrow.csv as pacsv

    names = [f"c{i}" for i in range(n_channels)]
    types = {n: pa.float64() for n in names}
    if pad:  # every row ends with a space: one more, empty, field
        names.append("_pad")
        types["_pad"] = pa.null()
    try:
        table = pacsv.read_csv(
            pa.py_buffer(buf),
            read_options=pacsv.ReadOptions(column_names=names, block_size=1 << 20, use_threads=False),
            parse_options=pacsv.ParseOptions(delimiter=" ", quote_char=False, ignore_empty_lines=True),
            convert_options=pacsv.ConvertOptions(column_types=types))
    except (pa.ArrowInvalid, pa.ArrowTypeError):
        return None
    if any(table.column(i).null_count for i in range(n_channels)):
        return None  # empty fields or NaN spelled as text
    return table.drop_columns(["_pad"]) if pad else table
