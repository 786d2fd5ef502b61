"""Runs one stage into the store, or reuses its finished artifact.

The stage's module gets a `StageContext` and writes its files into `ctx.out`; the engine records the manifest
and moves the directory into place. A failure (or a kill) leaves only a temporary directory, never an artifact
that a later run would take for finished work.
"""
from __future__ import annotations

import logging
import os
import shutil
import sys
import time
import traceback
from dataclasses import dataclass, field
from importlib import import_module
from pathlib import Path
from typing import Any, Callable, Iterable

from g2v import pipeline
from g2v.errors import StageError
from g2v.engine.plan import Plan
from g2v.engine.contents import describe_files
from g2v.engine.outputs import output_problems
from g2v.engine.store import now_iso, read_manifest
from g2v.engine.threads import apply_threads, choose_threads
from g2v.engine.units import run_units

log = logging.getLogger("g2v")


@dataclass
class StageContext:
    """What a stage sees: its own params, its inputs' directories, and where to write."""
    stage: str
    key: str
    params: dict[str, Any]
    inputs: dict[str, Path]
    out: Path
    runtime: dict[str, Any]
    threads: int | None = None   # torch threads the stage runs with (runtime.threads), None without torch
    tables: list[tuple[str, list[dict]]] = field(default_factory=list)
    markdown: list[tuple[str, str]] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)
    chosen: dict[str, dict[str, Any]] = field(default_factory=dict)
    # Clip units (g2v/perclip.py): how the engine runs them, and which clips this run computed.
    unit_runner: Callable | None = None
    file_hashes: dict[str, str] = field(default_factory=dict)   # raw file -> sha256, as the plan hashed them
    # Output file -> the manifest entry (and inode) of the checked file it is a hard link of: not re-hashed.
    linked: dict[str, dict] = field(default_factory=dict)
    units_ran: list[str] = field(default_factory=list)
    units_total: int = 0

    def clip_units(self, specs: list) -> dict[str, Path]:
        """Each clip unit's directory (clip -> path), computed unless complete in the store."""
        if self.unit_runner is None:
            raise RuntimeError(f"stage {self.stage}: no unit runner")
        paths, ran = self.unit_runner(specs)
        self.units_ran.extend(ran)
        self.units_total += len(specs)
        return paths

    def link_from_unit(self, unit: Path, name: str, dst: Path) -> None:
        """A clip unit's file `name` at this stage's path `dst`: a hard link where the file system has them (no
        second copy, and its hash is the unit manifest's, checked when the unit was found), else a copy."""
        try:
            os.link(unit / name, dst)
        except OSError:
            shutil.copyfile(unit / name, dst)
            return
        st = dst.stat()
        entry = next((f for f in (read_manifest(unit) or {}).get("files", []) if f["path"] == name), None)
        if entry is not None:
            self.linked[dst.relative_to(self.out).as_posix()] = {**entry, "ino": st.st_ino, "dev": st.st_dev}

    def input(self, name: str, output: str | None = None, **fields: str) -> Path:
        """An input stage's artifact folder, or with `output` one of its files by its catalog name
        (g2v/pipeline.py WRITES): ctx.input("preprocess", "frames"), ctx.input("ingest", "motion", clip=c)."""
        try:
            folder = self.inputs[name]
        except KeyError:
            raise KeyError(f"stage {self.stage} did not declare input '{name}'") from None
        return folder if output is None else pipeline.path(folder, name, output, **fields)

    def output(self, name: str, **fields: str) -> Path:
        """Where this stage writes its declared output `name` (its folder is made)."""
        path = pipeline.path(self.out, self.stage, name, **fields)
        path.parent.mkdir(parents=True, exist_ok=True)
        return path

    def input_manifest(self, name: str) -> dict:
        """An input artifact's manifest (its metrics and the sizes it chose), read through the store."""
        return read_manifest(self.input(name)) or {}

    @property
    def device(self) -> str:
        return str(self.runtime.get("device", "cpu"))

    @property
    def show_progress(self) -> bool:
        return bool(self.runtime.get("progress", True)) and sys.stderr.isatty()

    def log(self, message: str) -> None:
        log.info("[%s] %s", self.stage, message)

    def table(self, name: str, rows: list[dict]) -> None:
        """A small table for the Prefect UI (also kept in the manifest)."""
        self.tables.append((name, rows))

    def report(self, name: str, text: str) -> None:
        self.markdown.append((name, text))

    def warn(self, message: str) -> None:
        """A problem with the data that does not stop the stage: shown once, and kept in the manifest."""
        self.warnings.append(message)
        log.warning("[%s] warning: %s", self.stage, message)

    def choose(self, param: str, value: Any, rule: str) -> Any:
        """Record the value an `auto` param resolved to and the rule that chose it (manifest "chosen",
        `g2v show`, the report); returns the value."""
        self.chosen[param] = {"value": value, "rule": rule}
        return value


@dataclass
class StageResult:
    stage: str
    key: str
    status: str        # "ran" or "cached"
    seconds: float
    path: Path
    tables: list = field(default_factory=list)
    markdown: list = field(default_factory=list)


def execute(plan: Plan, name: str, force: bool = False,
            on_context: Callable[[StageContext], None] | None = None, slots: int = 1) -> StageResult:
    """The stage's artifact, computed unless complete in the store. `slots`: how many stages run at once on
    this machine (they share its cores: runtime.threads auto)."""
    store = plan.store
    sp = plan.stages[name]
    t0 = time.perf_counter()
    if not force and store.is_complete(name, sp.key):
        return StageResult(name, sp.key, "cached", time.perf_counter() - t0, store.path(name, sp.key))
    with store.lock(name, sp.key):
        # Another process may have finished it while we waited for the lock.
        verdict = store.check(name, sp.key)
        if not force and verdict.ok:
            return StageResult(name, sp.key, "cached", time.perf_counter() - t0, store.path(name, sp.key))
        if verdict.state in ("unreadable", "incomplete", "damaged"):
            where = store.set_aside_damaged(name, sp.key, verdict)
            log.warning("[%s] %s; moved to %s and recomputing", name, verdict.reason, where)
        # The inputs are read next: they must still be what their manifests say (a stat each when unchanged).
        for i, k in sp.inputs.items():
            v = store.check(i, k)
            if not v.ok:
                raise StageError(f"stage {name}: input {i} ({k[:8]}): {v.reason}; rerun to recompute it")
        tmp = store.new_tmp(name, sp.key)
        ctx = StageContext(
            stage=name, key=sp.key, params=sp.section_params,
            inputs={i: store.local_dir(i, k) for i, k in sp.inputs.items()}, out=tmp,
            runtime=dict(plan.params.get("runtime", {})),
            unit_runner=lambda specs: run_units(store, specs), file_hashes=dict(sp.files),
        )
        if on_context is not None:
            on_context(ctx)
        started, started_unix = now_iso(), time.time()
        t_run = time.perf_counter()
        try:
            module = import_module(pipeline.stage(name).module)
            threads_rule = None
            if "torch" in sys.modules:  # the stages that compute with torch import it at module level
                ctx.threads, threads_rule = choose_threads(ctx.runtime.get("threads", "auto"), slots)
                apply_threads(ctx.threads)
            t_run = time.perf_counter()
            metrics = module.run(ctx) or {}
            problems = output_problems(pipeline.stage(name), tmp)
            if problems:
                raise StageError(f"stage {name}: its files differ from its outputs in g2v/pipeline.py (WRITES): "
                                 + "; ".join(problems))
        except BaseException as e:
            shutil.rmtree(tmp, ignore_errors=True)
            if isinstance(e, Exception) and not isinstance(e, StageError):
                raise StageError(failure_line(name, e)) from e
            raise
        duration = time.perf_counter() - t_run
        manifest = {
            "stage": name,
            "key": sp.key,
            "params": sp.params,
            "inputs": sp.inputs,
            "code_hash": sp.code,
            "code_files": sp.code_files,
            "raw_files": sp.files,
            "started": started,
            "finished": now_iso(),
            "duration_s": round(duration, 3),
            # To the millisecond: when stages on a cluster overlapped.
            "started_unix": round(started_unix, 3), "finished_unix": round(time.time(), 3),
            "metrics": metrics,
            "warnings": ctx.warnings,
            "chosen": ctx.chosen,
            **({"clip_units": {"total": ctx.units_total, "computed": ctx.units_ran}} if ctx.units_total else {}),
            # How it ran, not what it computed: not part of the key.
            "runtime": {"device": ctx.device, "threads": ctx.threads, "threads_rule": threads_rule},
            "tables": {n: rows for n, rows in ctx.tables},
            "files": describe_files(tmp, ctx.linked),
        }
        final = store.commit(name, sp.key, tmp, manifest)
    return StageResult(name, sp.key, "ran", time.perf_counter() - t0, final, ctx.tables, ctx.markdown)


def run_stage(plan: Plan, name: str, force: bool = False, slots: int = 1) -> StageResult:
    """execute, then point artifacts/latest/<stage> at the artifact: what every way of running a stage does
    (run_stages, the Prefect tasks, the Dask tasks)."""
    result = execute(plan, name, force=force, slots=slots)
    plan.store.set_latest(name, result.key)
    return result


def run_stages(plan: Plan, force: Iterable[str] = (), report: Callable[[StageResult], None] | None = None
               ) -> list[StageResult]:
    """All stages in DAG order without Prefect (tests, experiments, and the nothing-to-do path of the CLI),
    with the plan's artifacts claimed against a concurrent `g2v gc`.

    When every stage is complete already, nothing is claimed: the run reads no artifact's files (only
    compares them with their stamps) and only points `latest/` at them, and a claim on a remote store costs
    a lease and a handful of requests. Otherwise the claim is taken first and every stage checked again under
    it, so an artifact that a gc removed in between is recomputed, never read half gone."""
    force = set(force)
    if not force:
        cached = []
        for name in plan.order:
            sp, t0 = plan.stages[name], time.perf_counter()
            if not plan.store.is_complete(name, sp.key):
                break
            cached.append(StageResult(name, sp.key, "cached", time.perf_counter() - t0,
                                      plan.store.path(name, sp.key)))
        else:
            for r in cached:
                plan.store.set_latest(r.stage, r.key)
                if report:
                    report(r)
            return cached
    results = []
    with plan.store.claim(plan.artifacts):
        for name in plan.order:
            r = run_stage(plan, name, force=name in force)
            results.append(r)
            if report:
                report(r)
    return results


def format_result(r: StageResult) -> str:
    return f"{r.stage:<16} {r.status:<7} {r.key[:8]}  {r.seconds:7.2f}s"


def failure_line(name: str, exc: BaseException) -> str:
    last = traceback.extract_tb(exc.__traceback__)[-1:] if exc.__traceback__ else []
    where = f" ({Path(last[0].filename).name}:{last[0].lineno})" if last else ""
    return f"stage {name} failed: {type(exc).__name__}: {exc}{where}"
