"""A store's objects on object storage or any fsspec filesystem: list, read, write, create-only.

Object stores have no rename, so a remote artifact cannot be finished by moving a directory into place as a
local one is. What they do have (S3 since 2024, MinIO, Cloudflare R2, moto) is a conditional put: `If-None-Match:
*` writes an object only if the key is absent. Manifests, lease objects and the store marker are written that
way, and `probe_create_only` checks at start that the backend really refuses a second create: one that quietly
overwrote would let two writers both think they finished the same artifact.

Two implementations, chosen by `open_objects`:

- `Objects`: everything through fsspec (`fsspec.core.url_to_fs`), for any filesystem that has a create-only
  open (mode "xb"); s3fs for S3 when the storage options are ones the fast path below does not know.
- `S3Objects` (s3:// and s3a://): the small requests every command makes (list, get a manifest, create a lease,
  delete) go through botocore's synchronous client, the library s3fs is built on, configured from the same
  storage options (key/secret/token, profile, endpoint_url, anon, client_kwargs, config_kwargs, use_ssl) and
  reading endpoint and credentials the same way (AWS_* variables, ~/.aws/config and credentials, instance
  roles). Importing s3fs and aiobotocore costs about a third of a second before the first request; a command
  that finds everything cached makes a handful of requests and should not pay that. Files that move (uploads
  at commit, downloads into the mirror, push and pull) go through s3fs, imported only then.

Nothing here is imported by a command on a local store. Paths given to and returned by this module are relative
to the store's root ("dae/0123456789abcdef/model.pt").
"""
from __future__ import annotations

import os
import threading
import uuid
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from g2v.errors import ParamError

# How many requests S3Objects has in flight at once (read_many); also its connection pool.
CONCURRENCY = 16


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


def _part_name(path: Path) -> Path:
    return path.with_name(f".{path.name}.part-{os.getpid()}-{uuid.uuid4().hex[:8]}")


class Objects:
    """The objects under one URL's root, through fsspec."""

    def __init__(self, url: str, storage_options: dict[str, Any] | None = None):
        self.url = url.rstrip("/")
        self._options = dict(storage_options or {})
        self._fs = None
        self._fs_root = None
        self._probed = False
        self.calls: list[str] = []   # the requests made through the fast path (S3Objects): for tests, benchmarks

    @property
    def fs(self):
        if self._fs is None:
            import fsspec
            self._fs, root = fsspec.core.url_to_fs(self.url, **self._options)
            self._fs_root = root.rstrip("/")
        return self._fs

    @property
    def root(self) -> str:
        """The store's root as the fsspec filesystem names it (for S3: bucket/prefix)."""
        self.fs
        return self._fs_root

    def full(self, rel: str) -> str:
        return f"{self.root}/{rel}" if rel else self.root

    def connect(self) -> None:
        """Sets the client up now (before threads share it)."""
        self.fs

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
        """Objects into local files under dest, at the same relative paths, fetched concurrently. Each file
        is written beside its place and renamed into it, so a process reading the mirror (another stage, a
        Dask worker on this machine) never sees half a file."""
        if not rels:
            return
        # fsspec expands (and so sorts) the remote paths of a list: the local ones must be in the same order.
        rels = sorted(set(rels))
        finals = [dest / r for r in rels]
        parts = [_part_name(p) for p in finals]
        for p in finals:
            p.parent.mkdir(parents=True, exist_ok=True)
        try:
            self.fs.get([self.full(r) for r in rels], [str(p) for p in parts])
            for part, final in zip(parts, finals):
                os.replace(part, final)
        finally:
            for part in parts:
                part.unlink(missing_ok=True)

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
            return _s3fs_create(self.fs, path, data)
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


def _s3fs_create(fs, path: str, data: bytes) -> bool:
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


# --- S3: small requests through botocore, files through s3fs ------------------------------------------------

# s3fs options that S3Objects passes on to botocore as s3fs would (see S3FileSystem.set_session).
_CLIENT_OPTIONS = {"key", "secret", "token", "username", "password", "profile", "endpoint_url", "anon",
                   "client_kwargs", "config_kwargs", "use_ssl"}
# s3fs options that only change how s3fs moves files (or caches listings): no effect on the small requests.
_TRANSFER_OPTIONS = {"max_concurrency", "default_block_size", "default_fill_cache", "default_cache_type",
                     "fixed_upload_size", "skip_instance_cache", "use_listings_cache", "listings_expiry_time",
                     "max_paths", "cache_regions", "connect_timeout", "read_timeout"}
# s3fs's own defaults (S3FileSystem.connect_timeout, read_timeout).
_S3FS_TIMEOUTS = {"connect_timeout": 5, "read_timeout": 15}


def open_objects(url: str, storage_options: dict[str, Any] | None = None, cache_dir: Path | None = None
                 ) -> Objects:
    """S3Objects for s3:// (unless the options include ones it cannot pass on as s3fs would), else Objects.
    `cache_dir`: where S3Objects may keep botocore's parsed service models (see _CachedLoader)."""
    options = dict(storage_options or {})
    scheme = url.split("://", 1)[0].lower()
    if scheme in ("s3", "s3a") and set(options) <= _CLIENT_OPTIONS | _TRANSFER_OPTIONS:
        return S3Objects(url, options, None if cache_dir is None else Path(cache_dir))
    return Objects(url, options)


class _CachedLoader:
    """botocore's data loader, with what a client's set-up reads (the S3 service model, the endpoint rules and
    partitions, the list of services it checks the name against) kept parsed in one pickle file: botocore
    otherwise decompresses and parses about 2 MB of JSON and lists some 400 folders for every new process,
    a tenth of a second of every remote command. The file is per botocore version and search path (with the
    folders' modification times), rewritten whenever anything else is read, and ignored when unreadable."""

    @classmethod
    def for_session(cls, session, cache_dir: Path):
        import botocore
        from botocore.loaders import Loader

        base = session.get_component("data_loader")
        paths = list(base.search_paths)
        stamp = [botocore.__version__] + [[p, os.stat(p).st_mtime_ns if os.path.isdir(p) else None]
                                          for p in paths]

        class Loaded(Loader):
            def __init__(self):
                super().__init__(extra_search_paths=paths, include_default_search_paths=False)
                self.file = Path(cache_dir) / f"botocore-{botocore.__version__}.pickle"
                self.known, self.dirty = {}, False
                try:
                    import pickle
                    with open(self.file, "rb") as f:
                        saved = pickle.load(f)
                    if saved.get("stamp") == stamp:
                        self.known = saved["data"]
                except Exception:   # missing, torn or from elsewhere: parse the JSON as botocore does
                    pass

            def _kept(self, key, compute):
                if key not in self.known:
                    self.known[key], self.dirty = compute(), True
                return self.known[key]

            def list_available_services(self, type_name):
                return self._kept(("services", type_name), lambda: super(Loaded, self).list_available_services(
                    type_name))

            def determine_latest_version(self, service_name, type_name):
                return self._kept(("version", service_name, type_name), lambda: super(
                    Loaded, self).determine_latest_version(service_name, type_name))

            def load_data_with_path(self, name):
                return self._kept(("data", name), lambda: super(Loaded, self).load_data_with_path(name))

            def save(self):
                if not self.dirty:
                    return
                import pickle
                try:
                    self.file.parent.mkdir(parents=True, exist_ok=True)
                    tmp = _part_name(self.file)
                    with open(tmp, "wb") as f:
                        pickle.dump({"stamp": stamp, "data": self.known}, f, protocol=pickle.HIGHEST_PROTOCOL)
                    os.replace(tmp, self.file)
                except OSError:
                    pass   # a read-only home: botocore parses its JSON next time too

        loader = Loaded()
        session.register_component("data_loader", loader)
        return loader


def _client_error_code(e) -> str:
    return str(e.response.get("Error", {}).get("Code", ""))


def _not_found(e) -> bool:
    return _client_error_code(e) in ("NoSuchKey", "404", "NotFound")


class S3Objects(Objects):
    def __init__(self, url: str, storage_options: dict[str, Any] | None = None, model_cache: Path | None = None):
        super().__init__(url, storage_options)
        self.model_cache = model_cache
        path = self.url.split("://", 1)[1]
        self.bucket, _, prefix = path.partition("/")
        self.prefix = prefix.strip("/")
        self._client = None
        self._client_lock = threading.Lock()

    @property
    def root(self) -> str:
        return f"{self.bucket}/{self.prefix}" if self.prefix else self.bucket

    def connect(self) -> None:
        self.client

    def _key(self, rel: str) -> str:
        return f"{self.prefix}/{rel}" if self.prefix else rel

    @property
    def client(self):
        """botocore's S3 client, configured as s3fs configures its own from the same options."""
        with self._client_lock:
            if self._client is None:
                self._client = self._make_client()
        return self._client

    def _make_client(self):
        import botocore.session
        from botocore.config import Config

        o = self._options
        client_kwargs = dict(o.get("client_kwargs") or {})
        init = {"aws_access_key_id": o.get("key") or o.get("username"),
                "aws_secret_access_key": o.get("secret") or o.get("password"),
                "aws_session_token": o.get("token"), "endpoint_url": o.get("endpoint_url")}
        init = {k: v for k, v in init.items() if v is not None and v != client_kwargs.get(k)}
        if "use_ssl" not in client_kwargs:
            init["use_ssl"] = o.get("use_ssl", True)
        config = {**_S3FS_TIMEOUTS, **{k: o[k] for k in _S3FS_TIMEOUTS if k in o},
                  "max_pool_connections": CONCURRENCY, **dict(o.get("config_kwargs") or {})}
        if o.get("anon"):
            from botocore import UNSIGNED
            creds = ("aws_access_key_id", "aws_secret_access_key", "aws_session_token")
            init = {k: v for k, v in init.items() if k not in creds}
            client_kwargs = {k: v for k, v in client_kwargs.items() if k not in creds}
            config["signature_version"] = UNSIGNED
        session = botocore.session.Session(profile=o.get("profile"))
        loader = None
        if self.model_cache is not None:
            loader = _CachedLoader.for_session(session, self.model_cache)
        client = session.create_client("s3", config=Config(**config), **init, **client_kwargs)
        if loader is not None:
            loader.save()
        return client

    def _call(self, op: str, **kwargs):
        self.calls.append(op)   # (list.append is atomic: the threads of read_many and listings share this)
        return getattr(self.client, op)(Bucket=self.bucket, **kwargs)

    # --- reading -------------------------------------------------------------------------------------------
    def listing(self, prefix: str = "") -> dict[str, ObjectStat]:
        within = f"{prefix.strip('/')}/" if prefix else ""
        start = self._key(within) if within else (f"{self.prefix}/" if self.prefix else "")
        cut = len(self.prefix) + 1 if self.prefix else 0
        out: dict[str, ObjectStat] = {}
        token = None
        while True:
            page = self._call("list_objects_v2", Prefix=start, **({"ContinuationToken": token} if token else {}))
            for obj in page.get("Contents", []):
                rel = obj["Key"][cut:]
                if rel and not rel.endswith("/"):   # a "folder" placeholder some tools write is no object
                    out[rel] = ObjectStat(int(obj.get("Size") or 0), str(obj.get("ETag", "")).strip('"'))
            if not page.get("IsTruncated"):
                return out
            token = page["NextContinuationToken"]

    def _call_on(self, op: str, rel: str):
        """`op` on the object `rel`; a missing object raises FileNotFoundError naming it."""
        from botocore.exceptions import ClientError
        try:
            return self._call(op, Key=self._key(rel))
        except ClientError as e:
            if _not_found(e):
                raise FileNotFoundError(f"{self.url}/{rel}") from None
            raise

    def stat(self, rel: str) -> ObjectStat:
        head = self._call_on("head_object", rel)
        return ObjectStat(int(head.get("ContentLength") or 0), str(head.get("ETag", "")).strip('"'))

    def read(self, rel: str) -> bytes:
        with self._call_on("get_object", rel)["Body"] as body:
            return body.read()

    def read_many(self, rels: list[str]) -> dict[str, bytes]:
        if not rels:
            return {}

        def one(rel: str):
            try:
                return rel, self.read(rel)
            except FileNotFoundError:
                return rel, None

        if len(rels) == 1:
            got = [one(rels[0])]
        else:
            with ThreadPoolExecutor(min(CONCURRENCY, len(rels))) as pool:
                got = list(pool.map(one, rels))
        return {rel: data for rel, data in got if data is not None}

    # --- writing -------------------------------------------------------------------------------------------
    def write(self, rel: str, data: bytes) -> None:
        self._call("put_object", Key=self._key(rel), Body=data)

    def delete(self, rels: list[str]) -> None:
        rels = sorted(set(rels))
        for i in range(0, len(rels), 1000):   # one request per 1,000 keys; a missing key is no error
            batch = rels[i:i + 1000]
            done = self._call("delete_objects",
                              Delete={"Objects": [{"Key": self._key(r)} for r in batch], "Quiet": True})
            errors = [e for e in done.get("Errors", []) if e.get("Code") != "NoSuchKey"]
            if errors:
                raise OSError(f"{self.url}: could not delete {len(errors)} objects, e.g. {errors[0].get('Key')}: "
                              f"{errors[0].get('Code')} {errors[0].get('Message', '')}")

    def copy(self, src: str, dst: str) -> None:
        self._call("copy_object", Key=self._key(dst), CopySource={"Bucket": self.bucket, "Key": self._key(src)})

    def create(self, rel: str, data: bytes) -> bool:
        from botocore.exceptions import ClientError
        for _ in range(5):
            try:
                self._call("put_object", Key=self._key(rel), Body=data, IfNoneMatch="*")
            except ClientError as e:
                code = _client_error_code(e)
                if code == "PreconditionFailed":
                    return False
                if code == "ConditionalRequestConflict":
                    continue  # a concurrent create of the same key is in flight: ask again, it decides
                raise
            return True
        return False
