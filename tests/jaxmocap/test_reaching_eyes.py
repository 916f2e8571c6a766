"""Eye poses from the head joints, stereo extrinsics under vergence, triangulation in the base frame.

References: the general tree FK of :mod:`kinematics` (eye poses), OpenCV (``cv2.projectPoints``,
``cv2.triangulatePoints``), closed-form geometry and central finite differences.
"""

import cv2
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import kinematics
from jaxmocap.reaching import eye_calibration, eye_extrinsics, eye_poses, eye_rig, triangulate_in_base, with_head


_rig = eqx.filter_jit(eye_rig)
_extrinsics = eqx.filter_jit(eye_extrinsics)
_poses = eqx.filter_jit(eye_poses)


@pytest.fixture(scope="module")
def robot():
    return kinematics.armar3b()


def _random_heads(robot, n, seed=0, margin=0.0):
    rng = np.random.default_rng(seed)
    lo = np.asarray(robot.tree.lower)[list(robot.head)] + margin
    hi = np.asarray(robot.tree.upper)[list(robot.head)] - margin
    return rng.uniform(lo, hi, (n, 7))


def _random_q(robot, n, seed=0):
    rng = np.random.default_rng(seed)
    lo, hi = np.asarray(robot.tree.lower), np.asarray(robot.tree.upper)
    return rng.uniform(lo, hi, (n, robot.num_joints))


def test_eye_poses_match_tree_fk(robot):
    qs = _random_q(robot, 16, seed=1)
    got = jax.jit(jax.vmap(lambda q: eye_poses(robot, q)))(jnp.asarray(qs))
    ref = kinematics.frame_poses(robot.tree, jnp.asarray(qs), robot.camera_frames)
    np.testing.assert_allclose(np.asarray(got), np.asarray(ref), atol=1e-12)
    # a fixed camera-to-eye calibration is applied on the right of the eye frame (Eq. 1)
    off = np.tile(np.eye(4), (2, 1, 1))
    off[0, :3, :3] = cv2.Rodrigues(np.array([0.01, -0.02, 0.005]))[0]
    off[0, :3, 3] = [0.003, -0.001, 0.002]
    off[1, :3, :3] = cv2.Rodrigues(np.array([-0.01, 0.015, 0.0]))[0]
    cal = eye_calibration(frame_from_camera=off)
    got = _poses(robot, jnp.asarray(qs[0]), cal)
    np.testing.assert_allclose(np.asarray(got), np.asarray(ref[0]) @ off, atol=1e-12)


def test_eye_poses_only_head_and_torso_matter(robot):
    q = _random_q(robot, 1, seed=2)[0]
    q2 = q.copy()
    for side in ("left_arm", "right_arm"):
        q2[list(robot.group(side))] += 0.3
    np.testing.assert_allclose(np.asarray(_poses(robot, q)), np.asarray(_poses(robot, q2)), atol=1e-14)
    h = np.arange(7) * 0.01
    np.testing.assert_allclose(np.asarray(with_head(robot, q, h))[list(robot.head)], h)


def test_extrinsics_map_left_to_right_and_vergence_is_pan_difference(robot):
    rng = np.random.default_rng(3)
    for head in _random_heads(robot, 5, seed=3):
        q = with_head(robot, jnp.zeros(24), jnp.asarray(head))
        ex = _extrinsics(robot, q)
        poses = np.asarray(_poses(robot, q))
        X = rng.normal(size=(10, 3)) + [0.0, 1.0, 1.2]
        xl = (X - poses[0, :3, 3]) @ poses[0, :3, :3]  # camera coords: R^T (X - c)
        xr = (X - poses[1, :3, 3]) @ poses[1, :3, :3]
        np.testing.assert_allclose(xl @ np.asarray(ex.R).T + np.asarray(ex.T), xr, atol=1e-12)
        # both pans turn about parallel axes (common tilt), perpendicular to the optical axes
        np.testing.assert_allclose(float(ex.vergence), abs(head[5] - head[6]), atol=1e-9)
        np.testing.assert_allclose(float(ex.baseline), np.linalg.norm(poses[1, :3, 3] - poses[0, :3, 3]), atol=1e-14)


def _points_in_view(robot, q, n, rng):
    """Points 0.5-1 m in front of the left camera, inside both images."""
    rig = _rig(robot, q)
    pts = []
    while len(pts) < n:
        c = np.asarray(rig.left.R_cam_from_world).T
        o = -c @ np.asarray(rig.left.t_cam_from_world)
        d = np.array([rng.uniform(-0.3, 0.3), rng.uniform(-0.25, 0.25), 1.0])
        p = o + c @ (d / np.linalg.norm(d)) * rng.uniform(0.5, 1.0)
        ok = True
        for cam in (rig.left, rig.right):
            K = np.asarray(cam.K)
            rvec = cv2.Rodrigues(np.asarray(cam.R_cam_from_world))[0]
            uv = cv2.projectPoints(p[None], rvec, np.asarray(cam.t_cam_from_world), K, np.zeros(5))[0].reshape(2)
            z = (np.asarray(cam.R_cam_from_world) @ p + np.asarray(cam.t_cam_from_world))[2]
            ok &= bool(z > 0 and 0 <= uv[0] < 640 and 0 <= uv[1] < 480)
        if ok:
            pts.append(p)
    return np.array(pts)


def _cv_pixels(cam, X):
    rvec = cv2.Rodrigues(np.asarray(cam.R_cam_from_world))[0]
    uv = cv2.projectPoints(X.reshape(-1, 1, 3), rvec, np.asarray(cam.t_cam_from_world), np.asarray(cam.K),
                           np.zeros(5))[0]  # fmt: skip
    return uv.reshape(-1, 2)


def test_triangulation_under_random_head_states_is_exact(robot):
    rng = np.random.default_rng(4)
    heads = _random_heads(robot, 12, seed=4)
    tri = jax.jit(jax.vmap(lambda q, a, b: triangulate_in_base(robot, q, a, b), in_axes=(None, 0, 0)))
    for head in heads:
        q = with_head(robot, jnp.zeros(24), jnp.asarray(head))
        X = _points_in_view(robot, q, 6, rng)
        rig = _rig(robot, q)
        pl, pr = _cv_pixels(rig.left, X), _cv_pixels(rig.right, X)  # OpenCV projection, independent
        got = np.asarray(tri(q, jnp.asarray(pl), jnp.asarray(pr)))
        assert np.max(np.linalg.norm(got - X, axis=1)) < 1e-6
        # OpenCV's DLT with the FK camera matrices gives the same base-frame points
        P = [np.asarray(c.K) @ np.concatenate([np.asarray(c.R_cam_from_world), np.asarray(c.t_cam_from_world)[:, None]],
                                              1) for c in (rig.left, rig.right)]  # fmt: skip
        Xh = cv2.triangulatePoints(P[0], P[1], pl.T, pr.T)
        np.testing.assert_allclose((Xh[:3] / Xh[3]).T, got, atol=1e-6)
    for method in ("midpoint", "refined"):
        got = np.asarray(triangulate_in_base(robot, q, jnp.asarray(pl), jnp.asarray(pr), method=method))
        assert np.max(np.linalg.norm(got - X, axis=1)) < 1e-6


def test_triangulation_is_differentiable_in_the_joints(robot):
    head = _random_heads(robot, 1, seed=5, margin=0.1)[0]
    q0 = np.asarray(with_head(robot, jnp.zeros(24), jnp.asarray(head)))
    rig = _rig(robot, q0)
    X = _points_in_view(robot, jnp.asarray(q0), 1, np.random.default_rng(5))[0]
    pl, pr = _cv_pixels(rig.left, X)[0], _cv_pixels(rig.right, X)[0]

    f = jax.jit(lambda q: triangulate_in_base(robot, q, pl, pr))
    J = np.asarray(jax.jit(jax.jacfwd(f))(jnp.asarray(q0)))
    h = 1e-6
    for j in list(robot.head) + [robot.torso[2]]:
        e = np.zeros(24)
        e[j] = h
        fd = (np.asarray(f(q0 + e)) - np.asarray(f(q0 - e))) / (2 * h)
        np.testing.assert_allclose(J[:, j], fd, atol=1e-6)
    assert np.all(J[:, list(robot.group("left_arm"))] == 0)
    assert np.all(np.isfinite(J))


def test_bad_inputs(robot):
    with pytest.raises(ValueError, match="shape"):
        eye_poses(robot, jnp.zeros(7))
    with pytest.raises(ValueError, match="head joints"):
        with_head(robot, jnp.zeros(24), jnp.zeros(6))
    with pytest.raises(ValueError, match="method"):
        triangulate_in_base(robot, jnp.zeros(24), jnp.zeros(2), jnp.zeros(2), method="svd")
    with pytest.raises(ValueError, match="rotation"):
        eye_calibration(frame_from_camera=np.tile(np.eye(4) * 2, (2, 1, 1)))
    with pytest.raises(ValueError, match="horizontal_fov"):
        eye_calibration(horizontal_fov=4.0)
