"""Minibatches of row indices: what training shuffles and inference walks in order.

Under models/ because inference (tokenising chunks, FGD features, translating windows) batches its rows too,
and must not import training code to do it.
"""
from __future__ import annotations

from typing import Iterator

import torch


def iterate_minibatches(n: int, batch_size: int, shuffle: bool,
                        generator: torch.Generator | None = None) -> Iterator[torch.Tensor]:
    """Yield int64 index tensors covering range(n) once, in batches of at most batch_size.

    The last batch may be smaller; nothing is dropped, so every sample counts in every epoch.
    """
    if batch_size <= 0:
        raise ValueError(f"batch_size must be positive, got {batch_size}")
    order = torch.randperm(n, generator=generator) if shuffle else torch.arange(n)
    for start in range(0, n, batch_size):
        yield order[start:start + batch_size]
