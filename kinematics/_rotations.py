"""Rotations: axis-angle, unit quaternions (w, x, y, z), rotation matrices and named Euler angles.

Every function works on one rotation and broadcasts over leading axes (``*batch``). Values and
gradients stay finite at the singular points of each parameterisation (zero angle, angle pi,
parallel or zero vectors) by the double-``where`` pattern: the unsafe branch is fed a harmless
argument so that its (unused) derivative is finite too.
"""

from __future__ import annotations

import jax.numpy as jnp
from jaxtyping import Array, ArrayLike, Float


_SMALL = 1e-6  # below this angle (rad) the Taylor series are exact to float64 rounding


def _dtype_eps(x: Array) -> float:
    return float(jnp.finfo(jnp.result_type(x)).eps)


def safe_norm(v: Float[ArrayLike, "*batch n"], axis: int = -1, keepdims: bool = False) -> Array:
    """Euclidean norm with a zero (not NaN) gradient at the zero vector."""
    v = jnp.asarray(v)
    sq = jnp.sum(v * v, axis=axis, keepdims=keepdims)
    pos = sq > 0
    return jnp.where(pos, jnp.sqrt(jnp.where(pos, sq, 1.0)), 0.0)


def safe_sqrt(x: ArrayLike) -> Array:
    """sqrt(max(x, 0)) with a zero gradient at and below 0 (instead of inf / NaN)."""
    x = jnp.asarray(x)
    pos = x > 0
    return jnp.where(pos, jnp.sqrt(jnp.where(pos, x, 1.0)), 0.0)


def safe_arccos(x: ArrayLike) -> Array:
    """arccos(clip(x, -1, 1)) with finite gradients at +-1.

    Computed as atan2(sqrt(1 - x^2), x); the value is exact and the gradient at |x| = 1 is 0.
    """
    x = jnp.clip(jnp.asarray(x), -1.0, 1.0)
    return jnp.arctan2(safe_sqrt(1.0 - x * x), x)


def skew(v: Float[ArrayLike, "*batch 3"]) -> Float[Array, "*batch 3 3"]:
    """The cross-product matrix [v]_x, so that skew(v) @ u == cross(v, u)."""
    v = jnp.asarray(v)
    x, y, z = v[..., 0], v[..., 1], v[..., 2]
    o = jnp.zeros_like(x)
    return jnp.stack(
        [jnp.stack([o, -z, y], -1), jnp.stack([z, o, -x], -1), jnp.stack([-y, x, o], -1)], -2
    )


def normalize(v: Float[ArrayLike, "*batch n"], axis: int = -1) -> Array:
    """v / |v|; the zero vector maps to zero with finite gradients."""
    v = jnp.asarray(v)
    n = safe_norm(v, axis=axis, keepdims=True)
    return v / jnp.where(n > 0, n, 1.0)


# ----------------------------------------------------------------------------- axis-angle


def axis_angle_to_matrix(aa: Float[ArrayLike, "*batch 3"]) -> Float[Array, "*batch 3 3"]:
    """Rodrigues' formula R = I + A [w]_x + B [w]_x^2 with A = sin t / t, B = (1 - cos t) / t^2."""
    aa = jnp.asarray(aa)
    t2 = jnp.sum(aa * aa, axis=-1)
    small = t2 < _SMALL**2
    t2_safe = jnp.where(small, 1.0, t2)
    t = jnp.sqrt(t2_safe)
    a = jnp.where(small, 1.0 - t2 / 6.0 + t2 * t2 / 120.0, jnp.sin(t) / t)
    b = jnp.where(small, 0.5 - t2 / 24.0 + t2 * t2 / 720.0, (1.0 - jnp.cos(t)) / t2_safe)
    k = skew(aa)
    eye = jnp.eye(3, dtype=k.dtype)
    return eye + a[..., None, None] * k + b[..., None, None] * (k @ k)


def axis_angle_from_axis(
    axis: Float[ArrayLike, "*batch 3"], angle: Float[ArrayLike, "*batch"]
) -> Float[Array, "*batch 3"]:
    """Axis-angle vector angle * axis / |axis|."""
    return normalize(axis) * jnp.asarray(angle)[..., None]


def rotation_about_axis(
    axis: Float[ArrayLike, "*batch 3"], angle: Float[ArrayLike, "*batch"]
) -> Float[Array, "*batch 3 3"]:
    """Rotation matrix by ``angle`` about the (not necessarily unit) ``axis``."""
    return axis_angle_to_matrix(axis_angle_from_axis(axis, angle))


def matrix_to_axis_angle(r: Float[ArrayLike, "*batch 3 3"]) -> Float[Array, "*batch 3"]:
    """Axis-angle vector with angle in [0, pi]; finite gradients at 0 and pi."""
    return quaternion_to_axis_angle(matrix_to_quaternion(r))


# ----------------------------------------------------------------------------- quaternions


def quaternion_multiply(
    q1: Float[ArrayLike, "*batch 4"], q2: Float[ArrayLike, "*batch 4"]
) -> Float[Array, "*batch 4"]:
    """Hamilton product q1 * q2 of (w, x, y, z) quaternions."""
    q1, q2 = jnp.asarray(q1), jnp.asarray(q2)
    w1, x1, y1, z1 = (q1[..., i] for i in range(4))
    w2, x2, y2, z2 = (q2[..., i] for i in range(4))
    return jnp.stack(
        [
            w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2,
            w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
            w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
            w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2,
        ],
        axis=-1,
    )


def quaternion_conjugate(q: Float[ArrayLike, "*batch 4"]) -> Float[Array, "*batch 4"]:
    """(w, -x, -y, -z): the inverse of a unit quaternion."""
    q = jnp.asarray(q)
    return q * jnp.array([1.0, -1.0, -1.0, -1.0], dtype=q.dtype)


def quaternion_to_matrix(q: Float[ArrayLike, "*batch 4"]) -> Float[Array, "*batch 3 3"]:
    """Rotation matrix of a (w, x, y, z) quaternion; the input is normalised first."""
    q = normalize(q)
    w, x, y, z = (q[..., i] for i in range(4))
    return jnp.stack(
        [
            jnp.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
            jnp.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
            jnp.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1),
        ],
        axis=-2,
    )


def matrix_to_quaternion(r: Float[ArrayLike, "*batch 3 3"]) -> Float[Array, "*batch 4"]:
    """Unit quaternion (w >= 0) of a rotation matrix, by Shepperd's method.

    The four algebraic candidates are all formed and the one with the largest pivot is selected,
    so the computation is branch-free (jit/vmap friendly) and well conditioned everywhere.
    """
    r = jnp.asarray(r)
    r00, r11, r22 = r[..., 0, 0], r[..., 1, 1], r[..., 2, 2]
    tr = r00 + r11 + r22
    pivots = jnp.stack([tr, r00, r11, r22], axis=-1)
    best = jnp.argmax(pivots, axis=-1)
    # 4 * q_k^2 for the pivot component; each candidate divides by 2 * sqrt of its own pivot.
    s = 2.0 * jnp.sqrt(jnp.maximum(1.0 + 2.0 * pivots - tr[..., None], 1e-30))
    s0, s1, s2, s3 = (s[..., i] for i in range(4))
    c_w = jnp.stack(
        [s0 / 4, (r[..., 2, 1] - r[..., 1, 2]) / s0, (r[..., 0, 2] - r[..., 2, 0]) / s0,
         (r[..., 1, 0] - r[..., 0, 1]) / s0], -1)  # fmt: skip
    c_x = jnp.stack(
        [(r[..., 2, 1] - r[..., 1, 2]) / s1, s1 / 4, (r[..., 0, 1] + r[..., 1, 0]) / s1,
         (r[..., 0, 2] + r[..., 2, 0]) / s1], -1)  # fmt: skip
    c_y = jnp.stack(
        [(r[..., 0, 2] - r[..., 2, 0]) / s2, (r[..., 0, 1] + r[..., 1, 0]) / s2, s2 / 4,
         (r[..., 1, 2] + r[..., 2, 1]) / s2], -1)  # fmt: skip
    c_z = jnp.stack(
        [(r[..., 1, 0] - r[..., 0, 1]) / s3, (r[..., 0, 2] + r[..., 2, 0]) / s3,
         (r[..., 1, 2] + r[..., 2, 1]) / s3, s3 / 4], -1)  # fmt: skip
    cands = jnp.stack([c_w, c_x, c_y, c_z], axis=-2)
    q = jnp.take_along_axis(cands, best[..., None, None], axis=-2)[..., 0, :]
    q = jnp.where(q[..., :1] < 0, -q, q)
    return normalize(q)


def axis_angle_to_quaternion(aa: Float[ArrayLike, "*batch 3"]) -> Float[Array, "*batch 4"]:
    """(cos(t/2), sin(t/2) * axis) with a Taylor branch at t = 0."""
    aa = jnp.asarray(aa)
    t2 = jnp.sum(aa * aa, axis=-1)
    small = t2 < _SMALL**2
    t = jnp.sqrt(jnp.where(small, 1.0, t2))
    half_sinc = jnp.where(small, 0.5 - t2 / 48.0, jnp.sin(0.5 * t) / t)
    w = jnp.where(small, 1.0 - t2 / 8.0, jnp.cos(0.5 * t))
    return jnp.concatenate([w[..., None], aa * half_sinc[..., None]], axis=-1)


def quaternion_to_axis_angle(q: Float[ArrayLike, "*batch 4"]) -> Float[Array, "*batch 3"]:
    """Axis-angle of a (w, x, y, z) quaternion, angle in [0, pi]."""
    q = normalize(q)
    q = jnp.where(q[..., :1] < 0, -q, q)
    w, v = q[..., 0], q[..., 1:]
    n2 = jnp.sum(v * v, axis=-1)
    small = n2 < _SMALL**2
    n = jnp.sqrt(jnp.where(small, 1.0, n2))
    # angle / |v| = 2 atan2(n, w) / n; for n -> 0 it tends to 2 / w (w -> 1 there).
    w_safe = jnp.where(small, w, 1.0)
    scale = jnp.where(small, 2.0 / w_safe - (2.0 / 3.0) * n2 / w_safe**3,
                      2.0 * jnp.arctan2(n, w) / n)  # fmt: skip
    return v * scale[..., None]


def quaternion_log(q: Float[ArrayLike, "*batch 4"]) -> Float[Array, "*batch 3"]:
    """Half of the axis-angle vector (the quaternion logarithm of Ude et al. uses this)."""
    return 0.5 * quaternion_to_axis_angle(q)


def quaternion_exp(v: Float[ArrayLike, "*batch 3"]) -> Float[Array, "*batch 4"]:
    """Inverse of :func:`quaternion_log`."""
    return axis_angle_to_quaternion(2.0 * jnp.asarray(v))


# ----------------------------------------------------------------------------- Euler angles

_AXIS_INDEX = {"x": 0, "y": 1, "z": 2}


def _check_order(order: str) -> tuple[int, int, int]:
    if not isinstance(order, str) or len(order) != 3 or set(order.lower()) - set("xyz"):
        raise ValueError(f"Euler order must be three letters of 'xyz', got {order!r}")
    idx = tuple(_AXIS_INDEX[c] for c in order.lower())
    if len(set(idx)) != 3:
        raise ValueError(
            f"Euler order {order!r}: only Tait-Bryan orders (three distinct axes) are supported"
        )
    return idx  # type: ignore[return-value]


def elementary_rotation(axis: int, angle: Float[ArrayLike, "*batch"]) -> Float[Array, "*batch 3 3"]:
    """Rotation about the coordinate axis 0 (x), 1 (y) or 2 (z)."""
    angle = jnp.asarray(angle)
    c, s = jnp.cos(angle), jnp.sin(angle)
    o, i = jnp.zeros_like(c), jnp.ones_like(c)
    if axis == 0:
        rows = [[i, o, o], [o, c, -s], [o, s, c]]
    elif axis == 1:
        rows = [[c, o, s], [o, i, o], [-s, o, c]]
    elif axis == 2:
        rows = [[c, -s, o], [s, c, o], [o, o, i]]
    else:
        raise ValueError(f"axis must be 0, 1 or 2, got {axis}")
    return jnp.stack([jnp.stack(r, -1) for r in rows], -2)


def euler_to_matrix(
    angles: Float[ArrayLike, "*batch 3"], order: str, *, intrinsic: bool = True
) -> Float[Array, "*batch 3 3"]:
    """Rotation from Euler angles in a named order, e.g. ``order="xzy"``.

    Intrinsic (default): R = R_a(angles[0]) R_b(angles[1]) R_c(angles[2]) for order "abc", each
    rotation about the axes moved by the previous ones (BVH channels, Simox/MMM joints).
    Extrinsic: rotations about the fixed axes in the given order, R = R_c R_b R_a.
    """
    idx = _check_order(order)
    angles = jnp.asarray(angles)
    if angles.shape[-1:] != (3,):
        raise ValueError(f"Euler angles must have a last axis of size 3, got shape {angles.shape}")
    mats = [elementary_rotation(a, angles[..., k]) for k, a in enumerate(idx)]
    if intrinsic:
        return mats[0] @ mats[1] @ mats[2]
    return mats[2] @ mats[1] @ mats[0]


def matrix_to_euler(
    r: Float[ArrayLike, "*batch 3 3"], order: str, *, intrinsic: bool = True
) -> Float[Array, "*batch 3"]:
    """Inverse of :func:`euler_to_matrix`; the middle angle is in [-pi/2, pi/2].

    At gimbal lock (middle angle +-pi/2) the split between the outer angles is not unique; the
    result still reproduces the matrix and its gradient stays finite.
    """
    i, j, k = _check_order(order)
    r = jnp.asarray(r)
    if not intrinsic:
        # extrinsic "abc" equals intrinsic "cba" with the angles reversed
        rev = "".join(reversed(order.lower()))
        return matrix_to_euler(r, rev, intrinsic=True)[..., ::-1]
    # parity +1 for cyclic orders (xyz, yzx, zxy), -1 otherwise
    s = 1.0 if (j - i) % 3 == 1 else -1.0
    sin_b = jnp.clip(s * r[..., i, k], -1.0, 1.0)
    b = jnp.arctan2(sin_b, safe_sqrt(1.0 - sin_b * sin_b))
    locked = jnp.abs(sin_b) > 1.0 - 1e-12
    y_a = -s * r[..., j, k]
    x_a = r[..., k, k]
    y_c = -s * r[..., i, j]
    x_c = r[..., i, i]
    # regular case: a and c from the row/column of the pivot element
    a_reg = jnp.arctan2(y_a, jnp.where(locked, 1.0, x_a))
    c_reg = jnp.arctan2(y_c, jnp.where(locked, 1.0, x_c))
    # gimbal lock: set c = 0 and read a from the remaining 2x2 block R_a(a +- c)
    a_lock = jnp.arctan2(s * r[..., k, j], r[..., j, j])
    a = jnp.where(locked, a_lock, a_reg)
    c = jnp.where(locked, 0.0, c_reg)
    return jnp.stack([a, b, c], axis=-1)


# ----------------------------------------------------------------------------- vectors


def rotate_about_axis(
    v: Float[ArrayLike, "*batch 3"], axis: Float[ArrayLike, "*batch 3"], angle: ArrayLike
) -> Float[Array, "*batch 3"]:
    """Rotate vector v by ``angle`` about ``axis`` (Rodrigues; axis need not be unit)."""
    v = jnp.asarray(v)
    u = normalize(axis)
    angle = jnp.asarray(angle)[..., None]
    c, s = jnp.cos(angle), jnp.sin(angle)
    return v * c + jnp.cross(u, v) * s + u * jnp.sum(u * v, axis=-1, keepdims=True) * (1.0 - c)


def signed_angle(
    u1: Float[ArrayLike, "*batch 3"], u2: Float[ArrayLike, "*batch 3"],
    axis: Float[ArrayLike, "*batch 3"],
) -> Array:  # fmt: skip
    """Signed angle that turns u1 towards u2 about ``axis`` (right hand), in (-pi, pi].

    Only the components orthogonal to the axis count. Computed as atan2 of the cross and dot
    products, so it is exact at 0 and pi and has finite gradients (0 for a zero vector).
    """
    u1, u2 = jnp.asarray(u1), jnp.asarray(u2)
    n = normalize(axis)
    p1 = u1 - n * jnp.sum(u1 * n, -1, keepdims=True)
    p2 = u2 - n * jnp.sum(u2 * n, -1, keepdims=True)
    y = jnp.sum(jnp.cross(p1, p2) * n, -1)
    x = jnp.sum(p1 * p2, -1)
    degenerate = (x == 0) & (y == 0)
    return jnp.where(degenerate, 0.0, jnp.arctan2(y, jnp.where(degenerate, 1.0, x)))


def angle_between(u1: Float[ArrayLike, "*batch 3"], u2: Float[ArrayLike, "*batch 3"]) -> Array:
    """Unsigned angle in [0, pi] between two vectors, as atan2(|u1 x u2|, u1 . u2)."""
    u1, u2 = jnp.asarray(u1), jnp.asarray(u2)
    y = safe_norm(jnp.cross(u1, u2))
    x = jnp.sum(u1 * u2, -1)
    degenerate = (x == 0) & (y == 0)
    return jnp.where(degenerate, 0.0, jnp.arctan2(y, jnp.where(degenerate, 1.0, x)))


def rotation_between_vectors(
    u1: Float[ArrayLike, "*batch 3"], u2: Float[ArrayLike, "*batch 3"]
) -> Float[Array, "*batch 3 3"]:
    """Smallest rotation taking direction u1 to direction u2.

    For antiparallel inputs the axis is any unit vector orthogonal to u1 (chosen deterministically).
    """
    a, b = normalize(u1), normalize(u2)
    axis = jnp.cross(a, b)
    # fallback axis for parallel / antiparallel vectors: orthogonal to a
    e = jnp.where(jnp.abs(a[..., :1]) < 0.9, jnp.array([1.0, 0.0, 0.0]), jnp.array([0.0, 1.0, 0.0]))
    fallback = jnp.cross(a, e)
    weak = safe_norm(axis) < 1e-12
    axis = jnp.where(weak[..., None], fallback, axis)
    return rotation_about_axis(axis, angle_between(a, b))
