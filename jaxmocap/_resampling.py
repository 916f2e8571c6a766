"""Resampling of weighted particle sets, shared by the blob and arm filters."""

from __future__ import annotations

import jax.numpy as jnp
from jaxtyping import Array, Float, Int, PRNGKeyArray

from . import _random as rng


def systematic_resample(
    key: PRNGKeyArray, log_weights: Float[Array, " P"], num: int
) -> Int[Array, " num"]:
    """Indices drawn by systematic resampling (one uniform offset, ``num`` evenly spaced points
    through the cumulative weights; Kitagawa 1996).

    Args:
        key: PRNG key.
        log_weights: unnormalised log weights (``-inf`` allowed, not all).
        num: number of indices (static).

    Returns:
        ``int32`` indices into the particles.
    """
    w = jnp.exp(log_weights - jnp.max(log_weights))
    cdf = jnp.cumsum(w) / jnp.sum(w)
    u = (rng.uniform(key, (), dtype=cdf.dtype) + jnp.arange(num, dtype=cdf.dtype)) / num
    idx = jnp.searchsorted(cdf, u, side="left")
    return jnp.clip(idx, 0, log_weights.shape[0] - 1).astype(jnp.int32)
