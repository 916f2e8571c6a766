"""Fixation of a 3-D point with both eyes (gaze control), redundancy and head limits.

References: OpenCV projection of the true points (``cv2.projectPoints`` with the FK camera poses),
closed-form fixation geometry, the rendered scene's ground truth.
"""

import cv2
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import kinematics
from jaxmocap.reaching import (
    GazeConfig,
    eye_poses,
    eye_rig,
    locate_object,
    solve_gaze,
    with_head,
)


_rig = eqx.filter_jit(eye_rig)
_poses = eqx.filter_jit(eye_poses)
_locate = eqx.filter_jit(locate_object)


@pytest.fixture(scope="module")
def robot():
    return kinematics.armar3b()


@pytest.fixture(scope="module")
def gaze(robot):
    return jax.jit(jax.vmap(lambda q, p: solve_gaze(robot, q, p), in_axes=(None, 0)))


def _cv_pixels(pose, X, f=(640 / 2) / np.tan(np.radians(30)), c=(319.5, 239.5)):
    R = pose[:3, :3].T
    t = -R @ pose[:3, 3]
    K = np.array([[f, 0, c[0]], [0, f, c[1]], [0, 0, 1.0]])
    uv = cv2.projectPoints(np.asarray(X, float).reshape(-1, 1, 3), cv2.Rodrigues(R)[0], t, K, np.zeros(5))[0]
    return uv.reshape(-1, 2)


def test_gaze_puts_the_point_at_both_principal_points(robot, gaze):
    rng = np.random.default_rng(0)
    targets = np.stack([rng.uniform(-0.3, 0.5, 8), rng.uniform(0.4, 1.0, 8), rng.uniform(0.95, 1.3, 8)], 1)
    q = jnp.zeros(24)
    sol = gaze(q, jnp.asarray(targets))
    lo = np.asarray(robot.tree.lower)[list(robot.head)]
    hi = np.asarray(robot.tree.upper)[list(robot.head)]
    for k, p in enumerate(targets):
        poses = np.asarray(_poses(robot, with_head(robot, q, sol.head[k])))
        for e in range(2):  # OpenCV projection with the FK camera poses
            uv = _cv_pixels(poses[e], p)[0]
            assert np.linalg.norm(uv - [319.5, 239.5]) < 1e-3
        h = np.asarray(sol.head[k])
        assert np.all(h >= lo - 1e-12) and np.all(h <= hi + 1e-12)
        assert abs(h[1]) < 0.02  # the comfortable posture keeps the neck roll upright
    assert np.all(np.asarray(sol.fixated))
    assert np.all(np.asarray(sol.pixel_error) < 1e-3)


def test_gaze_straight_ahead_is_symmetric_vergence(robot, gaze):
    # target straight ahead at the height of the eye pan axes: with neck and tilts at 0 the pans
    # +-atan((b/2) / d) fixate it exactly (the optical axes pass through the pan axes); the solver
    # finds a fixation at least as comfortable, next to it
    frames = np.asarray(kinematics.frame_poses(robot.tree, jnp.zeros(24), ("Eye_Left", "Eye_Right")))
    axis_l, axis_r = frames[0, :3, 3], frames[1, :3, 3]
    d = 0.8
    p = 0.5 * (axis_l + axis_r) + np.array([0.0, d, 0.0])
    a = np.arctan2(0.5 * np.linalg.norm(axis_r - axis_l), d)
    h_sym = np.array([0, 0, 0, 0, 0, a, -a])
    poses = np.asarray(_poses(robot, with_head(robot, jnp.zeros(24), jnp.asarray(h_sym))))
    for e in range(2):
        assert np.linalg.norm(_cv_pixels(poses[e], p)[0] - [319.5, 239.5]) < 1e-6
    sol = jax.tree.map(lambda x: x[0], gaze(jnp.zeros(24), jnp.tile(jnp.asarray(p), (8, 1))))
    h = np.asarray(sol.head)
    w = np.asarray(GazeConfig().comfort_weights)
    assert np.sum(w * h**2) <= np.sum(w * h_sym**2) + 1e-12
    np.testing.assert_allclose(h, h_sym, atol=2e-3)
    assert h[5] > 0 > h[6]  # verging: the eyes turn towards each other
    assert float(jnp.max(sol.pixel_error)) < 1e-6


def test_gaze_at_head_limits_is_reported_without_nan(robot, gaze):
    targets = jnp.asarray([[0.0, -1.0, 1.6], [0.0, -1.5, 0.8], [0.0, 0.245, 1.67]])  # behind, behind low, in the head
    sol = jax.tree.map(lambda x: x[:3], gaze(jnp.zeros(24), jnp.concatenate([targets, jnp.tile(targets[:1], (5, 1))])))
    assert np.all(np.isfinite(np.asarray(sol.head)))
    assert not np.any(np.asarray(sol.fixated))
    assert np.all(np.asarray(sol.at_limit)[:2].any(axis=1))
    with pytest.raises(ValueError, match="finite"):
        solve_gaze(robot, jnp.zeros(24), jnp.array([np.nan, 0.0, 0.0]))
    with pytest.raises(ValueError, match="shape"):
        solve_gaze(robot, jnp.zeros(24), jnp.zeros(2))
