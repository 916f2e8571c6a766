"""MJCF (MuJoCo XML) -> KinematicTree, compiled once by MuJoCo and converted exactly in float64.

MuJoCo's own compiler resolves everything that makes MJCF hard to read by hand: ``<default>``
classes and ``childclass``, ``<include>``, ``angle="degree"`` (the MJCF default), ``eulerseq``,
the orientation alternatives (``quat``, ``euler``, ``axisangle``, ``xyaxes``, ``zaxis``),
``autolimits`` and joint ``ref``. We read the compiled ``MjModel`` (float64 arrays) and build
the tree ourselves.

Why not ``pytorch_kinematics.build_chain_from_mjcf``: it looks joint types up in a dict keyed by
``mujoco.mjtJoint`` members, and from mujoco 3.12 on (4.x included) those members no longer hash
like the ``int32`` values of ``MjModel.jnt_type``, so every model with a joint fails with
``KeyError: np.int32(3)`` (measured: works with mujoco 3.3.7-3.11.0, fails with 3.12.0, 3.13.0,
3.17.0, 4.0.1). It also converts offsets through float32 and allows one joint per body only.
Comparing ``int(mujoco.mjtJoint.mjJNT_HINGE)`` with the compiled ``jnt_type`` works in every
version.

MuJoCo's forward kinematics (``mj_kinematics``) of a body with joints ``j = 1..k`` is

    T_world_body = T_world_parent @ B @ prod_j M_j,
    M_j = Tr(p_j) Rot(a_j, q_j - qpos0_j) Tr(-p_j)   (hinge, anchor p_j, axis a_j, body frame)
    M_j = Tr(a_j (q_j - qpos0_j))                     (slide)

with ``B`` the body's ``pos``/``quat``. Since ``Rot(a, q - r) = Rot(a, -r) Rot(a, q)`` (and the same
for translations), each joint becomes one KinematicTree frame ``origin @ motion(q)``; a hinge
whose anchor is off the body origin leaves ``Tr(-p)`` as an extra fixed frame.
"""

from __future__ import annotations

import math
import os
import pathlib
from typing import Literal

import jax.numpy as jnp
import numpy as np

from ._tree import KinematicTree


_INSTALL_HINT = "pip install 'jaxmocap[mjcf]'"


def _import_mujoco():
    try:
        import mujoco
    except ImportError as e:
        raise ImportError(
            f"loading MJCF needs the optional dependency 'mujoco' ({e}); install it with "
            f"`{_INSTALL_HINT}` (or `pip install mujoco`)"
        ) from None
    return mujoco


def _quat_to_matrix(q) -> np.ndarray:
    """Unit quaternion (w, x, y, z) -> 3x3 rotation matrix, float64."""
    w, x, y, z = (float(v) for v in q)
    n = math.sqrt(w * w + x * x + y * y + z * z)
    w, x, y, z = w / n, x / n, y / n, z / n
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


def _axis_angle_matrix(axis: np.ndarray, angle: float) -> np.ndarray:
    """Rodrigues rotation about a unit axis, float64."""
    x, y, z = (float(v) for v in axis)
    k = np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])
    return np.eye(3) + math.sin(angle) * k + (1.0 - math.cos(angle)) * (k @ k)


def _pose(pos, quat=None) -> np.ndarray:
    t = np.eye(4)
    if quat is not None:
        t[:3, :3] = _quat_to_matrix(quat)
    t[:3, 3] = np.asarray(pos, dtype=np.float64)
    return t


def _translation(v) -> np.ndarray:
    return _pose(v)


def _compile(mujoco, path_or_xml: str | os.PathLike):
    text = str(path_or_xml)
    if isinstance(path_or_xml, os.PathLike) or not text.lstrip().startswith("<"):
        path = pathlib.Path(text)
        if not text.strip():
            raise ValueError("MJCF is empty (got an empty string, expected a file path or XML)")
        if not path.is_file():
            raise FileNotFoundError(f"MJCF file not found: {path}")
        where = str(path)
        loader = lambda: mujoco.MjModel.from_xml_path(str(path))
    else:
        where = "<MJCF string>"
        loader = lambda: mujoco.MjModel.from_xml_string(text)
    try:
        model = loader()
    except Exception as e:  # mujoco raises ValueError for XML and compile errors, keep any
        msg = str(e).strip().replace("\n", " ")
        raise ValueError(
            f"{where}: MuJoCo could not load the MJCF: {type(e).__name__}: {msg}"
        ) from None
    return model, where


def tree_from_mjcf(
    path_or_xml: str | os.PathLike,
    *,
    dtype=jnp.float64,
    sites: bool = True,
    free_joint: Literal["error", "fixed"] = "error",
) -> KinematicTree:
    """Compile an MJCF model (file path or XML string) with MuJoCo into a :class:`KinematicTree`.

    Frames: the world body is frame 0 (named as MuJoCo names it, ``"world"``); every body is one
    frame named by the body, whose world pose equals MuJoCo's ``xpos``/``xmat`` for the same
    ``qpos``. A body with several joints, or a hinge whose ``pos`` is off the body origin, gets
    extra frames named ``"<body>/<joint>"`` before the body frame. Sites (``sites=True``) become
    fixed frames named by the site (pose = MuJoCo's ``site_xpos``/``site_xmat``). Frames are
    ordered depth-first: a body, its sites, then its child bodies in file order. Unnamed
    bodies, joints and sites are called ``body<id>``, ``joint<id>``, ``site<id>``.

    Joints: hinge -> revolute, slide -> prismatic, in MuJoCo's joint order, so ``q`` is MuJoCo's
    ``qpos`` (joint ``ref`` is honoured: ``q = qpos``, not ``qpos - ref``). Limits come from the
    compiled ``jnt_range`` in rad or m (so ``angle="degree"`` is converted) where the joint is
    limited, +-inf otherwise; velocity limits are +inf (MJCF has none).

    Args:
        path_or_xml: path of an ``.xml`` file (relative ``<include>``/asset paths resolve from
            it) or the XML text itself (starting with ``<``).
        dtype: floating dtype of the tree's arrays (float64 needs ``jax_enable_x64``).
        sites: whether to add a fixed frame per ``<site>``.
        free_joint: ``"error"`` rejects free joints; ``"fixed"`` drops them, freezing their body
            at its default pose (``qpos0``: the body's ``pos``/``quat``), for a fixed base.

    Returns:
        The kinematic tree, with ``name`` the MJCF ``model`` attribute (or ``"robot"``).

    Raises:
        ImportError: if the optional dependency ``mujoco`` is missing.
        FileNotFoundError: if the path does not exist.
        ValueError: if MuJoCo cannot parse or compile the model, or a joint is a ball (or a
            free joint with ``free_joint="error"``), naming the joint and its body.
    """
    if free_joint not in ("error", "fixed"):
        raise ValueError(f"free_joint must be 'error' or 'fixed', got {free_joint!r}")
    mujoco = _import_mujoco()
    m, where = _compile(mujoco, path_or_xml)

    hinge, slide = int(mujoco.mjtJoint.mjJNT_HINGE), int(mujoco.mjtJoint.mjJNT_SLIDE)
    ball, free = int(mujoco.mjtJoint.mjJNT_BALL), int(mujoco.mjtJoint.mjJNT_FREE)

    def name_of(obj, i: int, prefix: str) -> str:
        return mujoco.mj_id2name(m, obj, i) or f"{prefix}{i}"

    body_names = [name_of(mujoco.mjtObj.mjOBJ_BODY, b, "body") for b in range(m.nbody)]
    joint_names_all = [name_of(mujoco.mjtObj.mjOBJ_JOINT, j, "joint") for j in range(m.njnt)]
    site_names = [name_of(mujoco.mjtObj.mjOBJ_SITE, s, "site") for s in range(m.nsite)]
    body_parent = [int(p) for p in m.body_parentid]
    children: dict[int, list[int]] = {b: [] for b in range(m.nbody)}
    for b in range(1, m.nbody):
        children[body_parent[b]].append(b)
    body_sites: dict[int, list[int]] = {b: [] for b in range(m.nbody)}
    for s in range(m.nsite):
        body_sites[int(m.site_bodyid[s])].append(s)

    frame_names, parents, types, frame_joints = [], [], [], []
    origins, axes = [], []
    joint_names, lower, upper = [], [], []
    z_axis = np.array([0.0, 0.0, 1.0])

    def add_frame(name, parent, origin, kind="fixed", axis=z_axis, joint=None):
        frame_names.append(name)
        parents.append(parent)
        origins.append(origin)
        types.append(kind)
        axes.append(axis)
        if joint is None:
            frame_joints.append(-1)
        else:
            frame_joints.append(len(joint_names))
            joint_names.append(joint_names_all[joint])
            if bool(m.jnt_limited[joint]):
                lo, hi = (float(v) for v in m.jnt_range[joint])
                if lo > hi:
                    raise ValueError(
                        f"{where}: joint {joint_names_all[joint]!r} has range lower {lo} > "
                        f"upper {hi}"
                    )
            else:
                lo, hi = -np.inf, np.inf
            lower.append(lo)
            upper.append(hi)
        return len(frame_names) - 1

    def add_body(b: int, parent_frame: int):
        bname = body_names[b]
        pending = np.eye(4) if b == 0 else _pose(m.body_pos[b], m.body_quat[b])
        steps = []  # (origin, kind, axis, joint)
        adr, num = int(m.body_jntadr[b]), int(m.body_jntnum[b])
        for j in range(adr, adr + num):
            jtype, jname = int(m.jnt_type[j]), joint_names_all[j]
            if jtype == free and free_joint == "fixed":
                continue
            if jtype in (ball, free):
                kind = "ball" if jtype == ball else "free"
                hint = " (or pass free_joint='fixed' for a fixed base)" if jtype == free else ""
                raise ValueError(
                    f"{where}: joint {jname!r} in body {bname!r} is a {kind} joint; only hinge and "
                    f"slide joints map to a KinematicTree{hint}"
                )
            if jtype not in (hinge, slide):
                raise ValueError(
                    f"{where}: joint {jname!r} in body {bname!r} has unknown type {jtype}"
                )
            axis = np.asarray(m.jnt_axis[j], dtype=np.float64)
            norm = float(np.linalg.norm(axis))
            if not norm > 0:
                raise ValueError(f"{where}: joint {jname!r} in body {bname!r} has a zero axis")
            axis = axis / norm
            ref = float(m.qpos0[int(m.jnt_qposadr[j])])
            if jtype == hinge:
                anchor = np.asarray(m.jnt_pos[j], dtype=np.float64)
                shift = _translation(anchor)
                shift[:3, :3] = _axis_angle_matrix(axis, -ref)
                steps.append((pending @ shift, "revolute", axis, j))
                pending = _translation(-anchor)
            else:
                steps.append((pending @ _translation(-ref * axis), "prismatic", axis, j))
                pending = np.eye(4)
        frame = parent_frame
        tail = not np.array_equal(pending, np.eye(4)) or not steps
        for k, (origin, kind, axis, j) in enumerate(steps):
            last = k == len(steps) - 1 and not tail
            name = bname if last else f"{bname}/{joint_names_all[j]}"
            frame = add_frame(name, frame, origin, kind, axis, j)
        if tail:
            frame = add_frame(bname, frame, pending)
        if sites:
            for s in body_sites[b]:
                add_frame(site_names[s], frame, _pose(m.site_pos[s], m.site_quat[s]))
        for c in children[b]:
            add_body(c, frame)

    add_body(0, -1)

    names = bytes(m.names)
    model_name = names[: names.index(b"\0")].decode("utf-8", errors="replace") if names else ""
    nj = len(joint_names)
    return KinematicTree(
        origins=jnp.asarray(np.stack(origins), dtype=dtype),
        axes=jnp.asarray(np.stack(axes), dtype=dtype),
        lower=jnp.asarray(np.array(lower, dtype=np.float64), dtype=dtype),
        upper=jnp.asarray(np.array(upper, dtype=np.float64), dtype=dtype),
        velocity_limits=jnp.full((nj,), jnp.inf, dtype=dtype),
        frame_names=tuple(frame_names),
        parents=tuple(parents),
        joint_types=tuple(types),
        frame_joints=tuple(frame_joints),
        joint_names=tuple(joint_names),
        name=model_name or "robot",
    )
