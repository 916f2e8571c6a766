"""The few unit-quaternion helpers the Cartesian DMP needs, kept private so that ``dmp`` imports
nothing else of the project.

Quaternions are ``(w, x, y, z)`` (Hamilton product). The orientation error of Ude et al. (2014) is
``2 log(q1 * conj(q2))``, i.e. the rotation vector (angle times unit axis) of the shortest rotation
from ``q2`` to ``q1``. Values and gradients stay finite at the zero rotation (double ``where``).
"""

from __future__ import annotations

import jax.numpy as jnp
from jaxtyping import Array, ArrayLike, Float


_SMALL = 1e-6  # below this angle (rad) the Taylor branches are exact to float64 rounding


def safe_norm(v: Float[ArrayLike, "*batch n"], axis: int = -1, keepdims: bool = False) -> Array:
    """Euclidean norm whose gradient at the zero vector is 0 rather than NaN."""
    v = jnp.asarray(v)
    sq = jnp.sum(v * v, axis=axis, keepdims=keepdims)
    pos = sq > 0
    return jnp.where(pos, jnp.sqrt(jnp.where(pos, sq, 1.0)), 0.0)


def quat_multiply(a: Float[ArrayLike, "*batch 4"], b: Float[ArrayLike, "*batch 4"]) -> Array:
    """Hamilton product ``a * b`` of (w, x, y, z) quaternions."""
    a, b = jnp.asarray(a), jnp.asarray(b)
    aw, ax, ay, az = a[..., 0], a[..., 1], a[..., 2], a[..., 3]
    bw, bx, by, bz = b[..., 0], b[..., 1], b[..., 2], b[..., 3]
    return jnp.stack(
        [
            aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
        ],
        axis=-1,
    )


def quat_conjugate(q: Float[ArrayLike, "*batch 4"]) -> Array:
    """Conjugate (the inverse of a unit quaternion)."""
    q = jnp.asarray(q)
    return q * jnp.array([1.0, -1.0, -1.0, -1.0], dtype=q.dtype)


def quat_normalize(q: Float[ArrayLike, "*batch 4"]) -> Array:
    """q / |q| (the zero quaternion maps to the identity)."""
    q = jnp.asarray(q)
    n = safe_norm(q, keepdims=True)
    ident = jnp.zeros_like(q).at[..., 0].set(1.0)
    return jnp.where(n > 0, q / jnp.where(n > 0, n, 1.0), ident)


def quat_from_rotvec(r: Float[ArrayLike, "*batch 3"]) -> Float[Array, "*batch 4"]:
    """exp of a rotation vector: ``(cos(|r|/2), sin(|r|/2) r/|r|)``, Taylor branch at 0."""
    r = jnp.asarray(r)
    t2 = jnp.sum(r * r, axis=-1)
    small = t2 < _SMALL**2
    t = jnp.sqrt(jnp.where(small, 1.0, t2))
    half_sinc = jnp.where(small, 0.5 - t2 / 48.0, jnp.sin(0.5 * t) / t)
    w = jnp.where(small, 1.0 - t2 / 8.0, jnp.cos(0.5 * t))
    return jnp.concatenate([w[..., None], r * half_sinc[..., None]], axis=-1)


def quat_to_rotvec(q: Float[ArrayLike, "*batch 4"]) -> Float[Array, "*batch 3"]:
    """Rotation vector (angle in [0, pi] times axis) of a quaternion, i.e. ``2 log(q)``.

    ``q`` and ``-q`` give the same (shortest) rotation vector.
    """
    q = quat_normalize(q)
    q = jnp.where(q[..., :1] < 0, -q, q)
    w, v = q[..., 0], q[..., 1:]
    n2 = jnp.sum(v * v, axis=-1)
    small = n2 < _SMALL**2
    n = jnp.sqrt(jnp.where(small, 1.0, n2))
    w_safe = jnp.where(small, w, 1.0)
    # angle / |v| = 2 atan2(|v|, w) / |v|, which tends to 2 / w for |v| -> 0.
    scale = jnp.where(
        small, 2.0 / w_safe - (2.0 / 3.0) * n2 / w_safe**3, 2.0 * jnp.arctan2(n, w) / n
    )
    return v * scale[..., None]


def orientation_error(
    q1: Float[ArrayLike, "*batch 4"], q2: Float[ArrayLike, "*batch 4"]
) -> Float[Array, "*batch 3"]:
    """``2 log(q1 * conj(q2))``: the rotation vector that takes ``q2`` to ``q1`` (space frame)."""
    return quat_to_rotvec(quat_multiply(q1, quat_conjugate(q2)))
