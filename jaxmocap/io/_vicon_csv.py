"""Vicon Nexus CSV reader (the "Trajectories" section of a Nexus CSV export).

Layout of the section, one row each: ``Trajectories``; the frame rate; the marker labels (one per
X/Y/Z column triple, usually prefixed by the subject, ``ADL001:RSHO1``);
``Frame,Sub Frame,X,Y,Z,...``; the units (``mm``); then one row per frame until a blank row or the
end of the file. Empty cells are frames where the marker was not seen and become NaN. Other
sections (Devices, Model Outputs, ...) are skipped.
"""

from __future__ import annotations

import csv
import os

import numpy as np

from ._motion import MotionRecording, length_scale, snap_fps


def _is_blank(row: list[str]) -> bool:
    return not any(cell.strip() for cell in row)


def read_vicon_csv(path: str | os.PathLike) -> MotionRecording:
    """Read the marker trajectories of a Vicon Nexus CSV export.

    Frame: the Vicon lab frame, +z up; where the subject faces depends on the lab (UE-ADL: +y,
    see its marker set), so ``forward_axis`` is None.

    Args:
        path: the .csv file.

    Returns:
        A :class:`MotionRecording` with the marker labels as written (subject prefix kept),
        positions [T, K, 3] in metres (NaN for empty cells) and the section's frame rate;
        ``metadata["first_frame"]`` is the first Frame number, ``metadata["subjects"]`` the label
        prefixes.
    """
    path = os.fspath(path)
    if not os.path.exists(path):
        raise FileNotFoundError(f"Vicon CSV file not found: {path}")
    if os.path.isdir(path):
        raise ValueError(f"{path} is a directory, not a CSV file")
    with open(path, encoding="utf-8-sig", newline="") as f:
        try:
            text = f.read()
        except UnicodeDecodeError as e:
            raise ValueError(f"{path}: not a text CSV file ({e})") from None
    if not text.strip():
        raise ValueError(f"{path}: the file is empty")
    rows = list(csv.reader(text.splitlines()))

    start = next(
        (i for i, r in enumerate(rows) if r and r[0].strip().lower() == "trajectories"), None
    )
    if start is None:
        raise ValueError(
            f"{path}: no 'Trajectories' section; expected a Vicon Nexus CSV export whose marker "
            "section starts with a 'Trajectories' row"
        )

    def row(offset: int, what: str) -> list[str]:
        if start + offset >= len(rows):
            raise ValueError(f"{path}: truncated Vicon CSV: the file ends before the {what} row")
        return rows[start + offset]

    rate_row = row(1, "frame rate")
    try:
        rate = float(rate_row[0])
    except (IndexError, ValueError):
        raise ValueError(
            f"{path}, line {start + 2}: expected the frame rate after 'Trajectories', got "
            f"{','.join(rate_row)!r}"
        ) from None
    fps = snap_fps(rate, is_rate=True, source=f"{path}, line {start + 2}")
    labels_row = row(2, "marker label")
    header = [c.strip() for c in row(3, "'Frame,Sub Frame,X,Y,Z'")]
    if len(header) < 2 or header[0].lower() != "frame" or header[1].lower() != "sub frame":
        raise ValueError(
            f"{path}, line {start + 4}: expected 'Frame,Sub Frame,X,Y,Z,...', got "
            f"{','.join(header[:5])!r}"
        )
    units_row = [c.strip() for c in row(4, "units")]

    names: list[str] = []
    columns: list[int] = []
    for col, cell in enumerate(labels_row):
        label = cell.strip()
        if not label:
            continue
        if col < 2 or [h.lower() for h in header[col : col + 3]] != ["x", "y", "z"]:
            raise ValueError(
                f"{path}, line {start + 3}: marker {label!r} (column {col + 1}) is not over an "
                "X,Y,Z column triple"
            )
        names.append(label)
        columns.append(col)
    if not names:
        raise ValueError(f"{path}, line {start + 3}: no marker labels in the Trajectories section")
    if len(set(names)) != len(names):
        repeated = sorted({n for n in names if names.count(n) > 1})
        raise ValueError(f"{path}: marker labels must be unique, repeated: {', '.join(repeated)}")

    units = {units_row[c + j] if c + j < len(units_row) else "" for c in columns for j in range(3)}
    if len(units) != 1 or "" in units:
        raise ValueError(
            f"{path}, line {start + 5}: expected one length unit for all X,Y,Z columns, got "
            f"{sorted(units)}"
        )
    (unit,) = units
    scale = length_scale(unit, source=f"{path}, line {start + 5}")

    width = columns[-1] + 3
    data: list[list[str]] = []
    frame_numbers: list[int] = []
    for i in range(start + 5, len(rows)):
        r = rows[i]
        if _is_blank(r):
            break
        if len(r) < width:
            raise ValueError(
                f"{path}, line {i + 1}: truncated Vicon CSV: the row has {len(r)} cells, the "
                f"markers need {width}"
            )
        try:
            frame_numbers.append(int(float(r[0])))
            data.append([c.strip() for c in r[:width]])
        except ValueError:
            raise ValueError(f"{path}, line {i + 1}: bad frame number {r[0]!r}") from None
    if not data:
        raise ValueError(f"{path}: the file has no frames (the Trajectories section has no data)")

    def number(cell: str, line: int) -> float:
        if not cell:
            return np.nan
        try:
            value = float(cell)
        except ValueError:
            raise ValueError(f"{path}, line {line}: not a number: {cell!r}") from None
        if not np.isfinite(value):  # a missing marker is an empty cell, never 'nan' or 'inf'
            raise ValueError(f"{path}, line {line}: not a finite number: {cell!r}")
        return value

    idx = np.asarray(columns)[:, None] + np.arange(3)  # [K, 3]
    values = np.array(
        [[number(r[c], start + 6 + t) for c in idx.ravel()] for t, r in enumerate(data)],
        dtype=np.float64,
    ).reshape(len(data), len(names), 3)
    positions = values * scale
    # a marker is missing as a whole when any coordinate is empty
    positions[np.any(np.isnan(positions), axis=-1)] = np.nan
    subjects = sorted({n.split(":", 1)[0] for n in names if ":" in n})
    return MotionRecording(
        names=tuple(names),
        positions=positions,
        fps=fps,
        source=path,
        units_in_file=unit,
        up_axis="+z",
        forward_axis=None,
        format="vicon_csv",
        metadata={"first_frame": frame_numbers[0], "subjects": tuple(subjects)},
    )
