"""Runs clip units (g2v/perclip.py) into the store: `<kind>/<key>/` directories finished by a manifest, as a
stage's artifact, under the same per-key lock, temporary directory and rename (a kill leaves no unit that a
later run takes for finished work). The store's location is the Store's business: nothing here assumes more
than its path, lock, check and commit.
"""
from __future__ import annotations

import logging
import shutil
import time
from pathlib import Path
from typing import Iterable

from g2v.engine.contents import describe_files
from g2v.engine.store import Store, now_iso
from g2v.perclip import UNIT_FUNCTIONS, UnitSpec, unit_code

log = logging.getLogger("g2v")


def unit_done(store: Store, spec: UnitSpec) -> bool:
    return store.is_complete(spec.kind, spec.key)


def run_unit(store: Store, spec: UnitSpec) -> tuple[Path, str]:
    """(the unit's directory on this machine, "ran" or "cached")."""
    if store.is_complete(spec.kind, spec.key):
        return store.local_dir(spec.kind, spec.key), "cached"
    with store.lock(spec.kind, spec.key):
        verdict = store.check(spec.kind, spec.key)
        if verdict.ok:
            return store.local_dir(spec.kind, spec.key), "cached"
        if verdict.state in ("unreadable", "incomplete", "damaged"):
            where = store.set_aside_damaged(spec.kind, spec.key, verdict)
            log.warning("[%s %s] %s; moved to %s and recomputing", spec.kind, spec.clip, verdict.reason, where)
        tmp = store.new_tmp(spec.kind, spec.key)
        started, t0 = now_iso(), time.perf_counter()
        try:
            metrics = UNIT_FUNCTIONS[spec.kind](spec, tmp) or {}
        except BaseException:
            shutil.rmtree(tmp, ignore_errors=True)
            raise
        manifest = {"stage": spec.kind, "unit": spec.kind, "clip": spec.clip, "key": spec.key,
                    "inputs": spec.inputs, "args": spec.args, "code_hash": unit_code(), "started": started,
                    "finished": now_iso(), "duration_s": round(time.perf_counter() - t0, 3),
                    "metrics": metrics, "files": describe_files(tmp)}
        final = store.commit(spec.kind, spec.key, tmp, manifest)
    return final, "ran"


def run_units(store: Store, specs: Iterable[UnitSpec]) -> tuple[dict[str, Path], list[str]]:
    """Every unit, one after the other: (clip -> directory, the clips computed rather than reused)."""
    paths, ran = {}, []
    for spec in specs:
        paths[spec.clip], status = run_unit(store, spec)
        if status == "ran":
            ran.append(spec.clip)
    return paths, ran
