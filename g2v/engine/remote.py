"""The artifact store on object storage (`--store s3://bucket/prefix`, or any fsspec URL but file://).

The layout is the local store's, object for object: `.g2v-store`, `<stage>/<key>/<files>` with manifest.json,
`latest/<stage>` (a small file holding `<stage>/<key>`, as there are no symlinks), `.locks/`, `.claims/`,
`.damaged/`. So `g2v push`/`pull` copy artifacts as they are, and keys do not depend on where the store is.

Commit without rename: the files are uploaded first, then the manifest is created with a create-only write.
A writer killed in between leaves files without a manifest, which every reader takes for "missing"; the next
writer (holding the key's lease) overwrites them. The backend's refusal of a second create is probed before
the first write (g2v/engine/objects.py).

Stages read and write local files. Each machine keeps a mirror of the artifacts it used (G2V_CACHE, by default
~/.cache/g2v/stores/<hash of the URL>/), with the engine's machine-local `.cache/` (raw-file hashes, import
cache, stat stamps) and Prefect's home. An object is trusted without being read again when its (size, ETag)
is the one it had when its bytes were last hashed: the remote counterpart of the local stat cache.

Requests: a process lists only the folders it reads. Planning asks whether the marker is there (one HEAD),
then lists the planned artifacts' folders and latest/ in one concurrent round; a fully cached `g2v run` or
`g2v status` makes no other request (no download, no claim: see run_stages) and writes nothing. Commands
that look at everything (artifacts, gc, push, pull, verify) list the whole store once. Manifests are read
from the mirror while their ETag is the one recorded, else fetched a stage's worth at a time, concurrently.
"""
from __future__ import annotations

import contextlib
import hashlib
import json
import os
import shutil
import time
import uuid
from pathlib import Path
from typing import Iterable, Iterator

from g2v.engine.contents import HASH, MANIFEST, Verdict, check_artifact, file_digest, remember
from g2v.engine.lease import lease_claim, lease_lock, live_lease_claims
from g2v.engine.objects import ObjectStat, open_objects
from g2v.engine.store import (ARTIFACT_NAME, KEY_CHARS, MARKER, MARKER_TEXT, UNIT_KINDS, NotAStoreError,
                             StoreLayout, now_iso)
from g2v.pipeline import BY_NAME

STAGE_NAMES = frozenset(BY_NAME)
# What a store writes at its root: stage and unit folders, pointers, leases, claims, what was set aside.
_STORE_ENTRIES = STAGE_NAMES | set(UNIT_KINDS) | {"latest", ".locks", ".claims", ".damaged"}

DEFAULT_LEASE_SECONDS = 60.0


def mirror_for(url: str) -> Path:
    base = Path(os.environ.get("G2V_CACHE") or Path.home() / ".cache" / "g2v" / "stores")
    return base / hashlib.sha256(url.rstrip("/").encode()).hexdigest()[:16]


class RemoteStore(StoreLayout):
    """The same interface as g2v.engine.store.Store, on objects plus a local mirror."""

    def __init__(self, url: str, storage_options: dict | None = None, lease_seconds: float | None = None,
                 mirror: Path | None = None, read_only: bool = False):
        self.location = url.rstrip("/")
        self.read_only = read_only
        self.root = (mirror or mirror_for(self.location)).resolve()   # the local mirror
        self.objects = open_objects(self.location, storage_options, cache_dir=self.root.parent)
        self.lease_seconds = float(lease_seconds or DEFAULT_LEASE_SECONDS)
        self._created = False
        # What this process knows of the store's objects: rel -> stat, for the folders listed so far ("" for
        # the whole store). A command lists what it reads, folder by folder and concurrently (a run or status:
        # the plan's artifacts and latest/), or everything once (artifacts, gc, push, pull).
        self._objects: dict[str, ObjectStat] = {}
        self._listed: set[str] = set()
        self._marked: bool | None = None

    def __repr__(self) -> str:
        return f"RemoteStore({self.location!r})"

    # --- the listing -----------------------------------------------------------------------------------------
    def _marker_present(self) -> bool:
        if "" in self._listed:
            return MARKER in self._objects
        try:
            self.objects.stat(MARKER)
        except FileNotFoundError:
            return False
        return True

    def _covered(self, prefix: str) -> bool:
        return any(p == "" or prefix == p or prefix.startswith(p + "/") for p in self._listed)

    @staticmethod
    def _folder(prefix: str) -> str:
        """The folder listed for `prefix`: a clip unit's is its kind's (`ingest.clip`, all units at once): a
        stage checks its units one after another, and a corpus has thousands of them."""
        prefix = prefix.strip("/")
        kind = prefix.split("/", 1)[0]
        return kind if kind in UNIT_KINDS else prefix

    def _list(self, prefixes: Iterable[str], again: bool = False) -> None:
        """Lists the folders not listed yet (`again`: all of them), concurrently."""
        wanted = {p.strip("/") if again else self._folder(p) for p in prefixes}
        todo = sorted(p for p in wanted if again or not self._covered(p))
        if not todo:
            return
        if len(todo) == 1:
            found = [self.objects.listing(todo[0])]
        else:
            from concurrent.futures import ThreadPoolExecutor
            self.objects.connect()   # once, before the threads share the client
            with ThreadPoolExecutor(min(16, len(todo))) as pool:
                found = list(pool.map(self.objects.listing, todo))
        for prefix, fresh in zip(todo, found):
            within = prefix + "/" if prefix else ""
            for rel in [r for r in self._objects if r.startswith(within)]:
                del self._objects[rel]
            self._objects.update(fresh)
            self._listed.add(prefix)

    def prefetch(self, artifacts: Iterable[tuple[str, str]]) -> None:
        """Lists, in one concurrent round, the folders of these (stage, key) artifacts and latest/: what a run
        or `g2v status` then checks, without listing the rest of the store."""
        self._list([self.rel(stage, key) for stage, key in artifacts] + ["latest"])

    @property
    def listing(self) -> dict[str, ObjectStat]:
        """Every object of the store, listed once per process and refreshed per artifact where it matters
        (after taking a key's lease, after writing)."""
        self._list([""])
        return self._objects

    def _refresh(self, prefix: str) -> None:
        self._list([prefix], again=True)

    def _under(self, prefix: str) -> dict[str, ObjectStat]:
        self._list([prefix])
        within = prefix.rstrip("/") + "/"
        return {rel[len(within):]: st for rel, st in self._objects.items() if rel.startswith(within)}

    # --- paths -------------------------------------------------------------------------------------------
    @staticmethod
    def rel(stage: str, key: str) -> str:
        return f"{stage}/{key[:KEY_CHARS]}"

    @property
    def damaged_dir(self) -> str:
        return f"{self.location}/.damaged"

    # --- whose folder --------------------------------------------------------------------------------------
    def is_marked(self) -> bool:
        if self._marked is None:
            self._marked = self._marker_present()
        return self._marked

    def check_own(self) -> None:
        if self.is_marked() or not self.listing:
            return
        # Another process may have created the store between the look for the marker and the listing (two
        # machines starting on one new prefix): its marker is in the listing by now.
        if MARKER in self.listing:
            self._marked = True
            return
        if all(rel.split("/", 1)[0] in _STORE_ENTRIES for rel in self.listing):
            return  # only what a store writes (a store pushed by hand without its marker)
        raise NotAStoreError(
            f"{self.location} is not a g2v artifact store: it holds objects and no {MARKER} marker (a store "
            f"writes one when it is created). g2v does not run, report on or collect a prefix it did not create; "
            f"give --store a new or empty prefix, or an existing store")

    def ensure(self) -> None:
        """Before the first write: the prefix is checked, create-only writes are probed, the marker made."""
        if self._created:
            return
        if self.read_only:
            raise PermissionError(f"{self.location}: opened read-only (g2v serve); nothing is written to it")
        self.check_own()
        self.objects.probe_create_only()
        if not self.is_marked():
            self.objects.create(MARKER, MARKER_TEXT.encode())   # refused: another process made it just now
            self._marked = True
        self.root.mkdir(parents=True, exist_ok=True)
        self._created = True

    # --- stamps: which remote objects' bytes were hashed -----------------------------------------------------
    def _stamps_file(self, stage: str, key16: str) -> Path:
        return self.cache_dir / "remote" / stage / f"{key16}.json"

    def _read_stamps(self, stage: str, key16: str) -> dict:
        try:
            data = json.loads(self._stamps_file(stage, key16).read_text())
        except (OSError, ValueError):
            return {}
        return data if isinstance(data, dict) else {}

    def _write_stamps(self, stage: str, key16: str, stamps: dict) -> None:
        path = self._stamps_file(stage, key16)
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
        tmp.write_text(json.dumps(stamps))
        os.replace(tmp, path)

    def _local_stamps(self, art: Path) -> Path:
        return self.cache_dir / "verified" / art.parent.name / f"{art.name}.json"

    # --- reading -------------------------------------------------------------------------------------------
    def has_manifest(self, stage: str, key: str) -> bool:
        """Whether the artifact has a manifest in the store (from the listing: no request)."""
        return MANIFEST in self._under(self.rel(stage, key))

    def _mirrored_manifest(self, stage: str, key16: str, st: ObjectStat) -> bytes | None:
        """The mirror's copy of a manifest, if it is the copy of the object as it is now."""
        local = self.root / stage / key16 / MANIFEST
        if self._read_stamps(stage, key16).get(MANIFEST) == st.as_list() and local.is_file():
            return local.read_bytes()
        return None

    def _fetch_manifests(self, stage: str, first: str) -> None:
        """Downloads, in one concurrent batch, every manifest of `stage` the mirror lacks or holds an older
        copy of (`first` among them): a command that reads one of a stage's manifests reads the others too
        (status, artifacts, gc, push), and a machine new to the store then pays one round of requests."""
        wanted = {}
        for rel, st in list(self._objects.items()):   # the folders listed so far, not the whole store
            parts = rel.split("/")
            if len(parts) == 3 and parts[0] == stage and parts[2] == MANIFEST and \
                    (parts[1] == first or self._mirrored_manifest(stage, parts[1], st) is None):
                wanted[rel] = (parts[1], st)
        for rel, data in self.objects.read_many(sorted(wanted)).items():
            key16, st = wanted[rel]
            local = self.root / rel
            local.parent.mkdir(parents=True, exist_ok=True)
            tmp = local.with_name(f".{MANIFEST}.{os.getpid()}.tmp")
            tmp.write_bytes(data)
            os.replace(tmp, local)
            stamps = self._read_stamps(stage, key16)
            stamps[MANIFEST] = st.as_list()
            self._write_stamps(stage, key16, stamps)

    def _manifest_bytes(self, stage: str, key16: str) -> tuple[bytes | None, str | None]:
        """The manifest's bytes: the mirror's copy when the remote one is unchanged, else fetched."""
        st = self._under(f"{stage}/{key16}").get(MANIFEST)
        if st is None:
            return None, None
        data = self._mirrored_manifest(stage, key16, st)
        if data is not None:
            return data, None
        try:
            self._fetch_manifests(stage, key16)
        except OSError as e:
            return None, f"{self.location}/{stage}/{key16}/{MANIFEST}: {e}"
        data = self._mirrored_manifest(stage, key16, st)
        if data is None:   # gone since the listing (collected, set aside): missing, as for a reader on disk
            return None, None
        return data, None

    def _load_manifest(self, stage: str, key16: str) -> tuple[dict | None, str | None]:
        data, problem = self._manifest_bytes(stage, key16)
        if data is None:
            return None, problem
        where = f"{self.location}/{stage}/{key16}/{MANIFEST}"
        try:
            m = json.loads(data)
        except ValueError as e:
            return None, f"{where}: not valid JSON ({e})"
        if not isinstance(m, dict) or not isinstance(m.get("files", []), list):
            return None, f"{where}: not a manifest (expected an object with a list of files)"
        return m, None

    def manifest(self, stage: str, key: str) -> dict | None:
        return self._load_manifest(stage, key[:KEY_CHARS])[0]

    def check(self, stage: str, key: str, full: bool = False) -> Verdict:
        return self._check(stage, key[:KEY_CHARS], key, full)

    def check_dir(self, art: Path, key: str | None = None, full: bool = False) -> Verdict:
        return self._check(art.parent.name, art.name, key, full)

    def _check(self, stage: str, key16: str, key: str | None, full: bool) -> Verdict:
        """The remote artifact against its manifest: sizes from the listing, and each object whose (size, ETag)
        was not seen hashed before is downloaded into the mirror and hashed."""
        manifest, problem = self._load_manifest(stage, key16)
        if manifest is None:
            return Verdict("missing") if problem is None else Verdict("unreadable", [problem])
        if key is not None and manifest.get("key") != key:
            return Verdict("incomplete", [f"manifest is for key {str(manifest.get('key'))[:8]}"])
        objs = self._under(f"{stage}/{key16}")
        stamps = self._read_stamps(stage, key16)
        verdict = Verdict("ok")
        incomplete, damaged, unknown = [], [], []
        for f in manifest.get("files", []):
            rel = f.get("path", "?")
            st = objs.get(rel)
            if st is None:
                incomplete.append(f"{rel} missing")
                continue
            verdict.files += 1
            verdict.bytes += st.size
            if st.size != f.get("size"):
                incomplete.append(f"{rel} is {st.size} bytes, the manifest says {f.get('size')}")
            elif f.get(HASH) is None:
                verdict.unhashed += 1
            elif full or stamps.get(rel) != st.as_list() + [f[HASH]]:
                unknown.append(f)
        if unknown and not incomplete:
            art = self.path(stage, key16)
            self.objects.download([f"{stage}/{key16}/{f['path']}" for f in unknown], self.root)
            for f in unknown:
                if file_digest(art / f["path"]) != f[HASH]:
                    damaged.append(f["path"])
                else:
                    stamps[f["path"]] = objs[f["path"]].as_list() + [f[HASH]]
            self._write_stamps(stage, key16, stamps)
        if incomplete:
            verdict.state, verdict.problems = "incomplete", incomplete + damaged
        elif damaged:
            verdict.state, verdict.problems = "damaged", damaged
        return verdict

    def local_dir(self, stage: str, key: str) -> Path:
        """The artifact's files on this machine, downloaded into the mirror where missing or changed. Call it
        for an artifact found complete."""
        key16 = key[:KEY_CHARS]
        art = self.path(stage, key16)
        manifest = self.manifest(stage, key16) or {}
        local = check_artifact(art, None, self._local_stamps(art)) if (art / MANIFEST).is_file() else None
        if local is None or not local.ok:
            want = [f["path"] for f in manifest.get("files", [])
                    if not (art / f["path"]).is_file() or (art / f["path"]).stat().st_size != f.get("size")
                    or file_digest(art / f["path"]) != f.get(HASH)]
            self.objects.download([f"{stage}/{key16}/{p}" for p in want], self.root)
            check_artifact(art, None, self._local_stamps(art))
        return art

    # --- latest pointers ---------------------------------------------------------------------------------
    def _pointer_cache(self) -> Path:
        return self.cache_dir / "pointers.json"

    def _pointers(self) -> dict:
        try:
            data = json.loads(self._pointer_cache().read_text())
        except (OSError, ValueError):
            return {}
        return data if isinstance(data, dict) else {}

    def latest_pointer(self, stage: str) -> str | None:
        """The key (16 hex digits) `latest/<stage>` points at, or None when there is no pointer."""
        st = self._under("latest").get(stage)
        if st is None:
            return None
        cache = self._pointers()
        known = cache.get(stage)
        if known and known[0] == st.as_list():
            return known[1]
        try:
            target = self.objects.read(f"latest/{stage}").decode().strip()
        except (FileNotFoundError, UnicodeDecodeError):
            return None
        key16 = target.rsplit("/", 1)[-1]
        cache[stage] = [st.as_list(), key16]
        self._save_pointers(cache)
        return key16

    def _save_pointers(self, cache: dict) -> None:
        path = self._pointer_cache()
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_name(f".pointers.{os.getpid()}.tmp")
        tmp.write_text(json.dumps(cache))
        os.replace(tmp, path)

    def load_manifest_of(self, stage: str, key16: str) -> tuple[dict | None, str | None]:
        return self._load_manifest(stage, key16)

    def latest_manifest(self, stage: str) -> dict | None:
        key16 = self.latest_pointer(stage)
        return None if key16 is None else self._load_manifest(stage, key16)[0]

    def latest_dir(self, stage: str) -> Path | None:
        key16 = self.latest_pointer(stage)
        if key16 is None or self.manifest(stage, key16) is None:
            return None
        return self.local_dir(stage, key16)

    def set_latest(self, stage: str, key: str) -> None:
        key16 = key[:KEY_CHARS]
        if self.latest_pointer(stage) == key16:
            return   # a fully cached run writes nothing
        self.ensure()
        # A plain overwrite: a pointer is one small object, replaced whole, and readers only follow it.
        self.objects.write(f"latest/{stage}", f"{stage}/{key16}\n".encode())
        st = self.objects.stat(f"latest/{stage}")
        self._objects[f"latest/{stage}"] = st
        cache = self._pointers()
        cache[stage] = [st.as_list(), key16]
        self._save_pointers(cache)

    # --- what is stored ------------------------------------------------------------------------------------
    def stored(self, units: bool = False) -> Iterator[tuple[str, Path]]:
        """(stage, mirror directory) of every artifact with at least one object (`units`: clip units too)."""
        kinds = STAGE_NAMES | set(UNIT_KINDS) if units else STAGE_NAMES
        seen = set()
        for rel in sorted(self.listing):
            parts = rel.split("/")
            if len(parts) >= 3 and parts[0] in kinds and ARTIFACT_NAME.fullmatch(parts[1]):
                if (parts[0], parts[1]) not in seen:
                    seen.add((parts[0], parts[1]))
                    yield parts[0], self.path(parts[0], parts[1])

    def find(self, stage: str, prefix: str) -> Path | None:
        """The one complete artifact of `stage` whose key starts with `prefix` (its mirror folder, not
        downloaded); None for none or several."""
        self._list([stage])
        names = {rel.split("/")[1] for rel in self._objects if rel.startswith(f"{stage}/") and rel.count("/") >= 2}
        hits = [n for n in sorted(names) if ARTIFACT_NAME.fullmatch(n) and n.startswith(prefix[:KEY_CHARS])
                and self._check(stage, n, None, False).ok]
        return self.path(stage, hits[0]) if len(hits) == 1 else None

    def artifact_bytes(self, art: Path) -> int:
        return sum(st.size for st in self._under(f"{art.parent.name}/{art.name}").values())

    def damaged(self) -> list[str]:
        names = {rel.split("/")[0] for rel in self._under(".damaged") if "/" in rel}
        return sorted(f"{self.location}/.damaged/{n}" for n in names)

    def damaged_bytes(self) -> int:
        return sum(st.size for st in self._under(".damaged").values())

    # --- locks and claims ------------------------------------------------------------------------------------
    def lock(self, stage: str, key: str) -> contextlib.AbstractContextManager[None]:
        self.ensure()
        rel = self.rel(stage, key)
        # Whoever held the lease before may have committed: what this process listed earlier is out of date.
        return lease_lock(self.objects, f"{stage}-{key[:KEY_CHARS]}.lock", self.lease_seconds,
                          on_acquire=lambda: self._refresh(rel))

    def store_lock(self) -> contextlib.AbstractContextManager[None]:
        self.ensure()
        return lease_lock(self.objects, "store.lock", self.lease_seconds)

    @contextlib.contextmanager
    def claim(self, artifacts: Iterable[tuple[str, str]]) -> Iterator[None]:
        entries = sorted({(stage, key[:KEY_CHARS]) for stage, key in artifacts})
        with self.store_lock():
            held = lease_claim(self.objects, [list(e) for e in entries], self.lease_seconds)
            held.__enter__()
        try:
            yield
        finally:
            held.__exit__(None, None, None)

    def live_claims(self) -> set[tuple[str, str]]:
        return live_lease_claims(self.objects)

    # --- writing -------------------------------------------------------------------------------------------
    def new_tmp(self, stage: str, key: str) -> Path:
        self.ensure()
        parent = self.root / stage
        parent.mkdir(parents=True, exist_ok=True)
        prefix = f".tmp-{key[:KEY_CHARS]}-"
        for old in parent.glob(prefix + "*"):
            shutil.rmtree(old, ignore_errors=True)
        tmp = parent / f"{prefix}{os.getpid()}-{uuid.uuid4().hex[:8]}"
        tmp.mkdir()
        return tmp

    def commit(self, stage: str, key: str, tmp: Path, manifest: dict) -> Path:
        """Uploads the files, then creates the manifest (create-only); the mirror gets the directory."""
        key16 = key[:KEY_CHARS]
        rel = self.rel(stage, key)
        old = self._under(rel)
        if old:
            # A forced recompute, or a killed writer's leftovers: the manifest goes first, so that nothing
            # between here and the new manifest looks finished.
            self.objects.delete([f"{rel}/{MANIFEST}"] if MANIFEST in old else [])
            self.objects.delete([f"{rel}/{p}" for p in old if p != MANIFEST])
        files = [f["path"] for f in manifest["files"]]
        self.objects.upload(tmp, files, rel)
        body = (json.dumps(manifest, indent=2, sort_keys=False, default=str) + "\n").encode()
        if not self.objects.create(f"{rel}/{MANIFEST}", body):
            raise RuntimeError(f"{self.location}/{rel}: another writer created the manifest while this one held "
                               f"the key's lease (a lease that expired under a stalled holder?); not committed")
        (tmp / MANIFEST).write_bytes(body)
        self._refresh(rel)
        objs = self._under(rel)
        # Files of an artifact made before content hashes (no sha256: pushed as they are) get no stamp.
        self._write_stamps(stage, key16, {**{f["path"]: objs[f["path"]].as_list() + [f[HASH]]
                                             for f in manifest["files"] if f["path"] in objs and HASH in f},
                                          MANIFEST: objs[MANIFEST].as_list()})
        final = self.path(stage, key16)
        if final.exists():
            shutil.rmtree(final)
        os.rename(tmp, final)
        remember(final, manifest["files"], self._local_stamps(final))
        return final

    def set_aside_damaged(self, stage: str, key: str, verdict: Verdict) -> str:
        rel = self.rel(stage, key)
        dest = f".damaged/{stage}-{key[:KEY_CHARS]}-{time.strftime('%Y%m%dT%H%M%S')}-{uuid.uuid4().hex[:4]}"
        objs = self._under(rel)
        for p in objs:
            self.objects.copy(f"{rel}/{p}", f"{dest}/{p}")
        self.objects.write(f"{dest}/DAMAGED.txt", f"{stage} {key}\n{verdict.reason}\nset aside {now_iso()}\n"
                           .encode())
        self.objects.delete([f"{rel}/{MANIFEST}"] if MANIFEST in objs else [])
        self.objects.delete([f"{rel}/{p}" for p in objs if p != MANIFEST])
        self._refresh(rel)
        shutil.rmtree(self.path(stage, key), ignore_errors=True)
        return f"{self.location}/{dest}"

    def remove(self, art: Path) -> None:
        rel = f"{art.parent.name}/{art.name}"
        objs = self._under(rel)
        self.objects.delete([f"{rel}/{MANIFEST}"] if MANIFEST in objs else [])   # first: no longer complete
        self.objects.delete([f"{rel}/{p}" for p in objs if p != MANIFEST])
        self._refresh(rel)
        shutil.rmtree(art, ignore_errors=True)
