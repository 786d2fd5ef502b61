"""A BVH file's header: the HIERARCHY (the skeleton) and the Frames: / Frame Time: lines after MOTION.

The header is small, so it is parsed token by token; every malformation raises one InputError naming the file,
the line and what was expected.
"""
from __future__ import annotations

import math
import re

import numpy as np

from g2v.errors import InputError
from g2v.motion.bvh.source import Bytes
from g2v.motion.bvh.types import POSITION_CHANNELS, ROTATION_CHANNELS, Joint, Skeleton

_CANONICAL_CHANNEL = {c.lower(): c for c in POSITION_CHANNELS + ROTATION_CHANNELS}

# Real skeletons nest 10-30 joints deep (fingers included).
MAX_DEPTH = 256

# The line that ends the header; what follows it is Frames:, Frame Time: and the values.
MOTION_LINE = re.compile(rb"^[ \t]*MOTION[ \t]*\r?$", re.MULTILINE)


def _tokens(text: str):
    """(token, line number) for each whitespace-separated token; braces are tokens even when glued on."""
    for lineno, line in enumerate(text.split("\n"), start=1):
        for tok in line.replace("{", " { ").replace("}", " } ").split():
            yield tok, lineno


def parse_hierarchy(header: str, path: str, motion_found: bool) -> Skeleton:
    """The skeleton of the text before MOTION (`motion_found` False: the file has no MOTION line)."""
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


def _line_at(data: Bytes, start: int) -> tuple[str, int]:
    """The text of the line starting at byte `start` and the offset just past its newline."""
    end = data.find(b"\n", start)
    end = len(data) if end < 0 else end
    return data[start:end].decode("utf-8", errors="replace").strip(), min(end + 1, len(data))


def parse_motion_header(data: Bytes, after_motion: int, motion_line: int,
                        path: str) -> tuple[int, float, int, int]:
    """(frames, frame time, byte offset and line number of the first value row) from the lines after MOTION."""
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

