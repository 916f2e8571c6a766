"""Implicit derivatives of the retargeting solution (retarget._implicit) against finite differences.

Independent reference: central finite differences of *re-solving* with the public
:func:`retarget.solve_arm` (candidates, bounded LM), each re-solve polished by three Newton steps on
its free joints (Hessian of :func:`retarget.objective` through :func:`retarget.chain_tcp`), because
LM stops where the objective no longer decreases in floating point (about 1e-8 rad here), which
finite differences would amplify. The TCP weight lambda is static in :class:`SolverConfig`, so its
finite difference uses the exact equivalence ``lambda |dp|^2 / (2 l)^2 = |dp|^2 / (2 l')^2`` with
``l' = l / sqrt(lambda)`` (the arm length appears nowhere else in the solve).

Bound: with h = 1e-5 the truncation error is about h^2 |q'''| ~ 1e-9 and the polished solve noise
about 1e-14 / h = 1e-9, so every Jacobian entry must match to 1e-6 relative to the largest entry of
its column (float64).
"""

import dataclasses

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from retarget import ArmFrame, ArmKinematics, SerialChain, SolverConfig, chain_tcp, objective, solve_arm
from retarget._implicit import ArmParameters, _objective, solution_jacobian, solve_arm_implicit


H = 1e-5
REL = 1e-6
CFG = SolverConfig(eps1=0.0, eps2=1e-13, max_steps=300, check_reachability=False)


def _rot_x(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])


def _arm() -> ArmKinematics:
    """A 5-DoF arm (shoulder x, y, z; elbow; forearm twist), redundant for a 3-D target."""
    fixed = np.tile(np.eye(4), (5, 1, 1))
    fixed[1, :3, :3] = _rot_x(0.1)
    fixed[3, :3, 3] = (0.0, 0.02, -0.30)
    fixed[4, :3, 3] = (0.0, 0.0, -0.12)
    axes = np.array([[1.0, 0, 0], [0, 1, 0], [0, 0, 1], [1, 0, 0], [0, 0, 1]])
    chain = SerialChain(jnp.asarray(fixed), jnp.asarray(axes), jnp.asarray([0.0, 0.03, -0.16]), (False,) * 5)
    lower = jnp.array([-2.0, -1.2, -1.5, -2.4, -1.4])
    upper = jnp.array([2.0, 1.2, 1.5, -0.05, 1.4])
    return ArmKinematics(chain, lower, upper, jnp.asarray(0.6))


def _cases(kin):
    """(interior case, a case with the elbow pinned at its upper bound)."""
    ref_a = jnp.array([0.4, -0.3, 0.5, -1.1, 0.2])
    tgt_a = chain_tcp(kin.chain, ref_a + jnp.array([0.25, 0.2, -0.3, 0.3, 0.1])) + jnp.array([0.04, -0.03, 0.02])
    ref_b = jnp.array([0.3, 0.2, -0.2, 0.1, 0.3])  # elbow reference beyond its bound (Eq. 2)
    tgt_b = chain_tcp(kin.chain, jnp.array([0.5, 0.3, -0.1, -0.05, 0.2])) + jnp.array([0.0, 0.1, -0.15])
    one = jnp.ones(5)
    return [ArmParameters(ref_a, tgt_a, one, jnp.asarray(1.0)),
            ArmParameters(ref_b, tgt_b, one.at[1].set(0.5), jnp.asarray(2.0))]  # fmt: skip


def _directions(kin, p):
    """Unit tangents of every parameter entry plus the elbow's upper bound: (name, dkin, dp)."""
    zk = jax.tree.map(jnp.zeros_like, kin)
    zp = jax.tree.map(jnp.zeros_like, p)
    out = []
    for field in ArmParameters._fields:
        size = np.size(getattr(p, field))
        for i in range(size):
            e = np.zeros(size)
            e[i] = 1.0
            d = jnp.asarray(e.reshape(np.shape(getattr(p, field))))
            out.append((f"{field}[{i}]", zk, zp._replace(**{field: d})))
    out.append(("upper[3]", eqx.tree_at(lambda k: k.upper, zk, zk.upper.at[3].set(1.0)), zp))
    return out


def _as_frame(kin, p, dk, dp, h):
    """The re-solve problem for theta + h d, as a (kin, ArmFrame) for solve_arm (lambda as length)."""
    k = jax.tree.map(lambda a, b: a + h * b, kin, dk)
    q = jax.tree.map(lambda a, b: a + h * b, p, dp)
    k = eqx.tree_at(lambda m: m.length, k, k.length / jnp.sqrt(q.tcp_weight / CFG.tcp_weight))
    return k, ArmFrame(q.reference, q.reference, q.target, q.weights)


def _s_prime(q, k, fr):
    ref = jnp.clip(fr.reference, k.lower, k.upper)
    return objective(q, ref, chain_tcp(k.chain, q), fr.target, k.length, fr.weights, CFG.tcp_weight)


@eqx.filter_jit
def _resolve(kins, frames):
    """solve_arm for every problem: (LM result, after three Newton steps on its free joints)."""

    def one(k, fr):
        q_lm = solve_arm(CFG, k, fr).q
        free = (q_lm > k.lower) & (q_lm < k.upper)

        def newton(_, q):
            g = jnp.where(free, jax.grad(_s_prime)(q, k, fr), 0.0)
            hess = jax.hessian(_s_prime)(q, k, fr)
            hess = jnp.where(free[:, None] & free[None, :], hess, jnp.eye(len(q)))
            return q - jnp.linalg.solve(hess, g)

        return q_lm, jax.lax.fori_loop(0, 3, newton, q_lm)

    return jax.vmap(one)(kins, frames)


@eqx.filter_jit
def _implicit(kin, ps, dks, dps, cts):
    """Per case: the solution, forward derivatives along every direction (jax.linearize) and the
    reverse-mode derivative of <ct, q> (its transpose, what jax.grad computes)."""

    def one(p, dk, dp, ct):
        def f(k, pp):
            s = solve_arm_implicit(CFG, k, pp)
            return (s.q, s.objective), (s.active, s.kkt_residual)

        (q, obj), lin, (active, kkt) = jax.linearize(f, kin, p, has_aux=True)
        dq, dobj = jax.vmap(lin)(dk, dp)
        _, grad_p = jax.linear_transpose(lin, kin, p)((ct, jnp.zeros_like(obj)))
        return q, dq, dobj, grad_p, active, kkt

    return jax.vmap(one)(ps, dks, dps, cts)


def _stack(xs):
    return jax.tree.map(lambda *v: jnp.stack(v), *xs)


def _zero_residual_case(kin):
    ref = jnp.array([0.2, -0.4, 0.3, -0.9, 0.1])
    return ArmParameters(ref, chain_tcp(kin.chain, ref), jnp.ones(5), jnp.asarray(1.0))


@pytest.fixture(scope="module")
def results():
    kin = _arm()
    cases = _cases(kin)
    dirs = [_directions(kin, p) for p in cases]
    names = [d[0] for d in dirs[0]]
    cts = jnp.stack([jnp.arange(1.0, 6.0), jnp.arange(5.0, 0.0, -1.0)])
    q, dq, dobj, grad_p, active, kkt = _implicit(
        kin, _stack(cases), _stack([_stack([d[1] for d in ds]) for ds in dirs]),
        _stack([_stack([d[2] for d in ds]) for ds in dirs]), cts)  # fmt: skip
    # re-solves: theta +- h d for every case and direction, theta itself, and the zero-residual
    # case's target directions
    zk = jax.tree.map(jnp.zeros_like, kin)
    probs = [_as_frame(kin, p, dk, dp, s * H) for p, ds in zip(cases, dirs) for _, dk, dp in ds for s in (1.0, -1.0)]
    probs += [_as_frame(kin, p, zk, jax.tree.map(jnp.zeros_like, p), 0.0) for p in cases]
    pz = _zero_residual_case(kin)
    zdirs = [d for d in _directions(kin, pz) if d[0].startswith("target")]
    probs += [_as_frame(kin, pz, dk, dp, s * H) for _, dk, dp in zdirs for s in (1.0, -1.0)]
    q_lm, q_pol = (np.asarray(x) for x in _resolve(_stack([k for k, _ in probs]), _stack([f for _, f in probs])))
    nd = len(names)
    fd = ((q_pol[0 : 4 * nd : 2] - q_pol[1 : 4 * nd : 2]) / (2 * H)).reshape(2, nd, -1)
    base = q_lm[4 * nd : 4 * nd + 2]
    fd_zero = ((q_pol[4 * nd + 2 :: 2] - q_pol[4 * nd + 3 :: 2]) / (2 * H)).T  # [n, 3]
    return {"kin": kin, "cases": cases, "dirs": dirs, "names": names, "q": np.asarray(q), "dq": np.asarray(dq),
            "dobj": np.asarray(dobj), "grad": grad_p, "cts": np.asarray(cts), "active": np.asarray(active),
            "kkt": np.asarray(kkt), "fd": fd, "solve_arm_q": base, "fd_zero": fd_zero}  # fmt: skip


def test_primal_is_solve_arm_and_kkt(results):
    kin = results["kin"]
    np.testing.assert_allclose(results["q"], results["solve_arm_q"], atol=1e-7)
    assert np.all(results["kkt"] < 1e-8)
    assert not results["active"][0].any()
    assert results["active"][1].tolist() == [False, False, False, True, False]
    assert results["q"][1][3] == float(kin.upper[3])


def test_jacobian_matches_finite_differences_of_resolving(results):
    worst = 0.0
    for c in (0, 1):
        for k, name in enumerate(results["names"]):
            a, b = results["dq"][c, k], results["fd"][c, k]
            err = np.abs(a - b).max() / max(np.abs(b).max(), 1e-3)
            worst = max(worst, err)
            assert err < REL, (c, name, a, b)
    assert worst < REL


def test_active_joint_has_zero_derivative_except_along_its_bound(results):
    for k, name in enumerate(results["names"]):
        expect = 1.0 if name == "upper[3]" else 0.0
        assert results["dq"][1, k][3] == expect, name


def test_objective_derivative_is_the_envelope_theorem(results):
    """dS'(q*(theta); theta)/dtheta = partial dS'/dtheta at fixed q* (grad_q S' = 0 on free joints)."""
    kin, p = results["kin"], results["cases"][0]
    partial = jax.grad(_objective, argnums=2)(jnp.asarray(results["q"][0]), kin, p)
    for k, (name, _dk, dp) in enumerate(results["dirs"][0]):
        if not name.startswith("upper"):
            want = sum(float(jnp.vdot(a, b)) for a, b in zip(partial, dp))
            assert abs(results["dobj"][0, k] - want) <= 1e-9 * (1 + abs(want)), name


def test_reverse_mode_agrees_with_forward(results):
    """<ct, dq/dtheta_i> from the transpose equals the forward derivative along each direction."""
    for c in (0, 1):
        grad = jax.tree.map(lambda x: np.asarray(x)[c], results["grad"])
        for k, (name, _dk, dp) in enumerate(results["dirs"][c]):
            if name.startswith("upper"):
                continue
            rev = sum(float(np.vdot(g, np.asarray(d))) for g, d in zip(grad, dp))
            fwd = float(results["cts"][c] @ results["dq"][c, k])
            assert abs(rev - fwd) <= 1e-9 * (1 + abs(fwd)), (c, name)


def test_solution_jacobian_and_gauss_newton_at_zero_residual(results):
    """solution_jacobian vs finite differences; with the target at FK(reference), q* = reference and
    S' = 0, so the residual-curvature terms that Gauss-Newton drops vanish and both Hessians give
    the same derivative."""
    kin = results["kin"]
    pz = _zero_residual_case(kin)
    f = jax.jit(lambda pp: (solution_jacobian(CFG, kin, pp).target,
                            solution_jacobian(CFG, kin, pp, hessian="gauss_newton").target))  # fmt: skip
    exact, gn = (np.asarray(x) for x in f(pz))
    fd = results["fd_zero"]
    scale = np.abs(fd).max(axis=0)
    assert np.all(np.abs(exact - fd).max(axis=0) / scale < REL)
    assert np.all(np.abs(gn - fd).max(axis=0) / scale < REL)


def test_bad_settings_are_refused():
    kin = _arm()
    p = _cases(kin)[0]
    with pytest.raises(ValueError, match="hessian"):
        solve_arm_implicit(CFG, kin, p, hessian="bfgs")
    with pytest.raises(ValueError, match="escalation"):
        solve_arm_implicit(dataclasses.replace(CFG, tcp_tolerance=0.01), kin, p)
    with pytest.raises(ValueError, match="target"):
        solve_arm_implicit(CFG, kin, p._replace(target=jnp.zeros(2)))


def test_retarget_implicit_matches_retarget_and_finite_differences(shared_data):
    """The per-problem wrapper: its solution is retarget()'s (batch mode, no reachability pass),
    and d(mean TCP error)/d lambda matches central differences of itself (h = 1e-4: the LM
    tolerance limits this one to 1e-3 relative)."""
    from retarget import read_mmm, retarget, retarget_problem, robot_model
    from retarget._implicit import retarget_implicit

    path = shared_data / "mmm" / "wave_left01.xml"
    if not path.is_file():
        pytest.skip(f"{path} not found")
    m = read_mmm(path)
    sel = np.linspace(0, len(m.timestamps) - 1, 3).astype(int)
    m = m._replace(timestamps=m.timestamps[sel], root_position=m.root_position[sel],
                   root_rotation=m.root_rotation[sel], joint_angles=m.joint_angles[sel])  # fmt: skip
    robot = robot_model("armar3b")
    cfg = SolverConfig(check_reachability=False)
    problem = retarget_problem(robot, m)

    @jax.jit
    def run(lam):
        def loss(x):
            s = retarget_implicit(robot, problem, cfg, tcp_weight=x)
            return jnp.mean(s.tcp_error), s.q

        return jax.jvp(loss, (lam,), (jnp.ones_like(lam),), has_aux=True)

    _, deriv, q = run(jnp.asarray(1.0))
    want = retarget(robot, problem, cfg)
    for a, arm in enumerate(robot.arms):
        np.testing.assert_allclose(np.asarray(q)[:, a], want.q[:, list(arm.joint_index)], atol=1e-7)
    h = 1e-4
    fd = (float(run(jnp.asarray(1.0 + h))[0]) - float(run(jnp.asarray(1.0 - h))[0])) / (2 * h)
    assert abs(float(deriv) - fd) <= 1e-3 * abs(fd) + 1e-8, (float(deriv), fd)
    assert float(deriv) < 0  # a larger TCP weight pulls the TCPs closer to their targets
