"""Batch processing of many recordings: one compiled program over a batch of sequences, sharded.

:func:`track_many` runs the whole capture chain (:func:`jaxmocap.capture_init` on each
sequence's first stereo pair, then :func:`jaxmocap.capture_step` in a ``lax.scan``) on a batch
of stereo sequences ``[B, T, H, W, 3]``; :func:`retarget_many` runs paper B's MMM -> robot
solve (:func:`retarget.solve_arm` or a baseline, vmapped over frames) on a batch of MMM motions.
The batch axis goes through ``jax.lax.map`` (tracking: one sequence at a time by default, or
``vmap`` over chunks of ``batch_size``) or ``vmap`` (retargeting) and, when more than one device
is present (or a mesh is given), is sharded over a :class:`jax.sharding.Mesh` axis named
``"batch"`` (``NamedSharding(mesh, PartitionSpec("batch"))``, ``jax.shard_map``): each device runs
its share of the sequences, model and robot replicated. There is no scheduler of our own: JAX
places the shards and runs one program per device.

Sequences of different lengths are padded (with their last frame / MMM frame) to the longest and
carry a ``lengths`` mask: inside the scan a frame ``t >= length`` leaves that sequence's state
unchanged and its outputs are NaN (floats) / False (booleans), and ``valid[b, t]`` says which
outputs are real. Such a frame is skipped (a ``lax.cond``), not computed, when sequences run one at
a time (the default); under ``batch_size`` the cond is vmapped into a select and both sides run.
The batch is padded to a multiple of the number of batch shards with length-0 sequences that are
dropped again. Images of a size other than the rig's are refused (the error
names the sequence and camera), never resized or truncated.

Randomness: sequence ``b`` uses ``jax.random.fold_in(key, b)`` (or ``keys[b]`` when a batch of
keys is given), frame ``t`` of it ``fold_in(that, t)`` and its initialisation
``fold_in(that, 2**31 - 1)``: a sequence's result does not depend on the padding, on the other
sequences or on how the batch is sharded. (This schedule differs from :func:`jaxmocap.track`'s,
so the two give different, equally valid, particle draws.)

Several machines (multi-host). The same code runs on a cluster with JAX's own runtime: start one
process per host, call ``jax.distributed.initialize`` first in each (on Slurm, Open MPI or Cloud
TPU it finds the coordinator by itself; elsewhere pass ``coordinator_address="host0:1234"``,
``num_processes=N``, ``process_id=i``), then call :func:`track_many` / :func:`retarget_many` in
every process with the same model and that process's own share of the recordings::

    import jax, jaxmocap
    jax.distributed.initialize()                       # before anything else touches devices
    mine = recordings[jax.process_index()::jax.process_count()]
    lefts, rights = load_stereo(mine)                  # [B_local, T, H, W, 3], B_local the same everywhere
    keys = jax.random.split(jax.random.key(0), len(recordings))[jax.process_index()::jax.process_count()]
    out = jaxmocap.track_many(model, lefts, rights, key=keys)

With ``mesh=None`` the mesh spans ``jax.devices()`` (all devices of all processes, the global
mesh); each process's arrays become its part of one global array
(:func:`jax.make_array_from_process_local_data`), so every process must pass the same number of
sequences (pad with copies and ignore them) and the same ``T`` (pad with ``lengths``). The
results are global arrays sharded over ``"batch"``: read a process's own rows with
``[s.data for s in out.frames.hands.addressable_shards]`` or gather everything with
``jax.experimental.multihost_utils.process_allgather``. Give each sequence its own key (``keys``)
so that results do not depend on which process holds which recording.
"""

from __future__ import annotations

import functools
from collections.abc import Sequence
from typing import NamedTuple

import jax
import jax.numpy as jnp
import jax.random as jr
import numpy as np
from jax.sharding import Mesh, NamedSharding, PartitionSpec
from jaxtyping import Array, Bool, Int

from kinematics import frame_poses

from ._capture import CaptureFrame, CaptureModel, CaptureState, capture_init, capture_step


BATCH_AXIS = "batch"
"""Name of the mesh axis the batch of sequences is sharded over."""
_INIT_FOLD = 2**31 - 1


class BatchTrackResult(NamedTuple):
    """:func:`track_many` output (JAX arrays; leading axes ``[B, T]`` or ``[B]``)."""

    frames: CaptureFrame
    """Per-frame outputs ``[B, T, ...]``; NaN / False at padded frames."""
    valid: Bool[Array, "B T"]
    """``t < lengths[b]``."""
    state: CaptureState
    """Each sequence's state after its last real frame ``[B, ...]``."""
    lengths: Int[Array, " B"]


class BatchRetargetResult(NamedTuple):
    """:func:`retarget_many` output (NumPy; leading axes ``[B, T]``; padded frames NaN / False)."""

    joint_names: tuple[str, ...]
    arm_names: tuple[str, ...]
    q: np.ndarray
    """[B, T, J] robot joint angles (rad): the arms optimised, other joints the clipped reference."""
    tcp: np.ndarray
    """[B, T, A, 3] TCP positions in the robot's root frame (m)."""
    targets: np.ndarray
    """[B, T, A, 3] designated TCP targets in the robot's root frame (m)."""
    tcp_error: np.ndarray
    """[B, T, A] (m)."""
    reachable: np.ndarray
    """[B, T, A] as :attr:`retarget.RetargetResult.reachable`."""
    num_steps: np.ndarray
    """[B, T, A] solver iterations."""
    valid: np.ndarray
    """[B, T] ``t < lengths[b]``."""
    lengths: np.ndarray
    method: str


# ----------------------------------------------------------------------------- mesh helpers


def default_mesh(mesh: Mesh | None = None) -> Mesh | None:
    """The mesh the batch is sharded over: ``mesh`` (checked), else one ``"batch"`` axis over all
    devices of all processes when there is more than one, else None (no sharding).

    Raises:
        ValueError: ``mesh`` is not a Mesh with a ``"batch"`` axis.
    """
    if mesh is not None:
        if not isinstance(mesh, Mesh) or BATCH_AXIS not in mesh.axis_names:
            names = getattr(mesh, "axis_names", None)
            raise ValueError(f"mesh must be a jax.sharding.Mesh with an axis named {BATCH_AXIS!r}, got axes {names}")
        return mesh
    if jax.device_count() > 1:
        return Mesh(np.array(jax.devices()), (BATCH_AXIS,))
    return None


def _local_shards(mesh: Mesh | None) -> int:
    """How many batch shards this process's rows are split into."""
    if mesh is None:
        return 1
    n = mesh.shape[BATCH_AXIS]
    return max(1, n // jax.process_count())


def _put(mesh: Mesh | None, x: np.ndarray):
    """A batch-leading host array onto the mesh (this process's part of the global array)."""
    if mesh is None:
        return jnp.asarray(x)
    sharding = NamedSharding(mesh, PartitionSpec(BATCH_AXIS))
    if jax.process_count() > 1:
        return jax.make_array_from_process_local_data(sharding, x)
    return jax.device_put(x, sharding)


def _replicated(mesh: Mesh | None, tree):
    if mesh is None:
        return tree
    if jax.process_count() > 1:  # host values, identical in every process
        return jax.tree.map(lambda x: np.asarray(x) if isinstance(x, jax.Array) else x, tree)
    return jax.device_put(tree, NamedSharding(mesh, PartitionSpec()))


def _pad_batch(arrays: list[np.ndarray], lengths: np.ndarray, multiple: int):
    b = lengths.shape[0]
    extra = (-b) % multiple
    if extra == 0:
        return arrays, lengths
    arrays = [np.concatenate([a, np.repeat(a[:1], extra, axis=0)]) for a in arrays]
    return arrays, np.concatenate([lengths, np.zeros(extra, lengths.dtype)])


# ----------------------------------------------------------------------------- input checks


def _stack_sequences(seqs, name: str, size: tuple[int, int]) -> tuple[np.ndarray, np.ndarray | None]:
    """(array [B, T, H, W, 3], per-sequence lengths or None) from an array or a list of arrays."""
    width, height = size
    if isinstance(seqs, (np.ndarray, jax.Array)):
        arr = np.asarray(seqs)
        if arr.ndim != 5 or arr.shape[-1] != 3:
            raise ValueError(f"{name} must have shape (B, T, H, W, 3), got {arr.shape}")
        if arr.shape[2:4] != (height, width):
            raise ValueError(f"{name}: images are {arr.shape[3]}x{arr.shape[2]} (WxH) but the capture model's rig "
                             f"is {width}x{height}")  # fmt: skip
        return arr, None
    if not isinstance(seqs, Sequence) or len(seqs) == 0:
        raise ValueError(f"{name} must be an array (B, T, H, W, 3) or a non-empty list of (T, H, W, 3) arrays")
    items = [np.asarray(s) for s in seqs]
    for b, s in enumerate(items):
        if s.ndim != 4 or s.shape[-1] != 3:
            raise ValueError(f"{name}[{b}] must have shape (T, H, W, 3), got {s.shape}")
        if s.shape[1:3] != (height, width):
            raise ValueError(f"{name}[{b}]: images are {s.shape[2]}x{s.shape[1]} (WxH) but the capture model's "
                             f"rig is {width}x{height}; resize or use a model for that size")  # fmt: skip
        if s.shape[0] < 1:
            raise ValueError(f"{name}[{b}] has no frames")
    lengths = np.array([s.shape[0] for s in items], dtype=np.int32)
    t = int(lengths.max())
    arr = np.stack([np.concatenate([s, np.repeat(s[-1:], t - s.shape[0], axis=0)]) for s in items])
    return arr, lengths


def _check_lengths(lengths, b: int, t: int, given: np.ndarray | None) -> np.ndarray:
    if lengths is None:
        return given if given is not None else np.full(b, t, np.int32)
    arr = np.asarray(lengths)
    if arr.shape != (b,) or not np.issubdtype(arr.dtype, np.integer):
        raise ValueError(f"lengths must be {b} integers (one per sequence), got {arr.dtype} {arr.shape}")
    if np.any(arr < 1) or np.any(arr > t):
        raise ValueError(f"lengths must lie in [1, {t}] (the padded number of frames), got {arr.tolist()}")
    if given is not None and np.any(arr > given):
        bad = np.flatnonzero(arr > given).tolist()
        raise ValueError(f"lengths exceed the frames given for sequence(s) {bad}: {arr[bad].tolist()} > "
                         f"{given[bad].tolist()}")  # fmt: skip
    return arr.astype(np.int32)


def _sequence_keys(key, b: int):
    """([B, ...] raw key data, key implementation): fold_in(key, b) for one key, or the given batch of keys."""
    if key is None:
        raise ValueError("key is required (a jax.random key, or one key per sequence)")
    k = key if jnp.issubdtype(key.dtype, jax.dtypes.prng_key) else jr.wrap_key_data(key)
    if k.ndim == 0:
        k = jax.vmap(lambda i: jr.fold_in(k, i))(jnp.arange(b))
    elif k.shape != (b,):
        raise ValueError(f"key must be one key or {b} keys (one per sequence), got shape {k.shape}")
    return np.asarray(jr.key_data(k)), jr.key_impl(k)


# ----------------------------------------------------------------------------- tracking


def _blank(out):
    """NaN (floats) / zeros of the shapes and dtypes of ``out`` (arrays or ShapeDtypeStructs)."""
    def one(x):
        if jnp.issubdtype(x.dtype, jnp.floating):
            return jnp.full(x.shape, jnp.nan, x.dtype)
        return jnp.zeros(x.shape, x.dtype)

    return jax.tree.map(one, out)


def track_sequence(model: CaptureModel, lefts, rights, length, key):
    """One sequence of :func:`track_many` (written for one example; vmap it over sequences).

    Args:
        model: the capture model.
        lefts, rights: ``[T, H, W, 3]`` uint8 stereo frames (padded).
        length: number of real frames (frames ``t >= length`` do not change the state).
        key: this sequence's PRNG key.

    Returns:
        (final state, per-frame :class:`CaptureFrame` ``[T, ...]`` with NaN / False at padded
        frames, valid ``[T]``).
    """
    state0 = capture_init(model, lefts[0], rights[0], key=jr.fold_in(key, _INIT_FOLD))
    t = jnp.arange(lefts.shape[0])
    blank = _blank(jax.eval_shape(lambda s: capture_step(model, s, lefts[0], rights[0], key=key)[1], state0))

    def step(state, left, right, i):
        return capture_step(model, state, left, right, key=jr.fold_in(key, i))

    def body(state, xs):
        left, right, i = xs
        # a padded frame (and a length-0 sequence that pads the batch to the devices) is skipped,
        # not computed and masked: one sequence at a time the cond is a real branch (vmapped over
        # a chunk of ``batch_size`` it becomes a select and both sides run, masked as before)
        return jax.lax.cond(i < length, step, lambda st, *_: (st, blank), state, left, right, i)

    state, frames = jax.lax.scan(body, state0, (lefts, rights, t))
    return state, frames, t < length


def _track_batch(model, lefts, rights, lengths, key_data, impl, batch_size):
    keys = jr.wrap_key_data(key_data, impl=impl)

    def one(xs):
        return track_sequence(model, *xs)

    return jax.lax.map(one, (lefts, rights, lengths, keys), batch_size=batch_size)


@functools.cache
def _track_program(mesh: Mesh | None, impl, batch_size):
    fn = functools.partial(_track_batch, impl=impl, batch_size=batch_size)
    if mesh is None:
        return jax.jit(fn)
    bat = PartitionSpec(BATCH_AXIS)
    # shard_map: every device runs the same per-device program on its rows (no partitioner
    # decisions inside the per-sequence computation, which a particle filter would amplify)
    mapped = jax.shard_map(fn, mesh=mesh, in_specs=(PartitionSpec(), bat, bat, bat, bat), out_specs=bat,
                           check_vma=False)  # fmt: skip
    return jax.jit(mapped)


def track_many(
    model: CaptureModel,
    lefts,
    rights,
    *,
    key,
    lengths=None,
    mesh: Mesh | None = None,
    batch_size: int | None = None,
) -> BatchTrackResult:
    """Track a batch of stereo sequences with one compiled, vmapped and (optionally) sharded program.

    Args:
        model: the capture model (its rig fixes the image size).
        lefts, rights: uint8 ``[B, T, H, W, 3]`` arrays, or lists of ``[T_b, H, W, 3]`` arrays of
            different lengths (padded with their last frame; ``lengths`` from them).
        key: a PRNG key (sequence ``b`` uses ``fold_in(key, b)``) or ``B`` keys, one per sequence.
        lengths: ``[B]`` real frames per sequence, in ``[1, T]`` (default: all ``T``, or the list
            lengths).
        mesh: a :class:`jax.sharding.Mesh` with a ``"batch"`` axis; default one over all devices
            when there are several (see :func:`default_mesh`), else no sharding.
        batch_size: sequences vectorised together on a device (``jax.lax.map(batch_size=...)``:
            ``vmap`` over chunks of that many, a loop over the chunks). Default None: one
            sequence at a time, the same unbatched program for every sequence, so results are
            bit for bit independent of the batch, the padding and the sharding (measured with
            the XLA options of :mod:`jaxmocap._xla_flags`; with XLA:CPU's default emitters,
            last-bit differences between the sharded and one-device programs remain). Larger chunks
            pay off on accelerators; on CPUs they did not here (``benchmarks/batch.py``), and
            the particle filters amplify the float rounding differences vectorisation brings
            (different but equally valid tracks). On a 2-core machine keep it below 100: from
            about 157 on, two of the frame's batched SVDs split over the thread pool at once,
            which hangs jaxlib 0.10 (README, Limitations).

    Returns:
        :class:`BatchTrackResult` (JAX arrays, sharded over the batch axis when a mesh is used).

    Raises:
        ValueError: images of another size than the rig's (naming the sequence and camera),
            left and right shapes that differ, bad ``lengths`` or ``key``.
    """
    if not isinstance(model, CaptureModel):
        raise ValueError(f"model must be a jaxmocap.CaptureModel, got {type(model).__name__}")
    size = (int(model.rig.left.width), int(model.rig.left.height))
    left, n_left = _stack_sequences(lefts, "lefts", size)
    right, n_right = _stack_sequences(rights, "rights", size)
    if left.shape[:2] != right.shape[:2] or (n_left is not None and n_right is not None
                                             and not np.array_equal(n_left, n_right)):  # fmt: skip
        got = (n_left.tolist() if n_left is not None else left.shape[:2],
               n_right.tolist() if n_right is not None else right.shape[:2])  # fmt: skip
        raise ValueError(f"lefts and rights must hold the same sequences and frames; got {got[0]} and {got[1]}")
    if left.dtype != np.uint8 or right.dtype != np.uint8:
        raise ValueError(f"images must be uint8 RGB, got {left.dtype} and {right.dtype}")
    b, t = left.shape[:2]
    given = n_left if n_left is not None else n_right
    lens = _check_lengths(lengths, b, t, given)
    key_data, impl = _sequence_keys(key, b)
    mesh = default_mesh(mesh)
    (left, right, key_data), lens_p = _pad_batch([left, right, key_data], lens, _local_shards(mesh))
    if batch_size is not None and not (isinstance(batch_size, int) and batch_size >= 1):
        raise ValueError(f"batch_size must be None or a positive int, got {batch_size!r}")
    program = _track_program(mesh, impl, batch_size)
    state, frames, valid = program(_replicated(mesh, model), _put(mesh, left), _put(mesh, right),
                                   _put(mesh, lens_p), _put(mesh, key_data))  # fmt: skip
    if lens_p.shape[0] != b:
        if jax.process_count() > 1:  # global arrays: keep the padding rows, mark them invalid
            return BatchTrackResult(frames, valid, state, _put(mesh, lens_p))
        state, frames, valid = jax.tree.map(lambda x: x[:b], (state, frames, valid))
    return BatchTrackResult(frames, valid, state, jnp.asarray(lens))


# ----------------------------------------------------------------------------- retargeting


def _retarget_sequence(method, config, kins, idx, weights, reference, targets, length):
    """Batch-mode solve of one padded sequence (as :func:`retarget.retarget` with ``online=False``):
    frame t uses reference[t-1] for Eq. 3; padded frames are solved too and blanked after."""
    from retarget import ArmFrame, jacobian_transpose_arm, one_to_one_arm, solve_arm

    solvers = {"optimized": solve_arm, "one_to_one": one_to_one_arm, "jacobian_transpose": jacobian_transpose_arm}
    solver = solvers[method]
    prev = jnp.concatenate([reference[:1], reference[:-1]], axis=0)

    def frame(r, p, tg):
        sols = [solver(config, k, ArmFrame(r[np.asarray(i)], p[np.asarray(i)], tg[a], weights[a]))
                for a, (k, i) in enumerate(zip(kins, idx))]  # fmt: skip
        return jax.tree.map(lambda *v: jnp.stack(v), *sols)

    sol = jax.vmap(frame)(reference, prev, targets)
    return sol, jnp.arange(reference.shape[0]) < length


@functools.cache
def _retarget_program(mesh: Mesh | None, method: str, config, idx):
    def fn(kins, weights, reference, targets, lengths):
        one = functools.partial(_retarget_sequence, method, config, kins, idx)
        return jax.vmap(one)(weights, reference, targets, lengths)

    if mesh is None:
        return jax.jit(fn)
    bat = PartitionSpec(BATCH_AXIS)
    # shard_map: each device's while loops stop at its own slowest frame, not the global one
    return jax.jit(jax.shard_map(fn, mesh=mesh, in_specs=(PartitionSpec(), bat, bat, bat, bat), out_specs=bat,
                                 check_vma=False))  # fmt: skip


def retarget_many(
    robot,
    motions,
    config=None,
    *,
    method: str = "optimized",
    mesh: Mesh | None = None,
) -> BatchRetargetResult:
    """Retarget a batch of MMM motions (or prepared problems) with one sharded, compiled solve.

    Each motion becomes a :class:`retarget.RetargetProblem` (:func:`retarget.retarget_problem`),
    the problems are padded to the longest (repeating the last frame) and stacked, and the
    per-frame solve of :func:`retarget.retarget` (batch mode) runs vmapped over frames and
    sequences, the sequence axis sharded over the mesh. The reachability check and the
    goal-directed re-solve (``config.tcp_tolerance``) then run as :func:`retarget.retarget`'s do,
    on the valid frames that need them (``retarget._retarget.staged_finish``).

    Args:
        robot: the compiled robot (:func:`retarget.robot_model`).
        motions: a list of :class:`retarget.MMMMotion` or :class:`retarget.RetargetProblem`.
        config: :class:`retarget.SolverConfig` (default paper B's).
        method: ``"optimized"``, ``"one_to_one"`` or ``"jacobian_transpose"``.
        mesh: as :func:`track_many`.

    Returns:
        :class:`BatchRetargetResult` (NumPy, for this process's sequences).

    Raises:
        ValueError: an empty list, an unknown method, or problems whose weights do not fit the robot.
    """
    from retarget import METHODS, RetargetProblem, SolverConfig, arm_kinematics, retarget_problem
    from retarget._retarget import staged_finish
    from retarget._solve import lm_only

    config = SolverConfig() if config is None else config
    if method not in METHODS:
        raise ValueError(f"unknown retargeting method {method!r}; methods are {METHODS}")
    if isinstance(motions, (RetargetProblem,)) or not isinstance(motions, Sequence) or len(motions) == 0:
        raise ValueError("motions must be a non-empty list of MMMMotion or RetargetProblem")
    problems = [m if isinstance(m, RetargetProblem) else retarget_problem(robot, m, unmeasured_weight=w)
                for m, w in zip(motions, [config.unmeasured_weight] * len(motions))]  # fmt: skip
    kins = arm_kinematics(robot)
    idx = tuple(tuple(int(i) for i in a.joint_index) for a in robot.arms)
    for b, p in enumerate(problems):
        want = (len(kins), kins[0].lower.shape[0]) if kins else (0,)
        if np.shape(p.weights)[:1] != want[:1] or np.shape(p.reference)[1:] != (robot.num_joints,):
            raise ValueError(f"motions[{b}]: problem shapes {np.shape(p.reference)}, {np.shape(p.weights)} do not "
                             f"fit robot {robot.name!r} ({robot.num_joints} joints, {len(kins)} arms)")  # fmt: skip
    lens = np.array([np.shape(p.reference)[0] for p in problems], dtype=np.int32)
    t = int(lens.max())

    def pad(x):
        x = np.asarray(x)
        return np.concatenate([x, np.repeat(x[-1:], t - x.shape[0], axis=0)])

    ref = np.stack([pad(p.reference) for p in problems])
    tg = np.stack([pad(p.targets) for p in problems])
    w = np.stack([np.asarray(p.weights) for p in problems])
    b = len(problems)
    mesh = default_mesh(mesh)
    (ref_p, tg_p, w_p), lens_p = _pad_batch([ref, tg, w], lens, _local_shards(mesh))
    program = _retarget_program(mesh, method, lm_only(config), idx)
    sol, valid = program(_replicated(mesh, kins), _put(mesh, w_p), _put(mesh, ref_p), _put(mesh, tg_p),
                         _put(mesh, lens_p))  # fmt: skip
    sol, valid = jax.tree.map(_local_rows, (sol, valid))
    sol, valid = jax.tree.map(lambda x: x[:b], (sol, valid))
    q_arm, steps, tcp, err = (np.array(x) for x in (sol.q, sol.num_steps, sol.tcp, sol.tcp_error))
    reach = err <= config.reach_tolerance
    for j, n in enumerate(lens):  # per sequence (its own weights), its valid frames only
        rows = (j, slice(0, n))
        q_arm[rows], steps[rows], tcp[rows], err[rows], reach[rows] = staged_finish(
            config, method, kins, idx, ref[rows], tg[rows], w[j], q_arm[rows], steps[rows], tcp[rows], err[rows])
    sol = sol._replace(num_steps=steps, tcp=tcp)
    lower, upper = np.asarray(robot.tree.lower), np.asarray(robot.tree.upper)
    q = np.clip(ref, lower, upper)
    for a, arm in enumerate(robot.arms):
        q[:, :, list(arm.joint_index)] = q_arm[:, :, a]
    bases = tuple(robot.tree.frame_names[robot.tree.frame_index(arm.base_frame)] for arm in robot.arms)
    pose = np.asarray(frame_poses(robot.tree, jnp.asarray(q.reshape(b * t, -1)), bases)).reshape(b, t, len(kins), 4, 4)
    to_root = lambda v: np.einsum("btaij,btaj->btai", pose[..., :3, :3], v) + pose[..., :3, 3]  # noqa: E731
    valid = np.asarray(valid)
    out = BatchRetargetResult(
        joint_names=robot.joint_names, arm_names=tuple(a.name for a in robot.arms), q=q,
        tcp=to_root(np.asarray(sol.tcp)), targets=to_root(tg), tcp_error=err, reachable=reach,
        num_steps=np.asarray(sol.num_steps), valid=valid, lengths=lens, method=method,
    )  # fmt: skip
    return _blank_rows(out, valid)


def _local_rows(x):
    """This process's rows of a batch-sharded global array (all rows in one process)."""
    if not isinstance(x, jax.Array) or x.is_fully_addressable:
        return np.asarray(x)
    shards = sorted(x.addressable_shards, key=lambda s: s.index[0].start or 0)
    seen, parts = set(), []
    for s in shards:
        start = s.index[0].start or 0
        if start not in seen:
            seen.add(start)
            parts.append(np.asarray(s.data))
    return np.concatenate(parts)


def _blank_rows(out: BatchRetargetResult, valid: np.ndarray) -> BatchRetargetResult:
    def blank(x):
        x = np.array(x)
        mask = ~valid.reshape(valid.shape + (1,) * (x.ndim - 2))
        mask = np.broadcast_to(mask, x.shape)
        x[mask] = np.nan if np.issubdtype(x.dtype, np.floating) else 0
        return x

    return out._replace(q=blank(out.q), tcp=blank(out.tcp), targets=blank(out.targets), tcp_error=blank(out.tcp_error),
                        reachable=blank(out.reachable), num_steps=blank(out.num_steps))  # fmt: skip
