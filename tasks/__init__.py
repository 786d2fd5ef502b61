"""Prefect tasks: one per pipeline stage, each a thin wrapper over the engine's `execute`.

Prefect's own result cache is off (NO_CACHE): it hashes paths as strings and cannot see a deleted file, so the
content-addressed store decides what is reused. A task run is still recorded for every stage, cached or not.
"""
from __future__ import annotations

from prefect import task
from prefect.artifacts import create_markdown_artifact, create_table_artifact
from prefect.cache_policies import NO_CACHE

from g2v import pipeline
from g2v.engine.plan import Plan
from g2v.engine.runner import StageResult, format_result, run_stage


def _artifact_key(stage: str, name: str) -> str:
    return "".join(c if c.isalnum() else "-" for c in f"{stage}-{name}".lower())


def _make_task(name: str):
    @task(name=name, cache_policy=NO_CACHE, retries=0, log_prints=False)
    def stage_task(plan: Plan, force: bool = False) -> StageResult:
        result = run_stage(plan, name, force=force)
        print(format_result(result), flush=True)
        for table_name, rows in result.tables:
            if rows:
                create_table_artifact(table=rows, key=_artifact_key(name, table_name),
                                      description=f"{name}: {table_name}")
        for md_name, text in result.markdown:
            create_markdown_artifact(markdown=text, key=_artifact_key(name, md_name),
                                     description=f"{name}: {md_name}")
        return result

    return stage_task


STAGE_TASKS = {s.name: _make_task(s.name) for s in pipeline.STAGES}


# --- tasks for a Dask cluster (runtime.executor: dask) ------------------------------------------------------
# They take plain values (the params as loaded, the store's path, keys, a clip unit's spec) and return small
# dicts: the plan is rebuilt on the worker from the same params, and its key for the stage must be the key the
# flow planned (a worker with other code would compute another key, and is refused). Tensors and DataFrames
# never travel: the store is shared, each stage reads its inputs from it.

def _slots_here() -> int:
    """How many tasks run at once on this machine: the threads of the Dask workers on this worker's host
    (their torch threads share its cores: runtime.threads auto)."""
    try:
        from distributed import get_worker
        worker = get_worker()
    except (ImportError, ValueError):
        return 1
    try:
        host = worker.address.rsplit(":", 1)[0]
        workers = worker.client.scheduler_info(n_workers=-1)["workers"]
        n = sum(int(w.get("nthreads", 1)) for addr, w in workers.items() if addr.rsplit(":", 1)[0] == host)
        return max(1, n)
    except Exception:  # an older scheduler, a closed client: a worker of its own
        return max(1, int(getattr(worker.state, "nthreads", 1)))


@task(name="stage", cache_policy=NO_CACHE, retries=0, log_prints=False)
def stage_on_worker(params: dict, store: str, name: str, key: str, force: bool = False) -> dict:
    from g2v.engine.location import open_store
    from g2v.engine.plan import build_plan

    plan = build_plan(params, open_store(store, params.get("runtime")), until=name)
    if plan.key(name) != key:
        raise RuntimeError(f"stage {name}: this worker computes key {plan.key(name)[:8]}, the flow planned "
                           f"{key[:8]}: its code or files differ from the flow's")
    result = run_stage(plan, name, force=force, slots=_slots_here())
    print(format_result(result), flush=True)
    return {"stage": name, "key": result.key, "status": result.status, "seconds": result.seconds,
            "path": str(result.path)}


@task(name="clips", cache_policy=NO_CACHE, retries=0, log_prints=False)
def clip_units_on_worker(store: str, specs: list, runtime: dict | None = None) -> dict:
    """A batch of clip units (g2v/perclip.py UnitSpec: plain values), one after the other."""
    from g2v.engine.location import open_store
    from g2v.engine.units import run_units

    paths, ran = run_units(open_store(store, runtime), specs)
    return {"computed": ran, "paths": {clip: str(p) for clip, p in paths.items()}}
