"""Determinism: the same key gives the same result bit for bit; another key another result.

One short rendered recording, tracked with :func:`jaxmocap.track` (chunk 32: one compilation of
the capture chain for the whole module, shared by every call) and run through the compiled
:func:`jaxmocap._capture.capture_sequence` directly. The reference for the direct run is
``track``'s own raw output: the same keys (``fold_in(key, first frame)`` per chunk) must give the
same arrays.
"""

import jax
import jax.numpy as jnp
import jax.random as jr
import numpy as np
import pytest

from jaxmocap._capture import _capture_init_jit, _capture_sequence_jit, _model_for_recording, track
from jaxmocap._recording import open_recording
from jaxmocap.scene import SceneConfig, render_recording


FRAMES = 20
CHUNK = 32


@pytest.fixture(scope="module")
def recording(tmp_path_factory):
    out = tmp_path_factory.mktemp("determinism") / "rec"
    render_recording("builtin:wave", out, SceneConfig(mismatch="mild", seed=1), num_frames=FRAMES)
    return open_recording(out)


@pytest.fixture(scope="module")
def runs(recording):
    a = track(recording, key=jr.key(7), chunk=CHUNK)
    b = track(recording, key=jr.key(7), chunk=CHUNK)
    c = track(recording, key=jr.key(8), chunk=CHUNK)
    return a, b, c


def test_track_same_key_same_result_bit_for_bit(runs):
    a, b, _ = runs
    for name, x, y in zip(a._fields, a, b):
        np.testing.assert_array_equal(np.asarray(x), np.asarray(y), err_msg=name)
    assert np.all(np.isfinite(a.arm_angles))


def test_track_different_key_different_result(runs):
    a, _, c = runs
    assert not np.array_equal(a.arm_angles_raw, c.arm_angles_raw)
    assert not np.array_equal(a.joints, c.joints)


def test_capture_sequence_repeats_and_matches_track(recording, runs):
    a, _, _ = runs
    model = _model_for_recording(recording, None, None)
    lefts, rights = recording.read_all()
    pad = CHUNK - FRAMES  # as track pads its last chunk
    lefts = np.concatenate([lefts, np.repeat(lefts[-1:], pad, 0)])
    rights = np.concatenate([rights, np.repeat(rights[-1:], pad, 0)])
    key = jr.key(7)
    outs = []
    for _ in range(2):
        state = _capture_init_jit(model, jnp.asarray(lefts[0]), jnp.asarray(rights[0]),
                                  key=jr.fold_in(key, 2**31 - 1))  # fmt: skip
        _, out = _capture_sequence_jit(model, state, jnp.asarray(lefts), jnp.asarray(rights),
                                       key=jr.fold_in(key, 0))  # fmt: skip
        outs.append(jax.tree_util.tree_map(np.asarray, out))
    for name, x, y in zip(outs[0]._fields, outs[0], outs[1]):
        np.testing.assert_array_equal(x, y, err_msg=name)
    np.testing.assert_array_equal(outs[0].arm_angles[:FRAMES], a.arm_angles_raw)
    np.testing.assert_array_equal(outs[0].elbows[:FRAMES], a.joints[:, [2, 5]])
