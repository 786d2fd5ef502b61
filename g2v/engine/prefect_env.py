"""Environment for Prefect, set before it is imported: a home we control and no outside connections."""
from __future__ import annotations

import os
from pathlib import Path


def configure(home: Path) -> None:
    home.mkdir(parents=True, exist_ok=True)
    os.environ.setdefault("PREFECT_HOME", str(home))
    os.environ.setdefault("PREFECT_SERVER_ANALYTICS_ENABLED", "false")
    os.environ.setdefault("DO_NOT_TRACK", "1")
    # A fresh SQLite database takes a while to migrate on a small machine.
    os.environ.setdefault("PREFECT_SERVER_EPHEMERAL_STARTUP_TIMEOUT_SECONDS", "120")
    # Our own one-line-per-stage output is the progress report, and a failure ends in one line naming the
    # stage (G2V_TRACEBACK=1 shows the traceback): Prefect's own logs of the same failure would bury both, and
    # the temporary server logs harmless tracebacks while it shuts down.
    os.environ.setdefault("PREFECT_LOGGING_LEVEL", "CRITICAL")
    os.environ.setdefault("PREFECT_LOGGING_SERVER_LEVEL", "CRITICAL")
