"""Parquet tables with a vector column (features, latents, poses) as a fixed-size list of float32.

Fixed-size lists keep one row per frame readable by pandas, pyarrow and DuckDB
(`select clip, frame, features[1] from 'frames.parquet'`) while loading back into one (N, D) array without a
Python loop.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq


def vector_array(x: np.ndarray) -> pa.FixedSizeListArray:
    x = np.ascontiguousarray(x, dtype=np.float32)
    return pa.FixedSizeListArray.from_arrays(pa.array(x.reshape(-1)), x.shape[1])


def write_vectors(path: Path, meta: pd.DataFrame, column: str, x: np.ndarray,
                  extra: dict[str, np.ndarray] | None = None) -> None:
    """meta's columns, then `column` holding x (N, D), then any `extra` vector columns of N rows each."""
    columns = {column: x, **(extra or {})}
    for name, v in columns.items():
        if len(meta) != len(v):
            raise ValueError(f"{path.name}: {len(meta)} rows of metadata but {len(v)} vectors in {name}")
    table = pa.Table.from_pandas(meta.reset_index(drop=True), preserve_index=False)
    for name, v in columns.items():
        table = table.append_column(name, vector_array(v))
    # Dictionary pages only for the metadata columns (clip, split: few values); float vectors never repeat.
    pq.write_table(table, path, compression="zstd", use_dictionary=list(meta.columns))


def read_vectors(path: Path, column: str, filters=None) -> tuple[pd.DataFrame, np.ndarray]:
    table = pq.read_table(path, filters=filters)
    others = [f.name for f in table.schema if f.name != column and pa.types.is_fixed_size_list(f.type)]
    col = table.column(column).combine_chunks()
    width = col.type.list_size
    x = col.values.to_numpy(zero_copy_only=False).reshape(-1, width) if len(col) else np.zeros((0, width),
                                                                                               np.float32)
    meta = table.drop([column] + others).to_pandas()
    x = x.astype(np.float32, copy=False)
    # Arrow's buffers are read-only; torch wants to own a writable array.
    return meta, x if x.flags.writeable else x.copy()


def clip_rows(meta: pd.DataFrame, split: str | None = None):
    """(clip, split, row positions) per clip, in clip order; frames keep their order within a clip."""
    for clip, rows in meta.groupby("clip", sort=True):
        s = str(rows["split"].iloc[0])
        if split is None or s == split:
            yield str(clip), s, rows.index.to_numpy()
