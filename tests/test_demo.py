"""The demo corpus generator (g2v.demo) and the planted-relation detector (g2v.demo.relation)."""
from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pytest

from g2v.demo.corpus import clip_names, generate_demo_corpus
from g2v.demo.gestures import GESTURES, gesture_offsets
from g2v.demo.grammar import TRIGGERS
from g2v.demo.relation import (ACCEPT_RATIO, classify_onsets, gesture_templates, onset_distances,
                               planted_rate)
from g2v.demo.rig import HIPS_HEIGHT_CM, demo_skeleton, rest_pose
from g2v.errors import ParamError
from g2v.motion.bvh import read_bvh
from g2v.motion.resample import resample_rotations
from g2v.motion.skeleton import CANONICAL_JOINTS, resolve_joint_map, select_rotations

FPS = 20.0


@pytest.fixture(scope="module")
def corpus(tmp_path_factory) -> tuple[Path, dict]:
    out = tmp_path_factory.mktemp("demo")
    return out, generate_demo_corpus(out)


@pytest.fixture(scope="module")
def ground_truth(corpus) -> dict[str, np.ndarray]:
    """The 15 canonical joints at 20 fps, read back from the written BVH files."""
    out, _ = corpus
    rotations = {}
    for path in sorted((out / "Motion").glob("*.bvh")):
        motion = read_bvh(path)
        joint_map = resolve_joint_map(motion.skeleton.names, "trinity", path)
        R15 = select_rotations(motion.rotations(), motion.skeleton.names, joint_map)
        rotations[path.stem] = resample_rotations(R15, motion.fps, FPS)
    return rotations


def _files(root: Path) -> dict[str, bytes]:
    return {str(p.relative_to(root)): p.read_bytes() for p in sorted(root.rglob("*")) if p.is_file()}


def _windows(relation: dict, clip: str) -> list[tuple[float, float]]:
    return [(e["start"], e["end"]) for e in relation["events"] if e["clip"] == clip]


# ------------------------------------------------------------------------------------------------
# Generator

def test_same_arguments_give_byte_identical_files(tmp_path):
    a, b, c = tmp_path / "a", tmp_path / "b", tmp_path / "c"
    for d in (a, b, c):
        d.mkdir()
    ra = generate_demo_corpus(a, n_clips=3, clip_seconds=8.0, seed=7)
    rb = generate_demo_corpus(b, n_clips=3, clip_seconds=8.0, seed=7)
    generate_demo_corpus(c, n_clips=3, clip_seconds=8.0, seed=8)
    assert ra == rb
    files = _files(a)
    assert files == _files(b)
    assert sorted(files) == sorted(_files(c))
    assert files["Motion/Recording_001.bvh"] != _files(c)["Motion/Recording_001.bvh"]
    assert not [n for n in files if n.split("/")[-1].startswith(".")]  # no temporary files left


def test_layout_and_clip_names(corpus):
    out, relation = corpus
    names = [f"Recording_{i:03d}" for i in range(1, 9)] + ["TestSeq001", "TestSeq002"]
    assert sorted(p.stem for p in (out / "Motion").glob("*.bvh")) == sorted(names)
    assert sorted(p.stem for p in (out / "Transcripts").glob("*.json")) == sorted(names)
    assert json.loads((out / "relation.json").read_text()) == relation
    assert clip_names(1) == ["Recording_001"]
    assert clip_names(2) == ["Recording_001", "TestSeq001"]


def test_relation_schema(corpus):
    _, relation = corpus
    assert relation["version"] == 1
    assert relation["fps"] == 59.94 and relation["gesture_seconds"] == 1.0
    assert relation["triggers"] == TRIGGERS and len(set(TRIGGERS.values())) == 6
    assert set(relation["gestures"]) == set(TRIGGERS.values())
    assert all(isinstance(d, str) and d for d in relation["gestures"].values())
    for e in relation["events"]:
        assert set(e) == {"clip", "word", "start", "end", "gesture"}
        assert relation["triggers"][e["word"]] == e["gesture"]


def test_bad_arguments_are_refused(tmp_path):
    with pytest.raises(ParamError):
        generate_demo_corpus(tmp_path, n_clips=0)
    with pytest.raises(ParamError):
        generate_demo_corpus(tmp_path, clip_seconds=2.0)
    with pytest.raises(ParamError, match="does not exist"):
        generate_demo_corpus(tmp_path / "missing")


def test_bvh_files_read_back_with_trinity_channels(corpus):
    out, _ = corpus
    motion = read_bvh(out / "Motion" / "TestSeq002.bvh")
    assert motion.n_frames == round(30.0 * 59.94)
    assert motion.fps == pytest.approx(59.94)
    sk = motion.skeleton
    assert sk.names[0] == "Hips"
    assert sk.joints[0].channels == ["Xposition", "Yposition", "Zposition", "Zrotation", "Xrotation",
                                     "Yrotation"]
    assert all(j.channels == ["Zrotation", "Xrotation", "Yrotation"] for j in sk.joints[1:])
    assert set(CANONICAL_JOINTS) <= set(sk.names)
    for extra in ("RightHandIndex1", "RightHandIndex2", "LeftHandThumb1", "RightUpLeg", "LeftFoot"):
        assert extra in sk.names
    assert sk.joints[sk.index("Head")].end_site is not None
    # Middle (X) angles stay clear of the ZXY gimbal lock at +-90 degrees (see g2v.demo.gestures).
    x_columns = [sk.rotation_columns(j.name)[1] for j in sk.joints]
    assert np.abs(motion.values[:, x_columns]).max() < 75
    # The whole written skeleton, not just its names, is the rig's.
    rig = demo_skeleton()
    for a, b in zip(sk.joints, rig.joints):
        assert (a.name, a.parent) == (b.name, b.parent)
        np.testing.assert_array_equal(a.offset, b.offset)


def test_skeleton_conventions_y_up_facing_z_left_at_plus_x():
    sk = demo_skeleton()
    for j in sk.joints:
        if j.name.startswith("Left"):
            twin = sk.joints[sk.index(j.name.replace("Left", "Right"))]
            np.testing.assert_array_equal(j.offset, twin.offset * [-1, 1, 1])
            assert sk.joints[j.parent].name == sk.joints[twin.parent].name.replace("Right", "Left")
            if j.end_site is not None:
                np.testing.assert_array_equal(j.end_site, twin.end_site * [-1, 1, 1])
    assert sk.joints[sk.index("LeftArm")].offset[0] > 0          # left side at +X
    assert sk.joints[sk.index("Spine1")].offset[1] > 0           # up is +Y
    assert sk.joints[sk.index("RightFoot")].end_site[2] > 0      # toes point forward, +Z


def _pose_values(u: float, gesture: str | None) -> np.ndarray:
    """One frame of channel values: rest pose plus a planted gesture at normalised time u."""
    sk = demo_skeleton()
    values = np.zeros((1, sk.n_channels))
    values[0, 1] = HIPS_HEIGHT_CM
    offsets = gesture_offsets(gesture, np.array([u])) if gesture else {}
    for name, angles in rest_pose().items():
        values[0, sk.rotation_columns(name)] += angles
    for name, angles in offsets.items():
        values[0, sk.rotation_columns(name)] += angles[0]
    return values


def test_gestures_do_what_their_descriptions_say():
    kinematics = pytest.importorskip("g2v.motion.kinematics")
    sk = demo_skeleton()

    def positions(u: float, gesture: str | None) -> dict[str, np.ndarray]:
        P = kinematics.forward_kinematics(sk, _pose_values(u, gesture))[0]
        return dict(zip(sk.names, P))

    rest = positions(0.0, None)
    # At rest the hands hang at hip height, by the sides, and the figure is exactly symmetric.
    assert rest["RightHand"][1] < rest["Spine"][1] + 5
    for name in sk.names:
        twin = name.replace("Right", "Left") if "Right" in name else name.replace("Left", "Right")
        np.testing.assert_allclose(rest[name], rest[twin] * [-1, 1, 1], atol=1e-9)
    point, raise_, wide = positions(0.5, "point"), positions(0.5, "raise"), positions(0.68, "sweep")
    shrug, chest, nod = positions(0.5, "shrug"), positions(0.5, "chest"), positions(0.22, "nod")
    shoulder_y = rest["RightArm"][1]
    assert point["RightHand"][2] > 40 and point["RightHand"][1] > shoulder_y - 5   # forward, shoulder high
    assert raise_["RightHand"][1] > rest["Head"][1] + 15                           # above the head
    assert wide["RightHand"][0] < -55 and wide["LeftHand"][0] > 55                 # arms wide open
    assert shrug["RightArm"][1] > rest["RightArm"][1] + 2                          # shoulders up
    assert abs(shrug["RightHand"][0]) > abs(shrug["RightForeArm"][0]) + 10         # forearms out
    assert abs(chest["RightHand"][0]) < 10 and abs(chest["LeftHand"][0]) < 10      # hands meet in front
    assert chest["RightHand"][1] > rest["Spine2"][1]                               # at chest height
    assert nod["Head"][2] > rest["Head"][2] + 5                                    # head goes forward
    # One-handed gestures leave the left arm hanging (the point only turns the chest a little).
    np.testing.assert_allclose(raise_["LeftHand"], rest["LeftHand"], atol=1e-9)
    assert point["LeftHand"][1] == pytest.approx(rest["LeftHand"][1], abs=1e-6)


def test_gestures_start_and_end_at_rest_with_zero_velocity():
    u = np.array([-0.01, 0.0, 1e-3, 1.0 - 1e-3, 1.0])
    for name in GESTURES:
        peak = max(np.abs(v).max() for v in gesture_offsets(name, np.linspace(0, 1, 50)).values())
        assert peak > 15
        for amp, jitter in ((1.0, 0.0), (1.15, 0.15), (0.85, -0.15)):
            off = gesture_offsets(name, u, amp, jitter)
            for values in off.values():
                assert np.all(values[[0, 1, 4]] == 0)
                # 1 ms from either end a gesture with non-zero end velocity would be ~5e-3 of its peak.
                assert np.abs(values[[2, 3]]).max() < 2e-4 * peak


def test_transcripts_are_google_json_matching_the_events(corpus):
    transcripts = pytest.importorskip("g2v.text.transcripts")
    from g2v.text.normalise import normalise_word
    out, relation = corpus
    time_text = re.compile(r"^\d+\.\d{3}s$")
    vocabulary: set[str] = set()
    surface: set[str] = set()
    for path in sorted((out / "Transcripts").glob("*.json")):
        raw = json.loads(path.read_text())
        for k, segment in enumerate(raw):
            assert segment["language_code"] == "en-us"
            best = segment["alternatives"][0]
            assert 0 < best["confidence"] < 1
            assert best["transcript"].strip() == " ".join(w["word"].rstrip(".,?!") for w in best["words"])
            assert best["transcript"].startswith(" ") == (k > 0)
            for w in best["words"]:
                assert time_text.match(w["start_time"]) and time_text.match(w["end_time"])
        table = transcripts.read_google_json(path)
        assert len(table) == sum(len(s["alternatives"][0]["words"]) for s in raw)
        durations = table["end"] - table["start"]
        assert durations.min() >= 0.2 - 1e-9 and durations.max() <= 0.5 + 1e-9
        assert np.all(np.diff(table["start"].to_numpy()) > 0)
        # Sentence pauses: at least 0.4 s between one segment's last word and the next one's first.
        ends = [float(s["alternatives"][0]["words"][-1]["end_time"][:-1]) for s in raw]
        starts = [float(s["alternatives"][0]["words"][0]["start_time"][:-1]) for s in raw]
        assert min(b - a for a, b in zip(ends[:-1], starts[1:])) >= 0.4 - 1e-9
        norms = [normalise_word(w) for w in table["word"]]
        surface.update(table["word"])
        vocabulary.update(norms)
        # Every trigger word in the transcript is a planted event at that word's onset, and back.
        said = sorted((start, n) for n, start in zip(norms, table["start"]) if n in TRIGGERS)
        planted = sorted((e["start"], e["word"]) for e in relation["events"] if e["clip"] == path.stem)
        assert said == planted
    assert 60 <= len(vocabulary) <= 120
    # Like ASR output: case and some punctuation kept on the words.
    assert "I" in surface and any(w[0].isupper() and w != "I" for w in surface)
    assert any(w.endswith(".") for w in surface) and any(w.endswith(",") for w in surface)


def test_every_trigger_is_frequent(corpus):
    _, relation = corpus
    counts = {w: sum(e["word"] == w for e in relation["events"]) for w in TRIGGERS}
    assert min(counts.values()) >= 15, counts


def test_trigger_onsets_on_whole_seconds_and_spaced(corpus, ground_truth):
    _, relation = corpus
    for clip, R in ground_truth.items():
        starts = [s for s, _ in _windows(relation, clip)]
        assert starts, clip
        for s, e in _windows(relation, clip):
            assert s == int(s) and e - s == 1.0
            assert e <= len(R) / FPS
        assert np.all(np.diff(starts) >= 2.0)  # one gesture length of gap between planted gestures


def test_beats_move_the_forearms_while_words_are_spoken(corpus):
    transcripts = pytest.importorskip("g2v.text.transcripts")
    out, relation = corpus
    motion = read_bvh(out / "Motion" / "Recording_001.bvh")
    t = np.arange(motion.n_frames) / motion.fps
    elbow = motion.values[:, motion.skeleton.rotation_columns("RightForeArm")[2]]
    elbow = np.abs(elbow - np.median(elbow))
    table = transcripts.read_google_json(out / "Transcripts" / "Recording_001.json")
    speaking = np.zeros_like(t, dtype=bool)
    for s, e in zip(table["start"], table["end"]):
        speaking |= (t >= s) & (t < e + 0.3)
    planted = np.zeros_like(t, dtype=bool)
    for s, e in _windows(relation, "Recording_001"):
        planted |= (t >= s - 0.1) & (t < e + 0.1)
    assert elbow[speaking & ~planted].mean() > 2 * elbow[~speaking & ~planted].mean()


# ------------------------------------------------------------------------------------------------
# Detector

def test_templates_shape_and_rest_start():
    templates = gesture_templates(FPS)
    assert set(templates) == set(GESTURES)
    for T in templates.values():
        assert T.shape == (20, 15, 3, 3)
        np.testing.assert_allclose(T @ np.swapaxes(T, -1, -2), np.broadcast_to(np.eye(3), T.shape), atol=1e-12)
    rests = np.stack([T[0] for T in templates.values()])
    np.testing.assert_allclose(rests, np.broadcast_to(rests[0], rests.shape), atol=1e-12)
    assert gesture_templates(30.0, 1.5)["nod"].shape == (45, 15, 3, 3)


def test_detector_never_confuses_one_template_for_another():
    templates = gesture_templates(FPS)
    names = list(templates)
    rest_distance = {n: float(np.linalg.norm((T - T[:1]).reshape(20, -1), axis=1).mean())
                     for n, T in templates.items()}
    for a in names:
        d = onset_distances(templates[a], 0.0, templates, FPS)
        assert d[a] == 0.0
        for b in names:
            if b != a:  # a performed perfectly is far outside b's acceptance region
                assert d[b] > 1.3 * ACCEPT_RATIO * rest_distance[b], (a, b, d[b] / rest_distance[b])
    # Whole sequences of templates, back to back, are read back in order; rest in between is None.
    rest = np.broadcast_to(templates["nod"][:1], (20, 15, 3, 3))
    motion = np.concatenate([np.concatenate([templates[n], rest]) for n in names])
    onsets = [2.0 * k for k in range(len(names))] + [2.0 * k + 1.0 for k in range(len(names))]
    assert classify_onsets(motion, onsets, templates, FPS) == names + [None] * len(names)
    assert classify_onsets(motion, [len(motion) / FPS + 1.0], templates, FPS) == [None]


def test_planted_rate_on_ground_truth_is_high(corpus, ground_truth):
    _, relation = corpus
    result = planted_rate(ground_truth, relation, FPS)
    assert result["n_events"] == len(relation["events"])
    assert result["rate"] >= 0.9
    assert min(result["per_gesture"].values()) >= 0.9
    assert set(result["confusion"]) == set(GESTURES)
    test = planted_rate(ground_truth, relation, FPS, clips=["TestSeq001", "TestSeq002"])
    assert test["n_events"] == sum(e["clip"].startswith("TestSeq") for e in relation["events"]) > 0
    assert test["rate"] >= 0.9
    with pytest.raises(ValueError, match="no motion"):
        planted_rate({}, relation, FPS, clips=["TestSeq001"])


def test_detector_allows_a_small_lag_only(corpus, ground_truth):
    _, relation = corpus

    def delayed(frames: int) -> dict[str, np.ndarray]:
        return {c: np.concatenate([np.repeat(R[:1], frames, axis=0), R[:len(R) - frames]])
                for c, R in ground_truth.items()}

    assert planted_rate(delayed(2), relation, FPS)["rate"] >= 0.9
    assert planted_rate(delayed(10), relation, FPS)["rate"] <= 0.2


def test_rate_is_low_at_non_trigger_times(corpus, ground_truth):
    _, relation = corpus
    rng = np.random.default_rng(0)
    shifted = []
    for clip, R in ground_truth.items():
        taken = _windows(relation, clip)
        free = [float(s) for s in range(int(len(R) / FPS) - 1)
                if not any(s < e and a < s + 1.0 for a, e in taken)]
        for e, s in zip((e for e in relation["events"] if e["clip"] == clip),
                        rng.choice(free, size=len(taken), replace=False)):
            shifted.append({**e, "start": s, "end": s + 1.0})
    result = planted_rate(ground_truth, {**relation, "events": shifted}, FPS)
    assert result["n_events"] == len(relation["events"])
    assert result["rate"] <= 0.2
    # Not just the wrong gesture: at idle times the detector sees no planted gesture at all.
    n_none = sum(row.get("none", 0) for row in result["confusion"].values())
    assert n_none >= 0.9 * result["n_events"]


def test_rate_is_low_on_motion_shuffled_in_one_second_blocks(corpus, ground_truth):
    _, relation = corpus
    rng = np.random.default_rng(0)
    shuffled = {}
    for clip, R in ground_truth.items():
        n = len(R) // 20
        blocks = R[:n * 20].reshape(n, 20, 15, 3, 3)[rng.permutation(n)]
        shuffled[clip] = np.concatenate([blocks.reshape(-1, 15, 3, 3), R[n * 20:]])
    assert planted_rate(shuffled, relation, FPS)["rate"] <= 0.2
