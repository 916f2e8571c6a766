"""Keep an intermediate array in memory instead of letting XLA recompute it in every consumer.

XLA:CPU fuses cheap elementwise producers into each of their consumers. For image filters that is
a trap: a 9-tap filter whose input is an HSV colour test recomputes the colour test 9 times per
pixel (measured: a 9x9 dilation of the shirt mask 5.1 ms instead of 0.9 ms on a 640x480 image).
``lax.optimization_barrier`` does not stop it: XLA:CPU removes barriers before fusion. The
operand of a conditional, however, is always materialised, and fusion does not cross into its
branches.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
from jax import lax
from jaxtyping import Array, PyTree


def materialize(tree: PyTree, witness: Array) -> PyTree:
    """``tree``, computed once and stored (see the module docstring).

    Args:
        tree: arrays to materialise.
        witness: a runtime scalar that is not NaN (e.g. a model parameter). It must not carry a
            vmapped axis: under ``vmap`` a batched predicate turns the conditional into a select,
            which fuses again (still correct, just not faster). For a NaN witness the result is
            zeros -- the identity in both branches would be simplified away, and with it the
            boundary.

    Returns:
        ``tree`` (the same values).
    """
    w = jnp.asarray(witness)
    return lax.cond(w == w, lambda t: t, lambda t: jax.tree.map(jnp.zeros_like, t), tree)
