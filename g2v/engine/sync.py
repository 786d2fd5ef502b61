"""`g2v push` and `g2v pull`: artifacts copied between two stores (local and remote), like a DVC remote.

Only artifacts the destination lacks (no manifest for that stage and key) move, the clip units of ingest and
preprocess (g2v/perclip.py) with the stages' artifacts, so that a moved store recomputes nothing a local one
would not. Whether the destination has one is read from its listing, so a push or pull with nothing to move
costs one listing. Each artifact that moves is checked against its manifest at the source first and committed
at the destination the destination's way (rename locally, files-then-create-only-manifest remotely), under the
destination's lock for that key. A `latest/` pointer is copied only where the destination has none, so a push
never changes what another machine last ran.
"""
from __future__ import annotations

import os
import shutil
from dataclasses import dataclass, field
from pathlib import Path


@dataclass
class Transfer:
    moved: list[tuple[str, str, int]] = field(default_factory=list)     # (stage, key prefix, bytes)
    present: int = 0                                                  # already at the destination
    skipped: list[tuple[str, str, str]] = field(default_factory=list)  # (stage, key prefix, why): not intact


def _place(src: Path, dst: Path) -> None:
    dst.parent.mkdir(parents=True, exist_ok=True)
    try:
        os.link(src, dst)   # same disk: no second copy of a model
    except OSError:
        shutil.copy2(src, dst)


def transfer(src, dst) -> Transfer:
    out = Transfer()
    dst.check_own()
    for stage, art in list(src.stored(units=True)):
        if dst.has_manifest(stage, art.name):
            out.present += 1
            continue
        manifest = src.manifest(stage, art.name)
        verdict = src.check_dir(art) if manifest is not None else None
        if verdict is None or not verdict.ok:
            out.skipped.append((stage, art.name, verdict.reason if verdict else "no manifest (unfinished)"))
            continue
        files = src.local_dir(stage, art.name)
        key = manifest["key"]
        with dst.lock(stage, key):
            if dst.has_manifest(stage, art.name):   # another push got there first
                out.present += 1
                continue
            tmp = dst.new_tmp(stage, key)
            for f in manifest["files"]:
                _place(files / f["path"], tmp / f["path"])
            dst.commit(stage, key, tmp, manifest)
        out.moved.append((stage, art.name, verdict.bytes))
    for stage in sorted({s for s, _ in src.stored()}):
        pointed = src.latest_pointer(stage)
        if pointed is not None and dst.latest_pointer(stage) is None and dst.has_manifest(stage, pointed):
            dst.set_latest(stage, pointed)
    return out
