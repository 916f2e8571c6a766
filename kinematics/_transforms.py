"""Rigid transforms as 4x4 homogeneous matrices (``*batch 4 4``), SI units."""

from __future__ import annotations

import jax.numpy as jnp
from jaxtyping import Array, ArrayLike, Float


def make_transform(
    rotation: Float[ArrayLike, "*batch 3 3"], translation: Float[ArrayLike, "*batch 3"]
) -> Float[Array, "*batch 4 4"]:
    """Homogeneous matrix [[R, t], [0, 1]]."""
    r = jnp.asarray(rotation)
    t = jnp.asarray(translation, dtype=r.dtype)
    top = jnp.concatenate([r, t[..., :, None]], axis=-1)
    bottom = jnp.broadcast_to(jnp.array([0.0, 0.0, 0.0, 1.0], dtype=r.dtype), top.shape[:-2] + (1, 4))
    return jnp.concatenate([top, bottom], axis=-2)


def translation_transform(t: Float[ArrayLike, "*batch 3"]) -> Float[Array, "*batch 4 4"]:
    t = jnp.asarray(t)
    eye = jnp.broadcast_to(jnp.eye(3, dtype=t.dtype), t.shape[:-1] + (3, 3))
    return make_transform(eye, t)


def invert_transform(T: Float[ArrayLike, "*batch 4 4"]) -> Float[Array, "*batch 4 4"]:
    """Inverse of a rigid transform: [[R^T, -R^T t], [0, 1]]."""
    T = jnp.asarray(T)
    rt = jnp.swapaxes(T[..., :3, :3], -1, -2)
    t = T[..., :3, 3]
    return make_transform(rt, -jnp.einsum("...ij,...j->...i", rt, t))


def transform_points(
    T: Float[ArrayLike, "*batch 4 4"], p: Float[ArrayLike, "*batch 3"]
) -> Float[Array, "*batch 3"]:
    """Apply a rigid transform to points (last axis 3)."""
    T = jnp.asarray(T)
    p = jnp.asarray(p)
    return jnp.einsum("...ij,...j->...i", T[..., :3, :3], p) + T[..., :3, 3]
