"""BVH reader: a strict line-based parser and vectorised forward kinematics (NumPy over frames).

Why our own parser rather than bvhio: bvhio reads the Bandai and CMU files, but on a file that
ends early it loops forever (cut in the hierarchy or at a line end: its line reader never sees EOF)
or fails with a bare IndexError (cut mid-line); it keeps every value in float32 ``glm`` objects, one
Python object per joint and frame (world positions differ from float64 by up to ~1e-6 m), and
reports malformed input as ``SyntaxError`` tuples. This parser reads the whole MOTION block into
one float64 array, checks the number count against ``Frames:``, and the forward kinematics run
over all frames at once. bvhio is used in the tests as the independent reference for world joint
positions.

BVH conventions followed here: a joint's local translation is its OFFSET, with each position channel
(Xposition, ...) replacing the matching OFFSET component; its local rotation is the product of the
elementary rotations in channel order (``Zrotation Xrotation Yrotation`` -> R_z R_x R_y, intrinsic),
angles in degrees; x_parent = R x_child + t. Y is up and the subject faces +z by convention.
"""

from __future__ import annotations

import math
import os
import re
from typing import NamedTuple

import jax
import numpy as np

from kinematics import elementary_rotation

from ._motion import (
    LENGTH_UNITS,
    BvhSkeleton,
    MotionRecording,
    length_scale,
    snap_fps,
)


_POSITION_CHANNELS = {"xposition": 0, "yposition": 1, "zposition": 2}
_ROTATION_CHANNELS = {"xrotation": 0, "yrotation": 1, "zrotation": 2}

# Candidate units for length_unit="auto", and the body size they are judged by.
_AUTO_UNITS = ("m", "cm", "mm", "inch", "cmu")
_TYPICAL_DIAMETER_M = 1.8


class _RawBvh(NamedTuple):
    names: list[str]
    parents: list[int]
    offsets: list[tuple[float, float, float]]
    channels: list[tuple[str, ...]]
    is_end_site: list[bool]
    frame_count: int
    frame_time: float
    values: np.ndarray  # [T, total channels], file units / degrees


class _Lines:
    """Non-empty lines with their 1-based line numbers, for error messages."""

    def __init__(self, text: str, source: str):
        self.items = [
            (n + 1, line.split()) for n, line in enumerate(text.splitlines()) if line.strip()
        ]
        self.pos = 0
        self.source = source

    def peek(self) -> tuple[int, list[str]] | None:
        return self.items[self.pos] if self.pos < len(self.items) else None

    def next(self, context: str) -> tuple[int, list[str]]:
        item = self.peek()
        if item is None:
            raise ValueError(f"{self.source}: truncated BVH: the file ends {context}")
        self.pos += 1
        return item

    def error(self, lineno: int, message: str) -> ValueError:
        return ValueError(f"{self.source}, line {lineno}: {message}")


def _floats(lines: _Lines, lineno: int, tokens: list[str], what: str) -> tuple[float, ...]:
    try:
        values = tuple(float(t) for t in tokens)
    except ValueError:
        raise lines.error(lineno, f"{what} must be numbers, got {' '.join(tokens)!r}") from None
    if not all(math.isfinite(v) for v in values):
        raise lines.error(lineno, f"{what} must be finite, got {' '.join(tokens)!r}")
    return values


def _parse_joint(lines: _Lines, raw: dict, name: str, parent: int, end_site: bool) -> None:
    """Parse one joint block (after its ROOT/JOINT/End Site line) into the flat lists."""
    label = f"end site of {raw['names'][parent]!r}" if end_site else f"joint {name!r}"
    lineno, tokens = lines.next(f"inside the {label}")
    if tokens != ["{"]:
        raise lines.error(lineno, f"expected '{{' to open {label}, got {' '.join(tokens)!r}")
    index = len(raw["names"])
    raw["names"].append(name)
    raw["parents"].append(parent)
    raw["offsets"].append(None)
    raw["channels"].append(())
    raw["is_end_site"].append(end_site)
    while True:
        lineno, tokens = lines.next(f"inside the {label} (missing '}}')")
        key = tokens[0].upper()
        if key == "OFFSET":
            if len(tokens) != 4:
                raise lines.error(lineno, f"OFFSET of {label} needs 3 numbers")
            raw["offsets"][index] = _floats(lines, lineno, tokens[1:], f"OFFSET of {label}")
        elif key == "CHANNELS" and not end_site:
            try:
                count = int(tokens[1])
            except (IndexError, ValueError):
                raise lines.error(lineno, f"CHANNELS of {label} needs a count") from None
            names = tuple(tokens[2:])
            if count != len(names):
                raise lines.error(
                    lineno, f"CHANNELS of {label} says {count} but lists {len(names)} channels"
                )
            for ch in names:
                if ch.lower() not in _POSITION_CHANNELS and ch.lower() not in _ROTATION_CHANNELS:
                    raise lines.error(lineno, f"unknown channel {ch!r} in {label}")
            rot = [c.lower() for c in names if c.lower() in _ROTATION_CHANNELS]
            pos = [c.lower() for c in names if c.lower() in _POSITION_CHANNELS]
            if len(set(rot)) != len(rot) or len(set(pos)) != len(pos):
                raise lines.error(lineno, f"repeated channel in {label}: {' '.join(names)}")
            raw["channels"][index] = names
        elif key == "JOINT" and not end_site:
            if len(tokens) < 2:
                raise lines.error(lineno, "JOINT needs a name")
            _parse_joint(lines, raw, " ".join(tokens[1:]), index, False)
        elif key == "END" and not end_site:
            _parse_joint(lines, raw, f"{name}_End", index, True)
        elif tokens == ["}"]:
            break
        else:
            raise lines.error(lineno, f"unexpected {' '.join(tokens)!r} in {label}")
    if raw["offsets"][index] is None:
        raise lines.error(lineno, f"{label} has no OFFSET")


def parse_bvh(text: str, *, source: str = "") -> _RawBvh:
    """Parse BVH text into the hierarchy and the raw channel values (file units, degrees)."""
    source = source or "<bvh text>"
    if not text.strip():
        raise ValueError(f"{source}: the file is empty")
    lines = _Lines(text, source)
    lineno, tokens = lines.next("before HIERARCHY")
    if [t.upper() for t in tokens] != ["HIERARCHY"]:
        raise lines.error(lineno, f"a BVH file starts with 'HIERARCHY', got {' '.join(tokens)!r}")
    raw: dict = {"names": [], "parents": [], "offsets": [], "channels": [], "is_end_site": []}
    while True:
        lineno, tokens = lines.next("before the MOTION section")
        key = tokens[0].upper()
        if key == "ROOT":
            if len(tokens) < 2:
                raise lines.error(lineno, "ROOT needs a name")
            _parse_joint(lines, raw, " ".join(tokens[1:]), -1, False)
        elif key == "MOTION":
            break
        else:
            raise lines.error(lineno, f"expected ROOT or MOTION, got {' '.join(tokens)!r}")
    if not raw["names"]:
        raise lines.error(lineno, "the HIERARCHY has no ROOT joint")
    duplicates = sorted({n for n in raw["names"] if raw["names"].count(n) > 1})
    if duplicates:
        raise ValueError(f"{source}: joint names must be unique, repeated: {', '.join(duplicates)}")

    lineno, tokens = lines.next("before 'Frames:'")
    match = re.fullmatch(r"frames:\s*(\S+)", " ".join(tokens), re.IGNORECASE)
    if match is None:
        raise lines.error(lineno, f"expected 'Frames: N', got {' '.join(tokens)!r}")
    try:
        frame_count = int(match.group(1))
    except ValueError:
        raise lines.error(
            lineno, f"frame count must be an integer, got {match.group(1)!r}"
        ) from None
    if frame_count < 0:
        raise lines.error(lineno, f"frame count must not be negative, got {frame_count}")
    lineno, tokens = lines.next("before 'Frame Time:'")
    match = re.fullmatch(r"frame\s+time:\s*(\S+)", " ".join(tokens), re.IGNORECASE)
    if match is None:
        raise lines.error(lineno, f"expected 'Frame Time: dt', got {' '.join(tokens)!r}")
    (frame_time,) = _floats(lines, lineno, [match.group(1)], "Frame Time")
    if frame_time <= 0:
        raise lines.error(lineno, f"Frame Time must be positive, got {match.group(1)}")

    num_channels = sum(len(c) for c in raw["channels"])
    rest = lines.items[lines.pos :]
    flat = [t for _, toks in rest for t in toks]
    try:
        values = np.array(flat, dtype=np.float64)
    except ValueError:
        for n, toks in rest:
            _floats(lines, n, toks, "motion values")
        raise
    needed = frame_count * num_channels
    if values.size < needed:
        complete = values.size // num_channels if num_channels else 0
        raise ValueError(
            f"{source}: truncated BVH: 'Frames: {frame_count}' with {num_channels} channels needs "
            f"{needed} numbers, the file has {values.size} ({complete} complete frames)"
        )
    if values.size > needed:
        raise ValueError(
            f"{source}: the MOTION section has {values.size} numbers, more than 'Frames: "
            f"{frame_count}' x {num_channels} channels = {needed}"
        )
    if not np.all(np.isfinite(values)):
        for n, toks in rest:  # name the line of the first non-finite value
            if not all(math.isfinite(float(t)) for t in toks):
                raise lines.error(n, f"non-finite motion values must not occur, got {' '.join(toks)!r}")
    return _RawBvh(
        names=raw["names"],
        parents=raw["parents"],
        offsets=raw["offsets"],
        channels=raw["channels"],
        is_end_site=raw["is_end_site"],
        frame_count=frame_count,
        frame_time=frame_time,
        values=values.reshape(frame_count, num_channels),
    )


def _tree_diameter(parents: np.ndarray, offsets: np.ndarray) -> float:
    """Longest path between two joints along the bones (sum of |OFFSET|), in file units.

    For a human skeleton this is about the body height (head to toe, toe to toe or hand to hand),
    whatever the rest pose.
    """
    lengths = np.linalg.norm(offsets, axis=-1)
    height = np.zeros(len(parents))  # longest downward path from each joint
    best = 0.0
    top_two = [[0.0, 0.0] for _ in parents]
    for k in range(len(parents) - 1, -1, -1):
        height[k] = top_two[k][0]
        best = max(best, top_two[k][0] + top_two[k][1])
        p = parents[k]
        if p >= 0:
            branch = height[k] + lengths[k]
            a, b = top_two[p]
            if branch > a:
                top_two[p] = [branch, a]
            elif branch > b:
                top_two[p] = [a, branch]
    return float(best)


def guess_length_unit(skeleton_diameter: float) -> str:
    """The unit among m, cm, mm, inch and CMU units that makes a skeleton about 1.8 m across.

    Args:
        skeleton_diameter: longest bone path of the skeleton in file units.

    Returns:
        The name of the unit in :data:`jaxmocap.io.LENGTH_UNITS`.
    """
    if not skeleton_diameter > 0:
        raise ValueError("cannot guess the length unit of a skeleton with zero size")
    return min(
        _AUTO_UNITS,
        key=lambda u: abs(math.log(skeleton_diameter * LENGTH_UNITS[u] / _TYPICAL_DIAMETER_M)),
    )


def _local_rotations(values: np.ndarray, channels, num_frames: int) -> np.ndarray:
    """float64 [T, K, 3, 3] local rotations, products of elementary rotations in channel order."""
    k_total = len(channels)
    rot = np.broadcast_to(np.eye(3), (num_frames, k_total, 3, 3)).copy()
    column = 0
    with jax.enable_x64(True):
        for k, chans in enumerate(channels):
            r = None
            for ch in chans:
                axis = _ROTATION_CHANNELS.get(ch.lower())
                if axis is not None:
                    e = np.asarray(elementary_rotation(axis, np.deg2rad(values[:, column])))
                    r = e if r is None else r @ e
                column += 1
            if r is not None:
                rot[:, k] = r
    return rot


def _local_translations(values: np.ndarray, channels, offsets: np.ndarray) -> np.ndarray:
    """float64 [T, K, 3]: OFFSET with position channels replacing their components."""
    num_frames = values.shape[0]
    trans = np.broadcast_to(offsets, (num_frames, *offsets.shape)).copy()
    column = 0
    for k, chans in enumerate(channels):
        for ch in chans:
            axis = _POSITION_CHANNELS.get(ch.lower())
            if axis is not None:
                trans[:, k, axis] = values[:, column]
            column += 1
    return trans


def bvh_forward_kinematics(
    parents: np.ndarray, rotations: np.ndarray, translations: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Global joint rotations and positions of a BVH hierarchy, vectorised over frames.

    G_k = G_parent(k) R_k and p_k = p_parent(k) + G_parent(k) t_k, for joints in file order
    (parents first).

    Args:
        parents: int [K], -1 for roots; every parent index is smaller than its child's.
        rotations: float64 [T, K, 3, 3] local rotations.
        translations: float64 [T, K, 3] local translations.

    Returns:
        (global rotations [T, K, 3, 3], global positions [T, K, 3]).
    """
    parents = np.asarray(parents)
    num_frames, num_joints = rotations.shape[:2]
    if rotations.shape != (num_frames, num_joints, 3, 3) or translations.shape != (
        num_frames,
        num_joints,
        3,
    ):
        raise ValueError(
            f"rotations [T, K, 3, 3] and translations [T, K, 3] expected, got {rotations.shape} "
            f"and {translations.shape}"
        )
    if parents.shape != (num_joints,) or np.any(parents >= np.arange(num_joints)):
        raise ValueError("parents must have shape [K] with every parent before its child")
    glob = np.empty_like(rotations)
    pos = np.empty_like(translations)
    for k, p in enumerate(parents):
        if p < 0:
            glob[:, k] = rotations[:, k]
            pos[:, k] = translations[:, k]
        else:
            glob[:, k] = glob[:, p] @ rotations[:, k]
            pos[:, k] = pos[:, p] + np.einsum("tij,tj->ti", glob[:, p], translations[:, k])
    return glob, pos


def read_bvh(
    path: str | os.PathLike,
    *,
    length_unit: str | float = "auto",
    include_end_sites: bool = True,
) -> MotionRecording:
    """Read a BVH file: skeleton, local rotations and global joint positions per frame.

    Frame: BVH has no stated frame; +y up and facing +z is the convention (true of the Bandai and
    CMU files), so the recording says ``up_axis="+y"``, ``forward_axis="+z"``.

    Units: BVH files do not state their length unit. ``length_unit="auto"`` picks m, cm, mm, inch or
    CMU units (0.0254 / 0.45 m) so that the skeleton's longest bone path is closest to 1.8 m (the
    Bandai files come out as cm, CMU 131_01 as CMU units); the choice is recorded in
    ``units_in_file`` (with "(guessed)") and ``metadata["length_unit_guessed"]``. Pass the unit
    when it is known.

    Args:
        path: the .bvh file.
        length_unit: ``"auto"``, a unit name of :data:`jaxmocap.io.LENGTH_UNITS`, or metres per
            file unit.
        include_end_sites: also return End Site points, named ``"<parent>_End"``.

    Returns:
        A :class:`MotionRecording` with positions [T, K, 3] in metres, rotations [T, K, 3, 3],
        translations [T, K, 3] and the skeleton.
    """
    path = os.fspath(path)
    if not os.path.exists(path):
        raise FileNotFoundError(f"BVH file not found: {path}")
    if os.path.isdir(path):
        raise ValueError(f"{path} is a directory, not a BVH file")
    with open(path, "rb") as f:
        data = f.read()
    if b"\x00" in data:
        raise ValueError(f"{path}: not a text BVH file (it contains NUL bytes)")
    try:
        text = data.decode("utf-8-sig")
    except UnicodeDecodeError:
        text = data.decode("latin-1")  # joint names written by older Windows exporters
    raw = parse_bvh(text, source=path)
    if raw.frame_count == 0:
        raise ValueError(f"{path}: the file has no frames ('Frames: 0')")

    parents = np.asarray(raw.parents, dtype=np.int64)
    offsets_file = np.asarray(raw.offsets, dtype=np.float64)
    diameter = _tree_diameter(parents, offsets_file)
    guessed = isinstance(length_unit, str) and length_unit.strip().lower() == "auto"
    unit = guess_length_unit(diameter) if guessed else length_unit
    scale = length_scale(unit, source=path)
    unit_name = unit if isinstance(unit, str) else f"{scale:g} m"

    rotations = _local_rotations(raw.values, raw.channels, raw.frame_count)
    translations = _local_translations(raw.values, raw.channels, offsets_file) * scale
    offsets = offsets_file * scale
    _, positions = bvh_forward_kinematics(parents, rotations, translations)

    keep = np.ones(len(raw.names), dtype=bool)
    if not include_end_sites:
        keep = ~np.asarray(raw.is_end_site)
        # end sites are leaves, so dropping them leaves parents valid after renumbering
        new_index = np.cumsum(keep) - 1
        parents = np.where(parents[keep] >= 0, new_index[np.maximum(parents[keep], 0)], -1)
    else:
        parents = parents[keep]
    names = tuple(n for n, k in zip(raw.names, keep) if k)
    channels = tuple(c for c, k in zip(raw.channels, keep) if k)
    orders = tuple(
        "".join(ch[0].lower() for ch in chans if ch.lower() in _ROTATION_CHANNELS)
        for chans in channels
    )
    skeleton = BvhSkeleton(
        names=names,
        parents=parents,
        offsets=offsets[keep],
        channels=channels,
        rotation_orders=orders,
        is_end_site=np.asarray(raw.is_end_site)[keep],
    )
    return MotionRecording(
        names=names,
        positions=positions[:, keep],
        fps=snap_fps(raw.frame_time, source=path),
        source=path,
        units_in_file=f"{unit_name} (guessed)" if guessed else unit_name,
        up_axis="+y",
        forward_axis="+z",
        rotations=rotations[:, keep],
        translations=translations[:, keep],
        skeleton=skeleton,
        format="bvh",
        metadata={
            "frame_time": raw.frame_time,
            "frame_count": raw.frame_count,
            "length_unit_guessed": guessed,
            "skeleton_diameter_m": diameter * scale,
        },
    )
