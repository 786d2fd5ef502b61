"""ingest and preprocess on corpus folders a user points at: real samples, three layouts, malformed input."""
from __future__ import annotations

import json
import re
import shutil
import warnings
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from g2v.engine.runner import execute, run_stages
from g2v.engine.session import open_plan
from g2v.engine.store import read_manifest
from g2v.errors import InputError, StageError

from conftest import TINY, g2v

GOOD_JSON = json.dumps([{"alternatives": [{"transcript": "hello there", "words": [
    {"start_time": "0.1s", "end_time": "0.3s", "word": "Hello"},
    {"start_time": "0.3s", "end_time": "0.5s", "word": "there."}]}]}])


def _cmu(shared_data: Path) -> str:
    return (shared_data / "cmu" / "example.bvh").read_text()


def _trinity(root: Path, bvh: str, transcript: str | None, name: str = "Recording_001") -> Path:
    (root / "Motion").mkdir(parents=True, exist_ok=True)
    (root / "Transcripts").mkdir(exist_ok=True)
    (root / "Motion" / f"{name}.bvh").write_text(bvh)
    if transcript is not None:
        (root / "Transcripts" / f"{name}.json").write_text(transcript)
    return root


def _plan(store: Path, corpus: Path, *extra: str):
    sets = [f"data.corpus={corpus}", "data.val=0", "data.test=0", "preprocess.joint_map=auto", *extra]
    return open_plan(TINY, sets, store, until="preprocess")


def test_real_bvh_with_real_google_transcript(shared_data, tmp_path):
    corpus = tmp_path / "corpus"
    shutil.copy(shared_data / "cmu" / "example.bvh", _trinity(corpus, "", None) / "Motion" / "Recording_001.bvh")
    shutil.copy(shared_data / "genea2020_json" / "jeremy_howard.json", corpus / "Transcripts" / "Recording_001.json")
    plan = _plan(tmp_path / "store", corpus)
    run_stages(plan)
    ing = plan.store.path("ingest", plan.key("ingest"))
    (warning,) = read_manifest(ing)["warnings"]
    assert "Recording_001.json: words run to 26.000 s but the motion" in warning
    clips = pd.read_parquet(ing / "clips.parquet")
    assert clips.loc[0, "frames"] == 75 and abs(clips.loc[0, "fps"] - 120) < 0.01
    words = pd.read_parquet(ing / "words.parquet")
    assert words["norm"].iloc[0] == "deep" and len(words) >= 77
    pre = plan.store.path("preprocess", plan.key("preprocess"))
    frames = pd.read_parquet(pre / "frames.parquet")
    # 75 frames at a frame time of .0083333 s (120.0005 fps) last 0.62500 s: 12.49995 frames at 20 fps.
    assert len(frames) == 12
    assert len(frames["features"].iloc[0]) == 135
    jm = json.loads((pre / "joint_map.json").read_text())
    assert next(iter(jm["maps"].values()))["name"] == "cmu" and "Spine3" in next(iter(jm["maps"].values()))["missing"]


def test_genea2022_layout_with_real_tsv(shared_data, tmp_path):
    corpus = tmp_path / "corpus"
    (corpus / "bvh").mkdir(parents=True)
    (corpus / "tsv").mkdir()
    shutil.copy(shared_data / "cmu" / "example.bvh", corpus / "bvh" / "talk_01.bvh")
    shutil.copy(shared_data / "tsv" / "tts_align_process.tsv", corpus / "tsv" / "talk_01.tsv")
    plan = _plan(tmp_path / "store", corpus)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        run_stages(plan)
    words = pd.read_parquet(plan.store.path("ingest", plan.key("ingest")) / "words.parquet")
    assert words["word"].iloc[0] == "Nice" and np.isclose(words["start"].iloc[0], 0.13)


def test_beat_layout_with_real_textgrid(shared_data, tmp_path):
    corpus = tmp_path / "corpus"
    corpus.mkdir()
    shutil.copy(shared_data / "cmu" / "example.bvh", corpus / "2_scott_0_1_1.bvh")
    shutil.copy(shared_data / "beat2_textgrid" / "2_scott_0_1_1.TextGrid", corpus / "2_scott_0_1_1.TextGrid")
    plan = _plan(tmp_path / "store", corpus)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        run_stages(plan)
    clips = pd.read_parquet(plan.store.path("ingest", plan.key("ingest")) / "clips.parquet")
    assert clips.loc[0, "transcript_file"] == "2_scott_0_1_1.TextGrid" and clips.loc[0, "n_words"] >= 199


def _motion_lines(text: str) -> tuple[list[str], int]:
    lines = text.splitlines()
    return lines, next(i for i, l in enumerate(lines) if l.startswith("Frame Time")) + 1


def _bvh_case(kind: str, text: str) -> str:
    lines, first = _motion_lines(text)
    if kind == "truncated":
        return "\n".join(lines[:first + 10]) + "\n"
    if kind == "short_row":
        lines[first + 3] = " ".join(lines[first + 3].split()[:-2])
    elif kind == "non_numeric":
        vals = lines[first + 4].split()
        vals[5] = "abc"
        lines[first + 4] = " ".join(vals)
    elif kind == "nan":
        vals = lines[first + 4].split()
        vals[5] = "nan"
        lines[first + 4] = " ".join(vals)
    elif kind == "extra_rows":
        lines.append(lines[-1])
    elif kind == "unbalanced":
        i = next(i for i, l in enumerate(lines) if l.strip() == "}")
        del lines[i]
    elif kind == "unknown_channel":
        i = next(i for i, l in enumerate(lines) if "CHANNELS 3" in l)
        lines[i] = lines[i].replace("Xrotation", "Wrotation")
    elif kind == "no_frame_time":
        del lines[first - 1]
    elif kind == "bad_offset":
        i = next(i for i, l in enumerate(lines) if "OFFSET" in l and i > 5)
        lines[i] = "OFFSET 1.0 two 3.0"
    return "\n".join(lines) + "\n"


BVH_CASES = ["truncated", "short_row", "non_numeric", "nan", "extra_rows", "unbalanced", "unknown_channel",
             "no_frame_time", "bad_offset"]
TRANSCRIPT_CASES = {
    "json_syntax": '[{"alternatives": [{"words": [}]',  # the only case with a line: JSON's own
    "json_bad_time": json.dumps([{"alternatives": [{"words": [
        {"start_time": "zero", "end_time": "0.5s", "word": "hi"}]}]}]),
    "json_end_before_start": json.dumps([{"alternatives": [{"words": [
        {"start_time": "0.9s", "end_time": "0.5s", "word": "hi"}]}]}]),
    "json_not_a_list": json.dumps({"words": 3}),
    "json_negative": json.dumps([{"alternatives": [{"words": [
        {"start_time": "-1s", "end_time": "0.5s", "word": "hi"}]}]}]),
}


@pytest.mark.parametrize("kind", BVH_CASES)
def test_malformed_bvh_fails_clearly_and_leaves_no_artifact(kind, shared_data, tmp_path):
    corpus = _trinity(tmp_path / "corpus", _bvh_case(kind, _cmu(shared_data)), GOOD_JSON)
    _expect_clean_failure(tmp_path, corpus, "Recording_001.bvh", line=True)


@pytest.mark.parametrize("kind", sorted(TRANSCRIPT_CASES))
def test_malformed_transcript_fails_clearly_and_leaves_no_artifact(kind, shared_data, tmp_path):
    corpus = _trinity(tmp_path / "corpus", _cmu(shared_data), TRANSCRIPT_CASES[kind])
    _expect_clean_failure(tmp_path, corpus, "Recording_001.json", line=False)


def test_missing_transcript_is_an_error_by_default_and_a_warning_on_request(shared_data, tmp_path):
    corpus = _trinity(tmp_path / "corpus", _cmu(shared_data), None)
    _expect_clean_failure(tmp_path, corpus, "Recording_001.bvh", line=False, match="no transcript")
    plan = _plan(tmp_path / "store2", corpus, "data.missing_transcript=warn")
    (warning,) = read_manifest(execute(plan, "ingest").path)["warnings"]
    assert "Recording_001.bvh: no transcript for this clip" in warning


def test_transcript_overrun_can_be_an_error(shared_data, tmp_path):
    corpus = _trinity(tmp_path / "corpus", _cmu(shared_data),
                      (shared_data / "genea2020_json" / "jeremy_howard.json").read_text())
    _expect_clean_failure(tmp_path, corpus, "Recording_001.json", line=False, match="words run to",
                          extra=("data.transcript_overrun=error",))


def _expect_clean_failure(tmp_path: Path, corpus: Path, name: str, line: bool, match: str | None = None,
                          extra: tuple[str, ...] = ()) -> None:
    plan = _plan(tmp_path / "store", corpus, *extra)
    with pytest.raises(StageError) as err:
        execute(plan, "ingest")
    message = str(err.value)
    assert message.startswith("stage ingest failed: InputError:") and name in message, message
    if line:
        assert re.search(re.escape(name) + r":\d+", message), message
    if match:
        assert match in message
    assert not plan.store.path("ingest", plan.key("ingest")).exists()
    assert not list((plan.store.root / "ingest").glob(".tmp-*"))


# --- planted corpora written to a folder (g2v.demo) -------------------------------------------------------------

def _studio(root: Path) -> dict:
    from g2v.demo.corpus import generate_demo_corpus

    root.mkdir()
    return generate_demo_corpus(root, spec="studio", n_clips=3, clip_seconds=20.0)


def test_studio_corpus_reads_back_through_ingest_and_preprocess(tmp_path):
    """The second planted spec as a user corpus: GENEA 2022 layout found by itself, 30 fps, 63 joints in XYZ
    order read from the file, the twh map picked (no Neck1), and its relation.json passed on; the ground truth
    as preprocess leaves it shows every planted gesture to the detector."""
    from g2v.demo.relation import planted_rate
    from g2v.systems import ground_truth, load_corpus_context

    corpus = tmp_path / "studio"
    relation = _studio(corpus)
    plan = open_plan(TINY, [f"data.corpus={corpus}", "data.val=0"], tmp_path / "store", until="preprocess")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the twh map's missing Neck1
        run_stages(plan)
    ing, pre = (plan.store.path(s, plan.key(s)) for s in ("ingest", "preprocess"))
    clips = pd.read_parquet(ing / "clips.parquet").set_index("clip")
    assert list(clips.index) == ["Recording_001", "Recording_002", "TestSeq001"]
    assert list(clips["split"]) == ["train", "train", "test"]
    assert np.allclose(clips["fps"], 30.0) and list(clips["frames"]) == [600] * 3
    assert list(clips["transcript_file"]) == [f"tsv/{c}.tsv" for c in clips.index]
    (skeleton,) = json.loads((ing / "skeletons.json").read_text()).values()
    assert len(skeleton["joints"]) == 63 and skeleton["joints"][0]["name"] == "b_root"
    assert all(j["channels"][-3:] == ["Xrotation", "Yrotation", "Zrotation"] for j in skeleton["joints"])
    words = pd.read_parquet(ing / "words.parquet")
    said = words[words["norm"].isin(relation["triggers"])]
    assert sorted(zip(said["clip"], said["start"].round(3))) == \
        sorted((e["clip"], e["start"]) for e in relation["events"])
    assert json.loads((ing / "relation.json").read_text()) == relation
    (jm,) = json.loads((pre / "joint_map.json").read_text())["maps"].values()
    assert jm["name"] == "twh" and jm["missing"] == ["Neck1"]
    assert pd.read_parquet(pre / "clips.parquet")["frames"].tolist() == [400] * 3
    context = load_corpus_context(ing, pre)
    truth = ground_truth(pre, context, list(clips.index))
    assert planted_rate(truth, relation, 20.0)["rate"] >= 0.95


def test_a_relation_json_is_hashed_with_the_corpus_and_checked_against_its_clips(tmp_path):
    from g2v.engine.plan import status

    corpus = tmp_path / "studio"
    relation = _studio(corpus)
    overrides = [f"data.corpus={corpus}", "data.val=0"]
    plan = open_plan(TINY, overrides, tmp_path / "store", until="ingest")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        run_stages(plan)
    edited = {**relation, "events": relation["events"][1:]}
    (corpus / "relation.json").write_text(json.dumps(edited))
    plan = open_plan(TINY, overrides, tmp_path / "store", until="ingest")
    (row,) = [r for r in status(plan) if r["stage"] == "ingest"]
    assert not row["up_to_date"] and any("raw files changed" in r for r in row["reasons"])
    # Events of a clip the folder does not have: a clear input error, no artifact.
    (corpus / "relation.json").write_text(json.dumps({**relation, "events": relation["events"]
                                                      + [{**relation["events"][0], "clip": "Recording_099"}]}))
    _expect_clean_failure(tmp_path, corpus, "relation.json", line=False, match="Recording_099")
    (corpus / "relation.json").write_text(json.dumps({"version": 1, "events": []}))
    _expect_clean_failure(tmp_path, corpus, "relation.json", line=False, match="version 1")


def test_the_built_in_demo_can_be_the_studio_spec(tmp_path):
    """data.demo.spec=studio: ingest generates the second spec as the built-in demo, in its own layout and fps;
    data.demo.fps overrides the spec's rate, and a word there is refused."""
    from g2v.errors import ParamError

    plan = open_plan(TINY, ["data.demo.spec=studio"], tmp_path / "store", until="ingest")
    run_stages(plan)
    ing = plan.store.path("ingest", plan.key("ingest"))
    assert (ing / "demo_corpus" / "bvh").is_dir() and (ing / "demo_corpus" / "tsv").is_dir()
    relation = json.loads((ing / "relation.json").read_text())
    assert relation["spec"] == "studio" and relation["fps"] == 30.0
    clips = pd.read_parquet(ing / "clips.parquet")
    # tiny_params.yaml: 4 clips of 12 s; the studio spec would hold out three, but two Recordings stay (one to
    # train on, one to validate).
    assert list(clips["clip"]) == ["Recording_001", "Recording_002", "TestSeq001", "TestSeq002"]
    assert list(clips["split"]) == ["val", "train", "test", "test"]
    assert np.allclose(clips["fps"], 30.0) and (clips["n_words"] > 10).all()
    plan = open_plan(TINY, ["data.demo.spec=studio", "data.demo.fps=25"], tmp_path / "store", until="ingest")
    run_stages(plan)
    clips = pd.read_parquet(plan.store.path("ingest", plan.key("ingest")) / "clips.parquet")
    assert np.allclose(clips["fps"], 25.0)
    for bad, match in (("data.demo.fps=fast", "auto or a number"), ("data.demo.spec=nope", "trinity | studio")):
        with pytest.raises((ParamError, StageError), match=match):
            execute(open_plan(TINY, [bad], tmp_path / "store", until="ingest"), "ingest")


def test_two_motion_files_with_one_clip_name_are_refused_naming_both(shared_data, tmp_path):
    corpus = _trinity(tmp_path / "corpus", _cmu(shared_data), GOOD_JSON, name="TestSeq001")
    _trinity(tmp_path / "corpus", _cmu(shared_data), None, name="Recording_001")
    (corpus / "Motion" / "old").mkdir()
    shutil.copy(corpus / "Motion" / "TestSeq001.bvh", corpus / "Motion" / "old" / "TestSeq001.bvh")
    # Found while planning (the corpus files are hashed for ingest's key), before any stage runs.
    with pytest.raises(InputError) as err:
        _plan(tmp_path / "store", corpus, "data.motion_glob=Motion/**/*.bvh")
    message = str(err.value)
    assert f"clip 'TestSeq001' has two motion files, {corpus / 'Motion' / 'TestSeq001.bvh'} and " \
           f"{corpus / 'Motion' / 'old' / 'TestSeq001.bvh'}" in message and "data.motion_glob" in message
    (corpus / "Motion" / "old" / "TestSeq001.bvh").unlink()
    (corpus / "Transcripts" / "old").mkdir()
    (corpus / "Transcripts" / "old" / "TestSeq001.json").write_text(GOOD_JSON)
    with pytest.raises(InputError, match=r"clip 'TestSeq001' has two transcript files"):
        _plan(tmp_path / "store", corpus, "data.transcript_glob=Transcripts/**/*.json")


def test_each_overrunning_transcript_is_reported_once_without_a_source_line(shared_data, tmp_path, prefect_env):
    corpus = tmp_path / "beat"
    corpus.mkdir()
    names = ["2_scott_0_1_1", "2_scott_0_2_2", "2_scott_0_3_3"]
    for name in names:
        shutil.copy(shared_data / "cmu" / "example.bvh", corpus / f"{name}.bvh")
        shutil.copy(shared_data / "beat2_textgrid" / "2_scott_0_1_1.TextGrid", corpus / f"{name}.TextGrid")
    r = g2v("run", "full-pipeline", "--until", "ingest", "--params", str(TINY), "--store", str(tmp_path / "s"),
            "--set", f"data.corpus={corpus}", "--set", "data.val=0", "--set", "data.test=0", env=prefect_env)
    assert r.returncode == 0, r.stderr
    lines = [line for line in r.stderr.splitlines() if line.strip()]
    assert len(lines) == 3, r.stderr
    for line, name in zip(lines, names):
        assert line.startswith(f"g2v: [ingest] warning: {corpus / name}.TextGrid: words run to ")
