"""Object segmentation in rendered eye images and its triangulation; the never-seen object.

References: OpenCV projection of the true points (``cv2.projectPoints`` with the FK camera poses),
closed-form fixation geometry, the rendered scene's ground truth.
"""

import cv2
import equinox as eqx
import jax.numpy as jnp
import numpy as np
import pytest

import kinematics
from jaxmocap.reaching import (
    default_object_model,
    detect_object,
    eye_poses,
    eye_rig,
    locate_object,
    make_table_scene,
    read_object_model,
    render_stereo,
    solve_gaze,
    with_head,
    write_object_model,
)


_rig = eqx.filter_jit(eye_rig)
_poses = eqx.filter_jit(eye_poses)
_locate = eqx.filter_jit(locate_object)
_gaze1 = eqx.filter_jit(solve_gaze)


@pytest.fixture(scope="module")
def robot():
    return kinematics.armar3b()


def _cv_pixels(pose, X, f=(640 / 2) / np.tan(np.radians(30)), c=(319.5, 239.5)):
    R = pose[:3, :3].T
    t = -R @ pose[:3, 3]
    K = np.array([[f, 0, c[0]], [0, f, c[1]], [0, 0, 1.0]])
    uv = cv2.projectPoints(np.asarray(X, float).reshape(-1, 1, 3), cv2.Rodrigues(R)[0], t, K, np.zeros(5))[0]
    return uv.reshape(-1, 2)


def test_detection_and_triangulation_in_rendered_scenes(robot):
    model = default_object_model()
    rng = np.random.default_rng(1)
    for k in range(3):
        p = np.array([rng.uniform(0.0, 0.4), rng.uniform(0.45, 0.6), rng.uniform(1.0, 1.12)])
        scene = make_table_scene(p, seed=k)
        head = np.asarray(_gaze1(robot, jnp.zeros(24), jnp.asarray(p + rng.normal(0, 0.03, 3))).head)
        q = with_head(robot, jnp.zeros(24), jnp.asarray(head))
        ims = render_stereo(_rig(robot, q), scene, seed=k)
        est = _locate(robot, q, jnp.asarray(ims), model)
        assert bool(est.seen) and not bool(est.occluded)
        poses = np.asarray(_poses(robot, q))
        for e in range(2):
            uv = _cv_pixels(poses[e], p)[0]
            assert np.linalg.norm(np.asarray(est.detections.centroid[e]) - uv) < 1.0
            r_px = 554.256 * 0.035 / np.linalg.norm(p - poses[e, :3, 3])
            assert abs(float(est.detections.area[e]) / (np.pi * r_px**2) - 1.0) < 0.1
        assert np.linalg.norm(np.asarray(est.position) - p) < 0.005


def test_object_never_seen(robot):
    scene = make_table_scene(None, seed=3)
    q = with_head(robot, jnp.zeros(24), jnp.asarray([-0.35, 0, 0, -0.35, 0.35, 0, 0]))
    ims = render_stereo(_rig(robot, q), scene)
    fb = jnp.asarray([1.0, 2.0, 3.0])
    est = _locate(robot, q, jnp.asarray(ims), default_object_model(), None, fb)
    assert not bool(est.seen)
    np.testing.assert_array_equal(np.asarray(est.position), [1.0, 2.0, 3.0])
    det = detect_object(ims[0], default_object_model())
    assert not bool(det.seen) and np.all(np.isfinite(np.asarray(det.centroid)))
    with pytest.raises(ValueError, match="uint8"):
        detect_object(ims[0].astype(np.float32), default_object_model())
    with pytest.raises(ValueError, match="stereo pair"):
        locate_object(robot, q, ims[0], default_object_model())


def test_object_model_file_round_trip(tmp_path):
    m = default_object_model()
    path = write_object_model(m, tmp_path / "ball.json")
    back = read_object_model(path)
    np.testing.assert_array_equal(np.asarray(back.colour.lower), np.asarray(m.colour.lower))
    np.testing.assert_array_equal(np.asarray(back.colour.upper), np.asarray(m.colour.upper))
    assert float(back.radius) == float(m.radius) and back.name == m.name
    with pytest.raises(FileExistsError):
        write_object_model(m, path)
    with pytest.raises(FileNotFoundError, match="missing.json"):
        read_object_model(tmp_path / "missing.json")
    (tmp_path / "bad.json").write_text('{"hsv_lower": [0, 0, 0], "radius_m": 0.03}')
    with pytest.raises(ValueError, match="hsv_upper"):
        read_object_model(tmp_path / "bad.json")


def test_partly_occluded_ball_is_located_by_its_size(robot):
    # a box in front of the ball in the left eye only (found in the benchmark: 24 mm off when
    # triangulated from the biased centroid)
    obj = np.array([0.3306, 0.5566, 1.0006])
    scene = make_table_scene(obj, seed=50)
    head = _gaze1(robot, jnp.zeros(24), jnp.asarray(obj)).head
    q = with_head(robot, jnp.zeros(24), head)
    ims = render_stereo(_rig(robot, q), scene)
    est = _locate(robot, q, jnp.asarray(ims), default_object_model())
    assert bool(est.seen) and bool(est.occluded)
    a = np.asarray(est.detections.area)
    assert a[0] < 0.9 * a[1]
    assert np.linalg.norm(np.asarray(est.position) - obj) < 3e-3
