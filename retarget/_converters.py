"""Converters into the MMM, one per capture system (paper B, Sec. IV).

"Due to differences in the Euler conventions, active joint sets ... and the order of the joint
angle values between the modules, a conversion module has to be implemented for each of the
systems." Three are here; each returns an :class:`MMMMotion` (SI units) whose joints are named as
in the MMM reference model (:func:`kinematics.mmm_model`) and, where the capture system measures
hands, designated TCP targets named after the MMM hand TCP frames (``Hand_L_TCP``,
``Hand_R_TCP``).

* :func:`tracker_to_mmm`: this project's markerless arm tracker. Per arm the shoulder axis-angle
  (theta1..3) and the elbow (theta4), in the tracker's body frame (x the subject's left, y down,
  z the subject's back; the arm hangs along +y at zero; the elbow bends about local x with
  ``theta4 <= 0`` towards -z). The body axes map onto the MMM's (x right, y forward, z up) by
  ``C = [[-1,0,0],[0,0,-1],[0,-1,0]]``; the shoulder rotation ``C R(theta) C^T`` is split onto the
  MMM shoulder's x, z, y joints and ``LEx = -theta4``. Hands measured by the tracker become the TCP
  targets.
* :func:`bvh_to_mmm`: BVH joint rotations mapped onto the MMM joints. A skeleton map (JSON,
  ``retarget/mmm_maps/bvh_*.json``) names, per MMM joint group, the BVH joint that drives the
  same segment and two of that joint's local axes: ``bone`` (along the segment, towards its
  child) and ``front`` (pointing forward when the subject stands in the MMM zero pose). They fix
  the constant rotation ``K`` from the MMM segment frame to the BVH joint frame (the MMM segment's
  own bone and front axes are known from the model), so that the MMM segment orientation is
  ``M = G K`` for the BVH global rotation ``G``; each MMM group's rotation relative to its parent
  segment, ``M_parent^T M_child``, is split onto the group's own axes (x, z, y for ball joints,
  2 DoF for elbows and wrists) with the MMM joint limits choosing the branch.
* :func:`markers_to_mmm`: marker data (C3D, Vicon CSV). The MMM model is fitted to the markers
  with bounded Levenberg-Marquardt over the root pose and the map's joints, frame by frame
  (``lax.scan``, warm-started). A marker map (``retarget/mmm_maps/markers_*.json``) attaches
  each marker to an MMM segment frame, with its position in that frame calibrated from the data
  (the mean over frames of the marker in the fitted segment frame: a calibrated anatomical
  model), and names joint centres that are means of markers (the elbow from the epicondyles, the
  wrist from the styloids) and sit at MMM joint origins. A first pass fits the joint centres and
  the shoulder landmark with the root orientation held near upright; then the marker offsets are
  calibrated and the fit repeated.

``retarget`` imports only ``kinematics``: the readers live in ``jaxmocap.io``, so the converters
take the recordings duck-typed (``names``, ``positions``, ``rotations``, ``skeleton.parents``,
``fps``), already rotated into the MMM axes (``jaxmocap.io.to_project_frame``).
"""

from __future__ import annotations

import functools
import json
import math
import os
import pathlib
from collections.abc import Mapping, Sequence
from importlib import resources
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Float

from kinematics import (
    MMM_JOINT_GROUPS,
    KinematicTree,
    axis_angle_to_matrix,
    fix_joints,
    frame_poses,
    frame_positions,
    mmm_model,
    remove_frames,
)

from ._decompose import group_angles
from ._mmm_motion import MMMModel, MMMMotion, root_rotation_rpy, root_transforms, validate_mmm_motion
from ._solve import bounded_least_squares


TRACKER_TO_MMM_AXES = np.array([[-1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, -1.0, 0.0]])
"""C: tracker body-frame coordinates (x left, y down, z back) -> MMM axes (x right, y fwd, z up)."""
TCP_TARGET_NAMES = ("Hand_L_TCP", "Hand_R_TCP")
"""Names of the designated TCP targets the converters write (the MMM hand TCP frames)."""
_SIDES = {"left": 0, "right": 1}
_TRACKER_POINTS = ("head", "l_shoulder", "l_elbow", "l_hand", "r_shoulder", "r_elbow", "r_hand")

# MMM joint groups the BVH converter can drive: parent group, and the segment's bone and front
# axes in the MMM model frame at the zero pose (every MMM joint frame is axis-aligned there).
_GROUP_CHAIN: dict[str, tuple[str | None, str, str]] = {
    "pelvis": ("root", "+z", "+y"),
    "torso": ("pelvis", "+z", "+y"),
    "lower_neck": ("torso", "+z", "+y"),
    "upper_neck": ("lower_neck", "+z", "+y"),
    "left_clavicle": ("torso", "-x", "+y"),
    "left_shoulder": ("left_clavicle", "-z", "+y"),
    "left_elbow": ("left_shoulder", "-z", "+y"),
    "left_wrist": ("left_elbow", "-z", "+y"),
    "right_clavicle": ("torso", "+x", "+y"),
    "right_shoulder": ("right_clavicle", "-z", "+y"),
    "right_elbow": ("right_shoulder", "-z", "+y"),
    "right_wrist": ("right_elbow", "-z", "+y"),
}
_ROOT_AXES = ("+z", "+y")
# the MMM arm frames used for arm lengths and targets: (shoulder, elbow, wrist, tcp) per side
_MMM_ARM = {"left": ("LSx_joint", "LEx_joint", "LWx_joint", "Hand_L_TCP"),
            "right": ("RSx_joint", "REx_joint", "RWx_joint", "Hand_R_TCP")}  # fmt: skip


# ----------------------------------------------------------------------------- helpers

# one compiled split per group size and sequence length (eager vmap would dispatch every op)
_group_angles_batch = jax.jit(jax.vmap(group_angles, in_axes=(0, None, None, None)))


def _axis(text: str, where: str) -> np.ndarray:
    t = str(text).strip().lower()
    sign = -1.0 if t.startswith("-") else 1.0
    letter = t.lstrip("+-")
    if letter not in ("x", "y", "z") or len(t) - len(letter) > 1:
        raise ValueError(f"{where}: an axis must be one of +x, -x, +y, -y, +z, -z, got {text!r}")
    v = np.zeros(3)
    v["xyz".index(letter)] = sign
    return v


def _frame_from(bone: np.ndarray, front: np.ndarray, where: str) -> np.ndarray:
    """Orthonormal basis (columns bone, front', bone x front')."""
    if abs(float(bone @ front)) > 1e-9:
        raise ValueError(f"{where}: the bone and front axes must be perpendicular")
    return np.stack([bone, front, np.cross(bone, front)], axis=1)


def _resolve(names: Sequence[str], name: str) -> int | None:
    """Index of a name, exact or after a Vicon subject prefix ("ADL001:RSHO1" matches "RSHO1")."""
    names = list(names)
    if name in names:
        return names.index(name)
    hits = [k for k, n in enumerate(names) if ":" in n and n.rsplit(":", 1)[1] == name]
    if len(hits) > 1:
        raise ValueError(f"marker {name!r} is ambiguous: {[names[k] for k in hits]}")
    return hits[0] if hits else None


def _segments_per_height() -> dict[str, float]:
    """MMM segment lengths per metre of body height (one forward kinematics, cached)."""
    return dict(_segments_per_height_cached())


@functools.lru_cache(maxsize=1)
def _segments_per_height_cached() -> tuple[tuple[str, float], ...]:
    return tuple((k, float(v)) for k, v in mmm_model(1.0, dtype=_default_dtype()).segment_lengths().items())


_ARM_SEGMENTS = {"left": ("left_upper_arm", "left_forearm", "left_hand"),
                 "right": ("right_upper_arm", "right_forearm", "right_hand")}  # fmt: skip


def _mmm_unit_arm_length(side: str) -> float:
    """Shoulder-elbow-wrist-TCP length of the MMM model per metre of body height."""
    seg = _segments_per_height()
    return float(sum(seg[s] for s in _ARM_SEGMENTS[side]))


def _mmm_unit_length(side: str, which: str) -> float:
    """Upper-arm or forearm length of the MMM model per metre of body height."""
    return float(_segments_per_height()[f"{side}_{which}"])


def reduced_tree(tree: KinematicTree, frames: Sequence[str], free: Sequence[str]) -> KinematicTree:
    """The part of ``tree`` that moves ``frames``: other joints frozen at 0, other branches cut.

    Fewer frames and joints make a much smaller graph to compile (the MMM model has ~100 frames
    and 50 joints; an arm fit needs ~30 frames and ~10 joints). ``free`` joints keep moving and
    keep their relative order.
    """
    keep = set()
    for f in frames:
        keep.update(tree.ancestors(f))
    frozen = fix_joints(tree, [j for j in tree.joint_names if j not in set(free)])
    cut = [frozen.frame_names[i] for i in range(1, frozen.num_frames)
           if i not in keep and frozen.parents[i] in keep]  # fmt: skip
    return remove_frames(frozen, cut) if cut else frozen


def _fps(fps: Any) -> float:
    if isinstance(fps, bool) or not isinstance(fps, (int, float, np.floating, np.integer)) or \
            not math.isfinite(fps) or fps <= 0:  # fmt: skip
        raise ValueError(f"fps must be a positive number, got {fps!r}")
    return float(fps)


def _check_height(height: float) -> float:
    if not (isinstance(height, (int, float, np.floating)) and math.isfinite(height) and height > 0):
        raise ValueError(f"height must be a positive number of metres, got {height!r}")
    return float(height)


def tcp_targets_from_points(
    motion: MMMMotion, arm_points: Mapping[str, np.ndarray] | None, dtype=None
) -> dict[str, np.ndarray]:
    """Designated TCP targets from measured arm points (paper B's MMM extension).

    The measured shoulder -> hand vector, scaled by the MMM arm length over the subject's
    (median shoulder-elbow + elbow-hand over frames), is placed at the MMM model's shoulder (root
    pose applied). Frames without a measurement get the model's own hand.

    Args:
        motion: the MMM motion (its joints and root pose place the model's shoulders).
        arm_points: per side ("left", "right"), [T, 3, 3]: (shoulder, elbow, hand) per frame in
            the motion's world (m).
        dtype: computation dtype (default float64 with x64 on).

    Returns:
        {"Hand_L_TCP" / "Hand_R_TCP": [T, 3]} for the sides given.
    """
    dtype = dtype or _default_dtype()
    if not arm_points:
        return {}
    m = validate_mmm_motion(motion)
    model = mmm_model(m.model.height, dtype=dtype)
    q = np.zeros((len(m.timestamps), model.tree.num_joints))
    q[:, [model.tree.joint_index(n) for n in m.joint_names]] = m.joint_angles
    out = {}
    root = root_transforms(m)
    for side in arm_points:
        if side not in _SIDES:
            raise ValueError(f"arm_points keys must be 'left' or 'right', got {side!r}")
    # every shoulder and hand in one forward-kinematics call (one compilation of the MMM tree)
    names = [n for side in arm_points for n in (_MMM_ARM[side][0], _MMM_ARM[side][3])]
    fk = np.asarray(frame_positions(model.tree, jnp.asarray(q, dtype), tuple(names)))
    fk_of = {n: fk[:, k] for k, n in enumerate(names)}
    for side, pts in arm_points.items():
        pts = np.asarray(pts, dtype=np.float64)
        if pts.shape != (len(m.timestamps), 3, 3):
            raise ValueError(
                f"arm_points[{side!r}] must have shape [T, 3, 3] (shoulder, elbow, hand), got {pts.shape}"
            )
        lengths = np.linalg.norm(pts[:, 1] - pts[:, 0], axis=-1) + np.linalg.norm(pts[:, 2] - pts[:, 1], axis=-1)
        if not np.any(np.isfinite(lengths)):
            continue
        l_subject = float(np.nanmedian(lengths))
        l_mmm = _mmm_unit_arm_length(side) * m.model.height
        sh = fk_of[_MMM_ARM[side][0]]
        sh_world = np.einsum("tij,tj->ti", root[:, :3, :3], sh) + root[:, :3, 3]
        target = sh_world + (l_mmm / l_subject) * (pts[:, 2] - pts[:, 0])
        # frames where the hand or shoulder is missing fall back to the model's own hand
        hand_fk = fk_of[_MMM_ARM[side][3]]
        hand_world = np.einsum("tij,tj->ti", root[:, :3, :3], hand_fk) + root[:, :3, 3]
        bad = ~np.all(np.isfinite(target), axis=-1)
        target[bad] = hand_world[bad]
        out[TCP_TARGET_NAMES[_SIDES[side]]] = target
    return out


def _default_dtype():
    return jnp.float64 if jax.config.read("jax_enable_x64") else jnp.float32


# ----------------------------------------------------------------------------- tracker


def tracker_to_mmm(
    theta: Float[np.ndarray, "T 2 4"],
    fps: float,
    *,
    points: Float[np.ndarray, "T 7 3"] | None = None,
    base_rotation: Float[np.ndarray, "T 3 3"] | None = None,
    height: float | None = None,
    name: str = "tracker",
) -> MMMMotion:
    """This project's tracker output -> MMM motion (shoulders and elbows, hand TCP targets).

    Args:
        theta: per frame, (left, right) arm: shoulder axis-angle theta1..3 and elbow theta4 (rad),
            in the tracker's body frame (module docstring).
        fps: frame rate (Hz).
        points: the tracker's 3-D points per frame in the left camera frame (m), in the order
            head, l_shoulder, l_elbow, l_hand, r_shoulder, r_elbow, r_hand; the hands become the
            designated TCP targets and the arm lengths the body height.
        base_rotation: the tracker's base rotation R_b per frame (body to camera); identity when
            absent (the subject faces the camera).
        height: MMM body height (m); default from the measured arm lengths, else 1.75.
        name: the motion's name.

    Returns:
        An :class:`MMMMotion` with joints LSx, LSz, LSy, LEx (and the right arm's), root at the
        origin, upright.
    """
    th = np.asarray(theta, dtype=np.float64)
    if th.ndim != 3 or th.shape[1:] != (2, 4):
        raise ValueError(f"theta must have shape [T, 2, 4] (left, right; theta1..4), got {th.shape}")
    if not np.all(np.isfinite(th)):
        raise ValueError("theta must be finite")
    n = th.shape[0]
    rate = _fps(fps)
    rb = np.broadcast_to(np.eye(3), (n, 3, 3)) if base_rotation is None else np.asarray(base_rotation, np.float64)
    if rb.shape != (n, 3, 3):
        raise ValueError(f"base_rotation must have shape [{n}, 3, 3], got {rb.shape}")
    if points is not None:
        points = np.asarray(points, dtype=np.float64)
        if points.shape != (n, 7, 3):
            raise ValueError(f"points must have shape [{n}, 7, 3] ({', '.join(_TRACKER_POINTS)}), got {points.shape}")
    dtype = _default_dtype()
    if height is None:
        height = 1.75
        if points is not None:
            lengths = []
            for s, e, h in ((1, 2, 3), (4, 5, 6)):
                lengths.append(np.linalg.norm(points[:, e] - points[:, s], axis=-1)
                               + np.linalg.norm(points[:, h] - points[:, e], axis=-1))  # fmt: skip
            lengths = np.concatenate(lengths)
            if np.any(np.isfinite(lengths)):
                height = float(np.nanmedian(lengths)) / _mmm_unit_arm_length("left")
    height = _check_height(height)
    model = mmm_model(height, dtype=dtype)
    c = TRACKER_TO_MMM_AXES
    names, cols = [], []
    for side, prefix in (("left", "L"), ("right", "R")):
        a = _SIDES[side]
        joints = tuple(f"{prefix}S{ax}_joint" for ax in "xzy")
        idx = np.array([model.tree.joint_index(j) for j in joints])
        r_tr = np.asarray(axis_angle_to_matrix(jnp.asarray(th[:, a, :3])))
        r_mmm = jnp.asarray(np.einsum("ij,tjk,lk->til", c, r_tr, c), dtype)
        axes = jnp.asarray(np.eye(3)[[0, 2, 1]], dtype)
        lo, hi = model.tree.lower[idx], model.tree.upper[idx]
        ang = np.asarray(_group_angles_batch(r_mmm, axes, lo, hi))
        names += [*joints, f"{prefix}Ex_joint"]
        cols += [ang, -th[:, a, 3:4]]
    motion = MMMMotion(
        name=name, joint_names=tuple(names), timestamps=np.arange(n) / rate,
        root_position=np.zeros((n, 3)), root_rotation=np.zeros((n, 3)),
        joint_angles=np.concatenate(cols, axis=1),
        model=MMMModel(path="mmm.xml", processor="Winter", height=height),
    )  # fmt: skip
    if points is not None:
        arm_points = {}
        for side, (s, e, h) in (("left", (1, 2, 3)), ("right", (4, 5, 6))):
            body = np.einsum("tji,tkj->tki", rb, points[:, [s, e, h]])  # R_b^T p
            arm_points[side] = np.einsum("ij,tkj->tki", c, body)
        motion = motion._replace(tcp_targets=tcp_targets_from_points(motion, arm_points, dtype))
    return validate_mmm_motion(motion)


# ----------------------------------------------------------------------------- maps


def _map_dir():
    return resources.files("retarget").joinpath("mmm_maps")


def list_mmm_maps() -> tuple[str, ...]:
    """Names of the shipped converter maps (BVH skeletons and marker sets)."""
    return tuple(sorted(p.name[:-5] for p in _map_dir().iterdir() if p.name.endswith(".json")))


def load_mmm_map(name_or_path: str | os.PathLike | Mapping) -> dict:
    """A converter map by shipped name (``"bvh_bandai"``, ``"markers_ue_adl"``), path or dict."""
    if isinstance(name_or_path, Mapping):
        d = dict(name_or_path)
        d.setdefault("source", "<dict>")
        return d
    text = str(name_or_path)
    if text in list_mmm_maps():
        path = pathlib.Path(str(_map_dir().joinpath(f"{text}.json")))
    else:
        path = pathlib.Path(text)
        if not path.is_file():
            raise FileNotFoundError(f"converter map {text!r} is neither shipped {list_mmm_maps()} nor a file")
    try:
        d = json.loads(path.read_text(encoding="utf-8"))
    except json.JSONDecodeError as err:
        raise ValueError(f"{path}: not valid JSON ({err})") from None
    if not isinstance(d, dict):
        raise ValueError(f"{path}: a converter map must be a JSON object")
    d["source"] = str(path)
    return d


# ----------------------------------------------------------------------------- BVH


def _bvh_global_rotations(parents: np.ndarray, local: np.ndarray) -> np.ndarray:
    glob = np.empty_like(local)
    for k, p in enumerate(parents):
        glob[:, k] = local[:, k] if p < 0 else glob[:, p] @ local[:, k]
    return glob


def bvh_to_mmm(
    recording: Any,
    skeleton_map: str | os.PathLike | Mapping = "bvh_bandai",
    *,
    height: float | None = None,
    arm_points: Mapping[str, np.ndarray] | None = None,
    name: str | None = None,
) -> MMMMotion:
    """BVH joint rotations -> MMM motion (module docstring).

    Args:
        recording: a BVH recording in the MMM axes (``jaxmocap.io.to_project_frame``): attributes
            ``names``, ``positions`` [T, K, 3] (m), ``rotations`` [T, K, 3, 3] (local),
            ``skeleton.parents`` and ``skeleton.offsets``, ``fps``.
        skeleton_map: a shipped map name, a JSON path or a dict (``root`` and ``segments``).
        height: MMM body height (m); default from the skeleton's upper-arm and forearm lengths.
        arm_points: optional measured (shoulder, elbow, hand) [T, 3, 3] per side ("left",
            "right") in the recording's world: the hands become designated TCP targets.
        name: the motion's name (default the map's).

    Returns:
        The :class:`MMMMotion` (the groups of the map, root pose from the root joint).

    Raises:
        ValueError: a joint of the map missing from the recording, a recording without rotations
            or not in the MMM axes, or a malformed map.
    """
    d = load_mmm_map(skeleton_map)
    src = d.get("source", "skeleton map")
    for key in ("root", "segments"):
        if key not in d:
            raise ValueError(f"{src}: missing field {key!r}")
    if getattr(recording, "rotations", None) is None or getattr(recording, "skeleton", None) is None:
        raise ValueError("bvh_to_mmm needs a BVH recording with local rotations and a skeleton")
    up = getattr(recording, "up_axis", "+z")
    fwd = getattr(recording, "forward_axis", "+y")
    if up not in (None, "+z") or fwd not in (None, "+y"):
        raise ValueError(
            f"the recording is in its file frame (up {up}, forward {fwd}); rotate it into the MMM "
            "axes first (jaxmocap.io.to_project_frame)"
        )
    names = list(recording.names)
    local = np.asarray(recording.rotations, dtype=np.float64)
    parents = np.asarray(recording.skeleton.parents)
    offsets = np.asarray(recording.skeleton.offsets, dtype=np.float64)
    positions = np.asarray(recording.positions, dtype=np.float64)
    n = local.shape[0]
    glob = _bvh_global_rotations(parents, local)

    def joint(spec, where):
        if not isinstance(spec, Mapping) or "joint" not in spec:
            raise ValueError(f"{where} must be an object with 'joint', 'bone', 'front'")
        j = spec["joint"]
        if j not in names:
            raise ValueError(f"{where}: the recording has no joint {j!r}; joints: {names}")
        return names.index(j)

    def alignment(spec, mmm_axes, where):
        b = _frame_from(_axis(spec.get("bone", "+x"), f"{where}.bone"),
                        _axis(spec.get("front", "+y"), f"{where}.front"), where)  # fmt: skip
        m = _frame_from(_axis(mmm_axes[0], where), _axis(mmm_axes[1], where), where)
        return b @ m.T  # K: MMM segment coordinates -> BVH joint coordinates

    root_idx = joint(d["root"], f"{src}: root")
    seg_world = {"root": glob[:, root_idx] @ alignment(d["root"], _ROOT_AXES, f"{src}: root")}
    segments = d["segments"]
    unknown = sorted(set(segments) - set(_GROUP_CHAIN))
    if unknown:
        raise ValueError(f"{src}: unknown MMM group(s) {unknown}; groups are {list(_GROUP_CHAIN)}")
    bvh_joint = {}
    for g, spec in segments.items():
        where = f"{src}: segments[{g!r}]"
        k = joint(spec, where)
        bvh_joint[g] = k
        seg_world[g] = glob[:, k] @ alignment(spec, _GROUP_CHAIN[g][1:], where)
    if height is None:
        height = 1.75
        for side in ("left", "right"):
            s, e, w = (f"{side}_shoulder", f"{side}_elbow", f"{side}_wrist")
            if all(x in bvh_joint for x in (s, e, w)):
                ua = np.linalg.norm(offsets[bvh_joint[e]])
                fa = np.linalg.norm(offsets[bvh_joint[w]])
                unit = _mmm_unit_length(side, "upper_arm") + _mmm_unit_length(side, "forearm")
                height = float((ua + fa) / unit)
                break
    height = _check_height(height)
    dtype = _default_dtype()
    model = mmm_model(height, dtype=dtype)
    joint_names, cols = [], []
    for g in _GROUP_CHAIN:
        if g not in segments:
            continue
        parent = _GROUP_CHAIN[g][0]
        while parent not in seg_world:  # an unmapped group counts as zero
            parent = _GROUP_CHAIN[parent][0]
        rel = np.einsum("tji,tjk->tik", seg_world[parent], seg_world[g])
        js = MMM_JOINT_GROUPS[g]
        idx = np.array([model.tree.joint_index(j) for j in js])
        axes = jnp.asarray(np.stack([_axis("+" + j.split("_")[0][-1], g) for j in js]), dtype)  # LSx -> +x
        lo, hi = model.tree.lower[idx], model.tree.upper[idx]
        ang = np.asarray(_group_angles_batch(jnp.asarray(rel, dtype), axes, lo, hi))
        joint_names += list(js)
        cols.append(ang)
    motion = MMMMotion(
        name=name if name is not None else str(d.get("name", "bvh")), joint_names=tuple(joint_names),
        timestamps=np.arange(n) / _fps(recording.fps), root_position=positions[:, root_idx],
        root_rotation=np.asarray(root_rotation_rpy(jnp.asarray(seg_world["root"]))),
        joint_angles=np.concatenate(cols, axis=1),
        model=MMMModel(path="mmm.xml", processor="Winter", height=height),
    )  # fmt: skip
    motion = validate_mmm_motion(motion)
    return motion._replace(tcp_targets=tcp_targets_from_points(motion, arm_points, dtype))


# ----------------------------------------------------------------------------- markers


class MarkerFit(NamedTuple):
    """Result of :func:`markers_to_mmm`."""

    motion: MMMMotion
    residual_rms: Float[np.ndarray, " T"]
    """RMS distance of the model markers to the measured ones per frame (m)."""
    offsets: Mapping[str, np.ndarray]
    """Calibrated marker positions in their MMM segment frames (m)."""


def _marker_columns(names: Sequence[str], wanted: Sequence[str], src: str) -> list[int]:
    out, missing = [], []
    for w in wanted:
        k = _resolve(names, w)
        if k is None:
            missing.append(w)
        out.append(-1 if k is None else k)
    if missing:
        raise ValueError(f"{src}: the recording lacks marker(s) {missing} (carry landmarks from the "
                         "static trial first, or remove them from the map)")  # fmt: skip
    return out


def _fit_residuals(x, args):
    tree, frames, fidx, offsets, y, w, cidx, cy, cw, didx, daxis, dy, dw, jidx, prior, rot_prior, rot0 = args
    q = jnp.zeros(tree.num_joints, x.dtype).at[jidx].set(x[6:])
    poses = frame_poses(tree, q, frames)
    rot = axis_angle_to_matrix(x[3:6])
    seg = poses[fidx]  # [M, 4, 4]
    local = jnp.sum(seg[:, :3, :3] * offsets[:, None, :], axis=-1) + seg[:, :3, 3]
    model = jnp.sum(rot * local[:, None, :], axis=-1) + x[:3]
    seen = ~jnp.isnan(y)
    r_m = (model - jnp.where(seen, y, 0.0)) * jnp.where(seen, w[:, None], 0.0)
    cpos = jnp.sum(rot * poses[cidx, :3, 3][:, None, :], axis=-1) + x[:3]
    cseen = ~jnp.isnan(cy)
    r_c = (cpos - jnp.where(cseen, cy, 0.0)) * jnp.where(cseen, cw[:, None], 0.0)
    # anatomical directions: a landmark pair along a known axis of its segment (fixes the twist)
    dmod = jnp.sum(rot * jnp.sum(poses[didx, :3, :3] * daxis[:, None, :], axis=-1)[:, None, :], axis=-1)
    dseen = ~jnp.isnan(dy)
    r_d = (dmod - jnp.where(dseen, dy, 0.0)) * jnp.where(dseen, dw[:, None], 0.0)
    return jnp.concatenate([r_m.reshape(-1), r_c.reshape(-1), r_d.reshape(-1), prior * x[6:],
                            rot_prior * (x[3:6] - rot0)])  # fmt: skip


def _fit_sequence(tree, frames, fidx, offsets, y, w, cidx, cy, cw, didx, daxis, dy, dw, jidx, lower, upper,
                  x0, prior, rot_prior):  # fmt: skip
    """Per-frame bounded LM fit, warm-started from the previous frame (lax.scan)."""
    rot0 = x0[3:6]

    def body(x, obs):
        yy, cc, dd = obs
        args = (tree, frames, fidx, offsets, yy, w, cidx, cc, cw, didx, daxis, dd, dw, jidx, prior, rot_prior,
                rot0)  # fmt: skip
        x, _ = bounded_least_squares(_fit_residuals, x, args, lower, upper, bounds="active_set",
                                     eps1=1e-16, eps2=1e-7, max_steps=40)  # fmt: skip
        return x, (x, _fit_residuals(x, args))

    _, (xs, rs) = jax.lax.scan(body, x0, (y, cy, dy))
    return xs, rs


_fit_sequence_jit = jax.jit(_fit_sequence, static_argnums=(1,))


def _calibrate(tree, frames, fidx, jidx, xs, y):
    """Marker positions in their segment frames per frame: R_seg^T (y - t_seg)."""

    def local(x, yy):
        q = jnp.zeros(tree.num_joints, x.dtype).at[jidx].set(x[6:])
        poses = frame_poses(tree, q, frames)[fidx]
        rot = axis_angle_to_matrix(x[3:6])
        world_r = jnp.einsum("ij,mjk->mik", rot, poses[:, :3, :3])
        world_t = jnp.einsum("ij,mj->mi", rot, poses[:, :3, 3]) + x[:3]
        return jnp.einsum("mji,mj->mi", world_r, yy - world_t)

    return jax.vmap(local)(xs, y)


_calibrate_jit = jax.jit(_calibrate, static_argnums=(1,))


def markers_to_mmm(
    recording: Any,
    marker_map: str | os.PathLike | Mapping = "markers_ue_adl",
    *,
    height: float | None = None,
    arm_points: Mapping[str, np.ndarray] | None = None,
    rounds: int = 2,
    name: str | None = None,
) -> MarkerFit:
    """Fit the MMM model to marker trajectories (module docstring) -> MMM motion.

    Args:
        recording: markers in the MMM axes (``jaxmocap.io.to_project_frame``), with ``names``,
            ``positions`` [T, M, 3] (m, NaN where missing) and ``fps``; anatomical landmarks of
            the map must be present (carried from a static trial where needed).
        marker_map: shipped name, JSON path or dict with ``markers`` (marker -> MMM frame),
            ``centres`` (MMM joint frame -> ``{"mean": [markers]}``), ``fit_joints``, and
            ``shoulder`` (side -> marker anchoring the shoulder joint in the first pass), and
            optionally ``directions``: ``{"frame", "from", "to", "axis"}`` entries saying that
            the vector from marker ``from`` to marker ``to`` (each a name or a list whose mean
            is taken) lies along ``axis`` of the MMM ``frame``. A segment's rotation about an
            axis is only observable in the first pass through a direction not along that axis
            (e.g. the hand's flexion through wrist centre -> knuckle centre, not the knuckle
            line, which is the flexion axis).
        height: MMM body height (m); default from the forearm length (elbow to wrist centre).
        arm_points: optional measured (shoulder, elbow, hand) [T, 3, 3] per side: the measured
            hands become the designated TCP targets (default: the fitted model's hand TCPs, i.e.
            the hands as the markers place them through the fit).
        rounds: calibrate-and-refit passes after the first fit (>= 1).
        name: the motion's name.

    Returns:
        :class:`MarkerFit` (motion, per-frame marker RMS, calibrated offsets).

    Raises:
        ValueError: markers of the map missing from the recording, unknown MMM joints or frames,
            a recording not in the MMM axes.
    """
    d = load_mmm_map(marker_map)
    src = d.get("source", "marker map")
    for key in ("markers", "centres", "fit_joints"):
        if key not in d:
            raise ValueError(f"{src}: missing field {key!r}")
    names = list(recording.names)
    pos = np.asarray(recording.positions, dtype=np.float64)
    if pos.ndim != 3 or pos.shape[-1] != 3 or pos.shape[1] != len(names):
        raise ValueError(f"positions must have shape [T, {len(names)}, 3], got {pos.shape}")
    up = getattr(recording, "up_axis", "+z")
    if up not in (None, "+z"):
        raise ValueError(f"the recording is {up} up; rotate it into the MMM axes first (to_project_frame)")
    if int(rounds) < 1:
        raise ValueError(f"rounds must be >= 1, got {rounds!r}")
    n = pos.shape[0]
    markers = dict(d["markers"])
    m_names = list(markers)
    m_cols = _marker_columns(names, m_names, src)
    centres = dict(d["centres"])
    c_frames = list(centres)
    c_obs = []
    for c in c_frames:
        spec = centres[c]
        members = spec["mean"] if isinstance(spec, Mapping) else spec
        cols = _marker_columns(names, members, f"{src}: centres[{c!r}]")
        wts = np.asarray(spec.get("weights", [1.0] * len(cols)) if isinstance(spec, Mapping) else [1.0] * len(cols))
        c_obs.append(np.einsum("k,tkj->tj", wts / wts.sum(), pos[:, cols]))
    shoulder = dict(d.get("shoulder", {}))
    for side, spec in shoulder.items():
        if side not in _SIDES:
            raise ValueError(f"{src}: shoulder keys must be 'left' or 'right', got {side!r}")
        if isinstance(spec, str):
            marker, off = spec, np.zeros(3)
        else:
            marker, off = spec["marker"], np.asarray(spec.get("offset", [0, 0, 0]), float)
        c_frames.append(_MMM_ARM[side][0])
        # the landmark minus its offset from the joint centre (world axes, subject upright)
        c_obs.append(pos[:, _marker_columns(names, [marker], f"{src}: shoulder")[0]] - off)
    n_centres = len(centres)
    c_obs = np.stack(c_obs, axis=1) if c_obs else np.zeros((n, 0, 3))
    d_frames, d_axes, d_obs = [], [], []
    for k, spec in enumerate(d.get("directions", [])):
        where = f"{src}: directions[{k}]"
        if not isinstance(spec, Mapping) or not {"frame", "from", "to", "axis"} <= set(spec):
            raise ValueError(f"{where} needs 'frame', 'from', 'to' and 'axis'")
        ends = []
        for key in ("from", "to"):  # a marker, or a list of markers (their mean, e.g. a joint centre)
            members = [spec[key]] if isinstance(spec[key], str) else list(spec[key])
            if not members or not all(isinstance(m, str) for m in members):
                raise ValueError(f"{where}.{key} must be a marker name or a non-empty list of marker names")
            ends.append(pos[:, _marker_columns(names, members, f"{where}.{key}")].mean(axis=1))
        v = ends[1] - ends[0]
        d_obs.append(v / np.linalg.norm(v, axis=-1, keepdims=True))
        ax = np.asarray(spec["axis"], dtype=np.float64)
        if ax.shape != (3,) or np.linalg.norm(ax) == 0:
            raise ValueError(f"{where}.axis must be a non-zero 3-vector")
        d_axes.append(ax / np.linalg.norm(ax))
        d_frames.append(spec["frame"])
    d_obs = np.stack(d_obs, axis=1) if d_obs else np.zeros((n, 0, 3))
    if height is None:
        height = 1.75
        for side, (e, w) in (("right", ("REx_joint", "RWx_joint")), ("left", ("LEx_joint", "LWx_joint"))):
            if e in centres and w in centres:
                fl = np.linalg.norm(c_obs[:, c_frames.index(w)] - c_obs[:, c_frames.index(e)], axis=-1)
                if np.any(np.isfinite(fl)):
                    height = float(np.nanmedian(fl)) / _mmm_unit_length(side, "forearm")
                    break
    height = _check_height(height)
    dtype = _default_dtype()
    full = mmm_model(height, dtype=dtype).tree
    fit_joints = list(d["fit_joints"])
    for j in fit_joints:
        full.joint_index(j)
    frames = tuple(sorted(set(markers.values()) | set(c_frames) | set(d_frames)))
    for f in frames:
        full.frame_index(f)
    tree = reduced_tree(full, frames, fit_joints)
    fidx = jnp.asarray(np.array([frames.index(markers[m]) for m in m_names], dtype=np.int32))
    cidx = jnp.asarray(np.array([frames.index(c) for c in c_frames], dtype=np.int32))
    didx = jnp.asarray(np.array([frames.index(f) for f in d_frames], dtype=np.int32))
    daxis = jnp.asarray(np.array(d_axes).reshape(-1, 3), dtype)
    dy = jnp.asarray(d_obs, dtype)
    # a direction residual of 1 (unit vectors) weighs like 5 cm of marker error
    dw = jnp.full(len(d_frames), 0.05, dtype)
    jidx = jnp.asarray(np.array([tree.joint_index(j) for j in fit_joints], dtype=np.int32))
    lo, hi = np.asarray(tree.lower)[np.asarray(jidx)], np.asarray(tree.upper)[np.asarray(jidx)]
    lower = jnp.asarray(np.concatenate([np.full(6, -np.inf), lo]), dtype)
    upper = jnp.asarray(np.concatenate([np.full(6, np.inf), hi]), dtype)
    y = jnp.asarray(pos[:, m_cols], dtype)
    cy = jnp.asarray(c_obs, dtype)
    # start: upright, the model's first anchor on its observation in the first frame that has it
    anchor = c_obs[:, n_centres:] if shoulder else c_obs[:, :1]
    k0 = int(np.argmax(np.all(np.isfinite(anchor), axis=(1, 2))))
    zero_pos = np.asarray(frame_positions(tree, tree.zero_configuration(), frames))
    anchor_frames = c_frames[n_centres:] if shoulder else c_frames[:1]
    x0 = np.zeros(6 + len(fit_joints))
    x0[:3] = np.nanmean(anchor[k0] - zero_pos[[frames.index(f) for f in anchor_frames]], axis=0)
    # pass 1: joint centres and shoulder anchors, markers off, root held upright
    w_off = np.zeros(len(m_names))
    cw1 = np.r_[np.ones(n_centres), np.full(len(c_frames) - n_centres, 0.5)]
    offsets = jnp.zeros((len(m_names), 3), dtype)
    xs, rs = _fit_sequence_jit(tree, frames, fidx, offsets, y, jnp.asarray(w_off, dtype), cidx, cy,
                               jnp.asarray(cw1, dtype), didx, daxis, dy, dw, jidx, lower, upper, jnp.asarray(x0, dtype),
                               jnp.asarray(1e-3, dtype), jnp.asarray(1.0, dtype))  # fmt: skip
    # then: calibrate the markers in their segments, refit with markers and centres
    w_on = jnp.ones(len(m_names), dtype)
    cw2 = jnp.asarray(np.r_[np.full(n_centres, 2.0), np.zeros(len(c_frames) - n_centres)], dtype)
    for _ in range(int(rounds)):
        loc = np.asarray(_calibrate_jit(tree, frames, fidx, jidx, xs, y))
        offsets = jnp.asarray(np.nanmean(loc, axis=0), dtype)
        xs, rs = _fit_sequence_jit(tree, frames, fidx, offsets, y, w_on, cidx, cy, cw2, didx, daxis, dy, dw, jidx,
                                   lower, upper, xs[0], jnp.asarray(1e-3, dtype), jnp.asarray(1e-3, dtype))  # fmt: skip
    xs = np.asarray(xs)
    rm = np.asarray(rs)[:, : 3 * len(m_names)].reshape(n, -1, 3)
    seen = np.all(np.isfinite(pos[:, m_cols]), axis=-1)
    rms = np.sqrt(np.sum(np.sum(rm * rm, -1) * seen, -1) / np.maximum(seen.sum(-1), 1))
    motion = MMMMotion(
        name=name if name is not None else str(d.get("name", "markers")), joint_names=tuple(fit_joints),
        timestamps=np.arange(n) / _fps(recording.fps), root_position=xs[:, :3],
        root_rotation=np.asarray(root_rotation_rpy(axis_angle_to_matrix(jnp.asarray(xs[:, 3:6])))),
        joint_angles=xs[:, 6:], model=MMMModel(path="mmm.xml", processor="Winter", height=height),
    )  # fmt: skip
    motion = validate_mmm_motion(motion)
    motion = motion._replace(tcp_targets=tcp_targets_from_points(motion, arm_points, dtype))
    return MarkerFit(motion=motion, residual_rms=rms,
                     offsets={m: np.asarray(offsets[k]) for k, m in enumerate(m_names)})  # fmt: skip
