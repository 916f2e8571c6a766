"""Pinhole camera: projection, Jacobians, undistortion and back-projection against OpenCV.

References: cv2.projectPoints (pixels and its analytic Jacobians), cv2.undistortPoints, the
closed-form distortion-free pinhole model, and central finite differences. float64 (conftest).
"""

import cv2
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxmocap import cameras as jc


DIST = {
    0: np.zeros(0),
    4: np.array([-0.21, 0.07, 1.2e-3, -6e-4]),
    5: np.array([-0.28, 0.09, 1e-3, -5e-4, -0.012]),
    8: np.array([-0.28, 0.09, 1e-3, -5e-4, -0.01, 0.02, -0.01, 0.003]),
}


project_jit = jax.jit(jc.project)
pixels_jit = jax.jit(lambda c, p: jc.project(c, p).pixels)
undistort_jit = jax.jit(jc.undistort_points, static_argnames=("iterations", "newton_steps"))


def random_camera(rng, num_dist, width=640, height=480):
    K = np.array(
        [
            [rng.uniform(450, 650), 0.0, rng.uniform(300, 340)],
            [0.0, rng.uniform(450, 650), rng.uniform(220, 260)],
            [0.0, 0.0, 1.0],
        ]
    )
    D = DIST[num_dist] * rng.uniform(0.6, 1.2)
    rvec = rng.normal(size=3) * 0.5
    tvec = rng.normal(size=3) * 0.3
    R = cv2.Rodrigues(rvec)[0]
    cam = jc.Camera(K, D, width=width, height=height, R_cam_from_world=R, t_cam_from_world=tvec)
    return cam, K, D, rvec, tvec, R


def points_in_view(rng, R, tvec, n, behind=0):
    """World points whose camera-frame normalized coordinates are within |x| < 0.6, |y| < 0.45."""
    z = rng.uniform(0.4, 5.0, n)
    z[:behind] *= -1.0
    pc = np.stack([rng.uniform(-0.6, 0.6, n) * z, rng.uniform(-0.45, 0.45, n) * z, z], 1)
    return (pc - tvec) @ R, pc


def cv_project(X, rvec, tvec, K, D):
    D_cv = D if D.size else np.zeros(4)
    uv, jac = cv2.projectPoints(X.reshape(-1, 1, 3), rvec, tvec, K, D_cv)
    return uv[:, 0], jac


@pytest.mark.parametrize("num_dist", [0, 4, 5, 8])
def test_project_matches_opencv(num_dist):
    rng = np.random.default_rng(num_dist)
    project_vmap = jax.jit(jax.vmap(jc.project, in_axes=(None, 0)))
    for i in range(4):
        cam, K, D, rvec, tvec, R = random_camera(rng, num_dist)
        X, _ = points_in_view(rng, R, tvec, 60, behind=10)
        ref, _ = cv_project(X, rvec, tvec, K, D)
        for fn in (jc.project, project_jit, project_vmap) if i == 0 else (project_jit,):
            out = fn(cam, jnp.asarray(X))
            np.testing.assert_allclose(np.asarray(out.pixels), ref, rtol=0, atol=1e-9)
            np.testing.assert_array_equal(np.asarray(out.in_front), np.arange(60) >= 10)


def test_project_vmap_over_cameras():
    rng = np.random.default_rng(10)
    cams, refs = [], []
    X, _ = points_in_view(rng, np.eye(3), np.zeros(3), 30)
    for _ in range(3):
        cam, K, D, rvec, tvec, _ = random_camera(rng, 5)
        cams.append(cam)
        refs.append(cv_project(X, rvec, tvec, K, D)[0])
    stacked = jax.tree.map(lambda *xs: jnp.stack(xs), *cams)
    out = jax.jit(jax.vmap(jc.project, in_axes=(0, None)))(stacked, jnp.asarray(X))
    assert out.pixels.shape == (3, 30, 2)
    np.testing.assert_allclose(np.asarray(out.pixels), np.stack(refs), rtol=0, atol=1e-9)


def test_project_batch_shapes():
    rng = np.random.default_rng(11)
    cam, *_ = random_camera(rng, 8)
    X = jnp.asarray(rng.normal(size=(4, 5, 3)) + np.array([0.0, 0.0, 4.0]))
    full = jc.project(cam, X)
    assert full.pixels.shape == (4, 5, 2) and full.depth.shape == (4, 5)
    assert full.in_front.shape == (4, 5) and full.in_image.shape == (4, 5)
    single = jc.project(cam, X[2, 3])
    assert single.pixels.shape == (2,) and single.in_front.shape == ()
    np.testing.assert_array_equal(np.asarray(single.pixels), np.asarray(full.pixels[2, 3]))


def test_in_image_flag_and_behind_camera():
    cam = jc.Camera(np.array([500.0, 500.0, 319.5, 239.5]), width=640, height=480)
    # pixels just inside / outside the image border at depth 2 m, and the same rays behind
    uv = np.array([[-0.49, 100.0], [-0.51, 100.0], [639.49, 100.0], [639.51, 100.0],
                   [300.0, -0.49], [300.0, -0.51], [300.0, 479.49], [300.0, 479.51]])
    X = np.asarray(jc.unproject(cam, uv, 2.0))
    out = project_jit(cam, jnp.asarray(X))
    np.testing.assert_allclose(np.asarray(out.pixels), uv, atol=1e-9)
    np.testing.assert_array_equal(np.asarray(out.in_image), [1, 0, 1, 0, 1, 0, 1, 0])
    behind = project_jit(cam, -jnp.asarray(X))
    assert not np.any(np.asarray(behind.in_front)) and not np.any(np.asarray(behind.in_image))
    np.testing.assert_allclose(np.asarray(behind.depth), -2.0)


def test_projection_finite_in_camera_plane():
    cam, *_ = random_camera(np.random.default_rng(12), 8)
    cam = eqx.tree_at(lambda c: (c.R_cam_from_world, c.t_cam_from_world), cam,
                      (jnp.eye(3), jnp.zeros(3)))
    X = jnp.array([[0.3, -0.2, 0.0], [0.0, 0.0, 0.0], [1e-3, 0.0, 1e-13]])
    out = project_jit(cam, X)
    assert np.all(np.isfinite(np.asarray(out.pixels)))
    assert not np.any(np.asarray(out.in_front[:2]))
    grad = jax.jit(jax.vmap(jax.grad(lambda p: jnp.sum(jc.project(cam, p).pixels))))(X)
    assert np.all(np.isfinite(np.asarray(grad)))


@pytest.mark.parametrize("num_dist", [0, 5, 8])
def test_project_jacobian(num_dist):
    """jacfwd-based Jacobian == jacrev == central differences == OpenCV's d/dtvec @ R."""
    rng = np.random.default_rng(20 + num_dist)
    cam, K, D, rvec, tvec, R = random_camera(rng, num_dist)
    X, _ = points_in_view(rng, R, tvec, 12)
    _, jac_cv = cv_project(X, rvec, tvec, K, D)
    J_cv = jac_cv[:, 3:6].reshape(12, 2, 3) @ R
    J = np.asarray(jax.jit(jc.project_jacobian)(cam, jnp.asarray(X)))
    scale = np.abs(J_cv).max()
    np.testing.assert_allclose(J, J_cv, rtol=0, atol=1e-12 * scale)

    J_rev = jax.jit(jax.vmap(jax.jacrev(lambda p: jc.project(cam, p).pixels)))(jnp.asarray(X))
    np.testing.assert_allclose(J, np.asarray(J_rev), rtol=0, atol=1e-12 * scale)
    J_one = jax.jit(jax.vmap(lambda p: jc.project_jacobian(cam, p)))(jnp.asarray(X))
    np.testing.assert_allclose(J, np.asarray(J_one), rtol=0, atol=1e-12 * scale)

    h = 1e-6
    f = lambda p: np.asarray(pixels_jit(cam, jnp.asarray(p)))
    J_fd = np.stack(
        [(f(X + h * e) - f(X - h * e)) / (2 * h) for e in np.eye(3)], axis=-1
    )
    np.testing.assert_allclose(J, J_fd, rtol=0, atol=1e-6 * scale)


def test_jacobian_wrt_camera_parameters_matches_opencv():
    """Gradients through the Camera pytree: d pixels / d (fx, fy, cx, cy, D) as OpenCV reports."""
    rng = np.random.default_rng(30)
    cam, K, D, rvec, tvec, R = random_camera(rng, 8)
    X, _ = points_in_view(rng, R, tvec, 6)
    _, jac_cv = cv_project(X, rvec, tvec, K, D)
    jac_fn = jax.jit(jax.vmap(jax.jacfwd(lambda c, p: jc.project(c, p).pixels), in_axes=(None, 0)))
    J = jac_fn(cam, jnp.asarray(X))
    np.testing.assert_allclose(
        np.asarray(J.intrinsics).reshape(12, 4), jac_cv[:, 6:10], rtol=0, atol=1e-10
    )
    np.testing.assert_allclose(
        np.asarray(J.distortion).reshape(12, 8), jac_cv[:, 10:18], rtol=0, atol=1e-9
    )
    # and d / d translation equals d / d X_cam
    np.testing.assert_allclose(
        np.asarray(J.t_cam_from_world).reshape(12, 3), jac_cv[:, 3:6], rtol=0, atol=1e-9
    )


def test_distortion_jacobian_closed_form():
    from jaxmocap.cameras._pinhole import _distort_with_jacobian

    rng = np.random.default_rng(40)
    xy = jnp.asarray(rng.uniform(-0.6, 0.6, size=(50, 2)))
    closed = jax.jit(_distort_with_jacobian)
    autodiff = jax.jit(jax.vmap(jax.jacfwd(jc.distort, argnums=1), in_axes=(None, 0)))
    for d in (4, 5, 8):
        dist = jnp.asarray(DIST[d])
        _, J = closed(dist, xy)
        J_ad = autodiff(dist, xy)
        np.testing.assert_allclose(np.asarray(J), np.asarray(J_ad), rtol=0, atol=1e-13)


@pytest.mark.parametrize("num_dist", [4, 5, 8])
def test_undistort_matches_opencv(num_dist):
    rng = np.random.default_rng(50 + num_dist)
    cam, K, D, rvec, tvec, R = random_camera(rng, num_dist)
    X, pc = points_in_view(rng, R, tvec, 80)
    uv, _ = cv_project(X, rvec, tvec, K, D)
    ideal = pc[:, :2] / pc[:, 2:] * K[[0, 1], [0, 1]] + K[:2, 2]

    # OpenCV's own iteration (5 steps, no Newton): the same numbers as cv2.undistortPoints
    cv_default = cv2.undistortPoints(uv[:, None], K, D, P=K)[:, 0]
    opencv_like = undistort_jit(cam, jnp.asarray(uv), newton_steps=0)
    np.testing.assert_allclose(np.asarray(opencv_like), cv_default, rtol=0, atol=1e-9)

    # default: exact inverse of projectPoints, like cv2.undistortPoints with tight criteria
    crit = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 300, 1e-16)
    cv_tight = cv2.undistortPoints(uv[:, None], K, D, P=K, criteria=crit)[:, 0]
    for fn in (jc.undistort_points, undistort_jit) if num_dist == 8 else (undistort_jit,):
        und = np.asarray(fn(cam, jnp.asarray(uv)))
        np.testing.assert_allclose(und, ideal, rtol=0, atol=1e-9)
        np.testing.assert_allclose(und, cv_tight, rtol=0, atol=1e-9)
    if num_dist == 8:
        vmapped = jax.jit(jax.vmap(jc.undistort_points, in_axes=(None, 0)))
        np.testing.assert_allclose(np.asarray(vmapped(cam, uv)), ideal, rtol=0, atol=1e-9)
        # normalized coordinates, cv2.undistortPoints without P
        norm = np.asarray(jax.jit(jc.pixels_to_normalized)(cam, jnp.asarray(uv)))
        np.testing.assert_allclose(norm, pc[:, :2] / pc[:, 2:], rtol=0, atol=1e-11)


def test_undistort_gradient_matches_finite_differences():
    rng = np.random.default_rng(60)
    cam, K, D, rvec, tvec, R = random_camera(rng, 8)
    X, _ = points_in_view(rng, R, tvec, 5)
    uv = jnp.asarray(cv_project(X, rvec, tvec, K, D)[0])
    J = jax.jit(jax.vmap(jax.jacrev(lambda p: jc.undistort_points(cam, p))))(uv)
    # independent: the inverse of the projection Jacobian of the distortion (implicit function)
    from jaxmocap.cameras._pinhole import _distort_with_jacobian

    xy = jax.jit(jc.pixels_to_normalized)(cam, uv)
    _, Jd = jax.jit(_distort_with_jacobian)(cam.distortion, xy)
    J_implicit = np.linalg.inv(np.asarray(Jd))  # d ideal-normalized / d distorted-normalized
    f = np.asarray(cam.intrinsics[:2])
    J_ref = f[None, :, None] * J_implicit / f[None, None, :]
    np.testing.assert_allclose(np.asarray(J), J_ref, rtol=0, atol=1e-9)
    h = 1e-5
    g = lambda p: np.asarray(undistort_jit(cam, jnp.asarray(p)))
    uv_np = np.asarray(uv)
    J_fd = np.stack([(g(uv_np + h * e) - g(uv_np - h * e)) / (2 * h) for e in np.eye(2)], -1)
    np.testing.assert_allclose(np.asarray(J), J_fd, rtol=0, atol=1e-7)

    # derivative w.r.t. the distortion coefficients (forward and reverse) vs central differences
    def und(dist):
        return jc.undistort_points(eqx.tree_at(lambda c: c.distortion, cam, dist), uv)

    Jk_f = np.asarray(jax.jit(jax.jacfwd(und))(cam.distortion))
    Jk_r = np.asarray(jax.jit(jax.jacrev(und))(cam.distortion))
    und_j = jax.jit(und)
    hk = 1e-7
    Jk_fd = np.stack(
        [(np.asarray(und_j(cam.distortion + hk * e)) - np.asarray(und_j(cam.distortion - hk * e)))
         / (2 * hk) for e in np.eye(8)], -1,
    )
    scale = np.abs(Jk_fd).max()
    np.testing.assert_allclose(Jk_f, Jk_r, rtol=0, atol=1e-12 * scale)
    np.testing.assert_allclose(Jk_f, Jk_fd, rtol=0, atol=1e-6 * scale)


def test_backproject_and_unproject():
    rng = np.random.default_rng(70)
    cam, K, D, rvec, tvec, R = random_camera(rng, 8)
    X, pc = points_in_view(rng, R, tvec, 40)
    uv = cv_project(X, rvec, tvec, K, D)[0]
    ray = jax.jit(jc.backproject)(cam, jnp.asarray(uv))
    d = np.asarray(ray.direction)
    np.testing.assert_allclose(np.linalg.norm(d, axis=1), 1.0, atol=1e-14)
    # OpenCV reference: normalized ray [x', y', 1] from undistortPoints, rotated into the world
    crit = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 300, 1e-16)
    xn = cv2.undistortPoints(uv[:, None], K, D, criteria=crit)[:, 0]
    d_ref = np.concatenate([xn, np.ones((40, 1))], 1) @ R
    d_ref /= np.linalg.norm(d_ref, axis=1, keepdims=True)
    np.testing.assert_allclose(d, d_ref, atol=1e-11)
    centre = -R.T @ tvec
    np.testing.assert_allclose(np.asarray(ray.origin), np.broadcast_to(centre, (40, 3)), atol=1e-14)
    # the true points lie on the rays
    s = np.linalg.norm(X - centre, axis=1)
    np.testing.assert_allclose(centre + s[:, None] * d, X, atol=1e-9)
    # unproject at the true depth gives the points back (also under vmap)
    unproject = jax.jit(jax.vmap(jc.unproject, in_axes=(None, 0, 0)))
    back = unproject(cam, jnp.asarray(uv), jnp.asarray(pc[:, 2]))
    np.testing.assert_allclose(np.asarray(back), X, atol=1e-9)


def test_camera_helpers():
    rng = np.random.default_rng(80)
    cam, K, D, rvec, tvec, R = random_camera(rng, 5)
    np.testing.assert_array_equal(np.asarray(cam.K), K)
    assert cam.image_size == (640, 480) and cam.num_distortion == 5
    P = np.asarray(jc.projection_matrix(cam))
    np.testing.assert_allclose(P, K @ np.concatenate([R, tvec[:, None]], 1), atol=1e-12)
    X = rng.normal(size=(7, 3))
    np.testing.assert_allclose(np.asarray(jc.world_to_camera(cam, X)), X @ R.T + tvec, atol=1e-14)
    np.testing.assert_allclose(
        np.asarray(jc.camera_to_world(cam, jc.world_to_camera(cam, X))), X, atol=1e-14
    )
    np.testing.assert_allclose(np.asarray(jc.camera_center(cam)), -R.T @ tvec, atol=1e-15)
    # K given as (fx, fy, cx, cy) and the 4-vector of a (1, N) distortion row build the same camera
    cam2 = jc.Camera(
        K[[0, 1, 0, 1], [0, 1, 2, 2]], D[None, :], width=640, height=480,
        R_cam_from_world=R, t_cam_from_world=tvec[:, None],
    )
    assert eqx.tree_equal(cam, cam2)


def test_camera_construction_errors():
    K = np.array([[500.0, 0, 320], [0, 500, 240], [0, 0, 1]])
    with pytest.raises(ValueError, match="0, 4, 5 or 8"):
        jc.Camera(K, np.zeros(6), width=640, height=480)
    with pytest.raises(ValueError, match="zero skew"):
        jc.Camera(K + np.array([[0, 1.0, 0], [0, 0, 0], [0, 0, 0]]), width=640, height=480)
    with pytest.raises(ValueError, match=r"K must have shape \(3, 3\) or \(4,\)"):
        jc.Camera(np.eye(2), width=640, height=480)
    with pytest.raises(ValueError, match="focal lengths"):
        jc.Camera(np.array([-500.0, 500, 320, 240]), width=640, height=480)
    with pytest.raises(ValueError, match=r"R_cam_from_world must have shape \(3, 3\)"):
        jc.Camera(K, width=640, height=480, R_cam_from_world=np.eye(4))
    with pytest.raises(ValueError, match="R_cam_from_world must be a rotation matrix"):
        jc.Camera(K, width=640, height=480, R_cam_from_world=np.diag([1.0, 1.0, -1.0]))
    with pytest.raises(ValueError, match="t_cam_from_world"):
        jc.Camera(K, width=640, height=480, t_cam_from_world=np.zeros(4))
    with pytest.raises(ValueError, match="width must be a positive integer"):
        jc.Camera(K, width=0, height=480)
    with pytest.raises(ValueError, match="height must be a positive integer"):
        jc.Camera(K, width=640, height=480.5)


def test_wrong_point_shapes_raise_also_under_jit_and_vmap():
    cam = jc.Camera(np.array([500.0, 500, 320, 240]), width=640, height=480)
    with pytest.raises(ValueError, match=r"points must have shape \(\.\.\., 3\)"):
        jc.project(cam, jnp.zeros((5, 2)))
    with pytest.raises(ValueError, match=r"points must have shape \(\.\.\., 3\)"):
        jax.jit(jc.project)(cam, jnp.zeros((5, 4)))
    with pytest.raises(ValueError, match=r"points must have shape \(\.\.\., 3\)"):
        jax.vmap(jc.project, in_axes=(None, 0))(cam, jnp.zeros((5, 2)))
    with pytest.raises(ValueError, match=r"pixels must have shape \(\.\.\., 2\)"):
        jax.vmap(jc.undistort_points, in_axes=(None, 0))(cam, jnp.zeros((5, 3)))
    with pytest.raises(ValueError, match=r"points must have shape \(\.\.\., 3\)"):
        jc.project_jacobian(cam, jnp.zeros(2))
