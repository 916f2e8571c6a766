"""Model overlays (paper A Fig. 12): marks land where OpenCV projects the points, and the
sequence version draws exactly what the per-frame one does."""

import cv2
import numpy as np

from jaxmocap import _plots
from jaxmocap import cameras as jc


def _camera():
    K = np.array([[520.0, 0.0, 160.0], [0.0, 515.0, 120.0], [0.0, 0.0, 1.0]])
    D = np.array([-0.2, 0.05, 1e-3, -5e-4])
    rvec = np.array([0.05, -0.1, 0.02])
    tvec = np.array([0.02, -0.01, 0.1])
    cam = jc.Camera(K, D, width=320, height=240, R_cam_from_world=cv2.Rodrigues(rvec)[0], t_cam_from_world=tvec)
    return cam, K, D, rvec, tvec


def _joints(rng, t):
    """(t, 7, 3) points in front of the camera, spread over the image."""
    base = np.array([[0.0, -0.3, 2.0], [0.2, -0.1, 2.0], [0.3, 0.1, 2.1], [0.35, 0.3, 1.9],
                     [-0.2, -0.1, 2.0], [-0.3, 0.1, 2.1], [-0.35, 0.3, 1.9]])  # fmt: skip
    return base + rng.normal(scale=0.02, size=(t, 7, 3))


def test_overlay_joint_dots_at_opencv_projection():
    cam, K, D, rvec, tvec = _camera()
    joints = _joints(np.random.default_rng(0), 1)[0]
    img = _plots.overlay_frame(np.full((240, 320, 3), 128, np.uint8), cam, joints)
    uv = cv2.projectPoints(joints.reshape(-1, 1, 3), rvec, tvec, K, D)[0][:, 0]
    for u, v in np.round(uv).astype(int):
        assert tuple(img[v, u]) == (0, 0, 0), (u, v)  # the centre of the black joint dot


def test_overlay_frames_equals_overlay_frame_per_frame():
    cam = _camera()[0]
    rng = np.random.default_rng(1)
    t = 4
    joints, truth = _joints(rng, t), _joints(rng, t)
    measured = joints[:, [0, 3, 6]] + rng.normal(scale=0.01, size=(t, 3, 3))
    ok = rng.random((t, 3)) > 0.3
    images = [rng.integers(0, 255, (240, 320, 3), dtype=np.uint8) for _ in range(t)]
    many = _plots.overlay_frames(iter(images), cam, joints, measured, ok, truth)
    assert len(many) == t
    for k in range(t):
        one = _plots.overlay_frame(images[k], cam, joints[k], measured[k], ok[k], truth[k])
        np.testing.assert_array_equal(many[k], one)
        assert not np.array_equal(many[k], images[k])  # something was drawn; the input is untouched
    assert all(a is not b for a, b in zip(many, images))
