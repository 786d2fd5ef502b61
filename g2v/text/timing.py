"""Words of one clip on the clock: which words overlap a time span (a chunk, a window)."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd

MIRROR_SUFFIX = "~mirror"


def source_clip(clip: str) -> str:
    """A mirrored copy speaks the words of the clip it was mirrored from."""
    return clip[: -len(MIRROR_SUFFIX)] if clip.endswith(MIRROR_SUFFIX) else clip


@dataclass
class ClipWords:
    words: list[str]
    starts: np.ndarray
    ends: np.ndarray

    @classmethod
    def from_table(cls, rows: pd.DataFrame) -> "ClipWords":
        rows = rows.sort_values("start", kind="stable")
        return cls(rows["norm"].astype(str).tolist(), rows["start"].to_numpy(float), rows["end"].to_numpy(float))

    @classmethod
    def empty(cls) -> "ClipWords":
        return cls([], np.zeros(0), np.zeros(0))

    def overlapping(self, t0: float, t1: float) -> tuple[list[str], list[float], list[float]]:
        """Words whose [start, end) overlaps [t0, t1), as the released code aligns them."""
        idx = np.nonzero((self.starts < t1) & (self.ends > t0))[0]
        return ([self.words[i] for i in idx], [float(self.starts[i]) for i in idx],
                [float(self.ends[i]) for i in idx])
