"""URDF -> KinematicTree, parsed once with pytorch-kinematics' URDF parser.

pytorch-kinematics' own chain builder converts every ``rpy`` origin through float32
(``_convert_transform``), an error of ~1e-7 m on a humanoid arm. We use its XML parser only and
build the origins in float64 from the parsed ``xyz``/``rpy`` values, so the tree is exact.
"""

from __future__ import annotations

import math
import os
import pathlib

import jax.numpy as jnp
import numpy as np

from ._tree import KinematicTree


_TYPE_MAP = {"revolute": "revolute", "continuous": "revolute", "prismatic": "prismatic", "fixed": "fixed"}


def rpy_to_matrix(rpy) -> np.ndarray:
    """URDF fixed-axis roll-pitch-yaw: R = Rz(yaw) Ry(pitch) Rx(roll), float64."""
    r, p, y = (float(v) for v in rpy)
    cr, sr, cp, sp, cy, sy = math.cos(r), math.sin(r), math.cos(p), math.sin(p), math.cos(y), math.sin(y)
    return np.array(
        [
            [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
            [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
            [-sp, cp * sr, cp * cr],
        ]
    )


def _finite(values, where: str, field: str) -> list[float]:
    out = [float(v) for v in values]
    if not all(math.isfinite(v) for v in out):
        raise ValueError(f"{where}: {field} must be finite numbers, got {' '.join(map(str, out))}")
    return out


def _origin_matrix(origin, where: str) -> np.ndarray:
    t = np.eye(4)
    if origin is not None:
        if origin.rpy is not None:
            t[:3, :3] = rpy_to_matrix(_finite(origin.rpy, where, "<origin rpy>"))
        if origin.xyz is not None:
            t[:3, 3] = _finite(origin.xyz, where, "<origin xyz>")
    return t


def _read_urdf_text(urdf: str | os.PathLike) -> tuple[str, str]:
    text = str(urdf)
    if isinstance(urdf, os.PathLike) or not text.lstrip().startswith("<"):
        path = pathlib.Path(text)
        if not path.is_file():
            raise FileNotFoundError(f"URDF file not found: {path}")
        return path.read_text(encoding="utf-8", errors="replace"), str(path)
    return text, "<URDF string>"


def tree_from_urdf(urdf: str | os.PathLike, *, dtype=jnp.float64) -> KinematicTree:
    """Parse a URDF (file path or XML string) into a :class:`KinematicTree`.

    Frames are the URDF links (named by link), ordered depth-first from the root link, children
    in the file's joint order. Continuous joints are revolute without limits. Mimic joints are
    treated as independent joints. Floating and planar joints are rejected.
    """
    from pytorch_kinematics.urdf_parser_py.urdf import URDF

    text, where = _read_urdf_text(urdf)
    if not text.strip():
        raise ValueError(f"{where}: URDF is empty")
    try:
        robot = URDF.from_xml_string(text.encode("utf-8") if "encoding=" in text[:100] else text)
    except Exception as e:  # the parser raises assorted exception types
        raise ValueError(f"{where}: could not parse URDF: {type(e).__name__}: {e}") from None
    links = [link.name for link in robot.links]
    if not links:
        raise ValueError(f"{where}: URDF has no <link>")
    children_of: dict[str, list] = {name: [] for name in links}
    child_links = set()
    for j in robot.joints:
        if j.parent not in children_of or j.child not in children_of:
            raise ValueError(f"{where}: joint {j.name!r} connects unknown links {j.parent!r} -> {j.child!r}")
        if j.child in child_links:
            raise ValueError(f"{where}: link {j.child!r} has more than one parent joint")
        kind = _TYPE_MAP.get(j.type)
        if kind is None:
            raise ValueError(f"{where}: joint {j.name!r} has unsupported type {j.type!r}")
        children_of[j.parent].append(j)
        child_links.add(j.child)
    roots = [name for name in links if name not in child_links]
    if len(roots) != 1:
        raise ValueError(f"{where}: URDF must have exactly one root link, found {roots}")

    frame_names, parents, types, frame_joints = [], [], [], []
    origins, axes = [], []
    joint_names, lower, upper, vel = [], [], [], []

    stack = [(roots[0], -1, None)]
    while stack:
        link, parent, joint = stack.pop()
        idx = len(frame_names)
        frame_names.append(link)
        parents.append(parent)
        if joint is None:
            types.append("fixed")
            frame_joints.append(-1)
            origins.append(np.eye(4))
            axes.append(np.array([0.0, 0.0, 1.0]))
        else:
            kind = _TYPE_MAP[joint.type]
            types.append(kind)
            jwhere = f"{where}: joint {joint.name!r}"
            origins.append(_origin_matrix(joint.origin, jwhere))
            axis = np.array([0.0, 0.0, 1.0] if joint.axis is None else _finite(joint.axis, jwhere, "<axis xyz>"))
            norm = np.linalg.norm(axis)
            if kind != "fixed" and not norm > 0:
                raise ValueError(f"{where}: joint {joint.name!r} has a zero axis")
            axes.append(axis / norm if norm > 0 else np.array([0.0, 0.0, 1.0]))
            if kind == "fixed":
                frame_joints.append(-1)
            else:
                frame_joints.append(len(joint_names))
                joint_names.append(joint.name)
                lim = joint.limit
                lo, hi, v = -np.inf, np.inf, np.inf
                if lim is not None and joint.type != "continuous":
                    lo = -np.inf if lim.lower is None else _finite([lim.lower], jwhere, "<limit lower>")[0]
                    hi = np.inf if lim.upper is None else _finite([lim.upper], jwhere, "<limit upper>")[0]
                if lim is not None and lim.velocity is not None:
                    (v,) = _finite([lim.velocity], jwhere, "<limit velocity>")
                    v = abs(v) if v else np.inf
                if lo > hi:
                    raise ValueError(f"{where}: joint {joint.name!r} has lower limit {lo} > upper {hi}")
                lower.append(lo)
                upper.append(hi)
                vel.append(v)
        # push children reversed so that they come out in file order (depth-first)
        for j in reversed(children_of[link]):
            stack.append((j.child, idx, j))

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
        name=robot.name or "robot",
    )
