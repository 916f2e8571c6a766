"""Atomic output files: write under a temporary name in the destination's folder, then rename.

A rename within one folder is atomic (``os.replace``), so a reader finds either no file (or the
previous one) or the complete new one, never a half-written file under the final name. An
exception or Ctrl-C removes the temporary file; a killed process leaves only a hidden
``.NAME.part.EXT`` beside the destination, which the next run of the same command replaces.
"""

from __future__ import annotations

import contextlib
import json
import os
import pathlib
from collections.abc import Iterator


def temporary_name(path: str | os.PathLike) -> pathlib.Path:
    """The hidden temporary name of ``path``: same folder (so the rename is atomic) and same
    extension (np.savez, matplotlib and OpenCV pick the file format from it)."""
    path = pathlib.Path(path)
    return path.with_name(f".{path.stem}.part{path.suffix}")


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike) -> Iterator[pathlib.Path]:
    """Yields a temporary name beside ``path`` and renames it to ``path`` only when the block
    completes, so an interrupted run never leaves a half-written file that looks complete."""
    path = pathlib.Path(path)
    tmp = temporary_name(path)
    try:
        yield tmp
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)


@contextlib.contextmanager
def atomic_paths(*paths: str | os.PathLike) -> Iterator[list[pathlib.Path]]:
    """:func:`atomic_path` for the files of one run: yields their temporary names and renames
    them all only after the whole block has completed, so an interruption in the middle leaves
    none of them under its final name (not a folder of some outputs that looks like a finished
    run). They are renamed in the given order: put a completion marker such as summary.json last.
    """
    with contextlib.ExitStack() as stack:
        # the stack leaves its contexts last-entered first: enter in reverse to rename in order
        tmps = [stack.enter_context(atomic_path(p)) for p in reversed(paths)]
        yield tmps[::-1]


def write_json(path: str | os.PathLike, data: dict, **dumps) -> None:
    """``data`` as indented JSON, written atomically (:func:`atomic_path`); ``dumps`` go to
    :func:`json.dumps` (e.g. ``default=str``)."""
    with atomic_path(path) as tmp:
        tmp.write_text(json.dumps(data, indent=2, **dumps) + "\n")
