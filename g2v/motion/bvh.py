"""BVH motion files: the skeleton (HIERARCHY) and per-frame channel values (MOTION), read and written.

Reading is built for corpus-size files (tens of MB): the small header is parsed token by token, the numeric
block in pieces by pyarrow's CSV reader, and every way the fast path can go wrong (odd whitespace, ragged
rows, wrong counts, NaN) sends the file to a careful line-by-line parse whose only job is to either read it
anyway or raise one `InputError` naming the file, the line and what was expected.

Conventions: a joint's translation is its OFFSET, except that position channels, where a joint has them,
replace the matching OFFSET components (the MotionBuilder and Blender reading). Angles are in degrees and
rotation channels compose in the order listed (see g2v.motion.rotations).
"""
from __future__ import annotations

import difflib
import math
import mmap
import os
import re
import tempfile
from collections import deque
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from g2v.errors import InputError
from g2v.motion.rotations import ORDERS, euler_to_matrix, matrix_to_euler, project_to_so3, unwrap_euler

POSITION_CHANNELS = ("Xposition", "Yposition", "Zposition")
ROTATION_CHANNELS = ("Xrotation", "Yrotation", "Zrotation")
_CANONICAL_CHANNEL = {c.lower(): c for c in POSITION_CHANNELS + ROTATION_CHANNELS}
_AXIS = {"X": 0, "Y": 1, "Z": 2}


@dataclass
class Joint:
    name: str
    parent: int  # index into Skeleton.joints, -1 for the root
    offset: np.ndarray  # (3,) translation from the parent, in the file's units
    channels: list[str] = field(default_factory=list)
    end_site: np.ndarray | None = None  # (3,) offset of the End Site child, if any


@dataclass
class Skeleton:
    """Joints in file order (depth-first, parents before children), which is also the channel order."""
    joints: list[Joint]

    # Nothing is cached: joints may be edited in place (mirroring, retargeting) and 100-odd joints are cheap.

    @property
    def names(self) -> list[str]:
        return [j.name for j in self.joints]


    @property
    def parents(self) -> np.ndarray:
        return np.array([j.parent for j in self.joints], dtype=int)

    @property
    def n_channels(self) -> int:
        return sum(len(j.channels) for j in self.joints)

    def index(self, name: str | int) -> int:
        if isinstance(name, (int, np.integer)):
            if not 0 <= name < len(self.joints):
                raise IndexError(f"joint index {name} out of range for {len(self.joints)} joints")
            return int(name)
        for i, j in enumerate(self.joints):
            if j.name == name:
                return i
        near = difflib.get_close_matches(name, self.names, n=3, cutoff=0.5)
        hint = f"; nearest: {', '.join(near)}" if near else ""
        raise KeyError(f"no joint named {name!r} in the skeleton ({len(self.joints)} joints){hint}")

    def channel_slice(self, j: int | str) -> slice:
        i = self.index(j)
        start = sum(len(k.channels) for k in self.joints[:i])
        return slice(start, start + len(self.joints[i].channels))

    def rotation_order(self, j: int | str) -> str:
        """Axis letters of the joint's rotation channels in file order, e.g. "ZXY"; "" if it has none."""
        return "".join(c[0] for c in self.joints[self.index(j)].channels if c in ROTATION_CHANNELS)

    def position_channels(self, j: int | str) -> str | None:
        """Axis letters of the joint's position channels in file order, e.g. "XYZ"; None if it has none."""
        axes = "".join(c[0] for c in self.joints[self.index(j)].channels if c in POSITION_CHANNELS)
        return axes or None

    def rotation_columns(self, j: int | str) -> np.ndarray:
        """Column indices (into a frame's values) of the joint's rotation channels, in file order."""
        sl = self.channel_slice(j)
        return np.array([sl.start + k for k, c in enumerate(self.joints[self.index(j)].channels)
                         if c in ROTATION_CHANNELS], dtype=int)

    def position_columns(self, j: int | str) -> tuple[np.ndarray, np.ndarray]:
        """(columns, axes): column indices of the joint's position channels and the axis (0-2) of each."""
        sl = self.channel_slice(j)
        chans = self.joints[self.index(j)].channels
        cols = [sl.start + k for k, c in enumerate(chans) if c in POSITION_CHANNELS]
        axes = [_AXIS[c[0]] for c in chans if c in POSITION_CHANNELS]
        return np.array(cols, dtype=int), np.array(axes, dtype=int)

    def local_translations(self, values: np.ndarray) -> np.ndarray:
        """(F, N, 3) per-frame translation of every joint from its parent: OFFSET, position channels applied."""
        values = np.asarray(values, dtype=np.float64)
        offsets = np.stack([j.offset for j in self.joints]).astype(np.float64)
        out = np.broadcast_to(offsets, (values.shape[0],) + offsets.shape).copy()
        for i in range(len(self.joints)):
            cols, axes = self.position_columns(i)
            if cols.size:
                out[:, i, axes] = values[:, cols]
        return out

    def local_rotations(self, values: np.ndarray, joints: list[str | int | None] | None = None) -> np.ndarray:
        """(F, J, 3, 3) local rotation of each joint from the rotation channels; identity where it has none.

        `joints` defaults to all, in file order; a None entry stands for a joint the skeleton lacks (a
        joint map's missing joint) and gets the identity too.
        """
        values = np.asarray(values, dtype=np.float64)
        idx = list(range(len(self.joints))) if joints is None else \
            [None if j is None else self.index(j) for j in joints]
        out = np.empty((values.shape[0], len(idx), 3, 3))
        for k, i in enumerate(idx):
            order = "" if i is None else self.rotation_order(i)
            if order in ORDERS:
                euler_to_matrix(values[:, self.rotation_columns(i)], order, out=out[:, k])
            elif not order:
                out[:, k] = np.eye(3)
            else:
                # One, two or repeated-axis rotation channels: compose elementary rotations in file order.
                R = np.broadcast_to(np.eye(3), (values.shape[0], 3, 3)).copy()
                for axis, col in zip(order, self.rotation_columns(i)):
                    R = R @ _axis_rotation(values[:, col], axis)
                out[:, k] = R
        return out

    def check_depth_first(self) -> None:
        """Raise ValueError unless the joint list is the depth-first order a BVH file writes."""
        children: list[list[int]] = [[] for _ in self.joints]
        roots = []
        for i, j in enumerate(self.joints):
            if j.parent < 0:
                roots.append(i)
            elif j.parent >= i:
                raise ValueError(f"joint {j.name!r} comes before its parent (index {j.parent})")
            else:
                children[j.parent].append(i)
        order: list[int] = []
        stack = list(reversed(roots))
        while stack:
            i = stack.pop()
            order.append(i)
            stack.extend(reversed(children[i]))
        if order != list(range(len(self.joints))):
            raise ValueError("joints are not in depth-first order (each joint's subtree must follow it)")


def _axis_rotation(deg: np.ndarray, axis: str) -> np.ndarray:
    """(F,) degrees about one axis -> (F, 3, 3)."""
    angles = np.zeros(deg.shape + (3,))
    angles[..., 0] = deg
    others = "".join(a for a in "XYZ" if a != axis)
    return euler_to_matrix(angles, axis + others)


@dataclass
class Motion:
    skeleton: Skeleton
    frame_time: float
    values: np.ndarray  # (F, C) float64, channels in file order

    @property
    def fps(self) -> float:
        return 1.0 / self.frame_time

    @property
    def n_frames(self) -> int:
        return int(self.values.shape[0])

    @property
    def duration(self) -> float:
        return self.n_frames * self.frame_time

    def rotations(self, joints: list[str | None] | None = None) -> np.ndarray:
        """(F, J, 3, 3) local rotations of `joints` (default: all, in file order; None entries: identity)."""
        return self.skeleton.local_rotations(self.values, joints)

    def root_positions(self) -> np.ndarray:
        """(F, 3) the root's translation per frame: its OFFSET with its position channels applied."""
        roots = [i for i, j in enumerate(self.skeleton.joints) if j.parent < 0]
        root = roots[0]
        offset = self.skeleton.joints[root].offset.astype(np.float64)
        out = np.broadcast_to(offset, (self.n_frames, 3)).copy()
        cols, axes = self.skeleton.position_columns(root)
        if cols.size:
            out[:, axes] = self.values[:, cols]
        return out


# ----------------------------------------------------------------------------------------------------------
# Reading

def read_bvh(path: str | Path) -> Motion:
    """Read a BVH file; any malformation raises one InputError naming the file and line."""
    path = Path(path)
    try:
        data = _file_bytes(path)
    except OSError as e:
        raise InputError(path, f"cannot read BVH file: {e.strerror or e}") from None
    return _parse_bvh_bytes(data, str(path))


# The parsers take either: both have find, slicing to bytes, len, and the buffer protocol.
_Bytes = bytes | mmap.mmap


def _file_bytes(path: Path) -> _Bytes:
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


def parse_bvh_text(text: str, path: str = "<string>") -> Motion:
    """Parse BVH content already in memory (errors name `path`)."""
    return _parse_bvh_bytes(text.encode("utf-8"), path)


# Real skeletons nest 10-30 joints deep (fingers included).
MAX_DEPTH = 256

_MOTION_LINE = re.compile(rb"^[ \t]*MOTION[ \t]*\r?$", re.MULTILINE)


def _parse_bvh_bytes(data: _Bytes, path: str) -> Motion:
    m = _MOTION_LINE.search(data)
    header_end = m.start() if m else len(data)
    header = data[:header_end].decode("utf-8", errors="replace")
    skeleton = _parse_hierarchy(header, path, motion_found=m is not None)
    assert m is not None  # _parse_hierarchy raised otherwise
    motion_line = data[:header_end].count(b"\n") + 1
    n_frames, frame_time, block_start, block_line = _parse_motion_header(data, m.end(), motion_line, path)
    values = _parse_values(data, block_start, block_line, n_frames, skeleton.n_channels, path)
    return Motion(skeleton=skeleton, frame_time=frame_time, values=values)


def _tokens(text: str):
    """(token, line number) for each whitespace-separated token; braces are tokens even when glued on."""
    for lineno, line in enumerate(text.split("\n"), start=1):
        for tok in line.replace("{", " { ").replace("}", " } ").split():
            yield tok, lineno


def _parse_hierarchy(header: str, path: str, motion_found: bool) -> Skeleton:
    toks = list(_tokens(header))
    last_line = header.count("\n") + 1
    pos = 0

    def peek() -> tuple[str | None, int]:
        return toks[pos] if pos < len(toks) else (None, last_line)

    def take(what: str) -> tuple[str, int]:
        nonlocal pos
        tok, line = peek()
        if tok is None:
            if not motion_found:
                raise InputError(path, f"file ended while expecting {what}; no MOTION section found", line=line)
            raise InputError(path, f"expected {what} before MOTION", line=line)
        pos += 1
        return tok, line

    def expect(word: str, context: str) -> int:
        tok, line = take(f"'{word}' {context}")
        if tok != word:
            raise InputError(path, f"expected '{word}' {context}, found {tok!r}", line=line)
        return line

    def numbers(count: int, what: str, line: int) -> np.ndarray:
        vals = []
        for k in range(count):
            tok, tline = peek()
            if tok is None or tline != line:
                raise InputError(path, f"{what} needs {count} numbers, found {k}", line=line)
            try:
                v = float(tok)
            except ValueError:
                raise InputError(path, f"{what} value {k + 1} is {tok!r}, expected a number", line=line) from None
            if not math.isfinite(v):
                raise InputError(path, f"{what} value {k + 1} is {tok!r}, expected a finite number", line=line)
            vals.append(v)
            take(what)
        tok, tline = peek()
        if tok is not None and tline == line and tok not in ("{", "}"):
            raise InputError(path, f"{what} has more than {count} values (extra {tok!r})", line=line)
        return np.array(vals, dtype=np.float64)

    joints: list[Joint] = []

    def parse_joint(parent: int, keyword_line: int, depth: int = 1) -> None:
        if depth > MAX_DEPTH:
            # Recursion is one Python frame per level: refuse before the interpreter's stack runs out.
            raise InputError(path, f"joints nested more than {MAX_DEPTH} levels deep", line=keyword_line)
        name, line = take("a joint name")
        if name in ("{", "}"):
            raise InputError(path, f"expected a joint name, found {name!r}", line=line)
        open_line = expect("{", f"after joint {name!r}")
        tok, line = take(f"OFFSET for joint {name!r}")
        if tok != "OFFSET":
            raise InputError(path, f"expected OFFSET for joint {name!r}, found {tok!r}", line=line)
        offset = numbers(3, "OFFSET", line)
        channels: list[str] = []
        tok, line = peek()
        if tok == "CHANNELS":
            take("CHANNELS")
            n_tok, _ = take("the channel count")
            try:
                n = int(n_tok)
            except ValueError:
                raise InputError(path, f"CHANNELS count is {n_tok!r}, expected an integer", line=line) from None
            if not 0 <= n <= 6:
                raise InputError(path, f"CHANNELS count is {n}, expected 0 to 6", line=line)
            for k in range(n):
                ch, cline = peek()
                if ch is None or cline != line:
                    raise InputError(path, f"CHANNELS says {n} channels, found {k}", line=line)
                take("a channel name")
                canon = _CANONICAL_CHANNEL.get(ch.lower())
                if canon is None:
                    raise InputError(path, f"unknown channel name {ch!r} for joint {name!r}; expected one of "
                                     f"{', '.join(POSITION_CHANNELS + ROTATION_CHANNELS)}", line=line)
                if canon in channels:
                    raise InputError(path, f"channel {canon} listed twice for joint {name!r}", line=line)
                channels.append(canon)
            extra, eline = peek()
            if extra is not None and eline == line and extra not in ("{", "}"):
                raise InputError(path, f"CHANNELS says {n} channels but the line has more ({extra!r})",
                                 line=line)
        index = len(joints)
        joints.append(Joint(name=name, parent=parent, offset=offset, channels=channels))
        while True:
            tok, line = peek()
            if tok is None:
                raise InputError(path, f"unbalanced braces: '{{' of joint {name!r} (line {open_line}) "
                                 f"is never closed", line=line)
            if tok == "}":
                take("}")
                return
            if tok == "JOINT":
                take("JOINT")
                parse_joint(index, line, depth + 1)
            elif tok == "End":
                take("End")
                site, sline = take("'Site' after 'End'")
                if site != "Site":
                    raise InputError(path, f"expected 'Site' after 'End', found {site!r}", line=sline)
                expect("{", "after End Site")
                otok, oline = take("OFFSET in End Site")
                if otok != "OFFSET":
                    raise InputError(path, f"expected OFFSET in End Site of {name!r}, found {otok!r}", line=oline)
                end = numbers(3, "OFFSET", oline)
                cl_tok, cl_line = take("'}' closing End Site")
                if cl_tok != "}":
                    raise InputError(path, f"expected '}}' closing End Site of {name!r}, found {cl_tok!r}",
                                     line=cl_line)
                joints[index].end_site = end
            else:
                raise InputError(path, f"expected JOINT, End Site or '}}' inside joint {name!r}, found {tok!r}",
                                 line=line)

    tok, line = take("HIERARCHY")
    if tok != "HIERARCHY":
        raise InputError(path, f"expected HIERARCHY at the start of a BVH file, found {tok!r}", line=line)
    while True:
        tok, line = peek()
        if tok == "ROOT":
            take("ROOT")
            parse_joint(-1, line)
            continue
        if tok is None:
            break
        if tok == "}":
            raise InputError(path, "unbalanced braces: '}' with no open joint", line=line)
        raise InputError(path, f"expected ROOT or MOTION, found {tok!r}", line=line)
    if not joints:
        raise InputError(path, "expected ROOT after HIERARCHY", line=line)
    if not motion_found:
        raise InputError(path, "no MOTION section after the hierarchy", line=last_line)
    return Skeleton(joints)


def _line_at(data: _Bytes, start: int) -> tuple[str, int]:
    """The text of the line starting at byte `start` and the offset just past its newline."""
    end = data.find(b"\n", start)
    end = len(data) if end < 0 else end
    return data[start:end].decode("utf-8", errors="replace").strip(), min(end + 1, len(data))


def _parse_motion_header(data: _Bytes, after_motion: int, motion_line: int,
                         path: str) -> tuple[int, float, int, int]:
    pos = data.find(b"\n", after_motion)
    pos = len(data) if pos < 0 else pos + 1
    if pos >= len(data):
        raise InputError(path, "file ends after MOTION; expected 'Frames: <count>'", line=motion_line)
    line = motion_line + 1
    text, pos2 = _line_at(data, pos)
    while text == "" and pos2 < len(data):  # blank lines between MOTION and Frames:
        pos, line = pos2, line + 1
        text, pos2 = _line_at(data, pos)
    m = re.fullmatch(r"Frames:\s*(\S+)", text)
    if not m:
        raise InputError(path, f"expected 'Frames: <count>' after MOTION, found {text[:40]!r}", line=line)
    try:
        n_frames = int(m.group(1))
    except ValueError:
        raise InputError(path, f"Frames: {m.group(1)!r} is not a whole number", line=line) from None
    if n_frames < 0:
        raise InputError(path, f"Frames: {n_frames} is negative", line=line)
    if pos2 >= len(data):
        raise InputError(path, "file ends after 'Frames:'; expected 'Frame Time: <seconds>'", line=line)
    pos, line = pos2, line + 1
    text, pos2 = _line_at(data, pos)
    m = re.fullmatch(r"Frame\s+Time:\s*(\S+)", text)
    if not m:
        raise InputError(path, f"expected 'Frame Time: <seconds>' after Frames:, found {text[:40]!r}", line=line)
    try:
        frame_time = float(m.group(1))
    except ValueError:
        raise InputError(path, f"Frame Time: {m.group(1)!r} is not a number", line=line) from None
    if not (math.isfinite(frame_time) and frame_time > 0):
        raise InputError(path, f"Frame Time: {m.group(1)!r}, expected a positive number of seconds", line=line)
    return n_frames, frame_time, pos2, line + 1


# Pieces of about this many bytes are parsed at a time: memory stays near the file plus the values array.
_PIECE_BYTES = 4 << 20
# Pieces parsed concurrently. pyarrow releases the GIL; its own thread pool is left off because it can
# abort the interpreter at exit ("terminate called without an active exception", apache/arrow#34314).
_WORKERS = 2


def _room_for_rows(data: _Bytes, start: int, n_channels: int) -> int:
    """The most rows the rest of the file could hold: a row of C values takes at least 2C bytes (one digit
    and one separator or newline each), so no more than that is ever allocated, whatever Frames: says."""
    if n_channels == 0:
        return 0
    return (len(data) - start + 1) // (2 * n_channels)


def _parse_values(data: _Bytes, start: int, first_line: int, n_frames: int, n_channels: int,
                  path: str) -> np.ndarray:
    if n_frames <= _room_for_rows(data, start, n_channels):
        values = _parse_values_fast(data, start, n_frames, n_channels)
        if values is not None:
            return values
    return _parse_values_careful(data, start, first_line, n_frames, n_channels, path)


def _normalise_whitespace(piece: bytes) -> bytes:
    """Single spaces between values, "\\n" between rows, none at either end of a row."""
    piece = piece.replace(b"\r\n", b"\n").replace(b"\r", b"\n").replace(b"\t", b" ")
    while b"  " in piece:
        piece = piece.replace(b"  ", b" ")
    piece = piece.replace(b"\n ", b"\n").replace(b" \n", b"\n")
    return piece.strip(b" ")


def _piece_bounds(data: _Bytes, start: int) -> list[tuple[int, int]]:
    bounds = []
    pos = start
    while pos < len(data):
        end = data.find(b"\n", min(pos + _PIECE_BYTES, len(data)))
        end = len(data) if end < 0 else end + 1
        bounds.append((pos, end))
        pos = end
    return bounds


def _parse_piece(data: _Bytes, pos: int, end: int, n_channels: int) -> np.ndarray | None:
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


def _parse_values_fast(data: _Bytes, start: int, n_frames: int, n_channels: int) -> np.ndarray | None:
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
    with ThreadPoolExecutor(max_workers=_WORKERS) as pool:
        pending: deque = deque()
        for k in range(len(bounds)):
            # A short window of pieces in flight keeps memory bounded.
            while len(pending) < _WORKERS + 1 and k + len(pending) < len(bounds):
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


def _parse_values_careful(data: _Bytes, start: int, first_line: int, n_frames: int, n_channels: int,
                          path: str) -> np.ndarray:
    """Line by line: returns the values if the block is valid after all, else raises the first problem.

    Lines are taken one at a time from the bytes, so memory stays at the values array however bad the file.
    """
    out = np.empty((min(n_frames, _room_for_rows(data, start, n_channels)), n_channels), dtype=np.float64)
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


# ----------------------------------------------------------------------------------------------------------
# Writing

def _fmt_offset(v: float) -> str:
    # Shortest text that reads back as the same float, never in exponent form.
    return np.format_float_positional(float(v) + 0.0, unique=True, trim="-")


def _header_lines(skeleton: Skeleton) -> list[str]:
    skeleton.check_depth_first()
    lines = ["HIERARCHY"]
    depth_of: list[int] = []
    open_stack: list[int] = []  # joint indices whose '{' is still open

    def close_to(depth: int) -> None:
        while len(open_stack) > depth:
            open_stack.pop()
            lines.append("\t" * len(open_stack) + "}")

    for i, j in enumerate(skeleton.joints):
        depth = 0 if j.parent < 0 else depth_of[j.parent] + 1
        depth_of.append(depth)
        close_to(depth)
        ind = "\t" * depth
        lines.append(f"{ind}{'ROOT' if j.parent < 0 else 'JOINT'} {j.name}")
        lines.append(f"{ind}{{")
        lines.append(f"{ind}\tOFFSET " + " ".join(_fmt_offset(v) for v in j.offset))
        lines.append(f"{ind}\tCHANNELS {len(j.channels)}" + "".join(f" {c}" for c in j.channels))
        if j.end_site is not None:
            lines += [f"{ind}\tEnd Site", f"{ind}\t{{",
                      f"{ind}\t\tOFFSET " + " ".join(_fmt_offset(v) for v in j.end_site), f"{ind}\t}}"]
        open_stack.append(i)
    close_to(0)
    return lines


def _umask() -> int:
    """The process's umask, read without changing it (os.umask sets it, even for a moment, for every
    thread); where /proc cannot tell, the set-and-restore fallback."""
    try:
        with open("/proc/self/status") as f:
            for line in f:
                if line.startswith("Umask:"):
                    return int(line.split()[1], 8)
    except (OSError, ValueError, IndexError):
        pass
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def write_bvh(path: str | Path, skeleton: Skeleton, frame_time: float, values: np.ndarray) -> None:
    """Write a BVH file atomically (a temporary file beside it, then rename); values (F, C) in file order."""
    path = Path(path)
    values = np.asarray(values, dtype=np.float64)
    if values.ndim != 2 or values.shape[1] != skeleton.n_channels:
        raise ValueError(f"values must be (frames, {skeleton.n_channels}), got {values.shape}")
    if not np.isfinite(values).all():
        bad = np.argwhere(~np.isfinite(values))[0]
        raise ValueError(f"values are not finite (first at frame {bad[0]}, channel {bad[1]})")
    if not (math.isfinite(frame_time) and frame_time > 0):
        raise ValueError(f"frame_time must be a positive number of seconds, got {frame_time}")
    head = "\n".join(_header_lines(skeleton)
                     + ["MOTION", f"Frames: {values.shape[0]}", f"Frame Time: {float(frame_time)!r}"]) + "\n"
    row_fmt = " ".join(["%.6f"] * values.shape[1]) + "\n"
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        # mkstemp makes the file 0600 whatever the umask; the BVH is an ordinary output file.
        os.fchmod(fd, 0o666 & ~_umask())
        with os.fdopen(fd, "w", encoding="utf-8", newline="\n") as f:
            f.write(head)
            rows = values.tolist()
            for k in range(0, len(rows), 1024):
                f.write("".join(row_fmt % tuple(r) for r in rows[k:k + 1024]))
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def values_from_rotations(skeleton: Skeleton, rotations: dict[str, np.ndarray], base: np.ndarray,
                          root_positions: np.ndarray | None = None) -> np.ndarray:
    """Channel values (F, C) whose rotation channels hold `rotations` (name -> (F, 3, 3) local matrices).

    Joints not in `rotations` keep `base` ((C,) rest or reference pose, or (F, C)). Matrices are projected
    onto SO(3), turned into Euler angles in each joint's own order and unwrapped over time so that players
    show no flips. `root_positions` (F, 3), if given, fill the root's position channels.
    """
    base = np.asarray(base, dtype=np.float64)
    if rotations:
        n_frames = np.shape(next(iter(rotations.values())))[0]
    elif root_positions is not None:
        n_frames = np.shape(root_positions)[0]
    elif base.ndim == 2:
        n_frames = base.shape[0]
    else:
        raise ValueError("cannot tell the frame count: give rotations, root_positions or a (F, C) base")
    C = skeleton.n_channels
    if base.shape not in ((C,), (n_frames, C)):
        raise ValueError(f"base must be ({C},) or ({n_frames}, {C}), got {base.shape}")
    out = np.broadcast_to(base, (n_frames, C)).copy()
    for name, R in rotations.items():
        R = np.asarray(R, dtype=np.float64)
        if R.shape != (n_frames, 3, 3):
            raise ValueError(f"rotations[{name!r}] must be ({n_frames}, 3, 3), got {R.shape}")
        order = skeleton.rotation_order(name)
        if order not in ORDERS:
            raise ValueError(f"joint {name!r} has rotation channels {order!r}; need three distinct axes")
        angles = unwrap_euler(matrix_to_euler(project_to_so3(R), order), order)
        out[:, skeleton.rotation_columns(name)] = angles
    if root_positions is not None:
        root_positions = np.asarray(root_positions, dtype=np.float64)
        if root_positions.shape != (n_frames, 3):
            raise ValueError(f"root_positions must be ({n_frames}, 3), got {root_positions.shape}")
        root = next(i for i, j in enumerate(skeleton.joints) if j.parent < 0)
        cols, axes = skeleton.position_columns(root)
        if cols.size == 0:
            raise ValueError(f"root joint {skeleton.joints[root].name!r} has no position channels")
        out[:, cols] = root_positions[:, axes]
    return out
