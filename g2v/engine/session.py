"""From the command line's words (params file, --set, store) to a Plan."""
from __future__ import annotations

import os
from pathlib import Path

from g2v.engine.plan import Plan, build_plan
from g2v.engine.store import Store
from g2v.params import load_params


def default_store() -> str:
    return os.environ.get("G2V_STORE", "artifacts")


def default_params_file() -> Path | None:
    """./params.yaml when the user has one here; otherwise the project's defaults alone."""
    here = Path("params.yaml")
    return here if here.is_file() else None


def open_plan(params_file: str | Path | None, overrides: list[str], store: str | Path | None = None,
              until: str | None = None) -> Plan:
    if params_file is None:
        params_file = default_params_file()
    params = load_params(params_file, overrides)
    return build_plan(params, Store(store or default_store()), until=until)
