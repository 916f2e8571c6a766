"""MMM motion -> robot joint trajectory: the whole of paper B's reproduction module.

:func:`retarget_problem` turns an :class:`MMMMotion` into per-frame arrays: the robot reference
configuration (the MMM configuration mapped through the joint map, before Eq. 2) and, per arm,
the designated TCP target in the arm's base frame. :func:`retarget` solves every frame (vmapped
over frames) with the optimisation or a baseline; :func:`retarget_online` runs the same solve as
a ``lax.scan`` over frames, warm-started from the previous frame; :class:`OnlineRetargeter` is
the per-frame entry point of a streaming mapping process (one jitted call per incoming frame).

Designated TCP target (paper B extends the MMM by it; this is the choice made here). For each arm
the human hand position relative to the human shoulder, expressed in the human body (chest)
frame, is scaled by ``l_robot / l_human`` and placed at the robot's shoulder, in the robot's body
frame::

    v      = R_body0 R_body(t)^T (hand(t) - shoulder(t))          (MMM world, body-frame axes)
    p_hat  = shoulder_robot + (l_robot / l_human) R_base0^T A v    (robot arm base frame)

``hand`` is the motion's designated TCP target of that arm (``tcp_targets[arm.target]``, e.g. a
measured hand position) when the motion has one, else the MMM model's hand TCP by forward
kinematics; ``shoulder`` and the body frame come from the MMM model (root pose applied).
``l = |shoulder-elbow| + |elbow-wrist| + |wrist-TCP|`` at the zero (reference) pose for both the
MMM model (at the motion's body height) and the robot. Body-relative coordinates make the target
independent of where the subject stands and of the robot's torso joints (which are mapped one to
one, like the head, and not optimised: paper B keeps the hip fixed).
"""

from __future__ import annotations

import difflib
import functools
from typing import NamedTuple

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Bool, Float

from kinematics import KinematicTree, frame_poses, mmm_model

from ._baselines import jacobian_transpose_arm, one_to_one_arm
from ._converters import reduced_tree
from ._joint_map import RobotModel, map_configuration, measured_joints, mmm_frames_needed
from ._mmm_motion import MMMMotion, root_transforms, validate_mmm_motion
from ._solve import (
    ArmFrame,
    ArmKinematics,
    ArmSolution,
    SolverConfig,
    _mid_range,
    _position_error,
    arm_tcp,
    escalate,
    escalates,
    lm_only,
    reach_bound,
    solve_arm,
    solve_arms,
)


METHODS = ("optimized", "one_to_one", "jacobian_transpose")
"""Retargeting methods: paper B's optimisation and the two baselines it compares against."""
DEFAULT_HEIGHT = 1.75
"""Body height (m) assumed for a motion whose file gives none."""


class RetargetProblem(NamedTuple):
    """Per-frame inputs of the MMM -> robot solve (:func:`retarget_problem`)."""

    timestamps: Float[np.ndarray, " T"]
    reference: Float[Array, "T J"]
    """Robot reference configuration sigma-hat (mapped, before Eq. 2)."""
    targets: Float[Array, "T A 3"]
    """Designated TCP target per arm, in the arm's base frame (m)."""
    weights: Float[Array, "A n"]
    """Joint weights w_i of Eq. 1 per arm (1 measured, ``unmeasured_weight`` otherwise)."""
    measured: Bool[np.ndarray, " J"]
    """Robot joints the motion determines (others sit at the reference pose)."""
    height: float
    """Body height of the MMM model used (m)."""
    human_arm_length: Float[np.ndarray, " A"]
    """l_human per arm (m)."""


class RetargetResult(NamedTuple):
    """A robot joint trajectory and its per-frame accuracy (:func:`retarget`)."""

    joint_names: tuple[str, ...]
    timestamps: Float[np.ndarray, " T"]
    q: Float[np.ndarray, "T J"]
    """Robot joint angles (rad), within the joint limits."""
    reference: Float[np.ndarray, "T J"]
    """The mapped reference sigma-hat before Eq. 2 (may violate the limits)."""
    arm_names: tuple[str, ...]
    targets: Float[np.ndarray, "T A 3"]
    """Designated TCP targets in the robot's root frame (m)."""
    tcp: Float[np.ndarray, "T A 3"]
    """Robot TCP positions in the robot's root frame (m)."""
    tcp_error: Float[np.ndarray, "T A"]
    """|tcp - target| (m)."""
    joint_error: Float[np.ndarray, "T A"]
    """Mean |q_i - clip(sigma_hat_i)| over the arm's measured joints (rad)."""
    reachable: Bool[np.ndarray, "T A"]
    """Whether the target is reachable within the joint limits (reported, never raised)."""
    num_steps: np.ndarray
    """[T, A] solver iterations."""
    measured: Bool[np.ndarray, " J"]
    method: str


# ----------------------------------------------------------------------------- problem


def _zero_pose_frames(robot: RobotModel) -> tuple[str, ...]:
    frames = set(mmm_frames_needed(robot))
    for arm in robot.arms:
        frames.update(arm.mmm_frames[:4])
    return tuple(sorted(frames))


def _mmm_zero(robot: RobotModel, mmm_tree: KinematicTree) -> tuple[Array, np.ndarray]:
    """(zero poses of :func:`mmm_frames_needed`, l_human per arm), one forward kinematics."""
    frames = _zero_pose_frames(robot)
    poses = frame_poses(mmm_tree, jnp.zeros(mmm_tree.num_joints, mmm_tree.origins.dtype), frames)
    at = {f: np.asarray(poses[k, :3, 3]) for k, f in enumerate(frames)}
    lengths = np.array([sum(float(np.linalg.norm(at[arm.mmm_frames[k + 1]] - at[arm.mmm_frames[k]]))
                            for k in range(3)) for arm in robot.arms])  # fmt: skip
    needed = jnp.asarray([frames.index(f) for f in mmm_frames_needed(robot)])
    return poses[needed], lengths


def mmm_configurations(motion: MMMMotion, mmm_tree: KinematicTree) -> np.ndarray:
    """[T, Jm] MMM model configurations of a motion (joints it lacks are 0).

    Raises:
        ValueError: the motion names joints the MMM model does not have (with close matches).
    """
    m = validate_mmm_motion(motion)
    known = set(mmm_tree.joint_names)
    unknown = [n for n in m.joint_names if n not in known]
    if unknown:
        hints = []
        for n in unknown:
            close = difflib.get_close_matches(n, mmm_tree.joint_names, n=2)
            hints.append(f"{n!r}" + (f" (did you mean {' or '.join(map(repr, close))}?)" if close else ""))
        label = f"motion {m.name!r}" if m.name else "the motion"
        raise ValueError(f"{label} names joint(s) the MMM model does not have: {', '.join(hints)}")
    q = np.zeros((len(m.timestamps), mmm_tree.num_joints))
    q[:, [mmm_tree.joint_index(n) for n in m.joint_names]] = m.joint_angles
    return q


def _reduced_configurations(motion: MMMMotion, full: KinematicTree, reduced: KinematicTree) -> np.ndarray:
    q = mmm_configurations(motion, full)
    return q[:, [full.joint_index(n) for n in reduced.joint_names]]


def _frame_problem(robot: RobotModel, mmm_tree: KinematicTree, l_human: Array, zero_poses: Array,
                   q_mmm: Array, root: Array, given: Array):  # fmt: skip
    """(reference [J], targets [A, 3]) for one frame; ``given`` [A, 3] is NaN where absent."""
    frames = mmm_frames_needed(robot)
    at = {f: k for k, f in enumerate(frames)}
    poses = frame_poses(mmm_tree, q_mmm, frames)
    ref = map_configuration(robot, mmm_tree, q_mmm, poses, zero_poses)
    rr, tr = root[:3, :3], root[:3, 3]
    targets = []
    for a, arm in enumerate(robot.arms):
        sh, _, _, tcp, body = arm.mmm_frames
        shoulder = rr @ poses[at[sh], :3, 3] + tr
        hand_fk = rr @ poses[at[tcp], :3, 3] + tr
        hand = jnp.where(jnp.isnan(given[a]), hand_fk, given[a])
        body_rot = rr @ poses[at[body], :3, :3]
        v = zero_poses[at[body], :3, :3] @ body_rot.T @ (hand - shoulder)
        targets.append(arm.shoulder_local + (arm.length / l_human[a]) * (arm.target_rotation @ v))
    return ref, jnp.stack(targets)


def mapping_tree(robot: RobotModel, height: float) -> KinematicTree:
    """The MMM model at ``height`` cut down to what the robot's mapping reads (faster to compile):
    the frames of :func:`mmm_frames_needed`, the arm frames and the frames of linear entries'
    joints, with every joint on their paths."""
    full = mmm_model(float(height), dtype=robot.tree.origins.dtype).tree
    frames = set(mmm_frames_needed(robot))
    for arm in robot.arms:
        frames.update(arm.mmm_frames)
    frames.update(full.frame_names[full.joint_frame(n)] for n in robot.linear_mmm)
    return reduced_tree(full, sorted(frames), full.joint_names)


_frame_problems = eqx.filter_jit(jax.vmap(_frame_problem, in_axes=(None, None, None, None, 0, 0, 0)))


def retarget_problem(
    robot: RobotModel, motion: MMMMotion, *, height: float | None = None,
    unmeasured_weight: float = 0.1,
) -> RetargetProblem:  # fmt: skip
    """Reference configurations and designated TCP targets of every frame of a motion.

    Args:
        robot: the compiled robot (:func:`retarget.robot_model`).
        motion: the MMM motion (joints named as in the MMM model; a subset is fine).
        height: body height (m) of the MMM model; default the motion's, else
            :data:`DEFAULT_HEIGHT`.
        unmeasured_weight: w_i of arm joints the motion does not determine.

    Returns:
        The :class:`RetargetProblem`.

    Raises:
        ValueError: unknown MMM joint names, or a non-positive height.
    """
    m = validate_mmm_motion(motion)
    h = height if height is not None else (m.model.height or DEFAULT_HEIGHT)
    if not (isinstance(h, (int, float)) and np.isfinite(h) and h > 0):
        raise ValueError(f"height must be a positive number of metres, got {h!r}")
    dtype = robot.tree.origins.dtype
    tree = mapping_tree(robot, float(h))
    q_mmm = _reduced_configurations(m, mmm_model(float(h), dtype=dtype).tree, tree)
    root = root_transforms(m)
    n_frames = len(m.timestamps)
    given = np.full((n_frames, len(robot.arms), 3), np.nan)
    for a, arm in enumerate(robot.arms):
        if arm.target in m.tcp_targets:
            given[:, a] = m.tcp_targets[arm.target]
    zero, l_human = _mmm_zero(robot, tree)
    refs, tgts = [], []
    for part, rows in _row_chunks(np.arange(n_frames)):  # fixed-size chunks: one compilation
        r, t = _frame_problems(robot, tree, jnp.asarray(l_human, dtype), zero, jnp.asarray(q_mmm[rows], dtype),
                               jnp.asarray(root[rows], dtype), jnp.asarray(given[rows], dtype))  # fmt: skip
        refs.append(r[: len(part)])
        tgts.append(t[: len(part)])
    ref, targets = jnp.concatenate(refs), jnp.concatenate(tgts)
    measured = measured_joints(robot, m.joint_names)
    weights = jnp.asarray(np.stack([np.where(measured[list(arm.joint_index)], 1.0, unmeasured_weight)
                                    for arm in robot.arms]), dtype)  # fmt: skip
    return RetargetProblem(timestamps=m.timestamps, reference=ref, targets=targets, weights=weights,
                           measured=measured, height=float(h), human_arm_length=l_human)  # fmt: skip


# ----------------------------------------------------------------------------- solving


def arm_kinematics(robot: RobotModel) -> tuple[ArmKinematics, ...]:
    """The per-arm solve data of a robot."""
    return tuple(ArmKinematics(a.serial, a.lower, a.upper, a.length) for a in robot.arms)


def _arm_solver(method: str):
    if method == "optimized":
        return solve_arm
    if method == "one_to_one":
        return one_to_one_arm
    if method == "jacobian_transpose":
        return jacobian_transpose_arm
    raise ValueError(f"unknown retargeting method {method!r}; methods are {METHODS}")


def _solve_frame(method: str, config: SolverConfig, kins, idx, weights, ref, prev, targets, warm=None,
                 vmap_arms: bool = True):  # fmt: skip
    frames = tuple(ArmFrame(ref[jnp.asarray(i)], prev[jnp.asarray(i)], targets[a], weights[a])
                   for a, i in enumerate(idx))  # fmt: skip
    return solve_arms(config, kins, frames, warm, _arm_solver(method), vmap_arms)


BATCH_CHUNK = 64
"""Frames per compiled batch solve: every motion is solved in chunks of this many frames (the last
padded by repeating its final frame), so one compilation serves motions of any length."""


@eqx.filter_jit
def _solve_chunk(method, config, kins, idx, weights, reference, prev, targets):
    # one vmap over the frames per arm: vmapped over the arms as well, every arm would iterate as
    # long as the slowest frame of either (measured: one arm often converges in a third of the steps)
    sols = []
    for a, (kin, i) in enumerate(zip(kins, idx)):
        i = jnp.asarray(i)
        sols.append(jax.vmap(lambda r, p, t, a=a, kin=kin, i=i: solve_arms(
            config, (kin,), (ArmFrame(r[i], p[i], t[a], weights[a]),), None, _arm_solver(method)))(
            reference, prev, targets))  # fmt: skip
    return jax.tree.map(lambda *x: jnp.concatenate(x, axis=1), *sols)


def _solve_batch(method, config, kins, idx, weights, reference, targets, chunk: int = BATCH_CHUNK):
    """All frames at once (vmap), in fixed-size chunks; delta of Eq. 3 from the previous frame."""
    # host-side slicing in NumPy: eager jnp indexing costs about a millisecond per gather
    reference, targets = np.asarray(reference), np.asarray(targets)
    n = reference.shape[0]
    prev = np.concatenate([reference[:1], reference[:-1]], axis=0)
    size = min(chunk, _bucket(n))
    total = -(-n // size) * size
    pad = np.concatenate([np.arange(n), np.full(total - n, n - 1)])
    ref_p, prev_p, tg_p = reference[pad], prev[pad], targets[pad]
    parts = [_solve_chunk(method, config, kins, idx, weights, ref_p[k:k + size], prev_p[k:k + size],
                          tg_p[k:k + size]) for k in range(0, total, size)]  # fmt: skip
    return jax.tree.map(lambda *x: jnp.concatenate(x, axis=0)[:n], *parts)


@eqx.filter_jit
def _solve_scan(method, config, kins, idx, weights, reference, targets):
    lower = [k.lower for k in kins]
    upper = [k.upper for k in kins]
    warm0 = jnp.stack([jnp.clip(reference[0][jnp.asarray(i)], lo, hi) for i, lo, hi in zip(idx, lower, upper)])

    def body(carry, xs):
        prev, warm = carry
        ref, tg = xs
        sol = _solve_frame(method, config, kins, idx, weights, ref, prev, tg, warm, vmap_arms=False)
        return (ref, sol.q), sol

    _, sols = jax.lax.scan(body, (reference[0], warm0), (reference, targets))
    return sols


def _assemble(robot: RobotModel, problem: RetargetProblem, sols: ArmSolution, method: str) -> RetargetResult:
    ref = np.asarray(problem.reference)
    q = np.clip(ref, np.asarray(robot.tree.lower), np.asarray(robot.tree.upper))
    sq = np.asarray(sols.q)  # [T, A, n]
    for a, arm in enumerate(robot.arms):
        q[:, list(arm.joint_index)] = sq[:, a]
    names_tcp = tuple(robot.tree.frame_names[robot.tree.frame_index(arm.base_frame)] for arm in robot.arms)
    base = np.asarray(frame_poses(robot.tree, jnp.asarray(q), names_tcp))  # [T, A, 4, 4]
    tl = np.asarray(problem.targets)
    targets = np.einsum("taij,taj->tai", base[..., :3, :3], tl) + base[..., :3, 3]
    tcp = np.einsum("taij,taj->tai", base[..., :3, :3], np.asarray(sols.tcp)) + base[..., :3, 3]
    clipped = np.clip(ref, np.asarray(robot.tree.lower), np.asarray(robot.tree.upper))
    jerr = np.zeros((len(q), len(robot.arms)))
    for a, arm in enumerate(robot.arms):
        idx = list(arm.joint_index)
        meas = problem.measured[idx]
        if meas.any():
            jerr[:, a] = np.mean(np.abs(q[:, idx] - clipped[:, idx])[:, meas], axis=1)
    return RetargetResult(
        joint_names=robot.joint_names, timestamps=problem.timestamps, q=q, reference=ref,
        arm_names=tuple(a.name for a in robot.arms), targets=targets, tcp=tcp,
        tcp_error=np.asarray(sols.tcp_error), joint_error=jerr, reachable=np.asarray(sols.reachable),
        num_steps=np.asarray(sols.num_steps), measured=problem.measured, method=method,
    )  # fmt: skip


def retarget(
    robot: RobotModel,
    motion: MMMMotion | RetargetProblem,
    config: SolverConfig = SolverConfig(),
    *,
    method: str = "optimized",
    online: bool = False,
) -> RetargetResult:
    """Map an MMM motion onto a robot, frame by frame (paper B, Sec. V).

    Args:
        robot: the compiled robot (:func:`retarget.robot_model`).
        motion: an :class:`MMMMotion`, or a :class:`RetargetProblem` already prepared from one.
        config: solver settings (paper B's by default).
        method: ``"optimized"`` (paper B), ``"one_to_one"`` (the mapped reference clamped to the
            bounds, Eq. 2) or ``"jacobian_transpose"`` (Jacobian-transpose inverse kinematics of
            the TCP target, started at the one-to-one posture).
        online: solve the frames in sequence (``lax.scan``, each warm-started from the previous
            frame's solution) instead of all at once (``vmap``).

    Returns:
        The :class:`RetargetResult`; unreachable targets are flagged per frame in ``reachable``.
    """
    if method not in METHODS:
        raise ValueError(f"unknown retargeting method {method!r}; methods are {METHODS}")
    problem = motion if isinstance(motion, RetargetProblem) else retarget_problem(
        robot, motion, unmeasured_weight=config.unmeasured_weight)
    kins = arm_kinematics(robot)
    idx = tuple(a.joint_index for a in robot.arms)
    if online:
        sols = _solve_scan(method, config, kins, idx, problem.weights, problem.reference, problem.targets)
        return _assemble(robot, problem, sols, method)
    # batch: under vmap a cond runs both branches, so the reachability solve and the re-solve run
    # afterwards, on the frames that need them only
    sols = _solve_batch(method, lm_only(config), kins, idx, problem.weights, problem.reference, problem.targets)
    lm = (sols.q, sols.num_steps, sols.tcp, sols.tcp_error)
    q, steps, tcp, err, reach = staged_finish(config, method, kins, idx, problem.reference, problem.targets,
                                              problem.weights, *lm)  # fmt: skip
    sols = sols._replace(q=jnp.asarray(q), num_steps=jnp.asarray(steps), tcp=jnp.asarray(tcp),
                         tcp_error=jnp.asarray(err), reachable=jnp.asarray(reach))  # fmt: skip
    return _assemble(robot, problem, sols, method)


def staged_finish(config: SolverConfig, method: str, kins, idx, reference, targets, weights, q, steps, tcp, err):
    """:func:`retarget._solve.finish_arm` (or, for the baselines, the reachability check) over many
    frames solved with :func:`retarget._solve.lm_only`, staged: each pass gathers only the frames
    that need it on the host and solves them in fixed-size vmapped chunks (under vmap the conds
    of ``finish_arm`` would run every branch for every frame).

    Args:
        reference [N, J], targets [N, A, 3], weights [A, n]: the problem's rows.
        q [N, A, n], steps [N, A], tcp [N, A, 3], err [N, A]: the LM optima.

    Returns:
        NumPy (q, steps, tcp, err, reachable [N, A]) after the check and the re-solve.
    """
    # NumPy gathers: eager jnp indexing costs ~1 ms a gather
    ref_np, tg_np, w_np = np.asarray(reference), np.asarray(targets), np.asarray(weights)
    q, steps, tcp, err = (np.array(x) for x in (q, steps, tcp, err))
    tol = config.reach_tolerance
    dist = err.copy()
    if config.check_reachability:
        # reach_distance in stages: the bound's gap without solving, the start from the optimum
        # first, the middle of the ranges only where that one misses
        for a, kin in enumerate(kins):
            need = np.flatnonzero(err[:, a] > tol)
            centre, radius = (np.asarray(x) for x in reach_bound(kin))
            gap = np.linalg.norm(tg_np[need, a] - centre, axis=-1) - radius
            far = gap > tol
            dist[need[far], a] = gap[far]
            need = need[~far]
            mid = np.asarray(_mid_range(kin))
            for start in ("solution", "middle"):
                for part, rows in _row_chunks(need):
                    q0 = q[rows, a] if start == "solution" else np.broadcast_to(mid, q[rows, a].shape)
                    d = np.asarray(_reach_batch(config, kin, tg_np[rows, a], q0))[: len(part)]
                    dist[part, a] = np.minimum(dist[part, a], d)
                need = need[dist[need, a] > tol]
    if method == "optimized" and escalates(config):
        for a, kin in enumerate(kins):
            # the re-solve only where a bounded configuration meets the tolerance (finish_arm)
            known = dist[:, a] if config.check_reachability else np.full(len(err), -np.inf)
            need = np.flatnonzero((err[:, a] > config.tcp_tolerance) & (known <= config.tcp_tolerance))
            i = np.asarray(idx[a])
            for part, rows in _row_chunks(need):
                out = _escalate_batch(config, kin, ref_np[rows][:, i], tg_np[rows, a], w_np[a], q[rows, a],
                                      steps[rows, a])  # fmt: skip
                k = len(part)
                q[part, a], steps[part, a] = np.asarray(out[0])[:k], np.asarray(out[1])[:k]
                tcp[part, a], err[part, a] = np.asarray(out[2])[:k], np.asarray(out[3])[:k]
    return q, steps, tcp, err, (err <= tol) | (dist <= tol)


def _bucket(n: int) -> int:
    """Padded batch size (powers of two from 8) so that compiled solves are reused."""
    return max(8, 1 << (int(n) - 1).bit_length())


def _row_chunks(rows: np.ndarray, chunk: int = BATCH_CHUNK):
    """(rows of the chunk, the same padded to a bucket size) for fixed-shape batches of ``rows``."""
    if len(rows) == 0:
        return
    size = min(chunk, _bucket(len(rows)))
    for k in range(0, len(rows), size):
        part = rows[k:k + size]
        yield part, np.concatenate([part, np.full(size - len(part), part[-1])])


@eqx.filter_jit
def _escalate_batch(config, kin, refs, targets, weights, qs, steps):
    def one(ref, t, q, s):
        frame = ArmFrame(ref, ref, t, weights)
        q, s = escalate(config, kin, frame, q, s)
        tcp = arm_tcp(kin, q)
        return q, s, tcp, jnp.sqrt(jnp.sum((tcp - t) ** 2))

    return jax.vmap(one)(refs, targets, qs, steps)


@eqx.filter_jit
def _reach_batch(config, kin, targets, starts):
    return jax.vmap(lambda t, q0: _position_error(kin, t, q0, config))(targets, starts)


def retarget_online(robot: RobotModel, motion: MMMMotion | RetargetProblem,
                    config: SolverConfig = SolverConfig(), *, method: str = "optimized") -> RetargetResult:  # fmt: skip
    """:func:`retarget` with ``online=True``: a warm-started ``lax.scan`` over the frames."""
    return retarget(robot, motion, config, method=method, online=True)


# ----------------------------------------------------------------------------- streaming


class OnlineOutput(NamedTuple):
    """One frame out of :class:`OnlineRetargeter`."""

    q: Float[Array, " J"]
    tcp_error: Float[Array, " A"]
    reachable: Bool[Array, " A"]


class _OnlineState(NamedTuple):
    prev_ref: Array
    warm: Array
    started: Array


class _Static:
    """The non-array part of the online step's constants as one hashable static argument: its hash
    is computed once and equality tries identity first, so a call costs no walk over the robot."""

    def __init__(self, treedef, leaves):
        self.treedef, self.leaves = treedef, tuple(leaves)
        self._hash = hash((treedef, self.leaves))

    def __hash__(self):
        return self._hash

    def __eq__(self, other):
        return self is other or (isinstance(other, _Static) and self._hash == other._hash
                                 and self.treedef == other.treedef and self.leaves == other.leaves)  # fmt: skip


@functools.partial(jax.jit, static_argnums=(0, 1))
def _online_jit(static, array_def, arrays, state, q_mmm, root, given):
    # the constants travel as a flat list of arrays (flattened once, in OnlineRetargeter.__init__):
    # filter_jit re-partitioned the whole robot pytree in Python on every call (about 0.5 ms)
    consts = eqx.combine(jax.tree.unflatten(array_def, arrays), jax.tree.unflatten(static.treedef, static.leaves))
    return _online_step(*consts, state, q_mmm, root, given)


def _online_step(robot, mmm_tree, l_human, zero_poses, config, weights, state, q_mmm, root, given):
    ref, targets = _frame_problem(robot, mmm_tree, l_human, zero_poses, q_mmm, root, given)
    kins = arm_kinematics(robot)
    idx = tuple(a.joint_index for a in robot.arms)
    prev = jnp.where(state.started, state.prev_ref, ref)
    warm = jnp.where(state.started, state.warm,
                     jnp.stack([jnp.clip(ref[jnp.asarray(i)], k.lower, k.upper) for i, k in zip(idx, kins)]))
    # arms one after the other (measured faster one frame at a time: an arm that converges quickly
    # does not iterate through the other's escalation)
    sol = _solve_frame("optimized", config, kins, idx, weights, ref, prev, targets, warm, vmap_arms=False)
    q = jnp.clip(ref, robot.tree.lower, robot.tree.upper)
    for a, i in enumerate(idx):
        q = q.at[jnp.asarray(i)].set(sol.q[a])
    return _OnlineState(ref, sol.q, jnp.array(True)), OnlineOutput(q, sol.tcp_error, sol.reachable)


class OnlineRetargeter:
    """The mapping process of paper B's online mode: one MMM frame in, one robot posture out.

    Each :meth:`step` is one jitted call (compiled on the first): Eq. 2-12 with the previous frame's
    reference for delta (Eq. 3) and its solution as an extra candidate (warm start).

    Args:
        robot: the compiled robot.
        joint_names: the MMM joint names of the incoming frames (checked against the MMM model).
        height: body height of the MMM model (m).
        config: solver settings.
    """

    def __init__(self, robot: RobotModel, joint_names, *, height: float = DEFAULT_HEIGHT,
                 config: SolverConfig = SolverConfig()):  # fmt: skip
        dtype = robot.tree.origins.dtype
        self.robot, self.config = robot, config
        self.mmm_tree = mapping_tree(robot, float(height))
        full = mmm_model(float(height), dtype=dtype).tree
        probe = MMMMotion(name="online", joint_names=tuple(joint_names), timestamps=np.zeros(1),
                          root_position=np.zeros((1, 3)), root_rotation=np.zeros((1, 3)),
                          joint_angles=np.zeros((1, len(tuple(joint_names)))))  # fmt: skip
        mmm_configurations(probe, full)  # raises on unknown names
        self.joint_names = tuple(joint_names)
        kept = set(self.mmm_tree.joint_names)
        # the motion's joints are scattered into the mapping tree's configuration outside the jitted
        # step, so that one compilation serves every joint set (and body height)
        self._src = np.array([k for k, n in enumerate(self.joint_names) if n in kept], dtype=int)
        self._cols = np.array([self.mmm_tree.joint_index(self.joint_names[k]) for k in self._src], dtype=int)
        measured = measured_joints(robot, self.joint_names)
        self.measured = measured
        self._weights = jnp.asarray(np.stack([np.where(measured[list(a.joint_index)], 1.0, config.unmeasured_weight)
                                              for a in robot.arms]), dtype)  # fmt: skip
        self._zero, l_human = _mmm_zero(robot, self.mmm_tree)
        self._l_human = jnp.asarray(l_human, dtype)
        self._dtype = np.dtype(dtype)
        consts = (robot, self.mmm_tree, self._l_human, self._zero, config, self._weights)
        arrays, rest = eqx.partition(consts, eqx.is_array)
        self._arrays, self._array_def = jax.tree.flatten(arrays)
        self._static = _Static(*jax.tree.flatten(rest)[::-1])
        self.reset()

    def reset(self) -> None:
        """Forget the previous frame (the next frame starts a new motion)."""
        n = self.robot.arms[0].num_joints if self.robot.arms else 0
        self._state = _OnlineState(jnp.zeros(self.robot.num_joints, self._dtype),
                                   jnp.zeros((len(self.robot.arms), n), self._dtype), jnp.array(False))  # fmt: skip

    def step(self, angles, root_pose=None, tcp_targets=None) -> OnlineOutput:
        """Retarget one frame.

        Args:
            angles: MMM joint values (rad) in the order of ``joint_names``.
            root_pose: 4x4 world-from-root transform (default identity).
            tcp_targets: [A, 3] designated TCP targets in the MMM world (NaN rows: use the
                model's hand), default none.

        Returns:
            :class:`OnlineOutput` (robot q, TCP error and reachability per arm).
        """
        a = np.asarray(angles, dtype=self._dtype)
        if a.shape != (len(self.joint_names),):
            raise ValueError(f"angles must have shape ({len(self.joint_names)},), got {a.shape}")
        root = np.eye(4, dtype=self._dtype) if root_pose is None else np.asarray(root_pose, dtype=self._dtype)
        if root.shape != (4, 4):
            raise ValueError(f"root_pose must be a 4x4 transform, got shape {root.shape}")
        n_arms = len(self.robot.arms)
        given = (np.full((n_arms, 3), np.nan, self._dtype) if tcp_targets is None
                 else np.asarray(tcp_targets, dtype=self._dtype))  # fmt: skip
        if given.shape != (n_arms, 3):
            raise ValueError(f"tcp_targets must have shape ({n_arms}, 3), got {given.shape}")
        q_mmm = np.zeros(self.mmm_tree.num_joints, self._dtype)
        q_mmm[self._cols] = a[self._src]
        self._state, out = _online_jit(self._static, self._array_def, self._arrays, self._state, q_mmm, root, given)
        return out
