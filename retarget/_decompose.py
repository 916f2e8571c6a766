"""Rotations split onto the axes of a joint group (generalised Euler / Davenport angles).

Paper B (Sec. IV): "due to differences in the Euler conventions ... a conversion module has to be
implemented for each of the systems". A ball joint of the MMM is a chain of three revolute joints
(x, z, y); a robot shoulder is another chain of three (ARMAR-IIIb: x, y, z); a BVH joint is a
rotation matrix. All three meet here: given the axes ``n1, n2, n3`` of a chain of three revolute
joints at its reference pose (all in one frame) and a rotation ``R`` of the distal segment relative
to that pose, find the angles with

    R = Rot(n1, t1) Rot(n2, t2) Rot(n3, t3)

(the product of exponentials in the space form: the axes are those of the reference pose). For
``n1 _|_ n2`` and ``n2 _|_ n3`` this has a closed form (Davenport angles): ``n1 . R n3 =
n1 . Rot(n2, t2) n3 = A cos t2 + B sin t2`` with ``A = n1 . n3``, ``B = n1 . (n2 x n3)`` and
``A^2 + B^2 = 1``, so ``t2 = atan2(B, A) +- arccos(n1 . R n3)``: two branches. ``t1`` turns
``Rot(n2, t2) n3`` onto ``R n3`` about ``n1``; ``t3`` is read off the remaining rotation
``Rot(n2, -t2) Rot(n1, -t1) R`` about ``n3`` (exact also at gimbal lock, where ``t1`` is set to 0).
The branch is picked by the joint limits (smallest total violation, then the smaller angles).

Two-joint groups (an MMM elbow x, z; a wrist x, y) use the same split with a virtual third axis
``n3 = n1 x n2`` and drop its angle (a least-violation projection of a 3-DoF rotation onto 2 DoF).
"""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Float

from kinematics import rotation_about_axis, safe_arccos


PERPENDICULAR_TOLERANCE = 1e-6
"""|cos| allowed between consecutive axes of a three-joint group (they must be perpendicular)."""


def check_group_axes(axes: Float[ArrayLike, "N 3"], what: str) -> np.ndarray:
    """Validate the axes of a 2- or 3-joint group for :func:`group_angles`.

    Args:
        axes: unit axes (rows) of the group's joints at the reference pose, in one frame.
        what: a label for the error message (the joints' names).

    Returns:
        The axes as a float64 NumPy array, each normalised.

    Raises:
        ValueError: a wrong shape, a zero axis, or consecutive axes that are not perpendicular.
    """
    a = np.asarray(axes, dtype=np.float64)
    if a.ndim != 2 or a.shape[1] != 3 or a.shape[0] not in (2, 3):
        raise ValueError(f"{what}: a rotation group needs 2 or 3 axes of 3 components, got {a.shape}")
    norms = np.linalg.norm(a, axis=1)
    if np.any(norms < 1e-12):
        raise ValueError(f"{what}: a joint axis is zero")
    a = a / norms[:, None]
    for k in range(a.shape[0] - 1):
        c = float(abs(a[k] @ a[k + 1]))
        if c > PERPENDICULAR_TOLERANCE:
            raise ValueError(
                f"{what}: consecutive joint axes must be perpendicular at the reference pose for "
                f"the rotation split, got an angle of {np.degrees(np.arccos(min(c, 1.0))):.3f} deg "
                f"from parallel between axes {k} and {k + 1}; map these joints one by one "
                "(linear entries) instead"
            )
    return a


def _wrap_into(angle: Array, lower: Array, upper: Array) -> Array:
    """The 2 pi-equivalent of ``angle`` nearest the centre of [lower, upper] (finite bounds)."""
    lo = jnp.where(jnp.isfinite(lower), lower, -jnp.pi)
    hi = jnp.where(jnp.isfinite(upper), upper, jnp.pi)
    centre = 0.5 * (lo + hi)
    return angle - 2.0 * jnp.pi * jnp.round((angle - centre) / (2.0 * jnp.pi))


def _violation(angles: Array, lower: Array, upper: Array) -> Array:
    return jnp.sum(jnp.maximum(lower - angles, 0.0) + jnp.maximum(angles - upper, 0.0), axis=-1)


def _rot(n: Array, t: Array) -> Array:
    """Rodrigues rotation about the unit axis n (no normalisation: the axes are unit)."""
    z = jnp.zeros((), n.dtype)
    k = jnp.stack([jnp.stack([z, -n[2], n[1]]), jnp.stack([n[2], z, -n[0]]), jnp.stack([-n[1], n[0], z])])
    return jnp.eye(3, dtype=n.dtype) + jnp.sin(t) * k + (1.0 - jnp.cos(t)) * (k @ k)


def _signed(u: Array, v: Array, n: Array) -> Array:
    """Signed angle turning u onto v about the unit axis n (components along n ignored)."""
    y = jnp.dot(jnp.cross(u, v), n)
    x = jnp.dot(u, v) - jnp.dot(u, n) * jnp.dot(v, n)
    degenerate = (x == 0) & (y == 0)
    return jnp.where(degenerate, 0.0, jnp.arctan2(y, jnp.where(degenerate, 1.0, x)))


def _three_axis_branch(r: Array, n1: Array, n2: Array, n3: Array, t2: Array) -> Array:
    u = _rot(n2, t2) @ n3
    t1 = _signed(u, r @ n3, n1)
    rest = _rot(n2, -t2) @ _rot(n1, -t1) @ r  # = Rot(n3, t3)
    t3 = _signed(n2, rest @ n2, n3)
    return jnp.stack([t1, t2, t3])


def _split3(r: Array, axes3: Array, lower: Array, upper: Array, keep: Array) -> Array:
    """Both Davenport branches on three perpendicular-in-sequence axes, the better one returned.

    ``keep`` (3,) marks the real joints: a two-joint group passes its virtual third axis with
    ``keep[2] = 0`` and infinite limits, so that the virtual angle plays no part in the choice.
    """
    n1, n2, n3 = axes3[0], axes3[1], axes3[2]
    a = jnp.dot(n1, n3)
    b = jnp.dot(n1, jnp.cross(n2, n3))
    phi = jnp.arctan2(b, a)
    d = jnp.clip(n1 @ r @ n3, -1.0, 1.0)
    acos = safe_arccos(d)
    branches = jnp.stack(
        [_three_axis_branch(r, n1, n2, n3, phi + acos), _three_axis_branch(r, n1, n2, n3, phi - acos)]
    )
    branches = _wrap_into(branches, lower, upper)
    viol = _violation(branches, lower, upper)
    size = jnp.sum(keep * branches * branches, axis=-1)
    # prefer the feasible (least violating) branch, then the one nearer the reference pose
    second = (viol[1] < viol[0] - 1e-12) | ((jnp.abs(viol[1] - viol[0]) <= 1e-12) & (size[1] < size[0]))
    return jnp.where(second, branches[1], branches[0])


def pad_group(axes: Float[ArrayLike, "N 3"], lower: Float[ArrayLike, " N"], upper: Float[ArrayLike, " N"]):
    """(axes [3, 3], lower [3], upper [3], keep [3]) of a 2- or 3-joint group for :func:`_split3`."""
    axes = jnp.asarray(axes)
    axes = axes / jnp.linalg.norm(axes, axis=-1, keepdims=True)
    lower, upper = jnp.asarray(lower, axes.dtype), jnp.asarray(upper, axes.dtype)
    if axes.shape[0] == 3:
        return axes, lower, upper, jnp.ones(3, axes.dtype)
    inf = jnp.full((1,), jnp.inf, axes.dtype)
    return (jnp.concatenate([axes, jnp.cross(axes[0], axes[1])[None]], 0), jnp.concatenate([lower, -inf]),
            jnp.concatenate([upper, inf]), jnp.array([1.0, 1.0, 0.0], axes.dtype))  # fmt: skip


def group_angles(
    r: Float[ArrayLike, "3 3"],
    axes: Float[ArrayLike, "N 3"],
    lower: Float[ArrayLike, " N"] | None = None,
    upper: Float[ArrayLike, " N"] | None = None,
) -> Float[Array, " N"]:
    """Angles of a 2- or 3-joint chain whose product of rotations is (closest to) ``r``.

    Args:
        r: the rotation of the distal segment relative to the chain's reference pose, in the frame
            of ``axes``.
        axes: the chain's joint axes at the reference pose (rows; consecutive ones perpendicular,
            see :func:`check_group_axes`).
        lower, upper: joint limits used to pick the branch (and the 2 pi representative); default
            unlimited.

    Returns:
        The angles (N,), each in the 2 pi branch nearest its limits' centre. For N = 3 the product
        reproduces ``r`` exactly; for N = 2 the third (virtual) angle is dropped.
    """
    r = jnp.asarray(r)
    axes = jnp.asarray(axes, dtype=r.dtype)
    n = axes.shape[0]
    lower = jnp.full((n,), -jnp.inf, r.dtype) if lower is None else jnp.asarray(lower, r.dtype)
    upper = jnp.full((n,), jnp.inf, r.dtype) if upper is None else jnp.asarray(upper, r.dtype)
    a3, lo3, hi3, keep = pad_group(axes, lower, upper)
    return _split3(r, a3, lo3, hi3, keep)[:n]


def group_rotation(angles: Float[ArrayLike, " N"], axes: Float[ArrayLike, "N 3"]) -> Float[Array, "3 3"]:
    """Rot(n1, t1) Rot(n2, t2) [Rot(n3, t3)]: the inverse of :func:`group_angles` for N = 3."""
    angles = jnp.asarray(angles)
    axes = jnp.asarray(axes, dtype=angles.dtype)
    out = jnp.eye(3, dtype=angles.dtype)
    for k in range(axes.shape[0]):
        out = out @ rotation_about_axis(axes[k], angles[k])
    return out
