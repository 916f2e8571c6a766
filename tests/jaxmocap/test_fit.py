"""Fitting the tracker's model to joint positions: FK(fit(points)) == points."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import kinematics as kin
from jaxmocap._fit import body_dimensions_from_points, fit_upper_body, upper_body_points_sequence


def _random_poses(dims, n, seed=0):
    rng = np.random.default_rng(seed)
    poses = []
    for _ in range(n):
        def arm():
            aa = rng.normal(size=3)
            aa *= rng.uniform(0, 2.5) / np.linalg.norm(aa)
            return np.concatenate([aa, [-rng.uniform(0.05, 2.5)]])
        off_l = rng.uniform(dims.left_offset_min, dims.left_offset_max)
        off_r = rng.uniform(dims.right_offset_min, dims.right_offset_max)
        poses.append(np.concatenate([[0.1, -0.3, 2.0], [0, 0, 0], arm(), arm(), off_l, off_r]))
    return kin.UpperBodyPose.from_vector(jnp.asarray(np.stack(poses)))


def test_fit_reproduces_points_of_model_poses():
    dims = kin.HumanBodyDimensions.from_height(1.8)
    poses = _random_poses(dims, 200)
    pts = upper_body_points_sequence(dims, poses)
    _, fitted = fit_upper_body(pts, dims)
    back = upper_body_points_sequence(dims, fitted)
    assert float(jnp.abs(back - pts).max()) < 1e-9
    np.testing.assert_allclose(fitted.left_shoulder_offset, poses.left_shoulder_offset, atol=1e-12)
    # elbow angles are unique; shoulder rotations too unless the arm is straight
    np.testing.assert_allclose(fitted.left_arm[:, 3], poses.left_arm[:, 3], atol=1e-9)


def test_fit_with_measured_dimensions_and_base_rotation():
    dims = kin.HumanBodyDimensions.from_height(1.65)
    poses = _random_poses(dims, 50, seed=1)
    yaw = jnp.array([0.15, 0.0, 0.0])  # "yxz": first angle about y (torso yaw)
    poses = kin.UpperBodyPose(poses.head, jnp.broadcast_to(yaw, (50, 3)), poses.left_arm,
                              poses.right_arm, poses.left_shoulder_offset, poses.right_shoulder_offset)
    pts = upper_body_points_sequence(dims, poses)
    measured, fitted = fit_upper_body(pts, base_euler=yaw)
    np.testing.assert_allclose(measured.a, dims.a, atol=1e-12)
    np.testing.assert_allclose(measured.b, dims.b, atol=1e-12)
    back = upper_body_points_sequence(measured, fitted)
    assert float(jnp.abs(back - pts).max()) < 1e-9


def test_fit_bad_input():
    with pytest.raises(ValueError, match=r"shape \(T, 7, 3\)"):
        fit_upper_body(np.zeros((4, 6, 3)))
    pts = np.ones((3, 7, 3))
    pts[1, 2] = np.nan
    with pytest.raises(ValueError, match="frame 1, point l_elbow"):
        fit_upper_body(pts, kin.HumanBodyDimensions.from_height(1.7))
    with pytest.raises(ValueError, match="arm lengths"):
        body_dimensions_from_points(np.zeros((2, 7, 3)))


# Bandai: both arms have the same lengths, as the tracker's (symmetric) model assumes. CMU 131_01
# has arms of 0.240 and 0.252 m, which one symmetric model cannot reproduce to 1 mm.
@pytest.mark.parametrize("name", ["bandai/dataset-2_wave-right-hand_normal_001.bvh",
                                  "bandai/dataset-2_wave-both-hands_normal_001.bvh"])
def test_fit_to_real_mocap_reproduces_elbows_and_hands(shared_data, name):
    """From a real recording: the 7 points, the model configuration, and back within 1 mm."""
    from jaxmocap.io import extract_upper_body, read_motion, to_project_frame
    from jaxmocap._fit import project_to_tracker_frame

    rec = to_project_frame(read_motion(shared_data / "motion" / name))
    pts, present = extract_upper_body(rec)
    assert present.all()
    body = project_to_tracker_frame(pts) + np.array([0.0, 0.0, 2.0])
    dims, poses = fit_upper_body(body)
    back = np.asarray(upper_body_points_sequence(dims, poses))
    # bone lengths vary a little in this data (the hand point sits beyond a moving wrist), so
    # the hand may deviate by that variation; elbows lie exactly on their measured directions
    lengths = np.linalg.norm(body[:, [3, 6]] - body[:, [2, 5]], axis=-1)
    spread = np.abs(lengths - lengths.mean(0)).max()
    err = np.linalg.norm(back - body, axis=-1)
    assert err[:, [0, 1, 4]].max() < 1e-9
    assert err[:, [2, 5]].max() < 1e-3
    assert err[:, [3, 6]].max() < 1e-3 + 2 * spread
