"""Pictures of the reaching stage: a 3-D stick rendering of the robot (OpenCV) and summary plots.

The stick figure draws every link of the kinematic tree (parent frame origin to child frame
origin) as seen by a virtual camera in front of the robot, the gaze rays of both eyes, the table,
the object (true: filled circle, estimate: cross) and the hand's fingers, which bend with the hand
closure (a drawing of the power grasp: the shipped model has no finger links).
"""

from __future__ import annotations

import cv2
import numpy as np

from ._scene import Ball, Box, TableScene


def look_at(eye: np.ndarray, target: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """World-to-camera ``(R, t)`` of an OpenCV camera at ``eye`` looking at ``target`` (z up)."""
    eye, target = np.asarray(eye, float), np.asarray(target, float)
    z = target - eye
    z /= np.linalg.norm(z)
    x = np.cross(z, [0.0, 0.0, 1.0])
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    R = np.stack([x, y, z])
    return R, -R @ eye


class StickCamera:
    """A virtual pinhole camera for the stick rendering."""

    def __init__(self, width=480, height=480, eye=(1.7, 1.9, 2.0), target=(0.05, 0.35, 1.15), fov_deg=40.0):
        self.width, self.height = int(width), int(height)
        self.R, self.t = look_at(np.asarray(eye), np.asarray(target))
        self.f = (width / 2.0) / np.tan(np.radians(fov_deg) / 2.0)
        self.c = np.array([(width - 1) / 2.0, (height - 1) / 2.0])

    def project(self, p: np.ndarray) -> np.ndarray:
        x = np.asarray(p, float) @ self.R.T + self.t
        z = np.maximum(x[..., 2:], 1e-3)
        return self.f * x[..., :2] / z + self.c

    def depth(self, p: np.ndarray) -> np.ndarray:
        return (np.asarray(p, float) @ self.R.T + self.t)[..., 2]


def _pt(uv):
    return (int(round(uv[0] * 16)), int(round(uv[1] * 16)))


def _line(img, cam, a, b, colour, thickness=2):
    cv2.line(img, _pt(cam.project(a)), _pt(cam.project(b)), colour, thickness, cv2.LINE_AA, shift=4)


def _box_edges(box: Box):
    h = np.asarray(box.size) / 2.0
    c = np.asarray(box.centre)
    corners = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)]) * h + c
    edges = [(i, j) for i in range(8) for j in range(i + 1, 8) if bin(i ^ j).count("1") == 1]
    return corners, edges


def _rot(v, axis, angle):
    axis = axis / np.linalg.norm(axis)
    return v * np.cos(angle) + np.cross(axis, v) * np.sin(angle) + axis * np.dot(axis, v) * (1 - np.cos(angle))


def draw_robot(
    cam: StickCamera,
    frames: np.ndarray,
    parents: tuple[int, ...],
    names: tuple[str, ...],
    *,
    scene: TableScene | None = None,
    estimate: np.ndarray | None = None,
    fixation: np.ndarray | None = None,
    closure: float = 0.0,
    side: str = "right",
    text: str = "",
) -> np.ndarray:
    """One stick-figure frame (BGR ``uint8``).

    Args:
        cam: the virtual camera.
        frames: (L, 4, 4) world poses of all frames of the tree.
        parents: parent index per frame.
        names: frame names.
        scene: the table scene (table, clutter, true object).
        estimate: estimated object centre (drawn as a cross).
        fixation: the point the eyes fixate (gaze rays end there).
        closure: hand closure 0..1.
        side: the reaching arm.
        text: caption.
    """
    img = np.full((cam.height, cam.width, 3), 250, np.uint8)
    # floor grid
    for k in np.linspace(-1.0, 1.5, 11):
        _line(img, cam, np.array([k, -0.5, 0.0]), np.array([k, 1.5, 0.0]), (225, 225, 225), 1)
    for k in np.linspace(-0.5, 1.5, 9):
        _line(img, cam, np.array([-1.0, k, 0.0]), np.array([1.5, k, 0.0]), (225, 225, 225), 1)
    if scene is not None:
        items = [scene.table, *scene.clutter]
        for it in items:
            if isinstance(it, Box):
                corners, edges = _box_edges(it)
                col = tuple(int(c) for c in it.rgb[::-1])
                col = (150, 150, 150) if it is scene.table else col
                for i, j in edges:
                    _line(img, cam, corners[i], corners[j], col, 1)
            elif isinstance(it, Ball):
                uv = cam.project(it.centre)
                r = cam.f * it.radius / max(cam.depth(it.centre), 1e-3)
                cv2.circle(img, _pt(uv), int(r * 16), tuple(int(c) for c in it.rgb[::-1]), 1, cv2.LINE_AA, shift=4)
        if scene.target is not None:
            uv = cam.project(scene.target.centre)
            r = cam.f * scene.target.radius / max(cam.depth(scene.target.centre), 1e-3)
            cv2.circle(img, _pt(uv), int(r * 16), tuple(int(c) for c in scene.target.rgb[::-1]), -1, cv2.LINE_AA,
                       shift=4)  # fmt: skip
    pos = frames[:, :3, 3]
    for i, p in enumerate(parents):
        if p < 0 or np.linalg.norm(pos[i] - pos[p]) < 1e-3:
            continue
        n = names[i]
        col = (90, 90, 90)
        if n.endswith("_L") or "Left" in n:
            col = (200, 120, 40)
        elif n.endswith("_R") or "Right" in n:
            col = (40, 120, 220)
        _line(img, cam, pos[p], pos[i], col, 3)
    for n in names:
        if n in ("LeftWideCamera", "RightWideCamera"):
            p = pos[names.index(n)]
            cv2.circle(img, _pt(cam.project(p)), 4 * 16, (0, 0, 0), -1, cv2.LINE_AA, shift=4)
            if fixation is not None:
                _line(img, cam, p, np.asarray(fixation), (60, 170, 60), 1)
    if estimate is not None:
        uv = cam.project(np.asarray(estimate))
        for d in ((-6, -6, 6, 6), (-6, 6, 6, -6)):
            cv2.line(img, _pt(uv + d[:2]), _pt(uv + d[2:]), (0, 0, 0), 2, cv2.LINE_AA, shift=4)
    s = "R" if side == "right" else "L"
    if f"TCP_{s}" in names and f"Hand_{s}_Base" in names and f"GCP_{s}" in names:
        tcp = pos[names.index(f"TCP_{s}")]
        base = pos[names.index(f"Hand_{s}_Base")]
        gcp = pos[names.index(f"GCP_{s}")]
        a = tcp - base
        a /= max(np.linalg.norm(a), 1e-9)
        nrm = (gcp - base) - np.dot(gcp - base, a) * a
        nrm /= max(np.linalg.norm(nrm), 1e-9)
        axis = np.cross(a, nrm)
        for k, off in enumerate((-0.03, -0.01, 0.01, 0.03)):
            p0 = tcp - 0.05 * a + off * axis
            d1 = _rot(a, axis, -1.3 * closure)
            p1 = p0 + 0.045 * d1
            p2 = p1 + 0.035 * _rot(d1, axis, -1.2 * closure)
            _line(img, cam, p0, p1, (30, 30, 160), 2)
            _line(img, cam, p1, p2, (30, 30, 160), 2)
        t0 = base + 0.03 * a + 0.02 * nrm
        t1 = t0 + 0.05 * _rot(nrm, axis, 0.3 + 0.6 * closure)
        _line(img, cam, t0, t1, (30, 30, 160), 2)
    if text:
        cv2.putText(img, text, (8, 20), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (0, 0, 0), 1, cv2.LINE_AA)
    return img


def compose_frame(stick: np.ndarray, eye_rgb: np.ndarray | None, detection=None) -> np.ndarray:
    """Stick figure (BGR) with the left-eye view (RGB) and its detection beside it."""
    h = stick.shape[0]
    if eye_rgb is None:
        side = np.full((h, 320, 3), 255, np.uint8)
    else:
        eye = cv2.cvtColor(np.ascontiguousarray(eye_rgb), cv2.COLOR_RGB2BGR)
        sx = 320.0 / eye.shape[1]
        small = cv2.resize(eye, (320, int(round(eye.shape[0] * sx))), interpolation=cv2.INTER_AREA)
        cx, cy = (small.shape[1] - 1) / 2.0, (small.shape[0] - 1) / 2.0
        cv2.drawMarker(small, (int(cx), int(cy)), (255, 255, 255), cv2.MARKER_CROSS, 12, 1)
        if detection is not None:
            u, v = detection
            cv2.circle(small, (int(round(u * sx)), int(round(v * sx))), 6, (0, 255, 0), 1, cv2.LINE_AA)
        side = np.full((h, 320, 3), 255, np.uint8)
        side[: small.shape[0]] = small[: h]
        cv2.putText(side, "left eye", (6, small.shape[0] + 18), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (0, 0, 0), 1)
    return np.concatenate([stick, side], axis=1)


def write_video(path, frames: list[np.ndarray], fps: float) -> None:
    """Write BGR frames as an mp4 (OpenCV ``mp4v``)."""
    if not frames:
        raise ValueError("no frames to write")
    h, w = frames[0].shape[:2]
    vw = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"mp4v"), float(fps), (w, h))
    if not vw.isOpened():
        raise OSError(f"OpenCV cannot write an mp4 video to {path}")
    try:
        for f in frames:
            vw.write(np.ascontiguousarray(f))
    finally:
        vw.release()


def plot_reach(path, record: dict) -> None:
    """Summary figure: TCP path (DMP vs executed), head joints, perception errors, hand closure."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(2, 2, figsize=(11, 7.5))
    t = record["t"]
    for k, lab in enumerate("xyz"):
        ax[0, 0].plot(t, record["tcp"][:, k], label=f"TCP {lab}")
        ax[0, 0].plot(t, record["dmp_path"][:, k], "--", color=f"C{k}", alpha=0.7)
        if record.get("object") is not None:
            ax[0, 0].axhline(record["object"][k], color=f"C{k}", lw=0.6, ls=":")
    ax[0, 0].set(title="grasp centre (solid: executed, dashed: DMP, dotted: object)", xlabel="t [s]", ylabel="m")
    ax[0, 0].legend(fontsize=8)
    names = ("neck pitch", "neck roll", "neck yaw", "head tilt", "eye tilt", "eye L", "eye R")
    for k in range(7):
        ax[0, 1].plot(record["t_all"], np.degrees(record["head"][:, k]), label=names[k])
    ax[0, 1].set(title="head joints", xlabel="t [s]", ylabel="deg")
    ax[0, 1].legend(fontsize=7, ncol=2)
    ax[1, 0].plot(record["t_all"], record["estimate_error_mm"], label="object estimate error [mm]")
    ax[1, 0].plot(record["t_all"], record["gaze_error_px"], label="gaze error, mean of eyes [px]")
    ax[1, 0].set(title="active vision", xlabel="t [s]")
    vals = np.concatenate([np.ravel(record["estimate_error_mm"]), np.ravel(record["gaze_error_px"])])
    if np.any(np.isfinite(vals) & (vals > 0)):
        ax[1, 0].set_yscale("log")
    ax[1, 0].legend(fontsize=8)
    ax[1, 1].plot(t, record["closure"], label="hand closure")
    err = np.linalg.norm(record["tcp"] - record["dmp_goal"][None], axis=1)
    ax[1, 1].plot(t, err / max(err.max(), 1e-9), label="TCP distance to goal (normalised)")
    if np.isfinite(record["trigger_time"]):
        ax[1, 1].axvline(record["trigger_time"], color="k", ls="--", lw=0.8, label="grasp trigger")
    ax[1, 1].set(title="power grasp", xlabel="t [s]")
    ax[1, 1].legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)
