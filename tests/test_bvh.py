"""BVH reading and writing: a real CMU file, round trips, odd whitespace, and one clear error per malformation."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import g2v.motion.bvh.fast as bvh_fast
import g2v.motion.bvh.read as bvh_read
from g2v.errors import InputError
from g2v.motion.bvh.careful import parse_values_careful
from g2v.motion.bvh.read import parse_bvh_text, read_bvh
from g2v.motion.bvh.types import Joint, Skeleton
from g2v.motion.bvh.values import values_from_rotations
from g2v.motion.bvh.write import write_bvh
from g2v.motion.rotations import euler_to_matrix
from conftest import SHARED_DATA

CMU = SHARED_DATA / "cmu" / "example.bvh"


@pytest.fixture
def cmu_path() -> Path:
    if not CMU.exists():
        pytest.skip(f"shared sample data not found at {CMU}")
    return CMU


# A small skeleton with three rotation orders and an End Site; 2 frames.
SMALL = """HIERARCHY
ROOT Hips
{
  OFFSET 0.0 90.0 0.0
  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
  JOINT Spine
  {
    OFFSET 0.0 10.0 0.0
    CHANNELS 3 Xrotation Yrotation Zrotation
    JOINT Head
    {
      OFFSET 0.0 20.0 1.5
      CHANNELS 3 Yrotation Zrotation Xrotation
      End Site
      {
        OFFSET 0.0 8.0 0.0
      }
    }
  }
}
MOTION
Frames: 2
Frame Time: 0.05
1.0 90.0 2.0 10.0 20.0 30.0 1.5 -2.5 3.5 4.0 5.0 6.0
1.1 90.1 2.1 11.0 21.0 31.0 1.6 -2.6 3.6 4.1 5.1 6.1
"""
SMALL_VALUES = np.array([[1.0, 90.0, 2.0, 10.0, 20.0, 30.0, 1.5, -2.5, 3.5, 4.0, 5.0, 6.0],
                         [1.1, 90.1, 2.1, 11.0, 21.0, 31.0, 1.6, -2.6, 3.6, 4.1, 5.1, 6.1]])
# Line numbers in SMALL: "MOTION" is line 21, the first row line 24, the last row line 25.


def _write(tmp_path: Path, text: str, name: str = "clip.bvh") -> Path:
    p = tmp_path / name
    p.write_bytes(text.encode())
    return p


# ---------------------------------------------------------------------------------------------- real file

def test_cmu_sample(cmu_path):
    m = read_bvh(cmu_path)
    sk = m.skeleton
    assert len(sk.joints) == 31
    assert sk.names[:4] == ["Hips", "LHipJoint", "LeftUpLeg", "LeftLeg"]
    assert m.n_frames == 75 and m.values.shape == (75, 96) and sk.n_channels == 96
    assert m.frame_time == pytest.approx(0.0083333) and m.fps == pytest.approx(120.0, rel=1e-4)
    assert m.duration == pytest.approx(75 * 0.0083333)
    assert all(sk.rotation_order(j) == "ZYX" for j in range(31))
    assert sk.position_channels("Hips") == "XYZ" and sk.position_channels("Spine") is None
    assert sk.channel_slice("Hips") == slice(0, 6) and sk.channel_slice("LHipJoint") == slice(6, 9)
    assert sk.joints[sk.index("LeftUpLeg")].parent == sk.index("LHipJoint")
    np.testing.assert_array_equal(sk.joints[sk.index("LeftUpLeg")].offset, [3.13874, -1.57224, 1.49786])
    np.testing.assert_array_equal(sk.joints[sk.index("LeftToeBase")].end_site, [0.0, 0.0, 0.85167])
    np.testing.assert_array_equal(m.values[0, :4], [34.0924, 14.783, 2.9468, 0.0])
    np.testing.assert_array_equal(m.root_positions()[0], [34.0924, 14.783, 2.9468])
    R = m.rotations(["LeftUpLeg", "Spine"])
    assert R.shape == (75, 2, 3, 3)
    cols = sk.channel_slice("LeftUpLeg")
    np.testing.assert_allclose(R[:, 0], euler_to_matrix(m.values[:, cols], "ZYX"))


def test_cmu_round_trip(cmu_path, tmp_path):
    m = read_bvh(cmu_path)
    out = tmp_path / "copy.bvh"
    write_bvh(out, m.skeleton, m.frame_time, m.values)
    m2 = read_bvh(out)
    assert m2.skeleton.names == m.skeleton.names
    assert [j.channels for j in m2.skeleton.joints] == [j.channels for j in m.skeleton.joints]
    assert [j.parent for j in m2.skeleton.joints] == [j.parent for j in m.skeleton.joints]
    for a, b in zip(m.skeleton.joints, m2.skeleton.joints):
        np.testing.assert_array_equal(a.offset, b.offset)
        assert (a.end_site is None) == (b.end_site is None)
        if a.end_site is not None:
            np.testing.assert_array_equal(a.end_site, b.end_site)
    assert m2.frame_time == m.frame_time
    np.testing.assert_allclose(m2.values, m.values, atol=1e-4)


def test_fast_and_careful_parsers_agree(cmu_path):
    data = cmu_path.read_bytes()
    m = read_bvh(cmu_path)
    start = data.index(b"Frame Time:")
    start = data.index(b"\n", start) + 1
    careful = parse_values_careful(data, start, 1, 75, 96, str(cmu_path))
    np.testing.assert_array_equal(careful, m.values)


# ------------------------------------------------------------------------------------ synthetic round trips

def test_small_file_parses(tmp_path):
    m = read_bvh(_write(tmp_path, SMALL))
    sk = m.skeleton
    assert sk.names == ["Hips", "Spine", "Head"]
    assert [sk.rotation_order(j) for j in sk.names] == ["ZXY", "XYZ", "YZX"]
    assert sk.parents.tolist() == [-1, 0, 1]
    np.testing.assert_array_equal(m.values, SMALL_VALUES)
    np.testing.assert_array_equal(sk.joints[2].end_site, [0.0, 8.0, 0.0])
    assert sk.joints[0].end_site is None
    assert m.frame_time == 0.05 and m.fps == 20.0


def test_high_precision_round_trip_and_atomic_write(tmp_path):
    sk = read_bvh(_write(tmp_path, SMALL)).skeleton
    rng = np.random.default_rng(0)
    values = rng.uniform(-180, 180, (50, sk.n_channels))
    out = tmp_path / "out.bvh"
    out.write_text("old content")
    write_bvh(out, sk, 1 / 60, values)
    m = read_bvh(out)
    np.testing.assert_allclose(m.values, values, atol=1e-6)  # 6 decimals written
    assert m.frame_time == 1 / 60
    assert sorted(p.name for p in tmp_path.iterdir()) == ["clip.bvh", "out.bvh"]  # no temp file left
    with pytest.raises(ValueError, match="values must be"):
        write_bvh(out, sk, 1 / 60, values[:, :5])
    with pytest.raises(ValueError, match="not finite"):
        write_bvh(out, sk, 1 / 60, np.full((2, sk.n_channels), np.nan))
    assert read_bvh(out).n_frames == 50  # the failed writes left the file alone
    assert sorted(p.name for p in tmp_path.iterdir()) == ["clip.bvh", "out.bvh"]


def test_writer_refuses_non_depth_first_order(tmp_path):
    z = np.zeros(3)
    sk = Skeleton([Joint("A", -1, z, ["Xrotation", "Yrotation", "Zrotation"]),
                   Joint("B", 0, z, []), Joint("C", 0, z, []), Joint("D", 1, z, [])])
    with pytest.raises(ValueError, match="depth-first"):
        write_bvh(tmp_path / "x.bvh", sk, 0.1, np.zeros((1, 3)))


def test_odd_whitespace_parses_the_same(tmp_path):
    lines = SMALL.split("\n")
    messy = []
    for k, line in enumerate(lines):
        if k >= 23 and line:  # motion rows: tabs, double, leading and trailing spaces
            line = "  " + line.replace(" ", " \t ", 3).replace(" ", "  ", 2) + " \t "
        else:
            line = line.replace("  ", "\t") + " "
        messy.append(line)
    text = "\r\n".join(messy) + "\r\n\r\n"
    m = read_bvh(_write(tmp_path, text))
    np.testing.assert_array_equal(m.values, SMALL_VALUES)
    assert m.skeleton.names == ["Hips", "Spine", "Head"] and m.frame_time == 0.05


def test_values_are_writable_and_crlf_errors_count_lines(tmp_path):
    m = read_bvh(_write(tmp_path, SMALL))
    m.values[0, 0] = 5.0  # an ordinary, writable array (arrow memory is read-only)
    e = _error(tmp_path, SMALL.replace("\n", "\r\n").replace("31.0", "x"))
    assert e.line == 25 and "'x'" in str(e)


def test_trailing_spaces_and_exponents_take_the_fast_path(tmp_path, monkeypatch):
    text = SMALL.replace("1.5 -2.5 3.5", "1.5e0 -2.5 .35E1").replace(" 6.0\n", " 6.0 \n").replace(" 6.1\n", " 6.1 \n")
    careful_calls = []
    monkeypatch.setattr(bvh_read, "parse_values_careful", lambda *a: careful_calls.append(a))
    m = read_bvh(_write(tmp_path, text))
    np.testing.assert_array_equal(m.values, SMALL_VALUES)
    assert careful_calls == []


def test_many_pieces_mixing_clean_and_messy(tmp_path, monkeypatch):
    sk = read_bvh(_write(tmp_path, SMALL)).skeleton
    values = np.round(np.random.default_rng(1).uniform(-90, 90, (300, sk.n_channels)), 6)
    path = tmp_path / "long.bvh"
    write_bvh(path, sk, 0.05, values)
    text = path.read_text().split("\n")
    first = next(k for k, line in enumerate(text) if line.startswith("Frame Time")) + 1
    for k in range(first + 100, first + 120):
        text[k] = "\t" + text[k].replace(" ", "   ")
    path.write_text("\n".join(text))
    monkeypatch.setattr(bvh_fast, "PIECE_BYTES", 2000)  # ~20 rows a piece
    np.testing.assert_array_equal(read_bvh(path).values, values)


def test_braces_on_the_joint_line_and_zero_channel_joint():
    text = SMALL.replace("JOINT Spine\n  {", "JOINT Spine {").replace(
        "CHANNELS 3 Xrotation Yrotation Zrotation", "CHANNELS 0")
    text = "\n".join(line for line in text.split("\n"))
    text = text.replace("1.0 90.0 2.0 10.0 20.0 30.0 1.5 -2.5 3.5 ", "1.0 90.0 2.0 10.0 20.0 30.0 ")
    text = text.replace("1.1 90.1 2.1 11.0 21.0 31.0 1.6 -2.6 3.6 ", "1.1 90.1 2.1 11.0 21.0 31.0 ")
    m = parse_bvh_text(text)
    assert m.skeleton.rotation_order("Spine") == "" and m.skeleton.n_channels == 9
    np.testing.assert_array_equal(m.rotations(["Spine"])[:, 0], np.broadcast_to(np.eye(3), (2, 3, 3)))


def test_index_error_names_nearest(tmp_path):
    sk = read_bvh(_write(tmp_path, SMALL)).skeleton
    with pytest.raises(KeyError, match="'Haed'.*nearest: Head"):
        sk.index("Haed")
    assert sk.index("Head") == 2 and sk.index(1) == 1


def test_values_from_rotations_round_trip(tmp_path):
    m = read_bvh(_write(tmp_path, SMALL))
    sk = m.skeleton
    R = m.rotations()
    rots = {name: R[:, k] for k, name in enumerate(sk.names)}
    rebuilt = values_from_rotations(sk, rots, base=np.zeros(sk.n_channels), root_positions=m.root_positions())
    np.testing.assert_allclose(rebuilt, m.values, atol=1e-9)
    # Joints left out keep the base pose; a (F, C) base is used frame by frame.
    only_head = values_from_rotations(sk, {"Head": R[:, 2]}, base=m.values * 0 + 7.0)
    np.testing.assert_allclose(only_head[:, sk.channel_slice("Head")], m.values[:, sk.channel_slice("Head")],
                               atol=1e-9)
    assert np.all(only_head[:, :9] == 7.0)
    with pytest.raises(ValueError, match="must be"):
        values_from_rotations(sk, {"Head": R[:1, 2]}, base=m.values)


def test_values_from_rotations_unwraps_through_gimbal_lock(tmp_path):
    sk = read_bvh(_write(tmp_path, SMALL)).skeleton
    F = 120
    t = np.linspace(0, 1, F)
    angles = np.stack([100 + 160 * t, 75 + 30 * np.sin(np.pi * t), -170 - 20 * t], axis=-1)  # Spine is XYZ
    R = euler_to_matrix(angles, "XYZ")
    noisy = R * (1 + 1e-4 * np.random.default_rng(2).normal(size=R.shape))  # not quite rotations
    vals = values_from_rotations(sk, {"Spine": noisy}, base=np.zeros(sk.n_channels))
    spine = vals[:, sk.channel_slice("Spine")]
    assert np.abs(np.diff(spine, axis=0)).max() < 6.0
    np.testing.assert_allclose(euler_to_matrix(spine, "XYZ"), R, atol=1e-3)
    # and it survives writing at 6 decimals
    path = tmp_path / "g.bvh"
    write_bvh(path, sk, 0.05, vals)
    back = read_bvh(path).values[:, sk.channel_slice("Spine")]
    np.testing.assert_allclose(back, spine, atol=1e-6)


# ------------------------------------------------------------------------------------ malformed files

def _error(tmp_path: Path, text: str) -> InputError:
    p = _write(tmp_path, text, "bad.bvh")
    with pytest.raises(InputError) as e:
        read_bvh(p)
    assert str(p) in str(e.value)
    return e.value


def _rows(text: str) -> list[str]:
    return text.split("\n")


def test_truncated_motion(tmp_path):
    e = _error(tmp_path, SMALL.replace("Frames: 2", "Frames: 3"))
    assert "truncated" in str(e) and "Frames: 3" in str(e) and "only 2 rows" in str(e)


def test_row_with_too_few_values(tmp_path):
    e = _error(tmp_path, SMALL.replace(" 6.1\n", "\n"))
    assert e.line == 25 and e.frame == 1
    assert "11 values, expected 12" in str(e) and ":25 (frame 1)" in str(e)


def test_row_with_too_many_values(tmp_path):
    e = _error(tmp_path, SMALL.replace(" 6.0\n", " 6.0 7.0\n"))
    assert e.line == 24 and "13 values, expected 12" in str(e)


def test_rows_whose_total_is_right_but_not_per_row(tmp_path):
    e = _error(tmp_path, SMALL.replace(" 6.0\n1.1", "\n6.0 1.1"))
    assert e.line == 24 and "11 values, expected 12" in str(e)


def test_non_numeric_value(tmp_path):
    e = _error(tmp_path, SMALL.replace("31.0", "3l.0"))
    assert e.line == 25 and "value 6 of 12 is '3l.0'" in str(e) and "expected a number" in str(e)


@pytest.mark.parametrize("token", ["nan", "NaN", "inf", "-inf", "1e999"])
def test_non_finite_value(tmp_path, token):
    e = _error(tmp_path, SMALL.replace("-2.5", token))
    assert e.line == 24 and "finite" in str(e) and "value 8 of 12" in str(e)


def test_more_rows_than_frames(tmp_path):
    e = _error(tmp_path, SMALL.replace("Frames: 2", "Frames: 1"))
    assert e.line == 25 and "more motion rows than 'Frames: 1'" in str(e)


def test_unclosed_brace(tmp_path):
    text = SMALL.replace("  }\n}\nMOTION", "  }\nMOTION")
    e = _error(tmp_path, text)
    assert "unbalanced braces" in str(e) and "'Hips'" in str(e) and "never closed" in str(e)


def test_extra_closing_brace(tmp_path):
    e = _error(tmp_path, SMALL.replace("}\nMOTION", "}\n}\nMOTION"))
    assert e.line == 21 and "unbalanced braces" in str(e)


def test_unknown_channel(tmp_path):
    e = _error(tmp_path, SMALL.replace("Xrotation Yrotation Zrotation", "Xrotation Wrotation Zrotation"))
    assert e.line == 9 and "unknown channel name 'Wrotation'" in str(e) and "Spine" in str(e)


def test_channel_count_disagrees_with_names(tmp_path):
    e = _error(tmp_path, SMALL.replace("CHANNELS 3 Yrotation", "CHANNELS 4 Yrotation"))
    assert e.line == 13 and "CHANNELS says 4 channels, found 3" in str(e)


def test_missing_frame_time(tmp_path):
    e = _error(tmp_path, SMALL.replace("Frame Time: 0.05\n", ""))
    assert e.line == 23 and "expected 'Frame Time: <seconds>'" in str(e)


def test_bad_frame_time(tmp_path):
    e = _error(tmp_path, SMALL.replace("Frame Time: 0.05", "Frame Time: 0"))
    assert e.line == 23 and "positive" in str(e)


def test_bad_frame_count(tmp_path):
    e = _error(tmp_path, SMALL.replace("Frames: 2", "Frames: two"))
    assert e.line == 22 and "not a whole number" in str(e)


def test_missing_motion(tmp_path):
    e = _error(tmp_path, SMALL.split("MOTION")[0])
    assert "no MOTION section" in str(e)


def test_bad_offset_value(tmp_path):
    e = _error(tmp_path, SMALL.replace("OFFSET 0.0 20.0 1.5", "OFFSET 0.0 2O.0 1.5"))
    assert e.line == 12 and "OFFSET value 2 is '2O.0'" in str(e)


def test_offset_with_two_numbers(tmp_path):
    e = _error(tmp_path, SMALL.replace("OFFSET 0.0 10.0 0.0", "OFFSET 0.0 10.0"))
    assert e.line == 8 and "OFFSET needs 3 numbers, found 2" in str(e)


def test_missing_hierarchy_and_empty_file(tmp_path):
    e = _error(tmp_path, SMALL.replace("HIERARCHY\n", ""))
    assert e.line == 1 and "expected HIERARCHY" in str(e)
    e = _error(tmp_path, "")
    assert "HIERARCHY" in str(e)


def test_missing_file(tmp_path):
    with pytest.raises(InputError, match="cannot read"):
        read_bvh(tmp_path / "nope.bvh")


def test_rotations_of_a_joint_map_equal_selecting_from_all_joints(cmu_path):
    """What preprocess does (convert the mapped joints only) equals converting all and selecting."""
    import warnings

    from g2v.motion.skeleton import resolve_joint_map, select_rotations

    motion = read_bvh(cmu_path)
    names = motion.skeleton.names
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # CMU lacks Spine2/Spine3: missing joints are the point here
        jm = resolve_joint_map(names, "cmu")
    assert jm.missing
    np.testing.assert_array_equal(motion.rotations(list(jm.source)),
                                  select_rotations(motion.rotations(), names, jm))


def test_rotations_none_is_identity_and_indices_work():
    motion = parse_bvh_text(SMALL)
    R = motion.rotations(["Head", None, 0])
    every = motion.rotations()
    np.testing.assert_array_equal(R[:, 0], every[:, 2])
    np.testing.assert_array_equal(R[:, 1], np.broadcast_to(np.eye(3), (2, 3, 3)))
    np.testing.assert_array_equal(R[:, 2], every[:, 0])
    np.testing.assert_allclose(every[:, 2], euler_to_matrix(SMALL_VALUES[:, 9:12], "YZX"))


def test_read_from_disk_maps_the_file_and_lets_it_go(tmp_path):
    """The file is memory-mapped for reading; the values must not depend on the mapping afterwards."""
    p = _write(tmp_path, SMALL.replace("\n", "\r\n"))
    motion = read_bvh(p)
    p.write_bytes(b"")  # the mapping is gone, so this cannot change or fault the values
    np.testing.assert_array_equal(motion.values, SMALL_VALUES)
    with pytest.raises(InputError, match="expecting HIERARCHY"):  # an empty file cannot be mapped: read
        read_bvh(p)
