"""Errors that reach the user as one clear line."""
from __future__ import annotations

from pathlib import Path


class InputError(ValueError):
    """Bad input data: names the file, the line (or frame) and what was expected."""

    def __init__(self, path: str | Path | None, message: str, line: int | None = None,
                 frame: int | None = None):
        self.path = str(path) if path is not None else None
        self.line = line
        self.frame = frame
        self.message = message
        where = self.path or "<input>"
        if line is not None:
            where += f":{line}"
        if frame is not None:
            where += f" (frame {frame})"
        super().__init__(f"{where}: {message}")


class ParamError(ValueError):
    """A bad value or unknown key in params.yaml or --set."""


class StageError(RuntimeError):
    """A stage failed; the message names the stage."""
