"""Eye camera poses of an active head, stereo extrinsics under vergence, triangulation in the base.

Deliverable Sec. 1.2 (and D2.1.4): the eyes of ARMAR-III move (neck pitch, roll, yaw, head tilt, a
common eye tilt and two independent eye pans), so the stereo calibration is not fixed: the pose of
each camera in the robot base frame follows from the head joints by forward kinematics,

    T_base_cam_e(q) = T_base_frame_e(q) @ T_frame_cam_e,      e in {left, right}          (1)

where ``T_base_frame_e`` is the model's OpenCV camera frame (``LeftWideCamera`` /
``RightWideCamera``, x right, y down, z forward) and ``T_frame_cam_e`` the fixed camera-to-eye
calibration (identity for an ideal mounting). The stereo extrinsics in OpenCV's convention
``x_right = R x_left + T`` are

    R(q) = R_r^T R_l,   T(q) = R_r^T (c_l - c_r)                                               (2)

with ``R_e`` the base-from-camera rotations and ``c_e`` the optical centres; both change with
vergence (the eye pans), so the rig is rebuilt for every joint state. Triangulation uses the
cameras posed in the base frame (world = ``Platform``), so points come out in the base frame for
any head state, and everything is differentiable with respect to the joints.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import equinox as eqx
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Float

from kinematics import Armar3b

from ..cameras import (
    Camera,
    StereoRig,
    triangulate,
    triangulate_midpoint,
    triangulate_refined,
)


TRIANGULATION_METHODS = ("dlt", "midpoint", "refined")


class EyeCalibration(eqx.Module):
    """Intrinsics and the fixed camera-to-eye transforms of the two eye cameras (data, not code).

    Index 0 is the left eye, 1 the right eye.
    """

    intrinsics: Float[Array, "2 4"]
    """``(fx, fy, cx, cy)`` per camera, pixels."""
    distortion: Float[Array, "2 D"]
    """OpenCV distortion coefficients per camera (D in {0, 4, 5, 8})."""
    frame_from_camera: Float[Array, "2 4 4"]
    """``T_frame_cam`` of Eq. 1: camera pose in the model's camera frame (identity: ideal)."""
    width: int = eqx.field(static=True, default=640)
    height: int = eqx.field(static=True, default=480)

    def __check_init__(self):
        if jnp.shape(self.intrinsics) != (2, 4):
            raise ValueError(f"EyeCalibration.intrinsics must be (2, 4); got {jnp.shape(self.intrinsics)}")
        if jnp.ndim(self.distortion) != 2 or jnp.shape(self.distortion)[0] != 2:
            raise ValueError(f"EyeCalibration.distortion must be (2, D); got {jnp.shape(self.distortion)}")
        if jnp.shape(self.frame_from_camera) != (2, 4, 4):
            raise ValueError(
                f"EyeCalibration.frame_from_camera must be (2, 4, 4); got {jnp.shape(self.frame_from_camera)}"
            )


def eye_calibration(
    *,
    width: int = 640,
    height: int = 480,
    horizontal_fov: float = math.radians(60.0),
    frame_from_camera: Float[ArrayLike, "2 4 4"] | None = None,
    distortion: Float[ArrayLike, "2 D"] | None = None,
    dtype=None,
) -> EyeCalibration:
    """The default calibration: the wide-angle cameras of :func:`jaxmocap.cameras.armar_head_rig`.

    Args:
        width: image width (pixels).
        height: image height (pixels).
        horizontal_fov: horizontal field of view (rad); ``fx = fy = (width / 2) / tan(fov / 2)``,
            principal point at the image centre ``((width - 1) / 2, (height - 1) / 2)``.
        frame_from_camera: fixed camera-to-eye transforms (default identity).
        distortion: distortion coefficients per camera (default none).
        dtype: float dtype (default the JAX default float).

    Returns:
        The :class:`EyeCalibration`.
    """
    if not 0.0 < horizontal_fov < math.pi:
        raise ValueError(f"horizontal_fov must be in (0, pi) rad; got {horizontal_fov}")
    dtype = dtype or jnp.result_type(float)
    f = (width / 2.0) / math.tan(horizontal_fov / 2.0)
    intr = jnp.tile(jnp.array([f, f, (width - 1) / 2.0, (height - 1) / 2.0], dtype), (2, 1))
    dist = jnp.zeros((2, 0), dtype) if distortion is None else jnp.asarray(distortion, dtype)
    if frame_from_camera is None:
        tf = jnp.tile(jnp.eye(4, dtype=dtype), (2, 1, 1))
    else:
        tf = jnp.asarray(frame_from_camera, dtype)
        m = np.asarray(tf, np.float64)
        if m.shape != (2, 4, 4):
            raise ValueError(f"frame_from_camera must be (2, 4, 4); got {m.shape}")
        r = m[:, :3, :3]
        err = np.max(np.abs(np.einsum("kji,kjl->kil", r, r) - np.eye(3)))
        if not (err < 1e-6 and np.all(np.linalg.det(r) > 0)):
            raise ValueError(f"frame_from_camera rotations must be proper rotations (|R^T R - I| = {err:.3g})")
    return EyeCalibration(intr, dist, tf, width=int(width), height=int(height))


def check_configuration(robot: Armar3b, q: ArrayLike) -> Array:
    """``q`` as a float array of shape ``(robot.num_joints,)`` (ValueError naming the shape)."""
    q = jnp.asarray(q)
    if q.shape != (robot.num_joints,):
        raise ValueError(
            f"joint configuration must have shape ({robot.num_joints},) (joints {list(robot.tree.joint_names)}); "
            f"got {q.shape}"
        )
    if not jnp.issubdtype(q.dtype, jnp.floating):
        q = q.astype(robot.tree.origins.dtype)
    return q


def with_head(robot: Armar3b, q: Float[ArrayLike, " J"], head: Float[ArrayLike, " 7"]) -> Float[Array, " J"]:
    """``q`` with its 7 head joints (neck pitch, roll, yaw, head tilt, eye tilt, left and right
    eye pan, the order of ``robot.head``) replaced by ``head``."""
    q = check_configuration(robot, q)
    head = jnp.asarray(head, q.dtype)
    if head.shape != (len(robot.head),):
        raise ValueError(f"head joints must have shape ({len(robot.head)},); got {head.shape}")
    return q.at[jnp.asarray(robot.head)].set(head)


def _path_pose(tree, q: Array, frame: str) -> Array:
    """World pose of one frame by composing the transforms along its path only.

    The same product as :func:`kinematics.frame_poses` (``T_parent @ origin @ motion(q)``) for one
    configuration, written as a chain of 4x4 products: a much smaller program than the general
    batched tree FK, which matters inside the gaze solver's Jacobians (compile time and speed).
    """
    dtype = q.dtype
    T = jnp.eye(4, dtype=dtype)
    origins = tree.origins.astype(dtype)
    axes = tree.axes.astype(dtype)
    for i in tree.ancestors(frame):
        T = T @ origins[i]
        j = tree.frame_joints[i]
        kind = tree.joint_types[i]
        if j < 0 or kind == "fixed":
            continue
        a = axes[i]
        if kind == "prismatic":
            M = jnp.eye(4, dtype=dtype).at[:3, 3].set(a * q[j])
        else:
            c, s = jnp.cos(q[j]), jnp.sin(q[j])
            z = jnp.zeros_like(a[0])
            K = jnp.stack([jnp.stack([z, -a[2], a[1]]), jnp.stack([a[2], z, -a[0]]), jnp.stack([-a[1], a[0], z])])
            R = c * jnp.eye(3, dtype=dtype) + s * K + (1.0 - c) * jnp.outer(a, a)
            M = jnp.eye(4, dtype=dtype).at[:3, :3].set(R)
        T = T @ M
    return T


def eye_poses(
    robot: Armar3b, q: Float[ArrayLike, " J"], calibration: EyeCalibration | None = None
) -> Float[Array, "2 4 4"]:
    """Eq. 1: base-from-camera poses ``T_base_cam`` of the left and right eye cameras.

    Args:
        robot: the robot (:func:`kinematics.armar3b`).
        q: full joint configuration (the head joints matter, and the torso under them).
        calibration: camera-to-eye calibration (default :func:`eye_calibration`).

    Returns:
        (2, 4, 4): left, right; OpenCV camera axes, metres, in the robot base frame.
    """
    q = check_configuration(robot, q)
    cal = calibration if calibration is not None else eye_calibration(dtype=q.dtype)
    frames = jnp.stack([_path_pose(robot.tree, q, f) for f in robot.camera_frames])
    return frames @ cal.frame_from_camera.astype(frames.dtype)


def _camera_from_pose(pose: Array, intrinsics: Array, distortion: Array, width: int, height: int) -> Camera:
    R_wc = pose[:3, :3]
    c = pose[:3, 3]
    Rt = R_wc.T
    return Camera(intrinsics, distortion, width=width, height=height, R_cam_from_world=Rt,
                  t_cam_from_world=-Rt @ c)  # fmt: skip


def eye_rig(robot: Armar3b, q: Float[ArrayLike, " J"], calibration: EyeCalibration | None = None) -> StereoRig:
    """The stereo rig of the eyes at joint state ``q``, both cameras posed in the base frame.

    Points triangulated with it (:func:`jaxmocap.cameras.triangulate`) are in the base frame; its
    :func:`jaxmocap.cameras.stereo_extrinsics` are Eq. 2.
    """
    q = check_configuration(robot, q)
    cal = calibration if calibration is not None else eye_calibration(dtype=q.dtype)
    poses = eye_poses(robot, q, cal)
    intr = cal.intrinsics.astype(poses.dtype)
    dist = cal.distortion.astype(poses.dtype)
    left = _camera_from_pose(poses[0], intr[0], dist[0], cal.width, cal.height)
    right = _camera_from_pose(poses[1], intr[1], dist[1], cal.width, cal.height)
    return StereoRig(left=left, right=right)


class StereoExtrinsics(NamedTuple):
    """OpenCV stereo extrinsics of the eyes at one joint state (Eq. 2)."""

    R: Float[Array, "3 3"]
    """Rotation left -> right: ``x_right = R x_left + T``."""
    T: Float[Array, "3"]
    """Translation left -> right (m)."""
    baseline: Float[Array, ""]
    """Distance between the optical centres (m)."""
    vergence: Float[Array, ""]
    """Angle between the two optical axes (rad)."""


def eye_extrinsics(
    robot: Armar3b, q: Float[ArrayLike, " J"], calibration: EyeCalibration | None = None
) -> StereoExtrinsics:
    """Eq. 2: the stereo extrinsics ``(R, T)`` of the eyes, the baseline and the vergence angle."""
    poses = eye_poses(robot, q, calibration)
    Rl, Rr = poses[0, :3, :3], poses[1, :3, :3]
    cl, cr = poses[0, :3, 3], poses[1, :3, 3]
    R = Rr.T @ Rl
    T = Rr.T @ (cl - cr)
    d = cr - cl
    base = jnp.sqrt(jnp.sum(d * d))
    cosv = jnp.clip(jnp.sum(Rl[:, 2] * Rr[:, 2]), -1.0, 1.0)
    # angle via atan2 of |cross| and dot: finite gradient at zero vergence
    cross = jnp.cross(Rl[:, 2], Rr[:, 2])
    sinv = jnp.sqrt(jnp.sum(cross * cross) + 1e-300)
    return StereoExtrinsics(R=R, T=T, baseline=base, vergence=jnp.arctan2(sinv, cosv))


def triangulate_in_base(
    robot: Armar3b,
    q: Float[ArrayLike, " J"],
    pixels_left: Float[ArrayLike, "*batch 2"],
    pixels_right: Float[ArrayLike, "*batch 2"],
    calibration: EyeCalibration | None = None,
    *,
    method: str = "dlt",
) -> Float[Array, "*batch 3"]:
    """Triangulate matching eye-image pixels into the robot base frame at joint state ``q``.

    Args:
        robot: the robot.
        q: full joint configuration at the time the images were taken.
        pixels_left: observed (distorted) pixels in the left eye image.
        pixels_right: matching pixels in the right eye image.
        calibration: eye calibration.
        method: ``"dlt"`` (linear, :func:`jaxmocap.cameras.triangulate`), ``"midpoint"`` or
            ``"refined"`` (minimum reprojection error).

    Returns:
        Points in the base frame (m); jittable, vmappable and differentiable in ``q`` and pixels.
    """
    if method not in TRIANGULATION_METHODS:
        raise ValueError(f"method must be one of {TRIANGULATION_METHODS}; got {method!r}")
    rig = eye_rig(robot, q, calibration)
    fn = {"dlt": triangulate, "midpoint": triangulate_midpoint, "refined": triangulate_refined}[method]
    return fn(rig, pixels_left, pixels_right)
