"""Batch tracking and retargeting (jaxmocap._batch): padding masks, sharding, refusals.

References: the same sequence run alone in its batch row without padding (padding must not change
its first L outputs or its final state, whatever the padded frames hold); the same batch sharded
over two host devices (a subprocess started with
``XLA_FLAGS=--xla_force_host_platform_device_count=2``, the flag being read when JAX starts); and
:func:`retarget.retarget` run motion by motion for :func:`retarget_many`.

One small program is compiled per process (a 160x120 rig, 16 particles, one annealing run, 4
frames, batch 3) and reused by every tracking test here.
"""

import functools
import json
import os
import pathlib
import subprocess
import sys
import textwrap

import jax
import numpy as np
import pytest

from jaxmocap import CaptureModel
from jaxmocap._batch import retarget_many, track_many
from jaxmocap._xla_flags import cpu_flags
from jaxmocap.cameras import armar_head_rig
from jaxmocap.scene import SceneConfig, make_scene
from jaxmocap.tracker import TrackerConfig


ROOT = pathlib.Path(__file__).resolve().parents[2]
W, HGT, T = 160, 120, 4


@functools.cache
def _scene():
    rig = armar_head_rig(width=W, height=HGT)
    sc = make_scene("builtin:wave", SceneConfig(rig=rig, seed=1), num_frames=T)
    frames = [sc.frame(k) for k in range(T)]
    lefts = np.stack([f[0] for f in frames])
    rights = np.stack([f[1] for f in frames])
    model = CaptureModel.create(rig, shirt_rgb=sc.colours["shirt"], skin_rgb=sc.colours["skin"],
                                config=TrackerConfig(num_particles=16, num_runs=1))  # fmt: skip
    return model, lefts, rights


def _batch_inputs():
    """Row 0: the full sequence; rows 1, 2: its first 3 frames padded with a black frame and with
    its first frame (length 3). All rows use the same key."""
    _, lefts, rights = _scene()
    black = np.zeros_like(lefts[:1])
    bl = np.stack([lefts, np.concatenate([lefts[:3], black]), np.concatenate([lefts[:3], lefts[:1]])])
    br = np.stack([rights, np.concatenate([rights[:3], black]), np.concatenate([rights[:3], rights[:1]])])
    return bl, br, np.array([4, 3, 3], np.int32)


SUBPROCESS = textwrap.dedent("""
    import os, sys, json
    import numpy as np
    sys.path.insert(0, {root!r})
    import jax
    jax.config.update("jax_enable_x64", True)
    import tests.jaxmocap.test_batch as tb
    from jaxmocap._batch import track_many
    model, _, _ = tb._scene()
    bl, br, lengths = tb._batch_inputs()
    keys = jax.random.split(jax.random.key(7), 2)[np.array([0, 0, 0])]
    out = track_many(model, bl, br, key=keys, lengths=lengths)
    np.savez({out_path!r}, hands=np.asarray(out.frames.hands), elbows=np.asarray(out.frames.elbows),
             head=np.asarray(out.frames.head), valid=np.asarray(out.valid),
             state_particles=np.asarray(out.state.blobs.particles))
    print(json.dumps({{"devices": jax.device_count(),
                      "shards": len(out.frames.hands.sharding.device_set)}}))
""")


@pytest.fixture(scope="module")
def tracked(tmp_path_factory):
    out_path = str(tmp_path_factory.mktemp("batch") / "sharded.npz")
    # two host devices, with the XLA options this process runs with (tests/conftest.py)
    flags = os.environ.get("XLA_FLAGS", cpu_flags())
    env = dict(os.environ, XLA_FLAGS=f"{flags} --xla_force_host_platform_device_count=2", JAX_PLATFORMS="cpu")
    code = SUBPROCESS.format(root=str(ROOT), out_path=out_path)
    proc = subprocess.Popen([sys.executable, "-c", code], env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, cwd=str(ROOT))  # fmt: skip
    model, _, _ = _scene()
    bl, br, lengths = _batch_inputs()
    keys = jax.random.split(jax.random.key(7), 2)[np.array([0, 0, 0])]
    out = track_many(model, bl, br, key=keys, lengths=lengths)
    # the same through the list interface (padded with each sequence's last frame): same program
    _, lefts, rights = _scene()
    listed = track_many(model, [lefts, lefts[:3], lefts[:3]], [rights, rights[:3], rights[:3]], key=keys)
    try:
        stdout, stderr = proc.communicate(timeout=600)
    except subprocess.TimeoutExpired:
        proc.kill()
        stdout, stderr = proc.communicate()
        pytest.fail(f"the two-device subprocess did not finish in 600 s; its stderr:\n{stderr[-3000:]}")
    assert proc.returncode == 0, stderr[-3000:]
    info = json.loads(stdout.strip().splitlines()[-1])
    return {"out": out, "listed": listed, "sharded": dict(np.load(out_path)), "info": info}


def _np(tree):
    return jax.tree.map(np.asarray, tree)


def test_padding_changes_neither_outputs_nor_state(tracked):
    out = _np(tracked["out"])
    f = out.frames
    assert out.valid.tolist() == [[True] * 4, [True, True, True, False], [True, True, True, False]]
    for name in ("head", "hands", "elbows", "arm_angles", "edge_error"):
        x = getattr(f, name)
        np.testing.assert_allclose(x[1, :3], x[0, :3], rtol=0, atol=1e-6, err_msg=name)
        np.testing.assert_allclose(x[2, :3], x[0, :3], rtol=0, atol=1e-6, err_msg=name)
        assert np.all(np.isnan(x[1:, 3])), name
    assert not f.hands_measured[1:, 3].any()
    # the final state after 3 real frames does not depend on what the padded frame holds
    for a, b in zip(jax.tree.leaves(jax.tree.map(lambda x: x[1], out.state)),
                    jax.tree.leaves(jax.tree.map(lambda x: x[2], out.state))):  # fmt: skip
        np.testing.assert_allclose(a, b, rtol=0, atol=1e-6)
    assert np.all(np.isfinite(f.hands[0]))


def test_list_of_different_lengths_is_padded_with_a_mask(tracked):
    out, listed = _np(tracked["out"]), _np(tracked["listed"])
    assert listed.lengths.tolist() == [4, 3, 3]
    np.testing.assert_array_equal(listed.valid, out.valid)
    np.testing.assert_allclose(listed.frames.hands, out.frames.hands, rtol=0, atol=1e-6)


def test_padded_frames_are_skipped_not_computed(monkeypatch):
    # one sequence at a time a padded frame is a branch not taken: the step runs for the 3 + 1
    # real frames of a [3, 1]-frame batch, not for all 6 of its padded frames
    import jaxmocap._batch as jb

    model, lefts, rights = _scene()
    calls = []
    step = jb.capture_step

    def counted(model, state, left, right, *, key):
        jax.debug.callback(lambda: calls.append(1))
        return step(model, state, left, right, key=key)

    monkeypatch.setattr(jb, "capture_step", counted)
    jb._track_program.cache_clear()
    try:
        out = track_many(model, [lefts[:3], lefts[:1]], [rights[:3], rights[:1]], key=jax.random.key(3))
        jax.block_until_ready(out.frames.hands)
    finally:
        jb._track_program.cache_clear()
    assert len(calls) == 4
    assert np.asarray(out.valid).tolist() == [[True] * 3, [True, False, False]]
    hands = np.asarray(out.frames.hands)
    assert np.all(np.isfinite(hands[0])) and np.all(np.isnan(hands[1, 1:]))
    assert not np.asarray(out.frames.hands_measured)[1, 1:].any()


def test_sharded_over_two_devices_equals_unsharded(tracked):
    info, sh = tracked["info"], tracked["sharded"]
    assert info == {"devices": 2, "shards": 2}
    out = _np(tracked["out"])
    np.testing.assert_array_equal(sh["valid"], out.valid)
    # bit for bit with the suite's XLA options (jaxmocap/_xla_flags.py); with XLA:CPU's default
    # emitters the two programs may differ in the last bit
    atol = 0.0 if "--xla_cpu_use_fusion_emitters=false" in os.environ.get("XLA_FLAGS", "") else 1e-5
    for name in ("hands", "elbows", "head"):
        np.testing.assert_allclose(sh[name], getattr(out.frames, name), rtol=0, atol=atol, err_msg=name)
    np.testing.assert_allclose(sh["state_particles"], out.state.blobs.particles, rtol=0, atol=atol)


def test_bad_batches_are_refused_with_clear_errors():
    model, lefts, rights = _scene()
    small = lefts[:, :60, :80]
    with pytest.raises(ValueError, match=r"lefts\[1\]: images are 80x60 .* rig is 160x120"):
        track_many(model, [lefts, small], [rights, rights], key=jax.random.key(0))
    with pytest.raises(ValueError, match="same sequences and frames"):
        track_many(model, [lefts, lefts[:3]], [rights, rights], key=jax.random.key(0))
    with pytest.raises(ValueError, match=r"lengths must lie in \[1, 4\]"):
        track_many(model, lefts[None], rights[None], key=jax.random.key(0), lengths=[5])
    with pytest.raises(ValueError, match="one per sequence"):
        track_many(model, lefts[None], rights[None], key=jax.random.split(jax.random.key(0), 3))
    with pytest.raises(ValueError, match=r"rights must have shape \(B, T, H, W, 3\)"):
        track_many(model, lefts[None], rights, key=jax.random.key(0))
    with pytest.raises(ValueError, match="Mesh with an axis named 'batch'"):
        track_many(model, lefts[None], rights[None], key=jax.random.key(0), mesh="cpu")


def test_retarget_many_equals_retarget_per_motion(shared_data):
    from retarget import SolverConfig, read_mmm, retarget, robot_model

    path = shared_data / "mmm" / "wave_left01.xml"
    if not path.is_file():
        pytest.skip(f"{path} not found")
    m = read_mmm(path)

    def part(a, b):
        sel = np.linspace(a, b, 6 if a == 0 else 4).astype(int)
        return m._replace(timestamps=m.timestamps[sel], root_position=m.root_position[sel],
                          root_rotation=m.root_rotation[sel], joint_angles=m.joint_angles[sel])  # fmt: skip

    n = len(m.timestamps)
    motions = [part(0, n // 2), part(n // 2, n - 1)]  # 6 and 4 frames: the second is padded
    robot = robot_model("armar3b")
    cfg = SolverConfig()
    got = retarget_many(robot, motions, cfg)
    assert got.lengths.tolist() == [6, 4]
    assert got.valid[1].tolist() == [True] * 4 + [False] * 2
    assert np.all(np.isnan(got.q[1, 4:]))
    for b, mo in enumerate(motions):
        want = retarget(robot, mo, cfg)
        k = len(want.timestamps)
        np.testing.assert_allclose(got.q[b, :k], want.q, atol=1e-9)
        np.testing.assert_allclose(got.tcp[b, :k], want.tcp, atol=1e-9)
        np.testing.assert_allclose(got.targets[b, :k], want.targets, atol=1e-9)
        np.testing.assert_allclose(got.tcp_error[b, :k], want.tcp_error, atol=1e-9)
        np.testing.assert_array_equal(got.reachable[b, :k], want.reachable)
    with pytest.raises(ValueError, match="non-empty list"):
        retarget_many(robot, [], cfg)
