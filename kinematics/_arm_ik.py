"""Analytic inverse kinematics of the redundant human arm (Azad et al. 2008, paper A, Algorithm 2).

Given the shoulder ``s``, the hand ``h``, the upper-arm and forearm lengths ``a`` and ``b`` and the
base rotation ``R_b``, the elbow lies on a circle about the shoulder-hand line; the angle ``alpha``
picks a point on it, and Algorithm 2 returns the shoulder axis-angle ``(theta1, theta2, theta3)``
and the elbow angle ``theta4 = gamma - pi <= 0`` that put the elbow there and the hand on ``h``. The
frame and the forward kinematics are those of :mod:`kinematics._human_model` (x = the subject's
left, y = down, z = the subject's back; arm hanging along +y at zero rotation).

The steps are implemented as printed, read as follows:

* step 8 uses ``sign(c_z)`` with ``sign(0) = +1`` (so that ``|u2| = |c|`` also for ``c_z = 0``);
* step 10's axis, printed ``(c, 1, 0)^T``, is an OCR error for ``(0, 1, 0)^T``;
* step 6's gamma is evaluated as what the text calls it, "the angle between -a and b" (the
  vectors of steps 13-14, :func:`kinematics.angle_between`), which equals the arccos of step 6 in
  exact arithmetic. Near a degenerate triangle (``|c|`` at ``|a - b|``) the two arccos of steps 5
  and 6 each carry ~1e-8 rad of rounding noise (``arccos(1 - eps) ~ sqrt(2 eps)``) and, computed
  independently, would leave the hand up to ~6e-9 m off; taken from the same vectors, gamma is
  consistent with beta and the hand lands on the target to rounding error;
* ``Angle(u1, u2, axis)`` is the signed angle turning u1 to u2 about ``axis``
  (:func:`kinematics.signed_angle`) and ``Rotate(v, axis, angle)`` is
  :func:`kinematics.rotate_about_axis`;
* step 11 rotates about ``c / |c|`` (``+y`` when the hand is at the shoulder and ``a = b``), and
  step 17's rotation is evaluated in the closed form ``I + K + K^2 / (1 + cos)`` of the same
  axis-angle rotation, which keeps exact, finite derivatives where the upper arm hangs straight
  down (``u1 x u2 = 0``).

Clamps, arccos and all angles have finite gradients everywhere (``safe_arccos``, ``safe_sqrt``,
double ``where``); at the degenerate points (fully folded or straight arm, hand on the y axis)
they are the one-sided or zero values of those helpers.

The meaning of alpha. ``alpha = 0`` is the reference ``n0`` of steps 7-10: the vector
``(0, 0, -a sin(beta))`` carried along by the two rotations (about x into the sagittal plane, then
about y) that take ``(0, |c|, 0)`` to ``c``. In this frame ``-z`` is anterior, so for a hand hanging
below the shoulder ``n0`` puts the elbow in FRONT of the shoulder-hand line, and alpha turns the
elbow right-handedly about ``c``: for a hanging or forward-reaching LEFT arm ``alpha = -pi/2`` puts
the elbow laterally (+x), ``alpha = +pi/2`` medially (towards the body).

The paper's bounds (left ``[-0.2, pi]``, right ``[-pi, 0.2]``) are human-like only in a frame
whose ``-z`` is posterior: x = the subject's RIGHT, y = down, z = front, which is this frame
turned by pi about y. Algorithm 2 run in that frame with ``alpha`` places the elbow at exactly the
physical point that it reaches here with ``alpha + pi`` (tested), so the bounds that
keep the paper's arcs are the printed ones plus pi: :data:`ALPHA_BOUNDS_LEFT` ``[-pi - 0.2, 0]``
and :data:`ALPHA_BOUNDS_RIGHT` ``[0, pi + 0.2]`` (each arc runs from the elbow behind the arm,
0.2 rad past it towards the body, through the lateral side, to the front). The printed values are
kept as :data:`PAPER_ALPHA_BOUNDS_LEFT` and :data:`PAPER_ALPHA_BOUNDS_RIGHT`; used in this frame
unshifted they would put a left elbow on the medial half of the circle.

A property of the printed algorithm: because of ``sign(c_z)`` in step 8, ``n0`` turns by pi when
the hand crosses the frontal plane of the shoulder (``c_z = 0``) with ``c_x != 0``, so the same
alpha names opposite elbow positions just in front of and just behind that plane.
"""

from __future__ import annotations

import math

import equinox as eqx
import jax.numpy as jnp
from jaxtyping import Array, ArrayLike, Float

from ._rotations import (
    angle_between,
    elementary_rotation,
    matrix_to_axis_angle,
    rotate_about_axis,
    safe_arccos,
    safe_norm,
    safe_sqrt,
    signed_angle,
)

REACH_FRACTION = 0.95
"""Step 2: a hand farther than ``0.95 (a + b)`` is pulled back to that distance."""

PAPER_ALPHA_BOUNDS_LEFT = (-0.2, math.pi)
"""alpha bounds of the person's left arm as printed (paper's frame, see the module docstring)."""
PAPER_ALPHA_BOUNDS_RIGHT = (-math.pi, 0.2)
"""alpha bounds of the person's right arm as printed (paper's frame)."""
PAPER_FRAME_ALPHA_SHIFT = math.pi
"""alpha here = alpha in the paper's frame + this, for the same physical elbow."""
ALPHA_BOUNDS_LEFT = (PAPER_ALPHA_BOUNDS_LEFT[0] - math.pi, PAPER_ALPHA_BOUNDS_LEFT[1] - math.pi)
"""alpha bounds of the subject's left arm in this package's frame: ``[-pi - 0.2, 0]``."""
ALPHA_BOUNDS_RIGHT = (PAPER_ALPHA_BOUNDS_RIGHT[0] + math.pi, PAPER_ALPHA_BOUNDS_RIGHT[1] + math.pi)
"""alpha bounds of the subject's right arm in this package's frame: ``[0, pi + 0.2]``."""


def alpha_bounds(side: str) -> tuple[float, float]:
    """``(alpha_min, alpha_max)`` for ``side`` ``"left"`` or ``"right"`` (the subject's arm)."""
    if side == "left":
        return ALPHA_BOUNDS_LEFT
    if side == "right":
        return ALPHA_BOUNDS_RIGHT
    raise ValueError(f"side must be 'left' or 'right', got {side!r}")


_EX = (1.0, 0.0, 0.0)
_EY = (0.0, 1.0, 0.0)


def _check_inputs(fn: str, **arrays: Array) -> None:
    want = {"R_b": (3, 3), "s": (3,), "h": (3,), "elbow": (3,), "a": (), "b": (), "alpha": ()}
    for name, x in arrays.items():
        if x.shape != want[name]:
            raise ValueError(f"{fn}: {name} must have shape {want[name]}, got {x.shape}")


def _rotation_taking_y_to(u: Float[Array, " 3"]) -> Float[Array, "3 3"]:
    """Step 17: R_e = RotationMatrixAxisAngle(e_y x u, Angle(e_y, u, e_y x u)) for a unit u.

    The smallest rotation taking e_y to u, ``I + K + K^2 / (1 + u_y)`` with ``K = [e_y x u]_x``;
    ``1 / (1 + u_y)`` is evaluated as ``(1 - u_y) / (u_x^2 + u_z^2)`` for ``u_y < 0`` (no
    cancellation). Smooth, with exact derivatives, at ``u = e_y``; for ``u = -e_y`` (undefined
    axis) it is the rotation by pi about x.
    """
    ux, uy, uz = u[0], u[1], u[2]
    s2 = ux * ux + uz * uz
    neg = uy < 0
    anti = neg & (s2 <= 0)
    denom = jnp.where(neg, s2 / jnp.where(neg, 1.0 - uy, 1.0), 1.0 + uy)
    inv = 1.0 / jnp.where(anti, 1.0, denom)
    o = jnp.zeros_like(ux)
    k = jnp.stack([jnp.stack([o, ux, o]), jnp.stack([-ux, o, -uz]), jnp.stack([o, uz, o])])
    r = jnp.eye(3, dtype=u.dtype) + k + (k @ k) * inv
    flip = jnp.diag(jnp.array([1.0, -1.0, -1.0], dtype=u.dtype))
    return jnp.where(anti, flip, r)


class _Circle(eqx.Module):
    c: Array  # clamped hand vector in the base frame (steps 1-3)
    norm: Array  # |c| (step 4)
    direction: Array  # c / |c| (e_y for c = 0)
    beta: Array  # step 5
    n0: Array  # steps 7-10


def _circle(c: Array, a: Array, b: Array, reach_fraction: float | None) -> _Circle:
    """Steps 2-10 for the hand vector ``c = R_b^T (h - s)`` (no clamp for reach_fraction None)."""
    ex, ey = jnp.array(_EX, dtype=c.dtype), jnp.array(_EY, dtype=c.dtype)
    norm = safe_norm(c)
    nz = norm > 0
    direction = jnp.where(nz, c / jnp.where(nz, norm, 1.0), ey)
    if reach_fraction is not None:
        # steps 2 then 3 (in that order: the lower bound wins if they cross)
        norm = jnp.maximum(jnp.minimum(norm, reach_fraction * (a + b)), jnp.abs(a - b))
        c = norm * direction
    nz = norm > 0
    norm_safe = jnp.where(nz, norm, 1.0)
    cos_beta = jnp.where(nz, (a * a + norm * norm - b * b) / (2.0 * a * norm_safe), 0.0)
    beta = safe_arccos(cos_beta)  # step 5
    u1 = norm * ey  # step 7
    sign_z = jnp.where(c[2] >= 0, 1.0, -1.0)  # sign(0) = +1
    u2 = jnp.stack([jnp.zeros_like(norm), c[1], sign_z * safe_sqrt(c[0] ** 2 + c[2] ** 2)])  # 8
    canon = jnp.stack([jnp.zeros_like(norm), jnp.zeros_like(norm), -a * jnp.sin(beta)])
    n0 = rotate_about_axis(canon, ex, signed_angle(u1, u2, ex))  # step 9
    n0 = rotate_about_axis(n0, ey, signed_angle(u2, c, ey))  # step 10, axis (0, 1, 0)
    return _Circle(c, norm, direction, beta, n0)


def _angles(circle: _Circle, a: Array, b: Array, alpha: Array) -> Float[Array, " 4"]:
    """Steps 11-21."""
    n = rotate_about_axis(circle.n0, circle.direction, alpha)  # step 11 (axis c)
    m = circle.direction * (a * jnp.cos(circle.beta))  # step 12
    av = m + n  # step 13
    bv = circle.c - av  # step 14
    # step 6: gamma, "the angle between -a and b", from the vectors of steps 13-14 (module doc)
    gamma = angle_between(-av, bv)
    u2 = av / jnp.where(safe_norm(av) > 0, safe_norm(av), 1.0)  # steps 15-16
    r_e = _rotation_taking_y_to(u2)  # step 17
    t = gamma - math.pi
    forearm = jnp.stack([jnp.zeros_like(t), b * jnp.cos(t), b * jnp.sin(t)])  # R_x(t) (0, b, 0)
    phi = signed_angle(r_e @ forearm, bv, av)  # step 18
    r = r_e @ elementary_rotation(1, phi)  # step 19
    return jnp.concatenate([matrix_to_axis_angle(r), t[None]])  # steps 20-21


def arm_inverse_kinematics(
    R_b: Float[ArrayLike, "3 3"],
    s: Float[ArrayLike, " 3"],
    h: Float[ArrayLike, " 3"],
    a: ArrayLike,
    b: ArrayLike,
    alpha: ArrayLike,
    *,
    reach_fraction: float = REACH_FRACTION,
    check: bool = True,
) -> Float[Array, " 4"]:
    """Algorithm 2, ComputeInverseKinematics(R_b, s, h, a, b, alpha) -> theta1..theta4.

    Args:
        R_b: base rotation from the frame s and h are measured in.
        s: shoulder position. h: hand position.
        a: upper-arm length. b: forearm length (elbow to hand point), ``a, b > 0``.
        alpha: angle of the elbow on its circle (module docstring; bounds :func:`alpha_bounds`).
        reach_fraction: the 0.95 of step 2 (static).
        check: raise at run time unless ``a, b > 0`` (``eqx.error_if``). Its host callback keeps
            a compiled program out of JAX's persistent compilation cache, so hot loops whose
            lengths are validated already (:class:`kinematics.HumanBodyDimensions`) pass False.

    Returns:
        ``(theta1, theta2, theta3, theta4)``: shoulder axis-angle (angle in [0, pi]) and elbow
        angle ``gamma - pi`` in ``[-pi, 0]``. With :func:`kinematics.arm_forward_kinematics` the
        hand reaches ``s + R_b c`` where c is ``R_b^T (h - s)`` clamped to
        ``[|a - b|, reach_fraction (a + b)]`` in length (steps 2-3; ``h = s`` is taken along +y)
        and the elbow lies on the circle at ``alpha``. Vmap over alpha and over particles at the
        call site.
    """
    rb, s, h = jnp.asarray(R_b), jnp.asarray(s), jnp.asarray(h)
    a, b, alpha = jnp.asarray(a, rb.dtype), jnp.asarray(b, rb.dtype), jnp.asarray(alpha, rb.dtype)
    _check_inputs("arm_inverse_kinematics", R_b=rb, s=s, h=h, a=a, b=b, alpha=alpha)
    if check:
        a = eqx.error_if(a, (a <= 0) | (b <= 0), "arm_inverse_kinematics: a and b must be > 0")
    c = rb.T @ (h - s)  # step 1
    return _angles(_circle(c, a, b, reach_fraction), a, b, alpha)


def _from_elbow(rb: Array, s: Array, e: Array, h: Array, check: bool = True) -> tuple[Array, _Circle, Array, Array]:
    """alpha (the angle about c from n0 to the elbow's offset from the axis), circle, a, b."""
    a, b = safe_norm(e - s), safe_norm(h - e)
    if check:
        a = eqx.error_if(a, (a <= 0) | (b <= 0), "the elbow coincides with the shoulder or the hand")
    circle = _circle(rb.T @ (h - s), a, b, None)
    ev = rb.T @ (e - s)
    n_target = ev - jnp.dot(ev, circle.direction) * circle.direction
    return signed_angle(circle.n0, n_target, circle.direction), circle, a, b


def arm_alpha_from_elbow(
    R_b: Float[ArrayLike, "3 3"],
    s: Float[ArrayLike, " 3"],
    elbow: Float[ArrayLike, " 3"],
    h: Float[ArrayLike, " 3"],
    *,
    check: bool = True,
) -> Array:
    """The alpha of Algorithm 2 at which the elbow circle passes through ``elbow``.

    The lengths are those of the given points, ``a = |elbow - s|``, ``b = |h - elbow|``; alpha is
    the signed angle about c from n0 (steps 7-10) to the component of ``R_b^T (elbow - s)``
    orthogonal to c. For a straight arm (elbow on the shoulder-hand line) any alpha fits and 0 is
    returned. ``check``: raise at run time for a zero length (``eqx.error_if``; a host
    callback, see :func:`arm_inverse_kinematics`).
    """
    rb, s, e, h = (jnp.asarray(x) for x in (R_b, s, elbow, h))
    _check_inputs("arm_alpha_from_elbow", R_b=rb, s=s, elbow=e, h=h)
    return _from_elbow(rb, s, e, h, check)[0]


def arm_inverse_kinematics_from_elbow(
    R_b: Float[ArrayLike, "3 3"],
    s: Float[ArrayLike, " 3"],
    elbow: Float[ArrayLike, " 3"],
    h: Float[ArrayLike, " 3"],
) -> Float[Array, " 4"]:
    """theta1..theta4 of an arm whose shoulder, elbow and hand are all known.

    Algorithm 2 with ``a = |elbow - s|``, ``b = |h - elbow|`` and alpha from
    :func:`arm_alpha_from_elbow`, without the clamp of steps 2-3 (the triangle of three measured
    points is always feasible). ``arm_forward_kinematics(s, R_b, theta, a, b)`` returns ``elbow``
    and ``h``. ``elbow = s`` or ``elbow = h`` (a zero length) raises an error.
    """
    rb, s, e, h = (jnp.asarray(x) for x in (R_b, s, elbow, h))
    _check_inputs("arm_inverse_kinematics_from_elbow", R_b=rb, s=s, elbow=e, h=h)
    alpha, circle, a, b = _from_elbow(rb, s, e, h)
    return _angles(circle, a, b, alpha)
