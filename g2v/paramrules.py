"""What a param accepts: small rule objects, one per key in g2v/params_schema.py.

`rule.check(value)` returns the value stages will see (coerced only where nothing can be lost: 1 -> 1.0 for
a float, "x" -> ["x"] for a list) or raises RuleError saying why the value does not fit, what is allowed and,
where one exists, the nearest valid value. The params module adds the key and where the value came from.
"""
from __future__ import annotations

import difflib
import math
import re
from typing import Any

_NO_HINT = object()


class RuleError(ValueError):
    """`nearest`: the closest valid value, a tuple of equally close ones, or nothing to suggest."""

    def __init__(self, why: str, allowed: str, nearest: Any = _NO_HINT):
        self.why, self.allowed, self.nearest = why, allowed, nearest
        super().__init__(why)

    @property
    def hint(self) -> str | None:
        if self.nearest is _NO_HINT or self.nearest is None:
            return None
        if isinstance(self.nearest, tuple):
            return " or ".join(describe(v) for v in self.nearest)
        return describe(self.nearest)


def describe(value: Any) -> str:
    """A value as the user would have written it in YAML."""
    if value is None:
        return "null"
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return repr(value)
    return str(value)


def _type_word(value: Any) -> str:
    if value is None:
        return "null"
    return {bool: "a boolean", int: "an integer", float: "a number", str: "a string", list: "a list",
            dict: "a mapping"}.get(type(value), type(value).__name__)


def _is_number(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


class Rule:
    allowed = "any value"

    def check(self, value: Any) -> Any:
        if value is None:
            raise RuleError("null is not allowed here", self.allowed)
        return self._check(value)

    def _check(self, value: Any) -> Any:
        return value


class _Range:
    """Bounds shared by Int and Float: min/max inclusive, above/below exclusive."""

    def __init__(self, min=None, max=None, above=None, below=None):
        self.min, self.max, self.above, self.below = min, max, above, below

    def words(self) -> str:
        parts = []
        if self.min is not None:
            parts.append(f">= {self.min}")
        if self.above is not None:
            parts.append(f"> {self.above}")
        if self.max is not None:
            parts.append(f"<= {self.max}")
        if self.below is not None:
            parts.append(f"< {self.below}")
        return " and ".join(parts)

    def violation(self, v: float) -> tuple[str, Any] | None:
        """(why, nearest valid) when v is out of range."""
        if self.min is not None and v < self.min:
            return "below the minimum", self.min
        if self.above is not None and v <= self.above:
            return "too small", None
        if self.max is not None and v > self.max:
            return "above the maximum", self.max
        if self.below is not None and v >= self.below:
            return "too large", None
        return None


class Int(Rule):
    def __init__(self, min=None, max=None):
        self.range = _Range(min=min, max=max)
        bounds = self.range.words()
        self.allowed = "an integer" + (f" {bounds}" if bounds else "")

    def _check(self, value: Any) -> int:
        # 3.0 is an integer written as YAML happens to read it; 3.5 is not.
        if isinstance(value, float) and value.is_integer():
            value = int(value)
        if not isinstance(value, int) or isinstance(value, bool):
            raise RuleError(f"{_type_word(value)}, not an integer", self.allowed)
        bad = self.range.violation(value)
        if bad:
            raise RuleError(bad[0], self.allowed, bad[1] if bad[1] is not None else _NO_HINT)
        return value


class Float(Rule):
    def __init__(self, min=None, max=None, above=None, below=None):
        self.range = _Range(min=min, max=max, above=above, below=below)
        bounds = self.range.words()
        self.allowed = "a number" + (f" {bounds}" if bounds else "")

    def _check(self, value: Any) -> float:
        if not _is_number(value):
            raise RuleError(f"{_type_word(value)}, not a number", self.allowed)
        value = float(value)
        if not math.isfinite(value):
            raise RuleError("not a finite number", self.allowed)
        bad = self.range.violation(value)
        if bad:
            raise RuleError(bad[0], self.allowed, float(bad[1]) if bad[1] is not None else _NO_HINT)
        return value


class Bool(Rule):
    allowed = "true or false"

    def _check(self, value: Any) -> bool:
        if not isinstance(value, bool):
            raise RuleError(f"{_type_word(value)}, not a boolean", self.allowed)
        return value


class Str(Rule):
    allowed = "a string"

    def _check(self, value: Any) -> str:
        # A folder or clip called 2023 is read by YAML as a number; it is still the name the user meant.
        if _is_number(value):
            return str(value)
        if not isinstance(value, str):
            raise RuleError(f"{_type_word(value)}, not a string", self.allowed)
        return value


def nearest(text: str, options: list[str] | tuple[str, ...]) -> str | None:
    close = difflib.get_close_matches(text.lower(), [o.lower() for o in options], n=1, cutoff=0.0)
    if not close:
        return None
    return next(o for o in options if o.lower() == close[0])


class Choice(Rule):
    def __init__(self, *options: str):
        self.options = options
        self.allowed = "one of " + ", ".join(options)

    def _check(self, value: Any) -> str:
        if not isinstance(value, str):
            raise RuleError(f"{_type_word(value)}, not one of the choices", self.allowed)
        if value not in self.options:
            raise RuleError("not one of the choices", self.allowed, nearest(value, self.options))
        return value


class Pattern(Rule):
    """A string of one shape, e.g. cuda:N; `example` is what the nearest-choice hint offers."""

    def __init__(self, regex: str, allowed: str, example: str):
        self.regex, self.allowed, self.example = re.compile(regex), allowed, example

    def _check(self, value: Any) -> str:
        if not isinstance(value, str) or not self.regex.fullmatch(value):
            raise RuleError("not of the expected form", self.allowed, self.example)
        return value


class OneOf(Rule):
    """The first of several rules that accepts the value (strings of different shapes)."""

    def __init__(self, *rules: Rule):
        self.rules = rules
        self.allowed = " or ".join(r.allowed for r in rules)

    def _check(self, value: Any) -> Any:
        errors = []
        for r in self.rules:
            try:
                return r.check(value)
            except RuleError as e:
                errors.append(e)
        hints = [e.nearest for e in errors if e.nearest is not _NO_HINT and e.nearest is not None]
        if isinstance(value, str):
            options = [h for h in hints if isinstance(h, str)]
            hint = nearest(value, options) if options else _NO_HINT
        else:
            hint = hints[0] if hints else _NO_HINT
        raise RuleError(errors[0].why, self.allowed, hint)


class AutoOr(Rule):
    """The string "auto" (the stage decides) or a value of `rule`."""

    def __init__(self, rule: Rule):
        self.rule = rule
        self.allowed = f"auto or {rule.allowed}"

    def _check(self, value: Any) -> Any:
        if value == "auto":
            return value
        try:
            return self.rule.check(value)
        except RuleError as e:
            hint = "auto" if isinstance(value, str) else e.nearest
            raise RuleError(e.why, self.allowed, hint) from None


class Nullable(Rule):
    """`rule`, or null with the meaning given (e.g. patience: null = never stop early)."""

    def __init__(self, rule: Rule, meaning: str):
        self.rule = rule
        self.allowed = f"{rule.allowed}, or null ({meaning})"

    def check(self, value: Any) -> Any:
        if value is None:
            return None
        try:
            return self.rule.check(value)
        except RuleError as e:
            raise RuleError(e.why, self.allowed, e.nearest) from None


class ListOf(Rule):
    def __init__(self, rule: Rule):
        self.rule = rule
        self.allowed = f"a list of {rule.allowed.removeprefix('a ').removeprefix('an ')}s"

    def _check(self, value: Any) -> list:
        items = value if isinstance(value, list) else [value]
        out = []
        for i, item in enumerate(items):
            try:
                out.append(self.rule.check(item))
            except RuleError as e:
                raise RuleError(f"item {i} ({describe(item)}): {e.why}", self.allowed, e.nearest) from None
        return out


class CountOrNames(Rule):
    """A split: a count of clips, or clip names/globs (one name alone is a list of one)."""

    allowed = "a count of clips (an integer >= 0) or a list of clip names/globs"

    def __init__(self):
        self.count, self.names = Int(min=0), ListOf(Str())

    def _check(self, value: Any) -> Any:
        rule = self.count if _is_number(value) or isinstance(value, bool) else self.names
        try:
            return rule.check(value)
        except RuleError as e:
            raise RuleError(e.why, self.allowed, e.nearest) from None


class OddOrOff(Rule):
    """A filter window in frames: 0 (off) or an odd integer."""

    allowed = "0 (off) or an odd integer >= 1"

    def _check(self, value: Any) -> int:
        value = Int().check(value)
        if value < 0:
            raise RuleError("negative", self.allowed, 0)
        if value and value % 2 == 0:
            raise RuleError("even", self.allowed, (value - 1, value + 1))
        return value


class WordVectors(Rule):
    """A word-vector spec (g2v.text.vectors.load_vectors): glove-50d, learned, learned:DIM, fasttext:PATH."""

    allowed = "glove-50d, learned, learned:DIM (DIM an integer >= 1) or fasttext:PATH"
    _forms = ("glove-50d", "learned", "learned:64", "fasttext:PATH")

    def _check(self, value: Any) -> str:
        if not isinstance(value, str):
            raise RuleError(f"{_type_word(value)}, not a word-vector spec", self.allowed)
        if value in ("glove-50d", "learned"):
            return value
        if value.startswith("learned:"):
            dim = value.removeprefix("learned:")
            if dim.isdigit() and int(dim) >= 1:
                return value
            raise RuleError("learned:DIM needs DIM an integer >= 1", self.allowed, "learned:64")
        if value.startswith("fasttext:") and value.removeprefix("fasttext:").strip():
            return value
        raise RuleError("not a word-vector spec", self.allowed, nearest(value, self._forms))


class JointMap(Rule):
    """Canonical joint -> the skeleton's joint name, or null where the skeleton has none."""

    allowed = "a mapping of canonical joint names to joint names (or null)"

    def _check(self, value: Any) -> dict:
        if not isinstance(value, dict):
            raise RuleError(f"{_type_word(value)}, not a mapping", self.allowed)
        if value:
            # Only a filled-in map pays for importing the skeleton code (numpy); status stays light.
            from g2v.motion.skeleton import CANONICAL_JOINTS
            for k, v in value.items():
                if k not in CANONICAL_JOINTS:
                    raise RuleError(f"{describe(k)} is not a canonical joint", self.allowed,
                                    nearest(str(k), CANONICAL_JOINTS))
                if v is not None and not isinstance(v, str):
                    raise RuleError(f"{k}: {_type_word(v)}, not a joint name or null", self.allowed)
        return value


class Options(Rule):
    """Keyword arguments handed on to a library as they are (fsspec's storage options): string keys."""

    allowed = "a mapping of option names to values"

    def _check(self, value: Any) -> dict:
        if not isinstance(value, dict):
            raise RuleError(f"{_type_word(value)}, not a mapping", self.allowed)
        for k in value:
            if not isinstance(k, str):
                raise RuleError(f"option name {describe(k)} is not a string", self.allowed)
        return value
