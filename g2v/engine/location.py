"""Where a store is: `--store` (or G2V_STORE) as a plain path, a file:// URL, or any other fsspec URL.

Plain paths and file:// URLs open the local store (g2v/engine/store.py), unchanged and the fast path; every
other URL (s3://bucket/prefix, ...) opens the store on object storage (g2v/engine/remote.py), whose client
reads endpoint and credentials the way it always does (for S3: AWS_* variables, ~/.aws/config and
credentials, AWS_ENDPOINT_URL for MinIO or another endpoint), with `runtime.storage_options` passed on top.
"""
from __future__ import annotations

from pathlib import Path
from typing import Any


def is_remote(location: str | Path) -> bool:
    text = str(location)
    return "://" in text and not text.startswith("file://")


def local_root(location: str | Path) -> Path:
    text = str(location)
    return Path(text[len("file://"):]) if text.startswith("file://") else Path(text)


def open_store(location: str | Path, runtime: dict[str, Any] | None = None, read_only: bool = False):
    """A Store (local) or RemoteStore for `location`; `runtime` is the params' runtime section. `read_only`
    (remote only; `g2v serve` has its own local read-only store): every write to the bucket is refused."""
    runtime = runtime or {}
    if not is_remote(location):
        from g2v.engine.store import Store
        return Store(local_root(location))
    from g2v.engine.remote import RemoteStore
    return RemoteStore(str(location), storage_options=runtime.get("storage_options") or {},
                       lease_seconds=runtime.get("lease_seconds"), read_only=read_only)
