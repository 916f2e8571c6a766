"""Property tests: every reader on random bytes, truncated, byte-mutated and retyped input.

The property: the reader either returns a sane result (finite numbers; NaN only where a marker is
missing) or raises exactly ValueError / FileNotFoundError whose message names the file, raised in
our own code (the innermost traceback frame is in jaxmocap/, kinematics/ or retarget/), never a
bare error from NumPy, OpenCV, ezc3d, the XML or JSON parser or JAX. Examples are derandomized, so
a run is reproducible; max_examples stays small to keep the suite fast.
"""

from __future__ import annotations

import copy
import json
import pathlib
import traceback

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings, strategies as st

from jaxmocap import io as jio
from jaxmocap.cameras import read_stereo_calibration
from kinematics import tree_from_urdf
from retarget import joint_map_from_dict, load_joint_map, read_mmm

from . import samples as S


FUZZ = settings(
    max_examples=30,
    deadline=None,
    derandomize=True,
    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
)
OUR_PACKAGES = ("/jaxmocap/", "/kinematics/", "/retarget/")
TOKENS = ["nan", "inf", "-inf", "1e999", "abc", "", "-1", "0", '"x"', "[]", "{", "<", "\x00"]


def _no_inf(a) -> bool:
    return not np.any(np.isinf(np.asarray(a, dtype=np.float64)))


def _finite(a) -> bool:
    return bool(np.all(np.isfinite(np.asarray(a, dtype=np.float64))))


def _check_bvh(r):
    assert _finite(r.positions) and _finite(r.rotations) and np.isfinite(r.fps) and r.fps > 0


def _check_markers(r):
    assert _no_inf(r.positions) and np.isfinite(r.fps) and r.fps > 0 and r.num_frames > 0


def _check_mmm(m):
    for a in (m.timestamps, m.root_position, m.root_rotation, m.joint_angles):
        assert _finite(a)
    assert np.all(np.diff(m.timestamps) > 0)


def _check_calib(rig):
    for cam in (rig.left, rig.right):
        for a in (cam.K, cam.distortion, cam.R_cam_from_world, cam.t_cam_from_world):
            assert _finite(a)


def _check_urdf(tree):
    assert _finite(tree.origins) and _finite(tree.axes)
    assert not np.any(np.isnan(np.asarray(tree.lower))) and not np.any(np.isnan(np.asarray(tree.upper)))


def _check_any(_):
    pass


READERS = {
    "bvh": (".bvh", jio.read_bvh, _check_bvh, lambda tmp: S.bvh_bytes()),
    "c3d": (".c3d", jio.read_c3d, _check_markers, lambda tmp: S.c3d_bytes(tmp)),
    "csv": (".csv", jio.read_vicon_csv, _check_markers, lambda tmp: S.vicon_csv_bytes()),
    "mmm": (".xml", read_mmm, _check_mmm, lambda tmp: S.mmm_bytes()),
    "calib": (".yaml", read_stereo_calibration, _check_calib, S.calibration_bytes),
    "urdf": (".urdf", tree_from_urdf, _check_urdf, lambda tmp: S.urdf_bytes()),
    "jointmap": (".json", load_joint_map, _check_any,
                 lambda tmp: json.dumps(S.joint_map_dict(), indent=1).encode()),
}
TEXT_READERS = ["bvh", "csv", "mmm", "calib", "urdf", "jointmap"]


_SEEDS: dict[str, bytes] = {}


def seed(reader: str, tmp: pathlib.Path) -> bytes:
    """The valid sample of a reader (made once per session)."""
    if reader not in _SEEDS:
        _SEEDS[reader] = READERS[reader][3](tmp)
    return _SEEDS[reader]


def run_reader(reader: str, data: bytes, tmp: pathlib.Path) -> None:
    """Write ``data`` to a file, read it, and check the property of the module docstring."""
    ext, fn, check, _ = READERS[reader]
    path = tmp / f"fuzz{ext}"
    path.write_bytes(data)
    try:
        result = fn(path)
    except (ValueError, FileNotFoundError) as err:
        assert type(err) in (ValueError, FileNotFoundError), f"{type(err).__name__}: {err}"
        assert str(path) in str(err), f"message does not name the file: {err}"
        innermost = traceback.extract_tb(err.__traceback__)[-1].filename
        assert any(p in innermost for p in OUR_PACKAGES), f"raised in {innermost}: {err}"
    else:
        check(result)


@pytest.mark.parametrize("reader", sorted(READERS))
@FUZZ
@given(data=st.binary(max_size=3000))
def test_random_bytes(reader, data, tmp_path):
    run_reader(reader, data, tmp_path)


@pytest.mark.parametrize("reader", sorted(READERS))
@FUZZ
@given(fraction=st.floats(0.0, 1.0))
def test_truncated(reader, fraction, tmp_path):
    data = seed(reader, tmp_path)
    run_reader(reader, data[: int(fraction * len(data))], tmp_path)


@pytest.mark.parametrize("reader", sorted(set(READERS) - {"jointmap"}))
@FUZZ
@given(edits=st.lists(st.tuples(st.floats(0.0, 1.0, exclude_max=True), st.integers(0, 255)),
                      min_size=1, max_size=6))
def test_mutated_bytes(reader, edits, tmp_path):
    data = bytearray(seed(reader, tmp_path))
    for where, value in edits:
        data[int(where * len(data))] = value
    run_reader(reader, bytes(data), tmp_path)


@pytest.mark.parametrize("reader", TEXT_READERS)
@FUZZ
@given(picks=st.lists(st.tuples(st.floats(0.0, 1.0, exclude_max=True), st.sampled_from(TOKENS)),
                      min_size=1, max_size=3))
def test_retyped_tokens(reader, picks, tmp_path):
    """A value replaced by text, NaN, inf, an empty token or markup."""
    tokens = seed(reader, tmp_path).decode().split(" ")
    for where, token in picks:
        tokens[int(where * len(tokens))] = token
    run_reader(reader, " ".join(tokens).encode(), tmp_path)


@pytest.mark.parametrize("reader", ["c3d"])
@FUZZ
@given(where=st.integers(512, 2047), value=st.sampled_from([0, 1, 2, 7, 8, 100, 127, 128, 200, 255]))
def test_c3d_parameter_section_bytes(reader, where, value, tmp_path):
    """ezc3d 1.7 crashes the interpreter on some damaged parameter sections (segfault): the reader
    checks the section's structure first, so one changed byte anywhere in it is a clean error."""
    data = bytearray(seed(reader, tmp_path))
    data[where] = value
    run_reader(reader, bytes(data), tmp_path)


def _paths(d, prefix=()):
    if prefix:
        yield prefix
    if isinstance(d, dict):
        for k, v in d.items():
            yield from _paths(v, prefix + (k,))
    elif isinstance(d, list):
        for i, v in enumerate(d):
            yield from _paths(v, prefix + (i,))


_JM = S.joint_map_dict()
_JM_PATHS = list(_paths(_JM))
_VALUES = [None, 1, -1, 0.5, float("nan"), float("inf"), "x", "", [], [1, 2], {}, {"a": 1}, True]


@FUZZ
@given(path=st.sampled_from(_JM_PATHS), value=st.sampled_from(_VALUES))
def test_joint_map_wrong_types(path, value):
    """Any field of the shipped joint map replaced by a value of another type."""
    d = copy.deepcopy(_JM)
    node = d
    for k in path[:-1]:
        node = node[k]
    node[path[-1]] = value
    try:
        joint_map_from_dict(d, source="fuzz.json")
    except ValueError as err:
        assert type(err) is ValueError and "fuzz.json" in str(err), str(err)
