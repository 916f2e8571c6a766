"""No NaN in outputs or gradients of FK, Jacobians, Algorithm-2 IK and the rotations over 10^4
random inputs, a share of them at the singular points: zero rotation, angle pi (and just around
it), gimbal lock, zero / parallel / antiparallel vectors, joint limits, a straight elbow, a fully
folded arm, the hand at the shoulder, at full reach (a + b), at the 0.95 (a + b) clamp and beyond.

Each family is one jit(vmap(...)) over all inputs. The values are also checked against an
independent reference where one is cheap (NumPy Rodrigues formula, finite differences of FK,
the closed form of steps 2-3 of Algorithm 2), so "finite" is not bought by returning zeros.
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import kinematics as K


N = 10_000
RNG_SEED = 20260


def _all_finite(tree) -> bool:
    return all(bool(jnp.all(jnp.isfinite(x))) for x in jax.tree_util.tree_leaves(tree))


def _first_bad(x) -> int:
    bad = ~np.isfinite(np.asarray(x)).reshape(len(x), -1).all(axis=1)
    return int(np.argmax(bad)) if bad.any() else -1


def _assert_finite(name, inputs, out):
    for leaf in jax.tree_util.tree_leaves(out):
        k = _first_bad(leaf)
        assert k < 0, f"{name}: non-finite at input {k}: {jax.tree_util.tree_map(lambda a: a[k], inputs)}"


def _unit(rng, n):
    v = rng.normal(size=(n, 3))
    return v / np.linalg.norm(v, axis=1, keepdims=True)


SPECIAL_ANGLES = np.array([0.0, 1e-300, 1e-12, 1e-7, 1e-6, 1e-3, math.pi / 2, math.pi - 1e-9,
                           math.pi - 1e-12, math.pi, math.pi + 1e-12, math.pi + 1e-9, 2 * math.pi,
                           3 * math.pi, 10.0])
AXES = np.concatenate([np.eye(3), -np.eye(3), np.array([[1.0, 1.0, 0.0], [1.0, 1.0, 1.0]]) / [[2**0.5], [3**0.5]]])


def _axis_angles(rng):
    """[N, 3] axis-angle vectors: half special (angle x axis grid, zero), half random."""
    grid = (SPECIAL_ANGLES[:, None, None] * AXES[None]).reshape(-1, 3)
    n_special = N // 2
    special = grid[rng.integers(0, len(grid), n_special)]
    special[:50] = 0.0
    rand = _unit(rng, N - n_special) * rng.uniform(0, 3 * math.pi, (N - n_special, 1))
    return np.concatenate([special, rand])


def _rodrigues_np(aa):
    """NumPy reference: R = I + sin(t) K + (1 - cos(t)) K^2 for the unit axis."""
    t = np.linalg.norm(aa, axis=-1)
    u = np.where(t[:, None] > 0, aa / np.where(t > 0, t, 1.0)[:, None], 0.0)
    k = np.zeros((len(aa), 3, 3))
    k[:, 0, 1], k[:, 0, 2], k[:, 1, 2] = -u[:, 2], u[:, 1], -u[:, 0]
    k = k - np.transpose(k, (0, 2, 1))
    return np.eye(3) + np.sin(t)[:, None, None] * k + (1 - np.cos(t))[:, None, None] * (k @ k)


def _value_and_grad(fn, *args):
    """jit(vmap) of fn's value and the gradient of a fixed random projection of it."""

    def scalar(*a):
        out = fn(*a)
        w = jnp.cos(jnp.arange(out.size, dtype=out.dtype) * 1.3 + 0.2).reshape(out.shape)
        return jnp.sum(out * w)

    def both(*a):
        return fn(*a), jax.grad(scalar, argnums=tuple(range(len(a))))(*a)

    return jax.jit(jax.vmap(both))(*args)


# ----------------------------------------------------------------------------- rotations


@pytest.fixture(scope="module")
def rot_inputs():
    rng = np.random.default_rng(RNG_SEED)
    aa = _axis_angles(rng)
    mats = _rodrigues_np(aa)
    mats[:20] = np.diag([1.0, -1.0, -1.0])  # exactly pi about x
    mats[20:40] = np.diag([-1.0, -1.0, 1.0])  # exactly pi about z
    mats[40:60] = np.eye(3)
    q = rng.normal(size=(N, 4))
    q[: N // 4, 1:] *= 1e-9  # near identity
    q[N // 4 : N // 2, 0] = 0.0  # angle pi
    q[:10] = [1.0, 0, 0, 0]
    q[10:20] = [-1.0, 0, 0, 0]
    q[20:30] = [0.0, 1.0, 0, 0]
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    eul = rng.uniform(-math.pi, math.pi, (N, 3))
    eul[: N // 4, 1] = math.pi / 2 * rng.choice([-1.0, 1.0], N // 4)  # gimbal lock
    eul[N // 4 : N // 4 + 100] = 0.0
    u1, u2 = _unit(rng, N), _unit(rng, N)
    u2[: N // 8] = u1[: N // 8] * rng.uniform(0.1, 3, (N // 8, 1))  # parallel
    u2[N // 8 : N // 4] = -u1[N // 8 : N // 4]  # antiparallel
    u1[N // 4 : N // 4 + 50] = 0.0  # zero vector
    u2[N // 4 + 50 : N // 4 + 100] = 0.0
    axis = _unit(rng, N)
    axis[:100] = u1[:100]  # rotating about the vector itself
    axis[100:150] = 0.0
    angle = rng.uniform(-2 * math.pi, 2 * math.pi, N)
    angle[::7] = 0.0
    angle[1::7] = math.pi
    return dict(aa=jnp.asarray(aa), mats=jnp.asarray(mats), q=jnp.asarray(q), eul=jnp.asarray(eul),
                u1=jnp.asarray(u1), u2=jnp.asarray(u2), axis=jnp.asarray(axis), angle=jnp.asarray(angle))


ROTATION_CASES = {
    "axis_angle_to_matrix": (K.axis_angle_to_matrix, ("aa",)),
    "matrix_to_axis_angle": (K.matrix_to_axis_angle, ("mats",)),
    "matrix_to_quaternion": (K.matrix_to_quaternion, ("mats",)),
    "axis_angle_to_quaternion": (K.axis_angle_to_quaternion, ("aa",)),
    "quaternion_to_axis_angle": (K.quaternion_to_axis_angle, ("q",)),
    "quaternion_to_matrix": (K.quaternion_to_matrix, ("q",)),
    "quaternion_log": (K.quaternion_log, ("q",)),
    "quaternion_exp": (K.quaternion_exp, ("aa",)),
    "euler_to_matrix_xzy": (lambda e: K.euler_to_matrix(e, "xzy"), ("eul",)),
    "matrix_to_euler_xzy": (lambda r: K.matrix_to_euler(r, "xzy"), ("mats",)),
    "matrix_to_euler_zxy": (lambda r: K.matrix_to_euler(r, "zxy"), ("mats",)),
    "euler_round_trip_xyz": (lambda e: K.matrix_to_euler(K.euler_to_matrix(e, "xyz"), "xyz"), ("eul",)),
    "normalize": (K.normalize, ("u1",)),
    "angle_between": (K.angle_between, ("u1", "u2")),
    "signed_angle": (K.signed_angle, ("u1", "u2", "axis")),
    "rotation_between_vectors": (K.rotation_between_vectors, ("u1", "u2")),
    "rotate_about_axis": (K.rotate_about_axis, ("u1", "axis", "angle")),
    "rotation_about_axis": (K.rotation_about_axis, ("axis", "angle")),
    "safe_arccos": (lambda x: K.safe_arccos(x[0]), ("u1",)),
}


@pytest.mark.parametrize("name", sorted(ROTATION_CASES))
def test_rotations_finite(name, rot_inputs):
    fn, keys = ROTATION_CASES[name]
    args = tuple(rot_inputs[k] for k in keys)
    out, grads = _value_and_grad(fn, *args)
    _assert_finite(name, dict(zip(keys, args)), (out, grads))


def test_rotation_values_against_numpy(rot_inputs):
    """The finite values are the right ones: NumPy Rodrigues, and matrix -> axis-angle -> matrix
    reproduces the (exact) rotation also at angle pi."""
    aa, mats = rot_inputs["aa"], rot_inputs["mats"]
    np.testing.assert_allclose(K.axis_angle_to_matrix(aa), _rodrigues_np(np.asarray(aa)), atol=1e-12)
    back = jax.jit(lambda r: K.axis_angle_to_matrix(K.matrix_to_axis_angle(r)))(mats)
    np.testing.assert_allclose(back, mats, atol=1e-7)
    back_q = jax.jit(lambda r: K.quaternion_to_matrix(K.matrix_to_quaternion(r)))(mats)
    np.testing.assert_allclose(back_q, mats, atol=1e-12)


# ----------------------------------------------------------------------------- trees


def _tree_configurations(tree, rng):
    lo, hi = np.asarray(tree.lower), np.asarray(tree.upper)
    lo_f = np.where(np.isfinite(lo), lo, -math.pi)
    hi_f = np.where(np.isfinite(hi), hi, math.pi)
    q = rng.uniform(lo_f, hi_f, (N, tree.num_joints))
    q[:100] = 0.0
    q[100:200] = lo_f
    q[200:300] = hi_f
    q[300:400] = rng.uniform(-20, 20, (100, tree.num_joints))  # far outside the limits
    q[400:500] = rng.choice([0.0, math.pi, -math.pi, math.pi / 2], (100, tree.num_joints))
    return jnp.asarray(q)


def test_fk_and_jacobian_finite():
    """The ARMAR-IIIb left arm (7 revolute joints, shoulder to the grasp centre) at random, zero,
    limit, far-out-of-limit and multiple-of-pi/2 configurations (aligned axes: singular arm)."""
    model = "ARMAR-IIIb left arm"
    tree = K.subtree(K.armar3b().tree, "Left_Arm_Base")
    rng = np.random.default_rng(RNG_SEED + 1)
    q = _tree_configurations(tree, rng)
    tcp = "GCP_L"

    def fk(qi):
        return K.forward_kinematics(tree, qi)[:, :3, :]

    poses, (dq,) = _value_and_grad(fk, q)
    _assert_finite(f"{model} FK", {"q": q}, (poses, dq))
    jacs = K.jacobian(tree, q, tcp)  # the derivative of FK: its own jit, batched
    _assert_finite(f"{model} jacobian", {"q": q}, jacs)
    # against central differences of FK at a few configurations (also at the limits and zero)
    f = tree.frame_index(tcp)
    for k in (0, 150, 250, 350, 450, 5000):
        eps = 1e-6
        num = np.stack([
            (np.asarray(K.forward_kinematics(tree, q[k] + eps * e))[f, :3, 3]
             - np.asarray(K.forward_kinematics(tree, q[k] - eps * e))[f, :3, 3]) / (2 * eps)
            for e in np.eye(tree.num_joints)
        ], axis=1)
        np.testing.assert_allclose(jacs[k][:3], num, atol=1e-7)


# ----------------------------------------------------------------------------- Algorithm 2


@pytest.fixture(scope="module")
def ik_inputs():
    rng = np.random.default_rng(RNG_SEED + 2)
    a = rng.uniform(0.2, 0.4, N)
    b = rng.uniform(0.2, 0.4, N)
    b[: N // 5] = a[: N // 5]  # a = b: |a - b| = 0, the hand may sit at the shoulder
    rb = _rodrigues_np(_axis_angles(rng)[rng.permutation(N)])
    d = _unit(rng, N)
    special_dirs = np.concatenate([np.eye(3), -np.eye(3), [[1.0, 0.0, 0.0], [0.6, 0.0, 0.8]],
                                   [[0.0, 0.6, 0.8]], [[0.6, 0.8, 0.0]]])
    d[: N // 2] = special_dirs[rng.integers(0, len(special_dirs), N // 2)]  # on axes, c_z = 0, ...
    reach = a + b
    kinds = rng.integers(0, 9, N)
    r = np.choose(kinds, [
        np.zeros(N), np.abs(a - b), np.abs(a - b) * (1 + 1e-12) + 1e-15, 0.95 * reach,
        0.95 * reach * (1 - 1e-12), reach, 1.5 * reach, 10 * reach, rng.uniform(0, 1.2, N) * reach,
    ])
    s = rng.normal(size=(N, 3)) * 0.3
    h = s + np.einsum("nij,nj->ni", rb, d * r[:, None])
    alpha = rng.uniform(-2 * math.pi, 2 * math.pi, N)
    alpha[::5] = 0.0
    alpha[1::5] = math.pi
    alpha[2::5] = -math.pi
    alpha[3::5] = rng.choice([K.ALPHA_BOUNDS_LEFT[0], K.ALPHA_BOUNDS_RIGHT[1], -0.2, 0.2], len(alpha[3::5]))
    return {k: jnp.asarray(v) for k, v in dict(rb=rb, s=s, h=h, a=a, b=b, alpha=alpha, d=d, r=r).items()}


def test_arm_ik_finite_and_on_target(ik_inputs):
    x = ik_inputs
    keys = ("rb", "s", "h", "a", "b", "alpha")
    args = tuple(x[k] for k in keys)
    theta, grads = _value_and_grad(K.arm_inverse_kinematics, *args)
    _assert_finite("arm_inverse_kinematics", dict(zip(keys, args)), (theta, grads))
    # steps 2-3 in closed form: the hand reaches s + R_b d clamp(r, |a - b|, 0.95 (a + b))
    a, b = np.asarray(x["a"]), np.asarray(x["b"])
    r_c = np.maximum(np.minimum(np.asarray(x["r"]), K.REACH_FRACTION * (a + b)), np.abs(a - b))
    d = np.asarray(x["d"])
    d = np.where(np.asarray(x["r"])[:, None] > 0, d, [0.0, 1.0, 0.0])  # h = s is taken along +y
    target = np.asarray(x["s"]) + np.einsum("nij,nj->ni", np.asarray(x["rb"]), d * r_c[:, None])
    elbow, hand = jax.jit(jax.vmap(K.arm_forward_kinematics))(x["s"], x["rb"], theta, x["a"], x["b"])
    np.testing.assert_allclose(hand, target, atol=1e-8)
    np.testing.assert_allclose(np.linalg.norm(elbow - x["s"], axis=1), a, atol=1e-9)
    assert np.all(np.asarray(theta[:, 3]) <= 1e-12) and np.all(np.asarray(theta[:, 3]) >= -math.pi - 1e-12)


def test_arm_ik_from_elbow_finite(ik_inputs):
    """Three measured points: random, straight elbow (elbow on the shoulder-hand segment), fully
    folded (hand back on the upper arm), hand at the shoulder."""
    rng = np.random.default_rng(RNG_SEED + 3)
    x = ik_inputs
    s, rb = np.asarray(x["s"]), np.asarray(x["rb"])
    up, fore = _unit(rng, N), _unit(rng, N)
    a = np.asarray(x["a"])[:, None]
    b = np.asarray(x["b"])[:, None]
    kinds = rng.integers(0, 4, N)
    fore = np.choose(kinds[:, None], [fore, up, -up, -up])  # random, straight, folded
    b = np.where(kinds[:, None] == 3, a, b)  # folded with a = b: the hand at the shoulder
    elbow = s + a * up
    hand = elbow + b * fore
    keys = ("rb", "s", "elbow", "h")
    args = tuple(jnp.asarray(v) for v in (rb, s, elbow, hand))
    theta, grads = _value_and_grad(K.arm_inverse_kinematics_from_elbow, *args)
    _assert_finite("arm_inverse_kinematics_from_elbow", dict(zip(keys, args)), (theta, grads))
    e_fk, h_fk = jax.jit(jax.vmap(K.arm_forward_kinematics))(args[1], args[0], theta, a[:, 0], b[:, 0])
    np.testing.assert_allclose(h_fk, hand, atol=1e-8)
    # With the hand exactly at the shoulder (folded, a = b) the shoulder-hand direction is
    # undefined and Algorithm 2 takes +y: the elbow then lands on the circle orthogonal to +y,
    # not on the measured elbow (a limitation of the from-elbow variant, reported).
    ok = np.linalg.norm(hand - s, axis=1) > 1e-12
    assert ok.sum() > N // 2
    # near-straight and near-folded triangles: arccos near +-1 costs ~sqrt(eps) rad (module doc
    # of kinematics._arm_ik), measured up to 7e-8 m at the elbow here
    np.testing.assert_allclose(np.asarray(e_fk)[ok], elbow[ok], atol=1e-6)
    alpha = jax.jit(jax.vmap(K.arm_alpha_from_elbow))(*args)
    assert _all_finite(alpha)
