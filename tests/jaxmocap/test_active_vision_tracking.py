"""Closed-loop gaze: tracking a moving point while the body moves; holding when nothing is seen.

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
    GazeState,
    eye_poses,
    eye_rig,
    gaze_step,
    locate_object,
    track_point,
    with_head,
)


_rig = eqx.filter_jit(eye_rig)
_poses = eqx.filter_jit(eye_poses)
_locate = eqx.filter_jit(locate_object)


@pytest.fixture(scope="module")
def robot():
    return kinematics.armar3b()


def _cv_pixels(pose, X, f=(640 / 2) / np.tan(np.radians(30)), c=(319.5, 239.5)):
    R = pose[:3, :3].T
    t = -R @ pose[:3, 3]
    K = np.array([[f, 0, c[0]], [0, f, c[1]], [0, 0, 1.0]])
    uv = cv2.projectPoints(np.asarray(X, float).reshape(-1, 1, 3), cv2.Rodrigues(R)[0], t, K, np.zeros(5))[0]
    return uv.reshape(-1, 2)


def test_closed_loop_tracking_while_body_and_target_move(robot):
    T, dt = 40, 0.05
    t = np.arange(T) * dt
    q_body = np.zeros((T, 24))
    q_body[:, robot.torso[2]] = 0.05 * np.sin(2 * np.pi * 0.1 * t)  # hip yaw sway moves the head
    points = np.stack([0.15 + 0.1 * np.cos(2 * np.pi * 0.05 * t), 0.6 + 0.05 * np.sin(2 * np.pi * 0.05 * t),
                       np.full(T, 1.05)], 1)  # fmt: skip
    head0 = np.array([-0.35, 0.0, 0.0, -0.35, 0.35, 0.0, 0.0])
    cfg = GazeConfig(max_steps=15, polish_steps=4)
    run = jax.jit(lambda qb, pts: track_point(robot, qb, pts, jnp.asarray(head0), dt, config=cfg))
    final, info = run(jnp.asarray(q_body), jnp.asarray(points))
    err = np.asarray(info.pixel_error)
    assert np.all(np.asarray(info.seen))
    assert err[:3].max() > 20  # starts off-centre
    # then keeps it centred up to the one-frame lag (target ~0.8 px and sway ~0.9 px per frame)
    assert err[15:].max() < 3.0
    est_err = np.linalg.norm(np.asarray(info.estimate) - points, axis=1)
    assert est_err.max() < 1e-6  # noise-free projections triangulate exactly
    # every command fixates that frame's estimate (OpenCV projection with the FK poses)
    for k in (5, 20, 39):
        poses = np.asarray(_poses(robot, with_head(robot, jnp.asarray(q_body[k]), info.command[k])))
        for e in range(2):
            assert np.linalg.norm(_cv_pixels(poses[e], points[k])[0] - [319.5, 239.5]) < 0.5
    assert np.all(np.isfinite(np.asarray(final.head)))
    lo = np.asarray(robot.tree.lower)[list(robot.head)]
    assert np.all(np.asarray(final.head) >= lo - 1e-12)


def test_gaze_step_holds_without_a_sighting(robot):
    q = jnp.zeros(24)
    # the gaze loop holds the head while nothing has been seen
    state = GazeState(head=jnp.zeros(7), estimate=jnp.zeros(3), has_estimate=jnp.array(False))
    new, info = jax.jit(lambda s: gaze_step(robot, q, s, jnp.zeros((2, 2)), jnp.array(False), 0.05))(state)
    np.testing.assert_array_equal(np.asarray(new.head), 0.0)
    assert not bool(new.has_estimate)
