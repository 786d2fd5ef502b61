"""Feature standardisation, fitted on the training split and undone before writing motion.

- "paper": mean 0 and max |x| = 1 per dimension (the paper, section IV.A), the scale floored at 0.01 like the
  released code's std, so a dimension that hardly moves in training does not blow up on other clips.
- "released": (x - mean) / max(std, 0.01) (the released code).
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from g2v.errors import ParamError

METHODS = ("paper", "released")


@dataclass
class Standardiser:
    method: str
    mean: np.ndarray   # (D,)
    scale: np.ndarray  # (D,)

    @classmethod
    def fit(cls, x: np.ndarray, method: str) -> "Standardiser":
        if method not in METHODS:
            raise ParamError(f"preprocess.normalisation: expected one of {METHODS}, got '{method}'")
        mean = x.mean(axis=0)
        if method == "paper":
            scale = np.maximum(np.abs(x - mean).max(axis=0), 0.01)
        else:
            scale = np.maximum(x.std(axis=0), 0.01)
        return cls(method, mean.astype(np.float64), scale.astype(np.float64))

    def apply(self, x: np.ndarray) -> np.ndarray:
        return ((x - self.mean) / self.scale).astype(np.float32)

    def invert(self, z: np.ndarray) -> np.ndarray:
        return z.astype(np.float64) * self.scale + self.mean

    def save(self, path: Path) -> None:
        np.savez(path, method=np.array(self.method), mean=self.mean, scale=self.scale)

    @classmethod
    def load(cls, path: Path) -> "Standardiser":
        with np.load(path, allow_pickle=False) as z:
            return cls(str(z["method"]), z["mean"], z["scale"])
