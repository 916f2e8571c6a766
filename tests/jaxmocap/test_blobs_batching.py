"""Blob tracking under transformations: step == scan, same key == same result, vmap over
sequences == separate runs (the synthetic scenes of test_blobs.py)."""

import jax
import jax.numpy as jnp
import numpy as np
from test_blobs import PARAMS, POSE, T_SEQ, _init, _track_from, features, first, track_features

from jaxmocap import blobs as jb


def test_step_equals_scan_deterministic_and_vmap():
    feats = features([(POSE, (True,) * 3)] * T_SEQ)
    state0 = _init(PARAMS, first(feats), jax.random.key(7))
    _, info = track_features(feats, key=3, state=state0)
    # the scan is step applied frame by frame with fold_in(key, t)
    step = jax.jit(lambda p, s, o, k: jb.step(p, s, o, key=k))
    s = state0
    for t in range(3):
        obs = jax.tree_util.tree_map(lambda x, t=t: x[t], feats)
        s, i = step(PARAMS, s, obs, jax.random.fold_in(jax.random.key(3), t))
        np.testing.assert_allclose(i.position, info.position[t], atol=1e-9)
        np.testing.assert_array_equal(i.measured, info.measured[t])
    # same key, same result; another key, another cloud but the same answer within noise
    s_same, again = track_features(feats, key=3, state=state0)
    np.testing.assert_array_equal(again.position, info.position)
    s_other, other = track_features(feats, key=4, state=state0)
    assert not np.array_equal(np.asarray(s_other.particles), np.asarray(s_same.particles))
    # the measured output is the mean-shift centroid, so it hardly depends on the cloud
    np.testing.assert_allclose(other.position[-1], info.position[-1], atol=0.01)
    # vmap over two sequences at the call site == two separate runs (init from frame 0 inside)
    feats2 = features([(POSE + [0.05, 0.0, 0.1], (True,) * 3)] * T_SEQ)
    both = jax.tree_util.tree_map(lambda a, b: jnp.stack([a, b]), feats, feats2)
    keys = jnp.stack([jax.random.key(0), jax.random.key(1)])
    _, iv = jax.jit(jax.vmap(lambda f, k: jb.track_blobs(PARAMS, f, key=k)))(both, keys)
    for n, f in enumerate((feats, feats2)):
        st = _init(PARAMS, first(f), jax.random.fold_in(keys[n], 2**31 - 1))
        _, single = _track_from(PARAMS, f, st, keys[n])
        np.testing.assert_allclose(iv.position[n], single.position, atol=1e-6)
        np.testing.assert_array_equal(iv.measured[n], single.measured)
    assert np.all(np.asarray(iv.measured[:, -5:]))
