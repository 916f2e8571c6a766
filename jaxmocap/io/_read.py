"""``read_motion``: one entry point for the motion-capture formats, by file extension."""

from __future__ import annotations

import os

from ._bvh import read_bvh
from ._c3d import read_c3d
from ._motion import MotionRecording
from ._vicon_csv import read_vicon_csv


READERS = {".bvh": read_bvh, ".c3d": read_c3d, ".csv": read_vicon_csv}
"""File extension -> reader."""


def read_motion(path: str | os.PathLike, **kwargs) -> MotionRecording:
    """Read a motion-capture file by its extension: .bvh, .c3d or .csv (Vicon Nexus export).

    Args:
        path: the file.
        **kwargs: passed to the reader (e.g. ``length_unit=`` for :func:`read_bvh`).

    Returns:
        The :class:`MotionRecording`.

    Raises:
        FileNotFoundError: the file does not exist.
        ValueError: unknown extension, empty, truncated or frameless file, or bad content (the
            message names the file and, where it can, the line).
    """
    path = os.fspath(path)
    ext = os.path.splitext(path)[1].lower()
    reader = READERS.get(ext)
    if reader is None:
        raise ValueError(
            f"{path}: unknown motion file extension {ext or '(none)'!r}; supported: "
            f"{', '.join(sorted(READERS))}"
        )
    if not os.path.exists(path):
        raise FileNotFoundError(f"motion file not found: {path}")
    if os.path.isfile(path) and os.path.getsize(path) == 0:
        raise ValueError(f"{path}: the file is empty")
    return reader(path, **kwargs)
