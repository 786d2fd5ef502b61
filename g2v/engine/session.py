"""From the command line's words (params file, --set, store) to a Plan."""
from __future__ import annotations

import os
from pathlib import Path

from g2v.engine.plan import Plan, build_plan
from g2v.engine.location import open_store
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
    return build_plan(params, open_store(store or default_store(), params.get("runtime")), until=until)


def runtime_params(params_file: str | Path | None = None) -> dict:
    """The runtime section (storage options, lease length) for commands that open a store without a plan."""
    return load_params(params_file or default_params_file(), []).get("runtime", {})
