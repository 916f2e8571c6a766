"""Simox XML robot descriptions -> :class:`KinematicTree`.

Simox (KIT H2T, the simulation toolbox of the ARMAR robots and of the MMM reference model) describes
a robot as a set of ``<RobotNode>`` elements linked by ``<Child name=...>`` and
``<ChildFromRobot><File>other.xml</File></ChildFromRobot>`` (which attaches the root node of another
robot file). Every node is a frame and, optionally, a joint. The semantics implemented here follow
the Simox sources (``BaseIO.cpp``, ``RobotIO.cpp``, ``RobotNodeRevolute.cpp``,
``RobotNodePrismatic.cpp``, ``DHParameter.h``):

* ``<Transform>`` holds any number of elements, composed left to right
  (``T = T * T_element``): ``<DH a d theta alpha>`` = Rz(theta) Tz(d) Tx(a) Rx(alpha);
  ``<Translation x y z>``; ``<RollPitchYaw roll pitch yaw>`` = Rz(yaw) Ry(pitch) Rx(roll);
  ``<Quaternion x y z w>``; ``<Matrix3x3>`` and ``<Matrix4x4>`` given by ``<row1 c1=...>``.
  Tag and attribute names are case-insensitive, as in Simox.
* Units: lengths are millimetres unless a ``unit``/``units``/``unitsLength`` attribute says
  ``m``/``meter``; DH angles are radians unless ``unitsAngle`` (or ``unit``/``units``) says
  ``degree``/``deg``; ``<RollPitchYaw>`` must name its angle unit (Simox throws otherwise).
* ``<Joint type="revolute|prismatic|fixed">``: the node's world pose is
  ``parentPose * localTransformation * AngleAxis(q + offset, axis)`` (revolute, ``<Axis>`` default
  local z, normalised) or
  ``parentPose * localTransformation * Translation((q + offset) * direction)`` (prismatic,
  ``<TranslationDirection>`` required, *not* normalised by Simox, so it must be a unit vector
  here). ``offset`` is folded into the fixed origin, so ``q`` keeps Simox's meaning.
* ``<Limits lo hi unit>`` must name its unit (degree/radian for revolute, mm/m for prismatic);
  ``limitless="true"`` makes a revolute joint unlimited. Without ``<Limits>`` Simox uses
  [-pi, pi] (for prismatic joints [-pi, pi] millimetres, kept here for fidelity).
  ``<MaxVelocity value unit...>`` (rad/s or m/s by default; negative = unknown) becomes the
  velocity limit.

Everything is converted to metres and radians in float64. Angles given in degrees that are whole
multiples of 90 get exact cosines and sines (0, +-1), so the frames of a model written in right
angles are exactly orthogonal and the generated URDF shows clean numbers.
"""

from __future__ import annotations

import math
import os
import pathlib
import re
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field

import jax.numpy as jnp
import numpy as np

from ._tree import KinematicTree
from ._urdf import rpy_to_matrix
from ._urdf_writer import axis_angle_matrix, matrix_to_rpy


_ANGLE_UNITS = {"radian": 1.0, "rad": 1.0, "degree": math.pi / 180.0, "deg": math.pi / 180.0}
_LENGTH_UNITS = {"mm": 1000.0, "millimeter": 1000.0, "m": 1.0, "meter": 1.0}  # divisors to metres
_TIME_UNITS = {
    "s": 1.0,
    "sec": 1.0,
    "second": 1.0,
    "min": 60.0,
    "minute": 60.0,
    "h": 3600.0,
    "hour": 3600.0,
}
_WEIGHT_UNITS = {"g", "gram", "kg", "kilogram", "t", "ton"}
_ROBOT_NODE_TAGS = {
    "visualization",
    "collisionmodel",
    "child",
    "childfromrobot",
    "joint",
    "physics",
    "transform",
    "sensor",
}
_ORTHONORMAL_TOL = 1e-3  # a Matrix3x3/4x4 further than this from a rotation is an error


# --------------------------------------------------------------------------- small helpers


def _where(file: pathlib.Path, node: str | None = None) -> str:
    return f"{file}" + (f", node {node!r}" if node is not None else "")


def _attr(el: ET.Element, name: str) -> str | None:
    """Case-insensitive attribute lookup (rapidxml ``first_attribute(name, 0, false)``)."""
    name = name.lower()
    for k, v in el.attrib.items():
        if k.lower() == name:
            return v
    return None


def _children(el: ET.Element, tag: str | None = None) -> list[ET.Element]:
    if tag is None:
        return [c for c in el if isinstance(c.tag, str)]
    return [c for c in el if isinstance(c.tag, str) and c.tag.lower() == tag]


def _float(el: ET.Element, name: str, where: str, default: float | None = None) -> float:
    v = _attr(el, name)
    if v is None:
        if default is None:
            raise ValueError(f"{where}: <{el.tag}> is missing the attribute {name!r}")
        return default
    try:
        value = float(v)
    except ValueError:
        raise ValueError(f"{where}: <{el.tag}> attribute {name}={v!r} is not a number") from None
    if not math.isfinite(value):
        raise ValueError(f"{where}: <{el.tag}> attribute {name}={v!r} is not a finite number")
    return value


def _unit_attr(el: ET.Element, kind: str) -> str | None:
    """The unit string Simox would use for ``kind`` ('angle', 'length' or 'any'), lower-cased."""
    names = ["unit", "units"] + {
        "angle": ["unitsAngle"],
        "length": ["unitsLength"],
        "any": ["unitsAngle", "unitsLength", "unitsWeight", "unitsTime"],
    }[kind]
    for n in names:
        v = _attr(el, n)
        if v is not None:
            return v.strip().lower()
    return None


def _all_units(el: ET.Element) -> list[str]:
    out = []
    for k, v in el.attrib.items():
        if k.lower() in ("unit", "units", "unitsangle", "unitslength", "unitsweight", "unitstime"):
            out.append(v.strip().lower())
    return out


def _check_known_unit(u: str, el: ET.Element, where: str) -> None:
    if (
        u not in _ANGLE_UNITS
        and u not in _LENGTH_UNITS
        and u not in _TIME_UNITS
        and u not in _WEIGHT_UNITS
    ):
        raise ValueError(f"{where}: <{el.tag}> has an unknown unit {u!r}")


def _length_div(el: ET.Element, where: str, default: str = "mm") -> float:
    """Divisor that converts this element's lengths to metres (division keeps 118 mm -> 0.118)."""
    u = _unit_attr(el, "length")
    if u is None:
        return _LENGTH_UNITS[default]
    if u not in _LENGTH_UNITS:
        raise ValueError(
            f"{where}: <{el.tag}> has units {u!r} where a length unit (mm, m) is expected"
        )
    return _LENGTH_UNITS[u]


def _cos_sin(angle: float, unit: str) -> tuple[float, float]:
    """cos and sin of an angle given in ``unit``; exact for whole multiples of 90 degrees."""
    if unit in ("degree", "deg") and float(angle).is_integer() and int(angle) % 90 == 0:
        k = (int(angle) // 90) % 4
        return ((1.0, 0.0), (0.0, 1.0), (-1.0, 0.0), (0.0, -1.0))[k]
    a = angle * _ANGLE_UNITS[unit]
    return math.cos(a), math.sin(a)


def _rot_x(c: float, s: float) -> np.ndarray:
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def _rot_y(c: float, s: float) -> np.ndarray:
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def _rot_z(c: float, s: float) -> np.ndarray:
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _homogeneous(r: np.ndarray | None = None, t=None) -> np.ndarray:
    m = np.eye(4)
    if r is not None:
        m[:3, :3] = r
    if t is not None:
        m[:3, 3] = t
    return m


def _rpy_from_matrix(r: np.ndarray) -> tuple[float, float, float]:
    """Angles with R ~= Rz(yaw) Ry(pitch) Rx(roll) by the usual formulas (roll = atan2(R21, R22),
    pitch = atan2(-R20, hypot(R00, R10)), yaw = atan2(R10, R00)), as URDF converters use them;
    near pitch = +-pi/2 the gimbal-robust extraction of the URDF writer."""
    cp = math.hypot(r[0, 0], r[1, 0])
    if cp < 1e-6:
        return matrix_to_rpy(r, check=False)
    return math.atan2(r[2, 1], r[2, 2]), math.atan2(-r[2, 0], cp), math.atan2(r[1, 0], r[0, 0])


def _orthonormalize(r: np.ndarray, where: str) -> np.ndarray:
    """Project a nearly orthonormal matrix onto a rotation through its roll-pitch-yaw angles.

    Simox files store matrices with ~6 significant digits (the MMM model does), so they are not
    rotations to float64 precision. Any URDF export goes through roll-pitch-yaw angles, so the
    same projection is applied here: the tree then equals its own URDF export to float64
    rounding. Matrices that are rotations to float64 rounding (1e-15) are kept unchanged.
    """
    dev = float(np.abs(r @ r.T - np.eye(3)).max())
    if dev <= 1e-15 and np.linalg.det(r) > 0:
        return r
    if dev > _ORTHONORMAL_TOL or np.linalg.det(r) <= 0:
        raise ValueError(
            f"{where}: rotation matrix is not a rotation (|R R^T - I| = {dev:.3g}, det = "
            f"{np.linalg.det(r):.6g})"
        )
    return rpy_to_matrix(_rpy_from_matrix(r))


def _matrix_rows(el: ET.Element, n: int, where: str) -> np.ndarray:
    m = np.eye(n)
    for i in range(n):
        rows = _children(el, f"row{i + 1}")
        if len(rows) > 1:
            raise ValueError(f"{where}: <{el.tag}> has more than one <row{i + 1}>")
        if rows:
            for j in range(n):
                m[i, j] = _float(rows[0], f"c{j + 1}", where)
    return m


# --------------------------------------------------------------------------- transforms


def _dh(el: ET.Element, where: str) -> np.ndarray:
    angle_unit, length_div = "radian", 1000.0
    for u in _all_units(el):
        _check_known_unit(u, el, where)
        if u in _ANGLE_UNITS:
            angle_unit = u
        elif u in _LENGTH_UNITS:
            length_div = _LENGTH_UNITS[u]
    a = _float(el, "a", where, 0.0) / length_div
    d = _float(el, "d", where, 0.0) / length_div
    ct, st = _cos_sin(_float(el, "theta", where, 0.0), angle_unit)
    ca, sa = _cos_sin(_float(el, "alpha", where, 0.0), angle_unit)
    # Rz(theta) Tz(d) Tx(a) Rx(alpha), multiplied out
    rz = _rot_z(ct, st)
    return _homogeneous(rz @ _rot_x(ca, sa), [a * ct, a * st, d])


def _transform(el: ET.Element, where: str) -> np.ndarray:
    """The 4x4 (metres) of a ``<Transform>`` element: its children composed in order."""
    t = np.eye(4)
    for item in _children(el):
        tag = item.tag.lower()
        if tag == "dh":
            local = _dh(item, where)
        elif tag in ("translation", "trans"):
            s = _length_div(item, where)
            local = _homogeneous(t=[_float(item, k, where) / s for k in "xyz"])
        elif tag in ("rollpitchyaw", "rpy"):
            u = _unit_attr(item, "angle")
            if u is None:
                raise ValueError(
                    f"{where}: <{item.tag}> has no unit attribute (Simox requires one, e.g. "
                    'units="degree" or unitsAngle="radian")'
                )
            if u not in _ANGLE_UNITS:
                raise ValueError(
                    f"{where}: <{item.tag}> has units {u!r}; expected degree or radian"
                )
            cr, sr = _cos_sin(_float(item, "roll", where), u)
            cp, sp = _cos_sin(_float(item, "pitch", where), u)
            cy, sy = _cos_sin(_float(item, "yaw", where), u)
            local = _homogeneous(_rot_z(cy, sy) @ _rot_y(cp, sp) @ _rot_x(cr, sr))
        elif tag in ("quaternion", "quat"):
            x, y, z, w = (_float(item, k, where) for k in "xyzw")
            n = math.sqrt(w * w + x * x + y * y + z * z)
            if not n > 0:
                raise ValueError(f"{where}: <{item.tag}> is the zero quaternion")
            w, x, y, z = w / n, x / n, y / n, z / n
            r = np.array(
                [
                    [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                    [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                    [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
                ]
            )
            local = _homogeneous(r)
        elif tag == "matrix3x3":
            local = _homogeneous(_orthonormalize(_matrix_rows(item, 3, where), where))
        elif tag == "matrix4x4":
            m = _matrix_rows(item, 4, where)
            if np.abs(m[3] - [0.0, 0.0, 0.0, 1.0]).max() > 0:
                raise ValueError(f"{where}: <Matrix4x4> row4 must be (0, 0, 0, 1), got {m[3]}")
            s = _length_div(item, where)
            local = _homogeneous(_orthonormalize(m[:3, :3], where), m[:3, 3] / s)
        else:
            raise ValueError(
                f"{where}: unknown element <{item.tag}> in <Transform> (expected DH, Translation, "
                "RollPitchYaw, Quaternion, Matrix3x3 or Matrix4x4)"
            )
        t = t @ local
    return t


# --------------------------------------------------------------------------- nodes


@dataclass
class _Node:
    name: str
    file: pathlib.Path
    origin: np.ndarray
    kind: str = "fixed"
    axis: np.ndarray = field(default_factory=lambda: np.array([0.0, 0.0, 1.0]))
    lower: float = -math.pi
    upper: float = math.pi
    velocity: float = math.inf
    children: list[str] = field(default_factory=list)
    sensors: list[tuple[str, np.ndarray]] = field(default_factory=list)


def _limits(el: ET.Element, kind: str, where: str) -> tuple[float, float]:
    u = _unit_attr(el, "any")
    if u is None:
        raise ValueError(f"{where}: <Limits> has no unit attribute (Simox requires one)")
    if kind == "revolute" and u not in _ANGLE_UNITS:
        raise ValueError(
            f"{where}: <Limits> of a revolute joint has units {u!r}; expected degree or radian"
        )
    if kind == "prismatic" and u not in _LENGTH_UNITS:
        raise ValueError(
            f"{where}: <Limits> of a prismatic joint has units {u!r}; expected mm or m"
        )
    conv = (
        (lambda x: x * _ANGLE_UNITS[u]) if kind == "revolute" else (lambda x: x / _LENGTH_UNITS[u])
    )
    default = math.pi if kind == "revolute" else 1.0  # Simox without lo/hi: +-180 deg, +-1000 mm
    lo = -default if _attr(el, "lo") is None else conv(_float(el, "lo", where))
    hi = default if _attr(el, "hi") is None else conv(_float(el, "hi", where))
    limitless = _attr(el, "limitless")
    if (
        kind == "revolute"
        and limitless is not None
        and limitless.strip().lower() in ("true", "1", "yes")
    ):
        return -math.inf, math.inf
    if lo > hi:
        raise ValueError(f"{where}: <Limits> lo={lo} > hi={hi}")
    return lo, hi


def _max_velocity(el: ET.Element, where: str) -> float:
    v = _float(el, "value", where)
    if v < 0:
        return math.inf  # Simox: -1 = not set
    factor = 1.0
    for u in _all_units(el):
        _check_known_unit(u, el, where)
        if u in _TIME_UNITS:
            factor /= _TIME_UNITS[u]
        elif u in _LENGTH_UNITS:
            factor /= _LENGTH_UNITS[u]
        elif u in _ANGLE_UNITS:
            factor *= _ANGLE_UNITS[u]
    return v * factor


def _unit_vector(el: ET.Element, where: str) -> np.ndarray:
    return np.array([_float(el, k, where) for k in "xyz"])


def _joint(node: _Node, el: ET.Element, where: str) -> None:
    kind = (_attr(el, "type") or "fixed").strip().lower()
    if kind not in ("revolute", "prismatic", "fixed"):
        raise ValueError(f"{where}: unsupported joint type {kind!r} (revolute, prismatic or fixed)")
    axis_el = trans_el = limits_el = None
    velocity = math.inf
    for item in _children(el):
        tag = item.tag.lower()
        if tag == "axis":
            if axis_el is not None:
                raise ValueError(f"{where}: more than one <Axis> in <Joint>")
            axis_el = item
        elif tag == "translationdirection":
            if trans_el is not None:
                raise ValueError(f"{where}: more than one <TranslationDirection> in <Joint>")
            trans_el = item
        elif tag == "limits":
            if limits_el is not None:
                raise ValueError(f"{where}: more than one <Limits> in <Joint>")
            limits_el = item
        elif tag == "maxvelocity":
            velocity = _max_velocity(item, where)
        elif tag in ("maxacceleration", "maxtorque", "scalevisualization"):
            pass  # dynamics and visualisation only
        elif tag == "propagatejointvalue":
            raise ValueError(
                f"{where}: <PropagateJointValue> (coupled joints) is not supported by KinematicTree"
            )
        elif tag in ("dh", "prejointtransform", "postjointtransform"):
            raise ValueError(
                f"{where}: <{item.tag}> inside <Joint> is deprecated in Simox; put it in "
                "the node's <Transform>"
            )
        else:
            raise ValueError(f"{where}: unknown element <{item.tag}> in <Joint>")
    node.kind = kind
    if kind == "fixed":
        return
    offset = _float(el, "offset", where, 0.0)
    if kind == "revolute":
        axis = np.array([0.0, 0.0, 1.0]) if axis_el is None else _unit_vector(axis_el, where)
        n = float(np.linalg.norm(axis))
        if not n > 0:
            raise ValueError(f"{where}: <Axis> is the zero vector")
        node.axis = axis / n
        if offset != 0.0:  # AngleAxis(q + offset) = AngleAxis(offset) AngleAxis(q)
            node.origin = node.origin @ _homogeneous(axis_angle_matrix(node.axis, offset))
    else:
        if trans_el is None:
            raise ValueError(f"{where}: prismatic joint without <TranslationDirection>")
        d = _unit_vector(trans_el, where)
        if abs(float(np.linalg.norm(d)) - 1.0) > 1e-9:
            raise ValueError(
                f"{where}: <TranslationDirection> {d.tolist()} is not a unit vector; Simox moves a "
                "prismatic joint by q * direction, which KinematicTree cannot represent"
            )
        node.axis = d
        if offset != 0.0:  # offset in mm, like q
            node.origin = node.origin @ _homogeneous(t=d * (offset / 1000.0))
    if limits_el is None:
        lo, hi = -math.pi, math.pi
        if kind == "prismatic":
            lo, hi = -math.pi / 1000.0, math.pi / 1000.0  # Simox's default, in millimetres
    else:
        lo, hi = _limits(limits_el, kind, where)
    node.lower, node.upper, node.velocity = lo, hi, velocity


def _sensor(el: ET.Element, where: str) -> tuple[str, np.ndarray] | None:
    name = _attr(el, "name")
    tr = _children(el, "transform")
    if not name:
        return None
    return name, (_transform(tr[0], f"{where}, sensor {name!r}") if tr else np.eye(4))


def _robot_node(
    el: ET.Element, file: pathlib.Path, includes: list[tuple[str, pathlib.Path]]
) -> _Node:
    name = _attr(el, "name")
    if not name:
        raise ValueError(f"{file}: <RobotNode> without a name attribute")
    where = _where(file, name)
    node = _Node(name=name, file=file, origin=np.eye(4))
    joint_el = None
    for item in _children(el):
        tag = item.tag.lower()
        if tag not in _ROBOT_NODE_TAGS:
            raise ValueError(f"{where}: unknown element <{item.tag}> in <RobotNode>")
        if tag == "transform":
            node.origin = node.origin @ _transform(item, where)
        elif tag == "joint":
            if joint_el is not None:
                raise ValueError(f"{where}: two <Joint> elements")
            joint_el = item
        elif tag == "child":
            child = _attr(item, "name")
            if not child:
                raise ValueError(f"{where}: <Child> without a name attribute")
            node.children.append(child)
        elif tag == "childfromrobot":
            files = _children(item, "file")
            if not files:
                raise ValueError(f"{where}: <ChildFromRobot> without a <File>")
            for f in files:
                rel = (f.text or "").strip()
                if not rel:
                    raise ValueError(f"{where}: empty <File> in <ChildFromRobot>")
                includes.append((name, (file.parent / rel)))
        elif tag == "sensor":
            s = _sensor(item, where)
            if s is not None:
                node.sensors.append(s)
    if joint_el is not None:
        _joint(node, joint_el, where)
    return node


def _parse_robot_root(file: pathlib.Path) -> ET.Element:
    if not file.is_file():
        raise FileNotFoundError(f"Simox robot file not found: {file}")
    try:
        root = ET.parse(file).getroot()
    except ET.ParseError as e:
        raise ValueError(f"{file}: not well-formed XML: {e}") from None
    if root.tag.lower() != "robot":
        raise ValueError(f"{file}: root element is <{root.tag}>, expected <Robot>")
    return root


def _load(
    file: pathlib.Path, nodes: dict[str, _Node], stack: tuple[pathlib.Path, ...]
) -> tuple[str, str]:
    """Parse ``file`` (and its included robots) into ``nodes``; return (root node name, type)."""
    file = file.resolve()
    if file in stack:
        chain = " -> ".join(str(p) for p in (*stack, file))
        raise ValueError(f"Simox robot files include each other in a cycle: {chain}")
    root = _parse_robot_root(file)
    root_name = _attr(root, "RootNode")
    if not root_name:
        raise ValueError(f"{file}: <Robot> has no RootNode attribute")
    includes: list[tuple[str, pathlib.Path]] = []
    local: dict[str, _Node] = {}
    for el in _children(root, "robotnode"):
        node = _robot_node(el, file, includes)
        if node.name in local:
            raise ValueError(f"{file}: RobotNode {node.name!r} is defined twice")
        if node.name in nodes:
            raise ValueError(
                f"{file}: RobotNode {node.name!r} is also defined in {nodes[node.name].file}"
            )
        local[node.name] = node
    if root_name not in local:
        raise ValueError(f"{file}: RootNode {root_name!r} is not defined by any <RobotNode>")
    for node in local.values():
        for c in node.children:
            if c not in local:
                raise ValueError(
                    f"{_where(file, node.name)}: <Child name={c!r}> names no RobotNode of this file"
                )
    nodes.update(local)
    for parent, inc in includes:
        child_root, _ = _load(inc, nodes, (*stack, file))
        nodes[parent].children.append(child_root)  # Simox attaches these after the <Child> nodes
    return root_name, _attr(root, "Type") or file.stem


def _robot_root_or_none(path: pathlib.Path) -> ET.Element | None:
    try:
        root = ET.parse(path).getroot()
    except ET.ParseError:
        return None
    return root if root.tag.lower() == "robot" else None


def _included_files(path: pathlib.Path, root: ET.Element) -> set[pathlib.Path]:
    out = set()
    for el in root.iter():
        if isinstance(el.tag, str) and el.tag.lower() == "childfromrobot":
            for f in _children(el, "file"):
                if (f.text or "").strip():
                    out.add((path.parent / f.text.strip()).resolve())
    return out


def find_simox_robot_file(directory: str | os.PathLike) -> pathlib.Path:
    """The top-level robot file of a Simox model folder.

    Candidates are the ``*.xml`` files whose root element is ``<Robot>`` and that no other file of
    the folder includes through ``<ChildFromRobot>``. With one candidate, that one; with several,
    the one whose file stem is a prefix of all the others (``ArmarIII.xml`` beside variants such as
    ``ArmarIII_withPlatformJoints.xml``); otherwise a ValueError lists them.
    """
    d = pathlib.Path(directory)
    if not d.is_dir():
        raise FileNotFoundError(f"Simox model folder not found: {d}")
    roots = {p.resolve(): _robot_root_or_none(p) for p in d.glob("*.xml") if p.is_file()}
    robots = sorted(p for p, r in roots.items() if r is not None)
    if not robots:
        raise FileNotFoundError(f"{d}: no Simox robot file (*.xml with a <Robot> root element)")
    included = set().union(*(_included_files(p, roots[p]) for p in robots))
    top = [p for p in robots if p not in included]
    if len(top) == 1:
        return top[0]
    base = [p for p in top if all(q.stem.startswith(p.stem) for q in top)]
    if len(base) == 1:
        return base[0]
    raise ValueError(
        f"{d}: several top-level Simox robot files {[p.name for p in top]}; pass the file path"
    )


def _sanitize(name: str) -> str:
    return re.sub(r"\s+", "_", name.strip())


def tree_from_simox(
    path: str | os.PathLike,
    *,
    sanitize_names: bool = False,
    include_sensors: bool = False,
    dtype=jnp.float64,
) -> KinematicTree:
    """Parse a Simox XML robot (a file, or a model folder) into a :class:`KinematicTree`.

    Args:
        path: a Simox robot ``.xml`` file, or a folder (see :func:`find_simox_robot_file`).
            ``<ChildFromRobot>`` files are resolved relative to the file that names them.
        sanitize_names: replace whitespace in node names by ``_`` ("Shoulder 1 R" ->
            "Shoulder_1_R"), as URDF tools expect.
        include_sensors: add a fixed frame for every named ``<Sensor>`` (e.g. the MMM model's
            ``MARKER_*`` position sensors), child of its node, at the sensor's ``<Transform>``.
        dtype: floating dtype of the tree's arrays.

    Returns:
        The tree: one frame per RobotNode (named by the node), depth-first from the ``RootNode``,
        children in file order with included robots last (as Simox attaches them); one joint per
        revolute or prismatic node, named by the node, in frame order. Metres and radians.

    Raises:
        FileNotFoundError: a missing robot file or included file.
        ValueError: malformed XML, unknown or doubly defined nodes, bad or missing units,
            unsupported elements.
    """
    p = pathlib.Path(path)
    file = find_simox_robot_file(p) if p.is_dir() else p
    nodes: dict[str, _Node] = {}
    root_name, robot_type = _load(file, nodes, ())

    parent_of: dict[str, str] = {}
    for n in nodes.values():
        for c in n.children:
            if c in parent_of:
                raise ValueError(
                    f"{_where(n.file, c)}: node is the child of both {parent_of[c]!r} "
                    f"and {n.name!r}"
                )
            parent_of[c] = n.name
    if root_name in parent_of:
        raise ValueError(
            f"{file}: RootNode {root_name!r} is also the child of {parent_of[root_name]!r}"
        )

    frame_names, parents, types, frame_joints = [], [], [], []
    origins, axes = [], []
    joint_names, lower, upper, vel = [], [], [], []
    stack: list[tuple[str, int]] = [(root_name, -1)]
    while stack:
        name, parent = stack.pop()
        node = nodes[name]
        idx = len(frame_names)
        frame_names.append(name)
        parents.append(parent)
        types.append(node.kind)
        origins.append(node.origin)
        axes.append(node.axis)
        if node.kind == "fixed":
            frame_joints.append(-1)
        else:
            frame_joints.append(len(joint_names))
            joint_names.append(name)
            lower.append(node.lower)
            upper.append(node.upper)
            vel.append(node.velocity)
        if include_sensors:
            for sname, st in node.sensors:
                frame_names.append(sname)
                parents.append(idx)
                types.append("fixed")
                frame_joints.append(-1)
                origins.append(st)
                axes.append(np.array([0.0, 0.0, 1.0]))
        for c in reversed(node.children):
            stack.append((c, idx))

    if sanitize_names:
        frame_names = [_sanitize(n) for n in frame_names]
        joint_names = [_sanitize(n) for n in joint_names]
    dup = sorted({n for n in frame_names if frame_names.count(n) > 1})
    if dup:
        raise ValueError(
            f"{file}: frame names are not unique"
            f"{' after sanitising' if sanitize_names else ''}: {dup}"
        )

    return KinematicTree(
        origins=jnp.asarray(np.stack(origins), dtype=dtype),
        axes=jnp.asarray(np.stack(axes), dtype=dtype),
        lower=jnp.asarray(np.array(lower, dtype=np.float64), dtype=dtype),
        upper=jnp.asarray(np.array(upper, dtype=np.float64), dtype=dtype),
        velocity_limits=jnp.asarray(np.array(vel, dtype=np.float64), dtype=dtype),
        frame_names=tuple(frame_names),
        parents=tuple(parents),
        joint_types=tuple(types),
        frame_joints=tuple(frame_joints),
        joint_names=tuple(joint_names),
        name=robot_type,
    )
