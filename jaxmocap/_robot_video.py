"""Playback of a robot joint trajectory as a 3-D stick rendering of its kinematic tree (OpenCV).

Every frame of the tree is a point, every parent-child link a line; a fixed perspective view looks
at the robot from its front right and slightly above (the robot's base frame has z up). Points such
as TCP targets or an object can be drawn with it.
"""

from __future__ import annotations

import os
import pathlib

import numpy as np


def _view(centre: np.ndarray, distance: float, azimuth: float, elevation: float):
    """Rotation (world -> camera, OpenCV axes) and camera centre of an orbit view around centre."""
    ca, sa, ce, se = np.cos(azimuth), np.sin(azimuth), np.cos(elevation), np.sin(elevation)
    forward = -np.array([ca * ce, sa * ce, se])  # from the camera towards the centre
    right = np.cross(forward, [0.0, 0.0, 1.0])
    right /= np.linalg.norm(right)
    down = np.cross(forward, right)
    rot = np.stack([right, down, forward])
    return rot, centre - distance * forward


def stick_frames(tree, qs: np.ndarray, *, size: tuple[int, int] = (480, 480), points=None,
                 azimuth: float = np.radians(65.0), elevation: float = np.radians(15.0),
                 labels: list[str] | None = None) -> list[np.ndarray]:  # fmt: skip
    """Images (RGB uint8) of the tree at each configuration of ``qs`` (T, J).

    Args:
        tree: a :class:`kinematics.KinematicTree`.
        qs: joint trajectory, one row per frame.
        size: image (width, height).
        points: optional (T, K, 3) points in the base frame (targets, objects), drawn as discs.
        labels: optional text per frame (e.g. "t = 1.2 s").
    """
    import cv2

    import kinematics as kin

    qs = np.asarray(qs, dtype=np.float64)
    if qs.ndim != 2 or qs.shape[1] != tree.num_joints:
        raise ValueError(f"joint trajectory must be (T, {tree.num_joints}) for {tree.name}, got {qs.shape}")
    if not np.all(np.isfinite(qs)):
        raise ValueError("joint trajectory contains NaN or inf")
    pos = np.asarray(kin.forward_kinematics(tree, qs))[..., :3, 3]  # (T, L, 3)
    allp = pos.reshape(-1, 3)
    lo, hi = allp.min(0), allp.max(0)
    centre = 0.5 * (lo + hi)
    extent = max(float(np.max(hi - lo)), 0.3)
    w, h = size
    distance = 2.2 * extent
    f = 0.8 * min(w, h) * distance / extent  # the robot's extent spans ~80 % of the image
    rot, cam = _view(centre, distance, azimuth, elevation)

    def project(p):
        c = (p - cam) @ rot.T
        z = np.maximum(c[..., 2], 1e-3)
        return np.stack([w / 2 + f * c[..., 0] / z, h / 2 + f * c[..., 1] / z], -1)

    images = []
    parents = tree.parents
    for t in range(qs.shape[0]):
        img = np.full((h, w, 3), 255, np.uint8)
        # ground grid at the lowest point, for depth
        z0 = lo[2]
        for k in np.linspace(-1.0, 1.0, 9):
            for a, b in (((k, -1.0), (k, 1.0)), ((-1.0, k), (1.0, k))):
                p = np.array([[centre[0] + a[0] * extent, centre[1] + a[1] * extent, z0],
                              [centre[0] + b[0] * extent, centre[1] + b[1] * extent, z0]])  # fmt: skip
                uv = project(p)
                cv2.line(img, tuple(np.round(uv[0]).astype(int)), tuple(np.round(uv[1]).astype(int)),
                         (225, 225, 225), 1, cv2.LINE_AA)  # fmt: skip
        uv = project(pos[t])
        for i, par in enumerate(parents):
            if par < 0 or np.linalg.norm(pos[t, i] - pos[t, par]) < 1e-6:
                continue
            cv2.line(img, tuple(np.round(uv[par]).astype(int)), tuple(np.round(uv[i]).astype(int)),
                     (40, 70, 160), 3, cv2.LINE_AA)  # fmt: skip
        for p in uv:
            cv2.circle(img, tuple(np.round(p).astype(int)), 3, (20, 20, 20), -1, cv2.LINE_AA)
        if points is not None:
            for p in project(np.asarray(points[t], np.float64).reshape(-1, 3)):
                cv2.circle(img, tuple(np.round(p).astype(int)), 7, (220, 60, 40), 2, cv2.LINE_AA)
        if labels is not None:
            cv2.putText(img, labels[t], (10, 22), cv2.FONT_HERSHEY_SIMPLEX, 0.6, (0, 0, 0), 1, cv2.LINE_AA)
        images.append(img)
    return images


def write_robot_video(path: str | os.PathLike, tree, qs: np.ndarray, fps: float, *, points=None,
                      size: tuple[int, int] = (480, 480)) -> pathlib.Path:  # fmt: skip
    """Write the stick rendering of a joint trajectory as an mp4 (see :func:`stick_frames`)."""
    from ._plots import write_overlay_video

    qs = np.asarray(qs)
    labels = [f"{tree.name}  t = {k / fps:5.2f} s" for k in range(qs.shape[0])]
    return write_overlay_video(path, stick_frames(tree, qs, size=size, points=points, labels=labels), fps)
