"""Frame-rate conversion of rotations and positions (corpus fps -> the model's 20 fps).

Two methods:

- ``"interp"`` (default) samples the motion at the exact target times t_k = k / dst_fps, so a
  59.94 fps clip lands on the transcript's clock. When downsampling, the matrix entries are first
  low-passed (linear-phase Kaiser-windowed sinc: gain within about 0.1% of one up to 0.6 x the
  target Nyquist, about 0.1% at most from the target Nyquist up) so that jitter above the new
  Nyquist does not fold back into the band the jerk and acceleration metrics measure. The filtered
  signal is then read off at the target times by 10-point Lagrange interpolation over the source
  frames and, for rotations, projected back onto SO(3). The interpolant passes through the source
  frames and is exact for polynomials up to degree 9; on a sinusoid at 0.2 x the source rate (the
  passband edge of a 30 fps source) it is within 0.14% at every phase, at 0.1 x (a 60 fps
  source's) within 2e-6. Not linear interpolation: that smooths a frame in proportion to how far it
  falls between source frames, so at 30 -> 20 fps every other output frame would be averaged and
  the rest not, a 10 Hz pattern in jerk; when upsampling it puts a kink at every source frame.
  Target times past the last source frame hold the last frame.
- ``"nth"`` keeps every n-th frame, n = round(src_fps / dst_fps), as the released Gesture2Vec code
  does; it is here to reproduce published numbers. It drifts: 59.94 / 3 = 19.98 fps, 0.6 s (12
  frames) behind the transcript after 10 minutes, and it aliases jitter.

Filter and interpolant are both linear, so each target frame is one weighted sum of nearby source
frames (the interpolation weights convolved with the filter taps): only the target frames are ever
computed, as small dense matrix products, instead of filtering every source frame first.
"""
from __future__ import annotations

import math

import numpy as np
from scipy import signal

from g2v.errors import ParamError
from g2v.motion.rotations import project_to_so3

METHODS = ("interp", "nth")

# Filter design, as fractions of the target Nyquist: gain within about 0.1% of one below the passband
# edge, about 0.1% (60 dB down; Kaiser's formulas are approximate) from the stopband edge up.
# Gestures live well under 0.6 x 10 Hz at 20 fps.
_PASSBAND_EDGE = 0.6
_STOPBAND_EDGE = 1.0
_STOPBAND_ATTENUATION_DB = 60.0


def target_frame_count(n_frames: int, src_fps: float, dst_fps: float) -> int:
    """Frames the clip has at dst_fps: its duration n_frames / src_fps times dst_fps, rounded half up."""
    _check_fps(src_fps, dst_fps)
    return int(math.floor(n_frames * dst_fps / src_fps + 0.5))


def nth_step(src_fps: float, dst_fps: float) -> int:
    """The released code's frame step round(src / dst); refuses upsampling, where it means nothing."""
    _check_fps(src_fps, dst_fps)
    step = int(round(src_fps / dst_fps))
    if step < 1:
        raise ParamError(f"method 'nth' cannot raise the frame rate ({src_fps} -> {dst_fps} fps); "
                         "use method 'interp'")
    return step


def lowpass_kernel(src_fps: float, dst_fps: float) -> np.ndarray:
    """Symmetric FIR taps (odd length, unit DC gain) that band-limit a src_fps signal for dst_fps."""
    _check_fps(src_fps, dst_fps)
    nyquist = dst_fps / 2.0
    width = (_STOPBAND_EDGE - _PASSBAND_EDGE) * nyquist
    cutoff = 0.5 * (_STOPBAND_EDGE + _PASSBAND_EDGE) * nyquist
    n_taps, beta = signal.kaiserord(_STOPBAND_ATTENUATION_DB, width / (src_fps / 2.0))
    n_taps |= 1  # odd length: symmetric about a frame, so the filter delays nothing
    return signal.firwin(n_taps, cutoff, window=("kaiser", beta), fs=src_fps)


def resample_rotations(R: np.ndarray, src_fps: float, dst_fps: float,
                       method: str = "interp") -> np.ndarray:
    """Local rotations (F, J, 3, 3) at src_fps -> (F', J, 3, 3) at dst_fps, still rotations."""
    if R.ndim < 3 or R.shape[-2:] != (3, 3):
        raise ValueError(f"expected rotations of shape (F, ..., 3, 3), got {R.shape}")
    if method == "nth" or src_fps == dst_fps:
        return _resample_frames(R, src_fps, dst_fps, method)
    return project_to_so3(_resample_frames(R, src_fps, dst_fps, method))


def resample_positions(P: np.ndarray, src_fps: float, dst_fps: float,
                       method: str = "interp") -> np.ndarray:
    """Positions (F, ..., 3) at src_fps -> (F', ..., 3) at dst_fps, by the same rule as rotations."""
    if P.ndim < 2 or P.shape[-1] != 3:
        raise ValueError(f"expected positions of shape (F, ..., 3), got {P.shape}")
    return _resample_frames(P, src_fps, dst_fps, method)


def _resample_frames(x: np.ndarray, src_fps: float, dst_fps: float, method: str) -> np.ndarray:
    """Resample any (F, ...) array along its first axis; no projection."""
    _check_fps(src_fps, dst_fps)
    if method not in METHODS:
        raise ParamError(f"unknown resampling method {method!r}; expected one of {list(METHODS)}")
    if x.shape[0] == 0:
        raise ValueError("cannot resample a clip with no frames")
    if method == "nth":
        return x[::nth_step(src_fps, dst_fps)].copy()
    if src_fps == dst_fps:
        return x.copy()

    n_src = x.shape[0]
    n_dst = target_frame_count(n_src, src_fps, dst_fps)
    if n_dst < 1:
        raise ValueError(f"a {n_src}-frame clip at {src_fps} fps is shorter than one frame at {dst_fps} fps")
    flat = x.reshape(n_src, -1)                                        # (F, D)
    taps = lowpass_kernel(src_fps, dst_fps) if dst_fps < src_fps else np.ones(1)
    # Position of each target time on the source frame grid, held at the last source frame.
    u = np.minimum(np.arange(n_dst) * src_fps / dst_fps, n_src - 1)   # (F',)
    first, weights = _frame_weights(u, taps)                          # (F',), (F', W)
    pad = len(taps) // 2 + _LAGRANGE_POINTS // 2  # the farthest any weight reaches past an end
    padded = _pad_odd(flat.astype(np.float64, copy=False), pad)       # (F + 2 pad, D)
    out = _apply_weights(padded, first + pad, weights)                # (F', D)
    return out.reshape((n_dst,) + x.shape[1:])


# Interpolation points: an even number, half on each side of the target time.
_LAGRANGE_POINTS = 10
# Target frames per matrix product. Each block reads the source span its frames need; a bigger block
# wastes more multiplications on zeros, a smaller one pays more per-call overhead. 16 and 32 cost the
# same at 59.94 -> 20 fps with 135 entries; from 64 up OpenBLAS splits each product over its threads,
# and waking them made it four times slower.
_BLOCK = 16


def _lagrange_weights(t: np.ndarray) -> np.ndarray:
    """Weights (n, P) of the P-point Lagrange interpolant at fractional positions t in [0, 1) (n,).

    Node m sits at offset m - (P/2 - 1) from the frame before t. At t = 0 the weights are exactly one
    at that frame and zero elsewhere, so source frames come through unchanged.
    """
    nodes = np.arange(_LAGRANGE_POINTS) - (_LAGRANGE_POINTS // 2 - 1)
    w = np.ones((t.shape[0], _LAGRANGE_POINTS))
    for m, node in enumerate(nodes):
        others = nodes[nodes != node]
        w[:, m] = np.prod(t[:, None] - others, axis=1) / np.prod(node - others)
    return w


def _frame_weights(u: np.ndarray, taps: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """For target positions u on the source grid: the first source frame each one reads, and the weights.

    Returns first (n,) (may be negative or past the end: the edge extension supplies those frames) and
    weights (n, P + len(taps) - 1), the Lagrange weights over the filtered frames convolved with the taps.
    """
    base = np.floor(u).astype(np.int64)
    lagrange = _lagrange_weights(u - base)                              # (n, P)
    weights = np.zeros((u.shape[0], _LAGRANGE_POINTS + len(taps) - 1))
    for m in range(_LAGRANGE_POINTS):
        weights[:, m:m + len(taps)] += lagrange[:, m, None] * taps
    first = base - (_LAGRANGE_POINTS // 2 - 1) - len(taps) // 2
    return first, weights


def _apply_weights(x: np.ndarray, first: np.ndarray, weights: np.ndarray) -> np.ndarray:
    """out[k] = sum_i weights[k, i] x[first[k] + i] for (F, D) x, as one dense product per block of k."""
    n, width = weights.shape
    out = np.empty((n, x.shape[1]))
    for k0 in range(0, n, _BLOCK):
        k1 = min(k0 + _BLOCK, n)
        lo, hi = first[k0], first[k1 - 1] + width
        block = np.zeros((k1 - k0, hi - lo))                           # (b, span)
        block[np.arange(k1 - k0)[:, None], (first[k0:k1] - lo)[:, None] + np.arange(width)] = weights[k0:k1]
        np.matmul(block, x[lo:hi], out=out[k0:k1])                     # (b, D)
    return out


def _pad_odd(x: np.ndarray, half: int) -> np.ndarray:
    """Extend (F, D) by `half` frames at each end, point-reflected through the edge frames.

    The odd extension (2 x[0] - x[i]) keeps a straight-line trend straight through the edge, so a
    clip that starts or ends mid-movement is not pulled toward a standstill. Repeats the reflection
    when the clip is shorter than the extension, as np.pad does.
    """
    return np.pad(x, ((half, half), (0, 0)), mode="reflect", reflect_type="odd")


def _check_fps(src_fps: float, dst_fps: float) -> None:
    if not (src_fps > 0 and dst_fps > 0 and math.isfinite(src_fps) and math.isfinite(dst_fps)):
        raise ParamError(f"frame rates must be positive and finite, got {src_fps} -> {dst_fps}")
