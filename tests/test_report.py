"""The report's pieces (g2v/report/) on small synthetic inputs: Table I formatting, the Markdown report, the
PNG plots, the stick-figure bones, captions, frames and video writing."""
from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest
from PIL import Image

from g2v.motion.bvh.types import Joint, Skeleton
from g2v.motion.skeleton import CANONICAL_JOINTS, resolve_joint_map
from g2v.report import plots, video
from g2v.report.markdown import ReportInfo, report_markdown
from g2v.report.tables import (format_cell, format_number, print_report, table1_markdown, table1_records,
                               table1_text)
from g2v.report.video import ROOT, StickFigureVideo, Word, caption_at, stick_bones, write_gif, write_video

NAN = math.nan


def _metrics(planted: bool = True) -> pd.DataFrame:
    rows = []
    for s, jerk, fgd, bleu in (("ground_truth", 3200.0, 0.0, 1.0), ("proposed", 1500.0, 85.4, 0.028),
                               ("baseline_bt", 600.0, 139.1, 0.014)):
        rows += [(s, "jerk", jerk, 31.0), (s, "acceleration", 130.0, 4.5), (s, "hellinger_velocity", 0.051, NAN),
                 (s, "hellinger_acceleration", 0.065, NAN), (s, "fgd", fgd, NAN), (s, "ppl_mt", 118.0, NAN),
                 (s, "diversity", 0.527, NAN), (s, "bleu4", bleu, 0.01), (s, "codes_used", 40.0, NAN),
                 (s, "velocity_beyond_bins", 0.02, NAN), (s, "acceleration_beyond_bins", 0.57, NAN)]
        if planted:
            rows.append((s, "planted_rate", 1.0 if s == "ground_truth" else NAN, NAN))
    return pd.DataFrame(rows, columns=["system", "metric", "value", "std"])


# Table I

@pytest.mark.parametrize("value, text", [
    (0.0, "0"), (1e-12, "0"), (0.051, "0.051"), (0.0021, "0.0021"), (0.00042, "4.2e-04"), (5.17, "5.17"),
    (39.83, "39.8"), (3223.4, "3223"), (-0.5, "-0.5"), (NAN, "-"), (None, "-")])
def test_format_number(value, text):
    assert format_number(value) == text


def test_format_cell():
    assert format_cell(3223.4, 31.06) == "3223 ± 31.1"
    assert format_cell(0.051, NAN) == "0.051"
    assert format_cell(NAN, 2.0) == "-"


def test_table1_markdown_shape_and_order():
    md = table1_markdown(_metrics()).splitlines()
    assert md[0] == ("| System | Jerk (cm/s^3) | Acceleration (cm/s^2) | Hellinger vel. ↓ | Hellinger acc. ↓ | "
                     "FGD ↓ | PPL_MT ↑ | Diversity ↓ | BLEU-4 ↑ | Planted rate ↑ |")
    assert md[1] == "|:---|" + "---:|" * 9
    assert md[2].startswith("| Ground truth | 3200 ± 31.0 | 130 ± 4.50 | 0.051 |")
    assert md[3] == ("| Gesture2Vec (proposed) | 1500 ± 31.0 | 130 ± 4.50 | 0.051 | 0.065 | 85.4 | 118 | 0.527 | "
                     "0.028 ± 0.01 | - |")
    assert md[4].startswith("| BT (Yoon et al. 2019) |") and len(md) == 5
    # Helper metrics (codes used, shares beyond the bins) are not Table I columns.
    assert "codes" not in md[0] and "beyond" not in md[0]


def test_table1_without_planted_rate_and_text_alignment():
    m = _metrics(planted=False)
    assert "Planted" not in table1_markdown(m)
    lines = table1_text(m).splitlines()
    assert len(lines) == 5 and len({len(line) for line in lines}) == 1  # aligned columns
    assert lines[2].startswith("Ground truth ") and lines[2].endswith("1.00 ± 0.01")


def test_table1_records_json_safe():
    rec = table1_records(_metrics())
    assert [r["system"] for r in rec] == ["Ground truth", "Gesture2Vec (proposed)", "BT (Yoon et al. 2019)"]
    assert rec[0]["jerk"] == 3200.0 and rec[0]["jerk_std"] == 31.0
    assert rec[1]["planted_rate"] is None and "fgd_std" not in rec[1]
    assert rec[2]["fgd"] == 139.1


def test_duplicate_metric_is_an_error():
    m = _metrics()
    with pytest.raises(ValueError, match="appears twice"):
        table1_markdown(pd.concat([m, m.iloc[:1]]))


def test_print_report(tmp_path):
    with pytest.raises(FileNotFoundError, match="no metrics here"):
        print_report(tmp_path)
    _metrics().to_parquet(tmp_path / "metrics.parquet", index=False)
    (tmp_path / "report.md").write_text("# r")
    text = print_report(tmp_path)
    assert text.splitlines()[0].startswith("System")
    assert "Gesture2Vec (proposed)" in text and text.endswith(f"report: {tmp_path / 'report.md'}")


def _info() -> ReportInfo:
    return ReportInfo(clips=["TestSeq001", "TestSeq002"], seconds=24.0, fps=20.0, chunk_len=20, codebook_size=512,
                      bin_width=1.0, max_values={"velocity": 59.0, "acceleration": 59.0}, fgd_window=30,
                      fgd_stride=10, fgd_windows=44, dae=True, curve_stages=["dae", "vqvae"])


def test_report_markdown_links_and_notes():
    planted = {"ground_truth": {"n_events": 7, "per_gesture": {"nod": 1.0, "point": 1.0}},
               "proposed": {"n_events": 7, "per_gesture": {"nod": 0.5, "point": 0.0}}}
    md = report_markdown(_metrics(), _info(), figures={"velocity": "v.png", "acceleration": "a.png",
                                                       "codebook": "c.png", "curves": "t.png"},
                         video="video.mp4", planted=planted)
    for link in ("(v.png)", "(a.png)", "(c.png)", "(t.png)", "[video.mp4](video.mp4)"):
        assert link in md
    assert "| Gesture2Vec (proposed) | 7 | 0.5 | 0 |" in md
    assert "57 % of the ground truth's per-joint acceleration values lie beyond 59 cm/s²" in md
    assert "velocity values" not in md  # 2 % beyond is not worth a note
    gif = report_markdown(_metrics(planted=False), _info(), figures={}, video="video.gif")
    assert "![Stick figures](video.gif)" in gif and "Planted" not in gif and "## Kinematics" not in gif


# Plots

def _png(path) -> tuple[int, int]:
    with Image.open(path) as img:
        img.verify()
    with Image.open(path) as img:
        assert img.format == "PNG"
        return img.size


def test_plot_histograms(tmp_path):
    edges = np.arange(0, 60.0)
    rng = np.random.default_rng(0)
    counts = {"ground_truth": np.histogram(rng.exponential(5, 5000), edges)[0],
              "proposed": np.histogram(rng.exponential(8, 5000), edges)[0],
              "baseline_mean": np.eye(59, dtype=int)[0] * 100, "baseline_random": np.zeros(59, int)}
    w, h = _png(plots.plot_histograms(counts, edges, tmp_path / "h.png", title="t", xlabel="x"))
    assert w > 600 and h > 300
    with pytest.raises(ValueError, match="58 counts for 59 bins"):
        plots.plot_histograms({"ground_truth": np.ones(58)}, edges, tmp_path / "bad.png", title="t", xlabel="x")


def test_plot_codebook_usage(tmp_path):
    tokens = {"ground_truth": np.array([0, 0, 1, 2, 2, 2]), "proposed": np.array([3, 3, 3, 0])}
    _png(plots.plot_codebook_usage(tokens, 8, tmp_path / "c.png"))
    with pytest.raises(ValueError, match=r"outside \[0, 3\)"):
        plots.plot_codebook_usage(tokens, 3, tmp_path / "bad.png")
    with pytest.raises(ValueError, match="reference"):
        plots.plot_codebook_usage({"proposed": np.array([1])}, 3, tmp_path / "bad.png")


def test_curve_pairs():
    c = pd.DataFrame(columns=["epoch", "train_ppl", "val_ppl", "train_loss", "val_loss", "val_bleu4", "train_aux"])
    assert plots.curve_pairs(c) == ["loss", "ppl"]
    c = pd.DataFrame(columns=["epoch", "train_recon", "val_recon", "codes_used"])
    assert plots.curve_pairs(c) == ["recon"]


def test_plot_training_curves(tmp_path):
    epochs = np.arange(1, 6)
    curves = {"dae": pd.DataFrame({"epoch": epochs, "train_loss": 1.0 / epochs, "val_loss": 1.2 / epochs}),
              "vqvae": pd.DataFrame({"epoch": epochs, "train_recon": 0.5 / epochs, "val_recon": 0.6 / epochs,
                                     "train_ppl": np.full(5, NAN), "val_ppl": np.full(5, NAN)})}
    w, h = _png(plots.plot_training_curves(curves, tmp_path / "t.png"))
    assert w > h  # three panels in one row
    with pytest.raises(ValueError, match="no training curve"):
        plots.plot_training_curves({"x": pd.DataFrame({"epoch": epochs, "val_l1": epochs})}, tmp_path / "b.png")


# Stick figures

def _skeleton() -> Skeleton:
    """Hips -> Spine .. Spine3 -> Neck -> Neck1 -> Head; the shoulders hang off Spine3, the right one through a
    joint that has no position (a twist joint, say)."""
    links = [("Hips", None), ("Spine", "Hips"), ("Spine1", "Spine"), ("Spine2", "Spine1"), ("Spine3", "Spine2"),
             ("Neck", "Spine3"), ("Neck1", "Neck"), ("Head", "Neck1"),
             ("RightShoulderTwist", "Spine3"), ("RightShoulder", "RightShoulderTwist"),
             ("RightArm", "RightShoulder"), ("RightForeArm", "RightArm"), ("RightHand", "RightForeArm"),
             ("LeftShoulder", "Spine3"), ("LeftArm", "LeftShoulder"), ("LeftForeArm", "LeftArm"),
             ("LeftHand", "LeftForeArm")]
    names = [n for n, _ in links]
    return Skeleton([Joint(n, -1 if p is None else names.index(p), np.array([0.0, 1.0, 0.0])) for n, p in links])


def test_stick_bones_follow_parents_past_joints_without_positions():
    sk = _skeleton()
    jm = resolve_joint_map(sk.names, "trinity")
    pj = list(CANONICAL_JOINTS)
    bones = stick_bones(sk, jm, pj)
    i = pj.index
    assert (ROOT, i("Spine")) in bones
    assert (i("Spine3"), i("RightShoulder")) in bones  # skips RightShoulderTwist
    assert (i("Spine3"), i("LeftShoulder")) in bones and (i("Neck1"), i("Head")) in bones
    assert len(bones) == 15 and sorted(b for _, b in bones) == list(range(15))
    # Without Neck1 among the positions joints, Head hangs off Neck.
    pj2 = [j for j in pj if j != "Neck1"]
    assert (pj2.index("Neck"), pj2.index("Head")) in stick_bones(sk, jm, pj2)
    with pytest.raises(ValueError, match="not a canonical joint"):
        stick_bones(sk, jm, ["Hips"])


def test_caption_at():
    words = [Word("so", 0.0, 0.4), Word("up", 0.5, 1.0), Word("there", 3.2, 3.6)]
    assert caption_at(words, 0.7) == ("up", "so up")
    assert caption_at(words, 1.2) == ("", "so up")
    assert caption_at(words, 3.3) == ("there", "there")  # "so up" began more than 2 s before
    assert caption_at(words, 9.0) == ("", "")


def _panels(n: int = 6) -> tuple[dict[str, np.ndarray], list[tuple[int, int]]]:
    """A two-joint figure: a vertical spine and an arm swinging from left to right."""
    t = np.linspace(0, 1, n)
    spine = np.stack([np.zeros(n), np.full(n, 50.0), np.zeros(n)], axis=1)
    hand = np.stack([-40 + 80 * t, np.full(n, 40.0), np.zeros(n)], axis=1)
    P = np.stack([spine, hand], axis=1)  # (n, 2, 3)
    return {"ground_truth": P, "proposed": P[::-1].copy()}, [(ROOT, 0), (0, 1)]


def test_stick_frames():
    panels, bones = _panels()
    v = StickFigureVideo(panels, bones, 20.0, words=[Word("hello", 0.0, 0.1)], title="demo")
    assert v.n_frames == 6
    f0, f5 = v.frame(0), v.frame(5)
    assert f0.shape == (480, 960, 3) and f0.dtype == np.uint8
    assert not np.array_equal(f0, f5)
    # The proposed panel's colour (#1f77b4) is drawn in the right half only.
    blue = np.all(np.abs(f0.astype(int) - [0x1f, 0x77, 0xb4]) < 12, axis=2)
    assert blue[:, 480:].sum() > 200 and blue[:, :480].sum() < 50
    # The ground truth's arm points left at frame 0 and right at frame 5 (dark pixels' centre of mass moves).
    dark = lambda f: np.argwhere(f[40:380, :480].max(axis=2) < 80)[:, 1].mean()  # noqa: E731
    assert dark(f5) > dark(f0) + 20
    with pytest.raises(IndexError):
        v.frame(6)
    assert StickFigureVideo(panels, bones, 20.0, seconds=0.1).n_frames == 2
    with pytest.raises(ValueError, match="out of range"):
        StickFigureVideo(panels, [(0, 2)], 20.0)


def test_write_video_mp4_and_gif_fallback(tmp_path, monkeypatch):
    import imageio_ffmpeg
    panels, bones = _panels(5)
    v = StickFigureVideo(panels, bones, 20.0)
    path = write_video(v, tmp_path / "video")
    assert path.name == "video.mp4"
    reader = imageio_ffmpeg.read_frames(str(path))
    meta = next(reader)
    assert meta["size"] == (960, 480) and len(list(reader)) == 5

    def broken(*args, **kwargs):
        raise OSError("no ffmpeg here")

    monkeypatch.setattr(imageio_ffmpeg, "write_frames", broken)
    messages: list[str] = []
    path = write_video(v, tmp_path / "fallback", log=messages.append)
    assert path.name == "fallback.gif" and not (tmp_path / "fallback.mp4").exists()
    assert "no ffmpeg here" in messages[0]
    with Image.open(path) as gif:
        assert gif.format == "GIF" and gif.n_frames == 5 and gif.size == (480, 240)
        assert gif.info["duration"] == 50


def test_gif_directly(tmp_path):
    frames = [np.full((32, 48, 3), 40 * i, np.uint8) for i in range(3)]
    path = write_gif(lambda i: frames[i], 3, 10.0, tmp_path / "x.gif")
    with Image.open(path) as gif:
        assert gif.n_frames == 3 and gif.info["duration"] == 100
