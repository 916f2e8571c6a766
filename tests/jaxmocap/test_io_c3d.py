"""C3D reader: counts, rates and units of the shared files, marker positions against an
independent decoding of the raw bytes, missing markers as NaN, unit conversion, bad files."""

import struct

import ezc3d
import numpy as np
import pytest

from jaxmocap import io as jio

FILES = [
    # name, frames, markers, rate, first frame (0-based, as ezc3d and the header say)
    ("ezc3d-testFiles_Vicon.c3d", 580, 51, 100.0, 0),
    ("ezc3d-testFiles_Qualisys.c3d", 340, 55, 200.0, 704),
]


def _raw_points(path, frames):
    """Decode 3-D points of some frames straight from the file bytes (Intel, float data).

    Header words (16-bit): 2 = points, 3 = analog values per 3-D frame, 4/5 = first/last frame,
    7-8 = scale (float32, negative for float data), 9 = first data block. Each frame holds
    points x (x, y, z, residual word) then the analog values, as float32. A negative residual word
    marks an invalid point.
    """
    data = path.read_bytes()
    head = data[:512]
    n_points, n_analog = struct.unpack("<HH", head[2:6])
    (scale,) = struct.unpack("<f", head[12:16])
    (start_block,) = struct.unpack("<H", head[16:18])
    assert scale < 0, "the shared files store floats"
    proc = data[(head[0] - 1) * 512 + 3]
    assert proc == 84, "the shared files are Intel"
    frame_words = 4 * n_points + n_analog
    out = []
    for f in frames:
        offset = (start_block - 1) * 512 + f * frame_words * 4
        words = np.frombuffer(data, "<f4", count=4 * n_points, offset=offset).reshape(n_points, 4)
        xyz = words[:, :3].astype(float)
        xyz[words[:, 3] < 0] = np.nan
        out.append(xyz)
    return np.stack(out)


@pytest.mark.parametrize("name, frames, markers, rate, first", FILES)
def test_shared_files(shared_data, name, frames, markers, rate, first):
    path = shared_data / "motion" / "c3d" / name
    rec = jio.read_motion(path)
    assert rec.format == "c3d" and rec.num_frames == frames and len(rec.names) == markers
    assert rec.fps == rate and rec.units_in_file == "mm" and rec.up_axis == "+z"
    assert rec.metadata["first_frame"] == first
    assert rec.positions.dtype == np.float64
    picks = [0, 1, frames // 3, frames - 1]
    raw = _raw_points(path, picks) / 1000.0
    np.testing.assert_allclose(rec.positions[picks], raw, rtol=0, atol=1e-9, equal_nan=True)


def test_missing_markers_vicon(shared_data):
    path = shared_data / "motion" / "c3d" / "ezc3d-testFiles_Vicon.c3d"
    rec = jio.read_c3d(path)
    c3d = ezc3d.c3d(str(path))
    residual = c3d["data"]["meta_points"]["residuals"][0].T  # [T, K]
    missing = np.isnan(rec.positions).any(-1)
    np.testing.assert_array_equal(missing, residual < 0)
    assert missing.sum() == 305
    # residual 0 = valid (interpolated or computed) points, by far most of this file, kept
    assert np.sum(residual == 0) > 20000 and np.all(np.isfinite(rec.positions[residual == 0]))
    # names as in the file (subject prefix kept) and looked up with or without the prefix
    assert rec.names[8] == "Daphnee:ASISr"
    assert jio.resolve_name(rec.names, "ASISr") == 8


def test_qualisys_has_no_missing(shared_data):
    rec = jio.read_c3d(shared_data / "motion" / "c3d" / "ezc3d-testFiles_Qualisys.c3d")
    assert np.all(np.isfinite(rec.positions))
    # a walking trial, +z up: the head markers are well above the feet
    head = rec.positions[:, rec.index("L_HDF"), 2]
    foot = rec.positions[:, rec.index("L_FM1"), 2]
    assert np.all(head - foot > 1.2)


def _write_c3d(path, points_mm, labels, units="mm", rate=50.0):
    c3d = ezc3d.c3d()
    c3d["parameters"]["POINT"]["RATE"]["value"] = [rate]
    c3d["parameters"]["POINT"]["LABELS"]["value"] = tuple(labels)
    c3d["parameters"]["POINT"]["UNITS"]["value"] = [units]
    data = np.ones((4, len(labels), points_mm.shape[0]))
    data[:3] = np.transpose(points_mm, (2, 1, 0))
    c3d["data"]["points"] = data
    c3d.write(str(path))


def test_written_file_units_and_missing(tmp_path, getkey):
    rng = np.random.default_rng(3)
    pts = rng.uniform(-900, 900, size=(6, 3, 3))
    pts[2, 1] = np.nan  # ezc3d writes an invalid point (negative residual)
    pts[4, 0] = 0.0  # the old "missing" convention
    for units, scale in (("mm", 1e-3), ("m", 1.0)):
        path = tmp_path / f"t_{units}.c3d"
        _write_c3d(path, pts, ["a", "b", "c"], units=units)
        rec = jio.read_motion(path)
        assert rec.fps == 50.0 and rec.units_in_file == units
        expect = pts * scale
        expect[4, 0] = np.nan
        np.testing.assert_allclose(rec.positions, expect, rtol=1e-6, equal_nan=True)


def test_unknown_units(tmp_path):
    path = tmp_path / "furlong.c3d"
    _write_c3d(path, np.ones((3, 1, 3)), ["a"], units="furlong")
    with pytest.raises(ValueError, match="unknown length unit 'furlong'"):
        jio.read_c3d(path)


def test_truncated_and_corrupt(shared_data, tmp_path):
    src = (shared_data / "motion" / "c3d" / "ezc3d-testFiles_Vicon.c3d").read_bytes()
    for cut in (len(src) // 2, len(src) - 10, 14336):  # mid-data, the last frame, no data at all
        path = tmp_path / f"cut{cut}.c3d"
        path.write_bytes(src[:cut])
        with pytest.raises(ValueError, match="truncated C3D: the header announces 580 frames"):
            jio.read_motion(path)
    for cut in (600, 4000):  # inside the parameter section
        path = tmp_path / f"head{cut}.c3d"
        path.write_bytes(src[:cut])
        with pytest.raises(ValueError, match="truncated or"):
            jio.read_motion(path)
    path = tmp_path / "garbage.c3d"
    path.write_bytes(b"not a c3d file at all " * 100)
    with pytest.raises(ValueError, match="not a readable C3D file"):
        jio.read_motion(path)
