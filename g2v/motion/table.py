"""Motion as columnar tables: one Parquet column per BVH channel, the skeleton as JSON beside it.

This is how ingest hands raw motion to later stages: readable with pandas or DuckDB
(`select "RightArm.Zrotation" from 'motion/Recording_001.parquet'`), and exact (float64, the file's values).
"""
from __future__ import annotations

import hashlib
import json
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from g2v.motion.bvh import Joint, Motion, Skeleton


def skeleton_to_dict(skeleton: Skeleton) -> dict:
    return {"joints": [
        {"name": j.name, "parent": j.parent, "offset": [float(v) for v in j.offset],
         "channels": list(j.channels),
         "end_site": None if j.end_site is None else [float(v) for v in j.end_site]}
        for j in skeleton.joints]}


def skeleton_from_dict(d: dict) -> Skeleton:
    return Skeleton([
        Joint(name=j["name"], parent=int(j["parent"]), offset=np.asarray(j["offset"], dtype=np.float64),
              channels=list(j["channels"]),
              end_site=None if j["end_site"] is None else np.asarray(j["end_site"], dtype=np.float64))
        for j in d["joints"]])


def skeleton_id(skeleton: Skeleton) -> str:
    text = json.dumps(skeleton_to_dict(skeleton), sort_keys=True)
    return hashlib.sha256(text.encode()).hexdigest()[:12]


def channel_names(skeleton: Skeleton) -> list[str]:
    return [f"{j.name}.{c}" for j in skeleton.joints for c in j.channels]


def write_motion_table(path: Path, motion: Motion) -> None:
    names = channel_names(motion.skeleton)
    # One transposed copy makes every column contiguous (a strided column costs Arrow a gather each).
    by_channel = np.ascontiguousarray(np.asarray(motion.values, dtype=np.float64).T)
    columns = [pa.array(by_channel[i]) for i in range(by_channel.shape[0])]
    table = pa.Table.from_arrays(columns, names=names)
    table = table.replace_schema_metadata({"frame_time": repr(float(motion.frame_time))})
    # No dictionary pages: float channels never repeat enough for one, and trying costs 5x the write.
    pq.write_table(table, path, compression="zstd", use_dictionary=False)


def read_motion_table(path: Path, skeleton: Skeleton) -> Motion:
    table = pq.read_table(path)
    expected = channel_names(skeleton)
    if table.column_names != expected:
        raise ValueError(f"{path}: channels do not match the skeleton")
    # Channel by channel into contiguous rows of a (channels, frames) array, returned transposed: the same
    # values as a (frames, channels) array, without a strided write per column.
    values = np.stack([table.column(i).to_numpy() for i in range(table.num_columns)], axis=0).T \
        if table.num_columns else np.zeros((table.num_rows, 0))
    frame_time = float(table.schema.metadata[b"frame_time"])
    return Motion(skeleton=skeleton, frame_time=frame_time, values=values)
