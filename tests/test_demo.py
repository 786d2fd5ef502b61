"""Planted corpora (g2v.demo: the default demo and the studio spec) and the planted-relation detector."""
from __future__ import annotations

import dataclasses
import json
import re
import warnings
from pathlib import Path

import numpy as np
import pytest
from scipy.ndimage import median_filter

from g2v.demo.corpus import clip_names, generate_demo_corpus, read_back_rotations, relation_of
from g2v.demo.gestures import gesture_offsets
from g2v.demo.relation import (ACCEPT_RATIO, Templates, check_relation, classify_onsets, gesture_templates,
                               onset_ratios, planted_rate)
from g2v.demo.spec import LAYOUTS, MAX_MIDDLE_DEGREES
from g2v.demo.specs import SPECS, get_spec
from g2v.errors import ParamError
from g2v.motion.bvh import read_bvh
from g2v.motion.skeleton import CANONICAL_JOINTS, guess_joint_map, resolve_joint_map
from g2v.motion.smooth import smooth_rotations
from g2v.params import load_defaults
from g2v.text.normalise import normalise_word
from g2v.text.transcripts import read_transcript

FPS = 20.0
TRINITY = get_spec("trinity")
# Small enough for a test, large enough for every gesture and movement to occur: (n_clips, clip_seconds).
SIZES = {"trinity": (10, 30.0), "studio": (5, 40.0)}


@dataclasses.dataclass
class Corpus:
    spec: str
    root: Path
    relation: dict

    @property
    def motion_dir(self) -> Path:
        return self.root / LAYOUTS[get_spec(self.spec).layout][0]


def _read_back(root: Path, relation: dict, fps: float = FPS) -> dict[str, np.ndarray]:
    """The 15 canonical joints at `fps`, read back from the written BVH files as preprocess does."""
    return read_back_rotations(root, fps)


@pytest.fixture(scope="module", params=sorted(SPECS))
def corpus(request, tmp_path_factory) -> Corpus:
    out = tmp_path_factory.mktemp(request.param)
    n_clips, seconds = SIZES[request.param]
    return Corpus(request.param, out, generate_demo_corpus(out, spec=request.param, n_clips=n_clips,
                                                           clip_seconds=seconds))


@pytest.fixture(scope="module")
def ground_truth(corpus) -> dict[str, np.ndarray]:
    return _read_back(corpus.root, corpus.relation)


def _files(root: Path) -> dict[str, bytes]:
    return {str(p.relative_to(root)): p.read_bytes() for p in sorted(root.rglob("*")) if p.is_file()}


def _windows(relation: dict, clip: str, key: str = "events") -> list[tuple[float, float]]:
    return [(e["start"], e["end"]) for e in relation[key] if e["clip"] == clip]


# ------------------------------------------------------------------------------------------------
# Generator

@pytest.mark.parametrize("spec", sorted(SPECS))
def test_same_arguments_give_byte_identical_files(spec, tmp_path):
    a, b, c = tmp_path / "a", tmp_path / "b", tmp_path / "c"
    for d in (a, b, c):
        d.mkdir()
    ra = generate_demo_corpus(a, spec=spec, n_clips=3, clip_seconds=8.0, seed=7)
    rb = generate_demo_corpus(b, spec=spec, n_clips=3, clip_seconds=8.0, seed=7)
    generate_demo_corpus(c, spec=spec, n_clips=3, clip_seconds=8.0, seed=8)
    assert ra == rb
    files = _files(a)
    assert files == _files(b)
    assert sorted(files) == sorted(_files(c))
    first = f"{LAYOUTS[get_spec(spec).layout][0]}/Recording_001.bvh"
    assert files[first] != _files(c)[first]
    assert not [n for n in files if n.split("/")[-1].startswith(".")]  # no temporary files left


def test_a_clip_does_not_depend_on_how_many_clips_follow(tmp_path):
    """Per-clip random streams: the first clip's motion is the same in a 2-clip and a 4-clip corpus."""
    (tmp_path / "a").mkdir()
    (tmp_path / "b").mkdir()
    generate_demo_corpus(tmp_path / "a", n_clips=2, clip_seconds=8.0)
    generate_demo_corpus(tmp_path / "b", n_clips=4, clip_seconds=8.0)
    assert (tmp_path / "a/Motion/Recording_001.bvh").read_bytes() == \
        (tmp_path / "b/Motion/Recording_001.bvh").read_bytes()


def test_layout_and_clip_names(corpus):
    spec = get_spec(corpus.spec)
    motion_dir, text_dir, suffix = LAYOUTS[spec.layout]
    n_clips = SIZES[corpus.spec][0]
    names = clip_names(n_clips, spec.n_test)
    assert names[-spec.n_test:] == [f"TestSeq{i + 1:03d}" for i in range(spec.n_test)]
    assert sorted(p.stem for p in (corpus.root / motion_dir).glob("*.bvh")) == sorted(names)
    assert sorted(p.stem for p in (corpus.root / text_dir).glob(f"*{suffix}")) == sorted(names)
    assert sorted(p.name for p in corpus.root.iterdir()) == sorted([motion_dir, text_dir, "relation.json"])
    assert json.loads((corpus.root / "relation.json").read_text()) == corpus.relation
    assert clip_names(1) == ["Recording_001"]
    assert clip_names(2) == ["Recording_001", "TestSeq001"]
    assert clip_names(3) == ["Recording_001", "Recording_002", "TestSeq001"]
    assert clip_names(4, 3) == ["Recording_001", "Recording_002", "TestSeq001", "TestSeq002"]
    assert clip_names(10, 3)[-4:] == ["Recording_007", "TestSeq001", "TestSeq002", "TestSeq003"]


def test_relation_schema(corpus):
    relation, spec = corpus.relation, get_spec(corpus.spec)
    check_relation(relation, clip_names(SIZES[corpus.spec][0], spec.n_test))
    assert relation["version"] == 2 and relation["spec"] == corpus.spec
    assert relation["fps"] == spec.fps and relation["layout"] == spec.layout
    assert relation["triggers"] == dict(spec.lexicon.triggers)
    assert set(relation["gestures"]) == set(relation["triggers"].values())
    assert list(relation["rig"]["canonical"]) == list(CANONICAL_JOINTS)
    for c, entry in relation["rig"]["canonical"].items():
        if entry["joint"] is not None:
            assert entry["order"] == spec.rig.rotation_order and len(entry["rest"]) == 3
    for name, g in relation["gestures"].items():
        assert g["description"] and g["seconds"] == spec.gestures[name].seconds
        assert [k["u"] for k in g["keys"]] == sorted(k["u"] for k in g["keys"])
        # Two-handed keys carry both sides already, so the detector needs no mirror convention.
        assert g["two_handed"] == any(spec.rig.left in j for k in g["keys"] for j in k["pose"])
    for e in relation["events"]:
        assert set(e) == {"clip", "word", "start", "end", "gesture"}
        assert relation["triggers"][e["word"]] == e["gesture"]
        assert e["end"] == pytest.approx(e["start"] + relation["gestures"][e["gesture"]]["seconds"], abs=1e-9)
    for m in relation["spontaneous"]:
        assert set(m) == {"clip", "kind", "start", "end"}
        assert m["kind"] not in relation["gestures"]


def test_bad_arguments_are_refused(tmp_path):
    with pytest.raises(ParamError):
        generate_demo_corpus(tmp_path, n_clips=0)
    with pytest.raises(ParamError, match="longest planted gesture"):
        generate_demo_corpus(tmp_path, clip_seconds=3.0)
    with pytest.raises(ParamError, match="does not exist"):
        generate_demo_corpus(tmp_path / "missing")
    with pytest.raises(ParamError, match="trinity"):
        generate_demo_corpus(tmp_path, spec="nope")
    with pytest.raises(ParamError, match="fps"):
        generate_demo_corpus(tmp_path, fps=0.0)


def test_bvh_files_read_back_with_the_rig_channels(corpus):
    spec = get_spec(corpus.spec)
    rig = spec.rig
    n_clips, seconds = SIZES[corpus.spec]
    motion = read_bvh(corpus.motion_dir / "TestSeq001.bvh")
    assert motion.n_frames == round(seconds * spec.fps)
    assert motion.fps == pytest.approx(spec.fps)
    sk = motion.skeleton
    assert sk.names[0] == rig.root
    assert sk.joints[0].channels == ["Xposition", "Yposition", "Zposition"] + list(rig.rotation_channels)
    assert all(j.channels == list(rig.rotation_channels) for j in sk.joints[1:])
    assert all(sk.rotation_order(j.name) == rig.rotation_order for j in sk.joints)
    assert guess_joint_map(sk.names) == rig.joint_map
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        jm = resolve_joint_map(sk.names, rig.joint_map)
    assert dict(zip(jm.canonical, jm.source)) == dict(rig.canonical)
    # Only a joint the rig lacks is reported missing (the studio rig's Neck1, like Talking With Hands').
    missing = [c for c, j in rig.canonical.items() if j is None]
    assert list(jm.missing) == missing
    assert [str(w.message) for w in caught] == ([f"joint map '{rig.joint_map}' has no source for {missing}; "
                                                 "identity rotations will be used there"] if missing else [])
    # Middle angles stay clear of the gimbal lock at +-90 degrees, amplitude, drift and noise included.
    middle = [sk.rotation_columns(j.name)[1] for j in sk.joints]
    assert np.abs(motion.values[:, middle]).max() < 80
    # The whole written skeleton, not just its names, is the rig's.
    for a, b in zip(sk.joints, rig.skeleton().joints):
        assert (a.name, a.parent) == (b.name, b.parent)
        np.testing.assert_array_equal(a.offset, b.offset)


@pytest.mark.parametrize("spec", sorted(SPECS))
def test_skeleton_is_mirror_symmetric_y_up_facing_z(spec):
    rig = get_spec(spec).rig
    sk = rig.skeleton()
    lefts = [j for j in sk.joints if rig.left in j.name]
    assert len(lefts) == sum(rig.right in j.name for j in sk.joints) > 5
    for j in lefts:
        twin = sk.joints[sk.index(j.name.replace(rig.left, rig.right))]
        np.testing.assert_array_equal(j.offset, twin.offset * [-1, 1, 1])
        assert sk.joints[j.parent].name == rig.twin(sk.joints[twin.parent].name)
        if j.end_site is not None:
            np.testing.assert_array_equal(j.end_site, twin.end_site * [-1, 1, 1])
    assert sk.joints[sk.index(rig.canonical["LeftArm"])].offset[0] > 0   # left side at +X
    assert sk.joints[sk.index(rig.canonical["Spine1"])].offset[1] > 0    # up is +Y
    # Mirroring flips the angles about the two non-lateral axes, whatever the rotation order.
    assert list(rig.mirror_signs) == [1.0 if a == "X" else -1.0 for a in rig.rotation_order]


@pytest.mark.parametrize("spec", sorted(SPECS))
def test_key_poses_keep_the_middle_angle_off_gimbal_lock(spec):
    s = get_spec(spec)
    for g in list(s.gestures.values()) + list(s.base.spontaneous):
        for _, pose in g.absolute_keys(s.rig):
            assert max(abs(a[1]) for a in pose.values()) <= MAX_MIDDLE_DEGREES, g.name
    assert max(abs(a[1]) for a in s.rig.rest_pose().values()) <= MAX_MIDDLE_DEGREES


def _positions(spec, pose: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """World positions of every joint for one frame: the rest pose with `pose`'s joints replaced."""
    from g2v.motion.kinematics import forward_kinematics
    rig = spec.rig
    sk = rig.skeleton()
    values = np.zeros((1, sk.n_channels))
    values[0, 1] = rig.hips_height
    for name, angles in {**rig.rest_pose(), **pose}.items():
        values[0, sk.rotation_columns(name)] = angles
    return dict(zip(sk.names, forward_kinematics(sk, values)[0]))


def _at(spec, gesture: str, u: float) -> dict[str, np.ndarray]:
    g = spec.gestures.get(gesture) or {m.name: m for m in spec.base.spontaneous}[gesture]
    rest = spec.rig.rest_pose()
    offsets = gesture_offsets(g, spec.rig, np.array([u]))
    return _positions(spec, {n: rest.get(n, np.zeros(3)) + v[0] for n, v in offsets.items()})


def test_trinity_gestures_do_what_their_descriptions_say():
    s = TRINITY
    rest = _positions(s, {})
    # At rest the hands hang at hip height, by the sides, and the figure is exactly symmetric.
    assert rest["RightHand"][1] < rest["Spine"][1] + 5
    for name in rest:
        np.testing.assert_allclose(rest[name], rest[s.rig.twin(name) if "Right" in name
                                                    else name.replace("Left", "Right")] * [-1, 1, 1], atol=1e-9)
    point, raise_, wide = _at(s, "point", 0.5), _at(s, "raise", 0.5), _at(s, "sweep", 0.68)
    shrug, chest, nod = _at(s, "shrug", 0.5), _at(s, "chest", 0.5), _at(s, "nod", 0.22)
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
    # Spontaneous movements: the left hand to the chin, the hands together low in front.
    face, hands = _at(s, "face", 0.5), _at(s, "hands", 0.5)
    assert np.linalg.norm(face["LeftHand"] - rest["Head"]) < 25 and face["LeftHand"][2] > 5
    np.testing.assert_allclose(face["RightHand"], rest["RightHand"], atol=1e-9)
    assert abs(hands["RightHand"][0]) < 10 and hands["RightHand"][2] > 20
    assert hands["RightHand"][1] < rest["Spine2"][1]


def test_studio_gestures_do_what_their_descriptions_say():
    s = get_spec("studio")
    rest = _positions(s, {})
    shoulder_y, head = rest["b_r_arm"][1], rest["b_head"]
    # At rest the arms hang by the sides, wrists at hip height, and the figure is exactly symmetric.
    assert rest["b_r_wrist"][1] < rest["b_spine1"][1] and rest["b_r_wrist"][0] < -15
    for name in rest:
        if "b_r_" in name:
            np.testing.assert_allclose(rest[s.rig.twin(name)], rest[name] * [-1, 1, 1], atol=1e-9)
    halt, expand, press = _at(s, "halt", 0.5), _at(s, "expand", 0.65), _at(s, "press", 0.5)
    shake, wave = _at(s, "shake", 0.22), _at(s, "wave", 0.25)
    assert halt["b_r_wrist"][2] > 40 and abs(halt["b_r_wrist"][1] - shoulder_y) < 15      # forward, shoulder high
    assert halt["b_r_middle3"][1] > halt["b_r_wrist"][1] + 8                             # fingers up: palm out
    np.testing.assert_allclose(halt["b_l_wrist"], rest["b_l_wrist"], atol=2.0)           # the left arm hangs
    assert min(expand["b_r_wrist"][1], expand["b_l_wrist"][1]) > head[1] + 15            # both hands high ...
    assert expand["b_l_wrist"][0] - expand["b_r_wrist"][0] > 90                         # ... and wide
    assert press["b_r_wrist"][2] > 25 and press["b_l_wrist"][2] > 25                     # both hands in front
    assert rest["b_root"][1] < press["b_r_wrist"][1] < shoulder_y - 20                  # below the chest
    assert abs(press["b_r_middle3"][1] - press["b_r_wrist"][1]) < 10                    # palms flat
    assert abs(shake["b_r_eye"][0] - rest["b_r_eye"][0]) > 3                             # the head turns
    assert np.linalg.norm(shake["b_r_wrist"] - rest["b_r_wrist"]) < 1e-9
    assert wave["b_r_wrist"][1] > shoulder_y and wave["b_r_middle3"][1] > wave["b_r_wrist"][1]  # hand up by
    assert abs(wave["b_r_wrist"][0]) > 30                                                # the head, out
    # Spontaneous movements: the right hand to the mouth, the left hand up by the head.
    touch, scratch = _at(s, "touch", 0.5), _at(s, "scratch", 0.5)
    assert np.linalg.norm(touch["b_r_middle3"] - (head + [0.0, 5.0, 10.0])) < 15
    assert scratch["b_l_wrist"][1] > head[1] + 10 and scratch["b_l_wrist"][0] > 0
    np.testing.assert_allclose(scratch["b_r_wrist"], rest["b_r_wrist"], atol=1e-9)


@pytest.mark.parametrize("spec", sorted(SPECS))
def test_gestures_start_and_end_at_rest_with_zero_velocity(spec):
    s = get_spec(spec)
    u = np.array([-0.01, 0.0, 1e-3, 1.0 - 1e-3, 1.0])
    for g in list(s.gestures.values()) + list(s.base.spontaneous):
        peak = max(np.abs(v).max() for v in gesture_offsets(g, s.rig, np.linspace(0, 1, 50)).values())
        assert peak > 5, g.name
        for amp, jitter in ((1.0, 0.0), (1.15, 0.15), (0.85, -0.15)):
            for values in gesture_offsets(g, s.rig, u, amp, jitter).values():
                assert np.all(values[[0, 1, 4]] == 0)
                # 1 ms from either end a gesture with non-zero end velocity would be ~5e-3 of its peak.
                assert np.abs(values[[2, 3]]).max() < 2e-4 * peak


def test_trinity_transcripts_are_google_json_matching_the_events(tmp_path):
    out = tmp_path / "c"
    out.mkdir()
    relation = generate_demo_corpus(out, n_clips=4, clip_seconds=30.0)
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
        table = read_transcript(path, "google")
        assert len(table) == sum(len(s["alternatives"][0]["words"]) for s in raw)
        durations = table["end"] - table["start"]
        assert durations.min() >= 0.2 - 1e-9 and durations.max() <= 0.5 + 1e-9
        assert np.all(np.diff(table["start"].to_numpy()) > 0)
        # Sentence pauses: at least 0.4 s between one segment's last word and the next one's first.
        ends = [float(s["alternatives"][0]["words"][-1]["end_time"][:-1]) for s in raw]
        starts = [float(s["alternatives"][0]["words"][0]["start_time"][:-1]) for s in raw]
        assert min(b - a for a, b in zip(ends[:-1], starts[1:])) >= 0.4 - 1e-9
        surface.update(table["word"])
        vocabulary.update(normalise_word(w) for w in table["word"])
    assert 50 <= len(vocabulary) <= 120
    # Like ASR output: case and some punctuation kept on the words.
    assert "I" in surface and any(w[0].isupper() and w != "I" for w in surface)
    assert any(w.endswith(".") for w in surface) and any(w.endswith(",") for w in surface)


def test_every_trigger_word_in_a_transcript_is_a_planted_event_and_back(corpus):
    spec = get_spec(corpus.spec)
    _, text_dir, suffix = LAYOUTS[spec.layout]
    for path in sorted((corpus.root / text_dir).glob(f"*{suffix}")):
        table = read_transcript(path)
        said = sorted((start, n) for n, start in zip(map(normalise_word, table["word"]), table["start"])
                      if n in spec.lexicon.triggers)
        planted = sorted((e["start"], e["word"]) for e in corpus.relation["events"] if e["clip"] == path.stem)
        assert said == planted and planted, path.name


@pytest.mark.parametrize("spec", sorted(SPECS))
def test_no_filler_word_is_a_trigger_and_the_specs_share_no_trigger(spec):
    s = get_spec(spec)
    s.lexicon.check()
    fillers = {normalise_word(w) for ws in s.lexicon.words.values() for w in ws}
    assert not fillers & set(s.lexicon.triggers)
    for other in SPECS.values():
        if other.name != spec:
            assert not set(other.lexicon.triggers) & set(s.lexicon.triggers)
            assert not set(other.gestures) & set(s.gestures)
    broken = dataclasses.replace(s.lexicon, words={**s.lexicon.words, "extra": (sorted(s.lexicon.triggers)[0] + ".",)})
    with pytest.raises(ValueError, match="normalise to trigger"):
        broken.check()


def test_every_trigger_is_frequent_in_the_default_demo(corpus):
    if corpus.spec != "trinity":
        pytest.skip("the count applies to the default demo's 5 minutes")
    counts = {w: sum(e["word"] == w for e in corpus.relation["events"]) for w in TRINITY.lexicon.triggers}
    assert min(counts.values()) >= 15, counts


def test_onsets_fall_anywhere_in_time_to_the_millisecond(corpus):
    starts = np.array([e["start"] for e in corpus.relation["events"]])
    assert np.allclose(starts * 1000, np.round(starts * 1000), atol=1e-6)
    # Not on a grid: where an onset falls within the 1-s (20-frame) chunk is spread over the whole chunk.
    phase = np.mod(starts, 1.0)
    assert np.histogram(phase, bins=5, range=(0.0, 1.0))[0].min() >= 0.08 * len(starts)
    frame_phase = np.mod(starts * FPS, 1.0)   # and within a 20-fps frame
    assert 0.3 < np.mean(frame_phase < 0.5) < 0.7
    # Every planted gesture is longer than one 20-frame chunk, so most span two or three chunks.
    lengths = np.array([e["end"] - e["start"] for e in corpus.relation["events"]])
    assert lengths.min() > 20 / FPS
    spans = np.floor(np.array([e["end"] for e in corpus.relation["events"]]) - 1e-9) - np.floor(starts)
    assert np.mean(spans >= 1) > 0.9


def test_planted_gestures_never_overlap_and_keep_their_gap(corpus, ground_truth):
    relation = corpus.relation
    for clip, R in ground_truth.items():
        spans = _windows(relation, clip)
        assert spans, clip
        gaps = [b0 - a1 for (_, a1), (b0, _) in zip(spans[:-1], spans[1:])]
        assert min(gaps) >= relation["min_gap_seconds"] - 1e-9 >= 0.4 - 1e-9
        assert spans[-1][1] <= len(R) / FPS + 1e-9


def test_spontaneous_movements_keep_away_from_planted_gestures(corpus):
    relation = corpus.relation
    kinds = {m["kind"] for m in relation["spontaneous"]}
    assert kinds == {m.name for m in get_spec(corpus.spec).base.spontaneous}
    gap = relation["min_gap_seconds"]
    for m in relation["spontaneous"]:
        for a, b in _windows(relation, m["clip"]) + [(o["start"], o["end"]) for o in relation["spontaneous"]
                                                     if o["clip"] == m["clip"] and o is not m]:
            assert m["end"] + gap <= a + 1e-3 or b + gap <= m["start"] + 1e-3, (m, a, b)


def test_clips_are_spoken_by_different_speakers(corpus):
    """Each clip has its own posture: the median angles of a joint differ between clips by degrees."""
    spec = get_spec(corpus.spec)
    joint = spec.rig.canonical["RightForeArm"]
    medians = []
    for path in sorted(corpus.motion_dir.glob("*.bvh")):
        motion = read_bvh(path)
        medians.append(np.median(motion.values[:, motion.skeleton.rotation_columns(joint)], axis=0))
    assert np.std(medians, axis=0).max() > 1.5


def test_variability_zero_is_one_still_speaker(tmp_path):
    """data.demo.variability scales the between-clip and slow variability: at 0 every clip stands alike."""
    def spread(variability: float) -> tuple[float, dict]:
        out = tmp_path / f"v{variability}"
        out.mkdir()
        relation = generate_demo_corpus(out, n_clips=4, clip_seconds=20.0, variability=variability)
        medians = [np.median(read_bvh(p).values[:, TRINITY.rig.skeleton().rotation_columns("RightArm")], axis=0)
                   for p in sorted((out / "Motion").glob("*.bvh"))]
        return float(np.std(medians, axis=0).max()), relation

    still, relation = spread(0.0)
    assert still < 0.5 and relation["spontaneous"] == []
    assert spread(1.0)[0] > 3 * still
    with pytest.raises(ParamError, match="variability"):
        generate_demo_corpus(tmp_path, variability=-1.0)


def test_posture_drifts_slowly(tmp_path):
    """The OU walk adds slow wandering: 10-s means of the head's angles vary far more than without it."""
    def block_spread(spec) -> float:
        out = tmp_path / f"d{len(list(tmp_path.iterdir()))}"
        out.mkdir()
        generate_demo_corpus(out, spec=spec, n_clips=2, clip_seconds=60.0)
        motion = read_bvh(out / "Motion" / "Recording_001.bvh")
        head = motion.values[:, motion.skeleton.rotation_columns("Head")]
        n = int(10 * motion.fps)
        blocks = head[:len(head) // n * n].reshape(-1, n, 3).mean(axis=1)
        return float(blocks.std(axis=0).max())

    still = dataclasses.replace(TRINITY, base=dataclasses.replace(TRINITY.base, drift_scale=0.0))
    assert block_spread(TRINITY) > 2 * block_spread(still)


def test_beats_move_the_forearms_while_words_are_spoken(corpus):
    spec = get_spec(corpus.spec)
    _, text_dir, suffix = LAYOUTS[spec.layout]
    relation = corpus.relation
    motion = read_bvh(corpus.motion_dir / "Recording_001.bvh")
    t = np.arange(motion.n_frames) / motion.fps
    joint = spec.rig.canonical["RightForeArm"]
    flex = int(np.argmax(np.abs(spec.base.beat_shape[joint])))  # the channel a beat moves most
    elbow = motion.values[:, motion.skeleton.rotation_columns(joint)[flex]]
    # Against a moving median of 1.5 s, so the slow drift and the speaker's posture do not count.
    elbow = np.abs(elbow - median_filter(elbow, size=int(1.5 * motion.fps), mode="nearest"))
    table = read_transcript(corpus.root / text_dir / f"Recording_001{suffix}")
    speaking = np.zeros_like(t, dtype=bool)
    for s, e in zip(table["start"], table["end"]):
        speaking |= (t >= s) & (t < e + 0.3)
    busy = np.zeros_like(t, dtype=bool)
    for s, e in _windows(relation, "Recording_001") + _windows(relation, "Recording_001", "spontaneous"):
        busy |= (t >= s - 0.1) & (t < e + 0.1)
    assert elbow[speaking & ~busy].mean() > 1.5 * elbow[~speaking & ~busy].mean()


# ------------------------------------------------------------------------------------------------
# Detector

def test_templates_come_from_the_relation(corpus):
    relation = corpus.relation
    templates = gesture_templates(relation, FPS)
    assert set(templates) == set(relation["gestures"])
    for name, T in templates.items():
        assert T.shape == (round(relation["gestures"][name]["seconds"] * FPS), 15, 3, 3)
        np.testing.assert_allclose(T @ np.swapaxes(T, -1, -2), np.broadcast_to(np.eye(3), T.shape), atol=1e-12)
    rests = np.stack([T[0] for T in templates.values()])
    np.testing.assert_allclose(rests, np.broadcast_to(rests[0], rests.shape), atol=1e-12)
    # A joint the rig lacks (the studio rig has no Neck1) stays the identity, as preprocess makes it.
    for c, entry in relation["rig"]["canonical"].items():
        if entry["joint"] is None:
            np.testing.assert_array_equal(rests[0][CANONICAL_JOINTS.index(c)], np.eye(3))
    # Nothing but the relation: change a key pose there and the template changes.
    name = sorted(relation["gestures"])[0]
    edited = json.loads(json.dumps(relation))
    for k in edited["gestures"][name]["keys"]:
        for angles in k["pose"].values():
            angles[0] += 10.0
    assert not np.allclose(gesture_templates(edited, FPS)[name], templates[name])
    assert gesture_templates(relation, 30.0)[name].shape[0] == round(relation["gestures"][name]["seconds"] * 30)


def _performed(templates: Templates, name: str, fps: float) -> np.ndarray:
    """Gesture `name` performed perfectly from 1 s, with rest before and after."""
    return templates.sample(name, np.arange(-round(fps), round(3 * fps)) / fps)


@pytest.mark.parametrize("spec", sorted(SPECS))
def test_detector_never_confuses_one_template_for_another(spec):
    relation = relation_of(get_spec(spec), 59.94, [], [])
    templates = Templates.from_relation(relation)
    for fps in (FPS, 30.0):
        for a in templates.names:
            r = onset_ratios(_performed(templates, a, fps), 1.0, templates, fps)
            assert r[a] < 1e-9
            for b in templates.names:
                if b != a:  # a performed perfectly is far outside b's acceptance region
                    assert r[b] > 1.3 * ACCEPT_RATIO, (a, b, r[b])
    # Whole sequences of gestures, back to back with rest between, are read back in order; rest is None.
    fps = FPS
    pieces, onsets, t = [], [], 0.0
    for name in templates.names:
        pieces.append(templates.sample(name, np.arange(round(2.5 * fps)) / fps))
        onsets.append(t)
        t += 2.5
    motion = np.concatenate(pieces)
    rest_onsets = [o + 1.9 for o in onsets]
    assert classify_onsets(motion, onsets + rest_onsets, templates, fps) == \
        list(templates.names) + [None] * len(onsets)
    assert classify_onsets(motion, [len(motion) / fps + 1.0], templates, fps) == [None]


def test_spontaneous_movements_are_not_planted_gestures(corpus, ground_truth):
    spec = get_spec(corpus.spec)
    templates = Templates.from_relation(corpus.relation)
    # Noise-free, performed alone ...
    full = relation_of(dataclasses.replace(spec, gestures={**spec.gestures,
                                                           **{m.name: m for m in spec.base.spontaneous}}),
                       spec.fps, [], [])
    everything = Templates.from_relation(full)
    for m in spec.base.spontaneous:
        r = onset_ratios(_performed(everything, m.name, FPS), 1.0, templates, FPS)
        assert min(r.values()) > 1.3 * ACCEPT_RATIO, (m.name, r)
    # ... and in the written motion, where the detector finds no planted gesture at their onsets.
    moves = corpus.relation["spontaneous"]
    assert len(moves) >= 5
    for clip, R in ground_truth.items():
        onsets = [m["start"] for m in moves if m["clip"] == clip]
        assert classify_onsets(R, onsets, templates, FPS) == [None] * len(onsets)


def test_planted_rate_on_ground_truth_is_one(corpus, ground_truth):
    relation = corpus.relation
    result = planted_rate(ground_truth, relation, FPS)
    assert result["n_events"] == len(relation["events"])
    assert result["rate"] >= 0.98
    assert min(result["per_gesture"].values()) >= 0.95
    assert set(result["confusion"]) == set(relation["gestures"])
    test = [c for c in ground_truth if c.startswith("TestSeq")]
    part = planted_rate(ground_truth, relation, FPS, clips=test)
    assert part["n_events"] == sum(e["clip"] in test for e in relation["events"]) > 0
    assert part["rate"] >= 0.95
    with pytest.raises(ValueError, match="no motion"):
        planted_rate({}, relation, FPS, clips=["TestSeq001"])


def test_the_default_seam_smoothing_keeps_the_ground_truths_gestures(corpus, ground_truth):
    """Generation blends every chunk seam, then smooths. Applied to the ground truth on the same 20-frame grid,
    the defaults must leave each planted gesture recognisable: they are there to hide seams, not to take out
    quick motion. Blending 4 frames either side of each seam (9 of every 20 frames redrawn) erased a quarter
    of the demo's nods."""
    p = load_defaults()
    g, n = p["generate"], p["vqvae"]["chunk_len"]
    smoothed = {clip: smooth_rotations(R, n, g["boundary_frames"], g["savgol_window"], g["savgol_order"])
                for clip, R in ground_truth.items()}
    assert min(planted_rate(smoothed, corpus.relation, FPS)["per_gesture"].values()) >= 0.95


def test_detector_works_at_another_model_fps(corpus):
    """The lag tolerance and template lengths are in seconds: the same ground truth at 30 fps scores ~1."""
    at30 = _read_back(corpus.root, corpus.relation, 30.0)
    assert planted_rate(at30, corpus.relation, 30.0)["rate"] >= 0.98


def test_detector_allows_a_small_lag_only(corpus, ground_truth):
    def delayed(seconds: float) -> dict[str, np.ndarray]:
        frames = int(round(seconds * FPS))
        return {c: np.concatenate([np.repeat(R[:1], frames, axis=0), R[:len(R) - frames]])
                for c, R in ground_truth.items()}

    assert planted_rate(delayed(0.1), corpus.relation, FPS)["rate"] >= 0.9
    assert planted_rate(delayed(0.5), corpus.relation, FPS)["rate"] <= 0.2


def _free_times(relation: dict, clip: str, length: float, gap: float) -> list[float]:
    """Times (every 0.05 s) whose window of `length` s keeps `gap` s from every planted gesture."""
    taken = _windows(relation, clip)
    return [s for s in np.arange(0.2, length, 0.05)
            if not any(s - gap < b and a < s + 1.7 for a, b in taken)]


def test_rate_is_low_at_non_trigger_times(corpus, ground_truth):
    """Windows at other times (idle, ordinary words with their beats, spontaneous movements) are not planted."""
    relation = corpus.relation
    templates = Templates.from_relation(relation)
    rng = np.random.default_rng(0)
    shifted, words = [], []
    spec = get_spec(corpus.spec)
    _, text_dir, suffix = LAYOUTS[spec.layout]
    for clip, R in ground_truth.items():
        free = _free_times(relation, clip, len(R) / FPS - 1.7, 0.3)
        mine = [e for e in relation["events"] if e["clip"] == clip]
        for e, s in zip(mine, rng.choice(free, size=len(mine))):
            shifted.append({**e, "start": float(s), "end": float(s) + e["end"] - e["start"]})
        table = read_transcript(corpus.root / text_dir / f"{clip}{suffix}")
        taken = _windows(relation, clip)
        onsets = [s for s in table["start"] if not any(s - 0.3 < b and a < s + 1.7 for a, b in taken)]
        words += classify_onsets(R, onsets, templates, FPS)
    result = planted_rate(ground_truth, {**relation, "events": shifted}, FPS)
    assert result["n_events"] == len(relation["events"])
    # Not just the wrong gesture: at other times the detector sees no planted gesture at all.
    n_none = sum(row.get("none", 0) for row in result["confusion"].values())
    assert n_none >= 0.97 * result["n_events"]
    assert len(words) > 50 and words.count(None) >= 0.97 * len(words)


def test_rate_is_low_on_motion_shuffled_in_one_second_blocks(corpus, ground_truth):
    rng = np.random.default_rng(0)
    shuffled = {}
    for clip, R in ground_truth.items():
        n = len(R) // 20
        blocks = R[:n * 20].reshape(n, 20, 15, 3, 3)[rng.permutation(n)]
        shuffled[clip] = np.concatenate([blocks.reshape(-1, 15, 3, 3), R[n * 20:]])
    assert planted_rate(shuffled, corpus.relation, FPS)["rate"] <= 0.2


def test_old_or_foreign_relations_are_refused_clearly(corpus):
    with pytest.raises(ValueError, match="version 1 .*regenerate"):
        planted_rate({}, {"version": 1, "fps": 59.94, "gesture_seconds": 1.0, "events": []}, FPS)
    with pytest.raises(ValueError, match="expected version 2"):
        check_relation({"events": []})
    with pytest.raises(ValueError, match="clips the corpus does not have"):
        check_relation(corpus.relation, ["Recording_001"])
    broken = {**corpus.relation, "triggers": {"zz": "nothing"}}
    with pytest.raises(ValueError, match="does not define"):
        check_relation(broken)
