"""A stick-figure video of several systems side by side (front view, the x-y plane), with the words shown as
they are spoken: how the report lets a reader see what the numbers mean.

Bones follow the corpus skeleton's parent links between the joints that have positions: a joint is drawn
connected to its nearest ancestor that has a position, or to the root, which stands at the origin. Frames are
rendered with matplotlib's Agg canvas (no pyplot, no display) and written as H.264 MP4 by the ffmpeg binary that
the imageio-ffmpeg package ships; if that fails (no binary for this platform, say) the video is written as an
animated GIF with Pillow instead, at half the size to keep the file small.
"""
from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.collections import LineCollection
from matplotlib.figure import Figure
from matplotlib.patches import Circle

from g2v.motion.bvh.types import Skeleton
from g2v.motion.skeleton import JointMap
from g2v.report.style import system_colour, system_label

ROOT = -1  # bone end at the skeleton's root, which stands at the origin in the positions
DPI = 100
HEAD_JOINT = "Head"
HAND_JOINTS = ("RightHand", "LeftHand")


def stick_bones(skeleton: Skeleton, joint_map: JointMap, positions_joints: Sequence[str]
                ) -> list[tuple[int, int]]:
    """(parent, child) pairs of indices into `positions_joints` (canonical names); parent ROOT = the origin."""
    canonical = list(joint_map.canonical)
    by_skeleton: dict[int, int] = {}
    for p, name in enumerate(positions_joints):
        if name not in canonical:
            raise ValueError(f"{name!r} is not a canonical joint ({', '.join(canonical)})")
        source = joint_map.source[canonical.index(name)]
        if source is None:
            raise ValueError(f"{name!r} has a position but the joint map has no source joint for it")
        by_skeleton[skeleton.index(source)] = p
    parents = skeleton.parents
    bones = []
    for s, p in by_skeleton.items():
        a = int(parents[s])
        while a >= 0 and a not in by_skeleton:
            a = int(parents[a])
        bones.append((by_skeleton[a] if a >= 0 else ROOT, p))
    return sorted(bones, key=lambda b: b[1])


@dataclass(frozen=True)
class Word:
    text: str
    start: float
    end: float


def caption_at(words: Sequence[Word], t: float, max_words: int = 10,
               hold_seconds: float = 2.0) -> tuple[str, str]:
    """(the word being spoken at time t or "", the last `max_words` words begun within `hold_seconds`)."""
    current = next((w.text for w in words if w.start <= t < w.end), "")
    recent = [w.text for w in words if t - hold_seconds <= w.start <= t]
    # Words of a sentence still being spoken stay visible together: anything after the hold window is gone.
    return current, " ".join(recent[-max_words:])


def _limits(panels: Mapping[str, np.ndarray], n_frames: int, aspect: float,
            pad: float = 0.06) -> tuple[tuple[float, float], tuple[float, float]]:
    """Shared x and y limits of the first n_frames (origin included), padded, shaped to the panels' width /
    height `aspect` so that one cm is as long across as up."""
    xy = np.concatenate([np.asarray(P)[:n_frames, :, :2].reshape(-1, 2) for P in panels.values()]
                        + [np.zeros((1, 2))])
    lo, hi = xy.min(axis=0), xy.max(axis=0)
    centre, (w, h) = (lo + hi) / 2, (hi - lo) * (1 + 2 * pad)
    h = max(h, w / aspect, 1e-6)
    w = h * aspect
    return ((centre[0] - w / 2, centre[0] + w / 2), (centre[1] - h / 2, centre[1] + h / 2))


class StickFigureVideo:
    """Frames of several position sequences (F, J, 3) drawn side by side, frame i at time i / fps.

    panels: system id -> positions, every one in `positions_joints` order; the video lasts as long as the
    shortest, capped at `seconds`.
    """

    def __init__(self, panels: Mapping[str, np.ndarray], bones: Sequence[tuple[int, int]], fps: float, *,
                 positions_joints: Sequence[str] = (), words: Sequence[Word] = (), title: str = "",
                 seconds: float | None = None, size: tuple[int, int] = (960, 480)):
        if not panels:
            raise ValueError("no panels to draw")
        if not fps > 0:
            raise ValueError(f"fps must be positive, got {fps}")
        shapes = {s: np.shape(P) for s, P in panels.items()}
        for s, shape in shapes.items():
            if len(shape) != 3 or shape[2] != 3 or shape[0] < 1:
                raise ValueError(f"{s}: expected positions (F, J, 3), got {shape}")
        if len({shape[1] for shape in shapes.values()}) != 1:
            raise ValueError(f"panels differ in joints: {shapes}")
        n_joints = next(iter(shapes.values()))[1]
        for a, b in bones:
            if not (a == ROOT or 0 <= a < n_joints) or not 0 <= b < n_joints:
                raise ValueError(f"bone {(a, b)} is out of range for {n_joints} joints")
        if size[0] % 16 or size[1] % 16:
            raise ValueError(f"frame size {size} must be a multiple of 16 pixels (H.264 macro blocks)")
        self.panels = {s: np.asarray(P, dtype=np.float64) for s, P in panels.items()}
        self.bones = list(bones)
        self.fps = float(fps)
        self.words = sorted(words, key=lambda w: w.start)
        n = min(P.shape[0] for P in self.panels.values())
        self.n_frames = n if seconds is None else max(1, min(n, int(round(seconds * fps))))
        self.size = size
        names = list(positions_joints)
        self._head = names.index(HEAD_JOINT) if HEAD_JOINT in names else None
        self._hands = [names.index(h) for h in HAND_JOINTS if h in names]
        self._build(title)

    def _build(self, title: str) -> None:
        w, h = self.size
        self.fig = Figure(figsize=(w / DPI, h / DPI), dpi=DPI, facecolor="white")
        self.canvas = FigureCanvasAgg(self.fig)
        k = len(self.panels)
        # Panels side by side over the top 80 % of the frame (titles included); the words below them.
        box_w, box_h, bottom = 1 / k - 0.02, 0.70, 0.19
        xlim, ylim = _limits(self.panels, self.n_frames, aspect=(box_w * w) / (box_h * h))
        self._head_radius = 0.045 * (ylim[1] - ylim[0])
        self._artists = []
        for i, (system, P) in enumerate(self.panels.items()):
            ax = self.fig.add_axes((i / k + 0.01, bottom, box_w, box_h))
            ax.set_xlim(*xlim)
            ax.set_ylim(*ylim)
            ax.set_aspect("equal", adjustable="box")
            ax.set_axis_off()
            colour = system_colour(system, i)
            ax.set_title(system_label(system), fontsize=13, color=colour, pad=4)
            ax.scatter([0.0], [0.0], s=60, marker="s", color="#bbbbbb", zorder=1)  # the root
            lines = LineCollection([], colors=colour, linewidths=3.5, capstyle="round", zorder=2)
            ax.add_collection(lines)
            joints = ax.scatter([], [], s=9, color="#222222", zorder=3)
            hands = ax.scatter([], [], s=50, color=colour, zorder=4)
            head = Circle((0.0, 0.0), self._head_radius, facecolor="white", edgecolor=colour, linewidth=2.8,
                          zorder=4, visible=self._head is not None)
            ax.add_patch(head)
            self._artists.append((P, lines, joints, head, hands))
        if title:
            self.fig.text(0.5, 0.985, title, ha="center", va="top", fontsize=10, color="#777777")
        self._word = self.fig.text(0.5, 0.125, "", ha="center", va="center", fontsize=20, weight="bold",
                                   color="#111111")
        self._line = self.fig.text(0.5, 0.045, "", ha="center", va="center", fontsize=11, color="#666666")
        self._time = self.fig.text(0.99, 0.01, "", ha="right", va="bottom", fontsize=8, color="#999999")
        # Blitting: the static parts (titles, root markers) are drawn once and kept as a background; each frame
        # restores it and draws only what moves, several times faster than redrawing the whole figure.
        self._moving = [a for _, *arts in self._artists for a in arts] + [self._word, self._line, self._time]
        for a in self._moving:
            a.set_animated(True)
        self.canvas.draw()
        self._background = self.canvas.copy_from_bbox(self.fig.bbox)

    def _head_centre(self, xy: np.ndarray) -> np.ndarray:
        """The head circle sits on top of the Head joint (the base of the skull), along the neck's direction."""
        head = xy[self._head]
        parent = next((a for a, b in self.bones if b == self._head), ROOT)
        below = np.zeros(2) if parent == ROOT else xy[parent]
        d = head - below
        norm = float(np.linalg.norm(d))
        up = d / norm if norm > 1e-9 else np.array([0.0, 1.0])
        return head + up * self._head_radius

    def _segments(self, P: np.ndarray) -> np.ndarray:
        xy = P[:, :2]
        ends = [(np.zeros(2) if a == ROOT else xy[a], xy[b]) for a, b in self.bones]
        return np.array(ends).reshape(-1, 2, 2)

    def frame(self, i: int) -> np.ndarray:
        """Frame i as an RGB image (H, W, 3) uint8."""
        if not 0 <= i < self.n_frames:
            raise IndexError(f"frame {i} out of range (0..{self.n_frames - 1})")
        for P, lines, joints, head, hands in self._artists:
            xy = P[i, :, :2]
            lines.set_segments(self._segments(P[i]))
            joints.set_offsets(xy)
            if self._head is not None:
                head.set_center(tuple(self._head_centre(xy)))
            hands.set_offsets(xy[self._hands] if self._hands else np.zeros((0, 2)))
        t = i / self.fps
        current, recent = caption_at(self.words, t)
        self._word.set_text(current)
        self._line.set_text(recent)
        self._time.set_text(f"t = {t:5.2f} s")
        self.canvas.restore_region(self._background)
        for a in self._moving:
            self.fig.draw_artist(a)
        rgba = np.asarray(self.canvas.buffer_rgba())
        return np.ascontiguousarray(rgba[..., :3])


def write_mp4(frames: Callable[[int], np.ndarray], n_frames: int, fps: float, path: Path) -> Path:
    """H.264 MP4 (yuv420p, plays everywhere) through imageio-ffmpeg's own ffmpeg binary."""
    import imageio_ffmpeg

    first = frames(0)
    h, w = first.shape[:2]
    writer = imageio_ffmpeg.write_frames(str(path), (w, h), fps=fps, codec="libx264", pix_fmt_out="yuv420p",
                                         quality=7, macro_block_size=16, ffmpeg_log_level="error")
    writer.send(None)  # start the generator (and ffmpeg)
    try:
        writer.send(first)
        for i in range(1, n_frames):
            writer.send(frames(i))
    finally:
        writer.close()
    return path


def write_gif(frames: Callable[[int], np.ndarray], n_frames: int, fps: float, path: Path) -> Path:
    """Animated GIF with Pillow, frames halved in size and palette-quantised (a fallback, not a format of
    choice: 256 colours and large files)."""
    from PIL import Image

    images = []
    for i in range(n_frames):
        img = Image.fromarray(frames(i))
        img = img.resize((img.width // 2, img.height // 2), Image.Resampling.LANCZOS)
        images.append(img.quantize(colors=64, method=Image.Quantize.MEDIANCUT))
    images[0].save(path, save_all=True, append_images=images[1:], duration=int(round(1000 / fps)), loop=0)
    return path


def write_video(video: StickFigureVideo, stem: Path, log: Callable[[str], None] | None = None) -> Path:
    """`stem`.mp4, or `stem`.gif when MP4 writing fails; returns the path written."""
    stem = Path(stem)
    mp4 = stem.with_suffix(".mp4")
    try:
        return write_mp4(video.frame, video.n_frames, video.fps, mp4)
    except (ImportError, OSError, RuntimeError, StopIteration) as e:
        mp4.unlink(missing_ok=True)
        if log is not None:
            log(f"MP4 writing failed ({type(e).__name__}: {e}); writing a GIF instead")
    return write_gif(video.frame, video.n_frames, video.fps, stem.with_suffix(".gif"))
