"""Gradients of DMP rollouts w.r.t. weights, start, goal and tau against finite differences.

Independent reference: central finite differences of the plain NumPy loop integrator of
``dmp_reference`` (same equations, written step by step), in float64, for every entry of every
parameter. Quantities: the final position y(T) (a Jacobian) and a path cost
``sum_t |y_t - via|^2 dt + 0.1 |yd_T|^2``.

Bound: h = 1e-6 gives a truncation error about h^2 |L'''| ~ 1e-11 and a rounding error about
1e-16 |L| / h ~ 1e-10, so each derivative must match to 1e-6 relative to the largest derivative of
its parameter group (plus 1e-9 absolute).
"""

import dmp_reference as ref
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import dmp


NB, D, NS = 8, 2, 60
H = 1e-6
REL, ABS = 1e-6, 1e-9
VIA = np.array([0.2, -0.1])


def _dmp(variant, seed=0):
    rng = np.random.default_rng(seed)
    return dmp.DMP(weights=jnp.asarray(40.0 * rng.normal(size=(NB, D))), start=jnp.array([0.0, 0.1]),
                   goal=jnp.array([0.5, -0.3]), tau=jnp.asarray(0.6), variant=variant)  # fmt: skip


THETA = {"weights": None, "start": np.array([0.05, 0.2]), "goal": np.array([0.4, -0.45]), "tau": 0.5}


def _theta(d):
    t = dict(THETA)
    t["weights"] = np.asarray(d.weights)
    return t


def _jax_rollout(d, th, integrator):
    dd = eqx.tree_at(lambda m: m.weights, d, th["weights"])
    return dmp.rollout(dd, th["start"], th["goal"], th["tau"], num_steps=NS, integrator=integrator)


def _path_cost(y, yd, tau):
    dt = tau / (NS - 1)
    return jnp.sum((y - VIA) ** 2) * dt + 0.1 * jnp.sum(yd[-1] ** 2)


def _np_rollout(d, th, integrator):
    tau = float(th["tau"])
    return ref.rollout(th["weights"], np.asarray(d.start), np.asarray(d.goal), tau, np.asarray(th["start"]),
                       np.asarray(th["goal"]), num_steps=NS, dt=tau / (NS - 1), variant=d.variant,
                       integrator=integrator)  # fmt: skip


def _fd(fn, th):
    """Central differences of fn(theta) (array-valued) for every entry of every parameter."""
    out = {}
    for name, value in th.items():
        v = np.asarray(value, float)
        cols = []
        for i in range(v.size):
            e = np.zeros(v.size)
            e[i] = H
            plus, minus = dict(th), dict(th)
            plus[name] = (v.reshape(-1) + e).reshape(v.shape)
            minus[name] = (v.reshape(-1) - e).reshape(v.shape)
            cols.append((np.asarray(fn(plus)) - np.asarray(fn(minus))) / (2 * H))
        out[name] = np.moveaxis(np.array(cols), 0, -1).reshape(np.shape(fn(th)) + v.shape)
    return out


def _close(got, want):
    for name in want:
        g, w = np.asarray(got[name]), want[name]
        tol = REL * np.abs(w).max() + ABS
        assert np.abs(g - w).max() <= tol, (name, np.abs(g - w).max(), tol)


CASES = [("scaled", "rk4"), ("original", "rk4"), ("hoffmann", "rk4"), ("scaled", "euler")]


@pytest.mark.parametrize(("variant", "integrator"), CASES)
def test_final_position_and_path_cost_gradients_match_finite_differences(variant, integrator):
    d = _dmp(variant)
    th = _theta(d)
    jt = {k: jnp.asarray(v, jnp.float64) for k, v in th.items()}

    @jax.jit
    def derivs(t):
        final = jax.jacrev(lambda u: _jax_rollout(d, u, integrator).y[-1])(t)
        cost = jax.grad(lambda u: _path_cost(*_jax_rollout(d, u, integrator)[1:3], u["tau"]))(t)
        return final, cost

    final, cost = derivs(jt)
    fd_final = _fd(lambda u: _np_rollout(d, u, integrator)[0][-1], th)
    fd_cost = _fd(lambda u: float(_path_cost(*_np_rollout(d, u, integrator)[:2], u["tau"])), th)
    _close(final, fd_final)
    _close(cost, fd_cost)
    # the NumPy loop and the scan agree on the rollout itself
    np.testing.assert_allclose(np.asarray(_jax_rollout(d, jt, integrator).y), _np_rollout(d, th, integrator)[0],
                               atol=1e-10)  # fmt: skip


def test_forward_mode_equals_reverse_and_vmap_over_goals():
    d = _dmp("scaled", seed=3)
    jt = {k: jnp.asarray(v, jnp.float64) for k, v in _theta(d).items()}

    def final(t):
        return _jax_rollout(d, t, "rk4").y[-1]

    fwd = jax.jit(jax.jacfwd(final))(jt)
    rev = jax.jit(jax.jacrev(final))(jt)
    for k in jt:
        np.testing.assert_allclose(np.asarray(fwd[k]), np.asarray(rev[k]), rtol=1e-10, atol=1e-12)

    goals = jnp.asarray([[0.4, -0.45], [0.1, 0.3], [-0.2, 0.0]])

    def cost_of_goal(g):
        t = dict(jt, goal=g)
        return _path_cost(*_jax_rollout(d, t, "rk4")[1:3], t["tau"])

    batched = jax.jit(jax.vmap(jax.grad(cost_of_goal)))(goals)
    for i in range(3):
        np.testing.assert_allclose(np.asarray(batched[i]), np.asarray(jax.grad(cost_of_goal)(goals[i])),
                                   rtol=1e-12, atol=1e-14)  # fmt: skip
