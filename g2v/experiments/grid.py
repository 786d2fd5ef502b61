"""Points of an experiment: `--grid section.key=v1,v2,...` axes and their product, or a list of named points.

A value is written exactly as after `--set key=` (a YAML scalar, or a flow list like `[a, b]`: commas inside
brackets or quotes do not split values), and each point's overrides go through g2v.params, so an unknown key
or a wrong type fails with the same message `--set` gives, before anything runs.
"""
from __future__ import annotations

import itertools
from dataclasses import dataclass
from pathlib import Path

import yaml

from g2v import params as P
from g2v.errors import ParamError


@dataclass(frozen=True)
class Axis:
    """One `--grid`: a param and the values it takes, as the user typed them."""
    key: str
    values: tuple[str, ...]

    def override(self, value: str) -> str:
        return f"{self.key}={value}"


@dataclass(frozen=True)
class Point:
    """One setting of the experiment: its name (a row of the results) and its overrides."""
    name: str
    overrides: tuple[str, ...]

    @property
    def keys(self) -> tuple[str, ...]:
        return tuple(override_key(o) for o in self.overrides)


def override_key(text: str) -> str:
    path, _ = P.parse_override(text)
    return ".".join(path)


def split_values(text: str) -> list[str]:
    """Splits "1,2,[a, b],'x,y'" at the commas outside brackets and quotes."""
    parts: list[str] = []
    depth, quote, current = 0, "", []
    for ch in text:
        if quote:
            if ch == quote:
                quote = ""
        elif ch in "'\"":
            quote = ch
        elif ch in "[{":
            depth += 1
        elif ch in "]}":
            depth -= 1
        elif ch == "," and depth == 0:
            parts.append("".join(current).strip())
            current = []
            continue
        current.append(ch)
    parts.append("".join(current).strip())
    return parts


def parse_grid(text: str) -> Axis:
    if "=" not in text:
        raise ParamError(f"--grid {text!r}: expected section.key=v1,v2,...")
    key, raw = text.split("=", 1)
    key = key.strip()
    try:
        P.parse_override(f"{key}=0")
    except ParamError:
        raise ParamError(f"--grid {text!r}: expected section.key=v1,v2,...") from None
    values = split_values(raw)
    if any(v == "" for v in values):
        raise ParamError(f"--grid {text!r}: empty value (expected section.key=v1,v2,...)")
    seen: list = []
    for v in values:
        parsed = P.yaml_value(v)
        if parsed in seen:
            raise ParamError(f"--grid {text!r}: value {v!r} is listed twice")
        seen.append(parsed)
    return Axis(key, tuple(values))


def product(axes: list[Axis]) -> list[Point]:
    """Every combination of the axes' values, the first axis varying slowest."""
    keys = [a.key for a in axes]
    for k in keys:
        if keys.count(k) > 1:
            raise ParamError(f"--grid {k}: given twice; list all its values in one --grid")
    points = []
    for combo in itertools.product(*(a.values for a in axes)):
        overrides = tuple(a.override(v) for a, v in zip(axes, combo))
        points.append(Point(" ".join(overrides), overrides))
    return points


def varied_keys(points: list[Point]) -> list[str]:
    """The params some point sets, in order of first appearance: the results' parameter columns."""
    out: list[str] = []
    for p in points:
        for k in p.keys:
            if k not in out:
                out.append(k)
    return out


def resolve(points: list[Point], params_file: str | Path | None, base: list[str]) -> list[dict]:
    """Each point's full params (defaults, file, base overrides, then the point's own), validated.

    A key that both the base overrides and a point set is refused: `--set` would look as if it applied to
    every point while the point's own value silently wins.
    """
    names = [p.name for p in points]
    for n in names:
        if names.count(n) > 1:
            raise ParamError(f"point {n!r} is listed twice")
    varied = set(varied_keys(points))
    for o in base:
        k = override_key(o)
        if k in varied:
            raise ParamError(f"--set {o}: {k} is varied by the experiment's points; drop it from --set")
    P.load_params(params_file, list(base))  # a bad --set is reported as such, not as a point's
    resolved = []
    for p in points:
        try:
            resolved.append(P.load_params(params_file, list(base) + list(p.overrides)))
        except ParamError as e:
            raise ParamError(f"point {p.name!r}: {e}") from None
    return resolved
