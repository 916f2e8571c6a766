"""Generalisation from a library of examples (Ude et al. 2010): LWR and GPR against closed forms
and a NumPy GP, and the reach family of the benchmark on a 3 x 3 x 3 grid."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import dmp


Y0 = np.array([0.40, -0.20, 0.10])
G = np.array([0.55, 0.25, 0.12])
BUMP = np.array([0.05, 0.0, 0.15])
N = 500  # the sizes of test_dmp_learning: compiled programs are shared


def family(t, goal):
    s = t[:, None] / t[-1]
    return Y0 + (goal - Y0) * (10 * s**3 - 15 * s**4 + 6 * s**5) + 64 * s**3 * (1 - s) ** 3 * BUMP


def _synthetic_library(outputs_fn, queries, nb=4, d=2):
    """A library whose parameters are a given function of the query."""
    out = np.stack([outputs_fn(q) for q in queries])
    e = len(queries)
    w = out[:, : nb * d].reshape(e, nb, d)
    y0 = out[:, nb * d : nb * d + d]
    g = out[:, nb * d + d : nb * d + 2 * d]
    tau = out[:, -1]
    return dmp.MovementLibrary(jnp.asarray(queries), jnp.asarray(w), jnp.asarray(y0),
                               jnp.asarray(g), jnp.asarray(tau))  # fmt: skip


def _params(d):
    return np.concatenate([np.ravel(d.weights), d.start, d.goal, [d.tau]])


P = 4 * 2 + 2 + 2 + 1


def test_lwr_and_linear_mean_gpr_are_exact_for_affine_parameters():
    rng = np.random.default_rng(0)
    a, b = rng.normal(size=(P, 2)), rng.normal(size=P)
    b[-1] = 5.0  # keep tau positive
    queries = rng.uniform(-1, 1, (9, 2))
    lib = _synthetic_library(lambda q: a @ q + b, queries)
    for q, tol in ((np.array([0.1, -0.3]), 1e-10), (np.array([1.5, 2.0]), 1e-7)):  # in, out
        np.testing.assert_allclose(_params(dmp.generalize_lwr(lib, q)), a @ q + b, atol=tol)
        np.testing.assert_allclose(_params(dmp.generalize_gpr(lib, q)), a @ q + b, atol=1e-10)


def test_gpr_mean_matches_a_numpy_gp_with_explicit_basis():
    rng = np.random.default_rng(1)
    queries = rng.uniform(-1, 1, (7, 2))
    lib = _synthetic_library(lambda q: np.sin(3 * q[0]) * np.arange(1, P + 1) + q[1] ** 2 + 3,
                             queries)  # fmt: skip
    hp = dmp.GPRHyperparameters(jnp.array([0.7, 0.4]), jnp.array(1.3), jnp.array(0.05))
    y = dmp.library_outputs(lib)
    q = np.array([0.2, -0.4])

    def k(a, b):
        d = (a[:, None, :] - b[None, :, :]) / np.array([0.7, 0.4])
        return 1.3**2 * np.exp(-0.5 * np.sum(d * d, -1))

    kk = k(queries, queries) + 0.05**2 * np.eye(7)
    ks = k(q[None], queries)[0]
    for mean, h, hs in (
        ("linear", np.c_[np.ones(7), queries].T, np.r_[1.0, q]),
        ("constant", np.ones((1, 7)), np.ones(1)),
        ("zero", np.zeros((0, 7)), np.zeros(0)),
    ):
        ki = np.linalg.inv(kk)
        if h.shape[0]:
            beta = np.linalg.solve(h @ ki @ h.T, h @ ki @ y)  # R&W Sec. 2.7, explicit basis
            r = hs - h @ ki @ ks
            expect = ks @ ki @ y + r @ beta
        else:
            expect = ks @ ki @ y
        got = _params(dmp.generalize_gpr(lib, q, hyperparameters=hp, mean=mean))
        np.testing.assert_allclose(got, expect, rtol=1e-9, atol=1e-9)


def test_gpr_interpolates_the_examples_and_lml_gradient_is_right():
    rng = np.random.default_rng(2)
    queries = rng.uniform(-1, 1, (6, 1))
    lib = _synthetic_library(lambda q: np.cos(2 * q[0]) * np.linspace(1, 2, P) + 4, queries)
    hp = dmp.GPRHyperparameters(jnp.array([0.5]), jnp.array(1.0), jnp.array(1e-6))
    for j in range(6):
        np.testing.assert_allclose(_params(dmp.generalize_gpr(lib, queries[j], hyperparameters=hp,
                                                              mean="constant")),
                                   dmp.library_outputs(lib)[j], atol=1e-6)  # fmt: skip

    def lml(v):
        h = dmp.GPRHyperparameters(jnp.exp(v[:1]), jnp.exp(v[1]), jnp.exp(v[2]))
        return dmp.gpr_log_marginal_likelihood(h, lib, mean="constant")

    v = jnp.log(jnp.array([0.5, 1.2, 0.1]))
    g = jax.grad(lml)(v)
    for i in range(3):
        e = jnp.zeros(3).at[i].set(1e-6)
        np.testing.assert_allclose(g[i], (lml(v + e) - lml(v - e)) / 2e-6, rtol=1e-5, atol=1e-6)


@pytest.fixture(scope="module")
def reach_library():
    t = np.linspace(0, 1, N)
    grid = G + np.stack(np.meshgrid(*[[-0.3, 0.0, 0.3]] * 3, indexing="ij"), -1).reshape(-1, 3)
    trajs = np.stack([family(t, g) for g in grid])
    lib = dmp.learn_library(grid, np.tile(t, (27, 1)), trajs, num_basis=50)
    return t, lib


def test_generalises_the_reach_family_from_27_examples(reach_library):
    t, lib = reach_library
    queries = G + np.random.default_rng(3).uniform(-0.3, 0.3, (40, 3))
    expect = np.stack([family(t, q) for q in queries])
    roll = jax.vmap(lambda d: dmp.rollout(d, num_steps=N).y)  # one compile for both methods
    for name, fn in (("lwr", dmp.generalize_lwr), ("gpr", dmp.generalize_gpr)):
        ys = roll(jax.vmap(lambda q, fn=fn: fn(lib, q))(jnp.asarray(queries)))
        rmse_mm = 1e3 * np.sqrt(np.mean(np.sum((np.asarray(ys) - expect) ** 2, -1)))
        assert rmse_mm < 1.0, name
        gen = fn(lib, queries[0])
        np.testing.assert_allclose(gen.goal, queries[0], atol=1e-6)
        np.testing.assert_allclose(gen.tau, 1.0, atol=1e-9)


def test_library_from_lists_equals_stacked(reach_library):
    t, lib = reach_library
    listed = dmp.learn_library(
        np.asarray(lib.queries[:3]), [t] * 3, [family(t, np.asarray(g)) for g in lib.goals[:3]],
        num_basis=50,
    )  # fmt: skip
    np.testing.assert_allclose(listed.weights, lib.weights[:3], rtol=1e-9, atol=1e-9)


def test_bad_library_input(reach_library):
    t, lib = reach_library
    with pytest.raises(ValueError, match=r"query must have shape \(3,\)"):
        dmp.generalize_lwr(lib, np.zeros(2))
    with pytest.raises(ValueError, match="3 queries but 2"):
        dmp.learn_library(np.zeros((3, 1)), [t] * 2, [family(t, G)] * 2, num_basis=50)
    bad = family(t, G)
    bad[4, 0] = np.nan
    with pytest.raises(ValueError, match="example 1.*NaN"):
        dmp.learn_library(np.zeros((2, 1)), [t, t], [family(t, G), bad], num_basis=50)
    with pytest.raises(ValueError, match="mean"):
        dmp.generalize_gpr(lib, G, mean="quadratic")
