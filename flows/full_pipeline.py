"""The `full-pipeline` flow: every stage of g2v.pipeline.STAGES, one Prefect task each.

ingest -> preprocess -> dae -> encode -> vqvae -> chunk -> translator -> generate -> evaluate, with the
baselines and the FGD extractor beside them. The engine decides what is cached; this file only wires.

runtime.executor local (the default): the stages run one after the other in this process, as always.
runtime.executor dask: on prefect-dask's DaskTaskRunner, a LocalCluster started for the run or the scheduler
at runtime.dask_address. Each clip unit of ingest and preprocess is a task (g2v/perclip.py), each stage a task
that waits for its inputs' tasks only, so stages that do not depend on each other run at the same time.
"""
from __future__ import annotations

import logging

from prefect import flow
from prefect.futures import wait

from g2v.engine.plan import pending_units
from g2v.engine.units import unit_done
from g2v.engine.session import open_plan
from g2v.perclip import specs_from_ingest
from tasks import STAGE_TASKS, clip_units_on_worker, stage_on_worker

# Clip units go to the workers in batches: a Prefect task run costs tens of milliseconds of its own.
UNIT_BATCHES = 8
MAX_UNITS_PER_TASK = 4


@flow(name="full-pipeline", log_prints=False, validate_parameters=False)
def full_pipeline(params_file: str | None = None, overrides: list[str] | None = None,
                  store: str = "artifacts", until: str | None = None, force: list[str] | None = None) -> dict:
    plan = open_plan(params_file, overrides or [], store, until)
    force = list(force or [])
    with plan.store.claim(plan.artifacts):  # what this run reads and writes is not `g2v gc`'s to remove
        if plan.params["runtime"].get("executor", "local") == "dask":
            runner = dask_runner(plan.params["runtime"], len(plan.order))
            return on_dask.with_options(task_runner=runner)(plan.params, plan.store.location, plan.order,
                                                            {n: plan.key(n) for n in plan.order}, force)
        results = {}
        for name in plan.order:
            results[name] = STAGE_TASKS[name](plan, force=name in force)
        return {name: r.key for name, r in results.items()}


def dask_runner(runtime: dict, n_stages: int):
    from prefect_dask import DaskTaskRunner
    address = str(runtime.get("dask_address") or "")
    if address:
        return DaskTaskRunner(address=address)
    from g2v.engine.threads import run_cores
    # One single-threaded worker process per core of the run: the stages' torch threads then share the cores
    # (runtime.threads auto: cores / workers).
    workers = max(1, min(run_cores(), n_stages))
    return DaskTaskRunner(cluster_class="distributed.LocalCluster",
                          cluster_kwargs={"n_workers": workers, "threads_per_worker": 1, "processes": True,
                                          "dashboard_address": None, "silence_logs": logging.ERROR})


@flow(name="full-pipeline-dask", log_prints=False, validate_parameters=False)
def on_dask(params: dict, store: str, order: list[str], keys: dict[str, str], force: list[str]) -> dict:
    from g2v import pipeline
    from g2v.engine.location import open_store
    from g2v.engine.plan import build_plan

    plan = build_plan(params, open_store(store, params.get("runtime")), until=order[-1] if order else None)
    futures: dict = {}
    for name in order:
        waits = [futures[i] for i in pipeline.stage(name).inputs if i in futures]
        todo = []
        if name == "ingest":
            todo = pending_units(plan, name)
        elif name == "preprocess" and "ingest" in futures:
            futures["ingest"].result()
            # The clips' motion is read from the merged ingest (for a remote store: its copy on this machine).
            ingest_dir = plan.store.local_dir("ingest", keys["ingest"])
            todo = [u for u in specs_from_ingest(ingest_dir, params["preprocess"])
                    if not unit_done(plan.store, u)]
        size = max(1, min(MAX_UNITS_PER_TASK, -(-len(todo) // UNIT_BATCHES)))
        units = [clip_units_on_worker.with_options(task_run_name=f"{name} clips {i + 1}-{i + len(batch)}")
                 .submit(store, batch, params.get("runtime"))
                 for i in range(0, len(todo), size) for batch in [todo[i:i + size]]]
        futures[name] = stage_on_worker.with_options(task_run_name=name).submit(
            params, store, name, keys[name], name in force, wait_for=waits + units)
    wait(list(futures.values()))
    return {name: f.result()["key"] for name, f in futures.items()}
