"""Property-based fuzzing of the five input readers: the BVH reader and the four transcript formats.

For every input, generated from a grammar of the format or mutated from a valid file (bytes flipped, cut,
repeated, spliced with tokens that parsers trip on), a reader either returns what its docstring promises or
raises the project's one input error, InputError, naming the file and a line inside it. Any other exception,
and any parse that takes more than a few seconds, fails the test.

G2V_FUZZ_EXAMPLES sets the examples per strategy (default 1000: two strategies per reader, so 2000 inputs
per reader; `pytest -s` prints how many and the time they took).
"""
from __future__ import annotations

import json
import math
import os
import random
import signal
import time
from contextlib import contextmanager
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from hypothesis import HealthCheck, given, settings, strategies as st

from g2v.errors import InputError
from g2v.motion.bvh.read import read_bvh
from g2v.motion.bvh.types import Joint, Motion, Skeleton
from g2v.motion.bvh.write import write_bvh
from g2v.text.transcripts import read_gentle_json, read_google_json, read_textgrid, read_tsv

EXAMPLES = int(os.environ.get("G2V_FUZZ_EXAMPLES", "1000"))
HANG_SECONDS = 5
FUZZ = settings(max_examples=EXAMPLES, deadline=None, database=None, derandomize=False,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large,
                                       HealthCheck.function_scoped_fixture])
COUNTS: dict[str, list] = {}

# -------------------------------------------------------------------------------------------------------------
# Valid files to mutate


def _bvh_seeds() -> list[bytes]:
    rot = ["Zrotation", "Xrotation", "Yrotation"]
    sk = Skeleton([
        Joint("Hips", -1, np.array([0.0, 90.0, 0.0]), ["Xposition", "Yposition", "Zposition"] + rot),
        Joint("Spine", 0, np.array([0.0, 10.0, 0.0]), rot),
        Joint("Head", 1, np.array([0.0, 20.0, 0.0]), rot, end_site=np.array([0.0, 5.0, 0.0])),
        Joint("LeftArm", 1, np.array([10.0, 15.0, 0.0]), ["Xrotation", "Yrotation"]),
    ])
    rng = np.random.default_rng(0)
    values = rng.uniform(-90, 90, (4, sk.n_channels))
    path = Path(os.environ.get("TMPDIR", "/tmp")) / f"g2v-fuzz-seed-{os.getpid()}.bvh"
    write_bvh(path, sk, 1 / 30, values)
    text = path.read_bytes()
    path.unlink()
    crlf = text.replace(b"\n", b"\r\n").replace(b" ", b"\t  ")
    trailing = text.replace(b"\n", b" \n")
    return [text, crlf, trailing]


GOOGLE = json.dumps([
    {"alternatives": [{"transcript": "deep learning", "confidence": 0.9, "words": [
        {"start_time": "0.400s", "end_time": "0.800s", "word": "deep"},
        {"start_time": "0.8s", "end_time": "6s", "word": "learning,"}]}], "language_code": "en-us"},
    {"alternatives": [{"transcript": ""}]},
    {"alternatives": [{"words": [{"startTime": {"seconds": "7", "nanos": 1e8}, "endTime": 7.5, "word": "ok"}]}]},
], indent=2).encode()

TSV = b"start\tend\tword\n0.1\t0.4\tNice\n0.4  0.9 to meet\n\n1.0\t1.0\tyou\r\n2.5e0 3 again.\n"

TEXTGRID_LONG = b'''File type = "ooTextFile"
Object class = "TextGrid"

xmin = 0
xmax = 3.5
tiers? <exists>
size = 2
item []:
    item [1]:
        class = "IntervalTier"
        name = "words"
        xmin = 0
        xmax = 3.5
        intervals: size = 3
        intervals [1]:
            xmin = 0
            xmax = 1.2
            text = "hello"
        intervals [2]:
            xmin = 1.2
            xmax = 2
            text = ""
        intervals [3]:
            xmin = 2
            xmax = 3.5
            text = "say ""hi"""
    item [2]:
        class = "TextTier"
        name = "beats"
        xmin = 0
        xmax = 3.5
        points: size = 1
        points [1]:
            number = 1.5
            mark = "x"
'''

TEXTGRID_SHORT = b'''File type = "ooTextFile"
Object class = "TextGrid"

0
2
<exists>
1
"IntervalTier"
"words"
0
2
2
0
1
"one"
1
2
"two"
'''

GENTLE = json.dumps({"transcript": "a quick test", "words": [
    {"case": "success", "word": "a", "start": 0.1, "end": 0.2, "alignedWord": "a"},
    {"case": "not-found-in-audio", "word": "quick"},
    {"case": "success", "word": "test", "start": 0.6, "end": 1.0},
    {"case": "not-found-in-transcript", "word": "um", "start": 1.1, "end": 1.2}]}, indent=1).encode()

# Fragments that parsers trip on: numbers at the edges of float and int, non-numbers spelled as numbers,
# structure characters, encodings, line ends.
TOKENS = [b"0", b"-1", b"1e999", b"-1e999", b"nan", b"NaN", b"inf", b"-inf", b"1" * 400, b"0x10", b"1_0", b"1e",
          b".", b"-", b"+", b"e5", b"9" * 30 + b".5", b"\"", b"\"\"", b"'", b"{", b"}", b"[", b"]", b"[]", b"{}",
          b"<exists>", b"<absent>", b":", b",", b"\\", b"\\u0000", b"\\ud800", b"null", b"true", b"false",
          b"\n", b"\r", b"\r\n", b"\t", b" ", b"  ", b"\x00", b"\xff\xfe", b"\xfe\xff", b"\xef\xbb\xbf", b"\xc3",
          b"\xe2\x82", b"HIERARCHY", b"ROOT", b"JOINT", b"End Site", b"OFFSET", b"CHANNELS", b"6", b"7", b"-3",
          b"MOTION", b"Frames:", b"Frame Time:", b"Frames: 99999999999999999999", b"Frames: 1000000000",
          b"Xrotation", b"Xposition", b"Wrotation", b"\"IntervalTier\"", b"\"TextTier\"", b"\"words\"",
          b"size = 99999999999", b"\"start_time\"", b"\"word\"", b"\"alternatives\"", b"\"words\": [",
          b"\"results\"", b"\"seconds\": 1e400", b"\"nanos\": [1]", b"\"case\": \"success\"", b"\"start\": 1e400"]


@st.composite
def mutated(draw, seeds: list[bytes]) -> bytes:
    """A valid file with 1-8 edits: bits flipped, bytes replaced, pieces cut, repeated or truncated, and
    tokens spliced in. Hypothesis draws the file and the number of edits; a seeded RNG the rest."""
    data = bytearray(draw(st.sampled_from(seeds)))
    rnd = random.Random(draw(st.integers(0, 2 ** 32 - 1)))
    for _ in range(draw(st.integers(1, 8))):
        n = len(data)
        at = rnd.randint(0, max(n - 1, 0))
        op = rnd.choice(["flip", "byte", "delete", "repeat", "insert", "insert", "replace", "replace", "truncate"])
        if op == "flip" and n:
            data[at] ^= 1 << rnd.randint(0, 7)
        elif op == "byte" and n:
            data[at] = rnd.randint(0, 255)
        elif op == "delete":
            del data[at:at + rnd.randint(1, 40)]
        elif op == "repeat":
            data[at:at] = data[at:at + rnd.randint(1, 200)] * rnd.randint(1, 4)
        elif op == "insert":
            data[at:at] = rnd.choice(TOKENS)
        elif op == "replace":
            data[at:at + rnd.randint(1, 12)] = rnd.choice(TOKENS)
        elif op == "truncate" and rnd.random() < 0.5:
            del data[at:]
    return bytes(data)


# -------------------------------------------------------------------------------------------------------------
# Inputs from a grammar of each format. Hypothesis draws the structure (counts, which fault, which shape);
# the many leaf values come from a random.Random it seeds, which keeps an input cheap to make.

ODD_NUMBERS = ["1e999", "-1e999", "nan", "inf", "-0", "abc", "", "1" * 320, "0x1f", "1_0", "1e", ".", "-", "+",
               "1.5.2", "NaN", "Infinity", "9" * 30, "-5", "4294967297"]
ODD_TEXT = ["", " ", "{", "}", "\"", "End", "Site", "JOINT", "ROOT", "MOTION", "\t", "\u00e9", "\U0001f600",
            "\ud800", "\x00", "a b", "\r"]


class Leaves:
    def __init__(self, seed: int, odd: float):
        self.rnd = random.Random(seed)
        self.odd = odd  # the chance that a leaf is an odd one

    def _is_odd(self) -> bool:
        return self.rnd.random() < self.odd

    def num(self, lo: float = -1e4, hi: float = 1e4) -> str:
        if self._is_odd():
            return self.rnd.choice(ODD_NUMBERS)
        return self.rnd.choice([f"{self.rnd.uniform(lo, hi):.6f}", repr(self.rnd.uniform(lo, hi)),
                                str(self.rnd.randint(int(max(lo, -1e6)), int(min(hi, 1e6))))])

    def nums(self, n: int) -> list[str]:
        return [self.num() for _ in range(n)]

    def word(self) -> str:
        if self._is_odd():
            return self.rnd.choice(ODD_TEXT)
        return "".join(self.rnd.choice("abcdefghijklmnopqrstuvwxyz'-.,") for _ in range(self.rnd.randint(1, 8)))


_seed = st.integers(0, 2 ** 32 - 1)
_channels = ["Xposition", "Yposition", "Zposition", "Xrotation", "Yrotation", "Zrotation"]
BVH_FAULTS = ["none", "none", "offset", "channel count", "channel name", "channel twice", "extra brace",
              "missing brace", "deep", "more frames", "fewer frames", "huge frames", "frame time", "short row",
              "long row", "bad value", "end site", "names", "anything"]


@st.composite
def bvh_text(draw) -> bytes:
    """A well-formed hierarchy and motion block with at most one fault, so that every check is reached."""
    fault = draw(st.sampled_from(BVH_FAULTS))
    leaf = Leaves(draw(_seed), odd=0.3 if fault == "anything" else 0.0)
    rnd = leaf.rnd
    lines = ["HIERARCHY"]
    n_channels, depth = 0, 0
    n_joints = draw(st.integers(1, 6))
    for j in range(n_joints):
        name = rnd.choice(ODD_TEXT) if fault == "names" else rnd.choice(["Hips", "Spine", "Head", "b_l_arm", "j.1"])
        lines += [("ROOT " if j == 0 else "JOINT ") + name, "{"]
        depth += 1
        last = j == n_joints - 1
        offset = leaf.nums(rnd.randint(0, 5) if fault == "offset" and last else 3)
        if fault == "offset" and last and len(offset) == 3:
            offset[rnd.randrange(3)] = rnd.choice(ODD_NUMBERS)
        lines.append("OFFSET " + " ".join(offset))
        chans = rnd.sample(_channels, rnd.randint(0, 6))
        count = str(len(chans))
        if last and fault == "channel count":
            count = rnd.choice([str(len(chans) + 1), str(len(chans) - 1), "7", "-1", "1" * 30, "x"])
        elif last and fault == "channel name":
            chans.insert(rnd.randint(0, len(chans)), rnd.choice(["Wrotation", "rotation", "X", "0", "xROTATION"]))
        elif last and fault == "channel twice" and chans:
            chans.append(chans[0].lower())
        if fault not in ("channel count", "channel name"):
            count = str(len(chans))
        lines.append(f"CHANNELS {count} " + " ".join(chans))
        n_channels += len(chans)
        if rnd.random() < 0.4:
            close = rnd.choice(["", "}}", "JOINT", "OFFSET 1 2 3"]) if fault == "end site" else "}"
            lines += ["End Site", "{", "OFFSET " + " ".join(leaf.nums(3)), close]
        if rnd.random() < 0.5 and depth > 1:
            lines.append("}")
            depth -= 1
    lines += ["}"] * (depth + {"extra brace": 1, "missing brace": -1}.get(fault, 0))
    if fault == "deep":  # deeper than any skeleton: must not overflow the stack
        lines[5:5] = ["JOINT deep", "{", "OFFSET 0 0 0"] * 1200 + ["}"] * 1200
    frames = draw(st.integers(0, 6))
    declared = {"more frames": frames + 1, "fewer frames": max(frames - 1, 0),
                "huge frames": rnd.choice([10 ** 9, 10 ** 12, 10 ** 30])}.get(fault, frames)
    frame_time = rnd.choice(["0", "-1", "nan", "x", "1e-300", "inf", ""]) if fault == "frame time" else "0.0333333"
    lines += ["MOTION", f"Frames: {declared}", f"Frame Time: {frame_time}"]
    bad_row = rnd.randrange(max(frames, 1))
    for f in range(frames):
        row = leaf.nums(n_channels)
        if f == bad_row and fault == "short row":
            row = row[:-1]
        elif f == bad_row and fault == "long row":
            row.append("0")
        elif f == bad_row and fault == "bad value" and row:
            row[rnd.randrange(len(row))] = rnd.choice(["nan", "inf", "1e999", "x", "1,5", "--1"])
        lines.append(rnd.choice([" ", "\t", "  "]).join(row) + rnd.choice(["", " ", "\r"]))
    return rnd.choice(["\n", "\r\n"]).join(lines).encode("utf-8", errors="surrogatepass")


def _google_time(leaf: Leaves) -> object:
    rnd = leaf.rnd
    form = rnd.choice(["string", "string", "number", "protobuf"] + (["odd"] if leaf.odd else []))
    t = rnd.uniform(0, 100)
    if form == "string":
        return (leaf.num(0, 100) if leaf.odd and rnd.random() < leaf.odd else f"{t:.3f}") + rnd.choice(["s", "s", ""])
    if form == "number":
        return rnd.choice([t, int(t), -t, 10 ** 400]) if leaf.odd else t
    if form == "protobuf":
        value = {"seconds": str(int(t)), "nanos": int((t % 1) * 1e9)}
        if leaf.odd:
            value[rnd.choice(["seconds", "nanos"])] = rnd.choice([10 ** 400, "x", [1], None, 1e300, -5])
        return value
    return rnd.choice([None, [], {}, {"minutes": 1}, True, "1.5ss"])


@st.composite
def google_json(draw) -> bytes:
    """Google Speech-to-Text results; clean ones (wrapped in any of the three ways) must parse."""
    shape = draw(st.sampled_from(["bare", "results", "response", "odd leaves", "odd shape"]))
    leaf = Leaves(draw(_seed), odd=0.15 if shape == "odd leaves" else 0.0)
    rnd = leaf.rnd

    def entry() -> dict:
        start = rnd.uniform(0, 50)
        e = {"start_time": f"{start:.3f}s", "end_time": f"{start + rnd.uniform(0, 2):.3f}s", "word": leaf.word()}
        if rnd.random() < 0.2:
            e = {"startTime": e["start_time"], "endTime": e["end_time"], "word": e["word"]}
        if leaf.odd:
            for key in list(e):
                if rnd.random() < leaf.odd:
                    e[key] = _google_time(leaf) if "ime" in key else rnd.choice([None, 3, "", "  ", []])
                if rnd.random() < leaf.odd / 2:
                    del e[key]
        return e

    results = [{"alternatives": [{"transcript": "t", "words": [entry() for _ in range(draw(st.integers(0, 5)))]}
                                 for _ in range(draw(st.integers(0, 2)))]}
               for _ in range(draw(st.integers(0, 4)))]
    data: object = {"bare": results, "odd leaves": results, "results": {"results": results},
                    "response": {"response": {"results": results}}}.get(shape)
    if shape == "odd shape":
        data = rnd.choice([3, "x", None, {"results": 5}, [1, [2]], [{"alternatives": 1}], [{"alternatives": [2]}],
                           [{"alternatives": [{"words": 4}]}], [{"alternatives": [{"words": [5]}]}], [[[[[]]]]],
                           {"response": []}, [{}], [{"alternatives": []}], "[" * 3000 + "]" * 3000])
        if isinstance(data, str) and data.startswith("["):
            return data.encode()
    return json.dumps(data, indent=rnd.choice([None, 1, 2])).encode()


@st.composite
def tsv_text(draw) -> bytes:
    """start end word(s) lines with or without a header; clean ones must parse."""
    odd = draw(st.sampled_from([0.0, 0.0, 0.1, 0.3]))
    leaf = Leaves(draw(_seed), odd)
    rnd = leaf.rnd
    lines = []
    if rnd.random() < 0.3:
        lines.append(rnd.choice(["start\tend\tword", "start_time end_time word", "begin stop text"]))
    t = 0.0
    for _ in range(draw(st.integers(0, 8))):
        start = t + rnd.uniform(0, 1)
        t = start + rnd.uniform(0, 1)
        fields = [leaf.num() if rnd.random() < odd else f"{start:.3f}",
                  leaf.num() if rnd.random() < odd else f"{t:.3f}"] + [leaf.word() for _ in range(rnd.randint(1, 3))]
        if rnd.random() < odd:
            fields = fields[:rnd.randint(0, len(fields))]
        lines.append(rnd.choice(["\t", " ", "  \t"]).join(fields))
        if rnd.random() < 0.1:
            lines.append(rnd.choice(["", "   ", "\t"]))
    return rnd.choice(["\n", "\r\n", "\r"]).join(lines).encode("utf-8", errors="surrogatepass")


@st.composite
def textgrid_text(draw) -> bytes:
    """Praat's values in order (short format) or labelled (long format); clean ones must parse."""
    odd = draw(st.sampled_from([0.0, 0.0, 0.05, 0.2]))
    leaf = Leaves(draw(_seed), odd)
    rnd = leaf.rnd

    def q(text: str) -> str:
        return '"' + text.replace('"', '""') + '"'

    def maybe(good: str, *bad: str) -> str:
        return rnd.choice(bad) if bad and rnd.random() < odd else good

    n_tiers = draw(st.integers(1, 3))
    out = [q(maybe("ooTextFile", "ooBinaryFile", "")), q(maybe("TextGrid", "Pitch")), maybe("0", "x"),
           maybe("100", "nan"), maybe("<exists>", "<absent>", "exists"),
           maybe(str(n_tiers), str(n_tiers + 1), "-1", "1.5", "1e999", "nan", str(10 ** 12))]
    names = ["words"] + [rnd.choice(["phones", "notes"]) for _ in range(n_tiers - 1)]
    rnd.shuffle(names)
    for name in names:
        cls = "IntervalTier" if name == "words" else rnd.choice(["IntervalTier", "TextTier"])
        n = rnd.randint(0, 5)
        out += [q(maybe(cls, "Other", "TextTier")), q(maybe(name, "WORDS", "spk - words", "")), "0", "100",
                maybe(str(n), str(n + 1), "inf", "nan", "-2")]
        t = 0.0
        for _ in range(n):
            start, t = t, t + rnd.uniform(0, 10)
            bounds = [repr(start), repr(t)] if cls == "IntervalTier" else [repr(start)]
            out += [maybe(b, *ODD_NUMBERS) for b in bounds] + [q(leaf.word())]
    if rnd.random() < 0.5:  # the long format's labels, which the reader skips
        out = [f"label{i} = {v}" for i, v in enumerate(out)]
    head = "File type = " if rnd.random() < 0.5 else ""
    text = head + rnd.choice(["\n", " ", "\r\n"]).join(out)
    return text.encode(rnd.choice(["utf-8", "utf-16"]), errors="replace" if not odd else "surrogatepass")


@st.composite
def gentle_json(draw) -> bytes:
    """Gentle alignments with aligned and unaligned words; clean ones must parse."""
    shape = draw(st.sampled_from(["ok", "ok", "odd leaves", "odd shape"]))
    leaf = Leaves(draw(_seed), odd=0.15 if shape == "odd leaves" else 0.0)
    rnd = leaf.rnd

    def entry() -> dict:
        start = rnd.uniform(0, 50)
        if rnd.random() < 0.25:
            e: dict = {"case": "not-found-in-audio", "word": leaf.word()}
        else:
            e = {"case": "success", "word": leaf.word(), "start": start, "end": start + rnd.uniform(0, 1)}
        if leaf.odd:
            for key in ("case", "word", "start", "end"):
                if rnd.random() < leaf.odd:
                    e[key] = rnd.choice([None, "x", 10 ** 400, -1.0, float("1e308") * 10, [], True, "  "])
                elif rnd.random() < leaf.odd / 2:
                    e.pop(key, None)
        return e

    words = [entry() for _ in range(draw(st.integers(0, 6)))]
    if shape == "odd shape":
        data = rnd.choice([[], 3, "x", {"words": 1}, {"words": "w"},
                           {"words": words + [rnd.choice([1, "w", [], None])]},
                           {"words": [{"case": "not-found-in-audio", "word": "a"}]}])
    else:
        data = {"transcript": "t", "words": words}
    return json.dumps(data, indent=rnd.choice([None, 2])).encode()


# -------------------------------------------------------------------------------------------------------------
# The property


@contextmanager
def _no_hang(seconds: int):
    def fail(signum, frame):
        raise TimeoutError(f"parse took more than {seconds} s")

    old = signal.signal(signal.SIGALRM, fail)
    signal.setitimer(signal.ITIMER_REAL, seconds)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, old)


def _check_transcript(df: pd.DataFrame) -> None:
    assert list(df.columns) == ["word", "start", "end"]
    assert df["start"].dtype == np.float64 and df["end"].dtype == np.float64
    if len(df):
        assert np.isfinite(df[["start", "end"]].to_numpy()).all()
        assert (df["start"] >= 0).all() and (df["end"] >= df["start"]).all()
        assert df["start"].is_monotonic_increasing
        assert all(isinstance(w, str) and w == w.strip() and w for w in df["word"])


def _check_motion(m: Motion) -> None:
    assert m.values.shape == (m.n_frames, m.skeleton.n_channels)
    assert np.isfinite(m.values).all() and math.isfinite(m.frame_time) and m.frame_time > 0


def _one(reader, check, path: Path, data: bytes, tally: list) -> None:
    path.write_bytes(data)
    t0 = time.perf_counter()
    try:
        with _no_hang(HANG_SECONDS):
            out = reader(path)
    except InputError as e:
        n_lines = data.count(b"\n") + data.count(b"\r") + 1
        assert e.path == str(path), e
        assert e.line is not None and 1 <= e.line <= n_lines, f"{e} (file has {n_lines} lines)"
        assert str(e).startswith(f"{path}:{e.line}"), e
        tally[1] += 1
    else:
        check(out)
    tally[0] += 1
    tally[2] += time.perf_counter() - t0


READERS = {
    "bvh": (read_bvh, _check_motion, _bvh_seeds(), bvh_text(), ".bvh"),
    "google": (read_google_json, _check_transcript, [GOOGLE], google_json(), ".json"),
    "tsv": (read_tsv, _check_transcript, [TSV], tsv_text(), ".tsv"),
    "textgrid": (read_textgrid, _check_transcript, [TEXTGRID_LONG, TEXTGRID_SHORT], textgrid_text(), ".TextGrid"),
    "gentle": (read_gentle_json, _check_transcript, [GENTLE], gentle_json(), ".json"),
}


@pytest.fixture(scope="module")
def fuzz_dir(tmp_path_factory) -> Path:
    yield tmp_path_factory.mktemp("fuzz")
    for name, (n, failed, seconds) in sorted(COUNTS.items()):
        print(f"\nfuzz {name}: {n} inputs, {failed} refused with InputError, {seconds:.1f} s in the reader")


def test_the_seeds_are_valid(fuzz_dir):
    for name, (reader, check, seeds, _, suffix) in READERS.items():
        for i, seed in enumerate(seeds):
            path = fuzz_dir / f"seed{i}{suffix}"
            path.write_bytes(seed)
            check(reader(path))


@pytest.mark.parametrize("name", list(READERS))
@pytest.mark.parametrize("kind", ["mutated", "generated"])
def test_every_input_parses_or_fails_with_one_input_error_naming_file_and_line(name, kind, fuzz_dir):
    reader, check, seeds, grammar, suffix = READERS[name]
    path = fuzz_dir / f"{name}-{kind}{suffix}"
    tally = COUNTS.setdefault(f"{name} {kind}", [0, 0, 0.0])

    @FUZZ
    @given(data=mutated(seeds) if kind == "mutated" else grammar)
    def prop(data: bytes) -> None:
        _one(reader, check, path, data, tally)

    prop()


# -------------------------------------------------------------------------------------------------------------
# Inputs the fuzzer found, kept as plain tests

_HEAD = "HIERARCHY\nROOT a\n{\nOFFSET 0 0 0\nCHANNELS 1 Xrotation\n"


@pytest.mark.parametrize("text, line, message", [
    (_HEAD + "JOINT d\n{\nOFFSET 0 0 0\n" * 300 + "}\n" * 301 + "MOTION\nFrames: 1\nFrame Time: 0.1\n0\n",
     771, "joints nested more than 256 levels deep"),  # the 257th level
    (_HEAD + "}\nMOTION\nFrames: 100000000000\nFrame Time: 0.1\n0\n", 10,
     "motion is truncated: 'Frames: 100000000000' but only 1 rows found"),
    (_HEAD + "}\nMOTION\nFrames: 1\nFrame Time: 0.1", 9, "motion is truncated: 'Frames: 1' but only 0 rows"),
    (_HEAD + "}\nMOTION\nFrames: 4", 8, "file ends after 'Frames:'"),
    (_HEAD + "}\nMOTION\n", 7, "file ends after MOTION"),
])
def test_bvh_found_by_fuzzing(text, line, message, tmp_path):
    path = tmp_path / "found.bvh"
    path.write_text(text)
    with pytest.raises(InputError) as e:
        read_bvh(path)
    assert e.value.line == line and message in str(e.value), e.value


@pytest.mark.parametrize("reader, text, line, message", [
    (read_google_json, '[{"alternatives": [{"words": [\n{"start_time": ' + "9" * 400 + ', "end_time": 1, '
     '"word": "a"}]}]}]', 2, "start time is inf"),
    (read_google_json, '[{"alternatives": [{"words": [\n\n{"start_time": {"seconds": ' + "9" * 400 + '}, '
     '"end_time": "1s", "word": "a"}]}]}]', 3, "start time is inf"),
    (read_google_json, "[" * 3000 + "]" * 3000, 1, "JSON nested more than 200 levels deep"),
    (read_google_json, '[\n  {"alternatives": [\n    {"words": [\n      {"word": "ok", "start_time": "1s"}]}]}]', 4,
     'missing "end_time"'),
    (read_google_json, '[{"alternatives": [{"words": [\n{"word": "\\ud800", "start_time": "1s", "end_time": "2s"}]}]}]',
     2, "the word has an unpaired surrogate"),
    (read_gentle_json, '{"words": [\n {"word": "a", "start": 1e999, "end": 2}]}', 2, "start time is inf"),
    (read_gentle_json, '{"words": [\n {"word": "\\udfff", "case": "success", "start": 1, "end": 2}]}', 2,
     "the word has an unpaired surrogate"),
    (read_gentle_json, '{"words":\n [{"word": "a", "case": "not-found-in-audio"}]}', 2, "no word entry has"),
    (read_gentle_json, '\n\n  7', 3, "expected a Gentle alignment object"),
    (read_textgrid, '"ooTextFile"\n"TextGrid"\n0\n1\n<exists>\n1e999\n', 6, "the number of tiers"),
    (read_textgrid, '"ooTextFile"\n"TextGrid"\n0\n1\n<exists>\n1\n"TextTier"\n"words"\n0\n1\n0\n', 7,
     'tier "words" is a TextTier'),
    (read_tsv, "start\tend\x0bword\n0 1\n", 2, "missing word after the times"),
])
def test_transcripts_found_by_fuzzing(reader, text, line, message, tmp_path):
    path = tmp_path / "found.txt"
    path.write_text(text)
    with pytest.raises(InputError) as e:
        reader(path)
    assert e.value.line == line and message in str(e.value), e.value
