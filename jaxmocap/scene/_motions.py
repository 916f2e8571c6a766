"""Built-in motions: upper-body movements generated in code (no files), as mocap-like recordings.

A built-in motion is a function of time that gives, per arm, four joint angles (radians):

- ``plane``: the plane of elevation of the upper arm, measured about the vertical from the
  frontal plane: 0 = abduction (sideways), pi/2 = forward flexion, above pi/2 = across the body
  (horizontal adduction);
- ``elevation``: the angle between the upper arm and the hanging position (0 = hanging);
- ``rotation``: humeral rotation about the upper-arm axis, external positive;
- ``flexion``: elbow flexion (0 = straight).

This is the "globe" description of the shoulder used in biomechanics (plane of elevation,
elevation, axial rotation; Wu et al. 2005, ISB recommendations, part II). Between key poses the
angles follow minimum-jerk profiles (Flash and Hogan 1985), ``s(tau) = 10 tau^3 - 15 tau^4 +
6 tau^5``, which start and stop with zero velocity and acceleration, as human point-to-point
movements do. Every motion starts and ends at the rest pose and repeats with its period, so any
frame count and frame rate can be asked for.

:func:`builtin_motion` turns the angles into positions of a standing person (Winter's segment
proportions, the same as :meth:`kinematics.HumanBodyDimensions.from_height`; shoulders that rise
and move forward with the arm like a real shoulder girdle) and returns a
:class:`jaxmocap.io.MotionRecording` in the project frame (+x the subject's right, +y forward, +z
up, metres, origin on the floor between the feet), exactly like the file readers do after
:func:`jaxmocap.io.to_project_frame`. :func:`builtin_marker_set` maps its points to the tracker's 7.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import NamedTuple

import numpy as np
from jaxtyping import Float

from ..io import MarkerSet, MotionRecording, marker_set_from_dict


# ----------------------------------------------------------------------------- proportions

# Winter (2009), Fig. 4.1, fractions of body height H (the tracker's defaults use the same).
UPPER_ARM = 0.186
FOREARM = 0.146
HAND = 0.108
BIACROMIAL = 0.259
SHOULDER_HEIGHT = 0.818
HEAD_CENTRE_HEIGHT = 1.0 - 0.5 * 0.130
CHEST_HEIGHT = 0.720
NECK_HEIGHT = 0.870
PELVIS_HEIGHT = 0.530

# Anatomical ranges of the four arm angles (degrees) that the built-ins stay inside: plane of
# elevation, elevation, humeral rotation (external +), elbow flexion.
ANGLE_RANGES_DEG = {
    "plane": (-40.0, 140.0),
    "elevation": (0.0, 170.0),
    "rotation": (-90.0, 90.0),
    "flexion": (0.0, 145.0),
}

BUILTIN_PREFIX = "builtin:"


def minimum_jerk(tau):
    """Minimum-jerk position profile ``10 tau^3 - 15 tau^4 + 6 tau^5`` on ``[0, 1]`` (clipped).

    The quintic with s(0) = 0, s(1) = 1 and zero velocity and acceleration at both ends; it
    minimises the integrated squared jerk of a point-to-point movement (Flash and Hogan 1985).
    """
    t = np.clip(np.asarray(tau, dtype=np.float64), 0.0, 1.0)
    return t * t * t * (10.0 + t * (-15.0 + 6.0 * t))


# ----------------------------------------------------------------------------- arm geometry


def arm_directions(
    angles: Float[np.ndarray, "*batch 4"], side: float
) -> tuple[Float[np.ndarray, "*batch 3"], Float[np.ndarray, "*batch 3"]]:
    """Upper-arm and forearm unit vectors from the four arm angles, in the body frame.

    Body frame: +x the subject's right, +y forward, +z up. The hanging upper arm points along -z
    with its anterior side +y. Elevation turns it by ``elevation`` about the horizontal axis
    perpendicular to the plane direction ``h = (side cos(plane), sin(plane), 0)``; humeral
    rotation then turns the anterior direction about the upper arm (external rotation moves it
    laterally); elbow flexion bends the forearm from the upper-arm direction towards it.

    Args:
        angles: (..., 4) plane, elevation, rotation, flexion in radians.
        side: +1 for the right arm, -1 for the left (mirror image in x).

    Returns:
        (upper, forearm): two (..., 3) unit vectors.
    """
    a = np.asarray(angles, dtype=np.float64)
    p, e, r, f = (a[..., k] for k in range(4))
    hx, hy = side * np.cos(p), np.sin(p)
    ce, se = np.cos(e), np.sin(e)
    upper = np.stack([se * hx, se * hy, -ce], axis=-1)
    # anterior direction (0, 1, 0) turned with the elevation (Rodrigues about (hy, -hx, 0))
    anterior = np.stack([-hx * hy * (1.0 - ce), ce + hx * hx * (1.0 - ce), hy * se], axis=-1)
    # humeral rotation about the upper arm by side * rotation (anterior is orthogonal to it)
    ang = side * r
    turned = np.cos(ang)[..., None] * anterior + np.sin(ang)[..., None] * np.cross(upper, anterior)
    forearm = np.cos(f)[..., None] * upper + np.sin(f)[..., None] * turned
    return upper, forearm


def arm_angles_from_directions(
    upper: Float[np.ndarray, "*batch 3"], forearm: Float[np.ndarray, "*batch 3"], side: float
) -> Float[np.ndarray, "*batch 4"]:
    """Inverse of :func:`arm_directions`: (..., 4) plane, elevation, rotation, flexion (radians).

    Plane and rotation are undefined where the arm hangs straight down or the elbow is straight;
    the result then is one of the equivalent angle sets.
    """
    u = np.asarray(upper, dtype=np.float64)
    f = np.asarray(forearm, dtype=np.float64)
    u = u / np.linalg.norm(u, axis=-1, keepdims=True)
    f = f / np.linalg.norm(f, axis=-1, keepdims=True)
    elev = np.arccos(np.clip(-u[..., 2], -1.0, 1.0))
    plane = np.arctan2(u[..., 1], side * u[..., 0])
    flex = np.arccos(np.clip(np.sum(u * f, axis=-1), -1.0, 1.0))
    hx, hy = side * np.cos(plane), np.sin(plane)
    ce, se = np.cos(elev), np.sin(elev)
    anterior = np.stack([-hx * hy * (1.0 - ce), ce + hx * hx * (1.0 - ce), hy * se], axis=-1)
    perp = f - np.sum(f * u, axis=-1, keepdims=True) * u
    ang = np.arctan2(
        np.sum(perp * np.cross(u, anterior), axis=-1), np.sum(perp * anterior, axis=-1)
    )
    return np.stack([plane, elev, side * ang, flex], axis=-1)


def clavicle_pivot(height: float) -> np.ndarray:
    """Sternoclavicular pivot of the right shoulder girdle relative to the right shoulder centre
    at rest, body frame (x right, y forward, z up): medial, anterior and a little lower."""
    return np.array([-0.110, 0.030, -0.020]) * height


def girdle_angles(upper: np.ndarray, elevation_gain: float, protraction_gain: float):
    """Shoulder-girdle elevation and protraction (radians) that go with an upper-arm direction.

    Above about 30 degrees of humeral elevation the scapula and clavicle turn with the arm (the
    scapulohumeral rhythm): the clavicle elevation is ``elevation_gain`` times the humeral
    elevation beyond 30 degrees (a smooth ramp), the protraction ``protraction_gain`` times the
    forward component of the upper arm.
    """
    u = np.asarray(upper, dtype=np.float64)
    elev = np.arccos(np.clip(-u[..., 2], -1.0, 1.0))
    x = elev - math.radians(30.0)
    ramp = 0.5 * (x + np.sqrt(x * x + math.radians(8.0) ** 2))
    return elevation_gain * ramp, protraction_gain * u[..., 1]


def shoulder_girdle(rest: np.ndarray, pivot: np.ndarray, side: float, elevation, protraction):
    """Shoulder centre moved by the girdle: rotation about the sternoclavicular pivot.

    Args:
        rest: (3,) rest shoulder centre, body frame. pivot: (3,) pivot (absolute, body frame).
        side: +1 right, -1 left. elevation, protraction: (...,) girdle angles in radians.

    Returns:
        (..., 3) shoulder centres: ``pivot + R_z(side * protraction) R_y(-side * elevation)
        (rest - pivot)`` (elevation lifts the lateral end, protraction moves it forward).
    """
    v = np.asarray(rest, dtype=np.float64) - np.asarray(pivot, dtype=np.float64)
    b = -side * np.asarray(elevation, dtype=np.float64)
    g = side * np.asarray(protraction, dtype=np.float64)
    # R_y(b) v
    x1 = np.cos(b) * v[0] + np.sin(b) * v[2]
    z1 = -np.sin(b) * v[0] + np.cos(b) * v[2]
    y1 = np.full_like(x1, v[1])
    # R_z(g)
    x2 = np.cos(g) * x1 - np.sin(g) * y1
    y2 = np.sin(g) * x1 + np.cos(g) * y1
    return np.asarray(pivot) + np.stack([x2, y2, z1], axis=-1)


# ----------------------------------------------------------------------------- motion pieces


class _Piece(NamedTuple):
    duration: float
    angles: Callable[[np.ndarray], np.ndarray]  # tau in [0, 1] (n,) -> (n, 2, 4) radians


def _pose(left=None, right=None) -> np.ndarray:
    """(2, 4) radians from per-arm (plane, elevation, rotation, flexion) degrees; rest if None."""
    rest = (10.0, 6.0, 0.0, 12.0)
    return np.radians(np.array([left or rest, right or rest], dtype=np.float64))


def _move(a: np.ndarray, b: np.ndarray, duration: float) -> _Piece:
    return _Piece(duration, lambda tau: a + (b - a) * minimum_jerk(tau)[:, None, None])


def _hold(a: np.ndarray, duration: float) -> _Piece:
    return _Piece(duration, lambda tau: np.broadcast_to(a, (len(tau), 2, 4)).copy())


REST = _pose()


def _reach_forward():
    reach = _pose(right=(80.0, 85.0, -10.0, 8.0))
    return [
        _hold(REST, 0.3),
        _move(REST, reach, 1.1),
        _hold(reach, 0.5),
        _move(reach, REST, 1.1),
        _hold(REST, 0.3),
    ]


def _wave():
    base = (25.0, 70.0, 75.0, 90.0)
    out, inn = (25.0, 70.0, 75.0, 65.0), (25.0, 70.0, 75.0, 118.0)
    pb, po, pi = _pose(right=base), _pose(right=out), _pose(right=inn)
    pieces = [_hold(REST, 0.2), _move(REST, pb, 1.0), _move(pb, po, 0.25)]
    for _ in range(3):
        pieces += [_move(po, pi, 0.4), _move(pi, po, 0.4)]
    pieces += [_move(po, pb, 0.25), _move(pb, REST, 1.0), _hold(REST, 0.3)]
    return pieces


def _circle():
    centre_plane, centre_elev, radius = 80.0, 80.0, 15.0
    start = _pose(right=(centre_plane, centre_elev - radius, 0.0, 15.0))

    def around(tau):
        phi = 4.0 * math.pi * minimum_jerk(tau)  # two turns, smooth start and stop
        ang = np.broadcast_to(REST, (len(tau), 2, 4)).copy()
        ang[:, 1, 0] = np.radians(centre_plane + radius * np.sin(phi))
        ang[:, 1, 1] = np.radians(centre_elev - radius * np.cos(phi))
        ang[:, 1, 2] = 0.0
        ang[:, 1, 3] = np.radians(15.0)
        return ang

    return [
        _hold(REST, 0.2),
        _move(REST, start, 1.0),
        _Piece(3.2, around),
        _move(start, REST, 1.0),
        _hold(REST, 0.3),
    ]


def _raise_both_arms():
    up = _pose(left=(30.0, 160.0, 40.0, 10.0), right=(30.0, 160.0, 40.0, 10.0))
    return [
        _hold(REST, 0.2),
        _move(REST, up, 1.5),
        _hold(up, 0.6),
        _move(up, REST, 1.5),
        _hold(REST, 0.3),
    ]


def _cross_arms():
    # right hand in front of the face, then both forearms crossed in front of the chest
    face = _pose(right=(110.0, 68.0, -56.0, 126.0))
    crossed = _pose(left=(100.0, 48.0, -88.0, 92.0), right=(104.0, 58.0, -88.0, 88.0))
    return [
        _hold(REST, 0.2),
        _move(REST, face, 1.0),
        _hold(face, 0.4),
        _move(face, crossed, 0.9),
        _hold(crossed, 0.4),
        _move(crossed, REST, 1.1),
        _hold(REST, 0.3),
    ]


_BUILTINS: dict[str, Callable[[], list[_Piece]]] = {
    "reach_forward": _reach_forward,
    "wave": _wave,
    "circle": _circle,
    "raise_both_arms": _raise_both_arms,
    "cross_arms": _cross_arms,
}

BUILTIN_MOTIONS: tuple[str, ...] = tuple(_BUILTINS)
"""Names of the built-in motions (``builtin:NAME``)."""

BUILTIN_DESCRIPTIONS = {
    "reach_forward": "the right arm reaches straight forward at shoulder height and comes back",
    "wave": "the right arm rises and the forearm waves three times above the elbow",
    "circle": "the right hand draws two circles in front of the body with an almost straight arm",
    "raise_both_arms": "both arms rise sideways-forward above the head and come down",
    "cross_arms": "the right hand passes in front of the face, then both forearms cross in front "
    "of the chest",
}


def _resolve(name: str) -> str:
    key = name[len(BUILTIN_PREFIX) :] if name.startswith(BUILTIN_PREFIX) else name
    key = key.strip().lower().replace("-", "_")
    if key not in _BUILTINS:
        raise ValueError(
            f"unknown built-in motion {name!r}; built-ins are: "
            + ", ".join(BUILTIN_PREFIX + n for n in BUILTIN_MOTIONS)
        )
    return key


def builtin_period(name: str) -> float:
    """Duration in seconds of one cycle of a built-in motion (rest to rest)."""
    return float(sum(p.duration for p in _BUILTINS[_resolve(name)]()))


def builtin_arm_angles(name: str, times: Float[np.ndarray, " T"]) -> Float[np.ndarray, "T 2 4"]:
    """Arm angles (T, 2, 4) in radians (left arm first) of a built-in motion at ``times`` (s).

    The motion repeats with :func:`builtin_period`; see the module docstring for the angles.
    """
    pieces = _BUILTINS[_resolve(name)]()
    t = np.asarray(times, dtype=np.float64)
    if t.ndim != 1 or not np.all(np.isfinite(t)):
        raise ValueError(f"times must be a finite 1-D array, got shape {t.shape}")
    period = sum(p.duration for p in pieces)
    tm = np.mod(t, period)
    out = np.empty((t.shape[0], 2, 4))
    start = 0.0
    for k, piece in enumerate(pieces):
        end = start + piece.duration
        sel = (tm >= start) & ((tm < end) | (k == len(pieces) - 1))
        if np.any(sel):
            out[sel] = piece.angles((tm[sel] - start) / piece.duration)
        start = end
    return out


# ----------------------------------------------------------------------------- recordings

BUILTIN_POINT_NAMES = (
    "pelvis",
    "chest",
    "neck",
    "head",
    "l_clavicle",
    "l_shoulder",
    "l_elbow",
    "l_wrist",
    "l_hand",
    "r_clavicle",
    "r_shoulder",
    "r_elbow",
    "r_wrist",
    "r_hand",
)
"""Point names of a built-in recording (project frame, metres)."""

# real shoulder girdle of the built-in person (the same rhythm as the generator's "strong" level)
_GIRDLE_ELEVATION_GAIN = 0.18
_GIRDLE_PROTRACTION_GAIN = 0.30


def builtin_positions(
    arm_angles: Float[np.ndarray, "T 2 4"], height: float = 1.75
) -> Float[np.ndarray, "T K 3"]:
    """Positions (T, 14, 3) of :data:`BUILTIN_POINT_NAMES` for arm angles (T, 2, 4), project frame.

    Winter proportions; the hand point is the palm centre, half a hand length beyond the wrist
    along the forearm (as in the tracker's model); the shoulders move with the shoulder girdle.
    """
    ang = np.asarray(arm_angles, dtype=np.float64)
    if ang.ndim != 3 or ang.shape[1:] != (2, 4):
        raise ValueError(f"arm angles must have shape (T, 2, 4), got {ang.shape}")
    h = float(height)
    t = ang.shape[0]
    pos = np.zeros((t, len(BUILTIN_POINT_NAMES), 3))
    pos[:, 0] = (0.0, 0.0, PELVIS_HEIGHT * h)
    pos[:, 1] = (0.0, 0.0, CHEST_HEIGHT * h)
    pos[:, 2] = (0.0, -0.01 * h, NECK_HEIGHT * h)
    pos[:, 3] = (0.0, 0.0, HEAD_CENTRE_HEIGHT * h)
    for arm, side in ((0, -1.0), (1, 1.0)):
        base = 4 if arm == 0 else 9
        rest = np.array([side * 0.5 * BIACROMIAL * h, 0.0, SHOULDER_HEIGHT * h])
        piv = clavicle_pivot(h) * np.array([side, 1.0, 1.0]) + rest
        upper, fore = arm_directions(ang[:, arm], side)
        elev, prot = girdle_angles(upper, _GIRDLE_ELEVATION_GAIN, _GIRDLE_PROTRACTION_GAIN)
        shoulder = shoulder_girdle(rest, piv, side, elev, prot)
        elbow = shoulder + UPPER_ARM * h * upper
        wrist = elbow + FOREARM * h * fore
        pos[:, base] = piv
        pos[:, base + 1] = shoulder
        pos[:, base + 2] = elbow
        pos[:, base + 3] = wrist
        pos[:, base + 4] = wrist + 0.5 * HAND * h * fore
    return pos


def builtin_motion(
    name: str,
    *,
    num_frames: int | None = None,
    fps: float = 30.0,
    height: float = 1.75,
) -> MotionRecording:
    """A built-in motion as a :class:`jaxmocap.io.MotionRecording` (project frame, metres).

    Args:
        name: one of :data:`BUILTIN_MOTIONS`, with or without the ``builtin:`` prefix.
        num_frames: frames to generate; default one cycle (:func:`builtin_period`). Longer
            requests repeat the motion.
        fps: frame rate (Hz).
        height: body height of the person (m).

    Returns:
        The recording: ``names`` = :data:`BUILTIN_POINT_NAMES`, ``positions`` (T, 14, 3) with +x
        the subject's right, +y forward, +z up, ``source = "builtin:NAME"``, ``format =
        "builtin"``, ``up_axis = "+z"``, ``forward_axis = "+y"``; ``metadata`` holds the arm
        angles (T, 2, 4).
    """
    key = _resolve(name)
    if not (isinstance(fps, (int, float)) and math.isfinite(fps) and fps > 0):
        raise ValueError(f"fps must be a positive number, got {fps!r}")
    if not (isinstance(height, (int, float)) and 1.0 <= height <= 2.5):
        raise ValueError(f"height must be between 1.0 and 2.5 m, got {height!r}")
    if num_frames is None:
        num_frames = max(1, int(round(builtin_period(key) * fps)))
    if (
        isinstance(num_frames, bool)
        or not isinstance(num_frames, (int, np.integer))
        or num_frames < 1
    ):
        raise ValueError(f"num_frames must be a positive integer, got {num_frames!r}")
    times = np.arange(int(num_frames)) / float(fps)
    angles = builtin_arm_angles(key, times)
    return MotionRecording(
        names=BUILTIN_POINT_NAMES,
        positions=builtin_positions(angles, height),
        fps=float(fps),
        source=BUILTIN_PREFIX + key,
        units_in_file="m",
        up_axis="+z",
        forward_axis="+y",
        format="builtin",
        metadata={"arm_angles": angles, "height": float(height), "period": builtin_period(key)},
    )


def builtin_marker_set() -> MarkerSet:
    """The marker set of the built-in recordings: their points are the tracker's points."""
    return marker_set_from_dict(
        {
            "name": "builtin",
            "description": "built-in motions of jaxmocap.scene: head centre, shoulder centres, "
            "elbows, palm centres",
            "formats": ["builtin"],
            "up_axis": "+z",
            "forward_axis": "+y",
            "points": {
                k: k
                for k in (
                    "head",
                    "l_shoulder",
                    "l_elbow",
                    "l_hand",
                    "r_shoulder",
                    "r_elbow",
                    "r_hand",
                )
            },
        },
        source="builtin",
    )


def is_builtin(motion: str) -> bool:
    """Whether a ``--motion`` argument names a built-in (``builtin:NAME``)."""
    return isinstance(motion, str) and motion.startswith(BUILTIN_PREFIX)
