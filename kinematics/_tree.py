"""Kinematic trees as JAX pytrees: forward kinematics of all frames, Jacobians, joint limits.

A tree has ``L`` frames in topological order (every parent before its children) and ``J``
actuated joints. Frame ``i`` sits at

    T_world_i = T_world_parent(i) @ origin_i @ motion_i(q[joint_of(i)])

where ``origin_i`` is a fixed transform and ``motion_i`` a rotation about (revolute) or a
translation along (prismatic) the unit ``axis_i``, or the identity (fixed). This is the URDF
semantics, and Simox's too (``globalPose = parentPose * localTransformation * AngleAxis(q, axis)``).

Forward kinematics keeps the flattened batch as the last (contiguous) axis and walks the tree one
depth level at a time (its topology is static), so that the graph stays small (fast compiles) and
XLA fuses every level into elementwise loops over the batch, which on a CPU is far faster than
batched 3x3 matrix products.
"""

from __future__ import annotations

from collections.abc import Sequence

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Float


JOINT_TYPES = ("fixed", "revolute", "prismatic")


class KinematicTree(eqx.Module):
    """A kinematic tree with static topology and array-valued geometry and limits.

    Build it once, outside jit, with :meth:`from_urdf` or the constructor; pass it to jitted
    functions as an argument (its arrays are leaves, names and topology are static).
    """

    origins: Float[Array, "L 4 4"]
    """Fixed transform from the parent frame to this frame's joint frame (before joint motion)."""
    axes: Float[Array, "L 3"]
    """Unit joint axis of each frame in its joint frame (ignored for fixed frames)."""
    lower: Float[Array, " J"]
    """Lower joint limits (rad or m); -inf where unlimited."""
    upper: Float[Array, " J"]
    """Upper joint limits (rad or m); +inf where unlimited."""
    velocity_limits: Float[Array, " J"]
    """Absolute joint velocity limits (rad/s or m/s); +inf where unknown."""
    frame_names: tuple[str, ...] = eqx.field(static=True)
    parents: tuple[int, ...] = eqx.field(static=True)
    """Parent frame index of each frame; -1 for the root."""
    joint_types: tuple[str, ...] = eqx.field(static=True)
    """'fixed', 'revolute' or 'prismatic' per frame."""
    frame_joints: tuple[int, ...] = eqx.field(static=True)
    """Index into q of the joint that moves each frame, -1 for fixed frames."""
    joint_names: tuple[str, ...] = eqx.field(static=True)
    name: str = eqx.field(static=True, default="robot")

    def __check_init__(self):
        n = len(self.frame_names)
        if len(set(self.frame_names)) != n:
            dup = sorted({f for f in self.frame_names if self.frame_names.count(f) > 1})
            raise ValueError(f"{self.name}: duplicate frame names {dup}")
        if len(set(self.joint_names)) != len(self.joint_names):
            raise ValueError(f"{self.name}: duplicate joint names")
        for field, value in (("parents", self.parents), ("joint_types", self.joint_types),
                             ("frame_joints", self.frame_joints)):  # fmt: skip
            if len(value) != n:
                raise ValueError(f"{self.name}: {field} has {len(value)} entries for {n} frames")
        for i, p in enumerate(self.parents):
            if not -1 <= p < i:
                raise ValueError(
                    f"{self.name}: frame {self.frame_names[i]!r} has parent index {p}; frames must "
                    "be in topological order (parent before child)"
                )
        if self.parents.count(-1) != 1 or self.parents[0] != -1:
            raise ValueError(f"{self.name}: exactly one root (frame 0) is required")
        for t in self.joint_types:
            if t not in JOINT_TYPES:
                raise ValueError(f"{self.name}: unknown joint type {t!r}, expected one of {JOINT_TYPES}")
        moving = [j for j, t in zip(self.frame_joints, self.joint_types) if t != "fixed"]
        if sorted(moving) != list(range(len(self.joint_names))):
            raise ValueError(f"{self.name}: every joint must move exactly one frame")
        if self.origins.shape[-3:] != (n, 4, 4) or self.axes.shape[-2:] != (n, 3):
            raise ValueError(
                f"{self.name}: origins must be ({n}, 4, 4) and axes ({n}, 3), got "
                f"{self.origins.shape} and {self.axes.shape}"
            )
        nj = len(self.joint_names)
        for field in ("lower", "upper", "velocity_limits"):
            if getattr(self, field).shape[-1:] != (nj,):
                raise ValueError(f"{self.name}: {field} must have shape ({nj},)")

    # ------------------------------------------------------------------ sizes and names

    @property
    def num_frames(self) -> int:
        return len(self.frame_names)

    @property
    def num_joints(self) -> int:
        return len(self.joint_names)

    def frame_index(self, name: str) -> int:
        """Index of a frame by name; a clear error names the unknown frame."""
        try:
            return self.frame_names.index(name)
        except ValueError:
            raise ValueError(
                f"{self.name}: no frame named {name!r}; frames are {list(self.frame_names)}"
            ) from None

    def joint_index(self, name: str) -> int:
        """Index of an actuated joint in q by name; a clear error names the unknown joint."""
        try:
            return self.joint_names.index(name)
        except ValueError:
            raise ValueError(
                f"{self.name}: no joint named {name!r}; joints are {list(self.joint_names)}"
            ) from None

    def joint_frame(self, joint: int | str) -> int:
        """Index of the frame that joint ``joint`` moves."""
        j = self.joint_index(joint) if isinstance(joint, str) else int(joint)
        return self.frame_joints.index(j)

    def ancestors(self, frame: int | str) -> tuple[int, ...]:
        """Frames from the root to ``frame`` (inclusive)."""
        i = self.frame_index(frame) if isinstance(frame, str) else int(frame)
        chain = []
        while i >= 0:
            chain.append(i)
            i = self.parents[i]
        return tuple(reversed(chain))

    def joints_affecting(self, frame: int | str) -> tuple[int, ...]:
        """Joint indices (into q) on the path from the root to ``frame``."""
        return tuple(self.frame_joints[i] for i in self.ancestors(frame) if self.frame_joints[i] >= 0)

    def zero_configuration(self, dtype=None) -> Float[Array, " J"]:
        """q = 0, clamped into the joint limits."""
        return clamp_to_limits(self, jnp.zeros(self.num_joints, dtype=dtype or self.origins.dtype))

    def configuration_from_dict(self, values: dict[str, float], default: float = 0.0) -> Array:
        """q from a {joint name: value} dict; unknown names raise, missing ones get ``default``."""
        q = np.full(self.num_joints, default, dtype=np.float64)
        for k, v in values.items():
            q[self.joint_index(k)] = v
        return jnp.asarray(q, dtype=self.origins.dtype)

    # ------------------------------------------------------------------ construction

    @classmethod
    def from_urdf(cls, urdf: str, *, dtype=jnp.float64) -> KinematicTree:
        """Build a tree from a URDF file path or URDF XML string (parsed by pytorch-kinematics)."""
        from ._urdf import tree_from_urdf

        return tree_from_urdf(urdf, dtype=dtype)

    @classmethod
    def from_mjcf(cls, mjcf: str, *, dtype=jnp.float64, **kwargs) -> KinematicTree:
        """Build a tree from an MJCF file path or XML string (compiled by MuJoCo; needs the
        ``mjcf`` extra). See :func:`kinematics.tree_from_mjcf` for the options."""
        from ._mjcf import tree_from_mjcf

        return tree_from_mjcf(mjcf, dtype=dtype, **kwargs)


def _check_q(tree: KinematicTree, q: ArrayLike) -> Array:
    q = jnp.asarray(q)
    if q.ndim < 1 or q.shape[-1] != tree.num_joints:
        raise ValueError(
            f"{tree.name}: joint configuration must have shape (..., {tree.num_joints}) for joints "
            f"{list(tree.joint_names)}, got shape {q.shape}"
        )
    if not jnp.issubdtype(q.dtype, jnp.floating):
        q = q.astype(tree.origins.dtype)
    return q


def _frame_depths(parents: Sequence[int]) -> list[int]:
    depth = []
    for p in parents:
        depth.append(0 if p < 0 else depth[p] + 1)
    return depth


def _matmul3(a: Array, b: Array) -> Array:
    """(..., 3, 3, N) @ (..., 3, 3, N) over the matrix axes, as three fused multiply-adds."""
    return a[..., :, 0:1, :] * b[..., 0:1, :, :] + a[..., :, 1:2, :] * b[..., 1:2, :, :] + (
        a[..., :, 2:3, :] * b[..., 2:3, :, :]
    )


def _matvec3(a: Array, v: Array) -> Array:
    """(..., 3, 3, N) @ (..., 3, N)."""
    return a[..., :, 0, :] * v[..., 0:1, :] + a[..., :, 1, :] * v[..., 1:2, :] + a[..., :, 2, :] * v[..., 2:3, :]


def _fk_batch_last(tree: KinematicTree, qf: Array, frames: Sequence[int] | None = None):
    """World poses in batch-last layout, computed level by level down the tree.

    Args:
        qf: joint values with the batch flattened into the last axis, shape (J, N).
        frames: frames whose poses are needed (default all); only their ancestors are computed.

    Returns:
        (sub, R, t): the computed frame indices in topological order, rotations (S, 3, 3, N)
        and translations (S, 3, N) for them.

    All local transforms are formed at once; then each depth level of the tree is one
    broadcasted composition with its parents (who all sit on the previous level). Products are
    written as broadcast-multiply-and-sum so that XLA fuses them into elementwise loops over the
    batch (the last, contiguous axis) instead of emitting many tiny matrix products.
    """
    if frames is None:
        sub = list(range(tree.num_frames))
    else:
        needed: set[int] = set()
        for f in frames:
            needed.update(tree.ancestors(f))
        sub = sorted(needed)
    dtype = jnp.result_type(qf.dtype, tree.origins.dtype)
    n = qf.shape[-1]
    origins = tree.origins.astype(dtype)
    axes = tree.axes.astype(dtype)

    def local(group: list[int]):
        """Local rotation/translation of frames of one joint type; constants keep a trailing
        axis of 1 (broadcast against the batch) so fixed frames cost no per-config work."""
        idx = np.asarray(group)
        ro = origins[idx, :3, :3, None]  # (G, 3, 3, 1)
        to = origins[idx, :3, 3, None]  # (G, 3, 1)
        kind = tree.joint_types[group[0]]
        if kind == "fixed":
            return ro, to
        qg = qf[np.asarray([tree.frame_joints[i] for i in group])].astype(dtype)  # (G, N)
        ax = axes[idx]  # (G, 3)
        if kind == "prismatic":
            return ro, to + _matvec3(ro, ax[:, :, None] * qg[:, None, :])
        c, s = jnp.cos(qg)[:, None, None, :], jnp.sin(qg)[:, None, None, :]
        x, y, z = ax[:, 0], ax[:, 1], ax[:, 2]
        zero = jnp.zeros_like(x)
        kmat = jnp.stack([jnp.stack([zero, -z, y], -1), jnp.stack([z, zero, -x], -1),
                          jnp.stack([-y, x, zero], -1)], -2)  # fmt: skip
        aat = ax[:, :, None] * ax[:, None, :]
        eye = jnp.eye(3, dtype=dtype)
        # Rodrigues: Rm = c I + s [a]x + (1 - c) a a^T, then origin @ Rm
        rm = c * eye[None, :, :, None] + s * kmat[..., None] + (1.0 - c) * aat[..., None]
        return _matmul3(ro, rm), to

    depth = _frame_depths(tree.parents)
    levels: dict[int, list[int]] = {}
    for f in sub:
        levels.setdefault(depth[f], []).append(f)
    out_r, out_t, order = [], [], []
    prev_r = prev_t = None
    prev_index: dict[int, int] = {}
    for d in sorted(levels):
        level_r, level_t, level_order = [], [], []
        for kind in JOINT_TYPES:
            fs = [f for f in levels[d] if tree.joint_types[f] == kind]
            if not fs:
                continue
            rl, tl = local(fs)
            if d == 0:
                r = jnp.broadcast_to(rl, rl.shape[:-1] + (n,))
                t = jnp.broadcast_to(tl, tl.shape[:-1] + (n,))
            else:
                pidx = np.array([prev_index[tree.parents[f]] for f in fs])
                rp, tp = prev_r[pidx], prev_t[pidx]  # type: ignore[index]
                r = _matmul3(rp, rl)
                t = tp + _matvec3(rp, tl)
                r = jnp.broadcast_to(r, r.shape[:-1] + (n,))
                t = jnp.broadcast_to(t, t.shape[:-1] + (n,))
            level_r.append(r)
            level_t.append(t)
            level_order.extend(fs)
        r = jnp.concatenate(level_r, 0) if len(level_r) > 1 else level_r[0]
        t = jnp.concatenate(level_t, 0) if len(level_t) > 1 else level_t[0]
        out_r.append(r)
        out_t.append(t)
        order.extend(level_order)
        prev_r, prev_t = r, t
        prev_index = {f: k for k, f in enumerate(level_order)}
    r_all = jnp.concatenate(out_r, 0)
    t_all = jnp.concatenate(out_t, 0)
    pos_in_sub = {f: k for k, f in enumerate(sub)}
    perm = np.argsort(np.array([pos_in_sub[f] for f in order]))
    return sub, r_all[perm], t_all[perm]


def _to_homogeneous(r: Array, t: Array) -> Array:
    """(S, 3, 3, N), (S, 3, N) -> (N, S, 4, 4)."""
    top = jnp.concatenate([r, t[:, :, None, :]], axis=2)  # (S, 3, 4, N)
    top = jnp.moveaxis(top, -1, 0)  # (N, S, 3, 4)
    bottom = jnp.broadcast_to(jnp.array([0.0, 0.0, 0.0, 1.0], dtype=top.dtype), top.shape[:2] + (1, 4))
    return jnp.concatenate([top, bottom], axis=2)


# Large batches are processed in chunks of this many configurations, so that the intermediate
# arrays of one level stay in cache (measured: 2x faster than one pass at batch 100000).
FK_CHUNK = 256


def _chunked(fn, qf: Array, chunk: int = FK_CHUNK) -> Array:
    """Apply fn: (J, n) -> (n, ...) over the last axis of qf in chunks, via lax.map."""
    n = qf.shape[-1]
    if n <= chunk:
        return fn(qf)
    # prefer a chunk size that divides n: padding and slicing the output costs two extra passes
    # over it (measured 1.5x at batch 100000)
    for c in range(chunk, chunk // 2, -1):
        if n % c == 0:
            chunk = c
            break
    pad = (-n) % chunk
    qp = jnp.pad(qf, ((0, 0), (0, pad)))
    blocks = jnp.moveaxis(qp.reshape(qf.shape[0], -1, chunk), 1, 0)  # (B, J, chunk)
    out = jax.lax.map(fn, blocks)  # (B, chunk, ...)
    out = out.reshape((-1,) + out.shape[2:])
    return out[:n] if pad else out


def _forward_kinematics(tree: KinematicTree, q: Float[ArrayLike, "*batch J"]) -> Float[Array, "*batch L 4 4"]:
    """World (root) poses of all frames as 4x4 homogeneous matrices."""
    q = _check_q(tree, q)
    batch = q.shape[:-1]

    def fk(qf):
        _, r, t = _fk_batch_last(tree, qf)
        return _to_homogeneous(r, t)

    out = _chunked(fk, q.reshape(-1, tree.num_joints).T)
    return out.reshape(*batch, tree.num_frames, 4, 4)


def _frame_list(tree: KinematicTree, frames) -> list[int]:
    return [tree.frame_index(f) if isinstance(f, str) else int(f) for f in frames]


def _frame_poses(
    tree: KinematicTree, q: Float[ArrayLike, "*batch J"], frames: Sequence[int | str]
) -> Float[Array, "*batch K 4 4"]:
    """Poses of selected frames only (computes just their ancestors)."""
    q = _check_q(tree, q)
    idx = _frame_list(tree, frames)
    batch = q.shape[:-1]
    sub, r, t = _fk_batch_last(tree, q.reshape(-1, tree.num_joints).T, idx)
    sel = np.array([sub.index(i) for i in idx])
    return _to_homogeneous(r[sel], t[sel]).reshape(*batch, len(idx), 4, 4)


def _frame_positions(
    tree: KinematicTree, q: Float[ArrayLike, "*batch J"], frames: Sequence[int | str] | None = None
) -> Float[Array, "*batch K 3"]:
    """Origins of the selected frames (all frames by default) in the root frame."""
    q = _check_q(tree, q)
    idx = list(range(tree.num_frames)) if frames is None else _frame_list(tree, frames)
    batch = q.shape[:-1]
    sub, _, t = _fk_batch_last(tree, q.reshape(-1, tree.num_joints).T, idx)
    sel = np.array([sub.index(i) for i in idx])
    return jnp.moveaxis(t[sel], -1, 0).reshape(*batch, len(idx), 3)


def _jacobian(
    tree: KinematicTree,
    q: Float[ArrayLike, "*batch J"],
    frame: int | str,
    point: Float[ArrayLike, "3"] | None = None,
) -> Float[Array, "*batch 6 J"]:
    """Geometric Jacobian of a frame: rows 0-2 linear velocity of the frame origin (or of
    ``point``, given in that frame's coordinates), rows 3-5 angular velocity, both in the root
    frame. Columns of joints that do not move the frame are zero.
    """
    q = _check_q(tree, q)
    f = tree.frame_index(frame) if isinstance(frame, str) else int(frame)
    batch = q.shape[:-1]
    qf = q.reshape(-1, tree.num_joints).T
    chain = tree.ancestors(f)
    sub, r, t = _fk_batch_last(tree, qf, [f])
    at = {fr: k for k, fr in enumerate(sub)}
    rf, pf = r[at[f]], t[at[f]]  # (3, 3, N), (3, N)
    if point is not None:
        pt = jnp.asarray(point, dtype=pf.dtype)
        pf = pf + jnp.sum(rf * pt[None, :, None], axis=1)
    n = qf.shape[-1]
    axes = tree.axes.astype(pf.dtype)
    cols = [jnp.zeros((6, n), dtype=pf.dtype)] * tree.num_joints
    for i in chain:
        j = tree.frame_joints[i]
        if j < 0:
            continue
        z = jnp.sum(r[at[i]] * axes[i][None, :, None], axis=1)  # (3, N) joint axis in world
        if tree.joint_types[i] == "prismatic":
            cols[j] = jnp.concatenate([z, jnp.zeros_like(z)], 0)
        else:
            d = pf - t[at[i]]
            cols[j] = jnp.concatenate([jnp.cross(z, d, axis=0), z], 0)
    jac = jnp.moveaxis(jnp.stack(cols, axis=1), -1, 0)  # (N, 6, J)
    return jac.reshape(*batch, 6, tree.num_joints)


def _clamp_to_limits(tree: KinematicTree, q: Float[ArrayLike, "*batch J"]) -> Float[Array, "*batch J"]:
    """Clip every joint value into [lower, upper]."""
    q = _check_q(tree, q)
    return jnp.clip(q, tree.lower.astype(q.dtype), tree.upper.astype(q.dtype))


def _within_limits(
    tree: KinematicTree, q: Float[ArrayLike, "*batch J"], tol: float = 0.0
) -> Array:
    """Boolean (*batch, J): whether each joint lies within its limits (+- tol)."""
    q = _check_q(tree, q)
    return (q >= tree.lower - tol) & (q <= tree.upper + tol)


# Public entry points are jitted (eager FK of a large tree dispatches hundreds of small ops);
# frame selections are static and are normalised to hashable tuples here.
_fk_jit = jax.jit(_forward_kinematics)
_frame_poses_jit = jax.jit(_frame_poses, static_argnums=2)
_frame_positions_jit = jax.jit(_frame_positions, static_argnums=2)
_jacobian_jit = jax.jit(_jacobian, static_argnums=2)
_clamp_jit = jax.jit(_clamp_to_limits)
_within_jit = jax.jit(_within_limits, static_argnums=2)


def _frames_key(frames):
    return None if frames is None else tuple(frames)


def forward_kinematics(tree: KinematicTree, q: Float[ArrayLike, "*batch J"]) -> Float[Array, "*batch L 4 4"]:
    """World (root) poses of all frames as 4x4 homogeneous matrices, (*batch, L, 4, 4)."""
    return _fk_jit(tree, _check_q(tree, q))


def frame_poses(
    tree: KinematicTree, q: Float[ArrayLike, "*batch J"], frames: Sequence[int | str]
) -> Float[Array, "*batch K 4 4"]:
    """Poses of the selected frames only (computes just their ancestors), (*batch, K, 4, 4)."""
    idx = tuple(_frame_list(tree, frames))
    return _frame_poses_jit(tree, _check_q(tree, q), idx)


def frame_positions(
    tree: KinematicTree, q: Float[ArrayLike, "*batch J"], frames: Sequence[int | str] | None = None
) -> Float[Array, "*batch K 3"]:
    """Origins of the selected frames (all frames by default) in the root frame, (*batch, K, 3)."""
    idx = None if frames is None else tuple(_frame_list(tree, frames))
    return _frame_positions_jit(tree, _check_q(tree, q), idx)


def jacobian(
    tree: KinematicTree,
    q: Float[ArrayLike, "*batch J"],
    frame: int | str,
    point: Float[ArrayLike, "3"] | None = None,
) -> Float[Array, "*batch 6 J"]:
    """Geometric Jacobian of a frame, (*batch, 6, J): rows 0-2 linear velocity of the frame origin
    (or of ``point``, given in that frame's coordinates), rows 3-5 angular velocity, both in the
    root frame. Columns of joints that do not move the frame are zero.
    """
    f = tree.frame_index(frame) if isinstance(frame, str) else int(frame)
    if point is not None:
        point = jnp.asarray(point)
        if point.shape != (3,):
            raise ValueError(f"jacobian: point must have shape (3,), got {point.shape}")
        return _jacobian_point_jit(tree, _check_q(tree, q), f, point)
    return _jacobian_jit(tree, _check_q(tree, q), f)


_jacobian_point_jit = jax.jit(_jacobian, static_argnums=2)


def clamp_to_limits(tree: KinematicTree, q: Float[ArrayLike, "*batch J"]) -> Float[Array, "*batch J"]:
    """Clip every joint value into [lower, upper]."""
    return _clamp_jit(tree, _check_q(tree, q))


def within_limits(tree: KinematicTree, q: Float[ArrayLike, "*batch J"], tol: float = 0.0) -> Array:
    """Boolean (*batch, J): whether each joint lies within its limits (+- tol)."""
    return _within_jit(tree, _check_q(tree, q), float(tol))
