"""Euler angles <-> rotation matrices for BVH channel orders, in closed-form, vectorised numpy.

Conventions (the ones BVH files use):
- angles are in DEGREES;
- `order` is the 3-letter upper-case axis order read from a joint's CHANNELS line, e.g. "ZXY" for
  `Zrotation Xrotation Yrotation`, and means R = Rz(a) @ Rx(b) @ Ry(c) (intrinsic rotations, the same as
  scipy's `Rotation.from_euler("ZXY", [a, b, c], degrees=True)`); angles are given in that same order;
- all six Tait-Bryan orders are supported: XYZ XZY YXZ YZX ZXY ZYX.

Every order is handled by relabelling axes onto the XYZ formulas: with perm = (i, j, k) the order's axes,
R_order(a, b, c)[perm[m], perm[n]] = R_XYZ(s*a, s*b, s*c)[m, n], where s = +1 for cyclic orders
(XYZ, YZX, ZXY) and -1 for the others (an odd relabelling mirrors the sense of rotation).
"""
from __future__ import annotations

import numpy as np

ORDERS: tuple[str, ...] = ("XYZ", "XZY", "YXZ", "YZX", "ZXY", "ZYX")
_AXIS = {"X": 0, "Y": 1, "Z": 2}

# Below this |cos(middle angle)| the first and last angles are found from their well-conditioned sum
# (the switch point balances O(eps / cos) errors of the general formulas against O(cos^2) of the sum's);
# below _LOCKED_COS they are indistinguishable (gimbal lock) and the last angle is set to 0.
_NEAR_GIMBAL_COS = 5e-6
_LOCKED_COS = 1e-12


def _perm_and_sign(order: str) -> tuple[tuple[int, int, int], float]:
    if order not in ORDERS:
        raise ValueError(f"rotation order {order!r} is not one of {', '.join(ORDERS)}")
    perm = (_AXIS[order[0]], _AXIS[order[1]], _AXIS[order[2]])
    cyclic = order in ("XYZ", "YZX", "ZXY")
    return perm, (1.0 if cyclic else -1.0)


def _float_array(x: np.ndarray) -> np.ndarray:
    x = np.asarray(x)
    return x if x.dtype in (np.float32, np.float64) else x.astype(np.float64)


def euler_to_matrix(angles: np.ndarray, order: str, out: np.ndarray | None = None) -> np.ndarray:
    """Euler angles (..., 3) in degrees, in `order`'s axis order -> rotation matrices (..., 3, 3).

    `out`, if given, receives the matrices and is returned: an array of shape (..., 3, 3) whose leading
    axes flatten without a copy, e.g. one joint's slice R[:, j] of an (F, J, 3, 3) array, so that
    filling a many-joint array does not go through a temporary per joint.
    """
    angles = _float_array(angles)
    if angles.shape[-1:] != (3,):
        raise ValueError(f"euler_to_matrix expects (..., 3) angles, got shape {angles.shape}")
    perm, s = _perm_and_sign(order)
    lead = angles.shape[:-1]
    flat = angles.reshape(-1, 3)
    if out is None:
        out = np.empty(lead + (3, 3), dtype=angles.dtype)
    elif out.shape != lead + (3, 3):
        raise ValueError(f"out must have shape {lead + (3, 3)}, got {out.shape}")
    target = out.reshape(-1, 3, 3)
    if not np.may_share_memory(target, out):
        raise ValueError("out's leading axes must flatten without a copy")
    # Chunks keep the temporaries in cache and let them be reused: fresh memory is expensive to touch,
    # so millions of rotations cost little more than writing the output.
    for start in range(0, flat.shape[0], _CHUNK):
        stop = min(start + _CHUNK, flat.shape[0])
        _euler_to_matrix_into(flat[start:stop], perm, s, target[start:stop])
    return out


_CHUNK = 1 << 12


def _euler_to_matrix_into(angles: np.ndarray, perm: tuple[int, int, int], s: float,
                          out: np.ndarray) -> None:
    rad = np.deg2rad(angles.T)  # (3, N)
    if s < 0:
        rad *= -1.0
    ca, cb, cc = np.cos(rad)
    sa, sb, sc = np.sin(rad)
    # Entries go into contiguous rows of buf (row 3*r + c holds out[:, r, c]), then one transposing copy.
    buf = np.empty((9, angles.shape[0]), dtype=out.dtype)
    p0, p1, p2 = perm
    e = {(m, n): buf[3 * perm[m] + perm[n]] for m in range(3) for n in range(3)}
    tmp = np.empty_like(ca)
    sb_cc = sb * cc
    sb_sc = sb * sc
    # R_XYZ = Rx(a) Ry(b) Rz(c), written into the relabelled rows and columns.
    np.multiply(cb, cc, out=e[0, 0])
    np.multiply(cb, sc, out=e[0, 1])
    np.negative(e[0, 1], out=e[0, 1])
    e[0, 2][:] = sb
    np.multiply(sa, sb_cc, out=e[1, 0])
    e[1, 0] += np.multiply(ca, sc, out=tmp)
    np.multiply(ca, cc, out=e[1, 1])
    e[1, 1] -= np.multiply(sa, sb_sc, out=tmp)
    np.multiply(sa, cb, out=e[1, 2])
    np.negative(e[1, 2], out=e[1, 2])
    np.multiply(sa, sc, out=e[2, 0])
    e[2, 0] -= np.multiply(ca, sb_cc, out=tmp)
    np.multiply(sa, cc, out=e[2, 1])
    e[2, 1] += np.multiply(ca, sb_sc, out=tmp)
    np.multiply(ca, cb, out=e[2, 2])
    out[:] = buf.T.reshape(-1, 3, 3)


def matrix_to_euler(R: np.ndarray, order: str) -> np.ndarray:
    """Rotation matrices (..., 3, 3) -> Euler angles (..., 3) in degrees, middle angle in [-90, 90].

    First and last angles are in (-180, 180]. At gimbal lock (middle angle +-90) only their sum or
    difference is defined: the last angle is set to 0 and the first carries the whole rotation.
    """
    R = _float_array(R)
    if R.shape[-2:] != (3, 3):
        raise ValueError(f"matrix_to_euler expects (..., 3, 3) matrices, got shape {R.shape}")
    (i, j, k), s = _perm_and_sign(order)
    # Entries of the equivalent XYZ matrix.
    r00, r01, r02 = R[..., i, i], R[..., i, j], R[..., i, k]
    r10, r11, r12 = R[..., j, i], R[..., j, j], R[..., j, k]
    r22 = R[..., k, k]
    cos_b = np.hypot(r00, r01)
    b = np.arctan2(r02, cos_b)
    a = np.arctan2(-r12, r22)
    c = np.arctan2(-r01, r00)
    near = cos_b < _NEAR_GIMBAL_COS
    if np.any(near):
        # Near the lock a and c are ill-conditioned on their own but a + sin(b) c is not: its sine and cosine
        # are R[1,0] and R[1,1] up to O(cos(b)^2). Taking c from the general formula and a from that sum
        # keeps the matrix right to ~1e-10 on both sides of the switch.
        c = np.where(cos_b < _LOCKED_COS, 0.0, c)
        total = np.arctan2(r10, r11)
        a = np.where(near, np.where(r02 >= 0, total - c, c - total), a)
        a = np.where(near, _wrap_pi(a), a)
    out = np.stack([a, b, c], axis=-1)
    out = np.rad2deg(out)
    return -out if s < 0 else out


def _wrap_pi(x: np.ndarray) -> np.ndarray:
    return np.pi - (np.pi - x) % (2 * np.pi)


def _wrap180(x: np.ndarray) -> np.ndarray:
    return (x + 180.0) % 360.0 - 180.0


def unwrap_euler(angles: np.ndarray, order: str) -> np.ndarray:
    """Make an Euler-angle track (F, ..., 3) continuous along axis 0 (time), without changing any rotation.

    Each frame's angles (a, b, c) may be swapped for the equivalent solution (a+180, 180-b, c+180) (it
    describes the same matrix for every Tait-Bryan order), choosing per frame the one closer to the
    previous frame; then 360-degree jumps are removed. Frame 0 keeps its own solution.
    """
    _perm_and_sign(order)  # validates the order; the alternative solution is the same for all six
    x = _float_array(angles)
    if x.ndim < 2 or x.shape[-1] != 3:
        raise ValueError(f"unwrap_euler expects (F, ..., 3) angles, got shape {x.shape}")
    if x.shape[0] < 2:
        return x.copy()
    alt = np.stack([x[..., 0] + 180.0, 180.0 - x[..., 1], x[..., 2] + 180.0], axis=-1)
    # Swapping both frames of a pair leaves their (wrapped) distance unchanged, so whether frame t is on
    # the same branch as frame t-1 can be decided from the raw solutions of every pair at once.
    d_same = np.abs(_wrap180(x[1:] - x[:-1])).sum(axis=-1)
    d_swap = np.abs(_wrap180(alt[1:] - x[:-1])).sum(axis=-1)
    toggle = d_swap < d_same
    branch = np.concatenate([np.zeros((1,) + toggle.shape[1:], dtype=bool),
                             np.logical_xor.accumulate(toggle, axis=0)], axis=0)
    chosen = np.where(branch[..., None], alt, x)
    return np.unwrap(chosen, period=360.0, axis=0)


def project_to_so3(M: np.ndarray) -> np.ndarray:
    """Nearest rotation matrix (Frobenius norm) to each (..., 3, 3) matrix; float64 inside, input dtype out.

    For det > 0 the nearest rotation is the orthogonal factor of the polar decomposition, which Newton's
    iteration X <- (g X + X^-T / g) / 2 reaches in two or three steps from the nearly orthonormal matrices
    this project feeds it (resampled, smoothed, decoded); the inverse-transpose is closed form (cofactors
    over the determinant), so the whole thing is elementwise arithmetic on 9 rows of entries. Matrices with
    det <= 0 (their polar factor is a reflection) or that have not converged after _POLAR_MAX_STEPS go to
    an SVD, with the singular vector of the smallest singular value flipped where that gives det +1.
    """
    M = _float_array(M)
    if M.shape[-2:] != (3, 3):
        raise ValueError(f"project_to_so3 expects (..., 3, 3) matrices, got shape {M.shape}")
    flat = M.reshape(-1, 9)
    out = np.empty(flat.shape, dtype=np.float64)
    failed = []
    for start in range(0, flat.shape[0], _POLAR_CHUNK):
        stop = min(start + _POLAR_CHUNK, flat.shape[0])
        x = np.ascontiguousarray(flat[start:stop].T, dtype=np.float64)  # (9, n): entry rows
        ok = _polar_newton(x)
        out[start:stop] = x.T
        failed.append(np.flatnonzero(~ok) + start)
    bad = np.concatenate(failed) if failed else np.empty(0, dtype=np.intp)
    if bad.size:
        out[bad] = _project_svd(flat[bad].reshape(-1, 3, 3).astype(np.float64)).reshape(-1, 9)
    return out.astype(M.dtype, copy=False).reshape(M.shape)


# Matrices per pass (their nine entry rows and temporaries stay in cache).
_POLAR_CHUNK = 1 << 13
# Scaled Newton takes two steps from resampled rotations and six from random Gaussian matrices; a
# matrix still moving after this many is ill-conditioned and goes to the SVD.
_POLAR_MAX_STEPS = 10
# Newton's polar iteration converges quadratically: once a step moves a matrix by less than this
# (Frobenius norm), its remaining error is about half the step's square, under 1e-14.
_POLAR_STEP_TOL = 1e-7
# Above this step size the iterate is still far from orthogonal and Frobenius-norm scaling of the
# step (Higham's) speeds it up; near convergence the scale is ~1 and is left out.
_POLAR_SCALE_ABOVE = 1e-2


def _polar_newton(x: np.ndarray) -> np.ndarray:
    """Replace the (9, n) entry rows x (row 3*r + c holds X[r, c]) by their orthogonal polar factors.

    Returns a mask (n,) of the matrices that converged and had det > 0; the others are to be redone.
    Works in place on preallocated rows: at a few thousand matrices per call, temporaries would cost
    more than the arithmetic.
    """
    cof, old = np.empty_like(x), np.empty_like(x)
    det, norm = np.empty_like(x[0]), np.empty_like(x[0])
    _cofactors(x, cof, det, norm)
    proper = det > 0
    if not proper.any():
        return proper
    far = True
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        for k in range(_POLAR_MAX_STEPS):
            if k:
                _cofactors(x, cof, det, norm)
            old[:] = x
            np.reciprocal(det, out=det)
            if far:
                # g = sqrt(|X^-1|_F / |X|_F) balances the largest and smallest singular values.
                g = _frobenius(cof, norm) * np.abs(det)
                g /= _frobenius(x, norm)
                np.sqrt(g, out=g)
                g[~(np.isfinite(g) & (g > 0))] = 1.0
                x *= 0.5 * g
                det /= g
            else:
                x *= 0.5
            det *= 0.5
            cof *= det
            x += cof  # (g X + X^-T / g) / 2, with X^-T = cofactors / det
            np.subtract(x, old, out=old)
            step = _frobenius(old, norm)
            live = step[proper]
            if (live < _POLAR_STEP_TOL).all():
                break
            far = bool(live.max() > _POLAR_SCALE_ABOVE)
    return proper & (step < _POLAR_STEP_TOL) & np.isfinite(x).all(axis=0)


def _frobenius(x: np.ndarray, out: np.ndarray) -> np.ndarray:
    """Frobenius norm of each column of the (9, n) entry rows (a new array; `out` is scratch)."""
    total = np.multiply(x[0], x[0])
    for r in range(1, 9):
        total += np.multiply(x[r], x[r], out=out)
    return np.sqrt(total, out=total)


def _cofactors(x: np.ndarray, out: np.ndarray, det: np.ndarray, scratch: np.ndarray) -> None:
    """Cofactor matrices of the (9, n) entry rows x into out (same layout), determinants into det.

    X^-T = cofactors / det.
    """
    a00, a01, a02, a10, a11, a12, a20, a21, a22 = x
    for row, (p, q, r, s) in enumerate(((a11, a22, a12, a21), (a12, a20, a10, a22), (a10, a21, a11, a20),
                                        (a02, a21, a01, a22), (a00, a22, a02, a20), (a01, a20, a00, a21),
                                        (a01, a12, a02, a11), (a02, a10, a00, a12), (a00, a11, a01, a10))):
        np.multiply(p, q, out=out[row])
        out[row] -= np.multiply(r, s, out=scratch)
    np.multiply(a00, out[0], out=det)
    det += np.multiply(a01, out[1], out=scratch)
    det += np.multiply(a02, out[2], out=scratch)


def _project_svd(M: np.ndarray) -> np.ndarray:
    """Nearest rotation by SVD, det forced to +1: for any input, reflections and near-singular ones too."""
    U, _, Vt = np.linalg.svd(M)
    det = np.linalg.det(U @ Vt)
    # Flipping the singular vector of the smallest singular value turns a reflection into a rotation.
    U[..., :, 2] *= np.where(det < 0, -1.0, 1.0)[..., None]
    return U @ Vt
