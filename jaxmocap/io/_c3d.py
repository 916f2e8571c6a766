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

import math
import os
import struct

import numpy as np

from ._motion import MotionRecording, check_frames, length_scale, snap_fps


_PROCESSORS = {84: "<", 85: "<", 86: ">"}  # Intel, DEC (little-endian integers), MIPS
_PARAM_TYPES = {-1: 1, 1: 1, 2: 2, 4: 4}  # data type -> bytes per element
_MAX_DIMS = 7
_CORRUPT = "not a readable C3D file (truncated or corrupt): "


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


def _check_structure(path: str, size: int) -> int:
    """Check the header and the parameter section of a C3D file before ezc3d reads it.

    ezc3d (1.7) crashes the interpreter (segmentation fault) or spends tens of seconds on some
    damaged files, e.g. a parameter with more than 7 dimensions or a name length that runs past
    the section. This walks the parameter records as the C3D format defines them (name length,
    group id, name, offset to the next record, then for a parameter its type, dimensions, data and
    description) and refuses a file whose records do not fit, so that only structurally sound
    files reach ezc3d.

    Returns:
        The number of 3-D points the header announces (word 2).

    Raises:
        ValueError: naming the file and the first inconsistency found.
    """

    def bad(detail: str) -> ValueError:
        return ValueError(f"{path}: {_CORRUPT}{detail}")

    with open(path, "rb") as f:
        head = f.read(512)
        param_block = head[0]
        if param_block < 2:
            raise bad(
                f"header byte 1 (first parameter block) is {param_block}, "
                "it must be at least 2"
            )
        start = (param_block - 1) * 512
        if start + 4 > size:
            raise bad(
                f"the parameter section starts at byte {start}, the file has "
                f"{size} bytes"
            )
        f.seek(start)
        section_head = f.read(4)
        num_blocks, proc = section_head[2], section_head[3]
        endian = _PROCESSORS.get(proc)
        if endian is None:
            raise bad(
                f"unknown processor type {proc} in the parameter section "
                "(84 Intel, 85 DEC, 86 MIPS)"
            )
        if num_blocks == 0:
            raise bad("the parameter section has 0 blocks")
        end = start + num_blocks * 512
        if end > size:
            raise bad(
                f"the parameter section needs {num_blocks} blocks (up to byte "
                f"{end}), the file has {size} bytes"
            )
        f.seek(start)
        section = f.read(num_blocks * 512)
    (data_block,) = struct.unpack(endian + "H", head[16:18])
    if data_block < param_block + num_blocks:
        raise bad(
            f"header: the data starts at block {data_block}, inside the "
            f"parameter section (blocks {param_block}..{param_block + num_blocks - 1})"
        )

    groups: set[int] = set()
    group_names: dict[int, str] = {}
    rates: dict[int, bytes] = {}  # group id -> the first 4 bytes of its RATE parameter (float)
    used_groups: dict[int, str] = {}
    pos = 4
    while pos + 2 <= len(section):
        name_len = abs(struct.unpack("b", section[pos : pos + 1])[0])
        if name_len == 0:
            break
        group = struct.unpack("b", section[pos + 1 : pos + 2])[0]
        name_end = pos + 2 + name_len
        if name_end + 2 > len(section) or group == 0:
            raise bad(f"parameter record at byte {start + pos}: name or group id out of range")
        name = section[pos + 2 : name_end].decode("latin-1")
        (offset,) = struct.unpack(endian + "h", section[name_end : name_end + 2])
        next_pos = name_end + offset if offset > 0 else len(section)
        if offset < 0 or next_pos > len(section):
            raise bad(
                f"parameter record {name!r} at byte {start + pos} (its link to the next "
                f"record, {offset}, points outside the parameter section)"
            )
        body = name_end + 2
        if group < 0:
            groups.add(-group)
            group_names[-group] = name.upper()
            needed = body + 1
        else:
            used_groups.setdefault(group, name)
            if body + 2 > next_pos:
                raise bad(f"parameter {name!r}: record too short")
            ptype = struct.unpack("b", section[body : body + 1])[0]
            ndims = section[body + 1]
            if ptype not in _PARAM_TYPES or ndims > _MAX_DIMS:
                raise bad(
                    f"parameter {name!r} at byte {start + pos} (data type {ptype}, "
                    f"{ndims} dimensions; C3D allows types -1, 1, 2, 4 and at most 7 dimensions)"
                )
            dims = section[body + 2 : body + 2 + ndims]
            count = int(np.prod(np.frombuffer(dims, np.uint8), dtype=np.int64)) if ndims else 1
            needed = body + 2 + ndims + count * _PARAM_TYPES[ptype] + 1
            if name.upper() == "RATE" and ptype == 4 and count >= 1 and needed <= next_pos:
                rates[group] = section[body + 2 + ndims : body + 6 + ndims]
        if needed <= next_pos:
            needed += section[needed - 1]  # the description's length byte, then its characters
        if needed > next_pos:
            raise bad(
                f"parameter record {name!r} at byte {start + pos} (its data runs past the "
                "next record)"
            )
        if offset == 0:
            break
        pos = next_pos
    orphans = sorted(set(used_groups) - groups)
    if orphans:
        raise bad(
            f"parameter {used_groups[orphans[0]]!r} belongs "
            f"to group {orphans[0]}, which is not defined"
        )
    if not groups:
        raise bad("the parameter section defines no group")
    point_group = next((g for g, n in group_names.items() if n == "POINT"), None)
    if point_group in rates and proc != 85:  # DEC floats are not IEEE; ezc3d converts those
        (rate,) = struct.unpack(endian + "f", rates[point_group])
        if not (math.isfinite(rate) and rate > 0):
            raise ValueError(f"{path} (POINT:RATE): frame rate must be a positive number, got {rate}")

    num_points, analog_words = struct.unpack(endian + "HH", head[2:6])
    first, last = struct.unpack(endian + "HH", head[6:10])
    if last != 0xFFFF and last >= first:
        # the sign bit of the scale factor (header words 7-8, a float; negative: float data)
        sign_byte = {84: 15, 85: 13, 86: 12}[proc]
        word = 4 if head[sign_byte] & 0x80 else 2
        frame_bytes = (4 * num_points + analog_words) * word
        frames = last - first + 1
        available = size - (data_block - 1) * 512
        if frame_bytes * frames > max(available, 0):
            raise ValueError(
                f"{path}: truncated C3D: the header announces {frames} frames ({first}..{last}) of "
                f"{frame_bytes} bytes, the data section holds {max(available, 0)} bytes "
                f"({max(available, 0) // frame_bytes if frame_bytes else 0} complete frames)"
            )
    return num_points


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
    header_points = _check_structure(path, size)
    try:
        c3d = ezc3d.c3d(path)
    except (RuntimeError, OSError, ValueError, IndexError) as e:
        raise ValueError(f"{path}: {_CORRUPT}{e}") from None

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
    if expected is not None and num_frames > expected:
        raise ValueError(
            f"{path}: corrupt C3D: the header announces {expected} frames "
            f"({frame_range[0]}..{frame_range[1]}), POINT:FRAMES says {num_frames}"
        )
    if num_points != header_points:
        raise ValueError(
            f"{path}: corrupt C3D: the header announces {header_points} 3-D points, POINT:USED says "
            f"{num_points}"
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
