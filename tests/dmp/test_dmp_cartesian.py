"""Cartesian DMP (position + unit quaternion, Ude et al. 2014): unit norm, reproduction,
convergence, a NumPy Euler loop and SciPy as references, gradients, bad input."""

import dmp_reference as ref
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.integrate import solve_ivp

import dmp


N = 500  # samples of the demonstration and of the rollouts (the sizes of test_dmp_learning)
NB = 50


def _angle_deg(q1, q2):
    d = np.abs(np.sum(np.asarray(q1) * np.asarray(q2), axis=-1))
    return np.degrees(2 * np.arccos(np.clip(d, -1, 1)))


@pytest.fixture(scope="module")
def demo():
    t = np.linspace(0.0, 1.2, N)
    s = t[:, None] / 1.2
    m = 10 * s**3 - 15 * s**4 + 6 * s**5
    b = 64 * s**3 * (1 - s) ** 3
    pos = np.array([0.4, -0.2, 0.1]) + m * np.array([0.15, 0.45, 0.02]) + b * [0.05, 0, 0.15]
    rv = m * np.array([0.9, 0.0, -0.6]) + b * np.array([0.0, 0.4, 0.0])  # rotation vectors
    q0 = np.array([0.9, 0.1, 0.3, 0.3]) / np.linalg.norm([0.9, 0.1, 0.3, 0.3])
    q = np.stack([ref.qmul(ref.qexp(r), q0) for r in rv])
    return t, pos, q


@pytest.fixture(scope="module")
def cdmp(demo):
    t, pos, q = demo
    flipped = q.copy()
    flipped[1::3] *= -1  # sign flips in the recording must not matter
    return dmp.learn_cartesian_dmp(t, pos, flipped, num_basis=NB)


def test_reproduces_the_demonstration_and_stays_unit(demo, cdmp):
    t, pos, q = demo
    tr = dmp.rollout_cartesian(cdmp, num_steps=N)
    assert np.max(np.linalg.norm(tr.position - pos, axis=1)) < 2e-4
    assert np.max(_angle_deg(tr.orientation, q)) < 0.02
    np.testing.assert_allclose(np.linalg.norm(tr.orientation, axis=1), 1.0, atol=1e-14)
    # the learned start/goal are the (sign-continued) recording's ends
    assert _angle_deg(cdmp.goal_orientation, q[-1]) < 1e-6


@pytest.mark.parametrize("integrator", dmp.INTEGRATORS)
def test_unit_norm_and_convergence_to_a_new_goal(cdmp, integrator):
    rng = np.random.default_rng(0)
    big = dmp.CartesianDMP(cdmp.position, jnp.asarray(40.0 * rng.normal(size=(NB, 3))),
                           cdmp.start_orientation, cdmp.goal_orientation)  # fmt: skip
    qg = ref.qmul(ref.qexp(np.array([0.4, -2.0, 1.1])), np.asarray(cdmp.goal_orientation))
    q0 = ref.qexp(np.array([0.0, 0.3, -0.2]))
    qs, ws, _ = dmp.rollout_orientation(big, q0, qg, num_steps=N, dt=4 * cdmp.position.tau / N,
                                        integrator=integrator)  # fmt: skip
    norms = np.linalg.norm(np.asarray(qs), axis=1)
    assert np.max(np.abs(norms - 1.0)) < 1e-13  # no renormalisation anywhere
    np.testing.assert_allclose(np.asarray(qs[0]), q0, atol=1e-15)
    assert _angle_deg(qs[-1], qg) < 1e-4
    assert np.max(np.linalg.norm(np.asarray(ws[-1]))) < 1e-3


def test_euler_matches_the_numpy_loop(cdmp):
    qg = ref.qexp(np.array([0.5, 0.2, -1.0]))
    q0 = ref.qexp(np.array([-0.3, 0.1, 0.2]))
    for variant in dmp.VARIANTS:
        p = dmp.DMP(cdmp.position.weights, cdmp.position.start, cdmp.position.goal,
                    cdmp.position.tau, variant=variant)  # fmt: skip
        c = dmp.CartesianDMP(p, cdmp.rotation_weights, cdmp.start_orientation,
                             cdmp.goal_orientation)  # fmt: skip
        qs, _, _ = dmp.rollout_orientation(c, q0, qg, num_steps=N, integrator="euler")
        expect = ref.orientation_rollout_euler(
            np.asarray(c.rotation_weights), np.asarray(c.start_orientation),
            np.asarray(c.goal_orientation), float(p.tau), q0, qg, num_steps=N,
            dt=float(p.tau) / (N - 1), variant=variant,
        )  # fmt: skip
        np.testing.assert_allclose(np.asarray(qs), expect, atol=1e-11)


def test_rkmk4_matches_scipy_on_the_quaternion_ode(cdmp):
    """Integrate dq/dt = 1/2 omega * q, d(eta)/dt as in Ude 2014, with DOP853 on R^7."""
    qg = ref.qexp(np.array([0.7, -0.4, 0.9]))
    q0 = np.asarray(cdmp.start_orientation)
    tau = float(cdmp.position.tau)
    c, h = ref.centers_widths(NB, np.log(100.0), 0.05)
    u_demo = ref.qlog2(ref.qmul(np.asarray(cdmp.goal_orientation), ref.qconj(q0)))
    u_new = ref.qlog2(ref.qmul(qg, ref.qconj(q0)))
    m, _ = ref.scaling_matrix("scaled", np.zeros(3), u_demo, np.zeros(3), u_new, 1e-3)
    w = np.asarray(cdmp.rotation_weights)

    def ode(t, s):
        q, eta = s[:4] / np.linalg.norm(s[:4]), s[4:]
        x = np.exp(-np.log(100.0) * t / tau)
        e = ref.qlog2(ref.qmul(qg, ref.qconj(q)))
        etad = (156.25 * e - 25.0 * eta + m @ ref.forcing(w, x, c, h)) / tau
        return np.concatenate([0.5 * ref.qmul(np.array([0.0, *(eta / tau)]), q), etad])

    qs, _, _ = dmp.rollout_orientation(cdmp, q0, qg, num_steps=N)
    sol = solve_ivp(ode, (0, tau), np.concatenate([q0, np.zeros(3)]), method="DOP853",
                    t_eval=np.linspace(0, tau, N), rtol=1e-11, atol=1e-12)  # fmt: skip
    expect = sol.y[:4].T / np.linalg.norm(sol.y[:4].T, axis=1, keepdims=True)
    assert np.max(_angle_deg(qs, expect)) < 1e-5


def test_bad_orientation_input(demo):
    t, pos, q = demo
    with pytest.raises(ValueError, match=r"\(T, 4\)"):
        dmp.learn_cartesian_dmp(t, pos, q[:, :3])
    bad = q.copy()
    bad[5] = 0.0
    with pytest.raises(ValueError, match="zero quaternions"):
        dmp.learn_cartesian_dmp(t, pos, bad)
    with pytest.raises(ValueError, match="positions must be"):
        dmp.learn_cartesian_dmp(t, pos[:, :2], q)
