"""Rotations against closed forms, round trips, finite differences and NaN-free gradients."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import kinematics as k


def _random_axis_angles(n, seed=0):
    rng = np.random.default_rng(seed)
    axes = rng.normal(size=(n, 3))
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    angles = rng.uniform(0.0, np.pi, size=n)
    # exact singular cases: zero, tiny, pi, and just below pi about coordinate and random axes
    special = [
        np.zeros(3), np.array([1e-9, 0, 0]), np.array([0, 1e-7, 1e-7]),
        np.array([np.pi, 0, 0]), np.array([0, np.pi, 0]), np.array([0, 0, np.pi]),
        np.pi * np.ones(3) / np.sqrt(3), (np.pi - 1e-9) * np.array([0, 0.6, 0.8]),
    ]  # fmt: skip
    return np.concatenate([axes * angles[:, None], np.stack(special)])


def _rodrigues_numpy(aa):
    t = np.linalg.norm(aa)
    if t == 0:
        return np.eye(3)
    u = aa / t
    kx = np.array([[0, -u[2], u[1]], [u[2], 0, -u[0]], [-u[1], u[0], 0]])
    return np.eye(3) + np.sin(t) * kx + (1 - np.cos(t)) * kx @ kx


def test_axis_angle_to_matrix_matches_rodrigues_and_opencv():
    import cv2

    aa = _random_axis_angles(200)
    r = np.asarray(k.axis_angle_to_matrix(aa))
    for v, m in zip(aa, r):
        np.testing.assert_allclose(m, _rodrigues_numpy(v), atol=1e-14)
        np.testing.assert_allclose(m, cv2.Rodrigues(v.reshape(3, 1))[0], atol=1e-12)


def test_matrix_to_axis_angle_round_trip_including_pi():
    aa = _random_axis_angles(2000)
    r = k.axis_angle_to_matrix(aa)
    back = np.asarray(k.matrix_to_axis_angle(r))
    np.testing.assert_allclose(np.asarray(k.axis_angle_to_matrix(back)), np.asarray(r), atol=1e-12)
    # angles in [0, pi]; away from pi the vector itself is recovered
    ang = np.linalg.norm(aa, axis=1)
    np.testing.assert_array_less(np.linalg.norm(back, axis=1), np.pi + 1e-12)
    ok = ang < np.pi - 1e-6
    np.testing.assert_allclose(back[ok], aa[ok], atol=1e-10)


def test_quaternion_consistency():
    aa = _random_axis_angles(500, seed=1)
    q = k.axis_angle_to_quaternion(aa)
    np.testing.assert_allclose(np.linalg.norm(q, axis=1), 1.0, atol=1e-14)
    np.testing.assert_allclose(k.quaternion_to_matrix(q), k.axis_angle_to_matrix(aa), atol=1e-13)
    q2 = k.matrix_to_quaternion(k.quaternion_to_matrix(q))
    # same rotation up to sign
    np.testing.assert_allclose(np.abs(np.sum(q2 * q, axis=1)), 1.0, atol=1e-12)
    # Hamilton product corresponds to matrix product
    qa, qb = q[:-1], q[1:]
    np.testing.assert_allclose(
        k.quaternion_to_matrix(k.quaternion_multiply(qa, qb)),
        k.quaternion_to_matrix(qa) @ k.quaternion_to_matrix(qb), atol=1e-13)  # fmt: skip
    np.testing.assert_allclose(
        k.quaternion_multiply(q, k.quaternion_conjugate(q)),
        np.tile([1.0, 0, 0, 0], (len(q), 1)), atol=1e-14)  # fmt: skip
    np.testing.assert_allclose(k.quaternion_exp(k.quaternion_log(q[:-8])), q[:-8], atol=1e-12)


@pytest.mark.parametrize("order", ["xyz", "xzy", "yxz", "yzx", "zxy", "zyx"])
@pytest.mark.parametrize("intrinsic", [True, False])
def test_euler_conventions(order, intrinsic):
    rng = np.random.default_rng(2)
    ang = rng.uniform([-np.pi, -np.pi / 2 + 0.01, -np.pi], [np.pi, np.pi / 2 - 0.01, np.pi], (300, 3))
    r = np.asarray(k.euler_to_matrix(ang, order, intrinsic=intrinsic))
    # independent reference: compose the elementary rotations with numpy
    def elem(axis, a):
        c, s = np.cos(a), np.sin(a)
        return {"x": np.array([[1, 0, 0], [0, c, -s], [0, s, c]]),
                "y": np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]]),
                "z": np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])}[axis]  # fmt: skip

    for a, m in zip(ang[:20], r[:20]):
        mats = [elem(ax, v) for ax, v in zip(order, a)]
        ref = mats[0] @ mats[1] @ mats[2] if intrinsic else mats[2] @ mats[1] @ mats[0]
        np.testing.assert_allclose(m, ref, atol=1e-14)
    back = np.asarray(k.matrix_to_euler(r, order, intrinsic=intrinsic))
    np.testing.assert_allclose(back, ang, atol=1e-10)


def test_euler_gimbal_lock_reproduces_matrix():
    ang = np.array([[0.3, np.pi / 2, -0.4], [1.0, -np.pi / 2, 0.2]])
    for order in ["xzy", "zxy", "xyz"]:
        r = k.euler_to_matrix(ang, order)
        back = k.matrix_to_euler(r, order)
        np.testing.assert_allclose(k.euler_to_matrix(back, order), r, atol=1e-9)
        g = jax.grad(lambda m: k.matrix_to_euler(m, order).sum())(r[0])
        assert np.all(np.isfinite(g))


def test_euler_bad_order():
    with pytest.raises(ValueError, match="Tait-Bryan"):
        k.euler_to_matrix(jnp.zeros(3), "xyx")
    with pytest.raises(ValueError, match="three letters"):
        k.euler_to_matrix(jnp.zeros(3), "xq")
    with pytest.raises(ValueError, match="size 3"):
        k.euler_to_matrix(jnp.zeros(2), "xyz")


def test_no_nan_values_or_gradients_over_10k_rotations():
    aa = jnp.asarray(_random_axis_angles(10_000, seed=3))

    def loss(v):
        r = k.axis_angle_to_matrix(v)
        back = k.matrix_to_axis_angle(r)
        q = k.matrix_to_quaternion(r)
        return jnp.sum(back) + jnp.sum(q * q[::-1]) + jnp.sum(k.quaternion_to_axis_angle(q))

    vals = jax.vmap(loss)(aa)
    grads = jax.jit(jax.vmap(jax.grad(loss)))(aa)
    assert np.all(np.isfinite(vals)) and np.all(np.isfinite(grads))
    # exact zero: d/dv of matrix_to_axis_angle(axis_angle_to_matrix(v)) is the identity
    jac0 = jax.jacfwd(lambda v: k.matrix_to_axis_angle(k.axis_angle_to_matrix(v)))(jnp.zeros(3))
    np.testing.assert_allclose(jac0, np.eye(3), atol=1e-12)


def test_axis_angle_jacobian_matches_finite_differences():
    rng = np.random.default_rng(4)
    f = lambda v: k.axis_angle_to_matrix(v).ravel()
    for v in [rng.normal(size=3), np.zeros(3), np.array([1e-8, -2e-8, 0.0]), np.array([0, 0, 3.0])]:
        jac = np.asarray(jax.jacfwd(f)(jnp.asarray(v)))
        jac_rev = np.asarray(jax.jacrev(f)(jnp.asarray(v)))
        h = 1e-6
        fd = np.stack([(np.asarray(f(v + h * e)) - np.asarray(f(v - h * e))) / (2 * h) for e in np.eye(3)], -1)
        np.testing.assert_allclose(jac, fd, atol=1e-8)
        np.testing.assert_allclose(jac, jac_rev, atol=1e-12)


def test_vector_helpers_closed_form():
    z = jnp.array([0.0, 0.0, 1.0])
    x = jnp.array([1.0, 0.0, 0.0])
    y = jnp.array([0.0, 1.0, 0.0])
    np.testing.assert_allclose(k.signed_angle(x, y, z), np.pi / 2, atol=1e-15)
    np.testing.assert_allclose(k.signed_angle(y, x, z), -np.pi / 2, atol=1e-15)
    np.testing.assert_allclose(k.signed_angle(x, -x, z), np.pi, atol=1e-15)
    np.testing.assert_allclose(k.rotate_about_axis(x, z, np.pi / 2), y, atol=1e-15)
    np.testing.assert_allclose(k.angle_between(x, x + y), np.pi / 4, atol=1e-15)
    for a, b in [(x, y), (x, x), (x, -x), (jnp.array([0.3, -0.2, 0.9]), jnp.array([-0.1, 0.5, 0.2]))]:
        r = k.rotation_between_vectors(a, b)
        np.testing.assert_allclose(r @ (a / jnp.linalg.norm(a)), b / jnp.linalg.norm(b), atol=1e-12)
        np.testing.assert_allclose(r @ r.T, np.eye(3), atol=1e-12)
    # gradients of the safe helpers at their singular points
    for fn, arg in [(k.safe_arccos, 1.0), (k.safe_arccos, -1.0), (k.safe_sqrt, 0.0)]:
        assert np.isfinite(jax.grad(fn)(jnp.asarray(arg)))
    assert np.all(np.isfinite(jax.grad(lambda v: k.safe_norm(v))(jnp.zeros(3))))
    assert np.all(np.isfinite(jax.grad(lambda v: k.signed_angle(v, y, z))(jnp.zeros(3))))


def test_under_jit_and_vmap():
    aa = jnp.asarray(_random_axis_angles(50, seed=5))
    eager = k.matrix_to_axis_angle(k.axis_angle_to_matrix(aa))
    jitted = jax.jit(lambda v: k.matrix_to_axis_angle(k.axis_angle_to_matrix(v)))(aa)
    vmapped = jax.vmap(lambda v: k.matrix_to_axis_angle(k.axis_angle_to_matrix(v)))(aa)
    np.testing.assert_allclose(jitted, eager, atol=1e-14)
    np.testing.assert_allclose(vmapped, eager, atol=1e-14)
    e = jax.vmap(lambda m: k.matrix_to_euler(m, "xzy"))(k.axis_angle_to_matrix(aa))
    np.testing.assert_allclose(k.euler_to_matrix(e, "xzy"), k.axis_angle_to_matrix(aa), atol=1e-12)
