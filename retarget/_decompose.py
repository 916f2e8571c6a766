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

from kinematics import rotation_about_axis, safe_arccos, signed_angle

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


def _three_axis_branch(r: Array, n1: Array, n2: Array, n3: Array, t2: Array) -> Array:
    u = rotation_about_axis(n2, t2) @ n3
    t1 = signed_angle(u, r @ n3, n1)
    rest = rotation_about_axis(n2, -t2) @ rotation_about_axis(n1, -t1) @ r  # = Rot(n3, t3)
    t3 = signed_angle(n2, rest @ n2, n3)
    return jnp.stack([t1, t2, t3])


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
    n1, n2 = axes[0], axes[1]
    n3 = axes[2] if n == 3 else jnp.cross(n1, n2)
    a = jnp.dot(n1, n3)
    b = jnp.dot(n1, jnp.cross(n2, n3))
    phi = jnp.arctan2(b, a)
    d = jnp.clip(n1 @ r @ n3, -1.0, 1.0)
    acos = safe_arccos(d)
    branches = jnp.stack(
        [_three_axis_branch(r, n1, n2, n3, phi + acos), _three_axis_branch(r, n1, n2, n3, phi - acos)]
    )[:, :n]
    branches = _wrap_into(branches, lower, upper)
    viol = _violation(branches, lower, upper)
    size = jnp.sum(branches * branches, axis=-1)
    # prefer the feasible (least violating) branch, then the one nearer the reference pose
    second = (viol[1] < viol[0] - 1e-12) | ((jnp.abs(viol[1] - viol[0]) <= 1e-12) & (size[1] < size[0]))
    return jnp.where(second, branches[1], branches[0])


def group_rotation(angles: Float[ArrayLike, " N"], axes: Float[ArrayLike, "N 3"]) -> Float[Array, "3 3"]:
    """Rot(n1, t1) Rot(n2, t2) [Rot(n3, t3)]: the inverse of :func:`group_angles` for N = 3."""
    angles = jnp.asarray(angles)
    axes = jnp.asarray(axes, dtype=angles.dtype)
    out = jnp.eye(3, dtype=angles.dtype)
    for k in range(axes.shape[0]):
        out = out @ rotation_about_axis(axes[k], angles[k])
    return out
