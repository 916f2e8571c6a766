"""The filters' counter-based random numbers (jaxmocap._random) against closed-form distributions."""

import math

import jax
import jax.numpy as jnp
import jax.random as jr
import numpy as np
import pytest

from jaxmocap import _random as rng


N = 200_000


def _ks(samples: np.ndarray, cdf) -> float:
    """Kolmogorov-Smirnov distance between the samples' empirical CDF and ``cdf``."""
    x = np.sort(samples.astype(np.float64))
    f = cdf(x)
    n = len(x)
    return float(max(np.max(np.arange(1, n + 1) / n - f), np.max(f - np.arange(n) / n)))


_normal_cdf = np.vectorize(lambda x: 0.5 * (1.0 + math.erf(x / math.sqrt(2.0))))


def test_uniform_is_uniform_in_its_range():
    u = np.asarray(rng.uniform(jr.key(3), (N,)))
    assert u.min() >= 0.0 and u.max() < 1.0
    # 1.63 / sqrt(N) is the 1 % critical value of the KS statistic
    assert _ks(u, lambda x: x) < 1.63 / math.sqrt(N)
    v = np.asarray(rng.uniform(jr.key(4), (1000,), minval=-2.0, maxval=3.0))
    assert v.min() >= -2.0 and v.max() < 3.0 and abs(v.mean() - 0.5) < 0.2
    # consecutive counters are not correlated
    assert abs(np.corrcoef(u[:-1], u[1:])[0, 1]) < 0.01


def test_normal_matches_the_standard_normal():
    z = np.asarray(rng.normal(jr.key(5), (N,)))
    assert _ks(z, _normal_cdf) < 1.63 / math.sqrt(N)
    assert abs(z.mean()) < 0.01 and abs(z.std() - 1.0) < 0.01
    assert abs(np.mean(z**4) / np.var(z) ** 2 - 3.0) < 0.05  # Gaussian tails, not a sum of uniforms
    assert np.all(np.isfinite(z)) and np.abs(z).max() < 5.5
    assert rng.normal(jr.key(5), (3, 4), jnp.float64 if jax.config.jax_enable_x64 else jnp.float32).shape == (3, 4)


def test_same_key_same_draws_and_split_keys_independent():
    k = jr.key(11)
    np.testing.assert_array_equal(rng.normal(k, (64,)), rng.normal(k, (64,)))
    a, b = rng.split(k)
    za, zb = np.asarray(rng.normal(a, (N,))), np.asarray(rng.normal(b, (N,)))
    assert abs(np.corrcoef(za, zb)[0, 1]) < 0.01
    assert not np.array_equal(za, np.asarray(rng.normal(k, (N,))))
    # the all-zero key (jax.random.key(0)) is not degenerate: the hash's fixed point is avoided
    u0 = np.asarray(rng.uniform(jr.key(0), (N,)))
    assert _ks(u0, lambda x: x) < 1.63 / math.sqrt(N)
    assert float(rng.uniform(jr.key(0), ())) != 0.0


def test_keys_keep_their_kind_and_fold_in_differs_from_split():
    k = jr.key(7)
    ks = rng.split(k, 5)
    assert ks.shape == (5,) and jr.key_impl(ks) == jr.key_impl(k)
    data = np.asarray(jr.key_data(ks))
    assert len({tuple(row) for row in data}) == 5
    raw = rng.split(jr.PRNGKey(7), 3)
    assert raw.dtype == jnp.uint32 and raw.shape == (3, 2)
    folds = np.stack([np.asarray(jr.key_data(rng.fold_in(k, i))) for i in range(5)])
    assert len({tuple(row) for row in folds}) == 5
    assert not any((folds[i] == data[i]).all() for i in range(5))
    # negative values wrap to their 32 bits instead of failing the conversion
    np.testing.assert_array_equal(jr.key_data(rng.fold_in(k, -1)), jr.key_data(rng.fold_in(k, jnp.uint32(2**32 - 1))))
    # other key implementations (more key words) work too
    kr = jr.key(7, impl="rbg")
    assert jr.key_impl(rng.split(kr, 2)) == jr.key_impl(kr)
    assert abs(float(jnp.mean(rng.normal(kr, (N,))))) < 0.01


def test_vmap_over_keys_equals_one_call_per_key():
    keys = jr.split(jr.key(2), 4)
    batched = jax.jit(jax.vmap(lambda k: rng.normal(k, (300, 7))))(keys)
    for i in range(4):
        np.testing.assert_array_equal(batched[i], rng.normal(keys[i], (300, 7)))
    ub = jax.vmap(lambda k: rng.uniform(k, ()))(keys)  # small draws are recomputed, not stored
    for i in range(4):
        assert float(ub[i]) == float(rng.uniform(keys[i], ()))


def test_a_batch_of_keys_is_refused_with_its_shape():
    with pytest.raises(ValueError, match="single PRNG key"):
        rng.normal(jr.split(jr.key(0), 3), (4,))
    with pytest.raises(ValueError, match="single PRNG key"):
        rng.uniform(jnp.zeros((3,), jnp.float32), (4,))
