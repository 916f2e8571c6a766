"""Figures and videos: model overlays (paper A Fig. 12), angle trajectories (Figs. 10-11), error
curves (Figs. 2, 3, 5, 8) and robot playback. Matplotlib with the Agg backend, OpenCV for video."""

from __future__ import annotations

import os
import pathlib

import cv2
import numpy as np

from .cameras import project


def _mpl():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


_ARM_COLOURS = ((255, 255, 255), (255, 255, 255))


def _pixels(camera, points) -> np.ndarray:
    """Rounded integer pixels of world points (one projection call for the whole array)."""
    uv = np.asarray(project(camera, np.asarray(points, np.float64)).pixels)
    return np.round(uv).astype(int)


def _draw_overlay(image: np.ndarray, pts: np.ndarray, measured: np.ndarray | None, measured_ok: np.ndarray | None,
                  truth: np.ndarray | None) -> np.ndarray:  # fmt: skip
    img = np.ascontiguousarray(image.copy())
    for chain in ((1, 2, 3), (4, 5, 6)):
        for a, b in zip(chain[:-1], chain[1:]):
            cv2.line(img, tuple(pts[a]), tuple(pts[b]), (255, 255, 255), 3, cv2.LINE_AA)
    cv2.line(img, tuple(pts[1]), tuple(pts[4]), (255, 255, 255), 2, cv2.LINE_AA)
    for p in pts:
        cv2.circle(img, tuple(p), 5, (0, 0, 0), -1, cv2.LINE_AA)
    if truth is not None:
        for p in truth:
            cv2.drawMarker(img, tuple(p), (0, 220, 0), cv2.MARKER_CROSS, 10, 2)
    if measured is not None:
        ok = np.ones(len(measured), bool) if measured_ok is None else np.asarray(measured_ok)
        for p, good in zip(measured, ok):
            if good:
                cv2.circle(img, tuple(p), 4, (255, 0, 0), -1, cv2.LINE_AA)
    return img


def overlay_frame(image: np.ndarray, camera, joints: np.ndarray, measured: np.ndarray | None = None,
                  measured_ok: np.ndarray | None = None, truth: np.ndarray | None = None) -> np.ndarray:  # fmt: skip
    """Draw the estimated model (white lines, black joint dots) onto an RGB image; red dots mark
    the measured head/hands (as in Fig. 12), green crosses the ground truth when given."""
    return _draw_overlay(image, _pixels(camera, joints), None if measured is None else _pixels(camera, measured),
                         measured_ok, None if truth is None else _pixels(camera, truth))  # fmt: skip


def overlay_frames(images, camera, joints: np.ndarray, measured: np.ndarray | None = None,
                   measured_ok: np.ndarray | None = None, truth: np.ndarray | None = None) -> list[np.ndarray]:  # fmt: skip
    """:func:`overlay_frame` for a sequence (``joints`` ``(T, 7, 3)``, ``measured`` ``(T, m, 3)``,
    ``measured_ok`` ``(T, m)``, ``truth`` ``(T, 7, 3)``); the points of all frames are projected
    in one call (per frame, the projection's dispatch cost more than the drawing)."""
    pts = _pixels(camera, joints)
    meas = None if measured is None else _pixels(camera, measured)
    tru = None if truth is None else _pixels(camera, truth)
    return [_draw_overlay(img, pts[k], None if meas is None else meas[k],
                          None if measured_ok is None else measured_ok[k], None if tru is None else tru[k])
            for k, img in enumerate(images)]  # fmt: skip


def write_overlay_video(path: str | os.PathLike, frames, fps: float) -> pathlib.Path:
    """Write RGB frames (an iterable of (H, W, 3) uint8) to an mp4 file."""
    path = pathlib.Path(path)
    writer = None
    try:
        for f in frames:
            if writer is None:
                h, w = f.shape[:2]
                writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"mp4v"), float(fps), (w, h))
                if not writer.isOpened():
                    raise ValueError(f"{path}: OpenCV could not open an mp4 writer")
            writer.write(cv2.cvtColor(f, cv2.COLOR_RGB2BGR))
    finally:
        if writer is not None:
            writer.release()
    return path


def contact_sheet(path: str | os.PathLike, frames: list[np.ndarray], labels: list[str], cols: int = 4) -> pathlib.Path:
    """A grid of frames (row-wise, as Fig. 12), each labelled, saved as PNG."""
    plt = _mpl()
    rows = int(np.ceil(len(frames) / cols))
    fig, axes = plt.subplots(rows, cols, figsize=(3.2 * cols, 2.5 * rows), squeeze=False)
    for ax in axes.ravel():
        ax.axis("off")
    for ax, f, lab in zip(axes.ravel(), frames, labels):
        ax.imshow(f)
        ax.set_title(lab, fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return pathlib.Path(path)


def plot_arm_angles(path, fps: float, angles: np.ndarray, truth: np.ndarray | None = None,
                    other: np.ndarray | None = None, other_fps: float | None = None,
                    other_label: str = "15 Hz", label: str = "tracked") -> pathlib.Path:  # fmt: skip
    """theta1..theta4 of both arms over time (paper A Figs. 10-11); solid: ``angles``, dashed:
    ``other`` (e.g. every second frame), dotted black: ground truth."""
    plt = _mpl()
    t = np.arange(len(angles)) / fps
    fig, axes = plt.subplots(2, 4, figsize=(14, 5.5), sharex=True)
    for arm, name in enumerate(("left arm", "right arm")):
        for j in range(4):
            ax = axes[arm, j]
            ax.plot(t, angles[:, arm, j], "-", color="C0", label=label)
            if other is not None:
                to = np.arange(len(other)) / (other_fps or fps)
                ax.plot(to, other[:, arm, j], "--", color="C1", label=other_label)
            if truth is not None:
                ax.plot(t, truth[:, arm, j], ":", color="k", label="ground truth")
            ax.set_title(f"{name}: theta{j + 1}")
            ax.set_ylabel("rad")
            if arm == 1:
                ax.set_xlabel("time [s]")
    axes[0, 0].legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return pathlib.Path(path)


def plot_error_curves(path, curves: dict[str, tuple[np.ndarray, np.ndarray]], title: str = "") -> pathlib.Path:
    """Distance error [mm] and edge error per frame (paper A Figs. 2, 3, 5, 8): each entry
    name -> (distance_mm [T], edge [T]); the first is drawn solid, the others dashed."""
    plt = _mpl()
    fig, axes = plt.subplots(1, 2, figsize=(11, 3.6))
    for k, (name, (dist, edge)) in enumerate(curves.items()):
        style = "-" if k == 0 else "--"
        axes[0].plot(dist, style, label=name)
        axes[1].plot(edge, style, label=name)
    axes[0].set_xlabel("frame")
    axes[0].set_ylabel("Euclidean distance error [mm]")
    axes[1].set_xlabel("frame")
    axes[1].set_ylabel("edge error")
    axes[0].legend(fontsize=8)
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return pathlib.Path(path)


def plot_retarget_joints(path, result, joints, title: str = "") -> pathlib.Path:
    """Paper B Fig. 5 analogue: joint angles (indices ``joints`` into ``result.joint_names``), the
    human reference mapped into the robot's joint space (dotted, may leave the limits) against
    the robot's (solid, within them)."""
    plt = _mpl()
    joints = list(joints)
    t = np.asarray(result.timestamps) - float(result.timestamps[0])
    cols = min(4, len(joints))
    rows = int(np.ceil(len(joints) / cols))
    fig, axes = plt.subplots(rows, cols, figsize=(3.4 * cols, 2.6 * rows), squeeze=False, sharex=True)
    for k, j in enumerate(joints):
        ax = axes[k // cols, k % cols]
        ax.plot(t, np.degrees(result.reference[:, j]), "k:", label="human (MMM, mapped)")
        ax.plot(t, np.degrees(result.q[:, j]), "C0-", label="robot")
        ax.set_title(result.joint_names[j], fontsize=9)
        ax.set_ylabel("deg")
    for k in range(len(joints), rows * cols):
        axes[k // cols, k % cols].axis("off")
    axes[0, 0].legend(fontsize=7)
    for ax in axes[-1]:
        ax.set_xlabel("time [s]")
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return pathlib.Path(path)


def plot_retarget_errors(path, result) -> pathlib.Path:
    """Paper B Fig. 6 analogue: TCP position error and mean joint-angle error per frame and arm."""
    plt = _mpl()
    t = np.asarray(result.timestamps) - float(result.timestamps[0])
    fig, axes = plt.subplots(1, 2, figsize=(11, 3.4))
    for a, name in enumerate(result.arm_names):
        axes[0].plot(t, 1000 * result.tcp_error[:, a], label=name)
        axes[1].plot(t, np.degrees(result.joint_error[:, a]), label=name)
        bad = ~np.asarray(result.reachable[:, a])
        if bad.any():
            axes[0].plot(t[bad], 1000 * result.tcp_error[bad, a], "x", color="r", ms=4)
    axes[0].set_ylabel("TCP error [mm]")
    axes[1].set_ylabel("mean joint error [deg]")
    for ax in axes:
        ax.set_xlabel("time [s]")
        ax.legend(fontsize=8)
    axes[0].set_title(f"{result.method}: TCP vs designated target (x: unreachable)", fontsize=9)
    axes[1].set_title("robot joints vs the human's (clipped to the limits)", fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return pathlib.Path(path)
