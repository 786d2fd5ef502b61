"""Content hashes of raw input files, with a stat cache so unchanged files are not read again.

The cache is keyed by (path, size, mtime, inode): touching a file makes it read again, but its content hash, and
so every key, stays the same; only a real content change reruns anything.
"""
from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path


class FileHasher:
    def __init__(self, cache_path: Path | None):
        self.cache_path = cache_path
        self.cache: dict[str, list] = {}
        self.dirty = False
        if cache_path is not None and cache_path.is_file():
            try:
                self.cache = json.loads(cache_path.read_text())
            except (OSError, ValueError):
                self.cache = {}

    def hash(self, path: Path) -> str:
        path = Path(path).resolve()
        st = path.stat()
        stamp = [st.st_size, st.st_mtime_ns, st.st_ino]
        entry = self.cache.get(str(path))
        if entry is not None and entry[:3] == stamp:
            return entry[3]
        h = hashlib.sha256()
        with open(path, "rb") as f:
            for block in iter(lambda: f.read(1 << 20), b""):
                h.update(block)
        digest = h.hexdigest()
        self.cache[str(path)] = stamp + [digest]
        self.dirty = True
        return digest

    def save(self) -> None:
        if not self.dirty or self.cache_path is None:
            return
        self.cache_path.parent.mkdir(parents=True, exist_ok=True)
        tmp = self.cache_path.with_suffix(f".{os.getpid()}.tmp")
        tmp.write_text(json.dumps(self.cache))
        os.replace(tmp, self.cache_path)
        self.dirty = False
