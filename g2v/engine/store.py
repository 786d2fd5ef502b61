"""The artifact store: `artifacts/<stage>/<key>/` directories, each finished by a manifest.json.

A store knows its own: a marker file (.g2v-store) at its root is written when the store is created, and g2v
refuses to run, report on or collect a non-empty folder without one (a folder of photos given as --store is
not g2v's to delete). Only `<stage>/<16 hex digits>/` directories with a manifest are artifacts.

A stage writes into a temporary directory beside its final place and renames it when the manifest (written
last) is in, so a directory at the final path is complete by construction. The manifest holds every file's
size and sha256, and `check` compares the files with it (see g2v/engine/contents.py): a deleted, truncated or
damaged file makes the stage run again, and the damaged artifact is moved to .damaged/, never deleted.

Locks (fcntl.flock): a per-key lock serialises two processes that want the same artifact (the second waits,
then finds it done); the store lock is held by `g2v gc` while it removes artifacts, and briefly by every run
that registers a claim: the (stage, key) pairs of its plan, which gc leaves alone while the run lives.
"""
from __future__ import annotations

import contextlib
import fcntl
import json
import os
import re
import shutil
import time
import uuid
from pathlib import Path
from typing import Iterable, Iterator

from g2v.engine.contents import MANIFEST, Verdict, check_artifact, load_manifest, remember
from g2v.errors import ParamError
from g2v.pipeline import BY_NAME as STAGE_NAMES

# The clip units' kinds (g2v/perclip.py INGEST_UNIT, PREPROCESS_UNIT): named here, so that the store does not
# import the per-clip code (and numpy) to list what it holds.
UNIT_KINDS = ("ingest.clip", "preprocess.clip")

KEY_CHARS = 16
MARKER = ".g2v-store"
MARKER_TEXT = ("gesture2vec-pipeline artifact store, format 1.\n"
               "Written when the store was created: g2v runs, reports on and collects only folders that have "
               "this file.\n")
ARTIFACT_NAME = re.compile(r"[0-9a-f]{16}")
# What an older g2v (before the marker) kept at a store's root besides the stage folders.
_OLD_STORE_ENTRIES = {"latest", ".locks", ".cache", ".prefect", "README.md"}


class NotAStoreError(ParamError):
    """--store names a folder that g2v did not create."""


class StoreLayout:
    """What a local store and a remote store's mirror share: the folders under `root` (an artifact's
    `<stage>/<key16>/`, `latest/`, `.cache/`, `.prefect/`) and the walk from an artifact to every one behind
    it. A subclass provides `check`, `manifest` and `local_dir`."""

    root: Path

    # --- paths -------------------------------------------------------------------------------------------
    def path(self, stage: str, key: str) -> Path:
        """Where the artifact's files are (or will be) on this machine."""
        return self.root / stage / key[:KEY_CHARS]

    def latest(self, stage: str) -> Path:
        return self.root / "latest" / stage

    @property
    def cache_dir(self) -> Path:
        return self.root / ".cache"

    @property
    def prefect_home(self) -> Path:
        """PREFECT_HOME for runs on this store (g2v/engine/prefect_env.py): Prefect's state stays on this
        machine, with the store or its mirror."""
        return self.root / ".prefect"

    def is_complete(self, stage: str, key: str) -> bool:
        return self.check(stage, key).ok

    def upstream(self, stage: str, key: str) -> dict[str, Path]:
        """The artifact (stage, key) and every artifact behind it, by the input keys their manifests record:
        stage -> its folder on this machine (`local_dir`). Each must still match its content hashes
        (FileNotFoundError naming the first that does not), so nothing is ever read from behind a damaged
        artifact."""
        verdict = self.check(stage, key)
        if not verdict.ok:
            raise FileNotFoundError(f"{stage} artifact {key[:8]}: {verdict.reason}; rerun the pipeline")
        keys = {stage: key}
        todo = [stage]
        while todo:
            below = todo.pop()
            for name, k in (self.manifest(below, keys[below]) or {}).get("inputs", {}).items():
                if name in keys:
                    continue
                verdict = self.check(name, k)
                if not verdict.ok:
                    raise FileNotFoundError(f"{name} artifact {k[:8]} behind {stage} {key[:8]}: {verdict.reason}; "
                                            "rerun the pipeline")
                keys[name] = k
                todo.append(name)
        return {name: self.local_dir(name, k) for name, k in keys.items()}


class Store(StoreLayout):
    def __init__(self, root: str | Path):
        self.root = Path(root).resolve()
        self._created = False

    @property
    def location(self) -> str:
        """What --store names, to hand to another process (the remote store's is its URL)."""
        return str(self.root)

    @property
    def damaged_dir(self) -> Path:
        return self.root / ".damaged"

    # --- whose folder --------------------------------------------------------------------------------------
    def is_marked(self) -> bool:
        return (self.root / MARKER).is_file()

    def check_own(self) -> None:
        """Raises NotAStoreError unless the folder is missing, empty, marked or a store of an older g2v."""
        if self.root.exists() and not self.root.is_dir():
            raise NotAStoreError(f"--store {self.root} is a file, not a folder")
        if not self.root.exists() or self.is_marked() or not any(self.root.iterdir()) or self._old_store():
            return
        # Another process may have created the store between the checks above: it makes the folder, then
        # the marker, before anything else, so a folder found non-empty has its marker by now if it is a store.
        if self.is_marked():
            return
        raise NotAStoreError(
            f"{self.root} is not a g2v artifact store: the folder is not empty and has no {MARKER} marker "
            f"(a store writes one when it is created). g2v does not run, report on or collect a folder it "
            f"did not create; give --store a new or empty folder, or an existing store")

    def _old_store(self) -> bool:
        """A store made before the marker existed: nothing but stage folders of g2v artifacts and the
        engine's own entries. Anything else and the folder is someone else's."""
        artifacts = 0
        for entry in self.root.iterdir():
            if entry.name in _OLD_STORE_ENTRIES:
                continue
            if entry.name not in STAGE_NAMES or entry.is_symlink() or not entry.is_dir():
                return False
            for art in entry.iterdir():
                if art.name.startswith((".tmp-", ".trash-")):
                    continue
                m = read_manifest(art) if ARTIFACT_NAME.fullmatch(art.name) and art.is_dir() else None
                if m is None or m.get("stage") != entry.name or not str(m.get("key", "")).startswith(art.name):
                    return False
                artifacts += 1
        return artifacts > 0

    def ensure(self) -> None:
        """Before the first write: the folder is checked, then created with its marker if need be."""
        if self._created:
            return
        self.check_own()
        self.root.mkdir(parents=True, exist_ok=True)
        marker = self.root / MARKER
        if not marker.exists():
            try:
                fd = os.open(marker, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666)
            except FileExistsError:
                pass  # another process created the store at the same moment
            else:
                with os.fdopen(fd, "w") as f:
                    f.write(MARKER_TEXT)
        self._created = True

    # --- reading -------------------------------------------------------------------------------------------
    def manifest(self, stage: str, key: str) -> dict | None:
        return read_manifest(self.path(stage, key))

    def has_manifest(self, stage: str, key: str) -> bool:
        return (self.path(stage, key) / MANIFEST).is_file()

    def prefetch(self, artifacts: Iterable[tuple[str, str]]) -> None:
        """Nothing to do here: a remote store lists the folders of artifacts a command is about to check."""

    def _stamps(self, art: Path) -> Path | None:
        # Only a store's own .cache is written to: checking a folder must never create one elsewhere.
        if not self.is_marked():
            return None
        return self.cache_dir / "verified" / art.parent.name / f"{art.name}.json"

    def check(self, stage: str, key: str, full: bool = False) -> Verdict:
        art = self.path(stage, key)
        return check_artifact(art, key, self._stamps(art), full)

    def check_dir(self, art: Path, key: str | None = None, full: bool = False) -> Verdict:
        return check_artifact(art, key, self._stamps(art), full)

    def latest_manifest(self, stage: str) -> dict | None:
        link = self.latest(stage)
        return read_manifest(link) if link.exists() else None

    def local_dir(self, stage: str, key: str) -> Path:
        """The artifact's files on this machine: here, where they are."""
        return self.path(stage, key)

    def latest_pointer(self, stage: str) -> str | None:
        """The key (16 hex digits) `latest/<stage>` points at, or None when there is no pointer."""
        link = self.latest(stage)
        if link.is_symlink():
            return Path(os.readlink(link)).name
        return link.resolve().name if link.exists() else None

    def load_manifest_of(self, stage: str, key16: str) -> tuple[dict | None, str | None]:
        return load_manifest(self.root / stage / key16)

    def latest_dir(self, stage: str) -> Path | None:
        link = self.latest(stage)
        return link.resolve() if link.exists() else None

    def artifact_bytes(self, art: Path) -> int:
        return sum(p.stat().st_size for p in art.rglob("*") if p.is_file())

    def damaged_bytes(self) -> int:
        return sum(p.stat().st_size for d in self.damaged() for p in d.rglob("*") if p.is_file())

    def find(self, stage: str, prefix: str) -> Path | None:
        """The one complete artifact of `stage` whose key starts with `prefix`; None for none or several."""
        folder = self.root / stage
        hits = [p for p in folder.glob(prefix[:KEY_CHARS] + "*") if self.check_dir(p).ok] if folder.is_dir() else []
        return hits[0] if len(hits) == 1 else None

    def stored(self, units: bool = False) -> Iterator[tuple[str, Path]]:
        """(stage, directory) of every artifact: `<stage>/<16 hex digits>/`, nothing else (`units`: the clip
        units' `<kind>/<key>/` too)."""
        if not self.root.is_dir():
            return
        kinds = set(STAGE_NAMES) | set(UNIT_KINDS) if units else STAGE_NAMES
        for stage_dir in sorted(self.root.iterdir()):
            if stage_dir.name not in kinds or stage_dir.is_symlink() or not stage_dir.is_dir():
                continue
            for art in sorted(stage_dir.iterdir()):
                if ARTIFACT_NAME.fullmatch(art.name) and art.is_dir() and not art.is_symlink():
                    yield stage_dir.name, art

    def damaged(self) -> list[Path]:
        """Artifacts moved aside as damaged, oldest first."""
        if not self.damaged_dir.is_dir():
            return []
        return sorted(p for p in self.damaged_dir.iterdir() if p.is_dir())

    # --- locks and claims ------------------------------------------------------------------------------------
    @contextlib.contextmanager
    def _flock(self, name: str) -> Iterator[None]:
        self.ensure()
        locks = self.root / ".locks"
        locks.mkdir(exist_ok=True)
        with open(locks / name, "a+") as f:
            fcntl.flock(f, fcntl.LOCK_EX)
            try:
                yield
            finally:
                fcntl.flock(f, fcntl.LOCK_UN)

    def lock(self, stage: str, key: str) -> contextlib.AbstractContextManager[None]:
        return self._flock(f"{stage}-{key[:KEY_CHARS]}.lock")

    def store_lock(self) -> contextlib.AbstractContextManager[None]:
        return self._flock("store.lock")

    @contextlib.contextmanager
    def claim(self, artifacts: Iterable[tuple[str, str]]) -> Iterator[None]:
        """While the block runs, gc leaves these (stage, key) artifacts alone, whatever its params.

        The claim is a file held under a shared flock: a claim whose process died is free to take, and gc
        drops it. It is written under the store lock, so a gc in progress finishes before a run starts.
        """
        entries = sorted({(stage, key[:KEY_CHARS]) for stage, key in artifacts})
        with self.store_lock():
            folder = self.root / ".claims"
            folder.mkdir(exist_ok=True)
            path = folder / f"{os.getpid()}-{uuid.uuid4().hex[:8]}.json"
            f = open(path, "w+")
            fcntl.flock(f, fcntl.LOCK_SH)
            json.dump(entries, f)
            f.flush()
        try:
            yield
        finally:
            path.unlink(missing_ok=True)
            f.close()

    def live_claims(self) -> set[tuple[str, str]]:
        """(stage, key prefix) claimed by running processes; claims of dead ones are removed. Call it with
        the store lock held."""
        claimed: set[tuple[str, str]] = set()
        folder = self.root / ".claims"
        if not folder.is_dir():
            return claimed
        for path in folder.glob("*.json"):
            try:
                f = open(path)
            except FileNotFoundError:
                continue  # its run just ended
            with f:
                try:
                    fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
                except BlockingIOError:
                    try:
                        claimed.update((s, k) for s, k in json.load(f))
                    except (ValueError, TypeError):
                        pass
                    continue
                path.unlink(missing_ok=True)
        return claimed

    # --- writing -------------------------------------------------------------------------------------------
    def new_tmp(self, stage: str, key: str) -> Path:
        """A fresh temporary directory; leftovers of killed runs for this key go first (we hold its lock)."""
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
        """Writes the manifest last, then moves the directory into place (replacing a forced-out one)."""
        _write_json(tmp / MANIFEST, manifest)
        final = self.path(stage, key)
        if final.exists():
            self.remove(final)
        os.rename(tmp, final)
        _fsync_dir(final.parent)
        stamps = self._stamps(final)
        if stamps is not None:
            remember(final, manifest["files"], stamps)
        return final

    def set_aside_damaged(self, stage: str, key: str, verdict: Verdict) -> Path:
        """Moves a damaged or incomplete artifact to .damaged/ (with a note of what was wrong) and returns
        where it went: it may hold the only copy of hours of training, so it is never deleted here."""
        self.damaged_dir.mkdir(exist_ok=True)
        stamp = time.strftime("%Y%m%dT%H%M%S")
        dest = self.damaged_dir / f"{stage}-{key[:KEY_CHARS]}-{stamp}-{uuid.uuid4().hex[:4]}"
        os.rename(self.path(stage, key), dest)
        (dest / "DAMAGED.txt").write_text(f"{stage} {key}\n{verdict.reason}\nset aside {now_iso()}\n")
        return dest

    def set_latest(self, stage: str, key: str) -> None:
        self.ensure()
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
    return load_manifest(art)[0]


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
