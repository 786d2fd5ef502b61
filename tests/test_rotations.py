"""Euler <-> matrix conversions against scipy and hand-computed matrices, unwrapping, SO(3) projection."""
from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from g2v.motion.rotations import ORDERS, euler_to_matrix, matrix_to_euler, project_to_so3, unwrap_euler


def _random_angles(n: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    a = rng.uniform(-180, 180, (n, 3))
    a[:, 1] = rng.uniform(-89.9, 89.9, n)
    return a


def _rotation_distance(A: np.ndarray, B: np.ndarray) -> np.ndarray:
    return np.abs(A - B).max(axis=(-2, -1))


@pytest.mark.parametrize("order", ORDERS)
def test_euler_to_matrix_matches_scipy_intrinsic(order):
    angles = _random_angles(500, 1)
    ours = euler_to_matrix(angles, order)
    ref = Rotation.from_euler(order, angles, degrees=True).as_matrix()
    assert ours.shape == (500, 3, 3)
    np.testing.assert_allclose(ours, ref, atol=1e-12)
    # Extrinsic (lower case) is a different convention and must not match.
    assert _rotation_distance(ours, Rotation.from_euler(order.lower(), angles, degrees=True).as_matrix()).max() > 0.1


def test_known_matrices():
    Rz90 = np.array([[0, -1, 0], [1, 0, 0], [0, 0, 1.0]])
    Rx90 = np.array([[1, 0, 0], [0, 0, -1], [0, 1, 0.0]])
    Ry90 = np.array([[0, 0, 1], [0, 1, 0], [-1, 0, 0.0]])
    np.testing.assert_allclose(euler_to_matrix(np.array([90.0, 0, 0]), "ZXY"), Rz90, atol=1e-15)
    np.testing.assert_allclose(euler_to_matrix(np.array([0, 90.0, 0]), "ZXY"), Rx90, atol=1e-15)
    np.testing.assert_allclose(euler_to_matrix(np.array([0, 0, 90.0]), "ZXY"), Ry90, atol=1e-15)
    # "ZXY" means Rz @ Rx @ Ry, in the listed order.
    np.testing.assert_allclose(euler_to_matrix(np.array([90.0, 90, 90]), "ZXY"), Rz90 @ Rx90 @ Ry90, atol=1e-15)
    np.testing.assert_allclose(euler_to_matrix(np.array([90.0, 90, 90]), "YXZ"), Ry90 @ Rx90 @ Rz90, atol=1e-15)


def test_leading_dims_and_float32():
    angles = _random_angles(60, 2).reshape(3, 4, 5, 3)
    R = euler_to_matrix(angles, "ZYX")
    assert R.shape == (3, 4, 5, 3, 3)
    np.testing.assert_allclose(R.reshape(-1, 3, 3), euler_to_matrix(angles.reshape(-1, 3), "ZYX"))
    R32 = euler_to_matrix(angles.astype(np.float32), "ZYX")
    assert R32.dtype == np.float32
    np.testing.assert_allclose(R32, R, atol=1e-5)
    assert matrix_to_euler(R, "ZYX").shape == (3, 4, 5, 3)


@pytest.mark.parametrize("order", ORDERS)
def test_matrix_to_euler_round_trip(order):
    angles = _random_angles(500, 3)
    back = matrix_to_euler(euler_to_matrix(angles, order), order)
    # Inside (-180, 180) x (-90, 90) x (-180, 180) the solution is unique: the very same angles come back.
    np.testing.assert_allclose(back, angles, atol=1e-9)
    # And scipy reads our matrices as the same angles.
    ref = Rotation.from_matrix(euler_to_matrix(angles, order)).as_euler(order, degrees=True)
    np.testing.assert_allclose(back, ref, atol=1e-7)


@pytest.mark.parametrize("order", ORDERS)
@pytest.mark.parametrize("middle", [90.0, -90.0, 90 - 1e-9, -90 + 1e-7, 90 - 1e-4, 89.99, 90 + 1e-6])
def test_matrix_to_euler_near_gimbal_lock(order, middle):
    rng = np.random.default_rng(4)
    angles = np.stack([rng.uniform(-180, 180, 50), np.full(50, middle), rng.uniform(-180, 180, 50)], axis=-1)
    R = euler_to_matrix(angles, order)
    back = matrix_to_euler(R, order)
    assert np.isfinite(back).all()
    assert np.abs(back[:, 1]).max() <= 90.0
    np.testing.assert_allclose(euler_to_matrix(back, order), R, atol=1e-9)


@pytest.mark.parametrize("order", ORDERS)
def test_unwrap_removes_flips_through_gimbal_lock(order):
    # A smooth motion whose middle angle swings through +90: the closed form must jump to the other
    # branch, and unwrapping has to undo that without changing any rotation.
    F = 200
    t = np.linspace(0, 1, F)
    angles = np.stack([170 + 40 * t, 80 + 20 * np.sin(np.pi * t), -175 - 30 * t], axis=-1)
    R = euler_to_matrix(angles, order)
    raw = matrix_to_euler(R, order)
    assert np.abs(np.diff(raw, axis=0)).max() > 90  # the raw track does flip
    smooth = unwrap_euler(raw, order)
    np.testing.assert_allclose(euler_to_matrix(smooth, order), R, atol=1e-9)
    assert np.abs(np.diff(smooth, axis=0)).max() < 5.0
    # It is the original track, up to a whole turn on each angle.
    shift = smooth[0] - angles[0]
    np.testing.assert_allclose(shift, np.round(shift / 360) * 360, atol=1e-9)
    np.testing.assert_allclose(smooth - shift, angles, atol=1e-8)


def test_unwrap_removes_360_jumps_per_joint():
    F = 100
    a = np.linspace(150, 250, F)  # crosses 180
    angles = np.zeros((F, 2, 3))
    angles[:, 0, 0] = (a + 180) % 360 - 180
    angles[:, 1, 2] = -((a + 180) % 360 - 180)
    out = unwrap_euler(angles, "ZXY")
    np.testing.assert_allclose(out[:, 0, 0], a, atol=1e-9)
    np.testing.assert_allclose(out[:, 1, 2], -a, atol=1e-9)
    assert np.abs(np.diff(out, axis=0)).max() < 1.1


def test_unwrap_keeps_first_frame_and_short_input():
    x = np.array([[10.0, 20.0, 30.0]])
    np.testing.assert_array_equal(unwrap_euler(x, "XYZ"), x)
    y = np.array([[10.0, 20.0, 30.0], [10.5, 20.5, 30.5]])
    np.testing.assert_array_equal(unwrap_euler(y, "XYZ"), y)
    with pytest.raises(ValueError, match="rotation order"):
        unwrap_euler(y, "XYX")


def test_project_to_so3_known_answers():
    R = euler_to_matrix(_random_angles(100, 5), "ZXY")
    np.testing.assert_allclose(project_to_so3(R), R, atol=1e-12)
    # The polar decomposition of R @ S (S symmetric positive definite) has R as its rotation factor.
    S = np.diag([2.0, 3.0, 4.0])
    np.testing.assert_allclose(project_to_so3(R @ S), R, atol=1e-12)
    # A reflection comes back as a proper rotation.
    P = project_to_so3(R * np.array([1.0, 1.0, -1.0]))
    np.testing.assert_allclose(np.linalg.det(P), 1.0, atol=1e-12)
    noisy = R + np.random.default_rng(6).normal(0, 0.05, R.shape)
    P = project_to_so3(noisy)
    np.testing.assert_allclose(P @ np.swapaxes(P, -1, -2), np.broadcast_to(np.eye(3), P.shape), atol=1e-12)
    np.testing.assert_allclose(P, Rotation.from_matrix(noisy).as_matrix(), atol=1e-6)


def test_bad_inputs():
    with pytest.raises(ValueError, match="rotation order"):
        euler_to_matrix(np.zeros(3), "zxy")
    with pytest.raises(ValueError, match="shape"):
        euler_to_matrix(np.zeros((4, 2)), "ZXY")
    with pytest.raises(ValueError, match="shape"):
        matrix_to_euler(np.zeros((4, 3)), "ZXY")


def _svd_reference(M: np.ndarray) -> np.ndarray:
    """Nearest rotation by SVD, written out here independently of the module."""
    U, _, Vt = np.linalg.svd(M)
    D = np.ones(M.shape[:-1])
    D[..., 2] = np.sign(np.linalg.det(U @ Vt))
    return (U * D[..., None, :]) @ Vt


def test_project_to_so3_newton_agrees_with_svd_across_inputs():
    rng = np.random.default_rng(11)
    R = euler_to_matrix(_random_angles(3000, 12), "XYZ")
    cases = [R + rng.normal(0, 1e-5, R.shape),                       # resampling / smoothing scale
             R + rng.normal(0, 0.1, R.shape),                        # a poorly trained decoder
             R @ (0.3 * np.eye(3) + rng.normal(0, 0.1, R.shape)),    # shrunk and sheared
             rng.normal(size=R.shape)]                               # anything, about half reflections
    for M in cases:
        P = project_to_so3(M)
        np.testing.assert_allclose(P, _svd_reference(M), atol=1e-12)
        np.testing.assert_allclose(np.linalg.det(P), 1.0, atol=1e-12)


def test_project_to_so3_fallbacks_land_in_the_right_places():
    """Reflections and a singular matrix go to the SVD, across chunk boundaries; the rest stay in order."""
    R = euler_to_matrix(_random_angles(20_000, 13), "ZXY")   # more than one chunk of matrices
    M = R.copy()
    flip = np.array([3, 8191, 8192, 8193, 19_999])
    M[flip] = R[flip] * np.array([1.0, -1.0, 1.0])           # det -1: the polar factor is no rotation
    M[5] = np.diag([1.0, 1.0, 0.0])                          # singular: the nearest rotation is I
    M[6] = -np.eye(3)                                        # det -1, all singular values tied
    P = project_to_so3(M)
    np.testing.assert_allclose(P[5], np.eye(3), atol=1e-12)
    np.testing.assert_allclose(np.linalg.det(P), 1.0, atol=1e-12)
    keep = np.ones(len(M), dtype=bool)
    keep[np.r_[flip, 5, 6]] = False
    np.testing.assert_allclose(P[keep], R[keep], atol=1e-12)
    np.testing.assert_allclose(P[flip], _svd_reference(M[flip]), atol=1e-12)


def test_project_to_so3_redoes_what_newton_leaves_unconverged(monkeypatch):
    import g2v.motion.rotations as rotations

    rng = np.random.default_rng(14)
    M = euler_to_matrix(_random_angles(50, 15), "YXZ") + rng.normal(0, 0.2, (50, 3, 3))
    monkeypatch.setattr(rotations, "_POLAR_MAX_STEPS", 1)  # one step converges nothing
    np.testing.assert_allclose(project_to_so3(M), _svd_reference(M), atol=1e-12)


def test_project_to_so3_shapes_and_dtypes():
    R = euler_to_matrix(_random_angles(24, 16), "ZYX").reshape(2, 4, 3, 3, 3)
    assert project_to_so3(R).shape == R.shape
    P32 = project_to_so3(R.astype(np.float32))
    assert P32.dtype == np.float32
    np.testing.assert_allclose(P32, R, atol=1e-6)
    assert project_to_so3(np.zeros((0, 3, 3))).shape == (0, 3, 3)
    with pytest.raises(ValueError, match="shape"):
        project_to_so3(np.zeros((4, 3, 2)))


def test_euler_to_matrix_into_a_joint_slice():
    angles = _random_angles(300, 17)
    out = np.full((300, 4, 3, 3), np.nan)
    got = euler_to_matrix(angles, "ZXY", out=out[:, 2])
    assert np.shares_memory(got, out)
    np.testing.assert_array_equal(out[:, 2], euler_to_matrix(angles, "ZXY"))
    assert np.isnan(out[:, [0, 1, 3]]).all()  # the other joints are untouched
    with pytest.raises(ValueError, match="out must have shape"):
        euler_to_matrix(angles, "ZXY", out=np.empty((299, 3, 3)))
