"""Content hashes of an artifact's files, and the check that the files still hold what the manifest says.

The manifest records every file's size and sha256 when the artifact is committed. `check_artifact` compares
each file with it; to keep a fully cached run cheap, a file is re-read only when its stat (size, mtime,
ctime, inode) differs from the one it had when it was last found intact. Any write to a file moves its ctime,
and no user tool can set a ctime back, so a file damaged in place is always re-read, whatever its size or
mtime. The stamps live per artifact in the store's .cache/verified/, never inside the artifact.
"""
from __future__ import annotations

import hashlib
import json
import os
from dataclasses import dataclass, field
from pathlib import Path

MANIFEST = "manifest.json"
HASH = "sha256"


def file_digest(path: Path) -> str:
    with open(path, "rb") as f:
        return hashlib.file_digest(f, HASH).hexdigest()


def _stamp(st: os.stat_result) -> list[int]:
    return [st.st_size, st.st_mtime_ns, st.st_ctime_ns, st.st_ino]


def load_manifest(art: Path) -> tuple[dict | None, str | None]:
    """(manifest, None), (None, None) when there is none, or (None, what is wrong with it)."""
    path = art / MANIFEST
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        return None, None
    except (OSError, UnicodeDecodeError) as e:
        return None, f"{path}: {getattr(e, 'strerror', None) or e}"
    try:
        data = json.loads(text)
    except ValueError as e:
        return None, f"{path}: not valid JSON ({e})"
    if not isinstance(data, dict) or not isinstance(data.get("files", []), list):
        return None, f"{path}: not a manifest (expected an object with a list of files)"
    return data, None


def describe_files(art: Path, linked: dict[str, dict] | None = None) -> list[dict]:
    """Every file of an artifact with its size and sha256, and the row count of each Parquet table.

    `linked`: relative path -> the entry of a file this one is a hard link of (with its "ino" and "dev"),
    from a manifest whose files were just checked; such a file's hash is taken from it, not read again."""
    files = []
    linked = linked or {}
    for p in sorted(art.rglob("*")):
        if not p.is_file() or p.name == MANIFEST:
            continue
        rel = p.relative_to(art).as_posix()
        st = p.stat()
        known = linked.get(rel)
        if known is not None and (known["ino"], known["dev"], known["size"]) == (st.st_ino, st.st_dev, st.st_size):
            files.append({k: known[k] for k in ("size", HASH, "rows") if k in known} | {"path": rel})
            continue
        entry = {"path": rel, "size": st.st_size, HASH: file_digest(p)}
        if p.suffix == ".parquet":
            import pyarrow.parquet as pq
            entry["rows"] = pq.ParquetFile(p).metadata.num_rows
        files.append(entry)
    return files


@dataclass
class Verdict:
    """What a check found. state: ok | missing (no artifact) | unreadable (its manifest) | incomplete (files
    gone or resized) | damaged (a file's content differs from its hash)."""
    state: str
    problems: list[str] = field(default_factory=list)
    files: int = 0
    bytes: int = 0
    unhashed: int = 0          # files listed by an older manifest without a hash: only their size is checked

    @property
    def ok(self) -> bool:
        return self.state == "ok"

    @property
    def reason(self) -> str:
        if self.state == "missing":
            return "artifact missing"
        if self.state == "unreadable":
            return f"manifest unreadable: {self.problems[0]}"
        if self.state == "incomplete":
            return "artifact incomplete (deleted or truncated files): " + _some(self.problems)
        if self.state == "damaged":
            return "content changed: " + _some(self.problems)
        return "ok"


def _some(items: list[str], n: int = 4) -> str:
    return ", ".join(items[:n]) + (f" and {len(items) - n} more" if len(items) > n else "")


def _read_stamps(cache_file: Path | None) -> dict:
    if cache_file is None:
        return {}
    try:
        data = json.loads(cache_file.read_text())
    except (OSError, ValueError):
        return {}
    return data if isinstance(data, dict) else {}


def _write_stamps(cache_file: Path, stamps: dict) -> None:
    cache_file.parent.mkdir(parents=True, exist_ok=True)
    tmp = cache_file.with_name(f".{cache_file.name}.{os.getpid()}.tmp")
    tmp.write_text(json.dumps(stamps))
    os.replace(tmp, cache_file)


def check_artifact(art: Path, key: str | None, cache_file: Path | None, full: bool = False) -> Verdict:
    """Whether `art` is a finished artifact (of `key`, if given) whose files match its manifest.

    full=True re-reads every file whatever the stat cache says (`g2v verify`). Stamps of files found intact
    are written back to `cache_file` (None: nothing is written, as for a folder that is not yet a store).
    """
    manifest, problem = load_manifest(art)
    if manifest is None:
        if problem is None:
            return Verdict("missing")
        return Verdict("unreadable", [problem])
    if key is not None and manifest.get("key") != key:
        return Verdict("incomplete", [f"manifest is for key {str(manifest.get('key'))[:8]}"])
    stamps = {} if full else _read_stamps(cache_file)
    fresh: dict[str, list] = {}
    verdict = Verdict("ok")
    incomplete, damaged = [], []
    for f in manifest.get("files", []):
        rel = f.get("path", "?")
        try:
            st = (art / rel).stat()
        except OSError:
            incomplete.append(f"{rel} missing")
            continue
        verdict.files += 1
        verdict.bytes += st.st_size
        if st.st_size != f.get("size"):
            incomplete.append(f"{rel} is {st.st_size} bytes, the manifest says {f.get('size')}")
            continue
        want = f.get(HASH)
        if want is None:
            verdict.unhashed += 1
            continue
        stamp = _stamp(st)
        known = stamps.get(rel)
        if known == stamp + [want]:
            fresh[rel] = known
            continue
        try:
            got = file_digest(art / rel)
        except OSError as e:
            incomplete.append(f"{rel} unreadable ({e.strerror})")
            continue
        if got != want:
            damaged.append(rel)
        else:
            fresh[rel] = stamp + [want]
    if incomplete:
        verdict.state, verdict.problems = "incomplete", incomplete + damaged
    elif damaged:
        verdict.state, verdict.problems = "damaged", damaged
    if cache_file is not None and fresh != stamps:
        try:
            _write_stamps(cache_file, fresh)
        except OSError:
            pass  # a read-only store is still checked, only not remembered
    return verdict


def remember(art: Path, files: list[dict], cache_file: Path) -> None:
    """Records the stamps of files just written and hashed (at commit), so the next check reads none."""
    stamps = {}
    for f in files:
        try:
            stamps[f["path"]] = _stamp((art / f["path"]).stat()) + [f[HASH]]
        except (OSError, KeyError):
            continue
    _write_stamps(cache_file, stamps)
