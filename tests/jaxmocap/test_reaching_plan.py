"""Reach planning: DMP from one demonstration, goal scaling, IK execution, grasp trigger, bad goals.

References: the general tree FK of :mod:`kinematics` (grasp-centre positions of the executed joints),
the closed-form minimum-jerk profile, the joint limits, the demonstration itself.
"""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import kinematics
from jaxmocap.reaching import (
    HAND_POWER_GRASP,
    ReachConfig,
    default_demonstration,
    human_reach_demonstration,
    learn_reach_dmp,
    minimum_jerk_demo,
    plan_reach,
    reach_arm,
    rest_configuration,
)


CFG = ReachConfig(num_steps=30, hold_steps=12)


@pytest.fixture(scope="module")
def setup():
    robot = kinematics.armar3b()
    q = rest_configuration(robot)
    arm = reach_arm(robot, q)
    t, y = default_demonstration(arm, q)
    dmp = learn_reach_dmp(t, y)
    q0 = q[jnp.asarray(arm.joint_index)]
    plan = jax.jit(jax.vmap(lambda g: plan_reach(arm, dmp, q0, g, CFG)))
    return robot, q, arm, dmp, q0, plan, (t, y)


def _gcp(robot, q, arm, q_arm):
    qq = np.tile(np.asarray(q), (len(q_arm), 1))
    qq[:, list(arm.joint_index)] = q_arm
    return np.asarray(kinematics.frame_positions(robot.tree, jnp.asarray(qq), ("GCP_R",)))[:, 0]


def test_minimum_jerk_demo_closed_form():
    t, y = minimum_jerk_demo([0.4, 0.3, 0.9], [0.2, 0.6, 1.1], duration=2.0, num_samples=101, lift=0.0, bend=0.0)
    x = t / 2.0
    s = 10 * x**3 - 15 * x**4 + 6 * x**5
    np.testing.assert_allclose(y, np.array([0.4, 0.3, 0.9]) + s[:, None] * np.array([-0.2, 0.3, 0.2]), atol=1e-15)
    _, y2 = minimum_jerk_demo([0.4, 0.3, 0.9], [0.2, 0.6, 1.1], lift=0.06, bend=0.0)
    assert abs(np.max(y2[:, 2] - np.interp(y2[:, 1], y[:, 1], y[:, 2])) - 0.06) < 0.01  # the arc's height
    with pytest.raises(ValueError):
        minimum_jerk_demo([0.0, 0.0], [1.0, 0.0, 0.0])


def test_reach_ends_at_the_goal_and_grasps(setup):
    robot, q, arm, dmp, q0, plan, (t_demo, y_demo) = setup
    goals = np.array([[0.22, 0.55, 1.06], [0.05, 0.45, 1.02], [0.38, 0.5, 1.12]])
    p = plan(jnp.asarray(goals))
    for k, g in enumerate(goals):
        qa = np.asarray(p.q_arm[k])
        gcp = _gcp(robot, q, arm, qa)  # the tree FK, independent of the solver's chain
        assert np.linalg.norm(gcp[-1] - g) < 1e-6
        np.testing.assert_allclose(np.asarray(p.tcp[k]), gcp, atol=1e-9)
        lo, hi = np.asarray(arm.kin.lower), np.asarray(arm.kin.upper)
        assert np.all(qa >= lo - 1e-12) and np.all(qa <= hi + 1e-12)
        assert np.max(np.abs(np.diff(qa, axis=0))) < 0.2  # smooth in joint space
        # the executed TCP follows the DMP path
        assert np.max(np.linalg.norm(gcp - np.asarray(p.dmp_path[k]), axis=1)) < 2e-3
        assert bool(p.reachable[k]) and bool(p.grasp_triggered[k])
        c = np.asarray(p.closure[k])
        tt = np.asarray(p.t[k])
        trig = float(p.trigger_time[k])
        assert np.all(c[tt <= trig] == 0) and c[-1] == 1.0
        # triggered only once the arm is at its final configuration within tolerance
        i = int(np.argmax(tt >= trig))
        assert np.max(np.abs(qa[i] - qa[-1])) <= CFG.grasp_joint_tolerance
        assert np.linalg.norm(gcp[i] - g) <= CFG.grasp_position_tolerance
        np.testing.assert_allclose(np.asarray(p.hand[k])[-1], HAND_POWER_GRASP)
    # at the demonstrated goal the DMP reproduces the demonstration
    y_plan = np.asarray(p.dmp_path[0])[: CFG.num_steps]
    t_plan = np.asarray(p.t[0])[: CFG.num_steps]
    ref = np.stack([np.interp(t_plan, t_demo, y_demo[:, d]) for d in range(3)], 1)
    assert np.max(np.linalg.norm(y_plan - ref, axis=1)) < 5e-3


def test_goal_out_of_reach_goes_to_the_closest_reachable_point(setup):
    robot, q, arm, dmp, q0, plan, _ = setup
    far = np.array([[0.2, 1.5, 1.0], [0.2, 0.55, 1.06], [2.0, 0.0, 2.0]])
    p = plan(jnp.asarray(far))
    for k in (0, 2):
        assert not bool(p.reachable[k]) and not bool(p.grasp_triggered[k])
        assert float(p.closest_distance[k]) > 0.3
        assert np.all(np.isfinite(np.asarray(p.q_arm[k]))) and np.all(np.asarray(p.closure[k]) == 0)
        # it ends where the closest-point search said (the arm stretched towards the goal)
        np.testing.assert_allclose(float(p.final_error[k]), float(p.closest_distance[k]), atol=2e-3)
        gcp = _gcp(robot, q, arm, np.asarray(p.q_arm[k])[-1:])[0]
        shoulder = np.asarray(kinematics.frame_positions(robot.tree, q, ("Shoulder_1_R",)))[0]
        # stretched: farther from the shoulder than any posture of the plan's start
        assert np.linalg.norm(gcp - shoulder) > 0.5
    assert bool(p.reachable[1])


def test_plan_under_jit_equals_vmap_and_bad_inputs(setup):
    robot, q, arm, dmp, q0, plan, _ = setup
    g = jnp.asarray([0.22, 0.55, 1.06])
    one = eqx.filter_jit(plan_reach)(arm, dmp, q0, g, CFG)
    many = plan(jnp.stack([g, g, g]))
    # (vmapped LM loops run to the slowest member: equal up to the solver tolerance)
    np.testing.assert_allclose(np.asarray(one.q_arm), np.asarray(many.q_arm[0]), atol=1e-6)
    with pytest.raises(ValueError, match="goal"):
        plan_reach(arm, dmp, q0, jnp.zeros(2), CFG)
    with pytest.raises(ValueError, match="finite"):
        plan_reach(arm, dmp, q0, jnp.array([np.nan, 0.5, 1.0]), CFG)
    with pytest.raises(ValueError, match="arm"):
        ReachConfig(arm="middle")
    with pytest.raises(ValueError, match="arm"):
        reach_arm(robot, q, "middle")


def test_human_reach_demonstration(shared_data, setup):
    robot, q, arm, dmp, q0, plan, _ = setup
    path = shared_data / "motion" / "ue_adl" / "ADL001FR1.csv"
    if not path.is_file():
        pytest.skip(f"{path} not found")
    start = np.array([0.45, 0.42, 0.85])
    t, y = human_reach_demonstration(path, start, float(arm.kin.length))
    np.testing.assert_allclose(y[0], start)
    assert 0.5 < t[-1] < 3.0 and len(t) > 50
    disp = y[-1] - y[0]
    assert disp[1] > 0.15  # a forward reach (the subject faces +y)
    assert np.all(np.diff(y[:, 1]) > -1e-3)  # mostly monotone forward progress
    d = learn_reach_dmp(t, y)
    assert d.num_dofs == 3
    with pytest.raises(FileNotFoundError):
        human_reach_demonstration(shared_data / "motion" / "missing.csv", start, 0.65)
