"""Small XML and number helpers for the MMM file readers and writers.

Numbers are read with correctly rounded decimal-to-binary conversion (NumPy / Python ``float``)
and written with the shortest decimal string that reads back to the same float64, so a file
read -> written -> read gives bit-identical arrays. Values stored in another decimal unit
(millimetres) are converted on the decimal text, by moving the decimal exponent: "914.742" mm
reads as float("914.742e-3") m (the double nearest 0.914742, which ``914.742 / 1000`` is not
always), and a float in metres is written as its shortest decimal with the point moved, which
reads back exactly for every float.
"""

from __future__ import annotations

import math
import os
import pathlib
import re
import xml.etree.ElementTree as ET
from collections.abc import Iterable, Mapping, Sequence
from decimal import Decimal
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


def shift_decimal(token: str, exponent: int) -> str:
    """The decimal ``token`` times 10**exponent as a decimal string (exact: the exponent moves)."""
    head, _, exp = token.lower().partition("e")
    return f"{head}e{int(exp or 0) + exponent}"


def scaled_token(x: float, exponent: int) -> str:
    """Decimal string of ``x * 10**exponent`` that reads back to ``x`` exactly.

    The shortest decimal of ``x`` (``repr``) with its decimal point moved, so reading it with
    :func:`shift_decimal` by ``-exponent`` gives back ``x`` bit for bit for every finite float
    (metres written as millimetres: ``exponent=3``). Plain notation for magnitudes in [1e-4, 1e16),
    otherwise ``1.5e-05`` style, as ``repr`` and C++ streams write.
    """
    if not math.isfinite(x):
        raise ValueError(f"cannot write the non-finite number {x!r}")
    d = Decimal(repr(float(x))).scaleb(exponent).normalize()
    if d.is_zero():
        return "-0" if math.copysign(1.0, x) < 0 else "0"
    if -4 <= d.adjusted() < 16:
        return format(d, "f")
    return re.sub(r"e([+-])(\d)$", r"e\g<1>0\2", format(d, "e"))


def scaled_tokens(values: Iterable[float], exponent: int) -> str:
    """Space-separated :func:`scaled_token` of each value."""
    return " ".join(scaled_token(v, exponent) for v in values)


def frame_values(
    texts: Sequence[str | None],
    width: int,
    *,
    where: str,
    field: str,
    frame_label: str = "frame",
    exponent: int = 0,
) -> np.ndarray:
    """Parse one whitespace-separated row of ``width`` finite numbers per frame.

    Args:
        texts: the element text of each frame (None for an empty element).
        width: the number of values each frame must have.
        where: the file and motion, for the error messages.
        field: the element name ("JointPosition").
        frame_label: what a row is called in the messages ("frame", "measurement").
        exponent: return the file values times 10**exponent, converted exactly from the decimal
            text (``-3``: millimetres in the file, metres returned, the float nearest the
            decimal value in metres).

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
    if exponent:
        arr = np.array([float(shift_decimal(tok, exponent)) for tok in flat], dtype=np.float64)
        arr = arr.reshape(len(rows), width)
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
