"""Runs an experiment: plans every point, runs those not yet done, records them and writes the results.

A point is done when every stage of its plan is complete in the store; done points are skipped, so rerunning
an interrupted experiment picks up where it stopped, and within a point the store skips finished stages. Points
run one after another in this process through g2v.engine.runner.run_stages (Prefect is not started); with
`workers` they run through the Prefect flow in flows/experiment.py, each point in a child process
(g2v/experiments/worker.py says why not a thread).

At the end it prints the results table and what sharing saved: the sum of stage times if nothing were shared
(for each point, every stage's duration_s from the manifests of that point's artifacts) against the time of
the distinct artifacts and this invocation's wall time.
"""
from __future__ import annotations

import dataclasses
import json
import os
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Any, Callable

from g2v import params as P
from g2v.engine import runner
from g2v.engine.plan import Plan, build_plan
from g2v.engine.store import Store, now_iso
from g2v.errors import ParamError
from g2v.experiments import results as R
from g2v.experiments.grid import Point, resolve, varied_keys
from g2v.experiments.record import Definition, ExperimentDir
from g2v.experiments.worker import ERROR_PREFIX, STAGE_PREFIX

Printer = Callable[[str], None]


@dataclasses.dataclass
class PlannedPoint:
    index: int
    point: Point
    params: dict
    plan: Plan
    values: dict[str, Any]  # varied key -> this point's value (after the params file and base overrides)
    until: str | None = None

    @property
    def label(self) -> str:
        if self.point.name == " ".join(self.point.overrides):
            return self.point.name
        return f"{self.point.name} ({' '.join(self.point.overrides) or 'no overrides'})"

    @property
    def keys(self) -> dict[str, str]:
        return {n: sp.key for n, sp in self.plan.stages.items()}


@dataclasses.dataclass
class PointOutcome:
    status: str               # done | failed | pending (interrupted)
    ran: int = 0
    cached: int = 0
    seconds: float = 0.0
    error: str | None = None
    stages: list[dict] = dataclasses.field(default_factory=list)


def plan_points(definition: Definition, store: Store) -> list[PlannedPoint]:
    """Every point's params and plan; bad keys or values fail here, before anything runs."""
    resolved = resolve(definition.points, definition.params_file, definition.base)
    varied = varied_keys(definition.points)
    out = []
    for i, (point, params) in enumerate(zip(definition.points, resolved)):
        plan = build_plan(params, store, until=definition.until)
        values = {k: P.get(params, k) for k in varied}
        out.append(PlannedPoint(i, point, params, plan, values, definition.until))
    return out


def is_done(plan: Plan) -> bool:
    return all(plan.store.is_complete(n, sp.key) for n, sp in plan.stages.items())


def stage_seconds(plan: Plan) -> dict[tuple[str, str], float]:
    """(stage, key) -> the duration_s its manifest records, for the plan's finished artifacts."""
    out = {}
    for n, sp in plan.stages.items():
        m = plan.store.manifest(n, sp.key) if plan.store.is_complete(n, sp.key) else None
        if m is not None:
            out[(n, sp.key)] = float(m.get("duration_s", 0.0))
    return out


def replan(pp: PlannedPoint) -> None:
    """Keys as of now: code edited since the experiment started changes the keys of the points still to run."""
    pp.plan = build_plan(pp.params, pp.plan.store, until=pp.until)


def with_keys(plan: Plan, keys: dict[str, str]) -> Plan:
    """The plan under the keys a child process ran it with (it planned the point itself)."""
    stages = {n: dataclasses.replace(sp, key=keys.get(n, sp.key)) for n, sp in plan.stages.items()}
    return Plan(plan.params, plan.store, stages)


def run_in_process(pp: PlannedPoint) -> PointOutcome:
    """The sequential path: run_stages in this process; a failed stage fails the point, not the experiment."""
    replan(pp)
    t0 = time.perf_counter()
    done: list[runner.StageResult] = []
    try:
        runner.run_stages(pp.plan, report=done.append)
    except Exception as e:  # KeyboardInterrupt is not one: it stops the experiment
        return _outcome("failed", done, time.perf_counter() - t0, f"{type(e).__name__}: {e}")
    return _outcome("done", done, time.perf_counter() - t0)


def _outcome(status: str, results: list[runner.StageResult], seconds: float, error: str | None = None
             ) -> PointOutcome:
    stages = [{"stage": r.stage, "key": r.key, "status": r.status, "seconds": round(r.seconds, 3)}
              for r in results]
    ran = sum(r.status == "ran" for r in results)
    return PointOutcome(status, ran, len(results) - ran, seconds, error, stages)


def child_env(workers: int) -> dict[str, str]:
    """The project importable in the child, and torch's threads split between the workers unless set."""
    env = dict(os.environ)
    project = str(Path(__file__).resolve().parents[2])
    env["PYTHONPATH"] = os.pathsep.join([project, *filter(None, [env.get("PYTHONPATH")])])
    env.setdefault("OMP_NUM_THREADS", str(max(1, (os.cpu_count() or 1) // workers)))
    return env


def run_in_child(pp: PlannedPoint, workers: int) -> PointOutcome:
    """The parallel path: the point's stages in `python -m g2v.experiments.worker`."""
    job = {"params": pp.params, "store": pp.plan.store.location, "until": pp.until}
    t0 = time.perf_counter()
    proc = subprocess.run([sys.executable, "-m", "g2v.experiments.worker"], input=json.dumps(job, default=str),
                          capture_output=True, text=True, env=child_env(workers))
    seconds = time.perf_counter() - t0
    stages = [json.loads(line[len(STAGE_PREFIX):]) for line in proc.stdout.splitlines()
              if line.startswith(STAGE_PREFIX)]
    ran = sum(s["status"] == "ran" for s in stages)
    cached = sum(s["status"] == "cached" for s in stages)
    if proc.returncode == 0:
        pp.plan = with_keys(pp.plan, {s["stage"]: s["key"] for s in stages})
        return PointOutcome("done", ran, cached, seconds, None, stages)
    errors = [line[len(ERROR_PREFIX):] for line in proc.stderr.splitlines() if line.startswith(ERROR_PREFIX)]
    error = errors[-1] if errors else (proc.stderr.strip().splitlines() or [f"exit status {proc.returncode}"])[-1]
    return PointOutcome("pending" if proc.returncode == 130 else "failed", ran, cached, seconds, error, stages)


class ExperimentRun:
    """One invocation: the record it keeps up to date and the lines it prints."""

    def __init__(self, definition: Definition, folder: ExperimentDir, store: Store, out: Printer = print,
                 title_note: str = ""):
        self.definition = definition
        self.folder = folder
        self.store = store
        self.out = out
        self.note = title_note
        self.points: list[PlannedPoint] = []
        self.record: dict[str, Any] = {}
        self._lock = threading.Lock()
        self._ran_now = 0

    # --- bookkeeping -------------------------------------------------------------------------------------
    def _point_entry(self, pp: PlannedPoint, old: dict | None) -> dict[str, Any]:
        entry = {"name": pp.point.name, "overrides": list(pp.point.overrides), "values": pp.values,
                 "keys": pp.keys, "status": "done" if is_done(pp.plan) else "pending", "error": None,
                 "ran": 0, "cached": 0, "seconds": None, "stages": []}
        if old is not None and old.get("keys") == entry["keys"]:
            # Same work as last time: keep its account (wall time, failure) unless the store says done now.
            for k in ("ran", "cached", "seconds", "error", "stages"):
                entry[k] = old.get(k, entry[k])
            if entry["status"] != "done" and old.get("status") == "failed":
                entry["status"] = "failed"
        return entry

    def plan(self) -> None:
        """Plans every point: a bad key or value fails here, before the folder is touched."""
        self.points = plan_points(self.definition, self.store)

    def start(self, force_new: bool) -> None:
        """Checks the stored definition and writes the record; call with the folder's lock held."""
        if not self.points:
            self.plan()
        existing = self.folder.definition()
        if existing is not None:
            diff = self.definition.differences(existing)
            if diff and not force_new:
                raise ParamError(f"experiment {self.folder.name!r} exists with another definition ("
                                 + "; ".join(diff) + f"): use --force-new to replace {self.folder.json_path}, "
                                 "or choose another name")
            if diff:
                self.folder.clear_results()
        old = self.folder.load() or {}
        old_points = {p["name"]: p for p in old.get("points", [])}
        self.record = {
            "name": self.folder.name,
            "created": old.get("created", now_iso()),
            "updated": now_iso(),
            "store": self.store.location,
            "definition": self.definition.to_json(),
            "points": [self._point_entry(pp, old_points.get(pp.point.name)) for pp in self.points],
            "runs": old.get("runs", []),
        }
        self.save()

    def finish_point(self, pp: PlannedPoint, outcome: PointOutcome) -> None:
        with self._lock:
            entry = self.record["points"][pp.index]
            self._ran_now += outcome.ran
            entry.update(keys=pp.keys, status=outcome.status, error=outcome.error, ran=outcome.ran,
                         cached=outcome.cached, seconds=round(outcome.seconds, 3), stages=outcome.stages)
            self.save()
            self.out(self.point_line(pp, outcome))

    def point_line(self, pp: PlannedPoint, outcome: PointOutcome, note: str = "") -> str:
        n = len(self.points)
        line = (f"[{pp.index + 1}/{n}] {pp.label:<40} ran {outcome.ran:>2}  cached {outcome.cached:>2}  "
                f"{outcome.seconds:7.2f}s")
        if note:
            line += f"  {note}"
        if outcome.status == "failed":
            line += f"  FAILED: {outcome.error}"
        elif outcome.status == "pending":
            line += "  interrupted"
        return line

    def save(self) -> None:
        self.record["updated"] = now_iso()
        self.folder.save(self.record)
        self.write_results()

    def results(self):
        rows = [{"point": pp.point.name, "status": self.record["points"][pp.index]["status"],
                 "values": pp.values, "metrics": R.point_metrics(pp.plan)} for pp in self.points]
        return R.results_frame(rows, varied_keys(self.definition.points))

    def write_results(self) -> None:
        varied = varied_keys(self.definition.points)
        R.write_results(self.results(), varied, self.folder.results_parquet, self.folder.results_md,
                        f"Experiment {self.folder.name}", self.note)

    # --- running -------------------------------------------------------------------------------------------
    def run(self, workers: int | None = None, parallel: Callable | None = None) -> int:
        """Runs every point not yet done; returns the number of failed points. With `workers`, `parallel`
        runs them (name, points, workers, run_point): the CLI passes in the Prefect flow of flows/experiment.py,
        so this Prefect-free package never imports flows/."""
        t0 = time.perf_counter()
        started = now_iso()
        todo = []
        for pp in self.points:
            if self.record["points"][pp.index]["status"] == "done":
                self.out(self.point_line(pp, PointOutcome("done", 0, len(pp.plan.order)), "(already in the store)"))
            else:
                todo.append(pp)
        try:
            if workers is None:
                for pp in todo:
                    self.finish_point(pp, run_in_process(pp))
            elif todo:
                if parallel is None:
                    raise ValueError("running points in parallel needs a runner (g2v experiment --workers)")
                from g2v.engine.prefect_env import configure
                self.store.ensure()  # Prefect's home goes inside the store, which must exist first
                configure(self.store.prefect_home)  # before Prefect is first imported
                parallel(self.folder.name, todo, workers,
                         lambda pp: self.finish_point(pp, run_in_child(pp, workers)))
        finally:
            wall = time.perf_counter() - t0
            with self._lock:
                self.record["runs"].append({
                    "started": started, "finished": now_iso(), "wall_s": round(wall, 3), "workers": workers,
                    "points_run": len(todo), "stages_ran": self._ran_now})
                self.save()
        self.out("")
        self.out(R.results_markdown(self.results(), varied_keys(self.definition.points),
                                    f"Experiment {self.folder.name}", self.note).rstrip())
        self.out("")
        self.out(self.saving_line(wall))
        return sum(e["status"] == "failed" for e in self.record["points"])

    def saving_line(self, wall: float) -> str:
        per_point = [stage_seconds(pp.plan) for pp in self.points]
        unshared = sum(sum(s.values()) for s in per_point)
        distinct: dict[tuple[str, str], float] = {}
        for s in per_point:
            distinct.update(s)
        return (f"sum of stage times if nothing were shared: {unshared:.1f}s over {len(self.points)} points; "
                f"distinct artifacts: {sum(distinct.values()):.1f}s ({len(distinct)} artifacts); "
                f"wall time of this run: {wall:.1f}s; results in {self.folder.path}")


def list_points(definition: Definition, folder: ExperimentDir, store: Store) -> list[str]:
    """One line per point: done or pending (from the store), its overrides; nothing runs, nothing is written."""
    points = plan_points(definition, store)
    lines = []
    existing = folder.definition()
    if existing is not None and definition.differences(existing):
        lines.append(f"(not the stored definition of {folder.name!r}: "
                     + "; ".join(definition.differences(existing)) + ")")
    for pp in points:
        state = "done" if is_done(pp.plan) else "pending"
        lines.append(f"[{pp.index + 1}/{len(points)}] {state:<8} {pp.label}")
    n_done = sum(is_done(pp.plan) for pp in points)
    lines.append(f"{n_done} of {len(points)} points done (store {store.location})")
    return lines
