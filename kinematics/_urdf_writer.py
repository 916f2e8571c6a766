"""KinematicTree -> URDF text, and the small tree edits that precede an export.

The URDF is written so that reading it back (with :func:`kinematics.tree_from_urdf`, or with any
URDF tool in float64) gives the same forward kinematics to float64 rounding:

* every number is written with Python's shortest round-trip ``repr`` (17 significant digits at
  most), so ``float(text) == value`` bit for bit;
* each fixed origin ``T`` becomes ``<origin xyz rpy>`` with ``R = Rz(yaw) Ry(pitch) Rx(roll)``
  (URDF's fixed-axis roll-pitch-yaw), extracted by :func:`matrix_to_rpy`, which stays accurate at
  pitch = +-pi/2 (the ARMAR arm has several such frames);
* links are the tree's frames (same names), joints are named by the joint that moves the frame,
  fixed frames by the frame name.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence
from xml.sax.saxutils import quoteattr

import jax.numpy as jnp
import numpy as np

from ._tree import KinematicTree


def _rpy_matrix(roll: float, pitch: float, yaw: float) -> np.ndarray:
    cr, sr, cp, sp, cy, sy = (
        math.cos(roll),
        math.sin(roll),
        math.cos(pitch),
        math.sin(pitch),
        math.cos(yaw),
        math.sin(yaw),
    )
    rz = np.array([[cy, -sy, 0.0], [sy, cy, 0.0], [0.0, 0.0, 1.0]])
    ry = np.array([[cp, 0.0, sp], [0.0, 1.0, 0.0], [-sp, 0.0, cp]])
    rx = np.array([[1.0, 0.0, 0.0], [0.0, cr, -sr], [0.0, sr, cr]])
    return rz @ ry @ rx


def axis_angle_matrix(axis, angle: float) -> np.ndarray:
    """Float64 rotation by ``angle`` (rad) about the unit ``axis`` (Rodrigues), NumPy."""
    a = np.asarray(axis, dtype=np.float64)
    c, s = math.cos(angle), math.sin(angle)
    k = np.array([[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]])
    return c * np.eye(3) + s * k + (1.0 - c) * np.outer(a, a)


def matrix_to_rpy(r, *, check: bool = True) -> tuple[float, float, float]:
    """Roll, pitch, yaw (rad) with ``R = Rz(yaw) Ry(pitch) Rx(roll)`` (URDF ``rpy``), float64.

    pitch = atan2(-R20, hypot(R00, R10)) and yaw = atan2(R10, R00) as usual; roll is then taken
    from ``M = Ry(pitch)^T Rz(yaw)^T R`` (which is Rx(roll)) rather than from R21, R22 alone. Near
    pitch = +-pi/2, where yaw is ill-determined, the roll computed this way absorbs yaw's error,
    so the angles reproduce R to float64 rounding everywhere (yaw = 0 exactly at gimbal lock).

    Args:
        r: a 3x3 rotation matrix (array-like).
        check: raise ValueError unless the angles reproduce ``r`` to 1e-12 (``r`` must then be
            a rotation to that precision).

    Returns:
        (roll, pitch, yaw) as Python floats, pitch in [-pi/2, pi/2], roll and yaw in [-pi, pi].
    """
    r = np.asarray(r, dtype=np.float64)
    if r.shape != (3, 3):
        raise ValueError(f"matrix_to_rpy expects a 3x3 matrix, got shape {r.shape}")
    cp = math.hypot(r[0, 0], r[1, 0])
    pitch = math.atan2(-r[2, 0], cp)
    yaw = math.atan2(r[1, 0], r[0, 0]) if cp > 1e-15 else 0.0  # below: error <= cp
    c, s = math.cos(yaw), math.sin(yaw)
    rz_t = np.array([[c, s, 0.0], [-s, c, 0.0], [0.0, 0.0, 1.0]])
    c, s = math.cos(pitch), math.sin(pitch)
    ry_t = np.array([[c, 0.0, -s], [0.0, 1.0, 0.0], [s, 0.0, c]])
    m = ry_t @ rz_t @ r
    roll = math.atan2(m[2, 1] - m[1, 2], m[1, 1] + m[2, 2])
    if check:
        err = float(np.abs(_rpy_matrix(roll, pitch, yaw) - r).max())
        if not err <= 1e-12:
            raise ValueError(
                f"matrix_to_rpy: the matrix is not a rotation to 1e-12 (roll-pitch-yaw "
                f"reproduces it to {err:.3g}):\n{r}"
            )
    return roll, pitch, yaw


def _num(x: float) -> str:
    x = float(x)
    if x == 0.0:
        return "0"  # also -0.0
    return repr(x)


def _nums(v) -> str:
    return " ".join(_num(x) for x in v)


def tree_to_urdf(
    tree: KinematicTree, *, name: str | None = None, comment: str | None = None
) -> str:
    """Write a kinematic tree as URDF text (kinematics only: links, joints, limits).

    Args:
        tree: the tree. Its root frame must be fixed with an identity origin (URDF's root link
            has no pose or joint).
        name: the ``<robot name>``; defaults to ``tree.name``.
        comment: text put in an XML comment after the declaration (e.g. provenance and licence);
            must not contain ``--``.

    Returns:
        The URDF document. Revolute joints with both limits infinite become ``continuous``;
        ``velocity="0"`` stands for an unknown (infinite) velocity limit, as
        :func:`kinematics.tree_from_urdf` reads it; ``effort`` is always 0.

    Raises:
        ValueError: a root with a pose or joint, a non-rotation origin, a joint axis that is not
            a unit vector, or limits URDF cannot express (one-sided, or an unlimited prismatic
            joint).
    """
    origins = np.asarray(tree.origins, dtype=np.float64)
    axes = np.asarray(tree.axes, dtype=np.float64)
    lower = np.asarray(tree.lower, dtype=np.float64)
    upper = np.asarray(tree.upper, dtype=np.float64)
    vel = np.asarray(tree.velocity_limits, dtype=np.float64)
    if tree.joint_types[0] != "fixed" or np.abs(origins[0] - np.eye(4)).max() > 0:
        raise ValueError(
            f"{tree.name}: root frame {tree.frame_names[0]!r} has a joint or a non-identity "
            "origin; URDF cannot express that (add a fixed parent frame first)"
        )
    if comment is not None and "--" in comment:
        raise ValueError("tree_to_urdf: comment must not contain '--' (XML comment syntax)")

    joint_names_used = set(tree.joint_names)
    lines = ['<?xml version="1.0"?>']
    if comment is not None:
        lines.append("<!--\n" + comment.rstrip() + "\n-->")
    lines.append(f"<robot name={quoteattr(name if name is not None else tree.name)}>")
    for f in tree.frame_names:
        lines.append(f"  <link name={quoteattr(f)}/>")
    for i in range(1, tree.num_frames):
        frame = tree.frame_names[i]
        kind = tree.joint_types[i]
        o = origins[i]
        rot = o[:3, :3]
        dev = float(np.abs(rot @ rot.T - np.eye(3)).max())
        if dev > 1e-9 or np.linalg.det(rot) <= 0:
            raise ValueError(f"{tree.name}: origin of frame {frame!r} is not a rigid transform")
        if np.abs(o[3] - [0.0, 0.0, 0.0, 1.0]).max() > 0:
            raise ValueError(f"{tree.name}: origin of frame {frame!r} has last row {o[3]}")
        rpy = matrix_to_rpy(rot)
        parent = tree.frame_names[tree.parents[i]]
        if kind == "fixed":
            jname = frame
            k = 1
            while jname in joint_names_used:
                jname = f"{frame}_fixed" + ("" if k == 1 else f"_{k}")
                k += 1
            joint_names_used.add(jname)
            urdf_type = "fixed"
        else:
            j = tree.frame_joints[i]
            jname = tree.joint_names[j]
            lo, hi = float(lower[j]), float(upper[j])
            if kind == "revolute" and math.isinf(lo) and math.isinf(hi) and lo < 0 < hi:
                urdf_type = "continuous"
            elif math.isfinite(lo) and math.isfinite(hi):
                urdf_type = kind
            else:
                raise ValueError(
                    f"{tree.name}: joint {jname!r} has limits [{lo}, {hi}], which URDF cannot "
                    "express"
                )
            a = axes[i]
            if abs(float(np.linalg.norm(a)) - 1.0) > 1e-12:
                raise ValueError(
                    f"{tree.name}: joint {jname!r} axis {a.tolist()} is not a unit vector"
                )
        parts = [
            f'  <joint name={quoteattr(jname)} type="{urdf_type}">',
            f"<parent link={quoteattr(parent)}/>",
            f"<child link={quoteattr(frame)}/>",
            f'<origin xyz="{_nums(o[:3, 3])}" rpy="{_nums(rpy)}"/>',
        ]
        if kind != "fixed":
            v = float(vel[tree.frame_joints[i]])
            v_text = "0" if math.isinf(v) else _num(v)
            parts.append(f'<axis xyz="{_nums(axes[i])}"/>')
            if urdf_type == "continuous":
                parts.append(f'<limit effort="0" velocity="{v_text}"/>')
            else:
                parts.append(
                    f'<limit lower="{_num(lo)}" upper="{_num(hi)}" effort="0" velocity="{v_text}"/>'
                )
        parts.append("</joint>")
        lines.append("".join(parts))
    lines.append("</robot>")
    return "\n".join(lines) + "\n"


# --------------------------------------------------------------------------- tree edits


def _rebuild(
    tree: KinematicTree,
    keep: Sequence[int],
    origins: np.ndarray,
    types: list[str],
    joint_of: list[int],
) -> KinematicTree:
    """A new tree from the frames ``keep`` (indices, topological), with edited origins/types.

    ``joint_of[i]`` is the old joint index of frame i (or -1); joints keep their relative order.
    """
    new_index = {old: new for new, old in enumerate(keep)}
    old_joints = sorted({joint_of[i] for i in keep if joint_of[i] >= 0})
    new_joint = {old: new for new, old in enumerate(old_joints)}
    dtype = tree.origins.dtype
    lower = np.asarray(tree.lower, dtype=np.float64)[old_joints]
    upper = np.asarray(tree.upper, dtype=np.float64)[old_joints]
    vel = np.asarray(tree.velocity_limits, dtype=np.float64)[old_joints]
    return KinematicTree(
        origins=jnp.asarray(origins[list(keep)], dtype=dtype),
        axes=jnp.asarray(np.asarray(tree.axes, dtype=np.float64)[list(keep)], dtype=dtype),
        lower=jnp.asarray(lower, dtype=dtype),
        upper=jnp.asarray(upper, dtype=dtype),
        velocity_limits=jnp.asarray(vel, dtype=dtype),
        frame_names=tuple(tree.frame_names[i] for i in keep),
        parents=tuple(new_index.get(tree.parents[i], -1) for i in keep),
        joint_types=tuple(types[i] for i in keep),
        frame_joints=tuple(new_joint[joint_of[i]] if joint_of[i] >= 0 else -1 for i in keep),
        joint_names=tuple(tree.joint_names[j] for j in old_joints),
        name=tree.name,
    )


def fix_joints(tree: KinematicTree, joints: Mapping[str, float] | Iterable[str]) -> KinematicTree:
    """Turn joints into fixed frames, frozen at given values (0 for a plain list of names).

    The frozen motion is folded into the frame's origin (``origin @ motion(value)``), so every
    frame keeps its pose; the remaining joints keep their order.

    Args:
        tree: the tree.
        joints: joint names, or {joint name: value (rad or m)}.

    Raises:
        ValueError: an unknown joint name or a value outside the joint's limits.
    """
    values = dict(joints) if isinstance(joints, Mapping) else {n: 0.0 for n in joints}
    origins = np.asarray(tree.origins, dtype=np.float64).copy()
    axes = np.asarray(tree.axes, dtype=np.float64)
    types = list(tree.joint_types)
    joint_of = list(tree.frame_joints)
    lower, upper = np.asarray(tree.lower), np.asarray(tree.upper)
    for jname, v in values.items():
        j = tree.joint_index(jname)
        v = float(v)
        if not lower[j] <= v <= upper[j]:
            raise ValueError(
                f"{tree.name}: cannot fix joint {jname!r} at {v}, outside its limits "
                f"[{lower[j]}, {upper[j]}]"
            )
        i = tree.joint_frame(j)
        m = np.eye(4)
        if types[i] == "revolute":
            m[:3, :3] = axis_angle_matrix(axes[i], v)
        else:
            m[:3, 3] = axes[i] * v
        origins[i] = origins[i] @ m
        types[i] = "fixed"
        joint_of[i] = -1
    return _rebuild(tree, range(tree.num_frames), origins, types, joint_of)


def remove_frames(tree: KinematicTree, frames: Iterable[str]) -> KinematicTree:
    """Remove frames together with all their descendants (and the joints that move them).

    Raises:
        ValueError: an unknown frame name, or the root.
    """
    drop = set()
    for f in frames:
        i = tree.frame_index(f)
        if i == 0:
            raise ValueError(f"{tree.name}: cannot remove the root frame {f!r}")
        drop.add(i)
    for i in range(tree.num_frames):  # topological order: parents are decided first
        if tree.parents[i] in drop:
            drop.add(i)
    keep = [i for i in range(tree.num_frames) if i not in drop]
    return _rebuild(
        tree,
        keep,
        np.asarray(tree.origins, dtype=np.float64),
        list(tree.joint_types),
        list(tree.frame_joints),
    )


def rename_frames(tree: KinematicTree, mapping: Mapping[str, str]) -> KinematicTree:
    """Rename frames (and the joints of the same name) by ``mapping``; others keep their names.

    Raises:
        ValueError: an unknown frame name, or names that are no longer unique.
    """
    for old in mapping:
        tree.frame_index(old)
    frames = tuple(mapping.get(f, f) for f in tree.frame_names)
    joints = tuple(mapping.get(j, j) for j in tree.joint_names)
    return KinematicTree(
        origins=tree.origins,
        axes=tree.axes,
        lower=tree.lower,
        upper=tree.upper,
        velocity_limits=tree.velocity_limits,
        frame_names=frames,
        parents=tree.parents,
        joint_types=tree.joint_types,
        frame_joints=tree.frame_joints,
        joint_names=joints,
        name=tree.name,
    )


def add_fixed_frame(tree: KinematicTree, name: str, parent: str, origin) -> KinematicTree:
    """Append a fixed frame ``name`` under ``parent`` at the 4x4 ``origin`` (parent coordinates).

    Raises:
        ValueError: an unknown parent, a taken name, or an origin that is not a 4x4 rigid transform.
    """
    p = tree.frame_index(parent)
    if name in tree.frame_names:
        raise ValueError(f"{tree.name}: a frame named {name!r} exists already")
    o = np.asarray(origin, dtype=np.float64)
    if o.shape != (4, 4):
        raise ValueError(f"add_fixed_frame: origin must be 4x4, got shape {o.shape}")
    r = o[:3, :3]
    if (
        np.abs(r @ r.T - np.eye(3)).max() > 1e-12
        or np.linalg.det(r) <= 0
        or np.abs(o[3] - [0.0, 0.0, 0.0, 1.0]).max() > 0
    ):
        raise ValueError(f"add_fixed_frame: origin of {name!r} is not a rigid transform")
    dtype = tree.origins.dtype
    return KinematicTree(
        origins=jnp.concatenate([tree.origins, jnp.asarray(o[None], dtype=dtype)]),
        axes=jnp.concatenate([tree.axes, jnp.asarray([[0.0, 0.0, 1.0]], dtype=dtype)]),
        lower=tree.lower,
        upper=tree.upper,
        velocity_limits=tree.velocity_limits,
        frame_names=(*tree.frame_names, name),
        parents=(*tree.parents, p),
        joint_types=(*tree.joint_types, "fixed"),
        frame_joints=(*tree.frame_joints, -1),
        joint_names=tree.joint_names,
        name=tree.name,
    )


def subtree(tree: KinematicTree, root: str) -> KinematicTree:
    """The frames at and below ``root``, with ``root`` as the new root (at the identity).

    Poses in the result are relative to ``root``.

    Raises:
        ValueError: an unknown frame, or a ``root`` moved by a joint.
    """
    r = tree.frame_index(root)
    if tree.joint_types[r] != "fixed":
        raise ValueError(
            f"{tree.name}: frame {root!r} is moved by a joint; fix it before taking its subtree"
        )
    keep = {r}
    for i in range(r + 1, tree.num_frames):
        if tree.parents[i] in keep:
            keep.add(i)
    order = sorted(keep)
    origins = np.asarray(tree.origins, dtype=np.float64).copy()
    origins[r] = np.eye(4)
    new = _rebuild(tree, order, origins, list(tree.joint_types), list(tree.frame_joints))
    return new
