"""The user-facing entry points of ``retarget``: whole motions onto a robot, and single-arm IK.

* :func:`to_robot`: an MMM motion (object or file) onto ARMAR-IIIb or any URDF robot with a joint
  map, by paper B's optimisation or a baseline; returns the robot trajectory and per-frame errors
  (the product command ``jaxmocap retarget`` calls it).
* :func:`arm_ik`: one arm of a robot to a Cartesian TCP target with a posture (joint reference)
  term: the Eq. 7 residuals with the TCP target and per-joint posture weights, solved by the same
  bounded Levenberg-Marquardt (``reaching`` drives ARMAR-IIIb's arm with it).
"""

from __future__ import annotations

import os
import pathlib
from typing import NamedTuple

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Bool, Float, Int

from kinematics import frame_poses, tree_from_urdf

from ._joint_map import BUILTIN_MODELS, JointMap, RobotModel, list_joint_maps, robot_model
from ._mmm_motion import MMMMotion, read_mmm
from ._retarget import METHODS, RetargetResult, retarget
from ._solve import ArmKinematics, SolverConfig, _arm_residuals, arm_tcp, bounded_least_squares


OPERATING_CONFIG = SolverConfig(tcp_weight=3.0, tcp_tolerance=0.02)
"""The solver settings :func:`to_robot` uses by default: paper B's candidates and bounded LM with
the TCP weight lambda = 3 (paper B: 1) and the goal-directed re-solve for frames whose TCP misses
by more than 20 mm (see benchmarks/retarget.py's weight sweep for the trade-off curve)."""

IK_CONFIG = SolverConfig(eps1=1e-20, eps2=1e-12, max_steps=200)
"""Default settings of :func:`arm_ik` (tight termination: the TCP goes to the target)."""


def _robot(robot: RobotModel | str | os.PathLike, joint_map: JointMap | str | os.PathLike | dict | None) -> RobotModel:
    if isinstance(robot, RobotModel):
        if joint_map is not None:
            raise ValueError("to_robot: robot is already a RobotModel (compiled with its joint map); "
                             "do not pass joint_map as well")  # fmt: skip
        return robot
    if isinstance(joint_map, dict):
        from ._joint_map import joint_map_from_dict

        joint_map = joint_map_from_dict(joint_map)
    if isinstance(robot, str) and robot in BUILTIN_MODELS:
        return robot_model(joint_map if joint_map is not None else robot)
    if not isinstance(robot, (str, os.PathLike)):
        raise TypeError(f"robot must be a RobotModel, one of {BUILTIN_MODELS} or a URDF path, "
                        f"got {type(robot).__name__}")
    path = pathlib.Path(robot)
    if not path.is_file():
        raise FileNotFoundError(f"robot {str(robot)!r} is neither a shipped model {BUILTIN_MODELS} nor a URDF file")
    if joint_map is None:
        raise ValueError(f"robot {str(path)!r}: a URDF robot needs joint_map= (a shipped name of "
                         f"{list_joint_maps()}, a JSON path or a dict)")  # fmt: skip
    return robot_model(joint_map, tree_from_urdf(path))


def to_robot(
    motion: MMMMotion | str | os.PathLike,
    robot: RobotModel | str | os.PathLike = "armar3b",
    joint_map: JointMap | str | os.PathLike | dict | None = None,
    *,
    method: str = "optimized",
    config: SolverConfig = OPERATING_CONFIG,
    online: bool = False,
) -> RetargetResult:
    """Map an MMM motion onto a robot (paper B, Sec. V): the robot trajectory and its errors.

    Args:
        motion: an :class:`MMMMotion` or the path of an MMM motion XML file (its first motion).
        robot: ``"armar3b"`` (shipped), the path of a URDF file (then ``joint_map`` is required),
            or a :class:`RobotModel` from :func:`retarget.robot_model`.
        joint_map: which robot joint plays which MMM joint: a shipped name
            (:func:`retarget.list_joint_maps`, e.g. ``"armar3b"``, ``"g1"``), a JSON path, a dict
            or a :class:`JointMap`; default the robot's shipped map.
        method: ``"optimized"`` (paper B), ``"one_to_one"`` or ``"jacobian_transpose"``.
        config: solver settings (default :data:`OPERATING_CONFIG`; ``SolverConfig()`` is paper
            B's lambda = 1 without the re-solve).
        online: solve frames in sequence, each warm-started from the previous one (``lax.scan``)
            instead of all at once (``vmap``).

    Returns:
        :class:`RetargetResult`: ``q`` [T, J] robot joint angles (rad, within the limits, in
        ``joint_names`` order) at ``timestamps``; per frame and arm ``tcp_error`` (m),
        ``joint_error`` (rad, mean over the measured arm joints), ``reachable`` (an unreachable
        target is reported here, never raised), ``targets`` and ``tcp`` in the robot's root frame.

    Raises:
        FileNotFoundError: the motion or URDF file does not exist.
        ValueError: the motion names joints the MMM model lacks, the joint map names joints or
            frames the robot lacks, an unknown method.
    """
    if method not in METHODS:
        raise ValueError(f"unknown retargeting method {method!r}; methods are {METHODS}")
    rm = _robot(robot, joint_map)
    m = motion if isinstance(motion, MMMMotion) else read_mmm(motion)
    return retarget(rm, m, config, method=method, online=online)


# ----------------------------------------------------------------------------- single-arm IK


class ArmIKResult(NamedTuple):
    """Result of :func:`arm_ik`."""

    q: Float[Array, " n"]
    """Arm joint angles (rad), within the limits, in ``robot.arm(arm).joint_names`` order."""
    q_robot: Float[Array, " J"]
    """The whole robot configuration: ``q_robot`` given, with the arm joints replaced."""
    tcp: Float[Array, " 3"]
    """The arm's TCP in the robot's root frame (m)."""
    tcp_error: Float[Array, ""]
    """|tcp - target| (m)."""
    reachable: Bool[Array, ""]
    """tcp_error <= config.reach_tolerance."""
    num_steps: Int[Array, ""]
    """LM iterations, summed over the starts."""


@eqx.filter_jit
def _arm_ik(robot, a, target, posture, q_robot, weights, tcp_weight, start, config, multi_start):
    arm = robot.arms[a]
    base = frame_poses(robot.tree, q_robot, (arm.base_frame,))[0]
    rot, trans = base[:3, :3], base[:3, 3]
    local = rot.T @ (target - trans)
    kin = robot_arm_kinematics(robot, a)
    ref = jnp.clip(posture, kin.lower, kin.upper)
    if start is None:
        start = ref
    args = (kin, ref, local, weights, tcp_weight)
    starts = [jnp.clip(start, kin.lower, kin.upper)]
    if multi_start:  # a local solve can stop in a bounded local minimum: three more starts spread
        span = kin.upper - kin.lower  # over the joint ranges, the best objective wins
        starts += [kin.lower + f * span for f in (0.5, 0.25, 0.75)]

    def one(q0):
        q, steps = bounded_least_squares(_arm_residuals, q0, args, kin.lower, kin.upper, bounds=config.bounds,
                                         eps1=config.eps1, eps2=config.eps2, max_steps=config.max_steps,
                                         tau=config.damping_tau)  # fmt: skip
        r = _arm_residuals(q, args)
        return q, steps, jnp.sum(r * r)

    qs, steps_all, objs = jax.vmap(one)(jnp.stack(starts))
    best = jnp.argmin(objs)
    q, steps = qs[best], jnp.sum(steps_all)
    tcp = rot @ arm_tcp(kin, q) + trans
    err = jnp.sqrt(jnp.sum((tcp - target) ** 2))
    return ArmIKResult(q=q, q_robot=q_robot.at[jnp.asarray(arm.joint_index)].set(q), tcp=tcp, tcp_error=err,
                       reachable=err <= config.reach_tolerance, num_steps=steps)  # fmt: skip


def robot_arm_kinematics(robot: RobotModel, arm: int) -> ArmKinematics:
    """The per-arm solve data (:class:`retarget.ArmKinematics`) of arm number ``arm``."""
    a = robot.arms[arm]
    return ArmKinematics(a.serial, a.lower, a.upper, a.length)


def arm_ik(
    robot: RobotModel,
    arm: str,
    target: Float[ArrayLike, " 3"],
    posture: Float[ArrayLike, " n"] | None = None,
    *,
    posture_weight: float | Float[ArrayLike, " n"] = 1e-3,
    tcp_weight: float = 1.0,
    q_robot: Float[ArrayLike, " J"] | None = None,
    start: Float[ArrayLike, " n"] | None = None,
    multi_start: bool = True,
    config: SolverConfig = IK_CONFIG,
) -> ArmIKResult:
    """Single-arm inverse kinematics: a TCP position target plus a posture term, within the bounds.

    Minimises paper B's Eq. 7/8 objective for one arm,

        tcp_weight |FK(q) - target|^2 / (3 (2 l_arm)^2) + (1/n) sum_i w_i (q_i - posture_i)^2 / pi^2,

    subject to the joint limits, by the bounded Levenberg-Marquardt of :func:`retarget.solve_arm`
    (active-set bounds by default), started from the posture clamped to the limits (or from
    ``start``) and, with ``multi_start``, also from the middle and the quarter points of the joint
    ranges (all four solved at once, the lowest objective kept). With ``posture_weight = 0`` it is
    pure position IK: a reachable target is met to ~1e-7 m; a small weight (default 1e-3)
    resolves the arm's redundancy towards the posture at a TCP cost of micrometres. Works under
    ``jax.jit`` and ``jax.vmap`` (over ``target``, ``posture``, ``start``; ``robot`` and ``arm``
    fixed).

    Args:
        robot: the compiled robot (:func:`retarget.robot_model`, e.g. ``robot_model("armar3b")``).
        arm: the arm's name in the joint map (``"left"`` or ``"right"`` for ARMAR-IIIb).
        target: TCP position (m) in the robot's root frame (the tree's root, ARMAR-IIIb:
            ``Platform``), with the robot's other joints at ``q_robot``.
        posture: joint reference of the arm (rad, ``robot.arm(arm).joint_names`` order); default
            the arm's joints in ``q_robot``.
        posture_weight: w_i, a scalar or per joint (>= 0).
        tcp_weight: lambda, the weight of the TCP term.
        q_robot: the whole robot's configuration (torso, head: they place the arm's base);
            default ``robot.reference`` (the pose matching the MMM zero pose) clamped to limits.
        start: LM start (default: the posture clamped to the limits).
        multi_start: add the three spread starts (robust against bounded local minima; 4x work).
        config: termination, bound handling and ``reach_tolerance`` (default :data:`IK_CONFIG`).

    Returns:
        :class:`ArmIKResult` (arm q, whole-robot q, TCP, TCP error, reachable, LM steps). An
        unreachable target gives the bounded configuration closest in the objective, flagged
        ``reachable = False`` (never an exception).

    Raises:
        ValueError: an unknown arm name or wrongly shaped input.
    """
    names = [a.name for a in robot.arms]
    if arm not in names:
        raise ValueError(f"{robot.name}: no arm {arm!r}; arms are {names}")
    a = names.index(arm)
    ch = robot.arms[a]
    n = ch.num_joints
    dtype = robot.tree.origins.dtype
    target = jnp.asarray(target, dtype)
    if target.shape != (3,):
        raise ValueError(f"target must have shape (3,), got {target.shape}")
    if q_robot is None:
        q_robot = jnp.clip(robot.reference, robot.tree.lower, robot.tree.upper)
    q_robot = jnp.asarray(q_robot, dtype)
    if q_robot.shape != (robot.num_joints,):
        raise ValueError(f"q_robot must have shape ({robot.num_joints},), got {q_robot.shape}")
    posture = q_robot[jnp.asarray(ch.joint_index)] if posture is None else jnp.asarray(posture, dtype)
    if posture.shape != (n,):
        raise ValueError(f"posture must have shape ({n},) ({arm} arm joints {ch.joint_names}), got {posture.shape}")
    w = jnp.broadcast_to(jnp.asarray(posture_weight, dtype), (n,)) if np.ndim(posture_weight) == 0 else \
        jnp.asarray(posture_weight, dtype)  # fmt: skip
    if w.shape != (n,):
        raise ValueError(f"posture_weight must be a scalar or have shape ({n},), got {w.shape}")
    if start is not None:
        start = jnp.asarray(start, dtype)
        if start.shape != (n,):
            raise ValueError(f"start must have shape ({n},), got {start.shape}")
    return _arm_ik(robot, a, target, posture, q_robot, w, jnp.asarray(tcp_weight, dtype), start, config,
                   bool(multi_start))
