"""The built-in corpus specs, by name: ``trinity`` (the default demo) and ``studio`` (bench/quality.py)."""
from __future__ import annotations

from g2v.demo.spec import CorpusSpec
from g2v.errors import ParamError


def _registry() -> dict[str, CorpusSpec]:
    from g2v.demo.specs import studio, trinity
    specs = {s.name: s for s in (trinity.SPEC, studio.SPEC)}
    for s in specs.values():
        s.check()
    return specs


SPECS: dict[str, CorpusSpec] = _registry()


def get_spec(name: str) -> CorpusSpec:
    """The built-in spec called `name`; ParamError naming the choices otherwise."""
    try:
        return SPECS[name]
    except KeyError:
        raise ParamError(f"unknown demo corpus spec {name!r}; expected one of {' | '.join(SPECS)}") from None
