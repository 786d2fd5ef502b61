"""Blender as an independent reader of our BVH files, in a subprocess (see blender_probe.py)."""
from __future__ import annotations

import json
import subprocess
import sys
from importlib.util import find_spec
from pathlib import Path

import numpy as np
import pytest

SCALE = 0.01  # cm in the file -> m in Blender
# Blender's default BVH axes (forward -Z, up Y) onto its Z-up world: (x, y, z) -> (x, -z, y).
AXES = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])
PROBE = Path(__file__).with_name("blender_probe.py")


def require_bpy() -> None:
    if find_spec("bpy") is None:
        pytest.skip("bpy (Blender as a Python module) is not installed")


def blender_positions(path: Path, names: list[str], frames: int) -> np.ndarray:
    """(frames, J, 3) joint head positions in Blender's world, in the file's units (Blender's axes)."""
    r = subprocess.run([sys.executable, str(PROBE), str(path), str(SCALE), str(frames), *names],
                       capture_output=True, text=True, timeout=300)
    line = next((l for l in r.stdout.splitlines() if l.startswith("POSITIONS ")), None)
    if r.returncode != 0 or line is None:
        raise AssertionError(f"Blender failed on {path}: {r.stdout[-2000:]}\n{r.stderr[-2000:]}")
    return np.array(json.loads(line[len("POSITIONS "):])) / SCALE
