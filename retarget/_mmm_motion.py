"""MMM motion files: read and write the Master Motor Map motion XML, both forms.

The MMM (paper B, Sec. III) is the interface between capture systems and robots: a motion is the
root pose and the joint angles of the MMM reference model over time. Two XML forms exist
(mmm.humanoids.kit.edu, "MMM Data Format" and "[Legacy] MMM Data Format"):

* **v2.0** (``<MMM version="2.0">``): each ``<Motion>`` has a ``<Model path=...>`` (optionally
  with a ``<ModelProcessorConfig>``) and ``<Sensors>``; the ``ModelPose`` sensor holds
  ``<RootPosition>`` / ``<RootRotation>`` per ``<Measurement timestep=...>``, the ``Kinematic``
  sensor lists its joints in ``<Configuration>`` and holds ``<JointPosition>`` per measurement.
* **legacy** (``<MMM>``): each ``<Motion>`` has ``<Model><File>``, a sibling
  ``<ModelProcessorConfig>``, ``<JointOrder>`` and ``<MotionFrames>`` of ``<MotionFrame>`` with
  ``<Timestep>``, ``<RootPosition>``, ``<RootRotation>``, ``<JointPosition>`` and optionally
  ``<JointVelocity>`` / ``<JointAcceleration>``.

Units. Files store the root position in millimetres, angles in radians and time in seconds; an
:class:`MMMMotion` holds metres, radians and seconds. Millimetres become metres on the decimal
text ("914.742" -> float("914.742e-3"), the double nearest 0.914742 m) and metres are written as
their shortest decimal with the point moved, so the conversion is exact both ways. The model
processor's ``<Height>`` is the body height in metres and ``<Mass>`` the body mass in kg (the
Winter processor scales the height-normalised reference model, ``mmm.xml`` at 1000 mm, to that
height).

Root rotation. ``RootRotation`` is roll, pitch, yaw (rad) of the model root (pelvis) in the world,
``R = Rz(yaw) Ry(pitch) Rx(roll)``: rotations about the fixed world x, y, z axes in that order,
the URDF ``rpy`` convention. This is how MMMCore turns it into a pose (Simox
``MathTools::rpy2eigen4f(r, p, y)`` and SimoxUtility ``rpy_to_mat3f``, whose matrices have
``m(2,0) = -sin(p)``, ``m(1,0) = sin(y) cos(p)``, ``m(2,1) = cos(p) sin(r)``). The shared walking
motion agrees: yaw is the heading about the vertical z axis and the model's +y (forward, DESIGN.md)
points along the walking direction (``tests/retarget/test_mmm_motion.py``). See
:func:`root_rotation_matrix` and :func:`root_rotation_rpy`.

Designated TCP targets (paper B, Sec. V: the MMM extended by target positions of the tool centre
points) are written so that MMM tools that do not know them skip them:

* v2.0: one extra sensor ``<Sensor type="TCPTarget" version="1.0">`` whose ``<Configuration>``
  lists ``<Target name="..."/>`` and whose measurements hold ``<TargetPosition name="...">x y
  z</TargetPosition>`` in mm, at the same timesteps as the other sensors. MMMCore loads sensors
  through type plug-ins; a type without a plug-in is not one of its standard sensors (we could not
  run MMMCore here to confirm that it only warns).
* legacy: ``<TCPTarget name="...">x y z</TCPTarget>`` (mm) inside each ``<MotionFrame>``, the
  extension point the legacy format documents for custom per-frame data.

Everything else in a file is kept in :attr:`MMMMotion.extra` and written back, so read -> write
-> read is lossless (bit-identical arrays) in the same format; see :class:`MMMMotion` for the keys.
"""

from __future__ import annotations

import difflib
import math
import os
import pathlib
import tempfile
import xml.etree.ElementTree as ET
from collections.abc import Mapping, Sequence
from types import MappingProxyType
from typing import Any, NamedTuple

import numpy as np
from jaxtyping import Array, ArrayLike, Float

from kinematics import euler_to_matrix, matrix_to_euler

from ._xml import (
    attrs,
    float_token,
    float_tokens,
    frame_values,
    parse_number,
    raw_xml,
    read_xml_root,
    scaled_tokens,
    text,
)


MM_PER_M = 1000.0
"""Millimetres per metre: positions in MMM files are mm, an :class:`MMMMotion` holds metres
(converted on the decimal text, exactly: "914.742" mm is float("0.914742") m)."""
_MM_EXP = 3  # mm = m * 10**3

ROOT_ROTATION_CONVENTION = "rpy"
"""``root_rotation`` is (roll, pitch, yaw) in rad with R = Rz(yaw) Ry(pitch) Rx(roll), the
fixed-axis x-y-z convention of Simox/MMMCore (``MathTools::rpy2eigen4f``); see
:func:`root_rotation_matrix`."""

MMM_FORMATS = ("2.0", "legacy")
"""The two MMM motion XML forms :func:`read_mmm` reads and :func:`write_mmm` writes."""

TCP_TARGET_SENSOR_TYPE = "TCPTarget"
"""Sensor type (v2.0) and per-frame element name (legacy) of the designated TCP targets."""

_KNOWN_LEGACY_FRAME = frozenset(
    {"Timestep", "RootPosition", "RootRotation", "JointPosition", "JointVelocity",
     "JointAcceleration", TCP_TARGET_SENSOR_TYPE}
)  # fmt: skip


class MMMModel(NamedTuple):
    """The model a motion refers to, as given in the file (``None`` where the file has none)."""

    path: str | None = None
    """Model file as written in the file (v2.0 ``<Model path>``, legacy ``<Model><File>``),
    usually relative to the motion file, e.g. ``../../Models/Winter/mmm.xml``."""
    processor: str | None = None
    """``<ModelProcessorConfig type>``, e.g. ``"Winter"`` (scales the reference model)."""
    height: float | None = None
    """Body height in metres (``<Height>`` of the model processor)."""
    mass: float | None = None
    """Body mass in kg (``<Mass>`` of the model processor)."""
    processor_extra: tuple[str, ...] = ()
    """Raw XML of the other children of ``<ModelProcessorConfig>`` (kept for writing back)."""
    model_extra: tuple[str, ...] = ()
    """Raw XML of the other children of ``<Model>`` (kept for writing back)."""


class MMMMotion(NamedTuple):
    """One MMM motion: root pose and named joint angles over time, SI units (the I/O boundary).

    ``extra`` keeps what the arrays do not, for a lossless round trip; its keys (all optional):
    ``"mmm_attrib"`` (attributes of ``<MMM>`` other than ``version``, e.g. the recording
    ``name``), ``"motion_attrib"`` (attributes of ``<Motion>`` other than ``name``, e.g.
    ``synchronized``), ``"model_pose_sensor"`` (attributes of the v2.0 ModelPose ``<Sensor>``),
    ``"kinematic_sensors"`` (per v2.0 Kinematic sensor: (attributes, number of joints), their joints
    are concatenated in ``joint_names``), ``"sensors"`` (raw XML of other v2.0 sensors),
    ``"elements"`` (raw XML of other children of ``<Motion>``, e.g. legacy ``<Comments>``),
    ``"frame_elements"`` (per legacy frame, raw XML of its other children), ``"joint_velocities"``
    and ``"joint_accelerations"`` (legacy, [T, J] in rad/s and rad/s^2), ``"has_root_pose"``
    (False when the file has no root pose: ``root_position`` and ``root_rotation`` are then zeros
    and are not written).
    """

    name: str
    """``<Motion name>`` ("" when absent)."""
    joint_names: tuple[str, ...]
    """MMM joint names, in the order of the columns of ``joint_angles``."""
    timestamps: Float[np.ndarray, " T"]
    """Time of each frame in seconds, strictly increasing."""
    root_position: Float[np.ndarray, "T 3"]
    """Model root (pelvis) position in the world, metres."""
    root_rotation: Float[np.ndarray, "T 3"]
    """Model root orientation (roll, pitch, yaw) in rad, :data:`ROOT_ROTATION_CONVENTION`."""
    joint_angles: Float[np.ndarray, "T J"]
    """Joint values in radians."""
    model: MMMModel = MMMModel()
    """Model file, processor, body height (m) and mass (kg)."""
    tcp_targets: Mapping[str, Float[np.ndarray, "T 3"]] = MappingProxyType({})
    """Designated TCP target positions in the world, metres, by name (paper B extension)."""
    format: str = "2.0"
    """``"2.0"`` or ``"legacy"``: the form the motion was read from (written in by default)."""
    extra: Mapping[str, Any] = MappingProxyType({})
    """Everything else in the file, for a lossless round trip (keys above)."""


# ----------------------------------------------------------------------------- root rotation


def root_rotation_matrix(rpy: Float[ArrayLike, "*batch 3"]) -> Float[Array, "*batch 3 3"]:
    """Rotation matrix of an MMM ``RootRotation``: R = Rz(yaw) Ry(pitch) Rx(roll).

    Args:
        rpy: (roll, pitch, yaw) in rad, as in :attr:`MMMMotion.root_rotation`.

    Returns:
        The rotation of the model root frame in the world frame (jittable, differentiable).
    """
    return euler_to_matrix(rpy, "xyz", intrinsic=False)


def root_rotation_rpy(r: Float[ArrayLike, "*batch 3 3"]) -> Float[Array, "*batch 3"]:
    """Inverse of :func:`root_rotation_matrix`: (roll, pitch, yaw) with pitch in [-pi/2, pi/2]."""
    return matrix_to_euler(r, "xyz", intrinsic=False)


def root_transforms(motion: MMMMotion) -> Float[np.ndarray, "T 4 4"]:
    """World-from-root homogeneous transforms of a motion (metres), float64 NumPy.

    The same R = Rz(yaw) Ry(pitch) Rx(roll) as :func:`root_rotation_matrix`, in NumPy float64
    whatever JAX's precision setting.
    """
    m = validate_mmm_motion(motion)
    roll, pitch, yaw = m.root_rotation.T
    rx, ry, rz = (np.zeros((len(roll), 3, 3)) for _ in range(3))
    rx[:, 0, 0] = ry[:, 1, 1] = rz[:, 2, 2] = 1.0
    rx[:, 1, 1] = rx[:, 2, 2] = np.cos(roll)
    rx[:, 2, 1], rx[:, 1, 2] = np.sin(roll), -np.sin(roll)
    ry[:, 0, 0] = ry[:, 2, 2] = np.cos(pitch)
    ry[:, 0, 2], ry[:, 2, 0] = np.sin(pitch), -np.sin(pitch)
    rz[:, 0, 0] = rz[:, 1, 1] = np.cos(yaw)
    rz[:, 1, 0], rz[:, 0, 1] = np.sin(yaw), -np.sin(yaw)
    out = np.zeros((len(m.timestamps), 4, 4))
    out[:, :3, :3] = rz @ ry @ rx
    out[:, :3, 3] = m.root_position
    out[:, 3, 3] = 1.0
    return out


# ----------------------------------------------------------------------------- validation


def _as_array(value: Any, shape: tuple[int, ...], what: str) -> np.ndarray:
    try:
        arr = np.array(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise ValueError(f"MMMMotion.{what} must be a numeric array") from None
    if arr.shape != shape:
        raise ValueError(f"MMMMotion.{what} must have shape {shape}, got {arr.shape}")
    bad = np.argwhere(~np.isfinite(arr))
    if len(bad):
        raise ValueError(
            f"MMMMotion.{what} must be finite, got {arr[tuple(bad[0])]} at frame {int(bad[0][0])}"
        )
    return arr


def validate_mmm_motion(motion: MMMMotion) -> MMMMotion:
    """Check a motion's shapes, names and values; return it with float64 NumPy arrays.

    Use it where a motion is built by hand (converters) before writing or retargeting it.

    Args:
        motion: the motion.

    Returns:
        A copy with ``joint_names`` a tuple, arrays float64 NumPy, ``tcp_targets`` a dict.

    Raises:
        ValueError: naming the field and the shape or value that is wrong.
    """
    if not isinstance(motion, MMMMotion):
        raise ValueError(f"expected an MMMMotion, got {type(motion).__name__}")
    if not isinstance(motion.name, str):
        raise ValueError(f"MMMMotion.name must be a string, got {type(motion.name).__name__}")
    names = tuple(motion.joint_names)
    for n in names:
        if not isinstance(n, str) or not n:
            raise ValueError(f"MMMMotion.joint_names must be non-empty strings, got {n!r}")
    seen: set[str] = set()
    dups = sorted({n for n in names if n in seen or seen.add(n)})
    if dups:
        raise ValueError(f"MMMMotion.joint_names must be unique, repeated: {', '.join(dups)}")
    t = np.array(motion.timestamps, dtype=np.float64)
    if t.ndim != 1 or len(t) == 0:
        raise ValueError(f"MMMMotion.timestamps must be a non-empty 1-D array, got {t.shape}")
    t = _as_array(t, t.shape, "timestamps")
    steps = np.diff(t)
    if np.any(steps <= 0):
        k = int(np.argmax(steps <= 0))
        raise ValueError(
            f"MMMMotion.timestamps must be strictly increasing, frame {k + 1} has "
            f"{float(t[k + 1])} after {float(t[k])}"
        )
    n = len(t)
    pos = _as_array(motion.root_position, (n, 3), "root_position")
    rot = _as_array(motion.root_rotation, (n, 3), "root_rotation")
    q = _as_array(motion.joint_angles, (n, len(names)), "joint_angles")
    tcp = {}
    for key, val in dict(motion.tcp_targets).items():
        if not isinstance(key, str) or not key:
            raise ValueError(f"MMMMotion.tcp_targets names must be non-empty strings, got {key!r}")
        tcp[key] = _as_array(val, (n, 3), f"tcp_targets[{key!r}]")
    if motion.format not in MMM_FORMATS:
        raise ValueError(f"MMMMotion.format must be one of {MMM_FORMATS}, got {motion.format!r}")
    if not isinstance(motion.model, MMMModel):
        raise ValueError(f"MMMMotion.model must be an MMMModel, got {type(motion.model).__name__}")
    for field in ("height", "mass"):
        v = getattr(motion.model, field)
        if v is not None and not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
            raise ValueError(
                f"MMMMotion.model.{field} must be a positive number or None, got {v!r}"
            )
    extra = dict(motion.extra)
    for key in ("joint_velocities", "joint_accelerations"):
        if key in extra:
            extra[key] = _as_array(extra[key], (n, len(names)), f"extra[{key!r}]")
    if "frame_elements" in extra and len(extra["frame_elements"]) != n:
        raise ValueError(
            f"MMMMotion.extra['frame_elements'] must have one entry per frame ({n}), "
            f"got {len(extra['frame_elements'])}"
        )
    return motion._replace(
        joint_names=names, timestamps=t, root_position=pos, root_rotation=rot, joint_angles=q,
        tcp_targets=tcp, extra=extra,
    )  # fmt: skip


# ----------------------------------------------------------------------------- reading


def _motion_elements(root: ET.Element, source: str) -> list[ET.Element]:
    if root.tag != "MMM":
        raise ValueError(
            f"{source}: not an MMM motion file: the root element is <{root.tag}>, expected <MMM>"
        )
    motions = root.findall("Motion")
    if not motions:
        raise ValueError(f"{source}: the <MMM> element has no <Motion>")
    return motions


def list_mmm_motions(path: str | os.PathLike) -> tuple[str, ...]:
    """Names of the ``<Motion>`` elements of an MMM file, in file order ("" for unnamed ones)."""
    root = read_xml_root(path, what="MMM motion file")
    return tuple(m.get("name", "") for m in _motion_elements(root, str(path)))


def _motion_format(motion_el: ET.Element, root: ET.Element, where: str) -> str:
    if motion_el.find("Sensors") is not None:
        return "2.0"
    if motion_el.find("MotionFrames") is not None or motion_el.find("JointOrder") is not None:
        return "legacy"
    if root.get("version", "").startswith("2"):
        return "2.0"
    raise ValueError(
        f"{where}: not an MMM motion: no <Sensors> (MMM 2.0) and no <MotionFrames> (legacy MMM)"
    )


def _read_processor(el: ET.Element | None, where: str) -> dict[str, Any]:
    if el is None:
        return {}
    out: dict[str, Any] = {"processor": el.get("type"), "processor_extra": []}
    for child in el:
        if child.tag in ("Height", "Mass") and child.tag.lower() not in out:
            out[child.tag.lower()] = parse_number(
                child.text, where=where, field=f"ModelProcessorConfig/{child.tag}"
            )
        else:
            out["processor_extra"].append(raw_xml(child))
    out["processor_extra"] = tuple(out["processor_extra"])
    return out


def _read_model(motion_el: ET.Element, fmt: str, where: str) -> MMMModel:
    model_el = motion_el.find("Model")
    info: dict[str, Any] = {}
    model_extra = []
    if model_el is not None:
        if fmt == "2.0" and model_el.get("path") is not None:
            info["path"] = model_el.get("path")
        for child in model_el:
            if fmt == "legacy" and child.tag == "File" and "path" not in info:
                info["path"] = (child.text or "").strip()
            elif fmt == "2.0" and child.tag == "ModelProcessorConfig" and "processor" not in info:
                info.update(_read_processor(child, where))
            else:
                model_extra.append(raw_xml(child))
    if fmt == "legacy":
        info.update(_read_processor(motion_el.find("ModelProcessorConfig"), where))
    return MMMModel(**info, model_extra=tuple(model_extra))


def _timesteps(values: list[str | None], where: str, label: str) -> np.ndarray:
    return np.array(
        [parse_number(v, where=where, field=f"{label} {i}: timestep")
         for i, v in enumerate(values)],
        dtype=np.float64,
    )  # fmt: skip


def _time_order(t: np.ndarray, where: str) -> np.ndarray | None:
    """Permutation sorting frames by time (None if already sorted); error on repeated times."""
    if np.all(np.diff(t) > 0):
        return None
    order = np.argsort(t, kind="stable")
    ts = t[order]
    dup = np.flatnonzero(np.diff(ts) == 0)
    if len(dup):
        raise ValueError(f"{where}: timestep {float(ts[dup[0]])} occurs more than once")
    return order


def _tcp_from_measurements(
    measurements: Sequence[ET.Element], tag: str, names: Sequence[str], where: str, label: str
) -> dict[str, np.ndarray]:
    per_name: dict[str, list[str | None]] = {n: [] for n in names}
    for i, m in enumerate(measurements):
        got = {}
        for el in m.findall(tag):
            n = el.get("name")
            if n not in per_name:
                raise ValueError(f"{where}: {label} {i}: {tag} with unknown target name {n!r}")
            if n in got:
                raise ValueError(f"{where}: {label} {i}: {tag} {n!r} given twice")
            got[n] = el.text
        missing = [n for n in names if n not in got]
        if missing:
            raise ValueError(f"{where}: {label} {i}: no {tag} for {', '.join(missing)}")
        for n in names:
            per_name[n].append(got[n])
    return {
        n: frame_values(
            v, 3, where=where, field=f"{tag} {n!r}", frame_label=label, exponent=-_MM_EXP
        )
        for n, v in per_name.items()
    }


def _read_v2(motion_el: ET.Element, where: str) -> dict[str, Any]:
    extra: dict[str, Any] = {}
    pose_el = None
    kin_els: list[ET.Element] = []
    tcp_el = None
    other_sensors = []
    sensors_el = motion_el.find("Sensors")
    for s in [] if sensors_el is None else sensors_el:
        kind = s.get("type") if s.tag == "Sensor" else None
        if kind == "ModelPose" and pose_el is None:
            pose_el = s
        elif kind == "Kinematic":
            kin_els.append(s)
        elif kind == TCP_TARGET_SENSOR_TYPE and tcp_el is None:
            tcp_el = s
        else:
            other_sensors.append(raw_xml(s))
    if pose_el is None and not kin_els:
        raise ValueError(f"{where}: the motion has neither a ModelPose nor a Kinematic sensor")
    others = [raw_xml(c) for c in motion_el if c.tag not in ("Model", "Sensors")]
    if other_sensors:
        extra["sensors"] = tuple(other_sensors)
    if others:
        extra["elements"] = tuple(others)

    def measurements(sensor: ET.Element, label: str, expected: set[str]) -> list[ET.Element]:
        data = sensor.find("Data")
        ms = [] if data is None else data.findall("Measurement")
        if not ms:
            raise ValueError(f"{where}: {label} sensor has no <Data><Measurement>")
        unknown = sorted({c.tag for m in ms for c in m} - expected)
        if unknown:
            raise ValueError(
                f"{where}: {label} sensor measurements contain unsupported elements "
                f"{', '.join('<' + u + '>' for u in unknown)}"
            )
        return ms

    times: list[tuple[str, np.ndarray]] = []
    out: dict[str, Any] = {}
    if pose_el is not None:
        ms = measurements(pose_el, "ModelPose", {"RootPosition", "RootRotation"})
        label = "ModelPose measurement"
        times.append(("ModelPose", _timesteps([m.get("timestep") for m in ms], where, label)))
        out["root_position"] = frame_values(
            [m.findtext("RootPosition") for m in ms], 3, where=where, field="RootPosition",
            frame_label=label, exponent=-_MM_EXP,
        )  # fmt: skip
        out["root_rotation"] = frame_values(
            [m.findtext("RootRotation") for m in ms], 3, where=where, field="RootRotation",
            frame_label=label,
        )  # fmt: skip
        extra["model_pose_sensor"] = dict(pose_el.attrib)
    else:
        extra["has_root_pose"] = False
    names: list[str] = []
    blocks = []
    kin_info = []
    for k, s in enumerate(kin_els):
        label = f"Kinematic sensor {k}" if len(kin_els) > 1 else "Kinematic"
        config = s.find("Configuration")
        joints = [] if config is None else [j.get("name") for j in config.findall("Joint")]
        if not joints or any(not j for j in joints):
            raise ValueError(f"{where}: {label} sensor needs <Configuration><Joint name=.../>")
        ms = measurements(s, label, {"JointPosition"})
        mlabel = f"{label} measurement"
        times.append((label, _timesteps([m.get("timestep") for m in ms], where, mlabel)))
        blocks.append(frame_values(
            [m.findtext("JointPosition") for m in ms], len(joints), where=where,
            field="JointPosition", frame_label=mlabel,
        ))  # fmt: skip
        names += joints
        kin_info.append((dict(s.attrib), len(joints)))
    if len(kin_els) > 1:
        extra["kinematic_sensors"] = tuple(kin_info)
    tcp: dict[str, np.ndarray] = {}
    if tcp_el is not None:
        config = tcp_el.find("Configuration")
        tnames = [] if config is None else [e.get("name") for e in config.findall("Target")]
        if not tnames or any(not n for n in tnames) or len(set(tnames)) != len(tnames):
            raise ValueError(
                f"{where}: {TCP_TARGET_SENSOR_TYPE} sensor needs unique <Target name=.../>"
            )
        ms = measurements(tcp_el, TCP_TARGET_SENSOR_TYPE, {"TargetPosition"})
        label = f"{TCP_TARGET_SENSOR_TYPE} measurement"
        tcp_t = _timesteps([m.get("timestep") for m in ms], where, label)
        times.append((TCP_TARGET_SENSOR_TYPE, tcp_t))
        tcp = _tcp_from_measurements(ms, "TargetPosition", tnames, where, label)

    orders = [_time_order(ti, f"{where}: {label} sensor") for label, ti in times]
    ref_label, t = times[0]
    for label, other in times[1:]:
        if len(other) != len(t) or not np.array_equal(np.sort(other), np.sort(t)):
            raise ValueError(
                f"{where}: the {label} sensor has {len(other)} measurements at other timesteps "
                f"than the {ref_label} sensor ({len(t)}); one motion needs one time base"
            )
    for i, ((label, ti), order) in enumerate(zip(times, orders)):
        if order is None:
            continue
        if i == 0:
            t = ti[order]
        if label == "ModelPose":
            out["root_position"], out["root_rotation"] = (
                out["root_position"][order], out["root_rotation"][order])
        elif label == TCP_TARGET_SENSOR_TYPE:
            tcp = {n: v[order] for n, v in tcp.items()}
        else:
            k = i - (pose_el is not None)
            blocks[k] = blocks[k][order]
    n = len(t)
    out.setdefault("root_position", np.zeros((n, 3)))
    out.setdefault("root_rotation", np.zeros((n, 3)))
    out["joint_angles"] = np.concatenate(blocks, axis=1) if blocks else np.zeros((n, 0))
    out.update(timestamps=t, joint_names=tuple(names), tcp_targets=tcp, extra=extra)
    return out


def _read_legacy(motion_el: ET.Element, where: str) -> dict[str, Any]:
    extra: dict[str, Any] = {}
    order_el = motion_el.find("JointOrder")
    names = [] if order_el is None else [j.get("name") for j in order_el.findall("Joint")]
    if any(not n for n in names):
        raise ValueError(f"{where}: a <JointOrder><Joint> has no name")
    frames_el = motion_el.find("MotionFrames")
    frames = [] if frames_el is None else frames_el.findall("MotionFrame")
    if not frames:
        raise ValueError(f"{where}: the motion has no <MotionFrames><MotionFrame>")
    others = [
        raw_xml(c) for c in motion_el
        if c.tag not in ("Model", "ModelProcessorConfig", "JointOrder", "MotionFrames")
    ]  # fmt: skip
    if others:
        extra["elements"] = tuple(others)
    label = "frame"
    fields: dict[str, list[str | None]] = {k: [] for k in _KNOWN_LEGACY_FRAME}
    frame_extra = []
    tcp_elems = []
    for i, f in enumerate(frames):
        rest = []
        seen = set()
        for c in f:
            if c.tag == TCP_TARGET_SENSOR_TYPE:
                continue
            if c.tag in _KNOWN_LEGACY_FRAME and c.tag not in seen:
                seen.add(c.tag)
                fields[c.tag].append(c.text or "")  # empty element: present, no values
            else:
                rest.append(raw_xml(c))
        for k in _KNOWN_LEGACY_FRAME - seen - {TCP_TARGET_SENSOR_TYPE}:
            fields[k].append(None)
        frame_extra.append(tuple(rest))
        tcp_elems.append(f)
    if any(frame_extra):
        extra["frame_elements"] = tuple(frame_extra)

    def present(field: str, required: bool) -> bool:
        vals = fields[field]
        have = [v is not None for v in vals]
        if not any(have):
            if required:
                raise ValueError(f"{where}: {label} 0 has no <{field}>")
            return False
        if not all(have):
            i = have.index(False)
            raise ValueError(f"{where}: {label} {i} has no <{field}> (other frames have one)")
        return True

    present("Timestep", True)
    t = np.array(
        [parse_number(v, where=where, field=f"{label} {i}: Timestep")
         for i, v in enumerate(fields["Timestep"])]
    )  # fmt: skip
    out: dict[str, Any] = {}
    n = len(frames)
    if present("RootPosition", False) | present("RootRotation", False):
        for key in ("RootPosition", "RootRotation"):
            present(key, True)
        out["root_position"] = frame_values(
            fields["RootPosition"], 3, where=where, field="RootPosition", frame_label=label,
            exponent=-_MM_EXP,
        )  # fmt: skip
        out["root_rotation"] = frame_values(
            fields["RootRotation"], 3, where=where, field="RootRotation", frame_label=label
        )
    else:
        extra["has_root_pose"] = False
        out["root_position"] = np.zeros((n, 3))
        out["root_rotation"] = np.zeros((n, 3))
    if names:
        present("JointPosition", True)
    if present("JointPosition", False) and not names:
        raise ValueError(f"{where}: frames have <JointPosition> but the motion has no <JointOrder>")
    out["joint_angles"] = (
        frame_values(fields["JointPosition"], len(names), where=where, field="JointPosition",
                     frame_label=label)
        if names else np.zeros((n, 0))
    )  # fmt: skip
    for key, field in (("joint_velocities", "JointVelocity"),
                       ("joint_accelerations", "JointAcceleration")):  # fmt: skip
        if present(field, False):
            extra[key] = frame_values(
                fields[field], len(names), where=where, field=field, frame_label=label
            )
    tcp: dict[str, np.ndarray] = {}
    first = [e.get("name") for e in tcp_elems[0].findall(TCP_TARGET_SENSOR_TYPE)]
    if any(f.find(TCP_TARGET_SENSOR_TYPE) is not None for f in tcp_elems):
        if not first or any(not n for n in first) or len(set(first)) != len(first):
            raise ValueError(
                f"{where}: {label} 0 needs unique named <{TCP_TARGET_SENSOR_TYPE} name=...>"
            )
        tcp = _tcp_from_measurements(tcp_elems, TCP_TARGET_SENSOR_TYPE, first, where, label)
    order = _time_order(t, where)
    if order is not None:
        t = t[order]
        for key in ("root_position", "root_rotation", "joint_angles"):
            out[key] = out[key][order]
        tcp = {k: v[order] for k, v in tcp.items()}
        for key in ("joint_velocities", "joint_accelerations"):
            if key in extra:
                extra[key] = extra[key][order]
        if "frame_elements" in extra:
            extra["frame_elements"] = tuple(extra["frame_elements"][i] for i in order)
    out.update(timestamps=t, joint_names=tuple(names), tcp_targets=tcp, extra=extra)
    return out


def read_mmm(path: str | os.PathLike, *, motion: int | str = 0) -> MMMMotion:
    """Read one motion of an MMM motion file (v2.0 or legacy, detected from its structure).

    Args:
        path: the XML file.
        motion: which ``<Motion>`` element: its index in the file or its ``name`` (see
            :func:`list_mmm_motions`); the first by default.

    Returns:
        The motion in SI units (positions m, angles rad, time s), frames in time order.

    Raises:
        FileNotFoundError: the file does not exist.
        ValueError: the file is empty, not XML, not an MMM motion, or a frame is malformed (the
            message names the file, the motion, the frame index and the counts or the value).
    """
    source = str(path)
    root = read_xml_root(path, what="MMM motion file")
    motions = _motion_elements(root, source)
    names = [m.get("name", "") for m in motions]
    if isinstance(motion, str):
        if motion not in names:
            raise ValueError(
                f"{source}: no motion named {motion!r}; the file has {', '.join(map(repr, names))}"
            )
        index = names.index(motion)
    elif isinstance(motion, (int, np.integer)) and not isinstance(motion, bool):
        if not -len(motions) <= motion < len(motions):
            raise ValueError(
                f"{source}: motion index {motion} out of range, the file has {len(motions)} "
                f"motion(s)"
            )
        index = int(motion) % len(motions)
    else:
        raise ValueError(f"motion must be an index or a name, got {motion!r}")
    el = motions[index]
    where = f"{source}: motion {names[index]!r}" if names[index] else f"{source}: motion {index}"
    fmt = _motion_format(el, root, where)
    data = _read_v2(el, where) if fmt == "2.0" else _read_legacy(el, where)
    joints = data["joint_names"]
    repeated = sorted({j for j in joints if joints.count(j) > 1})
    if repeated:
        raise ValueError(f"{where}: joint names must be unique, repeated: {', '.join(repeated)}")
    extra = data.pop("extra")
    root_attrib = {k: v for k, v in root.attrib.items() if k != "version"}
    motion_attrib = {k: v for k, v in el.attrib.items() if k != "name"}
    if root_attrib:
        extra["mmm_attrib"] = root_attrib
    if motion_attrib:
        extra["motion_attrib"] = motion_attrib
    return MMMMotion(
        name=names[index], model=_read_model(el, fmt, where), format=fmt, extra=extra, **data
    )


# ----------------------------------------------------------------------------- writing


def _processor_xml(model: MMMModel, indent: str) -> list[str]:
    if model.processor is None and model.height is None and model.mass is None \
            and not model.processor_extra:  # fmt: skip
        return []
    a = {} if model.processor is None else {"type": model.processor}
    lines = [f"{indent}<ModelProcessorConfig{attrs(a)}>"]
    if model.height is not None:
        lines.append(f"{indent}\t<Height>{float_token(model.height)}</Height>")
    if model.mass is not None:
        lines.append(f"{indent}\t<Mass>{float_token(model.mass)}</Mass>")
    lines += [f"{indent}\t{raw}" for raw in model.processor_extra]
    lines.append(f"{indent}</ModelProcessorConfig>")
    return lines


def _motion_attrs(m: MMMMotion) -> str:
    a = {"name": m.name} if m.name else {}
    a.update(m.extra.get("motion_attrib", {}))
    return attrs(a)


def _v2_motion_xml(m: MMMMotion) -> list[str]:
    ts = [float_token(v) for v in m.timestamps]
    lines = [f"\t<Motion{_motion_attrs(m)}>"]
    model = m.model
    proc = _processor_xml(model, "\t\t\t")
    if model.path is not None or proc or model.model_extra:
        a = {} if model.path is None else {"path": model.path}
        lines.append(f"\t\t<Model{attrs(a)}>")
        lines += proc + [f"\t\t\t{raw}" for raw in model.model_extra]
        lines.append("\t\t</Model>")
    lines.append("\t\t<Sensors>")
    if m.extra.get("has_root_pose", True):
        a = m.extra.get("model_pose_sensor", {"type": "ModelPose", "version": "1.0"})
        lines += [f"\t\t\t<Sensor{attrs(a)}>", "\t\t\t\t<Configuration/>", "\t\t\t\t<Data>"]
        for i, t in enumerate(ts):
            lines += [
                f'\t\t\t\t\t<Measurement timestep="{t}">',
                f"\t\t\t\t\t\t<RootPosition>{scaled_tokens(m.root_position[i], _MM_EXP)}"
                "</RootPosition>",
                f"\t\t\t\t\t\t<RootRotation>{float_tokens(m.root_rotation[i])}</RootRotation>",
                "\t\t\t\t\t</Measurement>",
            ]
        lines += ["\t\t\t\t</Data>", "\t\t\t</Sensor>"]
    groups = m.extra.get("kinematic_sensors")
    if not groups or sum(g[1] for g in groups) != len(m.joint_names):
        groups = (({"type": "Kinematic", "version": "1.0"}, len(m.joint_names)),)
    start = 0
    for attrib, count in groups:
        if count == 0:
            continue
        joints = m.joint_names[start : start + count]
        q = m.joint_angles[:, start : start + count]
        start += count
        lines += [f"\t\t\t<Sensor{attrs(attrib)}>", "\t\t\t\t<Configuration>"]
        lines += [f"\t\t\t\t\t<Joint{attrs({'name': j})}/>" for j in joints]
        lines += ["\t\t\t\t</Configuration>", "\t\t\t\t<Data>"]
        for i, t in enumerate(ts):
            lines += [
                f'\t\t\t\t\t<Measurement timestep="{t}">',
                f"\t\t\t\t\t\t<JointPosition>{float_tokens(q[i])}</JointPosition>",
                "\t\t\t\t\t</Measurement>",
            ]
        lines += ["\t\t\t\t</Data>", "\t\t\t</Sensor>"]
    if m.tcp_targets:
        a = {
            "type": TCP_TARGET_SENSOR_TYPE,
            "version": "1.0",
            "description": "designated TCP target positions (mm) for retargeting (jaxmocap)",
        }
        lines += [f"\t\t\t<Sensor{attrs(a)}>", "\t\t\t\t<Configuration>"]
        lines += [f"\t\t\t\t\t<Target{attrs({'name': k})}/>" for k in m.tcp_targets]
        lines += ["\t\t\t\t</Configuration>", "\t\t\t\t<Data>"]
        for i, t in enumerate(ts):
            lines.append(f'\t\t\t\t\t<Measurement timestep="{t}">')
            lines += [
                f"\t\t\t\t\t\t<TargetPosition{attrs({'name': k})}>"
                f"{scaled_tokens(v[i], _MM_EXP)}</TargetPosition>"
                for k, v in m.tcp_targets.items()
            ]
            lines.append("\t\t\t\t\t</Measurement>")
        lines += ["\t\t\t\t</Data>", "\t\t\t</Sensor>"]
    lines += [f"\t\t\t{raw}" for raw in m.extra.get("sensors", ())]
    lines.append("\t\t</Sensors>")
    lines += [f"\t\t{raw}" for raw in m.extra.get("elements", ())]
    lines.append("\t</Motion>")
    return lines


def _legacy_motion_xml(m: MMMMotion) -> list[str]:
    lines = [f"\t<Motion{_motion_attrs(m)}>"]
    model = m.model
    if model.path is not None or model.model_extra:
        lines.append("\t\t<Model>")
        if model.path is not None:
            lines.append(f"\t\t\t<File>{text(model.path)}</File>")
        lines += [f"\t\t\t{raw}" for raw in model.model_extra]
        lines.append("\t\t</Model>")
    lines += _processor_xml(model, "\t\t")
    lines += [f"\t\t{raw}" for raw in m.extra.get("elements", ())]
    if m.joint_names:
        lines.append("\t\t<JointOrder>")
        lines += [f"\t\t\t<Joint{attrs({'name': j})}/>" for j in m.joint_names]
        lines.append("\t\t</JointOrder>")
    lines.append("\t\t<MotionFrames>")
    root = m.extra.get("has_root_pose", True)
    vel = m.extra.get("joint_velocities")
    acc = m.extra.get("joint_accelerations")
    frame_extra = m.extra.get("frame_elements")
    for i, t in enumerate(m.timestamps):
        lines += ["\t\t\t<MotionFrame>", f"\t\t\t\t<Timestep>{float_token(t)}</Timestep>"]
        if root:
            lines += [
                f"\t\t\t\t<RootPosition>{scaled_tokens(m.root_position[i], _MM_EXP)}"
                "</RootPosition>",
                f"\t\t\t\t<RootRotation>{float_tokens(m.root_rotation[i])}</RootRotation>",
            ]
        if m.joint_names:
            lines.append(f"\t\t\t\t<JointPosition>{float_tokens(m.joint_angles[i])}</JointPosition>")
            if vel is not None:
                lines.append(f"\t\t\t\t<JointVelocity>{float_tokens(vel[i])}</JointVelocity>")
            if acc is not None:
                lines.append(
                    f"\t\t\t\t<JointAcceleration>{float_tokens(acc[i])}</JointAcceleration>"
                )
        lines += [
            f"\t\t\t\t<{TCP_TARGET_SENSOR_TYPE}{attrs({'name': k})}>"
            f"{scaled_tokens(v[i], _MM_EXP)}</{TCP_TARGET_SENSOR_TYPE}>"
            for k, v in m.tcp_targets.items()
        ]
        if frame_extra is not None:
            lines += [f"\t\t\t\t{raw}" for raw in frame_extra[i]]
        lines.append("\t\t\t</MotionFrame>")
    lines += ["\t\t</MotionFrames>", "\t</Motion>"]
    return lines


def mmm_xml(motions: MMMMotion | Sequence[MMMMotion], *, format: str | None = None) -> str:
    """The MMM XML text of one motion or several (one ``<Motion>`` each), see :func:`write_mmm`."""
    items = [motions] if isinstance(motions, MMMMotion) else list(motions)
    if not items:
        raise ValueError("write_mmm needs at least one motion")
    items = [validate_mmm_motion(m) for m in items]
    fmt = items[0].format if format is None else format
    if fmt not in MMM_FORMATS:
        raise ValueError(f"format must be one of {MMM_FORMATS}, got {fmt!r}")
    root_attrib = {"version": "2.0"} if fmt == "2.0" else {}
    root_attrib.update(items[0].extra.get("mmm_attrib", {}))
    lines = ["<?xml version='1.0' encoding='UTF-8'?>", f"<MMM{attrs(root_attrib)}>"]
    for m in items:
        lines += _v2_motion_xml(m) if fmt == "2.0" else _legacy_motion_xml(m)
    lines.append("</MMM>")
    out = "\n".join(lines) + "\n"
    try:  # never write a file that does not parse (raw XML kept in extra comes from the user)
        ET.fromstring(out.encode("utf-8"))
    except ET.ParseError as err:
        raise ValueError(
            f"the MMM XML would not be well-formed ({err}); check the raw XML in MMMMotion.extra"
        ) from None
    return out


def write_mmm(
    motion: MMMMotion | Sequence[MMMMotion],
    path: str | os.PathLike,
    *,
    format: str | None = None,
    overwrite: bool = False,
) -> pathlib.Path:
    """Write one or several motions to an MMM motion XML file.

    Positions are written in mm, angles in rad, with the shortest decimals that read back to the
    same float64 (a read -> write -> read round trip is exact, and so is write -> read of any
    finite motion). Writing ``"2.0"`` drops what the
    v2.0 form has no place for: legacy joint velocities/accelerations and other per-frame legacy
    elements; writing ``"legacy"`` drops other v2.0 sensors (kept raw in ``extra["sensors"]``).

    Args:
        motion: an :class:`MMMMotion` or a sequence of them (one ``<Motion>`` each).
        path: the file to create.
        format: ``"2.0"`` or ``"legacy"``; default: the (first) motion's own ``format``.
        overwrite: replace an existing file (otherwise refuse).

    Returns:
        The path written.

    Raises:
        FileExistsError: the file exists and ``overwrite`` is False.
        FileNotFoundError: the folder does not exist.
        ValueError: the motion is malformed (:func:`validate_mmm_motion`) or ``format`` unknown.
    """
    p = pathlib.Path(path)
    if p.exists() and not overwrite:
        raise FileExistsError(f"{p} exists; pass overwrite=True to replace it")
    if not p.parent.is_dir():
        raise FileNotFoundError(f"cannot write {p}: the folder {p.parent} does not exist")
    if isinstance(motion, MMMMotion):
        items: list[MMMMotion] = [motion]
    else:
        items = list(motion)
    if format is not None and format not in MMM_FORMATS:
        raise ValueError(f"format must be one of {MMM_FORMATS}, got {format!r}")
    data = mmm_xml(items, format=format).encode("utf-8")
    if not overwrite:
        with open(p, "xb") as fh:  # exclusive: fails if the file appeared meanwhile
            fh.write(data)
        return p
    fd, tmp = tempfile.mkstemp(dir=p.parent, prefix=f".{p.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)  # mkstemp creates 0600; give the file the usual permissions
        os.replace(tmp, p)
    except BaseException:
        pathlib.Path(tmp).unlink(missing_ok=True)
        raise
    return p


# ----------------------------------------------------------------------------- editing


def _interp(t: np.ndarray, x: np.ndarray, new_t: np.ndarray, *, angles: bool) -> np.ndarray:
    """Linear interpolation along axis 0; angles are unwrapped first and, at each new time, put
    back in the 2 pi branch of the nearest original sample (original samples are kept exactly)."""
    if len(t) == 1:
        return np.repeat(x[:1], len(new_t), axis=0)
    idx = np.clip(np.searchsorted(t, new_t, side="right") - 1, 0, len(t) - 2)
    w = ((new_t - t[idx]) / (t[idx + 1] - t[idx]))[:, None]
    src = np.unwrap(x, axis=0) if angles else x
    out = src[idx] * (1.0 - w) + src[idx + 1] * w
    if angles:
        near = np.where(w < 0.5, idx[:, None], idx[:, None] + 1)
        ref = np.take_along_axis(x, np.broadcast_to(near, out.shape), axis=0)
        out = out - 2.0 * np.pi * np.round((out - ref) / (2.0 * np.pi))
    out = np.where(w == 0.0, x[idx], out)
    return np.where(w == 1.0, x[idx + 1], out)


def resample(motion: MMMMotion, fps: float) -> MMMMotion:
    """Resample a motion to ``fps`` frames per second by linear interpolation.

    Frames are at ``t0 + k / fps`` for ``t0 + k / fps <= t_end``. Joint angles and root rotation
    are interpolated after unwrapping (a step of more than pi between frames is taken as a wrap
    through +-pi, not a swing the long way round), each value in the 2 pi branch of the nearest
    original frame; root position, TCP targets and legacy joint velocities/accelerations
    linearly. Linear interpolation of roll-pitch-yaw is close to the rotation geodesic only for
    the small steps of a motion at tens of frames per second. Per-frame raw legacy elements
    cannot be interpolated and are dropped.

    Args:
        motion: the motion.
        fps: the new frame rate in Hz (> 0).

    Returns:
        The resampled motion; at new times that equal original ones the values are the originals.
    """
    m = validate_mmm_motion(motion)
    if isinstance(fps, bool) or not isinstance(fps, (int, float, np.floating, np.integer)) \
            or not math.isfinite(fps) or fps <= 0:  # fmt: skip
        raise ValueError(f"fps must be a positive finite number, got {fps!r}")
    t = m.timestamps
    n = int(math.floor((t[-1] - t[0]) * fps + 1e-9)) + 1
    new_t = t[0] + np.arange(n) / float(fps)
    extra = {k: v for k, v in m.extra.items() if k != "frame_elements"}
    for key in ("joint_velocities", "joint_accelerations"):
        if key in extra:
            extra[key] = _interp(t, extra[key], new_t, angles=False)
    return m._replace(
        timestamps=new_t,
        root_position=_interp(t, m.root_position, new_t, angles=False),
        root_rotation=_interp(t, m.root_rotation, new_t, angles=True),
        joint_angles=_interp(t, m.joint_angles, new_t, angles=True),
        tcp_targets={k: _interp(t, v, new_t, angles=False) for k, v in m.tcp_targets.items()},
        extra=extra,
    )


def select_joints(motion: MMMMotion, names: Sequence[str]) -> MMMMotion:
    """The motion restricted to the joints ``names``, in that order.

    Args:
        motion: the motion.
        names: MMM joint names, each present in ``motion.joint_names`` and each once.

    Returns:
        The motion with those columns of ``joint_angles`` (and of legacy velocities and
        accelerations); the grouping of v2.0 Kinematic sensors is dropped (written as one).

    Raises:
        ValueError: naming the unknown joints (with close matches) or the repeated ones.
    """
    m = validate_mmm_motion(motion)
    if isinstance(names, str):
        names = (names,)
    names = tuple(names)
    index = {n: i for i, n in enumerate(m.joint_names)}
    unknown = [n for n in names if n not in index]
    if unknown:
        hints = []
        for n in unknown:
            close = difflib.get_close_matches(str(n), m.joint_names, n=2)
            hint = f" (did you mean {' or '.join(map(repr, close))}?)" if close else ""
            hints.append(f"{n!r}{hint}")
        label = f"motion {m.name!r}" if m.name else "the motion"
        raise ValueError(f"unknown joint(s) for {label}: {', '.join(hints)}")
    seen: set[str] = set()
    dups = sorted({n for n in names if n in seen or seen.add(n)})
    if dups:
        raise ValueError(f"select_joints: repeated joint(s) {', '.join(dups)}")
    cols = np.array([index[n] for n in names], dtype=int)
    extra = {k: v for k, v in m.extra.items() if k != "kinematic_sensors"}
    for key in ("joint_velocities", "joint_accelerations"):
        if key in extra:
            extra[key] = extra[key][:, cols]
    return m._replace(joint_names=names, joint_angles=m.joint_angles[:, cols], extra=extra)
