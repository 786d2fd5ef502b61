"""The experiment folder `<root>/<name>/`: experiment.json, and the lock that keeps two runs of it apart.

experiment.json holds the definition (preset or grids, the points, the base overrides, the params file, the
stage the points stop at) and the state of every point (its overrides, its varied values, each stage's key,
status done / pending / failed, ran and cached stage counts, seconds) plus one entry per invocation. It is
rewritten atomically after every point, so an interrupted experiment leaves a true account of what finished.

A name stands for one definition: running it again with other points, base overrides, params file or
`--until` is refused, unless the caller asks to replace it (`--force-new`), which starts a new account; the
store keeps every artifact, so the new definition still reuses whatever stages it shares with the old one.
"""
from __future__ import annotations

import contextlib
import fcntl
import json
import os
import re
import uuid
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterator

from g2v.errors import ParamError
from g2v.experiments.grid import Axis, Point

EXPERIMENT_JSON = "experiment.json"
RESULTS_PARQUET = "results.parquet"
RESULTS_MD = "results.md"
_NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9._-]*$")


@dataclass
class Definition:
    """What an experiment computes; two invocations with equal definitions are the same experiment."""
    points: list[Point]
    base: list[str] = field(default_factory=list)
    params_file: str | None = None
    until: str | None = None
    preset: str | None = None
    axes: list[Axis] = field(default_factory=list)

    def to_json(self) -> dict[str, Any]:
        return {
            "preset": self.preset,
            "grids": [{"key": a.key, "values": list(a.values)} for a in self.axes],
            "base_overrides": list(self.base),
            "params_file": self.params_file,
            "until": self.until,
            "points": [{"name": p.name, "overrides": list(p.overrides)} for p in self.points],
        }

    @classmethod
    def from_json(cls, d: dict[str, Any]) -> "Definition":
        return cls(
            points=[Point(p["name"], tuple(p["overrides"])) for p in d["points"]],
            base=list(d.get("base_overrides", [])),
            params_file=d.get("params_file"),
            until=d.get("until"),
            preset=d.get("preset"),
            axes=[Axis(g["key"], tuple(g["values"])) for g in d.get("grids", [])],
        )

    def differences(self, other: "Definition") -> list[str]:
        out = []
        mine = [(p.name, p.overrides) for p in self.points]
        theirs = [(p.name, p.overrides) for p in other.points]
        if mine != theirs:
            out.append(f"points {[n for n, _ in theirs]} -> {[n for n, _ in mine]}")
        if self.base != other.base:
            out.append(f"base overrides {other.base} -> {self.base}")
        if _same_file(self.params_file) != _same_file(other.params_file):
            out.append(f"params file {other.params_file} -> {self.params_file}")
        if self.until != other.until:
            out.append(f"--until {other.until} -> {self.until}")
        return out


def _same_file(path: str | None) -> str | None:
    return None if path is None else str(Path(path).resolve())


def check_name(name: str) -> str:
    if not _NAME.match(name):
        raise ParamError(f"experiment name {name!r}: use letters, digits, '.', '_' and '-' (a folder name)")
    return name


class ExperimentDir:
    def __init__(self, root: str | Path, name: str):
        self.name = check_name(name)
        self.path = Path(root) / name

    @property
    def json_path(self) -> Path:
        return self.path / EXPERIMENT_JSON

    @property
    def results_parquet(self) -> Path:
        return self.path / RESULTS_PARQUET

    @property
    def results_md(self) -> Path:
        return self.path / RESULTS_MD

    def load(self) -> dict[str, Any] | None:
        try:
            return json.loads(self.json_path.read_text(encoding="utf-8"))
        except FileNotFoundError:
            return None
        except ValueError as e:
            raise ParamError(f"{self.json_path}: not valid JSON ({e}); remove it or use --force-new") from None

    def definition(self) -> Definition | None:
        record = self.load()
        return None if record is None else Definition.from_json(record["definition"])

    def save(self, record: dict[str, Any]) -> None:
        """Written beside and renamed over the old file: a reader never sees half a record."""
        self.path.mkdir(parents=True, exist_ok=True)
        tmp = self.path / f".{EXPERIMENT_JSON}.{os.getpid()}-{uuid.uuid4().hex[:8]}"
        tmp.write_text(json.dumps(record, indent=2, default=str) + "\n", encoding="utf-8")
        os.replace(tmp, self.json_path)

    def clear_results(self) -> None:
        for p in (self.json_path, self.results_parquet, self.results_md):
            p.unlink(missing_ok=True)

    @contextlib.contextmanager
    def lock(self) -> Iterator[None]:
        """Held while the experiment runs; a second invocation of the same name fails at once."""
        self.path.mkdir(parents=True, exist_ok=True)
        with open(self.path / ".lock", "a+") as f:
            try:
                fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                raise RuntimeError(f"experiment {self.name!r} is running in another process "
                                   f"({self.path})") from None
            try:
                yield
            finally:
                fcntl.flock(f, fcntl.LOCK_UN)
