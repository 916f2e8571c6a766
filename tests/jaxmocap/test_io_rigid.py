"""Rigid cluster fit (Kabsch) and landmarks carried from a static trial."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from jaxmocap import io as jio


def _rodrigues(axis, angle):
    """Closed-form rotation about a unit axis (NumPy, independent of the library)."""
    axis = np.asarray(axis, float) / np.linalg.norm(axis)
    k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + np.sin(angle) * k + (1 - np.cos(angle)) * k @ k


def _motion(num_frames):
    """A known rigid motion: a tumbling rotation and a translation along a helix."""
    t = np.linspace(0.0, 2.0, num_frames)
    rots = np.stack([_rodrigues([1.0, 2.0 * np.cos(s), 0.5], 2.5 * s + 0.3) for s in t])
    trans = np.stack([0.3 * np.cos(3 * t), 0.3 * np.sin(3 * t), 0.1 * t], -1)
    return rots, trans


def test_exact_rigid_motion_jit_vmap(getkey):
    cluster = np.asarray(jax.random.normal(getkey(), (4, 3))) * 0.05
    rots, trans = _motion(25)
    moved = np.einsum("tij,kj->tki", rots, cluster) + trans[:, None]
    fit = jax.jit(jax.vmap(jio.rigid_fit, in_axes=(None, 0)))
    r, t = fit(jnp.asarray(cluster), jnp.asarray(moved))
    np.testing.assert_allclose(r, rots, atol=1e-12)
    np.testing.assert_allclose(t, trans, atol=1e-12)
    # one example, not jitted
    r0, t0 = jio.rigid_fit(cluster, moved[3])
    np.testing.assert_allclose(r0, rots[3], atol=1e-12)
    np.testing.assert_allclose(t0, trans[3], atol=1e-12)


def test_weighted_noisy_against_scipy(getkey):
    a = np.asarray(jax.random.normal(getkey(), (7, 3)))
    w = np.asarray(jax.random.uniform(getkey(), (7,), minval=0.2, maxval=2.0))
    r_true = _rodrigues([0.3, -1.0, 0.2], 1.1)
    b = a @ r_true.T + np.array([0.5, -0.2, 1.0])
    b = b + 0.02 * np.asarray(jax.random.normal(getkey(), (7, 3)))
    r, t = jio.rigid_fit(a, b, w)
    a_bar, b_bar = np.average(a, 0, w), np.average(b, 0, w)
    ref, _ = Rotation.align_vectors(b - b_bar, a - a_bar, weights=w)
    np.testing.assert_allclose(r, ref.as_matrix(), atol=1e-10)
    np.testing.assert_allclose(t, b_bar - ref.as_matrix() @ a_bar, atol=1e-10)


def test_missing_reflection_degenerate(getkey):
    a = np.asarray(jax.random.normal(getkey(), (5, 3)))
    r_true = _rodrigues([0.0, 0.0, 1.0], 0.7)
    b = a @ r_true.T
    b[1] = np.nan  # an occluded marker is left out
    r, t = jio.rigid_fit(a, b)
    np.testing.assert_allclose(r, r_true, atol=1e-12)
    np.testing.assert_allclose(t, 0.0, atol=1e-12)
    # a mirror image still gives a proper rotation
    r_m, _ = jio.rigid_fit(a, a * np.array([1.0, 1.0, -1.0]))
    assert np.linalg.det(np.asarray(r_m)) == pytest.approx(1.0)
    # two points, or collinear ones, do not fix a rotation
    b2 = a @ r_true.T
    b2[2:] = np.nan
    assert np.all(np.isnan(jio.rigid_fit(a, b2)[0]))
    line = np.outer(np.arange(4.0), [1.0, 2.0, 3.0])
    assert np.all(np.isnan(jio.rigid_fit(line, line + 1.0)[1]))
    with pytest.raises(ValueError, match=r"\[N, 3\]"):
        jio.rigid_fit(a, b[:3])


def _recording(names, positions, source):
    return jio.MotionRecording(
        names=tuple(names),
        positions=np.asarray(positions, float),
        fps=100.0,
        source=source,
        units_in_file="mm",
        up_axis="+z",
    )


def test_carry_synthetic(getkey):
    cluster = np.asarray(jax.random.normal(getkey(), (4, 3))) * 0.04
    landmark = np.array([0.02, -0.11, 0.03])
    static_pos = np.concatenate([cluster, landmark[None]])[None].repeat(5, 0)
    static_pos = static_pos + 1e-4 * np.asarray(jax.random.normal(getkey(), static_pos.shape))
    static_mean = static_pos.mean(0)
    rots, trans = _motion(40)
    dyn = np.einsum("tij,kj->tki", rots, static_mean[:4]) + trans[:, None]
    dyn[10:15, 2] = np.nan  # one cluster marker occluded: three are enough
    dyn[20, 1:] = np.nan  # one left: undetermined
    names = ["S:C1", "S:C2", "S:C3", "S:C4"]
    static = _recording(names + ["S:LM"], static_pos, "static.csv")
    dynamic = _recording(names, dyn, "dynamic.csv")
    out = jio.carry_landmarks(static, dynamic, {"LM": ["C1", "C2", "C3", "C4"]})
    assert out.names == tuple(names) + ("S:LM",)
    carried = out.positions[:, 4]
    expect = np.einsum("tij,j->ti", rots, static_mean[4]) + trans
    ok = np.arange(40) != 20
    np.testing.assert_allclose(carried[ok], expect[ok], atol=1e-12)
    assert np.all(np.isnan(carried[20]))
    dist = np.linalg.norm(carried[ok, None] - dyn[ok][:, [0, 1, 3]], axis=-1)
    np.testing.assert_allclose(
        dist,
        np.linalg.norm(static_mean[4] - static_mean[[0, 1, 3]], axis=-1)[None].repeat(ok.sum(), 0),
        atol=1e-12,
    )
    assert out.metadata["carried_landmarks"] == {"LM": ("C1", "C2", "C3", "C4")}


def test_carry_ue_adl(shared_data):
    folder = shared_data / "motion" / "ue_adl"
    static = jio.read_motion(folder / "ADL001_static.csv")
    dynamic = jio.read_motion(folder / "ADL001DR1.csv")
    ua = ["RUAR1", "RUAR2", "RUAR3", "RUAR4"]
    out = jio.carry_landmarks(static, dynamic, {"RLEP": ua, "RMEP": ua})
    lep = out.positions[:, out.index("ADL001:RLEP")]
    assert np.all(np.isfinite(lep))
    # the landmark keeps its static distance to each cluster marker up to the cluster's own
    # deformation (skin motion): a few millimetres
    idx = [jio.resolve_name(out.names, m) for m in ua]
    s_idx = [jio.resolve_name(static.names, m) for m in ua]
    d = np.linalg.norm(lep[:, None] - out.positions[:, idx], axis=-1)
    d0 = np.linalg.norm(
        np.nanmean(static.positions[:, static.index("ADL001:RLEP")], 0)
        - np.nanmean(static.positions[:, s_idx], 0),
        axis=-1,
    )
    assert np.max(np.abs(d - d0)) < 0.006 and np.max(np.std(d, axis=0)) < 0.003
    # carried into the static trial itself, it lands on the measured landmark
    back = jio.carry_landmarks(static, static._replace(source="copy"), {"RLEP": ua})
    err = (
        back.positions[:, back.index("ADL001:RLEP")]
        - static.positions[:, static.index("ADL001:RLEP")]
    )
    assert np.max(np.linalg.norm(err, axis=-1)) < 0.002
    with pytest.raises(ValueError, match="at least 3 markers"):
        jio.carry_landmarks(static, dynamic, {"RLEP": ua[:2]})
    with pytest.raises(ValueError, match="never seen"):
        jio.carry_landmarks(dynamic, dynamic, {"RLEP": ua})
