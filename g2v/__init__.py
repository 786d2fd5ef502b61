"""gesture2vec-pipeline: domain code (motion, text, models, metrics) and the stage engine.

Nothing here imports Prefect: the Prefect tasks live in the top-level `tasks/` package and the
flow in `flows/`.
"""
