"""The one config: params.yaml, its validation and `--set section.key=value` overrides.

The project's own params.yaml (at the repository root) is the schema: every key a user may set exists there with
its default, and its type. A user's params file may be partial; it is merged over the defaults.
"""
from __future__ import annotations

import copy
import difflib
from pathlib import Path
from typing import Any

import yaml

from g2v.errors import ParamError

DEFAULT_PARAMS = Path(__file__).resolve().parent.parent / "params.yaml"

# Keys whose default is a mapping the user fills freely (a joint map, say): any keys are allowed below them.
OPEN_MAPPINGS = {"preprocess.custom_joint_map"}
# Keys that take one of several types: a split is a count of clips or a list of names/globs.
UNIONS: dict[str, tuple[type, ...]] = {"data.val": (int, list), "data.test": (int, list),
                                       "data.demo.fps": (str, int, float)}  # "auto" or a number


def _load_yaml(path: Path) -> dict:
    try:
        with open(path, encoding="utf-8") as f:
            data = yaml.safe_load(f)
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


def _type_name(v: Any) -> str:
    return "null" if v is None else type(v).__name__


def _check_value(dotted: str, default: Any, value: Any) -> Any:
    """Returns the value, coerced where harmless (int for a float), or raises naming the key."""
    if default is None or value is None:
        return value
    if dotted in UNIONS:
        kinds = UNIONS[dotted]
        if isinstance(value, kinds) and not isinstance(value, bool):
            return value
        if isinstance(value, str) and list in kinds:
            return [value]
        names = " or ".join(k.__name__ for k in kinds)
        raise ParamError(f"{dotted}: expected {names}, got {_type_name(value)} {value!r}")
    if isinstance(default, bool):
        if isinstance(value, bool):
            return value
    elif isinstance(default, float):
        if isinstance(value, (int, float)) and not isinstance(value, bool):
            return float(value)
    elif isinstance(default, int):
        if isinstance(value, int) and not isinstance(value, bool):
            return value
    elif isinstance(default, str):
        if isinstance(value, str):
            return value
        if isinstance(value, (int, float)) and not isinstance(value, bool):
            return str(value)
    elif isinstance(default, list):
        if isinstance(value, list):
            return value
        # A single value where a list is expected: a one-element list.
        if isinstance(value, (str, int, float)):
            return [value]
    elif isinstance(default, dict):
        if isinstance(value, dict):
            return value
    raise ParamError(f"{dotted}: expected {_type_name(default)} (like {default!r}), got "
                     f"{_type_name(value)} {value!r}")


def _nearest(key: str, options: list[str]) -> str:
    close = difflib.get_close_matches(key, options, n=1, cutoff=0.0)
    return f"; did you mean '{close[0]}'?" if close else ""


def _merge(defaults: dict, user: dict, prefix: str = "") -> dict:
    out = copy.deepcopy(defaults)
    for key, value in user.items():
        dotted = f"{prefix}{key}"
        if key not in defaults:
            options = [f"{prefix}{k}" for k in defaults]
            raise ParamError(f"unknown param '{dotted}'{_nearest(dotted, options)}")
        default = defaults[key]
        if isinstance(default, dict) and dotted not in OPEN_MAPPINGS:
            if not isinstance(value, dict):
                raise ParamError(f"{dotted}: expected a mapping (a section), got {_type_name(value)}")
            out[key] = _merge(default, value, dotted + ".")
        else:
            out[key] = _check_value(dotted, default, value)
    return out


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
    try:
        value = yaml.safe_load(raw) if raw.strip() else ""
    except yaml.YAMLError:
        value = raw
    return path, value


def apply_override(params: dict, defaults: dict, text: str) -> None:
    path, value = parse_override(text)
    dotted = ".".join(path)
    node, dnode = params, defaults
    for i, part in enumerate(path[:-1]):
        here = ".".join(path[: i + 1])
        if here in OPEN_MAPPINGS:
            break
        if not isinstance(dnode, dict) or part not in dnode:
            raise ParamError(f"unknown param '{dotted}'{_nearest(dotted, all_keys(defaults))}")
        node, dnode = node[part], dnode[part]
    last = path[-1]
    if ".".join(path[:-1]) in OPEN_MAPPINGS:
        node.setdefault(last, None)
        node[last] = value
        return
    if not isinstance(dnode, dict) or last not in dnode:
        raise ParamError(f"unknown param '{dotted}'{_nearest(dotted, all_keys(defaults))}")
    if isinstance(dnode[last], dict) and dotted not in OPEN_MAPPINGS:
        raise ParamError(f"{dotted} is a section; set one of its keys, e.g. {dotted}."
                         f"{next(iter(dnode[last]), 'key')}=...")
    node[last] = _check_value(dotted, dnode[last], value)


def load_params(params_file: str | Path | None = None, overrides: list[str] | tuple[str, ...] = ()) -> dict:
    """Defaults, then the user's file (if any), then each --set, all validated against the defaults."""
    defaults = load_defaults()
    params = copy.deepcopy(defaults)
    if params_file is not None:
        params = _merge(defaults, _load_yaml(Path(params_file)))
    for text in overrides:
        apply_override(params, defaults, text)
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
