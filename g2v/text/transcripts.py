"""Word-timed transcript readers for the four formats the corpora ship, and the words table.

Every reader returns the same table: columns ``word`` (str, as written in the file, surrounding
whitespace stripped), ``start`` and ``end`` (float64 seconds), one row per word, sorted by start
(stable, so words sharing a start keep file order), index 0..n-1.

Formats (see REFERENCE.md section 1):

- Google Speech-to-Text JSON (Trinity / GENEA 2020): :func:`read_google_json`.
- ``start end word(s)`` lines (Talking With Hands / GENEA 2022-23): :func:`read_tsv`.
- Praat TextGrid, long or short text format (BEAT): :func:`read_textgrid`.
- Gentle forced-aligner JSON: :func:`read_gentle_json`.

:func:`read_transcript` picks the reader from the extension and the content; :func:`words_table`
turns a transcript into normalised vocabulary pieces for one clip.

Every malformed file raises one :class:`g2v.errors.InputError` naming the file, the line (for a
JSON structure error, the line where the offending object or list starts, with its entry index) and
what was expected. Times must be finite, non-negative numbers with end >= start; zero-length words are
allowed.
"""
from __future__ import annotations

import bisect
import json
import json.scanner
import math
import re
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from g2v.errors import InputError
from g2v.text.normalise import normalise_word

FORMATS = ("auto", "google", "tsv", "textgrid", "gentle")
TRANSCRIPT_COLUMNS = ("word", "start", "end")
WORDS_TABLE_COLUMNS = ("clip", "word", "norm", "start", "end")
GENTLE_UNALIGNED = ("interpolate", "skip")

PathLike = str | Path


# -------------------------------------------------------------------------------------------------
# Shared helpers


def _read_text(path: PathLike) -> str:
    """Decode a text file: UTF-16 when it has a UTF-16 byte-order mark (Praat writes those), else UTF-8."""
    try:
        raw = Path(path).read_bytes()
    except FileNotFoundError:
        raise InputError(path, "file not found") from None
    except IsADirectoryError:
        raise InputError(path, "expected a file, found a directory") from None
    except OSError as exc:
        raise InputError(path, f"cannot read the file ({exc.strerror or exc})") from None
    if raw.startswith((b"\xff\xfe", b"\xfe\xff")):
        encoding = "utf-16"
    else:
        encoding = "utf-8-sig"
    try:
        return raw.decode(encoding)
    except UnicodeDecodeError as exc:
        before = raw[: exc.start].decode(encoding, errors="replace")
        raise InputError(path, f"not valid {encoding.removesuffix('-sig')} text ({exc.reason})",
                         line=before.count("\n") + 1) from None


def _check_span(path: PathLike, start: float, end: float, where: str,
                line: int | None = None) -> None:
    """Reject NaN, infinite and negative times and spans that end before they start."""
    for name, value in (("start", start), ("end", end)):
        if not math.isfinite(value):
            raise InputError(path, f"{where}: {name} time is {value}; expected a finite number of "
                                   "seconds", line=line)
        if value < 0:
            raise InputError(path, f"{where}: {name} time {value} is negative; expected seconds >= 0",
                             line=line)
    if end < start:
        raise InputError(path, f"{where}: end {end} is before start {start}; expected end >= start",
                         line=line)


def _table(words: Sequence[str], starts: Sequence[float], ends: Sequence[float]) -> pd.DataFrame:
    df = pd.DataFrame({
        "word": pd.Series(list(words), dtype=str),
        "start": np.asarray(starts, dtype=np.float64),
        "end": np.asarray(ends, dtype=np.float64),
    })
    return df.sort_values("start", kind="stable").reset_index(drop=True)


def _split_span(start: float, end: float, n: int) -> list[tuple[float, float]]:
    """Divide [start, end] into n equal consecutive parts (the last ends exactly at `end`)."""
    step = (end - start) / n
    bounds = [start + i * step for i in range(n)] + [end]
    return [(bounds[i], bounds[i + 1]) for i in range(n)]


_MAX_JSON_DEPTH = 200  # real transcripts nest 5 deep; Python's decoder overflows its stack near 1000


def _load_json(path: PathLike, text: str) -> object:
    depth_line = _too_deep(text)
    if depth_line is not None:
        raise InputError(path, f"JSON nested more than {_MAX_JSON_DEPTH} levels deep", line=depth_line)
    try:
        return json.loads(text)
    except json.JSONDecodeError as exc:
        raise InputError(path, f"invalid JSON ({exc.msg}, column {exc.colno})", line=exc.lineno) from None
    except (RecursionError, ValueError) as exc:  # ValueError: an integer of more than 4300 digits
        raise InputError(path, f"invalid JSON ({exc})", line=1) from None


def _too_deep(text: str) -> int | None:
    """The line where brackets first nest deeper than _MAX_JSON_DEPTH, or None (strings skipped)."""
    if text.count("[") + text.count("{") <= _MAX_JSON_DEPTH:
        return None
    depth, in_string, escaped = 0, False, False
    for i, ch in enumerate(text):
        if in_string:
            if escaped:
                escaped = False
            elif ch == "\\":
                escaped = True
            elif ch == '"':
                in_string = False
        elif ch == '"':
            in_string = True
        elif ch in "[{":
            depth += 1
            if depth > _MAX_JSON_DEPTH:
                return text.count("\n", 0, i) + 1
        elif ch in "]}":
            depth -= 1
    return None


class _LinedList(list):
    line: int


class _LinedDict(dict):
    line: int


def _json_with_lines(text: str) -> object:
    """The same JSON, with every list and object knowing the line it starts on.

    Python's fast decoder keeps no positions; its pure-Python scanner calls replaceable hooks for objects
    and arrays, so those record where each one began. Slower, so only used to place an error.
    """
    newlines = [m.start() for m in re.finditer("\n", text)]

    def line_at(pos: int) -> int:
        return bisect.bisect_left(newlines, pos) + 1

    def parse_object(s_and_end, strict, scan_once, object_hook, object_pairs_hook, memo=None):
        obj, end = json.decoder.JSONObject(s_and_end, strict, scan_once, object_hook, object_pairs_hook, memo)
        out = _LinedDict(obj)
        out.line = line_at(s_and_end[1] - 1)
        return out, end

    def parse_array(s_and_end, scan_once):
        values, end = json.decoder.JSONArray(s_and_end, scan_once)
        out = _LinedList(values)
        out.line = line_at(s_and_end[1] - 1)
        return out, end

    decoder = json.JSONDecoder()
    decoder.parse_object, decoder.parse_array = parse_object, parse_array
    decoder.scan_once = json.scanner.py_make_scanner(decoder)
    return decoder.decode(text)


def _line(*nodes: object) -> int | None:
    """The line of the innermost node that knows it (after _json_with_lines), else None."""
    for node in nodes:
        line = getattr(node, "line", None)
        if line is not None:
            return line
    return None


def _with_lines(path: PathLike, text: str, data: object, build: Callable, *args) -> pd.DataFrame:
    """build(path, data, *args); a structure error it raises is raised again with the line it is on."""
    try:
        return build(path, data, *args)
    except InputError as exc:
        if exc.line is not None:
            raise
        first = exc
    try:
        build(path, _json_with_lines(text), *args)
    except InputError as exc:
        if exc.line is not None:
            raise exc from None
    # A top-level value that is not a list or object has no line of its own: the first line with text.
    line = next((i for i, row in enumerate(text.split("\n"), start=1) if row.strip()), 1)
    raise InputError(path, first.message, line=line) from None


def _check_text(path: PathLike, word: str, where: str, line: int | None) -> None:
    """JSON escapes can spell a lone UTF-16 surrogate ("\\ud800"), which is no text: nothing downstream can
    store or print it."""
    try:
        word.encode("utf-8")
    except UnicodeEncodeError as exc:
        raise InputError(path, f"{where}: the word has an unpaired surrogate {word[exc.start]!r}; expected text",
                         line=line) from None


def _is_number(value: object) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def _seconds(value: object) -> float:
    """A JSON number as float; integers too large for a float are infinite (refused by _check_span)."""
    try:
        return float(value)
    except OverflowError:
        return math.inf if value > 0 else -math.inf


# -------------------------------------------------------------------------------------------------
# Google Speech-to-Text JSON

_GOOGLE_TIME = re.compile(r"^\s*([-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?|nan|inf|-inf)s?\s*$",
                          re.IGNORECASE)


def _google_time(path: PathLike, value: object, where: str, line: int | None) -> float:
    """Seconds from "1.300s" / "6s" (REST JSON), {"seconds": "1", "nanos": 3e8} (protobuf) or a number."""
    if isinstance(value, str):
        match = _GOOGLE_TIME.match(value)
        if match is None:
            raise InputError(path, f"{where}: time {value[:40]!r} is not a duration; expected a string like "
                                   '"1.300s"', line=line)
        return float(match.group(1))
    if _is_number(value):
        return _seconds(value)
    if isinstance(value, dict) and set(value) <= {"seconds", "nanos"}:
        # Protobuf JSON leaves out zero fields, so a missing part counts as 0.
        parts = [value.get("seconds", 0), value.get("nanos", 0)]
        if all(_is_number(p) or isinstance(p, str) for p in parts):
            try:
                seconds, nanos = (_seconds(p) if _is_number(p) else float(p) for p in parts)
                return seconds + nanos * 1e-9
            except ValueError:
                pass
    raise InputError(path, f"{where}: time {str(value)[:40]} is not a duration; expected a string like "
                           '"1.300s"', line=line)


def _google_results(path: PathLike, data: object) -> list:
    """The list of result segments, bare or wrapped in {"results": ...} / {"response": {"results": ...}}."""
    outer = data
    if isinstance(data, dict) and isinstance(data.get("response"), dict):
        data = data["response"]
    if isinstance(data, dict) and "results" in data:
        data = data["results"]
    if not isinstance(data, list):
        raise InputError(path, "expected a list of Google Speech-to-Text results "
                               '([{"alternatives": [{"words": [...]}]}, ...])', line=_line(data, outer))
    return data


def _google_from_data(path: PathLike, data: object) -> pd.DataFrame:
    words: list[str] = []
    starts: list[float] = []
    ends: list[float] = []
    results = _google_results(path, data)
    for s, segment in enumerate(results):
        if not isinstance(segment, dict):
            raise InputError(path, f"result {s}: expected an object with \"alternatives\"",
                             line=_line(segment, results))
        alternatives = segment.get("alternatives", [])
        if not isinstance(alternatives, list):
            raise InputError(path, f"result {s}: \"alternatives\" must be a list", line=_line(segment))
        if not alternatives:
            continue
        best = alternatives[0]
        if not isinstance(best, dict):
            raise InputError(path, f"result {s}, alternative 0: expected an object",
                             line=_line(best, alternatives))
        entries = best.get("words", [])
        if not isinstance(entries, list):
            raise InputError(path, f"result {s}: \"words\" must be a list", line=_line(best))
        for w, entry in enumerate(entries):
            where = f"result {s}, word {w}"
            line = _line(entry, entries)
            if not isinstance(entry, dict):
                raise InputError(path, f"{where}: expected an object with word, start_time, end_time", line=line)
            word = entry.get("word")
            if not isinstance(word, str) or not word.strip():
                raise InputError(path, f"{where}: expected a non-empty \"word\" string, got {str(word)[:40]}",
                                 line=line)
            _check_text(path, word, where, line)
            times = []
            for snake, camel in (("start_time", "startTime"), ("end_time", "endTime")):
                value = entry.get(snake, entry.get(camel))
                if value is None:
                    raise InputError(path, f"{where} ({word!r}): missing \"{snake}\"", line=line)
                times.append(_google_time(path, value, f"{where} ({word!r})", _line(value, entry)))
            _check_span(path, times[0], times[1], f"{where} ({word!r})", line=line)
            words.append(word.strip())
            starts.append(times[0])
            ends.append(times[1])
    return _table(words, starts, ends)


def read_google_json(path: PathLike) -> pd.DataFrame:
    """Read a Google Speech-to-Text JSON transcript (the Trinity / GENEA 2020 format).

    Uses ``alternatives[0]`` of each result; results without ``words`` (or without alternatives)
    contribute nothing. Times may be "0.400s" strings (integral "6s" too), protobuf
    {"seconds", "nanos"} objects or plain numbers; ``start_time`` and ``startTime`` spellings are
    both accepted, and so are {"results": [...]} and {"response": {"results": [...]}} wrappers.
    """
    text = _read_text(path)
    return _with_lines(path, text, _load_json(path, text), _google_from_data)


# -------------------------------------------------------------------------------------------------
# start end word(s) lines

_LINE_END = re.compile(r"\r\n|\r|\n")
_TSV_HEADERS = ({"start", "start_time", "begin"}, {"end", "end_time", "stop"})


def _tsv_from_text(path: PathLike, text: str) -> pd.DataFrame:
    words: list[str] = []
    starts: list[float] = []
    ends: list[float] = []
    first = True
    # Lines end at \n, \r\n or \r only: str.splitlines also breaks at form feeds and other separators,
    # which would number lines differently from any editor.
    for lineno, raw in enumerate(_LINE_END.split(text), start=1):
        line = raw.strip()
        if not line:
            continue
        fields = line.split(None, 2)
        if first and len(fields) >= 2 and fields[0].lower() in _TSV_HEADERS[0] \
                and fields[1].lower() in _TSV_HEADERS[1]:
            first = False
            continue
        first = False
        try:
            start, end = float(fields[0]), float(fields[1])
        except (ValueError, IndexError):
            raise InputError(path, f"expected 'start end word(s)' with start and end in seconds, got "
                                   f"{line[:60]!r}", line=lineno) from None
        if len(fields) < 3:
            raise InputError(path, f"missing word after the times in {line[:60]!r}; expected "
                                   "'start end word(s)'", line=lineno)
        _check_span(path, start, end, "times", line=lineno)
        pieces = fields[2].split()
        for word, (s, e) in zip(pieces, _split_span(start, end, len(pieces))):
            words.append(word)
            starts.append(s)
            ends.append(e)
    return _table(words, starts, ends)


def read_tsv(path: PathLike) -> pd.DataFrame:
    """Read ``start end word(s)`` lines, separated by tabs or spaces (Talking With Hands style).

    A line holding several words divides its span evenly among them, in order. Blank lines are
    ignored, and so is a first line that is a header (``start end word``). A line whose times are not
    numbers, whose end is before its start, or that has no word raises InputError with its line.
    """
    return _tsv_from_text(path, _read_text(path))


# -------------------------------------------------------------------------------------------------
# Praat TextGrid
#
# Both of Praat's text formats hold the same sequence of values; the long one adds labels
# ("xmin = ") and item numbers ("intervals [3]:"). Reading only the values (quoted strings, numbers,
# <exists>/<absent> flags) and skipping labels and bracketed numbers parses either.

_TG_TOKEN = re.compile(
    r'(?P<str>"(?:[^"]|"")*")'
    r"|(?P<flag><exists>|<absent>)"
    r"|(?P<skip>\[[^\]\n]*\])"
    r"|(?P<num>[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?)(?=\s|$)"
    r'|(?P<other>[^\s"\[]+|\[)'
)


@dataclass(frozen=True)
class _Token:
    kind: str  # "str", "num" or "flag"
    value: str
    line: int


class _TokenStream:
    def __init__(self, path: PathLike, text: str):
        self.path = path
        newlines = [m.start() for m in re.finditer("\n", text)]
        self.tokens = [
            _Token(m.lastgroup, m.group(m.lastgroup), bisect.bisect_left(newlines, m.start()) + 1)
            for m in _TG_TOKEN.finditer(text) if m.lastgroup in ("str", "num", "flag")
        ]
        self.last_line = len(newlines) + 1
        self.pos = 0

    def _take(self, kind: str, what: str) -> _Token:
        if self.pos >= len(self.tokens):
            raise InputError(self.path, f"file ends early; expected {what}", line=self.last_line)
        token = self.tokens[self.pos]
        if token.kind != kind:
            raise InputError(self.path, f"expected {what}, found {token.value[:40]!r}", line=token.line)
        self.pos += 1
        return token

    def string(self, what: str) -> str:
        return self._take("str", what).value[1:-1].replace('""', '"')

    def number(self, what: str) -> tuple[float, int]:
        token = self._take("num", what)
        return float(token.value), token.line

    def count(self, what: str) -> int:
        value, line = self.number(what)
        if not math.isfinite(value) or value != int(value) or value < 0:
            raise InputError(self.path, f"expected {what} (a whole number >= 0), found {value}",
                             line=line)
        return int(value)

    def flag(self, what: str) -> str:
        return self._take("flag", what).value


@dataclass(frozen=True)
class _Tier:
    cls: str
    name: str
    entries: list[tuple[float, float, str, int]]  # (xmin, xmax, text, line); TextTier: xmin == xmax
    line: int  # of its class


def _textgrid_tiers(path: PathLike, text: str) -> tuple[list[_Tier], int]:
    """The tiers, and the line that says how many there are (where a missing tier is reported)."""
    stream = _TokenStream(path, text)
    file_type = stream.string('File type = "ooTextFile"')
    if not file_type.startswith("ooTextFile"):
        raise InputError(path, f'file type is "{file_type[:40]}"; expected "ooTextFile" (binary TextGrids '
                               "are not supported)", line=stream.tokens[0].line)
    object_class = stream.string('Object class = "TextGrid"')
    if object_class != "TextGrid":
        raise InputError(path, f'object class is "{object_class[:40]}"; expected "TextGrid"',
                         line=stream.tokens[1].line)
    stream.number("the TextGrid's xmin")
    stream.number("the TextGrid's xmax")
    if stream.flag("tiers? <exists>") == "<absent>":
        return [], stream.tokens[stream.pos - 1].line
    tiers = []
    n_tiers = stream.count("the number of tiers")
    size_line = stream.tokens[stream.pos - 1].line
    for _ in range(n_tiers):
        cls_line = stream.tokens[stream.pos].line if stream.pos < len(stream.tokens) else stream.last_line
        cls = stream.string('a tier class ("IntervalTier" or "TextTier")')
        name = stream.string("a tier name")
        stream.number(f"tier {name!r} xmin")
        stream.number(f"tier {name!r} xmax")
        entries = []
        if cls == "IntervalTier":
            for _ in range(stream.count(f"the number of intervals in tier {name!r}")):
                xmin, line = stream.number(f"an interval xmin in tier {name!r}")
                xmax, _ = stream.number(f"an interval xmax in tier {name!r}")
                entries.append((xmin, xmax, stream.string(f"an interval text in tier {name!r}"), line))
        elif cls == "TextTier":
            for _ in range(stream.count(f"the number of points in tier {name!r}")):
                time, line = stream.number(f"a point time in tier {name!r}")
                entries.append((time, time, stream.string(f"a point mark in tier {name!r}"), line))
        else:
            raise InputError(path, f'tier {name[:40]!r} has class "{cls[:40]}"; expected "IntervalTier" or '
                                   '"TextTier"', line=cls_line)
        tiers.append(_Tier(cls, name, entries, cls_line))
    return tiers, size_line


def _select_tier(path: PathLike, tiers: list[_Tier], size_line: int, tier: str) -> _Tier:
    """The tier named `tier`; failing that, the one tier named "<speaker> - `tier`" (MFA 2 output)."""
    exact = [t for t in tiers if t.name == tier]
    if not exact:
        exact = [t for t in tiers if t.name.lower().endswith(f" - {tier.lower()}")]
    found = ", ".join(f'"{t.name}" ({t.cls})' for t in tiers) or "none"
    if len(exact) != 1:
        problem = "no tier" if not exact else "several tiers"
        raise InputError(path, f'{problem} named "{tier}"; expected one IntervalTier "{tier}"; tiers '
                               f"found: {found}", line=size_line if not exact else exact[1].line)
    if exact[0].cls != "IntervalTier":
        raise InputError(path, f'tier "{exact[0].name}" is a {exact[0].cls}; expected an IntervalTier',
                         line=exact[0].line)
    return exact[0]


def _textgrid_from_text(path: PathLike, text: str, tier: str = "words") -> pd.DataFrame:
    chosen = _select_tier(path, *_textgrid_tiers(path, text), tier)
    words: list[str] = []
    starts: list[float] = []
    ends: list[float] = []
    for i, (xmin, xmax, label, line) in enumerate(chosen.entries, start=1):
        _check_span(path, xmin, xmax, f'tier "{chosen.name}" interval {i}', line=line)
        label = label.strip()
        if label:  # an empty interval is a pause
            words.append(label)
            starts.append(xmin)
            ends.append(xmax)
    return _table(words, starts, ends)


def read_textgrid(path: PathLike, tier: str = "words") -> pd.DataFrame:
    """Read the IntervalTier `tier` of a Praat TextGrid (long or short text format, UTF-8 or UTF-16).

    Intervals with empty text are pauses and are skipped. If no tier has the exact name, a single
    tier named "<speaker> - words" (Montreal Forced Aligner 2 with speakers) is used. A missing tier
    raises InputError listing the tiers found.
    """
    return _textgrid_from_text(path, _read_text(path), tier)


# -------------------------------------------------------------------------------------------------
# Gentle JSON


def _gentle_from_data(path: PathLike, data: object, unaligned: str = "interpolate") -> pd.DataFrame:
    if unaligned not in GENTLE_UNALIGNED:
        raise ValueError(f"unaligned must be one of {GENTLE_UNALIGNED}, got {unaligned!r}")
    if not isinstance(data, dict) or not isinstance(data.get("words"), list):
        raise InputError(path, 'expected a Gentle alignment object {"transcript": ..., "words": [...]}',
                         line=_line(data))
    entries = data["words"]
    words: list[str] = []
    spans: list[tuple[float, float] | None] = []
    for i, entry in enumerate(entries):
        where = f"word entry {i}"
        line = _line(entry, entries)
        if not isinstance(entry, dict):
            raise InputError(path, f"{where}: expected an object with \"word\" and \"case\"", line=line)
        word = entry.get("word")
        if not isinstance(word, str) or not word.strip():
            raise InputError(path, f"{where}: expected a non-empty \"word\" string, got {str(word)[:40]}",
                             line=line)
        _check_text(path, word, where, line)
        has = [key in entry for key in ("start", "end")]
        if entry.get("case") == "success" and not all(has):
            raise InputError(path, f"{where} ({word!r}): case \"success\" but no start/end times", line=line)
        if any(has) and not all(has):
            raise InputError(path, f"{where} ({word!r}): has only one of start/end; expected both", line=line)
        if all(has):
            start, end = entry["start"], entry["end"]
            if not (_is_number(start) and _is_number(end)):
                raise InputError(path, f"{where} ({word!r}): start/end {str(start)[:20]}/{str(end)[:20]} are not "
                                       "numbers", line=line)
            _check_span(path, _seconds(start), _seconds(end), f"{where} ({word!r})", line=line)
            spans.append((float(start), float(end)))
        else:
            spans.append(None)
        words.append(word.strip())
    if unaligned == "skip":
        kept = [(w, s) for w, s in zip(words, spans) if s is not None]
        return _table([w for w, _ in kept], [s[0] for _, s in kept], [s[1] for _, s in kept])
    filled = _fill_unaligned(path, spans, _line(entries))
    return _table(words, [s for s, _ in filled], [e for _, e in filled])


def _fill_unaligned(path: PathLike, spans: list[tuple[float, float] | None],
                    line: int | None = None) -> list[tuple[float, float]]:
    """Give each run of untimed words the gap between its timed neighbours, split evenly.

    Gentle leaves words it could not find in the audio untimed; they were still spoken (or at least
    written) between their neighbours. When the neighbours overlap the run gets zero-length spans at
    the next word's start (so sorting by start keeps the written order); before the first or after
    the last timed word it gets zero-length spans at that word's start or end.
    """
    timed = [i for i, s in enumerate(spans) if s is not None]
    if spans and not timed:
        raise InputError(path, "no word entry has start/end times; expected at least one aligned word",
                         line=line)
    filled: list[tuple[float, float]] = []
    i = 0
    while i < len(spans):
        if spans[i] is not None:
            filled.append(spans[i])
            i += 1
            continue
        j = i
        while j < len(spans) and spans[j] is None:
            j += 1
        left = spans[i - 1][1] if i > 0 else None
        right = spans[j][0] if j < len(spans) else None
        left = right if left is None else left
        right = left if right is None else right
        if right < left:
            left = right  # at the next word's start, so sorting by start keeps the written order
        filled.extend(_split_span(left, right, j - i))
        i = j
    return filled


def read_gentle_json(path: PathLike, unaligned: str = "interpolate") -> pd.DataFrame:
    """Read a Gentle forced-aligner JSON file ({"transcript": ..., "words": [...]}).

    Entries with times (case "success", and "not-found-in-transcript" words heard in the audio) are
    used as they are. Entries without times (case "not-found-in-audio") are kept and given
    interpolated spans (see ``_fill_unaligned``) with ``unaligned="interpolate"`` (the default, so
    the translator still sees every written word), or dropped with ``unaligned="skip"``.
    """
    text = _read_text(path)
    return _with_lines(path, text, _load_json(path, text), _gentle_from_data, unaligned)


# -------------------------------------------------------------------------------------------------
# Dispatch


def _json_kind(data: object) -> str | None:
    if isinstance(data, list) or (isinstance(data, dict) and ("results" in data or "response" in data)):
        return "google"
    if isinstance(data, dict) and "words" in data:
        return "gentle"
    return None


def read_transcript(path: PathLike, fmt: str = "auto") -> pd.DataFrame:
    """Read a transcript in any supported format; `fmt` is one of FORMATS.

    "auto" uses the extension for ``.TextGrid`` and ``.tsv`` files and otherwise the content: JSON
    that is a list of results (or has "results") is Google, JSON with "words" is Gentle, text
    starting with 'File type = "ooTextFile"' is a TextGrid, anything else is read as TSV lines.
    """
    readers: dict[str, Callable[[PathLike], pd.DataFrame]] = {
        "google": read_google_json, "tsv": read_tsv, "textgrid": read_textgrid,
        "gentle": read_gentle_json,
    }
    if fmt not in FORMATS:
        raise ValueError(f"unknown transcript format {fmt!r}; expected one of {FORMATS}")
    if fmt != "auto":
        return readers[fmt](path)
    suffix = Path(path).suffix.lower()
    if suffix == ".textgrid":
        return read_textgrid(path)
    if suffix == ".tsv":
        return read_tsv(path)
    text = _read_text(path)
    head = text.lstrip()
    if head.startswith(("[", "{")):
        data = _load_json(path, text)
        kind = _json_kind(data)
        if kind == "google":
            return _with_lines(path, text, data, _google_from_data)
        if kind == "gentle":
            return _with_lines(path, text, data, _gentle_from_data)
        raise InputError(path, "JSON is neither Google Speech-to-Text (a list of results) nor Gentle "
                               '({"words": [...]})', line=1)
    if head.startswith("File type") and "ooTextFile" in head.split("\n", 1)[0]:
        return _textgrid_from_text(path, text)
    return _tsv_from_text(path, text)


def words_table(clip: str, df: pd.DataFrame) -> pd.DataFrame:
    """One row per normalised vocabulary piece of a transcript: columns clip, word, norm, start, end.

    ``word`` is the word as written, ``norm`` its normalisation (``g2v.text.normalise``). Words that
    normalise to "" are dropped; a word that normalises to several pieces ("well-known") becomes one
    row per piece, its span divided evenly among them in order.
    """
    missing = [c for c in TRANSCRIPT_COLUMNS if c not in df.columns]
    if missing:
        raise ValueError(f"transcript table lacks columns {missing}; expected {TRANSCRIPT_COLUMNS}")
    words: list[str] = []
    norms: list[str] = []
    starts: list[float] = []
    ends: list[float] = []
    for word, start, end in zip(df["word"], df["start"], df["end"]):
        pieces = normalise_word(word).split()
        for piece, (s, e) in zip(pieces, _split_span(float(start), float(end), max(len(pieces), 1))):
            words.append(word)
            norms.append(piece)
            starts.append(s)
            ends.append(e)
    return pd.DataFrame({
        "clip": pd.Series([clip] * len(words), dtype=str),
        "word": pd.Series(words, dtype=str),
        "norm": pd.Series(norms, dtype=str),
        "start": np.asarray(starts, dtype=np.float64),
        "end": np.asarray(ends, dtype=np.float64),
    })
