"""The scene generator's own body: round cones and ellipsoids, deliberately not the tracker's cones.

The tracker (Azad et al. 2008) models each arm segment as a truncated cone with circular sections
and the head and hands as spheres, with the shoulders at fixed offsets from the head. The body
drawn here is built from other primitives:

- arms: *round cones* (the convex hull of two spheres: a tangent cone with spherical ends), one
  per segment, as sleeves over skin; long sleeves by default, short as an option; loose sleeves
  widen towards the cuff;
- torso: an elliptic cylinder with an ellipsoid cap (rounded shoulders), shirt above the waist,
  trousers below; legs are round cones standing on the floor, shoes ellipsoids;
- neck: a round cone; head and hands: ellipsoids (spheres of the tracker's radii at ``none``).

Mismatch levels (:data:`MISMATCH_LEVELS`) set how far the body departs from the tracker's default
model for the same height (:meth:`kinematics.HumanBodyDimensions.from_height`): each segment
length and each radius is off by a stated fraction (a random sign per segment from the seed), the
shoulders move with the arm like a real shoulder girdle (clavicle elevation and protraction), the
torso turns by a few degrees about the vertical and sways, sleeves are loose, the head is an
elongated ellipsoid sitting a little forward of the shoulders' frontal plane, the hands are
elongated. At ``none`` the joint positions are exactly those of the tracker's model with the
default shoulders, and arm radii, head and hand sizes are the tracker's.

Frames: the body frame (torso frame) is the project frame of the subject, +x right, +y forward,
+z up, its origin at the middle of the two shoulder centres at rest; it turns with the torso yaw.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from types import MappingProxyType
from typing import NamedTuple

import numpy as np
from jaxtyping import Float

import kinematics as kin

from ._motions import SHOULDER_HEIGHT, clavicle_pivot, girdle_angles, shoulder_girdle


# ----------------------------------------------------------------------------- parts, materials

PARTS: tuple[str, ...] = (
    "background",
    "head",
    "hair",
    "neck",
    "torso",
    "trousers",
    "l_upper_arm",
    "l_forearm",
    "l_hand",
    "r_upper_arm",
    "r_forearm",
    "r_hand",
    "l_upper_arm_skin",
    "l_forearm_skin",
    "r_upper_arm_skin",
    "r_forearm_skin",
    "l_leg",
    "r_leg",
    "l_shoe",
    "r_shoe",
)
"""Labels of the rendered label image (index = label value); sleeves are ``*_upper_arm`` and
``*_forearm``, bare arm skin ``*_skin``."""
PART = MappingProxyType({name: k for k, name in enumerate(PARTS)})

MATERIALS: tuple[str, ...] = ("background", "skin", "shirt", "hair", "trousers", "shoes")
PART_MATERIAL: Mapping[str, str] = MappingProxyType(
    {
        "background": "background",
        "head": "skin",
        "hair": "hair",
        "neck": "skin",
        "torso": "shirt",
        "trousers": "trousers",
        "l_upper_arm": "shirt",
        "l_forearm": "shirt",
        "l_hand": "skin",
        "r_upper_arm": "shirt",
        "r_forearm": "shirt",
        "r_hand": "skin",
        "l_upper_arm_skin": "skin",
        "l_forearm_skin": "skin",
        "r_upper_arm_skin": "skin",
        "r_forearm_skin": "skin",
        "l_leg": "trousers",
        "r_leg": "trousers",
        "l_shoe": "shoes",
        "r_shoe": "shoes",
    }
)
"""Material of each part."""


# ----------------------------------------------------------------------------- mismatch levels


class MismatchSpec(NamedTuple):
    """How far the generator's body departs from the tracker's default model (one level)."""

    length: float
    """Relative error of each length: upper arm, forearm, hand-centre offset, shoulder half
    width, head height above the shoulders (sign random per segment, both sides alike)."""
    radius: float
    """Relative error of each radius: shoulder, elbow, wrist, hand, head."""
    yaw_deg: float
    """Constant torso yaw about the vertical (degrees, random sign)."""
    yaw_sway_deg: float
    """Amplitude of a slow sinusoidal torso sway about the vertical (degrees)."""
    girdle_elevation: float
    """Clavicle elevation per radian of humeral elevation beyond 30 degrees (0: fixed shoulders)."""
    girdle_protraction: float
    """Clavicle protraction (rad) per unit forward component of the upper arm."""
    sleeve_slack: float
    """Sleeve radius beyond the arm (m), loose sleeves."""
    cuff_widening: float
    """The cuff radius is ``(wrist radius + slack) (1 + cuff_widening)``."""
    cuff_gap: float
    """Fraction of the forearm left bare at the wrist by a long sleeve."""
    head_forward: float
    """Head centre in front of the shoulders' frontal plane, fraction of the height."""
    head_elongation: tuple[float, float]
    """Head semi-axes forward and vertical relative to the lateral one (1, 1: a sphere)."""
    hand_elongation: float
    """Hand semi-axis along the forearm relative to the hand radius (1: a sphere)."""
    hand_width: float
    """Hand semi-axes across the forearm relative to the hand radius."""


MISMATCH_LEVELS: Mapping[str, MismatchSpec] = MappingProxyType(
    {
        "none": MismatchSpec(
            0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, (1.0, 1.0), 1.0, 1.0
        ),
        "mild": MismatchSpec(
            0.03, 0.06, 3.0, 1.5, 0.09, 0.15, 0.006, 0.2, 0.04, 0.006, (1.1, 1.2), 1.2, 0.95
        ),
        "strong": MismatchSpec(
            0.06, 0.12, 6.0, 3.0, 0.18, 0.30, 0.012, 0.45, 0.08, 0.012, (1.25, 1.45), 1.45, 0.9
        ),
    }
)
"""The mismatch levels ``none``, ``mild`` and ``strong`` (see :class:`MismatchSpec`)."""

LENGTH_KEYS = ("upper_arm", "forearm", "hand_offset", "shoulder_half_width", "head_above_shoulders")
RADIUS_KEYS = ("shoulder_radius", "elbow_radius", "wrist_radius", "hand_radius", "head_radius")


class BodyShape(NamedTuple):
    """Dimensions of the generator's body (metres, radians; body frame x right, y fwd, z up)."""

    height: float
    mismatch: str
    short_sleeves: bool
    factors: Mapping[str, float]
    """Per length/radius key (:data:`LENGTH_KEYS`, :data:`RADIUS_KEYS`): value / tracker value."""
    upper_arm: float
    forearm: float
    hand_offset: float
    """Wrist to hand centre along the forearm."""
    shoulder_radius: float
    elbow_radius: float
    wrist_radius: float
    hand_axes: np.ndarray
    """(3,) hand semi-axes: along the forearm, across, across."""
    head_axes: np.ndarray
    """(3,) head semi-axes: lateral, forward, vertical."""
    sleeve_slack: float
    cuff_radius: float
    cuff_gap: float
    shoulder_half_width: float
    head_above_shoulders: float
    head_forward: float
    girdle_elevation: float
    girdle_protraction: float
    yaw_offset: float
    yaw_sway: float
    yaw_period: float
    yaw_phase: float
    shoulder_height: float
    """Height of the shoulder centres above the floor at rest."""

    @property
    def tracker_dims(self) -> kin.HumanBodyDimensions:
        """The tracker's default model for this height (what the ground truth is fitted with)."""
        return kin.HumanBodyDimensions.from_height(self.height)


def body_shape(
    height: float = 1.75,
    mismatch: str = "none",
    *,
    rng: np.random.Generator | None = None,
    short_sleeves: bool = False,
) -> BodyShape:
    """The generator's body for a height and a mismatch level.

    Args:
        height: body height H (m), 1.0-2.5.
        mismatch: ``"none"``, ``"mild"`` or ``"strong"`` (:data:`MISMATCH_LEVELS`).
        rng: draws the signs of the length/radius errors, the yaw sign and the sway phase
            (default: a generator seeded with 0).
        short_sleeves: short sleeves (bare forearms) instead of long ones.

    Returns:
        The :class:`BodyShape`.
    """
    if mismatch not in MISMATCH_LEVELS:
        raise ValueError(
            f"unknown mismatch level {mismatch!r}; levels: {', '.join(MISMATCH_LEVELS)}"
        )
    if not (isinstance(height, (int, float)) and 1.0 <= float(height) <= 2.5):
        raise ValueError(f"body height must be between 1.0 and 2.5 m, got {height!r}")
    spec = MISMATCH_LEVELS[mismatch]
    rng = np.random.default_rng(0) if rng is None else rng
    h = float(height)
    dims = kin.HumanBodyDimensions.from_height(h)
    base = {
        "upper_arm": float(dims.upper_arm_length),
        "forearm": float(dims.forearm_length),
        "hand_offset": float(dims.hand_centre_offset),
        "shoulder_half_width": float(dims.left_shoulder[0]),
        "head_above_shoulders": float(dims.left_shoulder[1]),  # body y is down: +y = below head
        "shoulder_radius": float(dims.shoulder_radius),
        "elbow_radius": float(dims.elbow_radius),
        "wrist_radius": float(dims.wrist_radius),
        "hand_radius": float(dims.hand_radius),
        "head_radius": float(dims.head_radius),
    }
    signs = rng.choice([-1.0, 1.0], size=len(LENGTH_KEYS) + len(RADIUS_KEYS) + 1)
    factors = {}
    for k, key in enumerate(LENGTH_KEYS):
        factors[key] = 1.0 + signs[k] * spec.length
    for k, key in enumerate(RADIUS_KEYS):
        factors[key] = 1.0 + signs[len(LENGTH_KEYS) + k] * spec.radius
    val = {k: base[k] * factors[k] for k in base}
    r_head, r_hand = val["head_radius"], val["hand_radius"]
    slack = spec.sleeve_slack
    return BodyShape(
        height=h,
        mismatch=mismatch,
        short_sleeves=bool(short_sleeves),
        factors=MappingProxyType(factors),
        upper_arm=val["upper_arm"],
        forearm=val["forearm"],
        hand_offset=val["hand_offset"],
        shoulder_radius=val["shoulder_radius"],
        elbow_radius=val["elbow_radius"],
        wrist_radius=val["wrist_radius"],
        hand_axes=np.array([spec.hand_elongation, spec.hand_width, spec.hand_width]) * r_hand,
        head_axes=np.array([1.0, *spec.head_elongation]) * r_head,
        sleeve_slack=slack,
        cuff_radius=(val["wrist_radius"] + slack) * (1.0 + spec.cuff_widening),
        cuff_gap=spec.cuff_gap,
        shoulder_half_width=val["shoulder_half_width"],
        head_above_shoulders=val["head_above_shoulders"],
        head_forward=spec.head_forward * h,
        girdle_elevation=spec.girdle_elevation,
        girdle_protraction=spec.girdle_protraction,
        yaw_offset=math.radians(spec.yaw_deg) * float(signs[-1]),
        yaw_sway=math.radians(spec.yaw_sway_deg),
        yaw_period=6.5,
        yaw_phase=float(rng.uniform(0.0, 2.0 * math.pi)),
        shoulder_height=SHOULDER_HEIGHT * h,
    )


# ----------------------------------------------------------------------------- posed primitives


class RoundCones(NamedTuple):
    """Round cones (convex hulls of two spheres) per frame."""

    a: np.ndarray
    """(T, n, 3) centres of the first end spheres."""
    b: np.ndarray
    """(T, n, 3) centres of the second end spheres."""
    ra: np.ndarray
    """(n,) radii at a."""
    rb: np.ndarray
    """(n,) radii at b."""
    part: np.ndarray
    """(n,) uint8 part labels (:data:`PARTS`)."""


class Quadrics(NamedTuple):
    """Ellipsoids and elliptic cylinders per frame."""

    centre: np.ndarray
    """(T, m, 3): ellipsoid centre, or the centre of a cylinder's bottom section."""
    axes: np.ndarray
    """(T, m, 3, 3): the local axes (columns) in the world frame."""
    semi: np.ndarray
    """(m, 3) semi-axes along the local axes (a cylinder ignores the third)."""
    length: np.ndarray
    """(m,) cylinder length along local axis 3; 0 for an ellipsoid."""
    part: np.ndarray
    """(m,) uint8 part label."""
    split: np.ndarray
    """(m,) cylinder only: below this height along axis 3 the part is ``part_below``."""
    part_below: np.ndarray
    """(m,) uint8."""
    hair: np.ndarray
    """(m,) bool: the upper back of this ellipsoid is hair (the head)."""


class BodyPoses(NamedTuple):
    """The posed body over T frames, world frame (metres)."""

    joints: np.ndarray
    """(T, 7, 3) head centre, left shoulder, elbow, hand centre, right shoulder, elbow, hand
    centre (:data:`jaxmocap._recording.GT_JOINT_NAMES` order)."""
    torso_rotation: np.ndarray
    """(T, 3, 3) world-from-body rotation of the torso."""
    cones: RoundCones
    quadrics: Quadrics


def _rot_z(yaw: np.ndarray) -> np.ndarray:
    c, s = np.cos(yaw), np.sin(yaw)
    z, o = np.zeros_like(yaw), np.ones_like(yaw)
    return np.stack(
        [np.stack([c, -s, z], -1), np.stack([s, c, z], -1), np.stack([z, z, o], -1)], -2
    )


def _perpendicular_frame(f: np.ndarray) -> np.ndarray:
    """(T, 3, 3) columns (f, p1, p2), right-handed, p1 and p2 orthogonal to the unit vector f."""
    ref = np.where(np.abs(f[:, 2:3]) < 0.9, np.array([0.0, 0.0, 1.0]), np.array([1.0, 0.0, 0.0]))
    p1 = np.cross(f, ref)
    p1 /= np.linalg.norm(p1, axis=-1, keepdims=True)
    p2 = np.cross(f, p1)
    return np.stack([f, p1, p2], axis=-1)


def torso_yaw(shape: BodyShape, times: Float[np.ndarray, " T"]) -> Float[np.ndarray, " T"]:
    """The generator's own torso yaw (rad) at ``times`` (s): offset plus slow sway."""
    t = np.asarray(times, dtype=np.float64)
    return shape.yaw_offset + shape.yaw_sway * np.sin(
        2.0 * math.pi * t / shape.yaw_period + shape.yaw_phase
    )


def shoulder_centres(
    shape: BodyShape, upper_body: Float[np.ndarray, "T 2 3"]
) -> Float[np.ndarray, "T 2 3"]:
    """(T, 2, 3) shoulder centres (left, right) in the body frame, moved by the shoulder girdle.

    Args:
        shape: the body.
        upper_body: (T, 2, 3) upper-arm unit vectors (left, right) in the body frame.
    """
    out = []
    for arm, side in ((0, -1.0), (1, 1.0)):
        rest = np.array([side * shape.shoulder_half_width, 0.0, 0.0])
        pivot = rest + clavicle_pivot(shape.height) * np.array([side, 1.0, 1.0])
        elev, prot = girdle_angles(
            upper_body[:, arm], shape.girdle_elevation, shape.girdle_protraction
        )
        out.append(shoulder_girdle(rest, pivot, side, elev, prot))
    return np.stack(out, axis=1)


def pose_body(
    shape: BodyShape,
    arm_dirs: Float[np.ndarray, "T 2 2 3"],
    origin: Float[np.ndarray, "T 3"] | Float[np.ndarray, " 3"],
    yaw: Float[np.ndarray, " T"] | float,
) -> BodyPoses:
    """Place the body's primitives and joints for every frame.

    Args:
        shape: the body (:func:`body_shape`).
        arm_dirs: (T, 2, 2, 3) unit vectors in the body frame: ``[:, arm, 0]`` upper arm
            (shoulder to elbow), ``[:, arm, 1]`` forearm (elbow to hand), left arm first.
        origin: (T, 3) world position of the body-frame origin (middle of the rest shoulders).
        yaw: (T,) torso yaw about the world vertical (rad).

    Returns:
        :class:`BodyPoses`.
    """
    d = np.asarray(arm_dirs, dtype=np.float64)
    if d.ndim != 4 or d.shape[1:] != (2, 2, 3):
        raise ValueError(f"arm_dirs must have shape (T, 2, 2, 3), got {d.shape}")
    nt = d.shape[0]
    origin = np.broadcast_to(np.asarray(origin, dtype=np.float64), (nt, 3))
    yaw = np.broadcast_to(np.asarray(yaw, dtype=np.float64), (nt,))
    d = d / np.linalg.norm(d, axis=-1, keepdims=True)
    h = shape.height
    rot = _rot_z(yaw)  # world from body

    def world(p_body):  # (T, 3) or (3,) body-frame point -> world
        return origin + np.einsum("tij,tj->ti", rot, np.broadcast_to(p_body, (nt, 3)))

    def wdir(v_body):
        return np.einsum("tij,tj->ti", rot, np.broadcast_to(v_body, (nt, 3)))

    head = world(np.array([0.0, shape.head_forward, shape.head_above_shoulders]))
    shoulders_b = shoulder_centres(shape, d[:, :, 0])
    joints = [head]
    cones: list[tuple[np.ndarray, np.ndarray, float, float, str]] = []
    quads: list[tuple] = []
    r_s, r_e, r_w = shape.shoulder_radius, shape.elbow_radius, shape.wrist_radius
    slack = shape.sleeve_slack
    for arm, side in ((0, "l"), (1, "r")):
        sh = world(shoulders_b[:, arm])
        up, fo = wdir(d[:, arm, 0]), wdir(d[:, arm, 1])
        el = sh + shape.upper_arm * up
        wr = el + shape.forearm * fo
        hand = wr + shape.hand_offset * fo
        joints += [sh, el, hand]
        if shape.short_sleeves:
            frac = 0.5
            mid = sh + frac * shape.upper_arm * up
            r_mid = r_s + frac * (r_e - r_s)
            widen = 1.0 + 0.5 * (shape.cuff_radius / (r_w + slack) - 1.0)
            cones.append(
                (sh, mid, r_s + slack + 0.004, (r_mid + slack + 0.004) * widen, f"{side}_upper_arm")
            )
            cones.append((sh, el, r_s, r_e, f"{side}_upper_arm_skin"))
            cones.append((el, wr, r_e, r_w, f"{side}_forearm_skin"))
        else:
            cuff = el + (1.0 - shape.cuff_gap) * shape.forearm * fo
            cones.append((sh, el, r_s + slack, r_e + slack, f"{side}_upper_arm"))
            cones.append((el, cuff, r_e + slack, shape.cuff_radius, f"{side}_forearm"))
            if shape.cuff_gap > 0:
                cones.append((el, wr, r_e, r_w, f"{side}_forearm_skin"))
        # the palm's root joins wrist and hand centre (the tracker leaves a gap there)
        cones.append((wr, hand, 0.85 * r_w, 0.85 * r_w, f"{side}_hand"))
        quads.append(
            (
                hand,
                _perpendicular_frame(fo),
                shape.hand_axes,
                0.0,
                f"{side}_hand",
                0.0,
                f"{side}_hand",
                False,
            )
        )

    # head, neck, torso, legs (fixed fractions of the height: the tracker has no torso model)
    head_rot = rot
    quads.append((head, head_rot, shape.head_axes, 0.0, "head", 0.0, "head", True))
    torso_top = -0.02 * h
    half_w, half_d, y_off = 0.092 * h, 0.062 * h, -0.005 * h
    bottom = -0.30 * h
    quads.append(
        (
            world(np.array([0.0, y_off, bottom])),
            rot,
            np.array([half_w, half_d, 1.0]),
            torso_top - bottom,
            "torso",
            (-0.24 * h) - bottom,
            "trousers",
            False,
        )
    )
    quads.append(
        (
            world(np.array([0.0, y_off, torso_top])),
            rot,
            np.array([half_w, half_d, 0.05 * h]),
            0.0,
            "torso",
            0.0,
            "torso",
            False,
        )
    )
    neck_a = world(np.array([0.0, y_off - 0.005 * h, torso_top + 0.03 * h]))
    neck_b = world(
        np.array(
            [
                0.0,
                shape.head_forward - 0.01 * h,
                shape.head_above_shoulders - 0.5 * shape.head_axes[2],
            ]
        )
    )
    cones.append((neck_a, neck_b, 0.033 * h, 0.033 * h, "neck"))
    floor = -shape.shoulder_height
    for side, sx in (("l", -1.0), ("r", 1.0)):
        hip = world(np.array([sx * 0.055 * h, y_off, -0.27 * h]))
        ankle = world(np.array([sx * 0.065 * h, y_off, floor + 0.05 * h]))
        cones.append((hip, ankle, 0.05 * h, 0.024 * h, f"{side}_leg"))
        shoe = world(np.array([sx * 0.065 * h, y_off + 0.035 * h, floor + 0.026 * h]))
        quads.append(
            (
                shoe,
                rot,
                np.array([0.032, 0.07, 0.026]) * h,
                0.0,
                f"{side}_shoe",
                0.0,
                f"{side}_shoe",
                False,
            )
        )

    rc = RoundCones(
        a=np.stack([c[0] for c in cones], axis=1),
        b=np.stack([c[1] for c in cones], axis=1),
        ra=np.array([c[2] for c in cones], dtype=np.float64),
        rb=np.array([c[3] for c in cones], dtype=np.float64),
        part=np.array([PART[c[4]] for c in cones], dtype=np.uint8),
    )
    qd = Quadrics(
        centre=np.stack([q[0] for q in quads], axis=1),
        axes=np.stack([q[1] for q in quads], axis=1),
        semi=np.stack([np.asarray(q[2], dtype=np.float64) for q in quads]),
        length=np.array([q[3] for q in quads], dtype=np.float64),
        part=np.array([PART[q[4]] for q in quads], dtype=np.uint8),
        split=np.array([q[5] for q in quads], dtype=np.float64),
        part_below=np.array([PART[q[6]] for q in quads], dtype=np.uint8),
        hair=np.array([q[7] for q in quads], dtype=bool),
    )
    return BodyPoses(joints=np.stack(joints, axis=1), torso_rotation=rot, cones=rc, quadrics=qd)
