"""The one config: params.yaml, `--set section.key=value` overrides, and one validation pass over the result.

The project's own params.yaml (at the repository root) lists every key a user may set with its default; a
user's params file may be partial and is merged over the defaults. g2v/params_schema.py gives every key its rule
(type, range, choices, whether null is allowed). `load_params` checks all of them at once, before anything
runs, and reports every bad value in one ParamError: the key, the value, where it came from, what is allowed
and the nearest valid value.
"""
from __future__ import annotations

import copy
import difflib
import re
from pathlib import Path
from typing import Any

import yaml

from g2v.errors import ParamError
from g2v.paramrules import RuleError, describe
from g2v.params_schema import CROSS_CHECKS, RULES

DEFAULT_PARAMS = Path(__file__).resolve().parent.parent / "params.yaml"

# Keys whose default is a mapping the user fills freely (a joint map, say): any keys are allowed below them.
OPEN_MAPPINGS = {"preprocess.custom_joint_map", "runtime.storage_options"}


class _Loader(yaml.SafeLoader):
    """PyYAML's safe loader, except that 1e-3 is a float.

    YAML 1.1 (what PyYAML implements) wants a dot and a signed exponent (1.0e-3) and reads 1e-3 as a string;
    YAML 1.2, JSON and Python all read it as a number, and so does everyone who writes a learning rate.
    """


_Loader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"^[-+]?(?:[0-9][0-9_]*(?:\.[0-9_]*)?|\.[0-9_]+)[eE][-+]?[0-9]+$"),
    list("-+0123456789."))


def yaml_value(text: str) -> Any:
    """One value as written after `--set key=` (or in a grid): YAML, falling back to the text itself."""
    if not text.strip():
        return ""
    try:
        return yaml.load(text, Loader=_Loader)
    except yaml.YAMLError:
        return text


def _load_yaml(path: Path) -> dict:
    try:
        with open(path, encoding="utf-8") as f:
            data = yaml.load(f, Loader=_Loader)
    except FileNotFoundError:
        raise ParamError(f"{path}: params file not found") from None
    except yaml.YAMLError as e:
        mark = getattr(e, "problem_mark", None)
        line = f":{mark.line + 1}" if mark is not None else ""
        raise ParamError(f"{path}{line}: not valid YAML ({getattr(e, 'problem', e)})") from None
    if data is None:
        return {}
    if not isinstance(data, dict):
        raise ParamError(f"{path}: expected a mapping of sections, got {type(data).__name__}")
    return data


def load_defaults() -> dict:
    return _load_yaml(DEFAULT_PARAMS)


def _nearest(key: str, options: list[str]) -> str:
    close = difflib.get_close_matches(key, options, n=1, cutoff=0.0)
    return f"; did you mean '{close[0]}'?" if close else ""


def _merge(params: dict, defaults: dict, user: dict, origin: str, origins: dict[str, str],
           problems: list[str], prefix: str = "") -> None:
    """The user's values into `params` as written; unknown keys and section/value mix-ups become problems."""
    for key, value in user.items():
        dotted = f"{prefix}{key}"
        if key not in defaults:
            problems.append(f"unknown param '{dotted}'{_nearest(dotted, [f'{prefix}{k}' for k in defaults])}")
            continue
        default = defaults[key]
        if isinstance(default, dict) and dotted not in OPEN_MAPPINGS:
            if not isinstance(value, dict):
                problems.append(f"{dotted}: {describe(value)} ({origin}): a section; expected a mapping of its "
                                f"keys ({', '.join(default) or 'none'})")
                continue
            _merge(params[key], default, value, origin, origins, problems, dotted + ".")
        else:
            params[key] = value
            origins[dotted] = origin


def all_keys(params: dict, prefix: str = "") -> list[str]:
    keys = []
    for k, v in params.items():
        dotted = f"{prefix}{k}"
        if isinstance(v, dict) and dotted not in OPEN_MAPPINGS and v:
            keys.extend(all_keys(v, dotted + "."))
        else:
            keys.append(dotted)
    return keys


def parse_override(text: str) -> tuple[list[str], Any]:
    if "=" not in text:
        raise ParamError(f"--set {text!r}: expected section.key=value")
    dotted, raw = text.split("=", 1)
    path = dotted.strip().split(".")
    if len(path) < 2 or not all(path):
        raise ParamError(f"--set {text!r}: expected section.key=value")
    return path, yaml_value(raw)


def _apply_override(params: dict, defaults: dict, text: str, origins: dict[str, str],
                    problems: list[str]) -> None:
    path, value = parse_override(text)
    dotted = ".".join(path)
    unknown = f"unknown param '{dotted}'{_nearest(dotted, all_keys(defaults))}"
    node, dnode = params, defaults
    last = path[-1]
    mapping = ".".join(path[:-1])
    if mapping in OPEN_MAPPINGS:
        # One entry of a joint map: checked with the whole map.
        section, key = mapping.rsplit(".", 1)
        get(params, section)[key][last] = value
        origins[mapping] = "--set"
        return
    for part in path[:-1]:
        if not isinstance(dnode, dict) or part not in dnode or not isinstance(dnode[part], dict):
            problems.append(unknown)
            return
        node, dnode = node[part], dnode[part]
    if not isinstance(dnode, dict) or last not in dnode:
        problems.append(unknown)
        return
    if isinstance(dnode[last], dict) and dotted not in OPEN_MAPPINGS:
        problems.append(f"{dotted} is a section; set one of its keys, e.g. {dotted}."
                        f"{next(iter(dnode[last]), 'key')}=...")
        return
    node[last] = value
    origins[dotted] = "--set"


def _node(params: dict, dotted: str) -> tuple[dict, str]:
    *parents, last = dotted.split(".")
    node = params
    for part in parents:
        node = node[part]
    return node, last


def validate(params: dict, origins: dict[str, str] | None = None) -> list[str]:
    """Checks every key against its rule, coercing in place; returns one line per problem (none: valid)."""
    origins = origins or {}
    problems = []
    for dotted in flatten(params):
        if dotted not in RULES:
            problems.append(f"{dotted}: no rule in g2v/params_schema.py (a key added to params.yaml only)")
    for dotted, rule in RULES.items():
        try:
            node, last = _node(params, dotted)
            value = node[last]
        except (KeyError, TypeError):
            problems.append(f"{dotted}: in g2v/params_schema.py but not in params.yaml")
            continue
        try:
            node[last] = rule.check(value)
        except RuleError as e:
            problems.append(_problem_line(dotted, value, origins.get(dotted, "default"), e))
    if problems:
        return problems  # the cross-key checks assume every value has its type
    for check in CROSS_CHECKS:
        for p in check(params):
            value = get(params, p.key)
            hint = f"; nearest valid: {describe(p.nearest)}" if p.nearest is not None else ""
            problems.append(f"{p.key}: {describe(value)} ({origins.get(p.key, 'default')}): {p.why}{hint}")
    return problems


def _problem_line(dotted: str, value: Any, origin: str, e: RuleError) -> str:
    line = f"{dotted}: {describe(value)} ({origin}): {e.why}; expected {e.allowed}"
    return line + (f"; nearest valid: {e.hint}" if e.hint else "")


def load_params(params_file: str | Path | None = None, overrides: list[str] | tuple[str, ...] = ()) -> dict:
    """Defaults, then the user's file (if any), then each --set; then every value checked at once."""
    defaults = load_defaults()
    params = copy.deepcopy(defaults)
    origins: dict[str, str] = {}
    problems: list[str] = []
    if params_file is not None:
        _merge(params, defaults, _load_yaml(Path(params_file)), str(params_file), origins, problems)
    for text in overrides:
        _apply_override(params, defaults, text, origins, problems)
    problems += validate(params, origins)
    if problems:
        if len(problems) == 1:
            raise ParamError(problems[0])
        raise ParamError(f"{len(problems)} params are not valid:\n" + "\n".join(f"  {p}" for p in problems))
    return params


def get(params: dict, dotted: str) -> Any:
    node: Any = params
    for part in dotted.split("."):
        if not isinstance(node, dict) or part not in node:
            raise ParamError(f"unknown param '{dotted}'")
        node = node[part]
    return node


def flatten(params: dict, prefix: str = "") -> dict[str, Any]:
    """Nested sections -> {"section.key": value}; open mappings stay whole values."""
    flat: dict[str, Any] = {}
    for k, v in params.items():
        dotted = f"{prefix}{k}"
        if isinstance(v, dict) and dotted not in OPEN_MAPPINGS:
            flat.update(flatten(v, dotted + "."))
        else:
            flat[dotted] = v
    return flat
