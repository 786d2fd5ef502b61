"""Writing a BVH file: the hierarchy from a Skeleton, then one row of channel values per frame."""
from __future__ import annotations

import math
import os
import tempfile
from pathlib import Path

import numpy as np

from g2v.motion.bvh.types import Skeleton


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
