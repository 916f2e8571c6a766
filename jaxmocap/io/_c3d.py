"""C3D reader on top of ezc3d: marker positions in metres, rate, missing markers as NaN.

Missing data: the C3D residual word is negative for a point that is not valid in a frame (ezc3d
already writes NaN coordinates there); a point written as exactly (0, 0, 0) is the other common
"missing" marker of older writers and also becomes NaN. A residual of exactly 0 is *not* missing: it
marks a valid point that was interpolated or computed (every point of the Qualisys test file has
residual 0).

Truncation: ezc3d reads a file cut short in its data section without complaint (fewer frames, and it
rewrites POINT:FRAMES to match), so the frame range is read from the raw header and compared.
"""

from __future__ import annotations

import os
import struct

import numpy as np

from ._motion import MotionRecording, check_frames, length_scale, snap_fps


def _header_frame_range(path: str) -> tuple[int, int] | None:
    """(first, last) 3-D frame numbers from the C3D header, or None if they cannot be trusted.

    Word 4 and 5 of the 512-byte header block hold them as 16-bit integers, little-endian for the
    Intel and DEC processor types and big-endian for MIPS (processor byte 83 + type, in the
    parameter block's fourth byte).
    """
    with open(path, "rb") as f:
        head = f.read(512)
        if len(head) < 512:
            return None
        param_block = head[0]
        f.seek(max(param_block - 1, 0) * 512 + 3)
        proc = f.read(1)
    endian = ">" if proc and proc[0] == 86 else "<"
    first, last = struct.unpack(endian + "HH", head[6:10])
    if last == 0xFFFF or last < first:  # 16-bit overflow: longer files keep the count elsewhere
        return None
    return first, last


def read_c3d(path: str | os.PathLike) -> MotionRecording:
    """Read the 3-D points of a C3D file.

    Frame: the lab frame of the file. C3D files from Vicon and Qualisys are +z up (both shared
    files are; ``metadata`` keeps POINT:X_SCREEN / Y_SCREEN, whose sign is not reliable: the
    Qualisys file says ``-Z`` for data that is +z up). Where the subject faces is not known from
    the file, so ``forward_axis`` is None.

    Args:
        path: the .c3d file.

    Returns:
        A :class:`MotionRecording` of the POINT labels, positions [T, K, 3] in metres (POINT:UNITS
        converted) with NaN for missing points, and the POINT:RATE.
    """
    try:
        import ezc3d
    except ImportError:  # pragma: no cover - ezc3d is a dependency
        raise ImportError("reading C3D files needs the ezc3d package (pip install ezc3d)") from None

    path = os.fspath(path)
    if not os.path.exists(path):
        raise FileNotFoundError(f"C3D file not found: {path}")
    if os.path.isdir(path):
        raise ValueError(f"{path} is a directory, not a C3D file")
    size = os.path.getsize(path)
    if size == 0:
        raise ValueError(f"{path}: the file is empty")
    if size < 1024:
        raise ValueError(
            f"{path}: truncated or not a C3D file ({size} bytes; a C3D file has at least a "
            "512-byte header and a parameter block)"
        )
    try:
        c3d = ezc3d.c3d(path)
    except (RuntimeError, OSError, ValueError, IndexError) as e:
        raise ValueError(f"{path}: not a readable C3D file (truncated or corrupt): {e}") from None

    params = c3d["parameters"]
    point = params.get("POINT", {})
    labels_param = point.get("LABELS", {}).get("value", [])
    labels = list(labels_param)
    for extra in ("LABELS2", "LABELS3", "LABELS4"):
        if extra in point:
            labels += list(point[extra]["value"])
    points = np.asarray(c3d["data"]["points"], dtype=np.float64)  # [4, K, T]
    num_points = points.shape[1]
    labels = [str(s).strip() for s in labels[:num_points]]
    if len(labels) < num_points:
        labels += [f"point_{k}" for k in range(len(labels), num_points)]
    if len(set(labels)) != len(labels):
        repeated = sorted({s for s in labels if labels.count(s) > 1})
        raise ValueError(f"{path}: POINT:LABELS must be unique, repeated: {', '.join(repeated)}")

    frame_range = _header_frame_range(path)
    expected = None if frame_range is None else frame_range[1] - frame_range[0] + 1
    num_frames = points.shape[2]
    if expected is not None and num_frames < expected:
        raise ValueError(
            f"{path}: truncated C3D: the header announces {expected} frames "
            f"({frame_range[0]}..{frame_range[1]}), the data section holds {num_frames}"
        )
    if num_frames == 0:
        raise ValueError(f"{path}: the file has no frames")
    if num_points == 0:
        raise ValueError(f"{path}: the file has no 3-D points")

    units_value = point.get("UNITS", {}).get("value", [])
    unit = str(units_value[0]).strip() if len(units_value) else ""
    if not unit:
        raise ValueError(
            f"{path}: POINT:UNITS is missing, so the length unit of the points is unknown"
        )
    scale = length_scale(unit, source=f"{path} (POINT:UNITS)")

    rate_value = point.get("RATE", {}).get("value", [])
    rate = float(rate_value[0]) if len(rate_value) else float(c3d["header"]["points"]["frame_rate"])
    fps = snap_fps(rate, is_rate=True, source=f"{path} (POINT:RATE)")

    xyz = np.ascontiguousarray(np.transpose(points[:3], (2, 1, 0)))  # [T, K, 3]
    residuals = np.asarray(c3d["data"]["meta_points"]["residuals"], dtype=np.float64)[0].T
    missing = (residuals < 0) | np.all(xyz == 0.0, axis=-1) | ~np.all(np.isfinite(xyz), axis=-1)
    xyz = np.where(missing[..., None], np.nan, xyz * scale)

    x_screen = point.get("X_SCREEN", {}).get("value", [])
    y_screen = point.get("Y_SCREEN", {}).get("value", [])
    up_axis = "+z"
    if len(y_screen) and str(y_screen[0]).strip().lstrip("+-").lower() in ("x", "y", "z"):
        up_axis = "+" + str(y_screen[0]).strip().lstrip("+-").lower()
    check_frames(xyz, path)
    return MotionRecording(
        names=tuple(labels),
        positions=xyz,
        fps=fps,
        source=path,
        units_in_file=unit,
        up_axis=up_axis,
        forward_axis=None,
        format="c3d",
        metadata={
            "first_frame": int(c3d["header"]["points"]["first_frame"]),
            "x_screen": str(x_screen[0]) if len(x_screen) else None,
            "y_screen": str(y_screen[0]) if len(y_screen) else None,
            "missing_fraction": float(missing.mean()),
            "subjects": tuple(sorted({n.split(":", 1)[0] for n in labels if ":" in n})),
        },
    )
