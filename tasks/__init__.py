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
from g2v.engine.runner import StageResult, execute, format_result


def _artifact_key(stage: str, name: str) -> str:
    return "".join(c if c.isalnum() else "-" for c in f"{stage}-{name}".lower())


def _make_task(name: str):
    @task(name=name, cache_policy=NO_CACHE, retries=0, log_prints=False)
    def stage_task(plan: Plan, force: bool = False) -> StageResult:
        result = execute(plan, name, force=force)
        plan.store.set_latest(name, result.key)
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
