"""Stereo rig and triangulation against cv2.triangulatePoints, cv2.correctMatches and ground truth.

Ground-truth points are projected with distortion into both cameras and must come back to 1e-9 m;
noisy matches are compared with OpenCV's linear and optimal (Hartley-Sturm) triangulation.
"""

import math

import cv2
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxmocap import cameras as jc


N = 40
DIST8 = np.array([-0.25, 0.08, 8e-4, -4e-4, -0.01, 0.015, -0.008, 0.002])

PUBLIC = {
    "dlt": jc.triangulate,
    "midpoint": jc.triangulate_midpoint,
    "refined": jc.triangulate_refined,
}
project_jit = jax.jit(jc.project)
triangulate_jit = {name: jax.jit(fn) for name, fn in PUBLIC.items()}
triangulate_vmap = {
    name: jax.jit(jax.vmap(fn, in_axes=(None, 0, 0))) for name, fn in PUBLIC.items()
}


def random_rig(rng, distortion=DIST8):
    """A verged stereo pair with different intrinsics, distortion, and a random world pose."""
    K1 = np.array([[560.0, 0, 318.0], [0, 555.0, 242.0], [0, 0, 1]])
    K2 = np.array([[548.0, 0, 324.0], [0, 551.0, 236.0], [0, 0, 1]])
    R = cv2.Rodrigues(np.array([0.01, -0.09, 0.004]) + rng.normal(size=3) * 0.01)[0]
    T = np.array([-0.09, 0.002, 0.004]) + rng.normal(size=3) * 1e-3
    D2 = None if distortion is None else distortion * 0.8
    rig = jc.StereoRig.from_extrinsics(K1, distortion, K2, D2, R, T, width=640, height=480)
    R_w = cv2.Rodrigues(rng.normal(size=3) * 0.4)[0]
    t_w = rng.normal(size=3) * 0.5
    return jc.stereo_rig_with_pose(rig, R_w, t_w), (K1, K2, R, T, R_w, t_w)


def points_in_front(rng, R_w, t_w, n=N):
    """World points 0.4..4 m in front of the left camera, inside its view."""
    z = rng.uniform(0.4, 4.0, n)
    pc = np.stack([rng.uniform(-0.5, 0.5, n) * z, rng.uniform(-0.4, 0.4, n) * z, z], 1)
    return (pc - t_w) @ R_w


@pytest.mark.parametrize("method", ["dlt", "midpoint", "refined"])
def test_round_trip_recovers_ground_truth(method):
    rng = np.random.default_rng(1)
    for trial in range(3):
        rig, (*_, R_w, t_w) = random_rig(rng, distortion=None if trial == 2 else DIST8)
        X = points_in_front(rng, R_w, t_w)
        xl = project_jit(rig.left, jnp.asarray(X)).pixels
        xr = project_jit(rig.right, jnp.asarray(X)).pixels
        assert np.all(np.asarray(project_jit(rig.right, jnp.asarray(X)).in_front))
        got = triangulate_jit[method](rig, xl, xr)
        np.testing.assert_allclose(np.asarray(got), X, rtol=0, atol=1e-9)
    got = triangulate_vmap[method](rig, xl, xr)
    np.testing.assert_allclose(np.asarray(got), X, rtol=0, atol=1e-9)
    # eager, one point (no batch axis)
    got = PUBLIC[method](rig, xl[7], xr[7])
    np.testing.assert_allclose(np.asarray(got), X[7], rtol=0, atol=1e-9)


def test_linear_matches_cv2_triangulate_points():
    rng = np.random.default_rng(2)
    for _ in range(3):
        P1 = rng.normal(size=(3, 4))
        P2 = rng.normal(size=(3, 4))
        Xh = np.concatenate([rng.normal(size=(N, 3)) * 2.0, np.ones((N, 1))], 1)
        x1 = (Xh @ P1.T)[:, :2] / (Xh @ P1.T)[:, 2:] + rng.normal(size=(N, 2)) * 1e-2
        x2 = (Xh @ P2.T)[:, :2] / (Xh @ P2.T)[:, 2:] + rng.normal(size=(N, 2)) * 1e-2
        ref = cv2.triangulatePoints(P1, P2, x1.T.copy(), x2.T.copy()).T
        ref_unit = ref / np.linalg.norm(ref, axis=1, keepdims=True)
        h = np.asarray(jax.jit(jc.triangulate_linear_homogeneous)(P1, P2, x1, x2))
        sign = np.sign(np.sum(h * ref_unit, axis=1, keepdims=True))
        np.testing.assert_allclose(h * sign, ref_unit, rtol=0, atol=1e-10)
        e = np.asarray(jax.jit(jax.vmap(jc.triangulate_linear, in_axes=(None, None, 0, 0)))(
            P1, P2, x1, x2
        ))
        np.testing.assert_allclose(e, ref[:, :3] / ref[:, 3:], rtol=1e-9, atol=1e-9)


def test_rig_triangulation_matches_opencv_chain_with_noise():
    """undistortPoints -> triangulatePoints([R_l|t_l], [R_r|t_r]) is what triangulate() computes."""
    rng = np.random.default_rng(3)
    rig, (K1, K2, R, T, R_w, t_w) = random_rig(rng)
    X = points_in_front(rng, R_w, t_w)
    xl = np.asarray(project_jit(rig.left, jnp.asarray(X)).pixels) + rng.normal(size=(N, 2)) * 0.7
    xr = np.asarray(project_jit(rig.right, jnp.asarray(X)).pixels) + rng.normal(size=(N, 2)) * 0.7
    crit = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 300, 1e-16)
    nl = cv2.undistortPoints(xl[:, None], K1, np.asarray(rig.left.distortion), criteria=crit)[:, 0]
    nr = cv2.undistortPoints(xr[:, None], K2, np.asarray(rig.right.distortion), criteria=crit)[:, 0]
    Pl = np.concatenate([R_w, t_w[:, None]], 1)
    Pr = np.concatenate([R @ R_w, (R @ t_w + T)[:, None]], 1)
    ref = cv2.triangulatePoints(Pl, Pr, nl.T.copy(), nr.T.copy())
    ref = (ref[:3] / ref[3]).T
    got = np.asarray(triangulate_jit["dlt"](rig, jnp.asarray(xl), jnp.asarray(xr)))
    np.testing.assert_allclose(got, ref, rtol=0, atol=1e-9)


def test_refined_is_the_optimal_triangulation():
    """Without distortion, the reprojection-error minimiser equals cv2.correctMatches + DLT."""
    rng = np.random.default_rng(4)
    rig, (K1, K2, R, T, R_w, t_w) = random_rig(rng, distortion=None)
    rig = jc.stereo_rig_with_pose(rig, np.eye(3), np.zeros(3))
    X = points_in_front(rng, np.eye(3), np.zeros(3))
    xl = np.asarray(project_jit(rig.left, jnp.asarray(X)).pixels) + rng.normal(size=(N, 2))
    xr = np.asarray(project_jit(rig.right, jnp.asarray(X)).pixels) + rng.normal(size=(N, 2))
    Tx = np.array([[0, -T[2], T[1]], [T[2], 0, -T[0]], [-T[1], T[0], 0]])
    F = np.linalg.inv(K2).T @ Tx @ R @ np.linalg.inv(K1)
    cl, cr = cv2.correctMatches(F, xl[None], xr[None])
    P1 = np.asarray(jc.projection_matrix(rig.left))
    P2 = np.asarray(jc.projection_matrix(rig.right))
    opt = cv2.triangulatePoints(P1, P2, cl[0].T.copy(), cr[0].T.copy())
    opt = (opt[:3] / opt[3]).T
    refined = np.asarray(triangulate_jit["refined"](rig, jnp.asarray(xl), jnp.asarray(xr)))
    # OpenCV solves Hartley-Sturm's degree-6 polynomial to limited precision (here ~1e-6 m)
    np.testing.assert_allclose(refined, opt, rtol=0, atol=2e-6)

    def cost(P):
        """Squared reprojection error in NumPy (pinhole, no distortion)."""
        ph = np.concatenate([P, np.ones((len(P), 1))], 1)
        pl, pr = ph @ P1.T, ph @ P2.T
        return np.sum((pl[:, :2] / pl[:, 2:] - xl) ** 2 + (pr[:, :2] / pr[:, 2:] - xr) ** 2, 1)

    dlt = np.asarray(triangulate_jit["dlt"](rig, jnp.asarray(xl), jnp.asarray(xr)))
    # at least as good as OpenCV's optimum and the DLT, for every point
    assert np.all(cost(refined) <= cost(opt) + 1e-12)
    assert np.all(cost(refined) <= cost(dlt) + 1e-12)
    assert np.sum(cost(refined)) < np.sum(cost(dlt))
    # and a stationary point: central-difference gradient of the cost vanishes
    h = 1e-6
    grad = np.stack(
        [(cost(refined + h * e) - cost(refined - h * e)) / (2 * h) for e in np.eye(3)], 1
    )
    grad_dlt = np.stack([(cost(dlt + h * e) - cost(dlt - h * e)) / (2 * h) for e in np.eye(3)], 1)
    assert np.abs(grad).max() < 1e-4 * np.abs(grad_dlt).max()


@pytest.mark.parametrize("method", ["dlt", "midpoint", "refined"])
def test_triangulation_derivatives(method):
    """jacfwd == jacrev == central differences for d X / d (pixels_left, pixels_right)."""
    rng = np.random.default_rng(5)
    rig, (*_, R_w, t_w) = random_rig(rng)
    X = points_in_front(rng, R_w, t_w)
    xl = np.asarray(project_jit(rig.left, jnp.asarray(X)).pixels) + rng.normal(size=(N, 2)) * 0.5
    xr = np.asarray(project_jit(rig.right, jnp.asarray(X)).pixels) + rng.normal(size=(N, 2)) * 0.5
    f = lambda a, b: PUBLIC[method](rig, a, b)
    jf = jax.jit(jax.vmap(jax.jacfwd(f, argnums=(0, 1))))(xl, xr)
    jr = jax.jit(jax.vmap(jax.jacrev(f, argnums=(0, 1))))(xl, xr)
    fj = lambda a, b: triangulate_jit[method](rig, a, b)  # same shapes as above: compiled once
    h = 1e-4
    for arg in (0, 1):
        J_f, J_r = np.asarray(jf[arg]), np.asarray(jr[arg])
        scale = np.abs(J_f).max()
        np.testing.assert_allclose(J_f, J_r, rtol=0, atol=1e-10 * scale)
        cols = []
        for e in np.eye(2):
            plus = [xl + h * e, xr] if arg == 0 else [xl, xr + h * e]
            minus = [xl - h * e, xr] if arg == 0 else [xl, xr - h * e]
            cols.append((np.asarray(fj(*plus)) - np.asarray(fj(*minus))) / (2 * h))
        np.testing.assert_allclose(J_f, np.stack(cols, -1), rtol=0, atol=1e-6 * scale)
        assert np.all(np.isfinite(J_f))


def test_gradient_wrt_rig_parameters_is_finite_and_matches_fd():
    rng = np.random.default_rng(6)
    rig, (*_, R_w, t_w) = random_rig(rng)
    X = points_in_front(rng, R_w, t_w, n=3)
    xl = project_jit(rig.left, jnp.asarray(X)).pixels
    xr = project_jit(rig.right, jnp.asarray(X)).pixels

    def loss(r):
        return jnp.sum(jc.triangulate(r, xl, xr) ** 2)

    g = jax.jit(jax.grad(loss))(rig)
    assert all(np.all(np.isfinite(np.asarray(leaf))) for leaf in jax.tree.leaves(g))
    h = 1e-6
    lj = jax.jit(loss)
    for i in range(4):
        dp = jnp.zeros(4).at[i].set(h)
        plus = eqx.tree_at(lambda r: r.right.intrinsics, rig, rig.right.intrinsics + dp)
        minus = eqx.tree_at(lambda r: r.right.intrinsics, rig, rig.right.intrinsics - dp)
        fd = (float(lj(plus)) - float(lj(minus))) / (2 * h)
        np.testing.assert_allclose(float(g.right.intrinsics[i]), fd, rtol=1e-5, atol=1e-9)


def test_vmap_over_rigs():
    rng = np.random.default_rng(7)
    rigs, Xs, xls, xrs = [], [], [], []
    for _ in range(3):
        rig, (*_, R_w, t_w) = random_rig(rng)
        X = points_in_front(rng, R_w, t_w, n=5)
        rigs.append(rig)
        Xs.append(X)
        xls.append(np.asarray(project_jit(rig.left, jnp.asarray(X)).pixels))
        xrs.append(np.asarray(project_jit(rig.right, jnp.asarray(X)).pixels))
    stacked = jax.tree.map(lambda *a: jnp.stack(a), *rigs)
    got = jax.jit(jax.vmap(jc.triangulate))(stacked, np.stack(xls), np.stack(xrs))
    np.testing.assert_allclose(np.asarray(got), np.stack(Xs), rtol=0, atol=1e-9)


def test_extrinsics_and_pose():
    rng = np.random.default_rng(8)
    rig, (K1, K2, R, T, R_w, t_w) = random_rig(rng)
    R_got, T_got = jc.stereo_extrinsics(rig)
    np.testing.assert_allclose(np.asarray(R_got), R, atol=1e-14)
    np.testing.assert_allclose(np.asarray(T_got), T, atol=1e-14)
    np.testing.assert_allclose(float(jc.baseline(rig)), np.linalg.norm(T), atol=1e-15)
    # a point in the left camera frame, x_right = R x_left + T, as stereoCalibrate defines it
    X = points_in_front(rng, R_w, t_w, n=5)
    x_left = np.asarray(jc.world_to_camera(rig.left, X))
    x_right = np.asarray(jc.world_to_camera(rig.right, X))
    np.testing.assert_allclose(x_right, x_left @ R.T + T, atol=1e-13)
    np.testing.assert_allclose(x_left, X @ R_w.T + t_w, atol=1e-13)


def test_armar_head_rig():
    rig = jc.armar_head_rig()
    f = 320.0 / math.tan(math.radians(30.0))
    np.testing.assert_allclose(np.asarray(rig.left.intrinsics), [f, f, 319.5, 239.5])
    assert rig.left.image_size == (640, 480) and rig.right.image_size == (640, 480)
    R, T = jc.stereo_extrinsics(rig)
    np.testing.assert_allclose(np.asarray(R), np.eye(3), atol=1e-15)
    np.testing.assert_allclose(np.asarray(T), [-0.09, 0.0, 0.0], atol=1e-15)
    # a point at 30 degrees to the optical axis lands on the (continuous) image edge u = cx + 320
    u = project_jit(rig.left, jnp.array([math.tan(math.radians(30.0)), 0.0, 1.0])).pixels
    np.testing.assert_allclose(np.asarray(u), [639.5, 239.5], atol=1e-9)
    # horizontal disparity of a parallel rig: f b / Z
    Z = 1.7
    pl = project_jit(rig.left, jnp.array([0.1, 0.05, Z])).pixels
    pr = project_jit(rig.right, jnp.array([0.1, 0.05, Z])).pixels
    np.testing.assert_allclose(float(pl[0] - pr[0]), f * 0.09 / Z, atol=1e-9)
    np.testing.assert_allclose(float(pl[1] - pr[1]), 0.0, atol=1e-12)


def test_armar_head_rig_verged():
    v = math.radians(6.0)
    rig = jc.armar_head_rig(vergence=v, baseline=0.093)
    np.testing.assert_allclose(float(jc.baseline(rig)), 0.093, atol=1e-15)
    # the optical axes meet at distance (b/2) / tan(v/2) in front of the head centre
    d = 0.0465 / math.tan(v / 2)
    cx, cy = 319.5, 239.5
    X = triangulate_jit["midpoint"](rig, jnp.array([cx, cy]), jnp.array([cx, cy]))
    # head frame -> left camera frame: x_left = R_head_from_left^T (x_head - c_left), with the
    # left camera turned inwards (towards +x) by v/2 about its y axis
    c, s = math.cos(v / 2), math.sin(v / 2)
    R_head_from_left = np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])
    expected = R_head_from_left.T @ (np.array([0.0, 0.0, d]) - np.array([-0.0465, 0.0, 0.0]))
    np.testing.assert_allclose(np.asarray(X), expected, atol=1e-9)
    # the fixation point is on the left optical axis, at distance hypot(d, b/2) from its centre
    np.testing.assert_allclose(np.asarray(X)[:2], 0.0, atol=1e-9)
    np.testing.assert_allclose(float(np.asarray(X)[2]), math.hypot(d, 0.0465), atol=1e-9)


def test_errors():
    rig = jc.armar_head_rig()
    with pytest.raises(ValueError, match=r"pixels_left must have shape \(\.\.\., 2\)"):
        jc.triangulate(rig, jnp.zeros((4, 3)), jnp.zeros((4, 2)))
    with pytest.raises(ValueError, match=r"pixels_right must have shape \(\.\.\., 2\)"):
        jax.vmap(jc.triangulate_refined, in_axes=(None, 0, 0))(
            rig, jnp.zeros((4, 2)), jnp.zeros((4, 3))
        )
    with pytest.raises(ValueError, match=r"pixels_left must have shape"):
        jax.jit(jc.triangulate_midpoint)(rig, jnp.zeros(3), jnp.zeros(2))
    with pytest.raises(ValueError, match=r"P1 and P2 must have shape \(3, 4\)"):
        jc.triangulate_linear(np.eye(3), np.zeros((3, 4)), np.zeros(2), np.zeros(2))
    with pytest.raises(ValueError, match="t_left_from_world"):
        jc.stereo_rig_with_pose(rig, np.eye(3), np.zeros(4))
    with pytest.raises(ValueError, match="horizontal_fov"):
        jc.armar_head_rig(horizontal_fov=4.0)
    with pytest.raises(ValueError, match="baseline must be positive"):
        jc.armar_head_rig(baseline=0.0)


def test_parallel_rays_stay_finite():
    rig = jc.armar_head_rig()
    # the same pixel in both images of a parallel rig: rays parallel, point at infinity
    x = jnp.array([300.0, 200.0])
    for name in ("dlt", "midpoint"):
        X = triangulate_jit[name](rig, x, x)
        assert np.all(np.isfinite(np.asarray(X)))
        g = jax.grad(lambda a: jnp.sum(triangulate_jit[name](rig, a, x)))(x)
        assert np.all(np.isfinite(np.asarray(g)))
