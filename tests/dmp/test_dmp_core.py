"""Discrete DMP rollout: closed forms, a NumPy loop, SciPy, time scaling, jit/vmap, gradients."""

import math

import dmp_reference as ref
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.integrate import solve_ivp

import dmp


NB = 12  # basis functions in the small random DMPs of this file
NS = 300  # samples per rollout: one size for (nearly) all tests keeps the number of compiles low


def _random_dmp(variant, d=3, seed=0, scale=30.0, tau=0.8):
    rng = np.random.default_rng(seed)
    return dmp.DMP(
        weights=jnp.asarray(scale * rng.normal(size=(NB, d))),
        start=jnp.asarray(rng.uniform(-0.5, 0.5, d)),
        goal=jnp.asarray(rng.uniform(-0.5, 0.5, d)),
        tau=jnp.asarray(tau),
        variant=variant,
    )


@pytest.mark.parametrize("variant", ["original", "scaled"])
def test_zero_forcing_is_the_critically_damped_spring(variant):
    d = dmp.DMP(jnp.zeros((NB, 3)), jnp.array([0.1, -0.2, 0.0]), jnp.array([0.3, 0.4, 0.1]),
                jnp.array(0.8), variant=variant)  # fmt: skip
    y0, g = np.array([0.0, 0.5, 0.1]), np.array([-0.2, 0.1, 0.1])
    v0, tau = np.array([0.3, -1.0, 0.2]), 0.6
    tr = dmp.rollout(d, y0, g, tau, num_steps=NS, dt=0.003, start_velocity=v0)
    t = np.asarray(tr.t)[:, None]
    w = 25.0 / (2.0 * tau)  # double root of tau^2 s^2 + alpha tau s + alpha beta, beta = alpha/4
    a = y0 - g
    b = v0 + w * a
    y = g + (a + b * t) * np.exp(-w * t)
    yd = (b - w * (a + b * t)) * np.exp(-w * t)
    np.testing.assert_allclose(tr.y, y, atol=1e-7)  # RK4 truncation at w dt = 0.06
    np.testing.assert_allclose(tr.yd, yd, atol=1e-5)


def test_hoffmann_zero_forcing_matches_its_closed_form():
    # y'' + 2w y' + w^2 y = w^2 (g - (g - y0) exp(-l t)): moving-goal spring of Hoffmann 2009
    d = dmp.DMP(jnp.zeros((NB, 3)), jnp.zeros(3), jnp.ones(3), jnp.array(1.0), variant="hoffmann")
    y0, g, tau = np.array([0.2, -0.1, 0.0]), np.array([0.5, 0.3, -0.4]), 0.7
    tr = dmp.rollout(d, y0, g, tau, num_steps=NS, dt=0.003)
    t = np.asarray(tr.t)[:, None]
    w, lam = 25.0 / (2 * tau), math.log(100.0) / tau
    c = -(w**2) * (g - y0) / (w - lam) ** 2
    a = y0 - g - c
    b = lam * c + w * a
    y = g + c * np.exp(-lam * t) + (a + b * t) * np.exp(-w * t)
    np.testing.assert_allclose(tr.y, y, atol=1e-7)
    # no initial jump: the acceleration starts at 0
    np.testing.assert_allclose(tr.ydd[0], 0.0, atol=1e-12)


@pytest.mark.parametrize("variant", dmp.VARIANTS)
def test_starts_at_y0_and_converges_to_goal(variant):
    d = _random_dmp(variant, seed=1)
    y0, g = jnp.array([0.3, 0.1, -0.2]), jnp.array([-0.1, 0.4, 0.25])
    dt = 4 * d.tau / (NS - 1)  # four durations
    tr = dmp.rollout(d, y0, g, num_steps=NS, dt=dt)
    spring = dmp.rollout(eqx_replace(d, 0 * d.weights), y0, g, num_steps=NS, dt=dt)
    np.testing.assert_array_equal(tr.y[0], y0)
    np.testing.assert_array_equal(tr.yd[0], 0.0)
    np.testing.assert_allclose(tr.y[-1], g, atol=1e-6)
    np.testing.assert_allclose(tr.yd[-1], 0.0, atol=1e-5)
    assert np.max(np.abs(tr.y - spring.y)) > 0.02  # the forcing term did shape the path


@pytest.mark.parametrize("integrator", dmp.INTEGRATORS)
@pytest.mark.parametrize("variant", dmp.VARIANTS)
def test_scan_matches_plain_numpy_loop(variant, integrator):
    d = _random_dmp(variant, seed=2)
    y0, g, tau = np.array([0.2, 0.0, 0.1]), np.array([0.5, -0.3, 0.1005]), 0.9
    yd0 = np.array([0.1, 0.2, -0.3])
    n, dt = NS, 0.004
    tr = dmp.rollout(d, y0, g, tau, num_steps=n, dt=dt, start_velocity=yd0, integrator=integrator)
    y, yd, ydd = ref.rollout(
        d.weights, d.start, d.goal, tau, y0, g, num_steps=n, dt=dt, variant=variant,
        integrator=integrator, yd0=yd0,
    )  # fmt: skip
    np.testing.assert_allclose(tr.y, y, rtol=0, atol=1e-11)
    np.testing.assert_allclose(tr.yd, yd, rtol=0, atol=1e-10)
    np.testing.assert_allclose(tr.ydd, ydd, rtol=0, atol=1e-8)


def test_rk4_has_fourth_order_against_scipy():
    d = _random_dmp("scaled", seed=3, tau=1.0)
    y0, g, tau = np.array([0.1, 0.2, 0.0]), np.array([0.6, -0.1, 0.3]), 1.0
    c, h = ref.centers_widths(NB, math.log(100.0), 0.05)
    m, _ = ref.scaling_matrix("scaled", np.asarray(d.start), np.asarray(d.goal), y0, g, 1e-3)
    w = np.asarray(d.weights)

    def ode(t, s):
        y, z = s[:3], s[3:]
        x = math.exp(-math.log(100.0) * t / tau)
        e = -h * (x - c) ** 2
        psi = np.exp(e - e.max())
        f = m @ (x * (psi @ w) / psi.sum())
        return np.concatenate([z / tau, (25.0 * (6.25 * (g - y) - z) + f) / tau])

    errs = []
    for n in (NS, 2 * NS - 1):
        tr = dmp.rollout(d, y0, g, tau, num_steps=n)
        sol = solve_ivp(ode, (0, tau), np.concatenate([y0, 0 * y0]), method="DOP853",
                        t_eval=np.asarray(tr.t), rtol=1e-13, atol=1e-14)  # fmt: skip
        errs.append(np.max(np.abs(np.asarray(tr.y) - sol.y[:3].T)))
    assert errs[1] < 1e-8
    assert 12.0 < errs[0] / errs[1] < 20.0  # halving dt divides the error by ~2^4


def test_temporal_scaling_replays_the_same_path():
    d = _random_dmp("scaled", seed=4)
    a = dmp.rollout(d, num_steps=NS)
    b = dmp.rollout(d, tau=2.5 * d.tau, num_steps=NS)  # same phase samples, 2.5x slower
    np.testing.assert_allclose(b.t, 2.5 * a.t, rtol=1e-12)
    np.testing.assert_allclose(b.y, a.y, atol=1e-12)
    np.testing.assert_allclose(b.yd, a.yd / 2.5, atol=1e-10)
    np.testing.assert_allclose(b.ydd, a.ydd / 2.5**2, atol=1e-9)


def test_jit_and_vmap_over_goals_starts_and_durations():
    d = _random_dmp("scaled", seed=5)
    rng = np.random.default_rng(0)
    goals = jnp.asarray(rng.uniform(-0.5, 0.5, (4, 3)))
    starts = jnp.asarray(rng.uniform(-0.5, 0.5, (4, 3)))
    taus = jnp.asarray(rng.uniform(0.5, 1.5, 4))

    def run(y0, g, tau):
        return dmp.rollout(d, y0, g, tau, num_steps=NS).y

    batched = jax.jit(jax.vmap(run))(starts, goals, taus)
    only_goals = jax.vmap(lambda g: run(starts[0], g, taus[0]))(goals)  # forcing unbatched
    for i in range(4):
        np.testing.assert_allclose(batched[i], run(starts[i], goals[i], taus[i]), atol=1e-12)
        np.testing.assert_allclose(only_goals[i], run(starts[0], goals[i], taus[0]), atol=1e-12)


def eqx_replace(d, w):
    import equinox as eqx

    return eqx.tree_at(lambda m: m.weights, d, w)


def test_gradients_match_finite_differences():
    # the scaled variant: its forcing term depends on start and goal through M(y0', g')
    d = _random_dmp("scaled", seed=6)
    rng = np.random.default_rng(1)
    probe = jnp.asarray(rng.normal(size=(NS, 3)))

    def loss(w, y0, g, tau):
        tr = dmp.rollout(eqx_replace(d, w), y0, g, tau, num_steps=NS, dt=0.003)
        return jnp.sum(probe * tr.y) + 0.1 * jnp.sum(tr.yd[-1] ** 2)

    args = (d.weights, jnp.array([0.1, 0.2, -0.1]), jnp.array([0.4, -0.2, 0.3]), jnp.asarray(0.7))
    grads = jax.grad(loss, argnums=(0, 1, 2, 3))(*args)
    for i, gr in enumerate(grads):
        assert np.all(np.isfinite(gr))
        direction = jnp.asarray(rng.normal(size=np.shape(args[i])))
        eps = 1e-6
        plus = list(args)
        minus = list(args)
        plus[i] = args[i] + eps * direction
        minus[i] = args[i] - eps * direction
        fd = (loss(*plus) - loss(*minus)) / (2 * eps)
        np.testing.assert_allclose(jnp.sum(gr * direction), fd, rtol=1e-6, atol=1e-8)


def test_bad_rollout_inputs_raise_clear_errors():
    d = _random_dmp("scaled", seed=7)
    with pytest.raises(ValueError, match=r"goal must have shape \(3,\)"):
        dmp.rollout(d, goal=jnp.zeros(2), num_steps=10)
    with pytest.raises(ValueError, match=r"start must have shape \(3,\)"):
        dmp.rollout(d, start=jnp.zeros((3, 1)), num_steps=10)
    with pytest.raises(ValueError, match="tau must be a scalar"):
        dmp.rollout(d, tau=jnp.ones(2), num_steps=10)
    with pytest.raises(ValueError, match="num_steps"):
        dmp.rollout(d, num_steps=1)
    with pytest.raises(ValueError, match="integrator"):
        dmp.rollout(d, num_steps=10, integrator="midpoint")
    with pytest.raises(ValueError, match="variant"):
        dmp.DMP(d.weights, d.start, d.goal, d.tau, variant="pastor")
    with pytest.raises(ValueError, match=r"goal must have shape \(3,\)"):
        jax.vmap(lambda g: dmp.rollout(d, goal=g, num_steps=10).y)(jnp.zeros((4, 2)))
