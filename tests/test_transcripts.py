"""Transcript readers and word normalisation: known answers on real samples, malformed inputs."""
from __future__ import annotations

import json
import math
import re
from pathlib import Path

import pandas as pd
import pytest

from g2v.errors import InputError
from g2v.text.normalise import normalise_word
from g2v.text.transcripts import (
    read_gentle_json,
    read_google_json,
    read_textgrid,
    read_transcript,
    read_tsv,
    words_table,
)
from conftest import SHARED_DATA

DATA = SHARED_DATA
GOOGLE = DATA / "genea2020_json" / "jeremy_howard.json"
TSV = DATA / "tsv" / "tts_align_process.tsv"
GENTLE = DATA / "tsv" / "tts_align.txt"
TEXTGRID_1 = DATA / "beat2_textgrid" / "2_scott_0_1_1.TextGrid"
TEXTGRID_2 = DATA / "beat2_textgrid" / "2_scott_0_2_2.TextGrid"

needs_data = pytest.mark.skipif(not DATA.is_dir(), reason="shared/data samples not available")


def _first_last(df: pd.DataFrame) -> tuple[tuple, tuple]:
    first, last = df.iloc[0], df.iloc[-1]
    return (first.word, first.start, first.end), (last.word, last.start, last.end)


def _assert_table(df: pd.DataFrame) -> None:
    assert list(df.columns) == ["word", "start", "end"]
    assert df["start"].dtype == "float64" and df["end"].dtype == "float64"
    assert df["start"].is_monotonic_increasing
    assert (df["end"] >= df["start"]).all()
    assert list(df.index) == list(range(len(df)))


# -------------------------------------------------------------------------------------------------
# normalisation


@pytest.mark.parametrize("word, expected", [
    ("Deep", "deep"),
    ("it's", "its"),
    ("I\u2019m", "im"),  # typographic apostrophe
    ("do.", "do"),
    ("understand.", "understand"),
    ("well-known", "well known"),
    ("  New_York!! ", "new york"),
    ("3.5", "3 5"),
    ("2023", "2023"),
    ("café", "cafe"),
    ("Straße", "strasse"),
    ("...", ""),
    ("'", ""),
    ("--", ""),
    ("DiffuseStyleGesture+", "diffusestylegesture"),
])
def test_normalise_word(word: str, expected: str) -> None:
    assert normalise_word(word) == expected


# -------------------------------------------------------------------------------------------------
# known answers on the real samples


@needs_data
def test_google_json_real_sample() -> None:
    df = read_google_json(GOOGLE)
    _assert_table(df)
    assert len(df) == 77  # 69 + 8 words in the file's two result segments
    assert _first_last(df) == (("deep", 0.4, 0.8), ("understand.", 25.2, 26.0))  # "26s": integral
    # case and punctuation are kept as written
    assert {"it's", "I'm", "New", "do."} <= set(df["word"])


@needs_data
def test_tsv_real_sample() -> None:
    df = read_tsv(TSV)
    _assert_table(df)
    assert len(df) == 21
    assert _first_last(df) == (("Nice", 0.13, 0.43), ("demo", 7.91, 8.45))


@needs_data
def test_gentle_real_sample_interpolates_unaligned_word() -> None:
    df = read_gentle_json(GENTLE)
    _assert_table(df)
    assert len(df) == 22
    assert _first_last(df) == (("Nice", 0.13, 0.43), ("video", 7.91, 8.45))
    # "TTS" is not-found-in-audio between "a" (ends 1.9000000000000001) and "synthesized" (starts
    # 1.9): the neighbours overlap, so it gets a zero-length span at the next word's start and
    # keeps its written place.
    assert list(df["word"][7:10]) == ["a", "TTS", "synthesized"]
    assert df.loc[8, "start"] == df.loc[8, "end"] == 1.9
    skipped = read_gentle_json(GENTLE, unaligned="skip")
    assert len(skipped) == 21 and "TTS" not in set(skipped["word"])


@needs_data
@pytest.mark.parametrize("path, count, first, last", [
    (TEXTGRID_1, 199, ("the", 1.42, 1.52), ("better", 61.89, 62.42)),
    (TEXTGRID_2, 201, ("so", 1.45, 1.87), ("restaurants", 60.10, 60.81)),
])
def test_textgrid_real_samples(path: Path, count: int, first: tuple, last: tuple) -> None:
    df = read_textgrid(path)
    _assert_table(df)
    assert len(df) == count  # the non-empty intervals of tier "words"
    assert _first_last(df) == (first, last)
    phones = read_textgrid(path, tier="phones")
    assert len(phones) > len(df)


def _long_to_short(text: str) -> str:
    """Praat's short text format: the long one with its labels and item numbers removed."""
    out = []
    for line in text.splitlines():
        line = line.strip()
        if re.fullmatch(r"(item|intervals|points) \[\d*\]:", line):
            continue
        value = re.sub(r"^(File type|Object class|[a-z]+(: size)?\??) ?=? ?", "", line)
        out.append(value.strip())
    return "\n".join(out) + "\n"


@needs_data
def test_textgrid_short_format_and_utf16(tmp_path: Path) -> None:
    long_text = TEXTGRID_1.read_text(encoding="utf-8")
    expected = read_textgrid(TEXTGRID_1)
    short = tmp_path / "short.TextGrid"
    short.write_text(_long_to_short(long_text), encoding="utf-8")
    assert "xmin" not in short.read_text()
    pd.testing.assert_frame_equal(read_textgrid(short), expected)
    utf16 = tmp_path / "utf16.TextGrid"
    utf16.write_bytes(long_text.encode("utf-16"))  # Praat's choice when a label is not ASCII
    pd.testing.assert_frame_equal(read_textgrid(utf16), expected)


@needs_data
@pytest.mark.parametrize("path, reader", [
    (GOOGLE, read_google_json), (TSV, read_tsv), (GENTLE, read_gentle_json),
    (TEXTGRID_1, read_textgrid),
])
def test_read_transcript_auto_sniffs_format(path: Path, reader) -> None:
    pd.testing.assert_frame_equal(read_transcript(path), reader(path))


@needs_data
def test_read_transcript_auto_by_content(tmp_path: Path) -> None:
    # the same files under uninformative names
    for src, reader in [(GOOGLE, read_google_json), (TEXTGRID_2, read_textgrid), (TSV, read_tsv)]:
        copy = tmp_path / (src.stem + ".dat")
        copy.write_bytes(src.read_bytes())
        pd.testing.assert_frame_equal(read_transcript(copy), reader(src))
    pd.testing.assert_frame_equal(read_transcript(GENTLE, fmt="gentle"), read_gentle_json(GENTLE))


@needs_data
def test_words_table_on_real_transcript() -> None:
    table = words_table("jeremy", read_google_json(GOOGLE))
    assert list(table.columns) == ["clip", "word", "norm", "start", "end"]
    assert len(table) == 77 and set(table["clip"]) == {"jeremy"}
    row = table[table["word"] == "I'm"].iloc[0]
    assert (row.norm, row.start, row.end) == ("im", 19.5, 19.6)  # "19.500s", "19.600s"
    assert table["norm"].iloc[-1] == "understand"


# -------------------------------------------------------------------------------------------------
# format details on small written files


def test_google_variants(tmp_path: Path) -> None:
    words = [{"startTime": "0s", "endTime": "0.500s", "word": "Hi,"},
             {"startTime": {"seconds": "1", "nanos": 250000000}, "endTime": {"seconds": 2},
              "word": "there"}]
    path = tmp_path / "wrapped.json"
    path.write_text(json.dumps({"results": [{"alternatives": [{"words": words}]},
                                            {"alternatives": [{"transcript": "no words"}]},
                                            {"alternatives": []}]}))
    df = read_google_json(path)
    assert list(df.itertuples(index=False, name=None)) == [("Hi,", 0.0, 0.5), ("there", 1.25, 2.0)]


def test_tsv_multiword_header_crlf(tmp_path: Path) -> None:
    path = tmp_path / "t.tsv"
    path.write_bytes(b"start\tend\tword\r\n0.0\t0.9\tthree word line\r\n\r\n1 1.5  solo \r\n")
    df = read_tsv(path)
    assert list(df["word"]) == ["three", "word", "line", "solo"]
    assert df["start"].tolist() == pytest.approx([0.0, 0.3, 0.6, 1.0])
    assert df["end"].tolist() == pytest.approx([0.3, 0.6, 0.9, 1.5])
    assert df["end"].iloc[2] == 0.9  # the last piece ends exactly where the line does


def test_tsv_sorted_by_start(tmp_path: Path) -> None:
    path = tmp_path / "t.tsv"
    path.write_text("2 3 b\n0 1 a\n2 2.5 c\n")
    assert list(read_tsv(path)["word"]) == ["a", "b", "c"]  # stable: b before c at start 2


def test_words_table_splits_and_drops() -> None:
    df = pd.DataFrame({"word": ["well-known", "--", "I'm", "a.b.c"],
                       "start": [0.0, 1.0, 2.0, 3.0], "end": [1.0, 1.5, 2.5, 3.3]})
    table = words_table("c1", df)
    assert list(table["norm"]) == ["well", "known", "im", "a", "b", "c"]
    assert list(table["word"]) == ["well-known", "well-known", "I'm", "a.b.c", "a.b.c", "a.b.c"]
    assert table["start"].tolist() == pytest.approx([0.0, 0.5, 2.0, 3.0, 3.1, 3.2])
    assert table["end"].tolist() == pytest.approx([0.5, 1.0, 2.5, 3.1, 3.2, 3.3])
    empty = words_table("c2", df.iloc[:0])
    assert len(empty) == 0 and list(empty.columns) == ["clip", "word", "norm", "start", "end"]


def test_textgrid_mfa_speaker_tier(tmp_path: Path) -> None:
    path = tmp_path / "mfa.TextGrid"
    path.write_text('File type = "ooTextFile"\nObject class = "TextGrid"\n\n0\n2\n<exists>\n1\n'
                    '"IntervalTier"\n"spk1 - words"\n0\n2\n3\n0\n0.5\n""\n0.5\n1.2\n"say ""hi"""\n'
                    '1.2\n2\n"  "\n')
    df = read_textgrid(path)
    assert list(df.itertuples(index=False, name=None)) == [('say "hi"', 0.5, 1.2)]


# -------------------------------------------------------------------------------------------------
# malformed inputs: one InputError naming the file, the line or entry, and what was expected


def _google(tmp_path: Path, words: list) -> Path:
    path = tmp_path / "bad.json"
    path.write_text(json.dumps([{"alternatives": [{"words": words}]}]))
    return path


def _word(start: object = "0.1s", end: object = "0.2s", word: object = "w") -> dict:
    return {"start_time": start, "end_time": end, "word": word}


def _raises(path: Path, match: str, reader=read_transcript, line: int | None = None) -> InputError:
    with pytest.raises(InputError, match=match) as info:
        reader(path)
    assert str(path) in str(info.value)
    if line is not None:
        assert info.value.line == line
        assert f"{path}:{line}:" in str(info.value)
    return info.value


def test_bad_json_syntax_names_line(tmp_path: Path) -> None:
    path = tmp_path / "broken.json"
    path.write_text('[\n  {"alternatives": [\n    {"words": [}\n]')
    _raises(path, "invalid JSON", line=3)


def test_google_time_not_a_number(tmp_path: Path) -> None:
    path = _google(tmp_path, [_word(), _word(start="abc")])
    _raises(path, r"result 0, word 1 .*not a duration", line=1)
    # A structure error names the line where the offending entry starts.
    path.write_text(json.dumps([{"alternatives": [{"words": [_word(), _word(start="abc")]}]}], indent=1))
    lines = path.read_text().splitlines()
    entry = next(i for i, row in enumerate(lines, start=1) if '"abc"' in row) - 1
    assert lines[entry - 1].strip() == "{"
    _raises(path, r"result 0, word 1 .*not a duration", line=entry)


def test_google_end_before_start(tmp_path: Path) -> None:
    _raises(_google(tmp_path, [_word("2s", "1.5s")]), r"word 0 .*end 1.5 is before start 2")


def test_google_negative_time(tmp_path: Path) -> None:
    _raises(_google(tmp_path, [_word("-0.5s", "1s")]), "negative")


def test_google_nan_time(tmp_path: Path) -> None:
    path = tmp_path / "nan.json"
    path.write_text('[{"alternatives": [{"words": [{"start_time": NaN, "end_time": "1s", '
                    '"word": "x"}]}]}]')
    _raises(path, "finite", reader=read_google_json)
    _raises(_google(tmp_path, [_word("nans", "1s")]), "finite")


def test_google_wrong_structure(tmp_path: Path) -> None:
    path = tmp_path / "obj.json"
    path.write_text(json.dumps({"alternatives": []}))
    _raises(path, "expected a list of Google", reader=read_google_json)
    _raises(path, "neither Google")  # auto: not Gentle either
    _raises(_google(tmp_path, [_word(word=None)]), 'word 0: expected a non-empty "word"')
    _raises(_google(tmp_path, [{"word": "x", "start_time": "1s"}]), 'missing "end_time"')


@pytest.mark.parametrize("content, line, match", [
    ("0.1 0.2 a\n0.2 abc b\n", 2, "expected 'start end word"),
    ("0.1 0.2 a\n\n1.0 0.5 b\n", 3, "end 0.5 is before start 1"),
    ("0.1 0.2 a\n0.3 0.4\n", 2, "missing word"),
    ("nan 0.2 a\n", 1, "finite"),
    ("-1 0.2 a\n", 1, "negative"),
    ("justoneword\n", 1, "expected 'start end word"),
])
def test_tsv_malformed_lines(tmp_path: Path, content: str, line: int, match: str) -> None:
    path = tmp_path / "bad.tsv"
    path.write_text(content)
    _raises(path, match, line=line)


def test_textgrid_missing_tier_lists_tiers(tmp_path: Path) -> None:
    path = tmp_path / "t.TextGrid"
    path.write_text('File type = "ooTextFile"\nObject class = "TextGrid"\n0\n1\n<exists>\n2\n'
                    '"IntervalTier"\n"phones"\n0\n1\n1\n0\n1\n"AH"\n'
                    '"TextTier"\n"events"\n0\n1\n1\n0.5\n"click"\n')
    err = _raises(path, 'no tier named "words"')
    assert '"phones" (IntervalTier)' in str(err) and '"events" (TextTier)' in str(err)
    _raises(path, "is a TextTier; expected an IntervalTier",
            reader=lambda p: read_textgrid(p, tier="events"))


@needs_data
def test_textgrid_truncated_and_bad_interval(tmp_path: Path) -> None:
    lines = TEXTGRID_1.read_text().splitlines()
    truncated = tmp_path / "cut.TextGrid"
    truncated.write_text("\n".join(lines[:300]) + "\n")
    _raises(truncated, "file ends early")
    # interval 3 ("first", 1.52-1.78) made to end before it starts
    swapped = tmp_path / "swap.TextGrid"
    xmax_line = lines.index("            xmax = 1.78 ")
    lines[xmax_line] = "            xmax = 1.50 "
    swapped.write_text("\n".join(lines) + "\n")
    # the error names the interval's first line (its xmin): 1-based, the line before xmax
    _raises(swapped, "interval 3: end 1.5 is before start 1.52", line=xmax_line)


def test_textgrid_not_a_textgrid(tmp_path: Path) -> None:
    path = tmp_path / "x.TextGrid"
    path.write_text('File type = "ooTextFile"\nObject class = "Pitch 1"\n0\n1\n')
    _raises(path, 'expected "TextGrid"')


@pytest.mark.parametrize("entry, match", [
    ("nope", "word entry 1: expected an object"),
    ({"word": "x", "case": "success"}, 'word entry 1 .*"success" but no start/end'),
    ({"word": "x", "case": "success", "start": "1", "end": 2}, "are not numbers"),
    ({"word": "x", "case": "success", "start": 3.0, "end": 2.0}, "end 2.0 is before start 3"),
    ({"word": "x", "start": 3.0}, "only one of start/end"),
])
def test_gentle_malformed_entries(tmp_path: Path, entry: object, match: str) -> None:
    path = tmp_path / "gentle.json"
    ok = {"word": "ok", "case": "success", "start": 0.0, "end": 0.5}
    path.write_text(json.dumps({"transcript": "ok x", "words": [ok, entry]}))
    _raises(path, match)


def test_gentle_without_any_times(tmp_path: Path) -> None:
    path = tmp_path / "gentle.json"
    path.write_text(json.dumps({"words": [{"word": "x", "case": "not-found-in-audio"}]}))
    _raises(path, "no word entry has start/end times", reader=read_gentle_json)
    assert len(read_gentle_json(path, unaligned="skip")) == 0


def test_not_utf8_names_line(tmp_path: Path) -> None:
    path = tmp_path / "latin1.tsv"
    path.write_bytes(b"0 1 ok\n1 2 caf\xe9\n")
    _raises(path, "not valid utf-8", line=2)


def test_missing_file(tmp_path: Path) -> None:
    _raises(tmp_path / "absent.json", "file not found")


def test_unknown_format_is_a_value_error(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="unknown transcript format"):
        read_transcript(tmp_path / "x", fmt="srt")


def test_zero_length_words_are_allowed(tmp_path: Path) -> None:
    path = tmp_path / "z.tsv"
    path.write_text("1.0 1.0 blink\n")
    df = read_tsv(path)
    assert math.isclose(df["end"].iloc[0], 1.0) and df["word"].iloc[0] == "blink"
