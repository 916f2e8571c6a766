"""The common result type of the motion-capture readers, units and frame conversion.

Every reader returns a :class:`MotionRecording`: named points with positions in metres in the
file's own world frame (NaN where a marker is missing), the frame rate, and, for BVH, the local
joint rotations and the skeleton. :func:`to_project_frame` turns a recording into the project's
body frame (the MMM model frame of DESIGN.md: +x the subject's right, +y forward, +z up).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from types import MappingProxyType
from typing import Any, NamedTuple

import numpy as np


# ----------------------------------------------------------------------------- units

LENGTH_UNITS: dict[str, float] = {
    "m": 1.0,
    "cm": 0.01,
    "mm": 0.001,
    "in": 0.0254,
    "inch": 0.0254,
    # The CMU ASF/AMC skeleton unit (and BVH files converted from it, such as the cgspeed
    # releases): lengths are inches scaled by 1 / 0.45, see mocap.cs.cmu.edu/faqs.php.
    "cmu": 0.0254 / 0.45,
}
"""Metres per file unit for the length units the readers understand."""


def length_scale(unit: str | float, *, source: str = "") -> float:
    """Metres per file unit.

    Args:
        unit: a name of :data:`LENGTH_UNITS` (case-insensitive) or a positive number of metres
            per file unit.
        source: the file the unit comes from, for the error message.

    Returns:
        The scale factor from file units to metres.
    """
    where = f" in {source}" if source else ""
    if isinstance(unit, (int, float)) and not isinstance(unit, bool):
        if not (math.isfinite(unit) and unit > 0):
            raise ValueError(f"length unit scale{where} must be a positive number, got {unit!r}")
        return float(unit)
    if not isinstance(unit, str) or unit.strip().lower() not in LENGTH_UNITS:
        raise ValueError(
            f"unknown length unit {unit!r}{where}; known units: {', '.join(LENGTH_UNITS)} "
            "(or a number of metres per file unit)"
        )
    return LENGTH_UNITS[unit.strip().lower()]


# ----------------------------------------------------------------------------- result types


class BvhSkeleton(NamedTuple):
    """The joint hierarchy of a BVH file (in metres).

    Joints are in file order (depth first), so every parent comes before its children. End sites
    are included as joints without channels, named ``"<parent>_End"``.
    """

    names: tuple[str, ...]
    """Joint names, K of them."""
    parents: np.ndarray
    """int [K]: index of each joint's parent, -1 for a root."""
    offsets: np.ndarray
    """float64 [K, 3]: the OFFSET of each joint in its parent's frame, metres."""
    channels: tuple[tuple[str, ...], ...]
    """The CHANNELS of each joint as written in the file (empty for end sites)."""
    rotation_orders: tuple[str, ...]
    """Each joint's rotation channel order in lower case, e.g. ``"zxy"``: the local rotation is
    R = R_z R_x R_y (intrinsic, the BVH convention); ``""`` for a joint without rotations."""
    is_end_site: np.ndarray
    """bool [K]: True for End Site entries."""


class MotionRecording(NamedTuple):
    """Per-frame 3-D positions of named joints or markers, read from a motion-capture file.

    Positions are in metres, in the file's world frame; :attr:`up_axis` and :attr:`forward_axis`
    say how that frame is oriented, :func:`to_project_frame` converts it to the project's body
    frame.
    """

    names: tuple[str, ...]
    """Joint or marker names, K of them, as written in the file (Vicon subject prefixes such as
    ``"ADL001:"`` are kept; marker sets match names with or without them)."""
    positions: np.ndarray
    """float64 [T, K, 3], metres; NaN where a marker is missing or occluded."""
    fps: float
    """Frames per second (1 / frame time, snapped to an integer when within 1e-4 of one)."""
    source: str
    """The path the recording was read from ("" when built in memory)."""
    units_in_file: str
    """The length unit of the file's numbers, e.g. ``"mm"``; BVH files do not state theirs, see
    :func:`jaxmocap.io.read_bvh`."""
    up_axis: str | None
    """The file frame's up direction as a signed axis (``"+y"``, ``"+z"``), None if unknown."""
    forward_axis: str | None = None
    """The direction the subject faces in the file frame (``"+z"``), None where the file does not
    define it (marker files: it depends on where the subject stood in the lab)."""
    rotations: np.ndarray | None = None
    """float64 [T, K, 3, 3]: local joint rotations (child to parent frame), BVH only."""
    translations: np.ndarray | None = None
    """float64 [T, K, 3]: local joint translations in the parent's frame, metres (the OFFSET, or the
    position channels where a joint has them), BVH only."""
    skeleton: BvhSkeleton | None = None
    """The joint hierarchy, BVH only."""
    format: str = ""
    """``"bvh"``, ``"c3d"`` or ``"vicon_csv"``."""
    metadata: Mapping[str, Any] = MappingProxyType({})
    """Format-specific extras (frame time, first frame number, C3D screen axes, ...)."""

    @property
    def num_frames(self) -> int:
        """T, the number of frames."""
        return int(self.positions.shape[0])

    def index(self, name: str) -> int:
        """Index of a joint/marker name (exact match), with a clear error when it is unknown."""
        try:
            return self.names.index(name)
        except ValueError:
            raise ValueError(
                f"{name!r} is not a joint/marker of {self.source or 'this recording'}; "
                f"names are: {', '.join(self.names)}"
            ) from None


def resolve_name(names: tuple[str, ...] | list[str], name: str) -> int | None:
    """Index of ``name`` in ``names``: an exact match, else the one entry whose part after a
    Vicon subject prefix (``"ADL001:RSHO1"`` -> ``"RSHO1"``) equals it; None when there is none.

    Raises:
        ValueError: when the unprefixed name matches several entries (several subjects).
    """
    names = list(names)
    if name in names:
        return names.index(name)
    hits = [k for k, n in enumerate(names) if ":" in n and n.rsplit(":", 1)[1] == name]
    if len(hits) > 1:
        raise ValueError(
            f"marker {name!r} is ambiguous: it matches {', '.join(names[k] for k in hits)}; "
            "use the subject-prefixed name"
        )
    return hits[0] if hits else None


def snap_fps(frame_time_or_rate: float, *, is_rate: bool = False, source: str = "") -> float:
    """Frame rate from a frame time (or a rate), snapped to an integer within 1e-4 relative.

    BVH files write the frame time rounded (``0.0333333``); 1 / 0.0333333 = 30.000003 is meant as
    30 fps.
    """
    value = float(frame_time_or_rate)
    what = "frame rate" if is_rate else "frame time"
    if not (math.isfinite(value) and value > 0):
        raise ValueError(f"{source}: {what} must be a positive number, got {frame_time_or_rate!r}")
    fps = value if is_rate else 1.0 / value
    nearest = round(fps)
    if nearest > 0 and abs(fps - nearest) <= 1e-4 * fps:
        return float(nearest)
    return fps


def check_frames(positions: np.ndarray, source: str) -> None:
    """Raise a clear error for a recording without frames or points."""
    if positions.ndim != 3 or positions.shape[-1] != 3:
        raise ValueError(f"{source}: positions must have shape [T, K, 3], got {positions.shape}")
    if positions.shape[0] == 0:
        raise ValueError(f"{source}: the file has no frames")
    if positions.shape[1] == 0:
        raise ValueError(f"{source}: the file has no joints or markers")


# ----------------------------------------------------------------------------- frames

_AXES = {"x": 0, "y": 1, "z": 2}


def axis_vector(axis: str) -> np.ndarray:
    """Unit vector of a signed axis name: ``"+x"``, ``"-z"``, ``"y"`` (= ``"+y"``)."""
    if not isinstance(axis, str):
        raise ValueError(f"axis must be a string such as '+y' or '-z', got {axis!r}")
    text = axis.strip().lower()
    sign = -1.0 if text.startswith("-") else 1.0
    letter = text.lstrip("+-")
    if letter not in _AXES or len(text) - len(letter) > 1:
        raise ValueError(f"axis must be one of +x, -x, +y, -y, +z, -z, got {axis!r}")
    v = np.zeros(3)
    v[_AXES[letter]] = sign
    return v


def project_frame_rotation(up_axis: str, forward_axis: str) -> np.ndarray:
    """Rotation A taking file-frame vectors to the project's body frame.

    The body frame (MMM model frame, DESIGN.md) has +x to the subject's right, +y forward and +z up,
    so its rows are right = forward x up, forward, up expressed in the file frame.

    Args:
        up_axis: the file's up direction, e.g. ``"+y"``.
        forward_axis: the direction the subject faces in the file, e.g. ``"+z"``.

    Returns:
        float64 [3, 3] proper rotation with A @ up = e_z and A @ forward = e_y.
    """
    up, fwd = axis_vector(up_axis), axis_vector(forward_axis)
    if abs(float(up @ fwd)) > 0.5:
        raise ValueError(
            f"up axis {up_axis!r} and forward axis {forward_axis!r} must be perpendicular"
        )
    right = np.cross(fwd, up)
    return np.stack([right, fwd, up])


def to_project_frame(
    recording: MotionRecording,
    *,
    up_axis: str | None = None,
    forward_axis: str | None = None,
) -> MotionRecording:
    """Rotate a recording into the project's body frame (+x right, +y forward, +z up, metres).

    Up/forward per reader: BVH files are +y up and face +z by convention (both checked on the
    shared Bandai and CMU files); C3D and Vicon CSV files are +z up (Vicon, Qualisys); where the
    subject faces in a marker file depends on the lab, so give ``forward_axis`` (the shared
    data sets' values are in their marker-set files, :func:`jaxmocap.io.load_marker_set`).

    Positions, root rotations and root offsets/translations are rotated; local rotations below the
    root are unchanged, so forward kinematics of the result gives the rotated positions. The origin
    is not moved.

    Args:
        recording: the recording to convert.
        up_axis: the file's up direction; defaults to ``recording.up_axis``.
        forward_axis: the subject's facing direction; defaults to ``recording.forward_axis``.

    Returns:
        A new recording with ``up_axis="+z"`` and ``forward_axis="+y"``.
    """
    up = up_axis if up_axis is not None else recording.up_axis
    fwd = forward_axis if forward_axis is not None else recording.forward_axis
    name = recording.source or "recording"
    if up is None:
        raise ValueError(f"{name}: the up axis is unknown; pass up_axis (e.g. '+z')")
    if fwd is None:
        raise ValueError(
            f"{name}: the subject's facing direction is unknown for this file; pass forward_axis "
            "(e.g. '+y', or the marker set's forward_axis)"
        )
    a = project_frame_rotation(up, fwd)
    positions = np.einsum("ij,tkj->tki", a, recording.positions)
    rotations, translations, skeleton = recording.rotations, recording.translations, None
    if recording.skeleton is not None:
        roots = recording.skeleton.parents < 0
        offsets = recording.skeleton.offsets.copy()
        offsets[roots] = offsets[roots] @ a.T
        skeleton = recording.skeleton._replace(offsets=offsets)
        if rotations is not None:
            rotations = rotations.copy()
            rotations[:, roots] = np.einsum("ij,tkjl->tkil", a, rotations[:, roots])
        if translations is not None:
            translations = translations.copy()
            translations[:, roots] = translations[:, roots] @ a.T
    return recording._replace(
        positions=positions,
        rotations=rotations,
        translations=translations,
        skeleton=skeleton if skeleton is not None else recording.skeleton,
        up_axis="+z",
        forward_axis="+y",
    )
