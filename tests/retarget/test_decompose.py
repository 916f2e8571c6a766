"""Rotation split onto a joint group's axes (Davenport angles) against independent references.

References: the product of the axis rotations rebuilt with SciPy's ``Rotation`` (not the code under
test), Euler angles from ``kinematics.matrix_to_euler`` for the MMM x-z-y ball joint, and the
closed-form property that a two-joint split keeps the virtual third axis' direction.
"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from kinematics import euler_to_matrix, matrix_to_euler
from retarget import group_angles, group_rotation
from retarget._decompose import check_group_axes


def _scipy_product(angles, axes):
    out = Rotation.identity()
    for a, n in zip(angles, axes):
        out = out * Rotation.from_rotvec(a * np.asarray(n) / np.linalg.norm(n))
    return out.as_matrix()


def _random_perpendicular_axes(rng):
    n1 = rng.normal(size=3)
    n1 /= np.linalg.norm(n1)
    n2 = np.cross(n1, rng.normal(size=3))
    n2 /= np.linalg.norm(n2)
    # n3 perpendicular to n2 at a random angle to n1
    phi = rng.uniform(0, 2 * np.pi)
    n3 = np.cos(phi) * n1 + np.sin(phi) * np.cross(n2, n1)
    return np.stack([n1, n2, n3])


@pytest.mark.parametrize("case", ["mmm_xzy", "armar_shoulder", "random"])
def test_three_axis_split_reproduces_rotation(case):
    rng = np.random.default_rng(1)
    if case == "mmm_xzy":
        axes = np.eye(3)[[0, 2, 1]]
    elif case == "armar_shoulder":
        axes = np.array([[-1.0, 0, 0], [0, -1.0, 0], [0, 0, 1.0]])
    else:
        axes = _random_perpendicular_axes(rng)
    rots = Rotation.random(200, random_state=3).as_matrix()
    ang = np.asarray(jax.jit(jax.vmap(lambda r: group_angles(r, axes)))(jnp.asarray(rots)))
    rebuilt = np.stack([_scipy_product(a, axes) for a in ang])
    np.testing.assert_allclose(rebuilt, rots, atol=1e-10)
    np.testing.assert_allclose(np.asarray(jax.vmap(lambda a: group_rotation(a, axes))(jnp.asarray(ang))), rots,
                               atol=1e-10)


def test_gimbal_lock_still_exact():
    axes = np.eye(3)[[0, 2, 1]]
    for b in (np.pi / 2, -np.pi / 2):
        r = np.asarray(euler_to_matrix(jnp.array([0.3, b, -0.7]), "xzy"))
        ang = np.asarray(group_angles(jnp.asarray(r), axes))
        np.testing.assert_allclose(_scipy_product(ang, axes), r, atol=1e-9)


def test_mmm_ball_joint_matches_euler_xzy():
    """For the MMM's x, z, y axes the split is an intrinsic xzy Euler decomposition: the
    principal one (middle angle within +-pi/2) or its twin, whichever is nearer zero."""
    rng = np.random.default_rng(2)
    axes = np.eye(3)[[0, 2, 1]]
    e = np.stack([rng.uniform(-3, 3, 100), rng.uniform(-1.4, 1.4, 100), rng.uniform(-3, 3, 100)], 1)
    r = np.asarray(euler_to_matrix(jnp.asarray(e), "xzy"))
    ang = np.asarray(jax.vmap(lambda m: group_angles(m, axes))(jnp.asarray(r)))
    ref = np.asarray(matrix_to_euler(jnp.asarray(r), "xzy"))
    wrap = lambda x: (x + np.pi) % (2 * np.pi) - np.pi  # noqa: E731
    twin = wrap(np.stack([ref[:, 0] + np.pi, np.pi - ref[:, 1], ref[:, 2] + np.pi], 1))
    pick = np.where((np.sum(twin**2, 1) < np.sum(ref**2, 1))[:, None], twin, ref)
    np.testing.assert_allclose(wrap(ang), pick, atol=1e-9)


def test_limits_pick_the_feasible_branch():
    axes = np.eye(3)[[0, 2, 1]]
    a = np.array([0.5, 0.4, 0.3])
    r = _scipy_product(a, axes)
    # the other branch is (a0 + pi, pi - a1, a2 + pi); limits that only it satisfies must select it
    other = np.array([a[0] + np.pi, np.pi - a[1], a[2] - np.pi])
    lo, hi = other - 0.1, other + 0.1
    got = np.asarray(group_angles(jnp.asarray(r), axes, lo, hi))
    np.testing.assert_allclose(got, other, atol=1e-9)
    np.testing.assert_allclose(_scipy_product(got, axes), r, atol=1e-10)


def test_two_axis_split_keeps_the_virtual_axis_direction():
    """A 2-joint group (n1, n2) drops the angle about n3 = n1 x n2, so R n3 is reproduced."""
    axes = np.eye(3)[[0, 1]]  # MMM wrist: x then y; n3 = z (the hand's long axis)
    rots = Rotation.random(50, random_state=4).as_matrix()
    ang = np.asarray(jax.vmap(lambda r: group_angles(r, axes))(jnp.asarray(rots)))
    assert ang.shape == (50, 2)
    rebuilt = np.stack([_scipy_product(a, axes) for a in ang])
    np.testing.assert_allclose(rebuilt @ np.array([0, 0, 1.0]), rots @ np.array([0, 0, 1.0]), atol=1e-10)


def test_axes_validation():
    with pytest.raises(ValueError, match="perpendicular"):
        check_group_axes([[1, 0, 0], [1, 1, 0], [0, 0, 1]], "test group")
    with pytest.raises(ValueError, match="2 or 3 axes"):
        check_group_axes([[1, 0, 0]], "test group")
    with pytest.raises(ValueError, match="zero"):
        check_group_axes([[0, 0, 0], [0, 1, 0]], "test group")
