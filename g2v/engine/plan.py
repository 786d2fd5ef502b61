"""Keys of every stage for a set of params, and why a stage is (not) up to date.

A stage's key is the sha256 of: its name, the params it reads, the hash of the code it runs, the keys of its
input stages, the names and paths of its outputs (g2v/pipeline.py WRITES) and, for stages that read raw files,
their content hashes. Nothing here imports torch or Prefect.
"""
from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass, field
from importlib import import_module
from pathlib import Path
from typing import Any

from g2v import params as P
from g2v import pipeline
from g2v.engine import codehash
from g2v.engine.codehash import code_files, code_hash
from g2v.engine.filehash import FileHasher
from g2v.engine.store import KEY_CHARS, Store


@dataclass
class StagePlan:
    name: str
    key: str
    inputs: dict[str, str]          # input stage -> its key
    params: dict[str, Any]          # flattened "section.key" -> value, only what the stage reads
    code: str
    code_files: dict[str, str]
    files: dict[str, str] = field(default_factory=dict)  # raw file -> content hash
    section_params: dict[str, Any] = field(default_factory=dict)  # nested, handed to the stage
    units: list = field(default_factory=list)   # its clip units (g2v/perclip.py UnitSpec), where known


@dataclass
class Plan:
    params: dict
    store: Store
    stages: dict[str, StagePlan]    # in DAG order

    @property
    def order(self) -> list[str]:
        return list(self.stages)

    def key(self, stage: str) -> str:
        return self.stages[stage].key

    @property
    def artifacts(self) -> list[tuple[str, str]]:
        """(stage, key) of everything this plan reads or writes: what a run of it claims against gc."""
        return [(name, sp.key) for name, sp in self.stages.items()]


def _declared(params: dict, declared: tuple[str, ...]) -> tuple[dict, dict]:
    """The params a stage reads, flattened for the key and nested for the stage."""
    flat: dict[str, Any] = {}
    nested: dict[str, Any] = {}
    for d in declared:
        value = P.get(params, d)
        parts = d.split(".")
        node = nested
        for part in parts[:-1]:
            node = node.setdefault(part, {})
        node[parts[-1]] = value
        if isinstance(value, dict) and d not in P.OPEN_MAPPINGS:
            flat.update(P.flatten(value, d + "."))
        else:
            flat[d] = value
    return flat, nested


def _hash_json(obj: Any) -> str:
    return hashlib.sha256(json.dumps(obj, sort_keys=True, default=str).encode()).hexdigest()


def raw_files(stage: pipeline.Stage, params: dict, hasher: FileHasher) -> dict[str, str]:
    if stage.files is None:
        return {}
    mod, fn = stage.files.split(":")
    paths: list[Path] = getattr(import_module(mod), fn)(params, stage.name)
    return {str(p): hasher.hash(p) for p in paths}


def build_plan(params: dict, store: Store, until: str | None = None) -> Plan:
    stages = pipeline.STAGES
    if until is not None:
        pipeline.stage(until)  # a clear error for an unknown name
        keep = set(pipeline.ancestors(until, stages)) | {until}
        stages = tuple(s for s in stages if s.name in keep)
    store.check_own()
    hasher = FileHasher(store.cache_dir / "filehash.json")
    codehash.load_import_cache(store.cache_dir / "imports.json")
    planned: dict[str, StagePlan] = {}
    for s in stages:
        if codehash.module_file(s.module) is None:
            # A mistyped module would hash as no code at all, and fail only when the stage came to run.
            raise ValueError(f"stage {s.name}: its module {s.module} (g2v/pipeline.py) does not exist")
        flat, nested = _declared(params, s.params)
        files = code_files(s.module)
        chash = code_hash(files)
        inputs = {i: planned[i].key for i in s.inputs}
        raw = raw_files(s, params, hasher)
        key = _hash_json({"stage": s.name, "params": flat, "code": chash, "inputs": inputs, "files": raw,
                          "writes": pipeline.writes_key(s.name)})
        units = []
        if s.units is not None:
            mod, fn = s.units.split(":")
            units = getattr(import_module(mod), fn)(params, s.name, raw, planned)
        planned[s.name] = StagePlan(s.name, key, inputs, flat, chash, files, raw, nested, units)
    if store.is_marked():  # a folder that is not (yet) a store gets no .cache of ours
        hasher.save()
        codehash.save_import_cache(store.cache_dir / "imports.json")
    plan = Plan(params, store, planned)
    store.prefetch(plan.artifacts)   # a remote store lists these artifacts' folders at once
    return plan


def _short(v: Any) -> str:
    text = json.dumps(v, default=str)
    return text if len(text) <= 60 else text[:57] + "..."


def stale_reasons(plan: Plan, name: str) -> list[str]:
    """Empty when the stage's artifact is complete and intact; else why not, against the artifact the last
    run used."""
    sp = plan.stages[name]
    verdict = plan.store.check(name, sp.key)
    if verdict.ok:
        return []
    if verdict.state != "missing":
        return [verdict.reason]
    pointed = plan.store.latest_pointer(name)
    if pointed is None:
        return ["artifact missing (never run)"]
    last, problem = plan.store.load_manifest_of(name, pointed)
    if problem is not None:
        return [f"artifact missing; the last run's manifest is unreadable: {problem}"]
    if last is None:
        same = pointed == sp.key[:KEY_CHARS]
        return ["artifact missing (deleted)" if same else
                "artifact missing (the last run's artifact is gone too: nothing to compare with)"]
    reasons: list[str] = []
    if last.get("key") == sp.key:
        return ["artifact missing or incomplete (deleted or truncated files)"]
    old = last.get("params", {})
    for k in sorted(set(old) | set(sp.params)):
        if old.get(k, "<unset>") != sp.params.get(k, "<unset>"):
            reasons.append(f"param {k}: {_short(old.get(k, '<unset>'))} -> {_short(sp.params.get(k, '<unset>'))}")
    if last.get("code_hash") != sp.code:
        old_files = last.get("code_files", {})
        changed = sorted(f for f in set(old_files) | set(sp.code_files)
                         if old_files.get(f) != sp.code_files.get(f))
        reasons.append("code changed: " + (", ".join(changed) if changed else "(unknown files)"))
    old_inputs = last.get("inputs", {})
    for i, k in sp.inputs.items():
        if old_inputs.get(i) != k:
            reasons.append(f"input {i} changed")
    old_raw = last.get("raw_files", {})
    if old_raw != sp.files:
        changed = sorted(f for f in set(old_raw) | set(sp.files) if old_raw.get(f) != sp.files.get(f))
        shown = ", ".join(Path(f).name for f in changed[:5]) + (" ..." if len(changed) > 5 else "")
        reasons.append(f"raw files changed ({len(changed)}): {shown}")
    return reasons or ["artifact missing for this key"]


def pending_units(plan: Plan, name: str) -> list:
    """The stage's clip units that a run would compute (not complete in the store)."""
    from g2v.engine.units import unit_done
    return [u for u in plan.stages[name].units if not unit_done(plan.store, u)]


def unit_reasons(plan: Plan, name: str) -> list[str]:
    units = plan.stages[name].units
    if not units:
        return []
    todo = [u.clip for u in pending_units(plan, name)]
    if not todo:
        return [f"clips: all {len(units)} cached; only the merge runs"]
    shown = ", ".join(todo[:10]) + (f" ... (+{len(todo) - 10})" if len(todo) > 10 else "")
    return [f"clips to compute: {len(todo)} of {len(units)}: {shown}"]


def status(plan: Plan) -> list[dict]:
    out = []
    for name, sp in plan.stages.items():
        reasons = stale_reasons(plan, name)
        if reasons:
            reasons += unit_reasons(plan, name)
        out.append({"stage": name, "up_to_date": not reasons, "key": sp.key, "reasons": reasons})
    return out
