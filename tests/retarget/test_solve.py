"""Paper B, Sec. V: candidates (Eqs. 2-6), bounded LM (Eqs. 7-12), termination and reachability.

Independent references: a brute-force NumPy evaluation of Eq. 6 over every candidate built with
itertools (TCPs from kinematics' tree FK); finite-difference gradients of Eq. 8 through the tree FK
for the optimality (KKT) check; the closed-form bound-constrained minimum of a separable problem.
"""

import dataclasses
import functools
import itertools
import math

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from kinematics import frame_positions
from retarget import (
    ArmFrame,
    SolverConfig,
    arm_kinematics,
    bounded_least_squares,
    initial_estimate,
    robot_model,
    solve_arm,
)


@functools.cache
def armar():
    robot = robot_model("armar3b")
    return robot, arm_kinematics(robot)


def _tree_tcp(arm, q):
    return np.asarray(frame_positions(arm.chain, jnp.asarray(q), ("tcp",)))[..., 0, :]


def _eq1(q, ref, p, target, l_arm, w, lam):
    n = len(q)
    return 2 - np.sum(w * (ref - q) ** 2) / (n * math.pi**2) - lam * np.sum((target - p) ** 2) / (3 * (2 * l_arm) ** 2)


def _frame(robot, a, rng, spread=0.4, outside=False):
    arm = robot.arms[a]
    lo, hi = np.asarray(arm.lower), np.asarray(arm.upper)
    ref = rng.uniform(lo + 0.2, hi - 0.2)
    if outside:
        ref[1] = hi[1] + 0.3  # one joint beyond its bound: fixed at it (Eq. 2, 4)
    prev = ref - rng.uniform(-0.1, 0.1, size=ref.shape)
    target = _tree_tcp(arm, np.clip(ref + rng.uniform(-spread, spread, size=ref.shape), lo, hi))
    return ArmFrame(jnp.asarray(ref), jnp.asarray(prev), jnp.asarray(target), jnp.ones(len(ref)))


@pytest.mark.parametrize("outside", [False, True])
def test_candidate_init_is_the_brute_force_argmax(outside):
    robot, kins = armar()
    rng = np.random.default_rng(3 + outside)
    arm, kin = robot.arms[0], kins[0]
    lo, hi = np.asarray(arm.lower), np.asarray(arm.upper)
    for _ in range(2):
        fr = _frame(robot, 0, rng, outside=outside)
        ref, prev = np.asarray(fr.reference), np.asarray(fr.previous)
        # Eqs. 2-5 written out
        sig = np.clip(ref, lo, hi)
        alpha = (ref >= lo) & (ref <= hi)
        delta = sig - np.clip(prev, lo, hi)
        cands = np.array([np.clip(sig + alpha * np.array(b) * delta, lo, hi)
                          for b in itertools.product((-1, 0, 1), repeat=7)])  # fmt: skip
        p = _tree_tcp(arm, cands)
        score = np.array([_eq1(c, sig, pc, np.asarray(fr.target), float(kin.length), np.ones(7), 1.0)
                          - np.linalg.norm(sig - c) for c, pc in zip(cands, p)])  # fmt: skip
        best = cands[np.argmax(score)]
        for method in ("factored", "vmap"):
            got = np.asarray(jax.jit(lambda k, f, m=method: initial_estimate(k, f, 1.0, m))(kin, fr))
            np.testing.assert_allclose(got, best, atol=1e-12)
        if outside:
            assert got[1] == hi[1]  # the joint beyond its bound stays fixed at it


@functools.cache
def _solver(bounds):
    cfg = SolverConfig(bounds=bounds, check_reachability=False)
    return cfg, eqx.filter_jit(jax.vmap(lambda k, f: solve_arm(cfg, k, f), in_axes=(None, 0)))


def _stack(frames):
    return jax.tree.map(lambda *x: jnp.stack(x), *frames)


def _fd_gradient(arm, kin, fr, q, h=1e-6):
    ref = np.clip(np.asarray(fr.reference), np.asarray(kin.lower), np.asarray(kin.upper))

    def s_prime(x):
        tcp = _tree_tcp(arm, x)
        return 2 - _eq1(x, ref, tcp, np.asarray(fr.target), float(kin.length), np.asarray(fr.weights), 1.0)

    g = np.zeros_like(q)
    for i in range(len(q)):
        e = np.zeros_like(q)
        e[i] = h
        g[i] = (s_prime(q + e) - s_prime(q - e)) / (2 * h)
    return g


def _kkt_frames():
    robot, kins = armar()
    rng = np.random.default_rng(7)
    return [_frame(robot, 1, rng, spread=0.8, outside=k % 2 == 1) for k in range(6)]


@pytest.mark.parametrize("bounds", ["active_set", "sin"])
def test_lm_within_bounds_and_kkt(bounds):
    """The result satisfies the bounds and the projected gradient of Eq. 8 vanishes (KKT)."""
    robot, kins = armar()
    arm, kin = robot.arms[1], kins[1]
    frames = _kkt_frames()
    cfg, solve = _solver(bounds)
    sol = solve(kin, _stack(frames))
    q = np.asarray(sol.q)
    lo, hi = np.asarray(arm.lower), np.asarray(arm.upper)
    assert np.all(q >= lo - 1e-12) and np.all(q <= hi + 1e-12)
    tol = {"active_set": 1e-6, "sin": 1e-4}[bounds]
    for k, fr in enumerate(frames):
        g = _fd_gradient(arm, kin, fr, q[k])
        projected = q[k] - np.clip(q[k] - g, lo, hi)
        assert np.linalg.norm(projected) < tol, (bounds, k, projected)
    assert np.all(np.asarray(sol.num_steps) <= cfg.max_steps)


def test_paper_projection_is_feasible_but_can_stall():
    """Paper B's projection after each step keeps the bounds, but a step computed with the pinned
    joints free and then clipped can stall short of the optimum; the active-set variant (the
    default) reaches an objective at least as low on every frame."""
    robot, kins = armar()
    kin = kins[1]
    frames = _stack(_kkt_frames())
    _, proj = _solver("project")
    _, act = _solver("active_set")
    sp, sa = proj(kin, frames), act(kin, frames)
    lo, hi = np.asarray(kin.lower), np.asarray(kin.upper)
    assert np.all(np.asarray(sp.q) >= lo - 1e-12) and np.all(np.asarray(sp.q) <= hi + 1e-12)
    assert np.all(np.asarray(sa.objective) <= np.asarray(sp.objective) + 1e-12)


def test_zero_joint_weight_meets_reachable_target():
    robot, kins = armar()
    rng = np.random.default_rng(11)
    arm, kin = robot.arms[0], kins[0]
    lo, hi = np.asarray(arm.lower), np.asarray(arm.upper)
    frames = []
    for _ in range(6):  # the batch size of the KKT tests: their compiled solve is reused
        qt = rng.uniform(lo, hi)
        target = _tree_tcp(arm, qt)
        ref = np.clip(qt + rng.uniform(-0.3, 0.3, 7), lo, hi)  # the human posture near a solution
        frames.append(ArmFrame(jnp.asarray(ref), jnp.asarray(ref), jnp.asarray(target), jnp.zeros(7)))
    _, solve = _solver("active_set")
    sol = solve(kin, _stack(frames))
    err = np.linalg.norm(_tree_tcp(arm, np.asarray(sol.q)) - np.stack([f.target for f in frames]), axis=-1)
    assert np.all(err < 1e-6), err


def test_unreachable_target_is_reported_not_raised():
    robot, kins = armar()
    kin = kins[0]
    ref = jnp.asarray(np.asarray(robot.arms[0].reference))
    far = ArmFrame(ref, ref, jnp.array([0.0, 0.0, -2.0]), jnp.ones(7))  # 2 m away: out of reach
    near = ArmFrame(ref, ref, jnp.asarray(_tree_tcp(robot.arms[0], np.clip(ref, kin.lower, kin.upper))), jnp.ones(7))
    cfg = SolverConfig()
    f = eqx.filter_jit(lambda k, fr: solve_arm(cfg, k, fr))
    s_far, s_near = f(kin, far), f(kin, near)
    assert not bool(s_far.reachable) and float(s_far.tcp_error) > 1.0
    assert bool(s_near.reachable)


def test_bounded_least_squares_separable_closed_form():
    """min sum (y_i - c_i)^2 on a box is clip(c); every bound method gets it."""
    c = jnp.array([-2.0, 0.3, 5.0, 0.9])
    lo, hi = jnp.array([-1.0, -1.0, -1.0, -1.0]), jnp.array([1.0, 1.0, 1.0, 1.0])
    for b in ("project", "active_set", "sin"):
        y, steps = bounded_least_squares(lambda y, a: y - a, jnp.zeros(4), c, lo, hi, bounds=b, max_steps=200)
        np.testing.assert_allclose(np.asarray(y), np.clip(np.asarray(c), -1, 1), atol=1e-5 if b == "sin" else 1e-9)


def test_config_validation():
    with pytest.raises(ValueError, match="bounds"):
        SolverConfig(bounds="clip")
    with pytest.raises(ValueError, match="candidates"):
        SolverConfig(candidates="all")
    with pytest.raises(ValueError, match="tcp_weight"):
        SolverConfig(tcp_weight=-1.0)
    assert dataclasses.replace(SolverConfig(), tcp_weight=3.0).tcp_weight == 3.0


def test_factored_candidate_tcps_and_distances_match_tree_fk():
    """The meet-in-the-middle grid (and its squared distances, formed without the TCPs) against the
    tree FK of every candidate built with itertools."""
    from retarget._solve import _candidate_sq_distances, factored_candidate_tcps

    robot, kins = armar()
    rng = np.random.default_rng(5)
    arm, kin = robot.arms[1], kins[1]
    lo, hi = np.asarray(arm.lower), np.asarray(arm.upper)
    values = np.sort(rng.uniform(lo[:, None], hi[:, None], size=(7, 3)), axis=1)
    cands = np.array([values[np.arange(7), c] for c in itertools.product(range(3), repeat=7)])
    expect = _tree_tcp(arm, cands)  # [3^7, 3]
    got = np.asarray(jax.jit(factored_candidate_tcps)(kin, jnp.asarray(values)))
    np.testing.assert_allclose(got.T, expect, atol=1e-12)
    target = expect[1234] + np.array([0.05, -0.02, 0.01])
    d2 = np.asarray(jax.jit(_candidate_sq_distances)(kin, jnp.asarray(values), jnp.asarray(target))).reshape(-1)
    np.testing.assert_allclose(d2, np.sum((expect - target) ** 2, axis=-1), atol=1e-12)


def test_spd_solve_matches_numpy():
    from retarget._solve import _spd_solve

    rng = np.random.default_rng(2)
    for mu in (1e-3, 1e-9):
        j = rng.normal(size=(10, 7))
        a = j.T @ j + mu * np.eye(7)
        b = rng.normal(size=7)
        np.testing.assert_allclose(np.asarray(_spd_solve(jnp.asarray(a), jnp.asarray(b))), np.linalg.solve(a, b),
                                   rtol=1e-8)  # fmt: skip


def test_reach_bound_contains_sampled_tcps_and_is_tight():
    """No configuration (sampled over the full joint circle, ignoring limits) gets the TCP farther
    from the first joint than the bound, and the best sample comes close to it (not vacuous)."""
    from retarget._solve import beyond_reach, reach_bound

    robot, kins = armar()
    rng = np.random.default_rng(9)
    for a in (0, 1):
        centre, radius = (np.asarray(x) for x in reach_bound(kins[a]))
        q = rng.uniform(-np.pi, np.pi, size=(20000, 7))
        dist = np.linalg.norm(_tree_tcp(robot.arms[a], q) - centre, axis=-1)
        assert dist.max() <= radius + 1e-12
        assert dist.max() > 0.9 * radius
        assert bool(beyond_reach(kins[a], jnp.asarray(centre + [0.0, 0.0, radius + 0.01]), 1e-3))
        assert not bool(beyond_reach(kins[a], jnp.asarray(centre + [0.0, 0.0, radius]), 1e-3))


def _escalation_frames(robot, kins):
    """Arm 0 frames: a reachable target far from the reference posture (the optimum of Eq. 8 misses
    it by more than the tolerance), one inside the reach bound but outside the joint ranges, and
    one 2 m away (beyond the reach bound)."""
    arm, kin = robot.arms[0], kins[0]
    lo, hi = np.asarray(arm.lower), np.asarray(arm.upper)
    ref = np.clip(np.asarray(arm.reference), lo, hi)
    qt = np.clip(ref + np.array([0.6, 0.4, -0.5, 0.5, 0.0, 0.0, 0.0]), lo, hi)
    behind = ref.copy()
    behind[0] = hi[0] + 2.0  # far past the first joint's range
    targets = [_tree_tcp(arm, qt), _tree_tcp(arm, behind), np.array([0.0, 0.0, -2.0])]
    return [ArmFrame(jnp.asarray(ref), jnp.asarray(ref), jnp.asarray(t), jnp.ones(7)) for t in targets]


def test_re_solve_runs_only_where_a_bounded_configuration_meets_the_tolerance():
    from retarget._solve import reach_distance

    robot, kins = armar()
    kin = kins[0]
    cfg = SolverConfig(tcp_weight=1.0, tcp_tolerance=0.02)
    plain = dataclasses.replace(cfg, tcp_tolerance=math.inf)
    solve = eqx.filter_jit(lambda c, k, fr: solve_arm(c, k, fr))
    reach, inside, far = _escalation_frames(robot, kins)
    a, b = solve(plain, kin, reach), solve(cfg, kin, reach)
    assert float(a.tcp_error) > 0.02 and float(b.tcp_error) <= 0.02  # the re-solve met the tolerance
    assert bool(a.reachable) and bool(b.reachable)
    for frame in (inside, far):
        a, b = solve(plain, kin, frame), solve(cfg, kin, frame)
        d = float(eqx.filter_jit(reach_distance)(kin, frame.target, a.q, cfg))
        assert d > 0.02  # no bounded configuration found within the tolerance ...
        np.testing.assert_array_equal(np.asarray(a.q), np.asarray(b.q))  # ... so no re-solve ran
        assert int(a.num_steps) == int(b.num_steps) and not bool(b.reachable)


def test_re_solve_stops_when_a_round_gains_too_little():
    """escalation_min_gain: after a round that brought the TCP less than it nearer, no more rounds."""
    from retarget._solve import _lm, escalate

    robot, kins = armar()
    kin = kins[0]
    frame = _escalation_frames(robot, kins)[0]
    cfg = SolverConfig(tcp_weight=1.0, tcp_tolerance=1e-9, max_escalations=3, escalation_min_gain=10.0)
    q0, s0 = eqx.filter_jit(lambda k: _lm(cfg, k, frame, frame.reference, 1.0))(kin)
    q1, _ = eqx.filter_jit(lambda k: _lm(cfg, k, frame, q0, 4.0))(kin)  # one round by hand
    q, _ = eqx.filter_jit(lambda k: escalate(cfg, k, frame, q0, s0))(kin)
    np.testing.assert_allclose(np.asarray(q), np.asarray(q1), atol=1e-12)
    q_all, _ = eqx.filter_jit(lambda k: escalate(dataclasses.replace(cfg, escalation_min_gain=0.0), k, frame, q0, s0))(kin)
    assert not np.allclose(np.asarray(q_all), np.asarray(q1), atol=1e-9)  # without the rule, more rounds


def test_batch_retarget_finishes_frames_as_the_per_frame_solve():
    """retarget()'s staged host passes (check, then re-solve) give solve_arm's per-frame results."""
    from retarget import RetargetProblem, retarget

    robot, kins = armar()
    frames = _escalation_frames(robot, kins)
    n_frames = len(frames)
    arm0 = np.asarray(robot.arms[0].joint_index)
    reference = np.tile(np.clip(np.asarray(robot.reference), robot.tree.lower, robot.tree.upper), (n_frames, 1))
    reference[:, arm0] = np.stack([np.asarray(f.reference) for f in frames])
    targets = np.zeros((n_frames, len(robot.arms), 3))
    for a, arm in enumerate(robot.arms):  # the other arm: its reference posture's own TCP
        targets[:, a] = _tree_tcp(arm, np.clip(reference[:, np.asarray(arm.joint_index)], arm.lower, arm.upper))
    targets[:, 0] = np.stack([np.asarray(f.target) for f in frames])
    problem = RetargetProblem(timestamps=np.arange(n_frames) / 30.0, reference=jnp.asarray(reference),
                              targets=jnp.asarray(targets), weights=jnp.ones((len(robot.arms), 7)),
                              measured=np.ones(robot.num_joints, bool), height=1.75,
                              human_arm_length=np.full(len(robot.arms), 0.6))  # fmt: skip
    cfg = SolverConfig(tcp_weight=1.0, tcp_tolerance=0.02)
    res = retarget(robot, problem, cfg)
    solve = eqx.filter_jit(lambda k, fr: solve_arm(cfg, k, fr))
    for t, frame in enumerate(frames):
        one = solve(kins[0], frame)
        np.testing.assert_allclose(res.q[t, arm0], np.asarray(one.q), atol=1e-6)  # vmap vs single: rounding
        assert bool(res.reachable[t, 0]) == bool(one.reachable)
