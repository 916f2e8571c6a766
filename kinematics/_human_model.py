"""The human upper-body model of the markerless tracker (Azad et al. 2008, paper A, Section II-A).

Kinematics: 14 DoF. Six for the base (the head centre as the root position, Section III, and the
base rotation as intrinsic Euler angles), three per shoulder as an axis-angle vector and one per
elbow (a hinge). Added to them are the adaptive shoulder offsets of Section VI: a translation of
each shoulder, bounded by a cuboid.

Body frame. For a person facing the camera frontally with zero base rotation the body frame has the
orientation of the OpenCV camera frame: ``x`` = the subject's LEFT (image right), ``y`` = DOWN,
``z`` = towards the subject's back (away from the camera). At zero shoulder rotation an arm hangs
straight down along ``+y``. The elbow is a hinge about the local ``x`` axis with ``theta4 <= 0``
(``theta4 = 0``: fully extended); ``R_x(theta4)`` applied to the forearm ``(0, b, 0)`` bends it
towards ``-z``, i.e. anteriorly. Forward kinematics of one arm (shoulder ``s``)::

    elbow = s + R_b R(theta1..3) (0, a, 0)
    hand  = elbow + R_b R(theta1..3) R_x(theta4) (0, b, 0)

with ``R(theta1..3)`` the rotation of the axis-angle vector ``(theta1, theta2, theta3)`` and ``R_b``
the base rotation, ``R_b = R_y(psi) R_x(phi) R_z(rho)`` for ``base_euler = (psi, phi, rho)``
(intrinsic ``"yxz"``: turn about the body's vertical axis, then bow forward/backward about the
left-right axis, then lean sideways). The shoulders sit at ``head + R_b (default + offset)``.

Geometry. The upper arm and the forearm are truncated cones with circular cross-sections, the
head and the hands are spheres. :func:`truncated_cone_contour` gives the exact occluding contour
(the two contour generators) of a truncated cone seen from a camera centre, :func:`sphere_contour`
that of a sphere; :func:`arm_contour_points` samples both segments of one arm for the edge cue
(paper A, Eq. 1).

Every function is written for one example (one pose, one particle) and is jittable, vmappable and
differentiable with finite gradients at degenerate inputs.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Bool, Float

from ._rotations import (
    axis_angle_to_matrix,
    euler_to_matrix,
    normalize,
    safe_arccos,
    safe_norm,
    safe_sqrt,
)

BASE_EULER_ORDER = "yxz"
"""Intrinsic Euler order of the base rotation: ``R_b = R_y(e0) R_x(e1) R_z(e2)``."""

POINT_NAMES = ("head", "l_shoulder", "l_elbow", "l_hand", "r_shoulder", "r_elbow", "r_hand")
"""Order of the rows of :func:`upper_body_points`."""

# ----------------------------------------------------------------------------- dimensions

# Segment lengths as fractions of body height H: Winter, "Biomechanics and Motor Control of Human
# Movement" (4th ed., 2009), Fig. 4.1 (segment lengths after Drillis and Contini, 1966).
WINTER_UPPER_ARM = 0.186  # shoulder (glenohumeral) to elbow
WINTER_FOREARM = 0.146  # elbow to wrist
WINTER_HAND = 0.108  # wrist to finger tip
WINTER_BIACROMIAL = 0.259  # shoulder width
WINTER_HEAD_HEIGHT = 0.130  # vertex to chin (1 - 0.870)
WINTER_SHOULDER_HEIGHT = 0.818  # acromion height above the floor
# Radii: Winter's table has none. These are rounded from typical adult circumferences / breadths
# (upper arm at the axilla ~35 cm, elbow ~27 cm, wrist ~17 cm, head breadth ~15.5 cm, hand breadth
# ~8.8 cm; anthropometric surveys such as ANSUR II), divided by 2 pi (or 2) and by H = 1.75 m.
RADIUS_SHOULDER = 0.031
RADIUS_ELBOW = 0.025
RADIUS_WRIST = 0.016
RADIUS_HEAD = 0.044
RADIUS_HAND = 0.025
# Adaptive shoulder-offset cuboid (Section VI gives no numbers). The glenohumeral centre moves with
# the shoulder girdle: with a clavicle of ~0.086 H, ~30 deg of elevation lifts it by ~0.043 H,
# +-20 deg of protraction/retraction moves it by ~+-0.03 H, depression (~10 deg) and the error of
# the head-inferred default account for ~0.03 H downwards and ~+-0.03 H sideways (a 10 deg turn of
# the torso moves a shoulder by 0.13 H sin(10 deg) = 0.023 H in depth). y is DOWN, so "up" is -y.
OFFSET_MIN = (-0.03, -0.04, -0.03)
OFFSET_MAX = (0.03, 0.03, 0.03)


_VECTOR_FIELDS = (
    "left_shoulder", "right_shoulder", "left_offset_min", "left_offset_max", "right_offset_min",
    "right_offset_max",
)  # fmt: skip


class HumanBodyDimensions(eqx.Module):
    """Segment lengths, radii and shoulder geometry of one subject (metres, body frame).

    Build it with :meth:`from_height`; every field can be overridden there. The chain of one arm
    is shoulder -> elbow (length ``a``) -> hand point (length ``b``), the hand point being the
    centre of the hand sphere (what a skin-colour hand tracker measures), placed
    ``hand_centre_offset`` beyond the wrist along the forearm axis:
    ``b = forearm_length + hand_centre_offset``.
    """

    height: Float[Array, ""]
    """Body height H."""
    upper_arm_length: Float[Array, ""]
    """a: shoulder to elbow (0.186 H)."""
    forearm_length: Float[Array, ""]
    """Elbow to wrist (0.146 H); the forearm cone spans it."""
    hand_centre_offset: Float[Array, ""]
    """Wrist to the hand point along the forearm axis (half the hand length, 0.054 H)."""
    shoulder_radius: Float[Array, ""]
    """Upper-arm cone radius at the shoulder."""
    elbow_radius: Float[Array, ""]
    """Cone radius at the elbow (upper arm and forearm)."""
    wrist_radius: Float[Array, ""]
    """Forearm cone radius at the wrist."""
    head_radius: Float[Array, ""]
    """Radius of the head sphere (centred at the root)."""
    hand_radius: Float[Array, ""]
    """Radius of the hand spheres (centred at the hand points)."""
    left_shoulder: Float[Array, " 3"]
    """Default left shoulder relative to the head centre, body frame (x = subject's left)."""
    right_shoulder: Float[Array, " 3"]
    """Default right shoulder relative to the head centre, body frame."""
    left_offset_min: Float[Array, " 3"]
    """Lower corner of the left shoulder-offset cuboid (Section VI)."""
    left_offset_max: Float[Array, " 3"]
    """Upper corner of the left shoulder-offset cuboid."""
    right_offset_min: Float[Array, " 3"]
    """Lower corner of the right shoulder-offset cuboid."""
    right_offset_max: Float[Array, " 3"]
    """Upper corner of the right shoulder-offset cuboid."""

    def __check_init__(self):
        for name in _VECTOR_FIELDS:
            shape = jnp.shape(getattr(self, name))
            if shape[-1:] != (3,):
                raise ValueError(f"HumanBodyDimensions.{name} must have shape (3,), got {shape}")
        # Algorithm 2 needs a, b > 0 (checked here, once, for concrete values: the tracker's hot
        # loop then runs it unchecked)
        for name, value in (("upper_arm_length", self.a), ("forearm_length + hand_centre_offset", self.b)):
            if not isinstance(value, jax.core.Tracer) and not bool(jnp.all(jnp.asarray(value) > 0)):
                raise ValueError(f"HumanBodyDimensions.{name} must be > 0, got {value}")

    @property
    def a(self) -> Array:
        """Upper-arm length of Algorithm 2."""
        return self.upper_arm_length

    @property
    def b(self) -> Array:
        """Forearm length of Algorithm 2: elbow to hand point."""
        return self.forearm_length + self.hand_centre_offset

    @classmethod
    def from_height(cls, height: float | ArrayLike = 1.75, **overrides: Any) -> HumanBodyDimensions:
        """Dimensions scaled from body height ``height`` (m); keyword arguments replace fields.

        Lengths follow Winter (2009), Fig. 4.1; the head centre is placed half the head height
        (0.130 H) below the vertex, the shoulders at acromion height (0.818 H) and half the
        biacromial width (0.259 H) to each side, in the frontal plane of the head centre.

        Raises:
            ValueError: for a non-positive height, an unknown field name or a wrongly shaped value.
        """
        h_np = np.asarray(height) if not isinstance(height, jax.core.Tracer) else None
        if h_np is not None and (h_np.shape != () or not np.all(h_np > 0)):
            raise ValueError(
                f"HumanBodyDimensions: height must be a positive scalar, got {height!r}"
            )
        names = [f.name for f in dataclasses.fields(cls)]
        unknown = sorted(set(overrides) - set(names))
        if unknown:
            raise ValueError(f"HumanBodyDimensions: unknown field(s) {unknown}; fields are {names}")
        h = jnp.asarray(height, dtype=float)
        drop = WINTER_SHOULDER_HEIGHT - (1.0 - 0.5 * WINTER_HEAD_HEIGHT)  # < 0: below the head
        half_width = 0.5 * WINTER_BIACROMIAL
        vals: dict[str, Array] = dict(
            height=h,
            upper_arm_length=WINTER_UPPER_ARM * h,
            forearm_length=WINTER_FOREARM * h,
            hand_centre_offset=0.5 * WINTER_HAND * h,
            shoulder_radius=RADIUS_SHOULDER * h,
            elbow_radius=RADIUS_ELBOW * h,
            wrist_radius=RADIUS_WRIST * h,
            head_radius=RADIUS_HEAD * h,
            hand_radius=RADIUS_HAND * h,
            left_shoulder=jnp.array([half_width, -drop, 0.0]) * h,
            right_shoulder=jnp.array([-half_width, -drop, 0.0]) * h,
            left_offset_min=jnp.array(OFFSET_MIN) * h,
            left_offset_max=jnp.array(OFFSET_MAX) * h,
            # mirrored in x (symmetric by default)
            right_offset_min=jnp.array([-OFFSET_MAX[0], OFFSET_MIN[1], OFFSET_MIN[2]]) * h,
            right_offset_max=jnp.array([-OFFSET_MIN[0], OFFSET_MAX[1], OFFSET_MAX[2]]) * h,
        )
        for k, v in overrides.items():
            v = jnp.asarray(v, dtype=float)
            if v.shape != vals[k].shape:
                raise ValueError(
                    f"HumanBodyDimensions.{k} must have shape {vals[k].shape}, got {v.shape}"
                )
            vals[k] = v
        return cls(**vals)


# ----------------------------------------------------------------------------- pose


class UpperBodyPose(eqx.Module):
    """One configuration of the 14-DoF model plus the two adaptive shoulder offsets (20 numbers).

    Arm vectors are ``(theta1, theta2, theta3, theta4)``: shoulder axis-angle and elbow angle, the
    output of :func:`kinematics.arm_inverse_kinematics`.
    """

    head: Float[Array, " 3"]
    """Head centre (the root of the chain), in the measurement (camera) frame."""
    base_euler: Float[Array, " 3"]
    """Base rotation, intrinsic Euler angles in :data:`BASE_EULER_ORDER`."""
    left_arm: Float[Array, " 4"]
    """Left shoulder axis-angle (3) and elbow angle (1, <= 0)."""
    right_arm: Float[Array, " 4"]
    """Right shoulder axis-angle (3) and elbow angle (1, <= 0)."""
    left_shoulder_offset: Float[Array, " 3"]
    """Adaptive left shoulder offset, body frame."""
    right_shoulder_offset: Float[Array, " 3"]
    """Adaptive right shoulder offset, body frame."""

    _SIZES = (3, 3, 4, 4, 3, 3)

    def __check_init__(self):
        for name, n in zip(
            ("head", "base_euler", "left_arm", "right_arm", "left_shoulder_offset",
             "right_shoulder_offset"), self._SIZES):  # fmt: skip
            shape = jnp.shape(getattr(self, name))
            if shape[-1:] != (n,):
                raise ValueError(f"UpperBodyPose.{name} must have a last axis of {n}, got {shape}")

    @classmethod
    def zeros(cls, head: ArrayLike = (0.0, 0.0, 0.0)) -> UpperBodyPose:
        """Arms hanging straight, zero base rotation and zero offsets, head at ``head``."""
        z = jnp.zeros
        return cls(jnp.asarray(head, dtype=float), z(3), z(4), z(4), z(3), z(3))

    def to_vector(self) -> Float[Array, " 20"]:
        """``[head, base_euler, left_arm, right_arm, left_offset, right_offset]`` flattened."""
        return jnp.concatenate([
            self.head, self.base_euler, self.left_arm, self.right_arm,
            self.left_shoulder_offset, self.right_shoulder_offset], axis=-1)  # fmt: skip

    @classmethod
    def from_vector(cls, v: Float[ArrayLike, " 20"]) -> UpperBodyPose:
        """Inverse of :meth:`to_vector`."""
        v = jnp.asarray(v)
        if v.shape[-1:] != (20,):
            raise ValueError(f"UpperBodyPose.from_vector needs a last axis of 20, got {v.shape}")
        parts = jnp.split(v, np.cumsum(cls._SIZES)[:-1], axis=-1)
        return cls(*parts)


def base_rotation(base_euler: Float[ArrayLike, " 3"]) -> Float[Array, "3 3"]:
    """``R_b`` from the base Euler angles (intrinsic ``"yxz"``)."""
    return euler_to_matrix(base_euler, BASE_EULER_ORDER)


def _check_shape(name: str, x: Array, shape: tuple[int, ...]) -> None:
    if x.shape != shape:
        raise ValueError(f"{name} must have shape {shape}, got {x.shape}")


def arm_forward_kinematics(
    shoulder: Float[ArrayLike, " 3"],
    R_b: Float[ArrayLike, "3 3"],
    theta: Float[ArrayLike, " 4"],
    a: ArrayLike,
    b: ArrayLike,
) -> tuple[Float[Array, " 3"], Float[Array, " 3"]]:
    """Elbow and hand of one arm (module docstring; the inverse of Algorithm 2).

    Args:
        shoulder: shoulder position s in the measurement frame.
        R_b: base rotation.
        theta: ``(theta1, theta2, theta3)`` shoulder axis-angle and ``theta4`` elbow angle.
        a: upper-arm length. b: forearm length (elbow to hand point).

    Returns:
        ``(elbow, hand)``.
    """
    s, rb, th = jnp.asarray(shoulder), jnp.asarray(R_b), jnp.asarray(theta)
    _check_shape("arm_forward_kinematics: shoulder", s, (3,))
    _check_shape("arm_forward_kinematics: R_b", rb, (3, 3))
    _check_shape("arm_forward_kinematics: theta", th, (4,))
    r = rb @ axis_angle_to_matrix(th[:3])
    elbow = s + a * r[:, 1]
    forearm = jnp.stack([jnp.zeros_like(th[3]), jnp.cos(th[3]), jnp.sin(th[3])])
    return elbow, elbow + b * (r @ forearm)


def shoulder_positions(
    dims: HumanBodyDimensions, pose: UpperBodyPose
) -> tuple[Float[Array, " 3"], Float[Array, " 3"]]:
    """Left and right shoulder: ``head + R_b (default + offset)`` (Sections III and VI)."""
    rb = base_rotation(pose.base_euler)
    left = pose.head + rb @ (dims.left_shoulder + pose.left_shoulder_offset)
    right = pose.head + rb @ (dims.right_shoulder + pose.right_shoulder_offset)
    return left, right


def upper_body_points(dims: HumanBodyDimensions, pose: UpperBodyPose) -> Float[Array, "7 3"]:
    """Forward kinematics: the 7 points of :data:`POINT_NAMES` (head, left arm, right arm).

    Offsets are used as given; clamp them first with :func:`clamp_shoulder_offsets`.
    """
    rb = base_rotation(pose.base_euler)
    ls, rs = shoulder_positions(dims, pose)
    le, lh = arm_forward_kinematics(ls, rb, pose.left_arm, dims.a, dims.b)
    re, rh = arm_forward_kinematics(rs, rb, pose.right_arm, dims.a, dims.b)
    return jnp.stack([pose.head, ls, le, lh, rs, re, rh])


def clamp_shoulder_offsets(dims: HumanBodyDimensions, pose: UpperBodyPose) -> UpperBodyPose:
    """The pose with each shoulder offset clipped to its cuboid (Section VI)."""
    left = jnp.clip(pose.left_shoulder_offset, dims.left_offset_min, dims.left_offset_max)
    right = jnp.clip(pose.right_shoulder_offset, dims.right_offset_min, dims.right_offset_max)
    return eqx.tree_at(
        lambda p: (p.left_shoulder_offset, p.right_shoulder_offset), pose, (left, right)
    )


# ----------------------------------------------------------------------------- contours


def _sample_fractions(n: int, dtype) -> Array:
    if not isinstance(n, int) or n < 1:
        raise ValueError(f"number of contour points n must be a positive int, got {n!r}")
    return (jnp.arange(n, dtype=dtype) + 0.5) / n


def truncated_cone_contour(
    p0: Float[ArrayLike, " 3"],
    p1: Float[ArrayLike, " 3"],
    r0: ArrayLike,
    r1: ArrayLike,
    camera_centre: Float[ArrayLike, " 3"],
    n: int,
) -> tuple[Float[Array, "2 n 3"], Bool[Array, ""]]:
    """Points on the two contour generators of a truncated cone seen from ``camera_centre``.

    The lateral surface is ``P(t, phi) = p0 + t u + r(t) d(phi)``, ``t in [0, L]``, with axis
    ``u = (p1 - p0) / L``, ``r(t) = r0 + k t``, ``k = (r1 - r0) / L`` and ``d(phi)`` a unit vector
    orthogonal to ``u``. Along a ruling (fixed phi) the normal ``N = d - k u`` is constant and
    orthogonal to the ruling, so the tangency condition ``(P - o) . N = 0`` is the same for all of
    its points: the occluding contour of a cone consists exactly of two rulings (no approximation;
    it is not ``+- r n`` unless ``r0 = r1`` and the camera is at infinity). Evaluated at ``t = 0``
    with ``w = p0 - o``, ``w_perp = w - (w . u) u``, ``rho = |w_perp|`` the condition reads::

        rho cos(delta) = k (w . u) - r0,    d = cos(delta) w_perp/rho +- sin(delta) u x w_perp/rho.

    It has two solutions when the camera sees the lateral surface from outside the (infinite)
    cone, ``|k (w . u) - r0| < rho``; otherwise (looking along the axis) there is no contour
    generator, the points collapse onto one ruling and ``valid`` is False. Points are taken at the
    centres of ``n`` equal parts of ``[0, L]`` (so two segments sharing an end do not repeat it).

    Args:
        p0, p1: centres of the two end circles. r0, r1: their radii.
        camera_centre: optical centre o in the same frame.
        n: points per line (static).

    Returns:
        ``(points, valid)``: points ``(2, n, 3)`` (line ``+`` then line ``-``) and a flag.
    """
    p0, p1, o = jnp.asarray(p0), jnp.asarray(p1), jnp.asarray(camera_centre)
    for name, x in (("p0", p0), ("p1", p1), ("camera_centre", o)):
        _check_shape(f"truncated_cone_contour: {name}", x, (3,))
    axis = p1 - p0
    length = safe_norm(axis)
    u = normalize(axis)
    length_safe = jnp.where(length > 0, length, 1.0)
    k = (r1 - r0) / length_safe
    w = p0 - o
    wu = jnp.dot(w, u)
    w_perp = w - wu * u
    rho = safe_norm(w_perp)
    rho_safe = jnp.where(rho > 0, rho, 1.0)
    q = k * wu - r0
    valid = (jnp.abs(q) < rho) & (length > 0)
    cos_d = q / rho_safe
    delta = safe_arccos(cos_d)
    e1 = w_perp / rho_safe
    e2 = jnp.cross(u, e1)
    d_plus = jnp.cos(delta) * e1 + jnp.sin(delta) * e2
    d_minus = jnp.cos(delta) * e1 - jnp.sin(delta) * e2
    t = _sample_fractions(n, p0.dtype) * length  # (n,)
    r = r0 + (r1 - r0) * (t / length_safe)
    base = p0 + t[:, None] * u
    pts = jnp.stack([base + r[:, None] * d_plus, base + r[:, None] * d_minus])
    return pts, valid


def sphere_contour(
    centre: Float[ArrayLike, " 3"], radius: ArrayLike, camera_centre: Float[ArrayLike, " 3"], n: int
) -> tuple[Float[Array, "n 3"], Bool[Array, ""]]:
    """``n`` points on the occluding contour of a sphere seen from ``camera_centre``.

    The contour is the circle of tangency ``{P : |P - c| = r, (P - o) . (P - c) = 0}``: centre
    ``c + (r^2 / D) v``, radius ``r sqrt(1 - r^2 / D^2)``, in the plane orthogonal to
    ``v = (o - c) / D``, ``D = |o - c|``. Points start at the direction of ``v x y`` (``v x x`` when
    ``v`` is nearly vertical) and turn right-handed about ``v``. ``valid`` is False when the camera
    is inside the sphere.
    """
    c, o = jnp.asarray(centre), jnp.asarray(camera_centre)
    _check_shape("sphere_contour: centre", c, (3,))
    _check_shape("sphere_contour: camera_centre", o, (3,))
    if not isinstance(n, int) or n < 1:
        raise ValueError(f"number of contour points n must be a positive int, got {n!r}")
    dist = safe_norm(o - c)
    v = normalize(o - c)
    dist_safe = jnp.where(dist > 0, dist, 1.0)
    ratio = radius / dist_safe
    valid = dist > radius
    centre_c = c + radius * ratio * v
    rad_c = radius * safe_sqrt(1.0 - ratio * ratio)
    ref = jnp.where(jnp.abs(v[1]) < 0.9, jnp.array([0.0, 1.0, 0.0]), jnp.array([1.0, 0.0, 0.0]))
    e1 = normalize(jnp.cross(v, ref))
    e2 = jnp.cross(v, e1)
    ang = 2.0 * math.pi * jnp.arange(n, dtype=c.dtype) / n
    pts = centre_c + rad_c * (jnp.cos(ang)[:, None] * e1 + jnp.sin(ang)[:, None] * e2)
    return pts, valid


def arm_contour_points(
    dims: HumanBodyDimensions,
    shoulder: Float[ArrayLike, " 3"],
    elbow: Float[ArrayLike, " 3"],
    hand: Float[ArrayLike, " 3"],
    camera_centre: Float[ArrayLike, " 3"],
    n: int,
) -> tuple[Float[Array, "4 n 3"], Bool[Array, " 4"]]:
    """Contour points of one arm: upper-arm lines (rows 0, 1) and forearm lines (rows 2, 3).

    The upper arm is the cone shoulder (``shoulder_radius``) -> elbow (``elbow_radius``); the
    forearm the cone elbow (``elbow_radius``) -> wrist (``wrist_radius``), the wrist lying
    ``forearm_length`` from the elbow towards the hand point. Vmap over particles at the call site.

    Returns:
        ``(points, valid)`` of shapes ``(4, n, 3)`` and ``(4,)``.
    """
    s, e, h = jnp.asarray(shoulder), jnp.asarray(elbow), jnp.asarray(hand)
    wrist = e + dims.forearm_length * normalize(h - e)
    up, up_ok = truncated_cone_contour(s, e, dims.shoulder_radius, dims.elbow_radius,
                                       camera_centre, n)  # fmt: skip
    lo, lo_ok = truncated_cone_contour(e, wrist, dims.elbow_radius, dims.wrist_radius,
                                       camera_centre, n)  # fmt: skip
    return jnp.concatenate([up, lo]), jnp.stack([up_ok, up_ok, lo_ok, lo_ok])
