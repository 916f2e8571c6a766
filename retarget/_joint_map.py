"""Robot joint maps: which robot joint plays which MMM joint (paper B, Sec. IV-V), as data files.

A joint map is a small JSON file (``retarget/joint_maps/<name>.json``; ARMAR-IIIb ships) that says
how an MMM configuration becomes the robot's reference configuration (the sigma-hat of paper B,
Eq. 2), and which frames make up each arm::

    {
      "name": "armar3b",
      "robot": "ARMAR-IIIb",
      "model": "armar3b",                  # the shipped model, or "urdf": "path/to/robot.urdf"
      "mmm_to_robot_axes": [[1,0,0],[0,1,0],[0,0,1]],
      "joints": [                          # one robot joint plays one MMM joint
        {"robot": "Elbow_L", "mmm": "LEx_joint", "sign": 1, "offset": -1.5707963267948966}
      ],
      "rotations": [                       # three robot joints play an MMM ball joint together
        {"robot": ["Shoulder_1_L", "Shoulder_2_L", "Upperarm_L"], "offset": [0, 0.2618, 0],
         "mmm": ["LSx_joint", "LSz_joint", "LSy_joint"],
         "mmm_parent": "collarSegment_joint", "mmm_child": "LSy_joint"}
      ],
      "fixed": {"Cameras": 0.0},           # held at a value (every unlisted joint: 0, clamped)
      "arms": {
        "left": {"joints": ["Shoulder_1_L", ...], "shoulder": "Shoulder_1_L", "elbow": "Elbow_L",
                 "wrist": "Wrist_1_L", "tcp": "TCP_L", "mmm_shoulder": "LSx_joint",
                 "mmm_elbow": "LEx_joint", "mmm_wrist": "LWx_joint", "mmm_tcp": "Hand_L_TCP",
                 "mmm_body": "collarSegment_joint", "target": "Hand_L_TCP"}
      }
    }

* A **linear** entry sets ``q_robot = sign * q_mmm + offset`` (the one-to-one mapping).
* A **rotation** entry re-expresses the rotation of the MMM segment ``mmm_child`` relative to
  ``mmm_parent`` (and to the MMM zero pose) on the robot joints' own axes (Davenport angles,
  :func:`retarget._decompose.group_angles`): ``offset`` is the robot pose of those joints that
  matches the MMM zero pose, and the robot joints' axes there must be perpendicular in sequence.
  This is the conversion between Euler conventions that paper B's Sec. IV asks of a converter:
  the MMM shoulder is x-z-y, ARMAR-IIIb's is x-y-z about other axes, and a sign/offset map of
  the three angles would be right only near zero. Joints between parent and child that a motion
  lacks (the MMM clavicles) count as 0, those it has are composed in.
* ``mmm_to_robot_axes`` rotates MMM model axes (+x right, +y forward, +z up) into the robot's base
  axes (identity for ARMAR-IIIb's platform; a robot with x forward, y left needs
  ``[[0,1,0],[-1,0,0],[0,0,1]]``).
* ``arms`` name, per arm, the robot joints optimised by the MMM -> robot solve (in kinematic order
  from the shoulder), the robot frames that measure the arm length (shoulder, elbow, wrist, TCP),
  and the MMM frames that give the human shoulder, hand TCP and the body frame in which the
  designated TCP target is expressed; ``target`` is the name of the motion's designated TCP target
  (:attr:`retarget.MMMMotion.tcp_targets`) used when the motion has one.

Names are checked against the robot and the MMM model (:func:`robot_model`): a joint or frame that
does not exist raises a ValueError that names the file, the entry and the close matches.
"""

from __future__ import annotations

import difflib
import json
import math
import os
import pathlib
from collections.abc import Mapping, Sequence
from importlib import resources
from typing import Any, NamedTuple

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

from kinematics import (
    KinematicTree,
    armar3b,
    fix_joints,
    forward_kinematics,
    frame_poses,
    mmm_model,
    subtree,
    tree_from_urdf,
)

from ._chain import SerialChain
from ._decompose import _split3, check_group_axes, pad_group


_TOP_KEYS = {"name", "robot", "description", "model", "urdf", "mmm_to_robot_axes", "joints",
             "rotations", "fixed", "arms", "notes"}  # fmt: skip
_LINEAR_KEYS = {"robot", "mmm", "sign", "offset", "note"}
_ROTATION_KEYS = {"robot", "mmm", "offset", "mmm_parent", "mmm_child", "note"}
_ARM_KEYS = {"joints", "shoulder", "elbow", "wrist", "tcp", "mmm_shoulder", "mmm_elbow", "mmm_wrist",
             "mmm_tcp", "mmm_body", "target", "note"}  # fmt: skip
BUILTIN_MODELS = ("armar3b",)
"""Robot models a joint map can name with ``"model"`` (shipped with ``kinematics``)."""


class LinearEntry(NamedTuple):
    """``q_robot[robot] = sign * q_mmm[mmm] + offset``."""

    robot: str
    mmm: str
    sign: float
    offset: float


class RotationEntry(NamedTuple):
    """Robot joints that together play the rotation of an MMM segment (see the module doc)."""

    robot: tuple[str, ...]
    mmm: tuple[str, ...]
    offset: tuple[float, ...]
    mmm_parent: str
    mmm_child: str


class ArmEntry(NamedTuple):
    """One arm: optimised robot joints, length frames and the MMM frames of the TCP target."""

    name: str
    joints: tuple[str, ...]
    shoulder: str
    elbow: str
    wrist: str
    tcp: str
    mmm_shoulder: str
    mmm_elbow: str
    mmm_wrist: str
    mmm_tcp: str
    mmm_body: str
    target: str


class JointMap(NamedTuple):
    """A parsed joint map file (:func:`load_joint_map`)."""

    name: str
    robot: str
    model: str | None
    urdf: str | None
    mmm_to_robot_axes: tuple[tuple[float, float, float], ...]
    """Rotation (rows) from MMM model axes to the robot base axes."""
    linear: tuple[LinearEntry, ...]
    rotations: tuple[RotationEntry, ...]
    fixed: Mapping[str, float]
    arms: tuple[ArmEntry, ...]
    description: str = ""
    source: str = ""


# ----------------------------------------------------------------------------- loading


def _joint_map_dir():
    return resources.files("retarget").joinpath("joint_maps")


def list_joint_maps() -> tuple[str, ...]:
    """Names of the shipped joint maps."""
    return tuple(sorted(p.name[:-5] for p in _joint_map_dir().iterdir() if p.name.endswith(".json")))


def _number(value: Any, where: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise ValueError(f"{where} must be a finite number, got {value!r}")
    return float(value)


def _name(value: Any, where: str) -> str:
    if not isinstance(value, str) or not value:
        raise ValueError(f"{where} must be a non-empty string, got {value!r}")
    return value


def _names(value: Any, where: str) -> tuple[str, ...]:
    if not isinstance(value, (list, tuple)) or not value:
        raise ValueError(f"{where} must be a non-empty list of names, got {value!r}")
    return tuple(_name(v, f"{where}[{k}]") for k, v in enumerate(value))


def _unknown_keys(d: Mapping, allowed: set[str], where: str) -> None:
    extra = sorted(set(d) - allowed)
    if extra:
        raise ValueError(f"{where}: unknown key(s) {extra}; allowed: {sorted(allowed)}")


def joint_map_from_dict(d: Mapping[str, Any], *, source: str = "<dict>") -> JointMap:
    """Parse a joint map from its JSON object (see the module docstring for the fields).

    Raises:
        ValueError: a missing or malformed field, named with ``source``.
    """
    if not isinstance(d, Mapping):
        raise ValueError(f"{source}: a joint map must be a JSON object")
    _unknown_keys(d, _TOP_KEYS, source)
    for key in ("name", "arms"):
        if key not in d:
            raise ValueError(f"{source}: missing field {key!r}")
    if ("model" in d) == ("urdf" in d):
        raise ValueError(f"{source}: give exactly one of 'model' (one of {BUILTIN_MODELS}) or 'urdf'")
    model = d.get("model")
    if model is not None and model not in BUILTIN_MODELS:
        raise ValueError(f"{source}: unknown model {model!r}; shipped models: {BUILTIN_MODELS}")
    urdf = d.get("urdf")
    if urdf is not None:
        urdf = _name(urdf, f"{source}: urdf")
        if not os.path.isabs(urdf) and source not in ("<dict>", ""):
            urdf = str(pathlib.Path(source).parent / urdf)
    axes_raw = d.get("mmm_to_robot_axes", np.eye(3).tolist())
    ok = isinstance(axes_raw, (list, tuple)) and len(axes_raw) == 3 and all(
        isinstance(row, (list, tuple)) and len(row) == 3 and all(
            isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) for v in row)
        for row in axes_raw)  # fmt: skip
    if not ok:
        raise ValueError(f"{source}: mmm_to_robot_axes must be a 3x3 list of finite numbers, got {axes_raw!r}")
    axes = np.asarray(axes_raw, dtype=np.float64)
    if axes.shape != (3, 3) or not np.allclose(axes @ axes.T, np.eye(3), atol=1e-9) \
            or np.linalg.det(axes) < 0:  # fmt: skip
        raise ValueError(f"{source}: mmm_to_robot_axes must be a 3x3 rotation matrix, got {axes.tolist()}")
    for key in ("joints", "rotations"):
        if not isinstance(d.get(key, []), (list, tuple)):
            raise ValueError(f"{source}: {key} must be a list of objects, got {d[key]!r}")
    linear = []
    for k, e in enumerate(d.get("joints", [])):
        where = f"{source}: joints[{k}]"
        if not isinstance(e, Mapping):
            raise ValueError(f"{where} must be an object")
        _unknown_keys(e, _LINEAR_KEYS, where)
        sign = _number(e.get("sign", 1), f"{where}.sign")
        if sign not in (1.0, -1.0):
            raise ValueError(f"{where}.sign must be 1 or -1, got {sign}")
        linear.append(LinearEntry(_name(e.get("robot"), f"{where}.robot"),
                                  _name(e.get("mmm"), f"{where}.mmm"), sign,
                                  _number(e.get("offset", 0.0), f"{where}.offset")))  # fmt: skip
    rotations = []
    for k, e in enumerate(d.get("rotations", [])):
        where = f"{source}: rotations[{k}]"
        if not isinstance(e, Mapping):
            raise ValueError(f"{where} must be an object")
        _unknown_keys(e, _ROTATION_KEYS, where)
        robot = _names(e.get("robot"), f"{where}.robot")
        if len(robot) not in (2, 3):
            raise ValueError(f"{where}.robot must name 2 or 3 joints, got {len(robot)}")
        offset = e.get("offset", [0.0] * len(robot))
        if not isinstance(offset, (list, tuple)) or len(offset) != len(robot):
            raise ValueError(f"{where}.offset must be a list of {len(robot)} numbers")
        rotations.append(RotationEntry(
            robot, _names(e.get("mmm"), f"{where}.mmm"),
            tuple(_number(v, f"{where}.offset[{i}]") for i, v in enumerate(offset)),
            _name(e.get("mmm_parent"), f"{where}.mmm_parent"),
            _name(e.get("mmm_child"), f"{where}.mmm_child")))  # fmt: skip
    fixed_raw = d.get("fixed", {})
    if not isinstance(fixed_raw, Mapping):
        raise ValueError(f"{source}: fixed must be an object of joint name -> value")
    fixed = {_name(k, f"{source}: fixed key"): _number(v, f"{source}: fixed[{k!r}]")
             for k, v in fixed_raw.items()}  # fmt: skip
    arms_raw = d["arms"]
    if not isinstance(arms_raw, Mapping) or not arms_raw:
        raise ValueError(f"{source}: arms must be a non-empty object of arm name -> arm")
    arms = []
    for arm_name, a in arms_raw.items():
        where = f"{source}: arms[{arm_name!r}]"
        if not isinstance(a, Mapping):
            raise ValueError(f"{where} must be an object")
        _unknown_keys(a, _ARM_KEYS, where)
        missing = sorted((_ARM_KEYS - {"note", "target"}) - set(a))
        if missing:
            raise ValueError(f"{where}: missing field(s) {missing}")
        fields = {k: _name(a[k], f"{where}.{k}") for k in _ARM_KEYS - {"note", "joints", "target"}}
        arms.append(ArmEntry(name=arm_name, joints=_names(a["joints"], f"{where}.joints"),
                             target=_name(a.get("target", a["mmm_tcp"]), f"{where}.target"),
                             **fields))  # fmt: skip
    # every robot joint is set by at most one entry
    owners: dict[str, str] = {}
    for what, joints in [(f"joints[{k}]", (e.robot,)) for k, e in enumerate(linear)] + \
            [(f"rotations[{k}]", e.robot) for k, e in enumerate(rotations)] + \
            [(f"fixed[{j!r}]", (j,)) for j in fixed]:  # fmt: skip
        for j in joints:
            if j in owners:
                raise ValueError(f"{source}: robot joint {j!r} is set by both {owners[j]} and {what}")
            owners[j] = what
    return JointMap(
        name=_name(d["name"], f"{source}: name"), robot=str(d.get("robot", d["name"])), model=model,
        urdf=urdf, mmm_to_robot_axes=tuple(tuple(float(v) for v in row) for row in axes), linear=tuple(linear),
        rotations=tuple(rotations),
        fixed=fixed, arms=tuple(arms), description=str(d.get("description", "")), source=source,
    )  # fmt: skip


def load_joint_map(name_or_path: str | os.PathLike) -> JointMap:
    """Load a joint map by shipped name (``"armar3b"``) or from a JSON file.

    Raises:
        FileNotFoundError: neither a shipped name nor an existing file.
        ValueError: the file is not valid JSON or not a valid joint map (named in the message).
    """
    text = str(name_or_path)
    if text in list_joint_maps():
        path = pathlib.Path(str(_joint_map_dir().joinpath(f"{text}.json")))
    else:
        path = pathlib.Path(text)
        if not path.is_file():
            raise FileNotFoundError(
                f"joint map {text!r} is neither a shipped joint map {list_joint_maps()} nor a file"
            )
    try:
        d = json.loads(path.read_text(encoding="utf-8"))
    except json.JSONDecodeError as err:
        raise ValueError(f"{path}: not valid JSON ({err})") from None
    except UnicodeDecodeError as err:
        raise ValueError(f"{path}: not a UTF-8 text file ({err.reason} at byte {err.start})") from None
    except IsADirectoryError:
        raise ValueError(f"{path}: is a folder, not a joint-map JSON file") from None
    return joint_map_from_dict(d, source=str(path))


# ----------------------------------------------------------------------------- compiled model


def _check_name(name: str, known: Sequence[str], what: str, where: str) -> None:
    if name not in known:
        close = difflib.get_close_matches(name, list(known), n=3)
        hint = f"; did you mean {' or '.join(map(repr, close))}?" if close else ""
        raise ValueError(f"{where}: the {what} has no {name!r}{hint}")


class ArmChain(eqx.Module):
    """One arm as a serial chain in its base frame, with the data of paper B's per-arm problem."""

    chain: KinematicTree
    """Frames from the arm base (root, identity) to the TCP only; joints in arm order."""
    serial: SerialChain
    """The same chain folded for the solver (:class:`retarget._chain.SerialChain`)."""
    lower: Float[Array, " n"]
    upper: Float[Array, " n"]
    velocity_limits: Float[Array, " n"]
    reference: Float[Array, " n"]
    """The robot pose that matches the MMM zero pose (the neutral value of unmeasured joints)."""
    shoulder_local: Float[Array, " 3"]
    """Robot shoulder position in the arm base frame."""
    target_rotation: Float[Array, "3 3"]
    """Maps MMM body-frame vectors to arm-base coordinates: R_base(reference)^T @ A."""
    length: Float[Array, ""]
    """Robot arm length l_arm (shoulder-elbow + elbow-wrist + wrist-TCP at the reference), m."""
    name: str = eqx.field(static=True)
    joint_index: tuple[int, ...] = eqx.field(static=True)
    """Indices of the arm joints in the robot's q."""
    joint_names: tuple[str, ...] = eqx.field(static=True)
    mmm_frames: tuple[str, str, str, str, str] = eqx.field(static=True)
    """MMM (shoulder, elbow, wrist, tcp, body) frames."""
    target: str = eqx.field(static=True)
    base_frame: str = eqx.field(static=True)
    """The robot frame the chain hangs from (its root)."""

    @property
    def num_joints(self) -> int:
        return len(self.joint_index)


class RobotModel(eqx.Module):
    """A robot prepared for MMM retargeting: its tree, the compiled joint map and its arms.

    Build with :func:`robot_model`; pass to jitted functions as an argument.
    """

    tree: KinematicTree
    axes: Float[Array, "3 3"]
    """mmm_to_robot_axes, A."""
    linear_sign: Float[Array, " Nl"]
    linear_offset: Float[Array, " Nl"]
    group_axes: tuple[Float[Array, "n 3"], ...]
    """Per rotation entry, the robot joints' axes at the reference pose (robot base frame)."""
    group_offset: tuple[Float[Array, " n"], ...]
    reference: Float[Array, " J"]
    """Robot configuration matching the MMM zero pose (fixed joints at their values)."""
    arms: tuple[ArmChain, ...]
    name: str = eqx.field(static=True)
    linear_robot: tuple[int, ...] = eqx.field(static=True)
    linear_mmm: tuple[str, ...] = eqx.field(static=True)
    group_robot: tuple[tuple[int, ...], ...] = eqx.field(static=True)
    group_frames: tuple[tuple[str, str], ...] = eqx.field(static=True)
    """(mmm_parent, mmm_child) per rotation entry."""
    requires: tuple[tuple[str, ...], ...] = eqx.field(static=True)
    """Per robot joint, the MMM joints it is computed from (empty: held fixed)."""
    joint_map: JointMap = eqx.field(static=True)

    @property
    def joint_names(self) -> tuple[str, ...]:
        return self.tree.joint_names

    @property
    def num_joints(self) -> int:
        return self.tree.num_joints

    def arm(self, name: str) -> ArmChain:
        for a in self.arms:
            if a.name == name:
                return a
        raise ValueError(f"{self.name}: no arm {name!r}; arms are {[a.name for a in self.arms]}")


def _arm_chain(tree: KinematicTree, q_ref: np.ndarray, entry: ArmEntry, axes: np.ndarray,
               where: str) -> ArmChain:  # fmt: skip
    for j in entry.joints:
        _check_name(j, tree.joint_names, "robot", f"{where}.joints")
    for key in ("shoulder", "elbow", "wrist", "tcp"):
        _check_name(getattr(entry, key), tree.frame_names, "robot (frames)", f"{where}.{key}")
    if len(set(entry.joints)) != len(entry.joints):
        raise ValueError(f"{where}.joints: repeated joint names")
    idx = [tree.joint_index(j) for j in entry.joints]
    tcp = tree.frame_index(entry.tcp)
    affecting = set(tree.joints_affecting(tcp))
    stray = [entry.joints[k] for k, j in enumerate(idx) if j not in affecting]
    if stray:
        raise ValueError(f"{where}.joints: {stray} do not move the TCP frame {entry.tcp!r}")
    along = [tree.joint_names[j] for j in tree.joints_affecting(tcp) if j in set(idx)]
    if along != list(entry.joints):
        raise ValueError(
            f"{where}.joints must list the arm joints in kinematic order from the shoulder: {along}"
        )
    lo, hi = np.asarray(tree.lower), np.asarray(tree.upper)
    others = {n: float(np.clip(q_ref[k], lo[k], hi[k])) for k, n in enumerate(tree.joint_names)
              if k not in idx}  # the arm base does not move with the arm's own joints
    frozen = fix_joints(tree, others)
    first = frozen.joint_frame(entry.joints[0])
    base = frozen.frame_names[frozen.parents[first]]
    sub = subtree(frozen, base)
    path = list(sub.ancestors(entry.tcp))
    order = [sub.frame_joints[i] for i in path if sub.frame_joints[i] >= 0]
    names_along = [sub.joint_names[j] for j in order]
    if names_along != list(entry.joints):
        raise ValueError(
            f"{where}.joints must list the arm joints in kinematic order from the shoulder: "
            f"{names_along}"
        )
    jpos = {sub.joint_names[j]: k for k, j in enumerate(order)}
    dtype = tree.origins.dtype
    chain = KinematicTree(
        origins=sub.origins[np.array(path)],
        axes=sub.axes[np.array(path)],
        lower=tree.lower[np.array(idx)],
        upper=tree.upper[np.array(idx)],
        velocity_limits=tree.velocity_limits[np.array(idx)],
        frame_names=tuple(["base"] + [f"f{k}" for k in range(1, len(path) - 1)] + ["tcp"]),
        parents=tuple(range(-1, len(path) - 1)),
        joint_types=tuple(sub.joint_types[i] for i in path),
        frame_joints=tuple(jpos[sub.joint_names[sub.frame_joints[i]]] if sub.frame_joints[i] >= 0
                           else -1 for i in path),  # fmt: skip
        joint_names=tuple(f"j{k}" for k in range(len(idx))),
        name="arm",
    )
    poses = np.asarray(forward_kinematics(tree, jnp.asarray(q_ref, dtype=dtype)))
    pos = {k: poses[tree.frame_index(getattr(entry, k)), :3, 3] for k in ("shoulder", "elbow", "wrist", "tcp")}
    length = sum(float(np.linalg.norm(pos[b] - pos[a])) for a, b in
                 (("shoulder", "elbow"), ("elbow", "wrist"), ("wrist", "tcp")))  # fmt: skip
    base_pose = poses[tree.frame_index(base)]
    shoulder_local = base_pose[:3, :3].T @ (pos["shoulder"] - base_pose[:3, 3])
    return ArmChain(
        chain=chain, serial=SerialChain.from_tree(chain, "tcp"),
        lower=tree.lower[np.array(idx)], upper=tree.upper[np.array(idx)],
        velocity_limits=tree.velocity_limits[np.array(idx)],
        reference=jnp.asarray(q_ref[np.array(idx)], dtype=dtype),
        shoulder_local=jnp.asarray(shoulder_local, dtype=dtype),
        target_rotation=jnp.asarray(base_pose[:3, :3].T @ axes, dtype=dtype),
        length=jnp.asarray(length, dtype=dtype), name=entry.name, joint_index=tuple(idx),
        joint_names=tuple(entry.joints),
        mmm_frames=(entry.mmm_shoulder, entry.mmm_elbow, entry.mmm_wrist, entry.mmm_tcp, entry.mmm_body),
        target=entry.target, base_frame=base,
    )  # fmt: skip


def robot_model(
    joint_map: JointMap | str | os.PathLike, tree: KinematicTree | None = None, *, dtype=None
) -> RobotModel:
    """Compile a joint map against its robot (and the MMM model) for retargeting.

    Args:
        joint_map: a :class:`JointMap`, a shipped name (``"armar3b"``) or a JSON path.
        tree: the robot's kinematic tree; default the map's ``model`` or ``urdf``.
        dtype: floating dtype when the tree is loaded here (default float64 with x64 on).

    Returns:
        The :class:`RobotModel`.

    Raises:
        ValueError: a joint or frame the robot or the MMM model lacks (with close matches), a
            rotation entry whose robot axes are not perpendicular in sequence, or an arm whose
            joints do not form a chain to its TCP.
    """
    jm = joint_map if isinstance(joint_map, JointMap) else load_joint_map(joint_map)
    src = jm.source or jm.name
    if tree is None:
        if jm.model == "armar3b":
            tree = armar3b(dtype).tree
        elif jm.urdf is not None:
            if not pathlib.Path(jm.urdf).is_file():
                raise FileNotFoundError(
                    f"{src}: the map's URDF {jm.urdf!r} does not exist; pass the robot's tree "
                    "(robot_model(map, tree_from_urdf(path))) or retarget.to_robot(motion, robot=<urdf path>, "
                    "joint_map=map)"
                )
            tree = tree_from_urdf(jm.urdf, dtype=dtype or (jnp.float64 if jax.config.read("jax_enable_x64")
                                                           else jnp.float32))  # fmt: skip
        else:
            raise ValueError(f"{src}: no robot model; pass tree=")
    mmm = mmm_model(1.0, dtype=tree.origins.dtype)
    mmm_joints, mmm_frames = mmm.tree.joint_names, mmm.tree.frame_names
    lower, upper = np.asarray(tree.lower), np.asarray(tree.upper)

    q_ref = np.zeros(tree.num_joints)
    requires: list[tuple[str, ...]] = [()] * tree.num_joints
    lin_idx, lin_mmm = [], []
    for k, e in enumerate(jm.linear):
        where = f"{src}: joints[{k}]"
        _check_name(e.robot, tree.joint_names, f"robot {jm.robot!r}", f"{where}.robot")
        _check_name(e.mmm, mmm_joints, "MMM model", f"{where}.mmm")
        j = tree.joint_index(e.robot)
        lin_idx.append(j)
        lin_mmm.append(e.mmm)
        q_ref[j] = e.offset
        requires[j] = (e.mmm,)
    for j, v in jm.fixed.items():
        _check_name(j, tree.joint_names, f"robot {jm.robot!r}", f"{src}: fixed")
        q_ref[tree.joint_index(j)] = v
    g_idx, g_frames, g_off = [], [], []
    for k, e in enumerate(jm.rotations):
        where = f"{src}: rotations[{k}]"
        for j in e.robot:
            _check_name(j, tree.joint_names, f"robot {jm.robot!r}", f"{where}.robot")
        for j in e.mmm:
            _check_name(j, mmm_joints, "MMM model", f"{where}.mmm")
        for key in ("mmm_parent", "mmm_child"):
            _check_name(getattr(e, key), mmm_frames, "MMM model (frames)", f"{where}.{key}")
        idx = tuple(tree.joint_index(j) for j in e.robot)
        for j, off in zip(idx, e.offset):
            q_ref[j] = off
            requires[j] = e.mmm
        g_idx.append(idx)
        g_frames.append((e.mmm_parent, e.mmm_child))
        g_off.append(np.asarray(e.offset))
    # unlisted joints: 0 clamped into the limits
    listed = set(lin_idx) | {j for g in g_idx for j in g} | {tree.joint_index(j) for j in jm.fixed}
    for j in range(tree.num_joints):
        if j not in listed:
            q_ref[j] = float(np.clip(0.0, lower[j], upper[j]))
    poses = np.asarray(forward_kinematics(tree, jnp.asarray(q_ref, dtype=tree.origins.dtype)))
    g_axes = []
    for k, (e, idx) in enumerate(zip(jm.rotations, g_idx)):
        ax = []
        for j in idx:
            f = tree.joint_frame(j)
            if tree.joint_types[f] != "revolute":
                raise ValueError(f"{src}: rotations[{k}]: robot joint {tree.joint_names[j]!r} is not revolute")
            ax.append(poses[f, :3, :3] @ np.asarray(tree.axes[f]))
        g_axes.append(check_group_axes(np.stack(ax), f"{src}: rotations[{k}] {list(e.robot)}"))
    a_axes = np.asarray(jm.mmm_to_robot_axes, dtype=np.float64)
    arms = tuple(_arm_chain(tree, q_ref, a, a_axes, f"{src}: arms[{a.name!r}]")
                 for a in jm.arms)  # fmt: skip
    for a, entry in zip(arms, jm.arms):
        for key, frame in zip(("mmm_shoulder", "mmm_elbow", "mmm_wrist", "mmm_tcp", "mmm_body"), a.mmm_frames):
            _check_name(frame, mmm_frames, "MMM model (frames)", f"{src}: arms[{entry.name!r}].{key}")
    dtype = tree.origins.dtype
    return RobotModel(
        tree=tree, axes=jnp.asarray(a_axes, dtype=dtype),
        linear_sign=jnp.asarray([e.sign for e in jm.linear], dtype=dtype),
        linear_offset=jnp.asarray([e.offset for e in jm.linear], dtype=dtype),
        group_axes=tuple(jnp.asarray(a, dtype=dtype) for a in g_axes),
        group_offset=tuple(jnp.asarray(o, dtype=dtype) for o in g_off),
        reference=jnp.asarray(q_ref, dtype=dtype), arms=arms, name=jm.name,
        linear_robot=tuple(lin_idx), linear_mmm=tuple(lin_mmm), group_robot=tuple(g_idx),
        group_frames=tuple(g_frames), requires=tuple(requires), joint_map=jm,
    )  # fmt: skip


# ----------------------------------------------------------------------------- the mapping


def mmm_frames_needed(robot: RobotModel) -> tuple[str, ...]:
    """The MMM frames :func:`map_configuration` and the TCP targets read, sorted."""
    frames = {f for pair in robot.group_frames for f in pair}
    for arm in robot.arms:
        frames.update((arm.mmm_frames[0], arm.mmm_frames[3], arm.mmm_frames[4]))
    return tuple(sorted(frames))


def map_configuration(
    robot: RobotModel,
    mmm_tree: KinematicTree,
    q_mmm: Float[Array, " Jm"],
    poses: Float[Array, "F 4 4"] | None = None,
    zero_poses: Float[Array, "F 4 4"] | None = None,
) -> Float[Array, " J"]:
    """The robot reference configuration sigma-hat of one MMM configuration (before Eq. 2).

    Linear entries give ``sign * q + offset``; rotation entries split the MMM segment rotation
    onto the robot joints' axes (branch chosen by the robot's limits); other joints keep their
    reference value. Nothing is clamped here (Eq. 2 does that).

    Args:
        robot: the compiled robot.
        mmm_tree: the MMM model tree the configuration belongs to (any height).
        q_mmm: MMM joint values in the order of ``mmm_tree.joint_names``.
        poses, zero_poses: the MMM poses of :func:`mmm_frames_needed` at ``q_mmm`` and at zero,
            when the caller has them (computed here otherwise).

    Returns:
        Robot joint values in the order of ``robot.joint_names``.
    """
    q = robot.reference.astype(q_mmm.dtype)
    if robot.linear_robot:
        mi = jnp.asarray([mmm_tree.joint_index(n) for n in robot.linear_mmm])
        q = q.at[jnp.asarray(robot.linear_robot)].set(robot.linear_sign * q_mmm[mi] + robot.linear_offset)
    if robot.group_robot:
        frames = mmm_frames_needed(robot)
        if poses is None:
            poses = frame_poses(mmm_tree, q_mmm, frames)
        if zero_poses is None:
            zero_poses = frame_poses(mmm_tree, jnp.zeros_like(q_mmm), frames)
        rot, rot0 = poses[:, :3, :3], zero_poses[:, :3, :3]
        at = {f: k for k, f in enumerate(frames)}
        a = robot.axes.astype(q_mmm.dtype)
        lower, upper = robot.tree.lower.astype(q.dtype), robot.tree.upper.astype(q.dtype)
        rels, padded = [], []
        for idx, (p, c), axes, off in zip(robot.group_robot, robot.group_frames, robot.group_axes,
                                          robot.group_offset):  # fmt: skip
            rel = rot0[at[p]] @ rot[at[p]].T @ rot[at[c]] @ rot0[at[c]].T
            rels.append(a @ rel @ a.T)
            ii = jnp.asarray(idx)
            padded.append(pad_group(axes.astype(q.dtype), lower[ii] - off, upper[ii] - off))
        stack = [jnp.stack(x) for x in zip(*padded)]
        angles = jax.vmap(_split3)(jnp.stack(rels), *stack)  # all groups in one vectorised split
        for g, (idx, off) in enumerate(zip(robot.group_robot, robot.group_offset)):
            q = q.at[jnp.asarray(idx)].set(off + angles[g, : len(idx)])
    return q


def measured_joints(robot: RobotModel, mmm_joint_names: Sequence[str]) -> np.ndarray:
    """bool [J]: robot joints whose MMM source joints are all in a motion (others are neutral)."""
    have = set(mmm_joint_names)
    return np.array([bool(req) and all(n in have for n in req) for req in robot.requires])
