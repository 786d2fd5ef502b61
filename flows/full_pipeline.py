"""The `full-pipeline` flow: every stage of g2v.pipeline.STAGES in DAG order, one Prefect task each.

ingest -> preprocess -> dae -> encode -> vqvae -> chunk -> translator -> generate -> evaluate, with the
baselines and the FGD extractor beside them. The engine decides what is cached; this file only wires.
"""
from __future__ import annotations

from prefect import flow

from g2v.engine.session import open_plan
from tasks import STAGE_TASKS


@flow(name="full-pipeline", log_prints=False, validate_parameters=False)
def full_pipeline(params_file: str | None = None, overrides: list[str] | None = None,
                  store: str = "artifacts", until: str | None = None, force: list[str] | None = None) -> dict:
    plan = open_plan(params_file, overrides or [], store, until)
    results = {}
    with plan.store.claim(plan.artifacts):  # what this run reads and writes is not `g2v gc`'s to remove
        for name in plan.order:
            results[name] = STAGE_TASKS[name](plan, force=name in (force or []))
    return {name: r.key for name, r in results.items()}
