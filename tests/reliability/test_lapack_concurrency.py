"""No compiled program of the library holds two large batched LAPACK calls that may run at once.

jaxlib 0.10's batched LAPACK kernels block an XLA pool thread while their chunks run on the
same pool; two of them at once hang a 2-core machine for ever (tests/hlo_lapack.py). CI lost a
run to it: ``learn_library`` of the 27 reach examples held the Gram Cholesky (27 x 50 x 50)
and the derivative fits' Cholesky (13500 x 4 x 4) side by side.

Reference: the dependency structure of the optimised HLO itself. The checker is first shown to
flag the two-independent-Cholesky program that was seen to hang here, and to pass its chained
twin.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import dmp

from ..hlo_lapack import concurrent_lapack_pairs


def _compiled_text(fn, *args) -> str:
    return jax.jit(fn).lower(*args).compile().as_text()


def _spd(n, batch):
    a = np.random.default_rng(0).normal(size=(batch, n, n))
    return jnp.asarray(a @ np.swapaxes(a, -1, -2) + n * np.eye(n))


def test_checker_flags_independent_batched_choleskys_and_passes_chained_ones():
    a = _spd(50, 16)  # two of these side by side hung this machine within 200 runs
    side_by_side = lambda a, b: (jnp.linalg.cholesky(a), jnp.linalg.cholesky(b))
    pairs = concurrent_lapack_pairs(_compiled_text(side_by_side, a, a * 2))
    assert len(pairs) == 1
    first, second = pairs[0]
    assert {first.target, second.target} == {"lapack_dpotrf_ffi"}
    assert (first.batch, first.n) == (16, 50)
    assert first.fans_out() and second.fans_out()
    chained = lambda a, b: jnp.linalg.cholesky(jnp.linalg.cholesky(a) + b)
    assert concurrent_lapack_pairs(_compiled_text(chained, a, a)) == []
    small = _spd(4, 8)  # below any fan-out: runs inline
    assert concurrent_lapack_pairs(_compiled_text(side_by_side, small, small)) == []

    def loop(a, b):  # a call inside a loop body counts for the loop instruction
        return jnp.linalg.cholesky(a), jax.lax.fori_loop(0, 3, lambda i, x: jnp.linalg.cholesky(x) * 0.5 + b, b)

    assert len(concurrent_lapack_pairs(_compiled_text(loop, a, a))) == 1
    with pytest.raises(ValueError, match="no HLO computations"):
        concurrent_lapack_pairs("not hlo")


def _reach_examples(e=27, n=500):
    t = np.linspace(0.0, 1.0, n)
    s = t[:, None]
    goals = np.random.default_rng(1).uniform(0.2, 0.8, (e, 3))
    y = goals[:, None, :] * (10 * s**3 - 15 * s**4 + 6 * s**5)[None]
    return jnp.asarray(np.tile(t, (e, 1))), jnp.asarray(y)


@pytest.mark.parametrize("method", ["lstsq", "lwr"])
def test_learning_a_library_of_27_examples_is_free_of_concurrent_lapack_calls(method):
    times, trajs = _reach_examples()
    text = _compiled_text(jax.vmap(lambda t, y: dmp.learn_dmp(t, y, num_basis=50, method=method).weights), times, trajs)
    assert concurrent_lapack_pairs(text) == []


def test_generalising_40_queries_at_once_is_free_of_concurrent_lapack_calls():
    times, trajs = _reach_examples()
    lib = dmp.learn_library(np.asarray(trajs[:, -1]), times, trajs, num_basis=50)
    queries = jnp.asarray(np.random.default_rng(2).uniform(0.2, 0.8, (40, 3)))
    for fn in (dmp.generalize_lwr, dmp.generalize_gpr):
        text = _compiled_text(jax.vmap(lambda q, fn=fn: fn(lib, q).weights), queries)
        assert "lapack_" in text  # the solves are there, one after the other
        assert concurrent_lapack_pairs(text) == [], fn.__name__
