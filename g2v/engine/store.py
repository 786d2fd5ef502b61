"""The artifact store: `artifacts/<stage>/<key>/` directories, each finished by a manifest.json.

A stage writes into a temporary directory beside its final place and renames it when the manifest (written
last) is in. So a directory at the final path is complete by construction; `is_complete` still checks every
file the manifest lists, so a deleted or truncated file makes the stage run again. A per-key lock file
(fcntl.flock) serialises two processes that want the same artifact: the second waits, then finds it done.
"""
from __future__ import annotations

import contextlib
import fcntl
import json
import os
import shutil
import time
import uuid
from pathlib import Path
from typing import Iterator

MANIFEST = "manifest.json"
KEY_CHARS = 16


class Store:
    def __init__(self, root: str | Path):
        self.root = Path(root).resolve()

    # --- paths -------------------------------------------------------------------------------------------
    def path(self, stage: str, key: str) -> Path:
        return self.root / stage / key[:KEY_CHARS]

    def latest(self, stage: str) -> Path:
        return self.root / "latest" / stage

    @property
    def cache_dir(self) -> Path:
        return self.root / ".cache"

    # --- reading -------------------------------------------------------------------------------------------
    def manifest(self, stage: str, key: str) -> dict | None:
        return read_manifest(self.path(stage, key))

    def is_complete(self, stage: str, key: str) -> bool:
        return manifest_is_complete(self.path(stage, key), key)

    def latest_manifest(self, stage: str) -> dict | None:
        link = self.latest(stage)
        return read_manifest(link) if link.exists() else None

    def stored(self) -> Iterator[tuple[str, Path]]:
        if not self.root.is_dir():
            return
        for stage_dir in sorted(self.root.iterdir()):
            if stage_dir.name in ("latest",) or stage_dir.name.startswith(".") or not stage_dir.is_dir():
                continue
            for art in sorted(stage_dir.iterdir()):
                if art.is_dir() and not art.name.startswith("."):
                    yield stage_dir.name, art

    # --- writing -------------------------------------------------------------------------------------------
    @contextlib.contextmanager
    def lock(self, stage: str, key: str) -> Iterator[None]:
        locks = self.root / ".locks"
        locks.mkdir(parents=True, exist_ok=True)
        with open(locks / f"{stage}-{key[:KEY_CHARS]}.lock", "a+") as f:
            fcntl.flock(f, fcntl.LOCK_EX)
            try:
                yield
            finally:
                fcntl.flock(f, fcntl.LOCK_UN)

    def new_tmp(self, stage: str, key: str) -> Path:
        """A fresh temporary directory; leftovers of killed runs for this key go first (we hold its lock)."""
        parent = self.root / stage
        parent.mkdir(parents=True, exist_ok=True)
        prefix = f".tmp-{key[:KEY_CHARS]}-"
        for old in parent.glob(prefix + "*"):
            shutil.rmtree(old, ignore_errors=True)
        tmp = parent / f"{prefix}{os.getpid()}-{uuid.uuid4().hex[:8]}"
        tmp.mkdir()
        return tmp

    def commit(self, stage: str, key: str, tmp: Path, manifest: dict) -> Path:
        """Writes the manifest last, then moves the directory into place (replacing an incomplete one)."""
        _write_json(tmp / MANIFEST, manifest)
        final = self.path(stage, key)
        if final.exists():
            trash = final.parent / f".trash-{final.name}-{uuid.uuid4().hex[:8]}"
            os.rename(final, trash)
            shutil.rmtree(trash, ignore_errors=True)
        os.rename(tmp, final)
        _fsync_dir(final.parent)
        return final

    def set_latest(self, stage: str, key: str) -> None:
        link = self.latest(stage)
        link.parent.mkdir(parents=True, exist_ok=True)
        target = os.path.relpath(self.path(stage, key), link.parent)
        if link.is_symlink() and os.readlink(link) == target:
            return
        tmp = link.parent / f".{stage}.{uuid.uuid4().hex[:8]}"
        os.symlink(target, tmp)
        os.replace(tmp, link)

    def remove(self, path: Path) -> None:
        trash = path.parent / f".trash-{path.name}-{uuid.uuid4().hex[:8]}"
        os.rename(path, trash)
        shutil.rmtree(trash, ignore_errors=True)


def read_manifest(art: Path) -> dict | None:
    try:
        return json.loads((art / MANIFEST).read_text())
    except (OSError, ValueError):
        return None


def manifest_is_complete(art: Path, key: str | None = None) -> bool:
    m = read_manifest(art)
    if m is None or (key is not None and m.get("key") != key):
        return False
    for f in m.get("files", []):
        p = art / f["path"]
        try:
            if p.stat().st_size != f["size"]:
                return False
        except OSError:
            return False
    return True


def describe_files(art: Path) -> list[dict]:
    """Every file of an artifact with its size, and the row count of each Parquet table."""
    files = []
    for p in sorted(art.rglob("*")):
        if not p.is_file() or p.name == MANIFEST:
            continue
        entry = {"path": p.relative_to(art).as_posix(), "size": p.stat().st_size}
        if p.suffix == ".parquet":
            import pyarrow.parquet as pq
            entry["rows"] = pq.ParquetFile(p).metadata.num_rows
        files.append(entry)
    return files


def _write_json(path: Path, data: dict) -> None:
    with open(path, "w", encoding="utf-8") as f:
        json.dump(data, f, indent=2, sort_keys=False, default=str)
        f.write("\n")
        f.flush()
        os.fsync(f.fileno())


def _fsync_dir(path: Path) -> None:
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def now_iso() -> str:
    return time.strftime("%Y-%m-%dT%H:%M:%S%z")
