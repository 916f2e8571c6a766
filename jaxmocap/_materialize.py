"""Keep an intermediate array in memory instead of letting XLA recompute it in every consumer.

XLA:CPU fuses cheap elementwise producers into each of their consumers. For image filters that is
a trap: a 9-tap filter whose input is an HSV colour test recomputes the colour test 9 times per
pixel (measured: a 9x9 dilation of the shirt mask 5.1 ms instead of 0.9 ms on a 640x480 image).
``lax.optimization_barrier`` does not stop it (XLA:CPU removes barriers before fusion), nor does
a ``lax.cond`` once its predicate is a compile-time constant (a model closed over by ``jit``).
The carry of a ``while_loop`` whose trip count the compiler cannot know is always materialised,
and fusion does not cross into the loop body.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
from jax import lax
from jaxtyping import PyTree


def _stored(tree: PyTree) -> PyTree:
    leaves = jax.tree.leaves(tree)
    probe = jnp.ravel(leaves[0])[0]
    trips = jnp.minimum(probe, 0).astype(jnp.int32) + 1

    def touch(i, a):
        # the first element through a select the compiler cannot prove to be the identity (i is
        # never negative), written in place: the rest of the array is left where it is (a select
        # over the whole array copied it: 2.4 MB for a stereo pair's gradient maps)
        if a.size == 0:
            return a
        first = (0,) * a.ndim
        return a.at[first].set(jnp.where(i < 0, jnp.zeros((), a.dtype), a[first]))

    def body(carry):
        i, t = carry
        return i + 1, jax.tree.map(lambda a: touch(i, a), t)

    return lax.while_loop(lambda c: c[0] < trips, body, (jnp.int32(0), tree))[1]


@jax.custom_batching.custom_vmap
def _stored_once(tree: PyTree) -> PyTree:
    return _stored(tree)


@_stored_once.def_vmap
def _stored_once_vmap(axis_size, in_batched, tree):
    # one loop over the whole batch: vmapped, the loop's trip count would be batched, and JAX
    # would select between old and new carry over every array on each trip (a full copy)
    return _stored_once(tree), in_batched[0]


@jax.custom_jvp
def materialize(tree: PyTree) -> PyTree:
    """``tree``, computed once and stored (see the module docstring); the values are unchanged.

    The loop runs once (zero times if the first element of the first leaf is negative); its
    body leaves the values as they are either way, so the trip count only hides the loop from
    the compiler's simplifications. Under ``vmap`` the loop runs once over the whole batch.
    Derivatives pass straight through (it is the identity; reverse mode could not go through a
    ``while_loop``).
    """
    if not jax.tree.leaves(tree):
        return tree
    return _stored_once(tree)


@materialize.defjvp
def _materialize_jvp(primals, tangents):
    return materialize(primals[0]), tangents[0]
