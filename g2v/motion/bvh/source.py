"""The bytes a BVH parse reads, and the most motion rows they can hold."""
from __future__ import annotations

import mmap
from pathlib import Path

# The parsers take either: both have find, slicing to bytes, len, and the buffer protocol.
Bytes = bytes | mmap.mmap


def file_bytes(path: Path) -> Bytes:
    """The file's contents, memory-mapped where the OS allows, else read.

    Mapping skips copying the whole file into a fresh buffer first (about a tenth of the parse time for
    a corpus file); the pages are the page cache's. A file truncated by another process while it is
    being parsed would fault (SIGBUS) rather than raise: corpus files are not written while ingested.
    """
    with open(path, "rb") as f:
        try:
            return mmap.mmap(f.fileno(), 0, access=mmap.ACCESS_READ)
        except (ValueError, OSError):  # empty files, pipes and other unmappable files
            return f.read()


def room_for_rows(data: Bytes, start: int, n_channels: int) -> int:
    """The most rows the rest of the file could hold: a row of C values takes at least 2C bytes (one digit
    and one separator or newline each), so no more than that is ever allocated, whatever Frames: says."""
    if n_channels == 0:
        return 0
    return (len(data) - start + 1) // (2 * n_channels)
