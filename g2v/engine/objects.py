"""A store's objects on an fsspec filesystem (S3 through s3fs, or any other): list, read, write, create-only.

Object stores have no rename, so a remote artifact cannot be finished by moving a directory into place as a
local one is. What they do have (S3 since 2024, MinIO, Cloudflare R2, moto) is a conditional put: `If-None-Match:
*` writes an object only if the key is absent. Manifests, lease objects and the store marker are written that
way, and `probe_create_only` checks at start that the backend really refuses a second create: one that quietly
overwrote would let two writers both think they finished the same artifact.

Paths given to and returned by this module are relative to the store's root ("dae/0123456789abcdef/model.pt").
"""
from __future__ import annotations

import uuid
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from g2v.errors import ParamError


class BackendError(ParamError):
    """The filesystem behind --store cannot give the guarantees a store needs."""


@dataclass(frozen=True)
class ObjectStat:
    size: int
    tag: str         # changes whenever the object's bytes may have: the S3 ETag, else size and mtime

    def as_list(self) -> list:
        return [self.size, self.tag]


def _tag(info: dict) -> str:
    etag = info.get("ETag") or info.get("etag")
    if etag:
        return str(etag).strip('"')
    # Filesystems without ETags: a write moves the mtime (or the created time where that is all there is).
    return f"{info.get('size')}:{info.get('mtime') or info.get('LastModified') or info.get('created')}"


class Objects:
    """The objects under one URL's root, through fsspec."""

    def __init__(self, url: str, storage_options: dict[str, Any] | None = None):
        import fsspec

        self.url = url.rstrip("/")
        self.fs, root = fsspec.core.url_to_fs(self.url, **dict(storage_options or {}))
        self.root = root.rstrip("/")
        self._probed = False

    def full(self, rel: str) -> str:
        return f"{self.root}/{rel}" if rel else self.root

    # --- reading -------------------------------------------------------------------------------------------
    def listing(self, prefix: str = "") -> dict[str, ObjectStat]:
        """Every object under `prefix` (relative path -> stat), in one paginated listing."""
        base = self.full(prefix).rstrip("/")
        try:
            found = self.fs.find(base, detail=True)
        except FileNotFoundError:
            return {}
        # find() caches directory listings; the store reads only what it just listed, so nothing is kept.
        self.fs.invalidate_cache()
        out = {}
        cut = len(self.root) + 1
        within = f"{prefix.rstrip('/')}/" if prefix else ""
        for path, info in found.items():
            rel = path[cut:]
            # A prefix is a folder: ".locks/a" must not list ".locks/ab/..."
            if info.get("type", "file") != "file" or not rel.startswith(within):
                continue
            out[rel] = ObjectStat(int(info.get("size") or 0), _tag(info))
        return out

    def stat(self, rel: str) -> ObjectStat:
        info = self.fs.info(self.full(rel))
        return ObjectStat(int(info.get("size") or 0), _tag(info))

    def read(self, rel: str) -> bytes:
        return self.fs.cat_file(self.full(rel))

    def read_many(self, rels: list[str]) -> dict[str, bytes]:
        """Several small objects at once (s3fs fetches them concurrently); a missing one is left out."""
        if not rels:
            return {}
        got = self.fs.cat([self.full(r) for r in rels], on_error="omit")
        cut = len(self.root) + 1
        return {p[cut:]: data for p, data in got.items() if isinstance(data, bytes)}

    def download(self, rels: list[str], dest: Path) -> None:
        """Objects into local files under dest, at the same relative paths, fetched concurrently."""
        if not rels:
            return
        # fsspec expands (and so sorts) the remote paths of a list: the local ones must be in the same order.
        rels = sorted(set(rels))
        locals_ = [str(dest / r) for r in rels]
        for p in locals_:
            Path(p).parent.mkdir(parents=True, exist_ok=True)
        self.fs.get([self.full(r) for r in rels], locals_)

    # --- writing -------------------------------------------------------------------------------------------
    def write(self, rel: str, data: bytes) -> None:
        self.fs.pipe_file(self.full(rel), data)

    def upload(self, src: Path, files: list[str], prefix: str) -> None:
        """Local files (relative to src) to prefix/..., sent concurrently."""
        if not files:
            return
        files = sorted(set(files))   # as in download: fsspec pairs the two lists after sorting the first
        self.fs.put([str(src / f) for f in files], [self.full(f"{prefix}/{f}") for f in files])

    def delete(self, rels: list[str]) -> None:
        if rels:
            try:
                self.fs.rm([self.full(r) for r in rels])
            except FileNotFoundError:
                pass  # already gone: what we wanted

    def copy(self, src: str, dst: str) -> None:
        self.fs.copy(self.full(src), self.full(dst))

    def create(self, rel: str, data: bytes) -> bool:
        """Writes the object only if it does not exist; False when it did (nothing is written then)."""
        path = self.full(rel)
        if _is_s3(self.fs):
            return _s3_create(self.fs, path, data)
        try:
            with self.fs.open(path, "xb") as f:
                f.write(data)
        except FileExistsError:
            return False
        except (ValueError, NotImplementedError, TypeError) as e:
            raise BackendError(f"{self.url}: this filesystem ({type(self.fs).__name__}) has no create-only "
                               f"write ({e}); a g2v store needs one to commit manifests and take locks "
                               f"safely") from None
        return True

    def probe_create_only(self) -> None:
        """Creates a probe object twice: the second create must be refused. Raises BackendError if the
        backend overwrote it instead (an S3 endpoint or proxy that ignores If-None-Match)."""
        if self._probed:
            return
        rel = f".locks/probe-{uuid.uuid4().hex}"
        if not self.create(rel, b"first\n"):
            raise BackendError(f"{self.url}: a create-only write of a new object was refused")
        try:
            second = self.create(rel, b"second\n")
            if second:
                raise BackendError(
                    f"{self.url}: the backend does not honour create-only writes (an S3 PUT with If-None-Match: * "
                    f"overwrote an existing object). Two machines could then both commit the same artifact or "
                    f"hold the same lock; g2v refuses this store. Use an endpoint with conditional writes "
                    f"(AWS S3, MinIO, R2, Ceph RGW >= 19)")
        finally:
            self.delete([rel])
        self._probed = True


def _is_s3(fs) -> bool:
    return type(fs).__name__ == "S3FileSystem"


def _s3_create(fs, path: str, data: bytes) -> bool:
    """PUT with If-None-Match: * through s3fs's own client (its credentials, endpoint and retries)."""
    from botocore.exceptions import ClientError

    bucket, key, _ = fs.split_path(path)
    for _ in range(5):
        try:
            fs.call_s3("put_object", Bucket=bucket, Key=key, Body=data, IfNoneMatch="*")
        except ClientError as e:
            code = e.response.get("Error", {}).get("Code")
            if code == "PreconditionFailed":
                return False
            if code == "ConditionalRequestConflict":
                continue  # a concurrent create of the same key is in flight: ask again, it decides
            raise
        except FileExistsError:
            return False
        except OSError as e:
            # s3fs translates some client errors into OSErrors; a 412 is the refusal we asked for.
            if "PreconditionFailed" in str(e) or "412" in str(e):
                return False
            raise
        fs.invalidate_cache(path)
        return True
    return False
