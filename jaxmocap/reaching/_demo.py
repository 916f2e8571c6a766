"""The reaching demonstration: a recorded human reach mapped to the robot's grasp centre.

UE-ADL "reaching forward" (Vicon Nexus CSV, 100 Hz, lab frame +z up, the subject facing +y with
+x to the subject's right, the axes of the robot base frame): the hand point is the centroid of
the four hand-cluster markers (``RHAN1..4``), the shoulder point that of the shoulder cluster
(``RSHO1..4``). The hand's displacement from the shoulder is mapped to the robot as MMM-style
scaling by arm length,

    y_robot(t) = y_start + (l_robot / l_human) ((h(t) - s(t)) - (h(t0) - s(t0)))

with ``l_human`` the subject's upper-limb length from the static trial (greater tubercle ->
epicondyle midpoint -> styloid midpoint -> knuckles, the landmarks of the calibrated anatomical
systems) and ``l_robot`` the robot arm's length; ``y_start`` is the robot's grasp centre at its
start posture. The reach itself is cut from the recording where the hand speed first exceeds and
last falls below 5 % of its peak around the main movement.
"""

from __future__ import annotations

import os
import pathlib

import numpy as np

from ..io import read_vicon_csv, resolve_name


def _cluster(rec, names: list[str], source: str) -> np.ndarray:
    idx = []
    for n in names:
        i = resolve_name(rec.names, n)
        if i is None:
            raise ValueError(f"{source}: marker {n!r} not found (markers: {list(rec.names)[:8]}...)")
        idx.append(i)
    pts = rec.positions[:, idx]
    if np.all(np.isnan(pts)):
        raise ValueError(f"{source}: markers {names} are empty")
    with np.errstate(all="ignore"):
        c = np.nanmean(pts, axis=1)
    good = np.all(np.isfinite(c), axis=1)
    if good.sum() < 10:
        raise ValueError(f"{source}: fewer than 10 frames with the markers {names}")
    t = np.arange(len(c))
    for k in range(3):  # fill short gaps linearly
        c[:, k] = np.interp(t, t[good], c[good, k])
    return c


def human_arm_length(static_path: str | os.PathLike, side: str = "right") -> float:
    """Upper-limb length (m) of a UE-ADL subject from the static trial's landmarks."""
    p = pathlib.Path(static_path)
    rec = read_vicon_csv(p)
    s = "R" if side == "right" else "L"

    def mean(names):
        return np.nanmean(np.stack([_cluster(rec, [n], str(p)) for n in names]), axis=0)

    gth = mean([f"{s}GTH"])
    elbow = mean([f"{s}LEP", f"{s}MEP"])
    wrist = mean([f"{s}SPR", f"{s}SPU"])
    knuckles = mean([f"{s}FB"])
    length = (np.linalg.norm(elbow - gth, axis=1) + np.linalg.norm(wrist - elbow, axis=1)
              + np.linalg.norm(knuckles - wrist, axis=1))  # fmt: skip
    value = float(np.nanmedian(length))
    if not 0.3 < value < 1.2:
        raise ValueError(f"{p}: implausible upper-limb length {value:.3f} m")
    return value


def human_reach_demonstration(
    path: str | os.PathLike,
    start: np.ndarray,
    robot_arm_length: float,
    *,
    side: str = "right",
    static_path: str | os.PathLike | None = None,
    threshold: float = 0.05,
) -> tuple[np.ndarray, np.ndarray]:
    """A UE-ADL reach mapped to the robot's grasp centre (module docstring).

    Args:
        path: the dynamic trial (e.g. ``ADL001FR1.csv``).
        start: robot grasp-centre start position (3,), base frame.
        robot_arm_length: the robot's arm length (m).
        side: ``"right"`` or ``"left"``.
        static_path: the static trial (default ``<subject>_static.csv`` beside ``path``); without
            one the scale is 1.
        threshold: speed fraction of the peak that cuts the movement.

    Returns:
        ``(times (T,), positions (T, 3))``, times from 0.
    """
    p = pathlib.Path(path)
    if side not in ("right", "left"):
        raise ValueError(f"side must be 'right' or 'left'; got {side!r}")
    rec = read_vicon_csv(p)
    s = "R" if side == "right" else "L"
    hand = _cluster(rec, [f"{s}HAN{i}" for i in range(1, 5)], str(p))
    shoulder = _cluster(rec, [f"{s}SHO{i}" for i in range(1, 5)], str(p))
    rel = hand - shoulder
    speed = np.linalg.norm(np.gradient(rel, axis=0), axis=1) * rec.fps
    peak = int(np.argmax(speed))
    if speed[peak] < 0.05:
        raise ValueError(f"{p}: the hand does not move (peak speed {speed[peak]:.3f} m/s)")
    low = speed < threshold * speed[peak]
    before = np.nonzero(low[:peak])[0]
    after = np.nonzero(low[peak:])[0]
    i0 = int(before[-1]) if before.size else 0
    i1 = peak + int(after[0]) if after.size else len(rel) - 1
    if i1 - i0 < 20:
        raise ValueError(f"{p}: the reach is too short ({i1 - i0} frames)")
    if static_path is None:
        subject = p.stem[:6]
        cand = p.with_name(f"{subject}_static.csv")
        static_path = cand if cand.is_file() else None
    scale = 1.0 if static_path is None else float(robot_arm_length) / human_arm_length(static_path, side)
    seg = rel[i0 : i1 + 1]
    y = np.asarray(start, np.float64) + scale * (seg - seg[0])
    t = np.arange(len(seg)) / rec.fps
    return t, y
