"""The Prefect flow "experiment" for `g2v experiment --workers N`: one task per point, N at a time.

Imported only on that path, after g2v.engine.prefect_env.configure has set Prefect's environment. Each task
runs one point's stages in DAG order (g2v.engine.runner.execute, in the child process of
g2v/experiments/worker.py); the store's per-key file locks keep two points from computing a shared stage
twice. Tasks take only the point's number: the plan stays in this process, out of Prefect's parameter
handling, and Prefect's result cache is off (the store decides what is reused).
"""
from __future__ import annotations

from typing import TYPE_CHECKING, Callable

from prefect import flow, task
from prefect.cache_policies import NO_CACHE
from prefect.futures import wait
from prefect.task_runners import ThreadPoolTaskRunner

if TYPE_CHECKING:
    from g2v.experiments.run import PlannedPoint


def run_parallel(name: str, points: list["PlannedPoint"], workers: int,
                 run_point: Callable[["PlannedPoint"], None]) -> None:
    by_index = {pp.index: pp for pp in points}

    @task(name="point", cache_policy=NO_CACHE, retries=0, log_prints=False)
    def point_task(index: int) -> None:
        run_point(by_index[index])

    @flow(name="experiment", flow_run_name=name, task_runner=ThreadPoolTaskRunner(max_workers=workers),
          log_prints=False, validate_parameters=False)
    def experiment(n_points: int) -> None:
        futures = [point_task.with_options(task_run_name=f"point {pp.index + 1}: {pp.point.name}"[:120])
                   .submit(pp.index) for pp in points]
        wait(futures)
        for f in futures:
            f.result()  # a task that raised (not a failed stage: that is the point's outcome) fails the flow

    experiment(len(points))
