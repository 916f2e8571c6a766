"""Learning from one demonstration, the goal scaling variants and their behaviour, bad input."""

import math

import dmp_reference as ref
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import dmp


Y0 = np.array([0.40, -0.20, 0.10])
G = np.array([0.55, 0.25, 0.12])  # the z axis moves 20 mm only
BUMP = np.array([0.05, 0.0, 0.15])


def family(t, goal, start=Y0, bump=BUMP, duration=1.0):
    """Minimum jerk from start to goal plus a bump 64 s^3 (1 - s)^3 (1 at s = 0.5)."""
    s = np.asarray(t)[:, None] / duration
    minimum_jerk = 10 * s**3 - 15 * s**4 + 6 * s**5
    return start + (goal - start) * minimum_jerk + 64 * s**3 * (1 - s) ** 3 * bump


@pytest.fixture(scope="module")
def demo():
    t = np.linspace(0.0, 1.0, 500)
    return t, family(t, G)


@pytest.fixture(scope="module")
def learned(demo):
    t, y = demo
    return {m: dmp.learn_dmp(t, y, num_basis=50, method=m) for m in dmp.METHODS}


def _rmse_mm(a, b):
    return 1e3 * float(np.sqrt(np.mean(np.sum((np.asarray(a) - np.asarray(b)) ** 2, axis=-1))))


def test_local_polynomial_derivatives_exact_for_cubics_on_any_grid():
    rng = np.random.default_rng(0)
    t = np.sort(rng.uniform(0, 2, 60))
    c = np.array([0.3, -1.0, 2.0, 0.7])
    y = np.stack([c[0] + c[1] * t + c[2] * t**2 + c[3] * t**3, np.sin(3 * t)], axis=1)
    v, a = dmp.local_polynomial_derivatives(jnp.asarray(t), jnp.asarray(y))
    np.testing.assert_allclose(v[:, 0], c[1] + 2 * c[2] * t + 3 * c[3] * t**2, atol=1e-8)
    np.testing.assert_allclose(a[:, 0], 2 * c[2] + 6 * c[3] * t, atol=1e-7)
    # a smooth non-polynomial: interior errors follow the O(h^2) Savitzky-Golay bound
    np.testing.assert_allclose(v[3:-3, 1], 3 * np.cos(3 * t[3:-3]), atol=2e-3)
    np.testing.assert_allclose(a[3:-3, 1], -9 * np.sin(3 * t[3:-3]), atol=0.1)


def test_small_spd_solve_matches_numpy():
    from dmp._derivatives import _small_spd_solve

    rng = np.random.default_rng(5)
    for k in (1, 3, 4, 7, 11):
        m = rng.normal(size=(k + 4, k))
        a, b = m.T @ m + 0.1 * np.eye(k), rng.normal(size=(k, 2))
        np.testing.assert_allclose(_small_spd_solve(jnp.asarray(a), jnp.asarray(b)), np.linalg.solve(a, b),
                                   rtol=1e-10, atol=1e-10)  # fmt: skip


def test_fit_weights_match_numpy_least_squares_and_lwr():
    rng = np.random.default_rng(1)
    n, nb = 200, 15
    x = np.exp(-math.log(100.0) * np.linspace(0, 1, n))
    f = rng.normal(size=(n, 2)).cumsum(axis=0)
    om = rng.uniform(0.5, 1.5, n)
    c, h = ref.centers_widths(nb, math.log(100.0), 0.05)
    kw = dict(centers=jnp.asarray(c), widths=jnp.asarray(h), sample_weights=jnp.asarray(om))
    w_ls = dmp.fit_weights(jnp.asarray(x), jnp.asarray(f), method="lstsq", regularization=0.0, **kw)
    w_lwr = dmp.fit_weights(jnp.asarray(x), jnp.asarray(f), method="lwr", **kw)
    design = np.array([[xi * p for p in ref.forcing(np.eye(nb), xi, c, h) / xi] for xi in x])
    sw = np.sqrt(om)[:, None]
    np.testing.assert_allclose(w_ls, np.linalg.lstsq(design * sw, f * sw, rcond=None)[0],
                               rtol=1e-7, atol=1e-7)  # fmt: skip
    for i in range(nb):  # Ijspeert 2013 LWR, basis by basis
        psi = np.exp(-h[i] * (x - c[i]) ** 2)
        expect = (om * psi * x) @ f / np.sum(om * psi * x * x)
        np.testing.assert_allclose(w_lwr[i], expect, rtol=1e-10)


def test_reproduces_the_closed_form_demonstration(demo, learned):
    t, y = demo
    for method, limit_mm in (("lstsq", 0.05), ("lwr", 0.5)):
        tr = dmp.rollout(learned[method], num_steps=500)
        np.testing.assert_allclose(tr.t, t, atol=1e-12)
        assert _rmse_mm(tr.y, y) < limit_mm, method
        assert 1e3 * np.linalg.norm(tr.y[-1] - G) < 0.1, method


def test_learns_from_non_uniform_sampling(demo):
    rng = np.random.default_rng(2)
    t = np.sort(np.concatenate([[0.0, 1.0], rng.uniform(0, 1, 498) ** 1.5]))  # dense early
    d = dmp.learn_dmp(t, family(t, G))
    tr = dmp.rollout(d, num_steps=500)
    assert _rmse_mm(tr.y, demo[1]) < 0.5


def test_all_variants_reproduce_the_demonstration_at_its_own_goal(demo):
    t, y = demo
    for variant in dmp.VARIANTS:
        d = dmp.learn_dmp(t, y, variant=variant)
        np.testing.assert_allclose(dmp.goal_scaling_matrix(d, d.start, d.goal), np.eye(3),
                                   atol=1e-15)  # fmt: skip
        assert _rmse_mm(dmp.rollout(d, num_steps=500).y, y) < 0.05, variant


def test_scaling_matrices_follow_their_formulas(learned):
    d = learned["lstsq"]
    u = G - Y0
    y0n, gn = Y0 + np.array([0.01, -0.02, 0.03]), G + np.array([0.2, -0.1, -0.25])
    un = gn - y0n
    m = np.asarray(dmp.goal_scaling_matrix(d, y0n, gn))
    np.testing.assert_allclose(m, np.eye(3) + np.outer(un - u, u) / (u @ u), atol=1e-12)
    np.testing.assert_allclose(m @ u, un, atol=1e-12)  # transport maps exactly
    orig = eqx_variant(d, "original")
    np.testing.assert_allclose(np.asarray(dmp.goal_scaling_matrix(orig, y0n, gn)),
                               np.diag(un / u), atol=1e-12)  # fmt: skip


def eqx_variant(d, variant):
    return dmp.DMP(d.weights, d.start, d.goal, d.tau, variant=variant)


def test_scaled_variant_keeps_the_deviation_and_scales_the_transport(demo, learned):
    # closed form of the scaled variant on this family: y' = y0 + (g' - y0) m(t) + M b(t),
    # i.e. the rollout differs from the family's path by (g' - g) (u . b(t)) / |u|^2
    t, _ = demo
    d = learned["lstsq"]
    u = G - Y0
    s = t[:, None]
    b = 64 * s**3 * (1 - s) ** 3 * BUMP
    for gn in (G + np.array([0.3, -0.3, 0.3]), G + np.array([-0.25, 0.1, -0.29])):
        tr = dmp.rollout(d, goal=gn, num_steps=500)
        predicted = family(t, gn) + np.outer((b @ u) / (u @ u), gn - G)
        assert _rmse_mm(tr.y, predicted) < 0.05
        assert 1e3 * np.linalg.norm(tr.y[-1] - gn) < 0.1  # reaches the goal at t = tau


def test_small_and_sign_changing_displacement_is_sane(demo):
    """20 mm of z in the demonstration, new goals 0.3 m above and below: no metre excursions."""
    t, y = demo
    goals = np.array([G + [0, 0, dz] for dz in (-0.3, -0.12, -0.02, 0.0, 0.02, 0.3)])
    excursion = {}
    for variant in dmp.VARIANTS:
        d = dmp.learn_dmp(t, y, variant=variant)
        ys = jax.vmap(lambda g, d=d: dmp.rollout(d, goal=g, num_steps=500).y)(jnp.asarray(goals))
        ref_paths = np.stack([family(t, g) for g in goals])
        excursion[variant] = float(np.max(np.abs(np.asarray(ys)[..., 2] - ref_paths[..., 2])))
    # the original (g - y0) scaling multiplies the 150 mm bump by up to 15 (and mirrors it)
    assert excursion["original"] > 1.0
    assert excursion["hoffmann"] < 0.1
    assert excursion["scaled"] < 0.03


def test_zero_displacement_axis_learns_and_scales_without_blowing_up():
    t = np.linspace(0, 1, 500)
    g0 = np.array([0.55, 0.25, 0.10])  # z returns to its start: g - y0 = 0 exactly
    y = family(t, g0)
    for variant in dmp.VARIANTS:
        d = dmp.learn_dmp(t, y, variant=variant)
        assert np.all(np.isfinite(d.weights))
        np.testing.assert_allclose(dmp.rollout(d, num_steps=500).y, y, atol=1e-4)
        tr = dmp.rollout(d, goal=g0 + np.array([0.0, 0.0, 0.2]), num_steps=500)
        assert np.all(np.isfinite(tr.y))
        if variant != "original":  # original: eps floor -> factor 1 + 0.2 / 1e-3
            assert np.max(np.abs(tr.y[:, 2] - family(t, g0)[:, 2])) < 0.25


def test_learning_is_jittable_and_vmappable(demo):
    t, y = demo
    ys = jnp.stack([jnp.asarray(y), jnp.asarray(y) + 0.1])
    batched = jax.jit(jax.vmap(lambda yy: dmp.learn_dmp(t, yy).weights))(ys)
    np.testing.assert_allclose(batched[1], dmp.learn_dmp(t, y + 0.1).weights, rtol=1e-9, atol=1e-9)


def test_bad_demonstrations_raise_clear_errors(demo):
    t, y = demo
    bad = y.copy()
    bad[17, 1] = np.nan
    with pytest.raises(ValueError, match="NaN or inf.*sample 17"):
        dmp.learn_dmp(t, bad)
    with pytest.raises(ValueError, match="at least 50"):
        dmp.learn_dmp(t[:40], y[:40], num_basis=50)
    t2 = t.copy()
    t2[100] = t2[99]
    with pytest.raises(ValueError, match="strictly increasing"):
        dmp.learn_dmp(t2, y)
    with pytest.raises(ValueError, match="time stamps but"):
        dmp.learn_dmp(t[:-1], y)
    with pytest.raises(ValueError, match="2-D"):
        dmp.learn_dmp(t, y[:, 0])
    with pytest.raises(ValueError, match="method"):
        dmp.learn_dmp(t, y, method="gmr")
    with pytest.raises(ValueError, match="variant"):
        dmp.learn_dmp(t, y, variant="pastor")
    with pytest.raises(Exception, match="NaN"):  # inside jit: a run-time error with the message
        jax.jit(lambda yy: dmp.learn_dmp(t, yy).weights)(jnp.asarray(bad))
    d = dmp.learn_dmp(t, y)
    with pytest.raises(ValueError, match=r"goal must have shape \(3,\)"):
        dmp.rollout(d, goal=G[:2], num_steps=10)
