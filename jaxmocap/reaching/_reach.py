"""Reaching: a TCP DMP learned from one demonstration, goal-scaled to the seen object, executed by
IK on the arm, and a power grasp triggered at the final configuration (deliverable Sec. 1.2).

1. **Demonstration.** A reach of the grasp centre (``GCP``, the point between palm and fingers
   that goes to the object's centre in a power grasp) in the robot base frame: a human reach
   mapped to the robot or the generated minimum-jerk reach of :func:`minimum_jerk_demo`
   (``s = 10 tau^3 - 15 tau^4 + 6 tau^5`` along the displacement, plus a lift and a sideways bend
   shaped ``16 s^2 (1 - s)^2`` as a human hand arcs over the table).
2. **DMP.** One 3-DoF position DMP (:func:`dmp.learn_dmp`) with the ``"scaled"`` goal scaling of
   :mod:`dmp`: the forcing term is multiplied by ``M = I + (u' - u) u^T / |u|^2`` (``u`` the
   demonstrated, ``u'`` the new displacement): near the demonstrated goal the movement keeps the
   demonstration's shape, far away it is transported so that the goal is still reached at
   ``t = tau`` (the deliverable's "appropriate scaling into the nonlinear part").
3. **Goal.** The object's estimated centre. It is first checked for reachability with a bounded
   pure-position IK (:func:`retarget.bounded_least_squares` on paper B's residuals with zero joint
   weights, from the current arm posture and from a reach-ready posture); a goal the arm cannot
   reach is reported and replaced by the closest point it reaches.
4. **Execution.** The DMP is rolled out at ``num_steps`` waypoints and each waypoint is solved by
   :func:`retarget.solve_arm` with only the TCP and posture terms of paper B's Eq. 1 (the
   reference is the weighted mean of the previous waypoint's solution, weight ``posture_weight``,
   and the comfortable reach-ready posture, weight ``comfort_weight``; TCP weight ``tcp_weight``),
   along a ``lax.scan``; the last waypoint is solved again with
   ``final_tcp_weight`` so that the arm ends on the goal.
5. **Grasp.** The hand closes (the ARMAR-III hand's joints from the open to the power-grasp
   posture, :data:`HAND_JOINTS`) when the arm has reached its final configuration: the first
   sample with ``|q(t) - q_final|_inf <= grasp_joint_tolerance`` and
   ``|tcp(t) - goal| <= grasp_position_tolerance``; then the closure ramps from 0 to 1 over
   ``grasp_duration``. Without a reachable goal, no grasp.
"""

from __future__ import annotations

import functools
from typing import NamedTuple

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Bool, Float

import dmp as dmp_lib
from kinematics import Armar3b, frame_poses
from retarget import (
    ArmFrame,
    ArmKinematics,
    SolverConfig,
    arm_kinematics,
    bounded_least_squares,
    chain_tcp,
    residuals,
    robot_model,
    solve_arm,
)

from ._eyes import check_configuration


HAND_JOINTS = (
    "Thumb_1", "Thumb_2", "Index_1", "Index_2", "Middle_1", "Middle_2", "Ring_Fingers", "Pinky",
)  # fmt: skip
"""The ARMAR-III hand's eight actuated joints (the shipped arm model has no finger frames)."""
HAND_OPEN = (0.0,) * 8
"""Open hand (rad)."""
HAND_POWER_GRASP = (1.2, 0.9, 1.35, 1.2, 1.35, 1.2, 1.4, 1.4)
"""Power-grasp closing posture (rad): all fingers wrapped, the thumb opposed."""

ARM_TIPS = {"right": "GCP_R", "left": "GCP_L"}
READY_POSTURE = {  # a reach-ready arm: upper arm forward-down, elbow bent (rad)
    "right": (-0.6, 0.1, 0.0, -0.9, 1.2, 0.0, 0.0),
    "left": (-0.6, -0.1, 0.0, -0.9, -1.2, 0.0, 0.0),
}


class ReachConfig(eqx.Module):
    """Settings of the reach (static)."""

    arm: str = eqx.field(static=True, default="right")
    num_steps: int = eqx.field(static=True, default=50)
    """DMP waypoints including the start."""
    tau: float | None = eqx.field(static=True, default=None)
    """Movement duration (s); default the demonstration's."""
    tcp_weight: float = eqx.field(static=True, default=1e4)
    """lambda of Eq. 1 while tracking the waypoints."""
    posture_weight: float = eqx.field(static=True, default=1.0)
    """w_i of Eq. 1 for the previous waypoint's joints (smoothness)."""
    comfort_weight: float = eqx.field(static=True, default=0.3)
    """w_i of Eq. 1 for the comfortable (reach-ready) posture, which keeps the redundancy (elbow,
    wrist) away from the joint limits. The two quadratic terms are one term of Eq. 1 with the
    weight ``posture_weight + comfort_weight`` and their weighted mean as the reference."""
    final_tcp_weight: float = eqx.field(static=True, default=1e9)
    """lambda for the last waypoint."""
    ik_steps: int = eqx.field(static=True, default=25)
    final_ik_steps: int = eqx.field(static=True, default=100)
    reach_tolerance: float = eqx.field(static=True, default=0.005)
    """A goal farther than this from every reachable TCP position counts as out of reach (m)."""
    grasp_position_tolerance: float = eqx.field(static=True, default=0.01)
    grasp_joint_tolerance: float = eqx.field(static=True, default=0.02)
    grasp_duration: float = eqx.field(static=True, default=0.6)
    """Closing time of the hand (s)."""
    hold_steps: int = eqx.field(static=True, default=20)
    """Samples (at the DMP's interval) the final posture is held after the DMP ends, while the hand
    closes."""

    def __check_init__(self):
        if self.arm not in ARM_TIPS:
            raise ValueError(f"ReachConfig.arm must be 'left' or 'right'; got {self.arm!r}")
        if self.num_steps < 3:
            raise ValueError("ReachConfig.num_steps must be >= 3")
        if self.tau is not None and not self.tau > 0:
            raise ValueError(f"ReachConfig.tau must be > 0; got {self.tau}")


class ReachArm(eqx.Module):
    """The reaching arm: the retarget solver's chain (arm base -> GCP) and its base pose."""

    kin: ArmKinematics
    base_pose: Float[Array, "4 4"]
    """Base-from-arm-base transform at the body posture of the reach (torso fixed)."""
    ready: Float[Array, " 7"]
    joint_index: tuple[int, ...] = eqx.field(static=True)
    side: str = eqx.field(static=True)


@functools.lru_cache(maxsize=2)
def _arm_kinematics(dtype_name: str):
    model = robot_model("armar3b", dtype=jnp.dtype(dtype_name))
    return model, arm_kinematics(model)


def reach_arm(robot: Armar3b, q: Float[ArrayLike, " J"], side: str = "right") -> ReachArm:
    """The ``side`` arm of ARMAR-IIIb (GCP tip) for reaching at the body posture ``q``."""
    if side not in ARM_TIPS:
        raise ValueError(f"arm must be 'left' or 'right'; got {side!r}")
    q = check_configuration(robot, q)
    model, kins = _arm_kinematics(q.dtype.name)
    a = [arm.name for arm in model.arms].index(side)
    arm = model.arms[a]
    if arm.serial.num_joints != 7:
        raise ValueError(f"{side} arm chain has {arm.serial.num_joints} joints, expected 7")
    base = frame_poses(robot.tree, q, (arm.base_frame,))[0]
    idx = tuple(robot.tree.joint_index(n) for n in arm.joint_names)
    if idx != tuple(robot.group(f"{side}_arm")):
        raise ValueError(f"retarget's {side} arm joints {arm.joint_names} differ from the robot's {side}_arm group")
    ready = jnp.clip(jnp.asarray(READY_POSTURE[side], q.dtype), kins[a].lower, kins[a].upper)
    return ReachArm(kin=kins[a], base_pose=base, ready=ready, joint_index=idx, side=side)


def arm_tcp_in_base(arm: ReachArm, q_arm: Float[ArrayLike, " 7"]) -> Float[Array, "3"]:
    """Grasp-centre position in the base frame for the arm joints ``q_arm``."""
    p = chain_tcp(arm.kin.chain, jnp.asarray(q_arm))
    return arm.base_pose[:3, :3] @ p + arm.base_pose[:3, 3]


def _to_arm(arm: ReachArm, p: Array) -> Array:
    return arm.base_pose[:3, :3].T @ (p - arm.base_pose[:3, 3])


def minimum_jerk_demo(
    start: Float[ArrayLike, "3"],
    goal: Float[ArrayLike, "3"],
    *,
    duration: float = 2.0,
    num_samples: int = 201,
    lift: float = 0.06,
    bend: float = 0.03,
) -> tuple[np.ndarray, np.ndarray]:
    """A human-like reach of the grasp centre (module docstring, step 1).

    Args:
        start: start position (3,), base frame.
        goal: end position (3,).
        duration: movement time (s).
        num_samples: samples including both ends.
        lift: height of the arc over the straight line (m, along +z).
        bend: sideways bulge (m, horizontal, perpendicular to the displacement, outwards = +x).

    Returns:
        ``(times (T,), positions (T, 3))``.
    """
    y0, g = np.asarray(start, np.float64), np.asarray(goal, np.float64)
    if y0.shape != (3,) or g.shape != (3,):
        raise ValueError(f"start and goal must be (3,) points; got {y0.shape}, {g.shape}")
    if not duration > 0 or num_samples < 3:
        raise ValueError("duration must be > 0 and num_samples >= 3")
    t = np.linspace(0.0, duration, num_samples)
    x = t / duration
    s = 10 * x**3 - 15 * x**4 + 6 * x**5
    bump = 16.0 * s**2 * (1.0 - s) ** 2
    u = g - y0
    side = np.cross(u, [0.0, 0.0, 1.0])
    side = side / max(np.linalg.norm(side), 1e-9)
    side = side if side[0] >= 0 else -side
    y = y0 + s[:, None] * u + bump[:, None] * (lift * np.array([0.0, 0.0, 1.0]) + bend * side)
    return t, y


def learn_reach_dmp(
    times: Float[ArrayLike, " T"], positions: Float[ArrayLike, "T 3"], *, num_basis: int = 30, variant: str = "scaled"
) -> dmp_lib.DMP:
    """The reaching DMP (3 DoF, grasp-centre position in the base frame) from one demonstration."""
    positions = np.asarray(positions)
    if positions.ndim != 2 or positions.shape[1] != 3:
        raise ValueError(f"demonstration positions must be (T, 3); got {positions.shape}")
    return dmp_lib.learn_dmp(times, positions, num_basis=num_basis, variant=variant)


class ReachPlan(NamedTuple):
    """A planned and executed reach (T = num_steps + hold samples)."""

    t: Float[Array, " T"]
    dmp_path: Float[Array, "T 3"]
    """DMP rollout (base frame; held at the goal after it ends)."""
    q_arm: Float[Array, "T 7"]
    tcp: Float[Array, "T 3"]
    """Executed grasp-centre positions, FK of ``q_arm``."""
    hand: Float[Array, "T 8"]
    """Hand joints (:data:`HAND_JOINTS`)."""
    closure: Float[Array, " T"]
    """Hand closure, 0 open to 1 power grasp."""
    goal: Float[Array, "3"]
    """The requested goal (object estimate)."""
    dmp_goal: Float[Array, "3"]
    """The goal the DMP was instantiated with: ``goal`` or, out of reach, the closest reachable."""
    reachable: Bool[Array, ""]
    closest_distance: Float[Array, ""]
    """Distance from ``goal`` to the closest reachable TCP found (m)."""
    final_error: Float[Array, ""]
    """|tcp(end) - goal| (m)."""
    grasp_triggered: Bool[Array, ""]
    trigger_time: Float[Array, ""]
    """Time the grasp started (s; inf without a grasp)."""


def _position_ik(arm: ReachArm, target_arm: Array, start: Array, max_steps: int) -> Array:
    zero = jnp.zeros_like(start)

    def fn(q, args):
        return residuals(q, q, chain_tcp(arm.kin.chain, q), target_arm, arm.kin.length, zero, 1.0)

    q, _ = bounded_least_squares(fn, start, None, arm.kin.lower, arm.kin.upper, bounds="active_set",
                                 max_steps=max_steps, eps1=1e-24, eps2=1e-12)  # fmt: skip
    return q


def closest_reachable(arm: ReachArm, goal: Float[ArrayLike, "3"], q_arm: Float[ArrayLike, " 7"], max_steps: int = 100):
    """Closest TCP position to ``goal`` that a bounded pure-position IK finds, from ``q_arm`` and
    from the reach-ready posture; returns ``(position (3,), joints (7,), distance)``."""
    goal = jnp.asarray(goal)
    tg = _to_arm(arm, goal)
    qs = jax.vmap(lambda q0: _position_ik(arm, tg, q0, max_steps))(jnp.stack([jnp.asarray(q_arm), arm.ready]))
    ps = jax.vmap(lambda q: arm_tcp_in_base(arm, q))(qs)
    d = jnp.sqrt(jnp.sum((ps - goal) ** 2, -1))
    k = jnp.argmin(d)
    return ps[k], qs[k], d[k]


def plan_reach(
    arm: ReachArm,
    reach_dmp: dmp_lib.DMP,
    q_arm0: Float[ArrayLike, " 7"],
    goal: Float[ArrayLike, "3"],
    config: ReachConfig = ReachConfig(),
) -> ReachPlan:
    """Plan and execute (in joint space) a reach to ``goal`` and trigger the grasp (module doc).

    Args:
        arm: the reaching arm (:func:`reach_arm`).
        reach_dmp: the DMP learned from the demonstration (:func:`learn_reach_dmp`).
        q_arm0: current arm joints (7,); the DMP starts at their TCP.
        goal: the object's estimated centre, base frame (m).
        config: reach settings.

    Returns:
        The :class:`ReachPlan`; jittable and vmappable over goals and starts.
    """
    q_arm0 = jnp.asarray(q_arm0)
    goal = jnp.asarray(goal, q_arm0.dtype)
    if q_arm0.shape != (7,) or goal.shape != (3,):
        raise ValueError(f"need q_arm0 (7,) and goal (3,); got {q_arm0.shape}, {goal.shape}")
    if reach_dmp.num_dofs != 3:
        raise ValueError(f"the reaching DMP must have 3 DoF (TCP position); got {reach_dmp.num_dofs}")
    if not isinstance(goal, jax.core.Tracer) and not np.all(np.isfinite(np.asarray(goal))):
        raise ValueError(f"reach goal must be finite; got {np.asarray(goal)}")
    dtype = q_arm0.dtype
    q_arm0 = jnp.clip(q_arm0, arm.kin.lower, arm.kin.upper)
    p_close, _, dist = closest_reachable(arm, goal, q_arm0)
    reachable = dist <= config.reach_tolerance
    dmp_goal = jnp.where(reachable, goal, p_close)
    start = arm_tcp_in_base(arm, q_arm0)
    tau = reach_dmp.tau if config.tau is None else jnp.asarray(config.tau, dtype)
    traj = dmp_lib.rollout(reach_dmp, start, dmp_goal, tau, num_steps=config.num_steps)
    w_sum = config.posture_weight + config.comfort_weight
    weights = jnp.full(7, w_sum, dtype)
    a_prev = config.posture_weight / w_sum if w_sum > 0 else 1.0
    track = SolverConfig(candidates="none", tcp_weight=config.tcp_weight, max_steps=config.ik_steps,
                         check_reachability=False, warm_start=False)  # fmt: skip
    final = SolverConfig(candidates="none", tcp_weight=config.final_tcp_weight, max_steps=config.final_ik_steps,
                         check_reachability=False, warm_start=False)  # fmt: skip

    def step(q_prev, y):
        ref = a_prev * q_prev + (1.0 - a_prev) * arm.ready
        frame = ArmFrame(reference=ref, previous=ref, target=_to_arm(arm, y), weights=weights)
        q = solve_arm(track, arm.kin, frame, warm=None).q
        return q, q

    q_last, qs = jax.lax.scan(step, q_arm0, traj.y[1:])
    frame = ArmFrame(reference=q_last, previous=q_last, target=_to_arm(arm, dmp_goal), weights=weights)
    q_fin = solve_arm(final, arm.kin, frame).q
    qs = jnp.concatenate([q_arm0[None], qs[:-1], q_fin[None]], 0)
    dt = tau / (config.num_steps - 1)
    n_hold = config.hold_steps
    qs = jnp.concatenate([qs, jnp.broadcast_to(q_fin, (n_hold, 7))], 0)
    path = jnp.concatenate([traj.y, jnp.broadcast_to(dmp_goal, (n_hold, 3))], 0)
    t = jnp.arange(qs.shape[0], dtype=dtype) * dt
    tcp = jax.vmap(lambda q: arm_tcp_in_base(arm, q))(qs)
    final_error = jnp.sqrt(jnp.sum((tcp[-1] - goal) ** 2))
    near_q = jnp.max(jnp.abs(qs - q_fin), -1) <= config.grasp_joint_tolerance
    near_p = jnp.sqrt(jnp.sum((tcp - dmp_goal) ** 2, -1)) <= config.grasp_position_tolerance
    at_final = near_q & near_p & reachable
    triggered = jnp.any(at_final)
    t_trig = jnp.where(triggered, t[jnp.argmax(at_final)], jnp.inf)
    closure = jnp.clip((t - t_trig) / config.grasp_duration, 0.0, 1.0)
    closure = jnp.where(triggered, closure, 0.0)
    h_open = jnp.asarray(HAND_OPEN, dtype)
    h_closed = jnp.asarray(HAND_POWER_GRASP, dtype)
    hand = h_open + closure[:, None] * (h_closed - h_open)
    return ReachPlan(t=t, dmp_path=path, q_arm=qs, tcp=tcp, hand=hand, closure=closure, goal=goal,
                     dmp_goal=dmp_goal, reachable=reachable, closest_distance=dist, final_error=final_error,
                     grasp_triggered=triggered, trigger_time=t_trig)  # fmt: skip
