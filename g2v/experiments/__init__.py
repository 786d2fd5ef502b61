"""Experiments: the pipeline over many param settings (a grid, or a preset's named points), sharing stages.

A point is one setting: a list of `--set`-style overrides on top of the experiment's base overrides. Every
point is an ordinary run of the pipeline, so stages whose keys two points share are computed once by the store.

- grid.py      `--grid section.key=v1,v2,...` -> axes -> points (their product), validated by g2v.params
- presets.py   named experiments: the paper's Table II (chunk sizes) and Table III (ablations)
- record.py    the experiment folder: experiment.json, its definition and each point's state
- results.py   results.parquet / results.md: one row per point, best value per metric in bold
- run.py       plans every point, runs them one after another (or in parallel), prints the saving
- worker.py    one point's stages in a child process (the parallel path)
- flow.py      the Prefect flow "experiment" for `--workers N` (the only module here that imports Prefect)
- cli.py       `g2v experiment ...`
"""
