"""Small XML and number helpers for the MMM file readers and writers.

Numbers are read with correctly rounded decimal-to-binary conversion (NumPy / Python ``float``)
and written with the shortest decimal string that reads back to the same float64, so a file
read -> written -> read gives bit-identical arrays. Values stored in the file in another unit
(millimetres) are written with the shortest string ``s`` for which ``float(s) / scale`` gives
back the value in SI units exactly, which is how the readers convert them.
"""

from __future__ import annotations

import math
import os
import pathlib
import xml.etree.ElementTree as ET
from collections.abc import Iterable, Mapping, Sequence
from xml.sax.saxutils import escape, quoteattr

import numpy as np


def read_xml_root(path: str | os.PathLike, *, what: str = "XML file") -> ET.Element:
    """Parse an XML file and return its root element, with clear errors.

    Args:
        path: the file.
        what: what the file should be, for the error messages ("MMM motion file").

    Returns:
        The root element.

    Raises:
        FileNotFoundError: the file does not exist (or is a directory).
        ValueError: the file is empty or is not well-formed XML (with line and column).
    """
    p = pathlib.Path(path)
    if not p.exists():
        raise FileNotFoundError(f"{what} not found: {p}")
    if p.is_dir():
        raise FileNotFoundError(f"{what} expected, but {p} is a directory")
    data = p.read_bytes()
    if not data.strip():
        raise ValueError(f"{p}: the file is empty, expected an {what}")
    try:
        return ET.fromstring(data)
    except ET.ParseError as err:
        line, col = err.position
        raise ValueError(
            f"{p}: not valid XML (line {line}, column {col}): {err}; expected an {what}"
        ) from None


def raw_xml(elem: ET.Element) -> str:
    """The XML text of one element (without the text that follows it in its parent)."""
    tail, elem.tail = elem.tail, None
    try:
        return ET.tostring(elem, encoding="unicode").strip()
    finally:
        elem.tail = tail


def float_token(x: float) -> str:
    """Shortest decimal string that reads back to ``x`` exactly ("0.01", "1", "-2e-05")."""
    if not math.isfinite(x):
        raise ValueError(f"cannot write the non-finite number {x!r}")
    s = repr(float(x))
    return s[:-2] if s.endswith(".0") else s


def float_tokens(values: Iterable[float]) -> str:
    """Space-separated :func:`float_token` of each value."""
    return " ".join(float_token(v) for v in values)


def scaled_token(x: float, scale: float) -> str:
    """Shortest decimal ``s`` with ``float(s) / scale == x`` (e.g. metres ``x`` written in mm).

    Such an ``s`` exists for every ``x`` that was read as ``float(s0) / scale`` (so file -> read ->
    write -> read is exact). For other values (computed in SI units), the nearest candidates
    around ``x * scale`` are tried; if none divides back exactly (possible where the grid of
    ``x * scale`` is coarser than that of ``x``), the closest one is used, an error below one unit
    in the last place of ``x``.
    """
    if not math.isfinite(x):
        raise ValueError(f"cannot write the non-finite number {x!r}")
    y = x * scale
    for digits in range(1, 18):
        s = f"{y:.{digits}g}"
        if float(s) / scale == x:
            return float_token(float(s))
    best, best_err = y, abs(y / scale - x)
    up = down = y
    for _ in range(8):
        up, down = math.nextafter(up, math.inf), math.nextafter(down, -math.inf)
        for cand in (up, down):
            err = abs(cand / scale - x)
            if err == 0.0:
                return float_token(cand)
            if err < best_err:
                best, best_err = cand, err
    return float_token(best)


def scaled_tokens(values: Iterable[float], scale: float) -> str:
    """Space-separated :func:`scaled_token` of each value."""
    return " ".join(scaled_token(v, scale) for v in values)


def frame_values(
    texts: Sequence[str | None], width: int, *, where: str, field: str, frame_label: str = "frame"
) -> np.ndarray:
    """Parse one whitespace-separated row of ``width`` finite numbers per frame.

    Args:
        texts: the element text of each frame (None for an empty element).
        width: the number of values each frame must have.
        where: the file and motion, for the error messages.
        field: the element name ("JointPosition").
        frame_label: what a row is called in the messages ("frame", "measurement").

    Returns:
        float64 array (len(texts), width).

    Raises:
        ValueError: naming the file, the field, the frame index and the counts or the bad token.
    """
    rows = [t.split() if t else [] for t in texts]
    for i, row in enumerate(rows):
        if len(row) != width:
            raise ValueError(
                f"{where}: {frame_label} {i}: {field} has {len(row)} values, expected {width}"
            )
    flat = [tok for row in rows for tok in row]
    try:
        arr = np.array(flat, dtype=np.float64).reshape(len(rows), width)
    except ValueError:
        for i, row in enumerate(rows):
            for j, tok in enumerate(row):
                try:
                    float(tok)
                except ValueError:
                    raise ValueError(
                        f"{where}: {frame_label} {i}: {field} value {j} is {tok!r}, not a number"
                    ) from None
        raise
    bad = np.argwhere(~np.isfinite(arr))
    if len(bad):
        i, j = (int(v) for v in bad[0])
        raise ValueError(
            f"{where}: {frame_label} {i}: {field} value {j} is {rows[i][j]!r}, not finite"
        )
    return arr


def parse_number(text: str | None, *, where: str, field: str) -> float:
    """One finite number from an element text or attribute value."""
    if text is None or not text.strip():
        raise ValueError(f"{where}: {field} is missing or empty")
    try:
        value = float(text)
    except ValueError:
        raise ValueError(f"{where}: {field} is {text.strip()!r}, not a number") from None
    if not math.isfinite(value):
        raise ValueError(f"{where}: {field} is {text.strip()!r}, not finite")
    return value


def attrs(values: Mapping[str, str]) -> str:
    """`` key="value"`` pairs, escaped, in the mapping's order."""
    return "".join(f" {k}={quoteattr(str(v))}" for k, v in values.items())


def text(value: str) -> str:
    """Escaped element text."""
    return escape(value)
