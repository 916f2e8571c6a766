"""Algorithm 2 (paper A): a NumPy transcription of the printed steps, forward kinematics round
trips, the clamps of steps 2-3, the alpha convention, finite gradients, jit and vmap."""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from kinematics._arm_ik import (
    ALPHA_BOUNDS_LEFT,
    ALPHA_BOUNDS_RIGHT,
    PAPER_ALPHA_BOUNDS_LEFT,
    PAPER_ALPHA_BOUNDS_RIGHT,
    REACH_FRACTION,
    alpha_bounds,
    arm_alpha_from_elbow,
    arm_inverse_kinematics,
    arm_inverse_kinematics_from_elbow,
)
from kinematics._human_model import arm_forward_kinematics
from kinematics._rotations import euler_to_matrix
from tests.helpers import finite_difference_jacobian

# ----------------------------------------------------------------------------- NumPy reference


def _rot(v, axis, angle):
    """Rotate(v, axis, angle), right-handed Rodrigues."""
    u = axis / np.linalg.norm(axis)
    c, s = np.cos(angle), np.sin(angle)
    return v * c + np.cross(u, v) * s + u * (u @ v) * (1 - c)


def _angle(u1, u2, axis):
    """Angle(u1, u2, axis): signed angle turning u1 to u2 about axis (axis-orthogonal parts)."""
    nrm = np.linalg.norm(axis)
    n = axis / nrm if nrm > 0 else np.zeros(3)
    p1, p2 = u1 - n * (u1 @ n), u2 - n * (u2 @ n)
    return np.arctan2(np.cross(p1, p2) @ n, p1 @ p2)


def _rodrigues(aa):
    t = np.linalg.norm(aa)
    if t == 0:
        return np.eye(3)
    u = aa / t
    k = np.array([[0, -u[2], u[1]], [u[2], 0, -u[0]], [-u[1], u[0], 0]])
    return np.eye(3) + np.sin(t) * k + (1 - np.cos(t)) * k @ k


def _rx(t):
    c, s = np.cos(t), np.sin(t)
    return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])


def _ry(t):
    c, s = np.cos(t), np.sin(t)
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])


def _rz(t):
    c, s = np.cos(t), np.sin(t)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])


EX, EY = np.array([1.0, 0, 0]), np.array([0, 1.0, 0])


def alg2_numpy(rb, s, h, a, b, alpha, reach=0.95):
    """Algorithm 2 step by step as printed: (R, theta4, the elbow vector a in the base frame)."""
    c = rb.T @ (h - s)  # 1
    if np.linalg.norm(c) > reach * (a + b):  # 2
        c = reach * (a + b) * c / np.linalg.norm(c)
    if np.linalg.norm(c) < abs(a - b):  # 3
        c = abs(a - b) * c / np.linalg.norm(c)
    cn = np.linalg.norm(c)  # 4
    beta = np.arccos(np.clip((a * a + cn * cn - b * b) / (2 * a * cn), -1, 1))  # 5
    gamma = np.arccos(np.clip((a * a + b * b - cn * cn) / (2 * a * b), -1, 1))  # 6
    u1 = np.array([0, cn, 0])  # 7
    sign = 1.0 if c[2] >= 0 else -1.0
    u2 = np.array([0, c[1], sign * np.hypot(c[0], c[2])])  # 8
    n0 = _rot(np.array([0, 0, -a * np.sin(beta)]), EX, _angle(u1, u2, EX))  # 9
    n0 = _rot(n0, EY, _angle(u2, c, EY))  # 10 (axis (0, 1, 0))
    n = _rot(n0, c, alpha)  # 11
    m = c / cn * a * np.cos(beta)  # 12
    av = m + n  # 13
    bv = c - av  # 14
    u1 = EY  # 15
    u2 = av / np.linalg.norm(av)  # 16
    axis = np.cross(u1, u2)
    ang = _angle(u1, u2, axis)
    re = _rodrigues(axis / np.linalg.norm(axis) * ang) if np.linalg.norm(axis) > 0 else np.eye(3)
    phi = _angle(re @ _rx(gamma - np.pi) @ np.array([0, b, 0]), bv, av)  # 18
    r = re @ _ry(phi)  # 19
    return r, gamma - np.pi, av


def _random_rb(rng):
    return _ry(rng.uniform(-np.pi, np.pi)) @ _rx(rng.uniform(-1, 1)) @ _rz(rng.uniform(-1, 1))


def _random_case(rng, lo_frac=0.0, hi_frac=1.0, scale=None):
    """(R_b, s, h, a, b, alpha) with |c| = |a-b| + (0.95 (a+b) - |a-b|) u, u ~ U[lo_frac, hi_frac].

    With ``scale = ("above", k)`` |c| = k 0.95 (a+b) instead, with ``("below", k)`` |c| = k |a-b|.
    """
    a, b = rng.uniform(0.2, 0.4), rng.uniform(0.2, 0.4)
    rb = _random_rb(rng)
    s = rng.normal(size=3)
    d = rng.normal(size=3)
    d /= np.linalg.norm(d)
    lo, hi = abs(a - b), REACH_FRACTION * (a + b)
    r = lo + (hi - lo) * rng.uniform(lo_frac, hi_frac)
    if scale is not None:
        r = scale[1] * (hi if scale[0] == "above" else lo)
    return rb, s, s + rb @ (r * d), a, b, rng.uniform(-2 * np.pi, 2 * np.pi)


N_PAD = 4096  # every batch is padded to this size so that each jitted batch compiles once


def _stack(cases):
    return [np.stack([np.asarray(c[i], dtype=float) for c in cases]) for i in range(len(cases[0]))]


def _pad(arrays):
    n = len(arrays[0])
    assert n <= N_PAD
    return [np.concatenate([x, np.repeat(x[:1], N_PAD - n, axis=0)]) for x in arrays], n


@jax.jit
def _ik_fk_batch(rb, s, h, a, b, al):
    th = jax.vmap(arm_inverse_kinematics)(rb, s, h, a, b, al)
    elbow, hand = jax.vmap(arm_forward_kinematics)(s, rb, th, a, b)
    return th, elbow, hand


def ik_fk(cases):
    """Algorithm 2 then forward kinematics for a list of (R_b, s, h, a, b, alpha): (th, e, hand)."""
    arrays, n = _pad(_stack(cases))
    return tuple(np.asarray(x)[:n] for x in _ik_fk_batch(*arrays))


@jax.jit
def _from_elbow_batch(rb, s, e, h):
    th = jax.vmap(arm_inverse_kinematics_from_elbow)(rb, s, e, h)
    al = jax.vmap(arm_alpha_from_elbow)(rb, s, e, h)
    a, b = jnp.linalg.norm(e - s, axis=1), jnp.linalg.norm(h - e, axis=1)
    elbow, hand = jax.vmap(arm_forward_kinematics)(s, rb, th, a, b)
    return th, al, elbow, hand


def from_elbow(cases):
    """For a list of (R_b, s, elbow, h): (theta, alpha, FK elbow, FK hand)."""
    arrays, n = _pad(_stack(cases))
    return tuple(np.asarray(x)[:n] for x in _from_elbow_batch(*arrays))


ik = jax.jit(arm_inverse_kinematics)


# ----------------------------------------------------------------------------- tests


def test_matches_numpy_transcription_of_the_printed_steps():
    rng = np.random.default_rng(0)
    cases = [_random_case(rng) for _ in range(150)]
    # clamped from above and below, and the lead's sign(0) = +1 case
    cases += [_random_case(rng, scale=("above", rng.uniform(1.01, 2))) for _ in range(40)]
    cases += [_random_case(rng, scale=("below", rng.uniform(0.01, 0.99))) for _ in range(40)]
    cases += [(np.eye(3), np.zeros(3), np.array([0.3, 0.2, 0.0]), 0.3, 0.33, 0.7)]
    th, _, _ = ik_fk(cases)
    for i, case in enumerate(cases):
        r_ref, t4_ref, _ = alg2_numpy(*case)
        r = _rodrigues(th[i, :3])
        # at the lower clamp the triangle is degenerate and beta, gamma = arccos(1 - eps) ~
        # sqrt(2 eps) ~ 1e-8 are rounding noise in either implementation
        tol = 1e-7 if 190 <= i < 230 else 1e-12
        np.testing.assert_allclose(th[i, 3], t4_ref, atol=tol)
        np.testing.assert_allclose(r[:, 1], r_ref[:, 1], atol=tol)  # the upper-arm direction
        if t4_ref > -np.pi + 1e-3:
            # the turn about the upper arm (step 18) is undefined for a fully folded arm
            np.testing.assert_allclose(r, r_ref, atol=1e-11)
    assert np.all(np.linalg.norm(th[:, :3], axis=1) <= np.pi + 1e-12)


def test_fk_of_ik_reaches_every_reachable_hand():
    rng = np.random.default_rng(1)
    cases = [_random_case(rng) for _ in range(3000)]
    cases += [_random_case(rng, f, f) for f in (0.0, 1.0) for _ in range(100)]  # exact ends
    rb, s, h, a, b, al = _stack(cases)
    th, elbow, hand = ik_fk(cases)
    assert np.max(np.abs(hand - h)) < 1e-9
    assert np.max(np.abs(np.linalg.norm(elbow - s, axis=1) - a)) < 1e-9
    # the elbow circle: law of cosines for beta, centre at s + a cos(beta) c_hat
    c = h - s
    cn = np.linalg.norm(c, axis=1)
    c_hat = c / cn[:, None]
    cos_beta = (a**2 + cn**2 - b**2) / (2 * a * cn)
    along = np.sum((elbow - s) * c_hat, axis=1)
    off_axis = np.linalg.norm((elbow - s) - along[:, None] * c_hat, axis=1)
    assert np.max(np.abs(along - a * cos_beta)) < 1e-9
    assert np.max(np.abs(off_axis - a * np.sqrt(np.clip(1 - cos_beta**2, 0, 1)))) < 1e-7
    gamma = np.arccos(np.clip((a**2 + b**2 - cn**2) / (2 * a * b), -1, 1))
    degenerate = cn - np.abs(a - b) < 1e-6  # arccos(1 - eps) ~ 1e-8 rounding noise there
    err4 = np.abs(th[:, 3] - (gamma - np.pi))
    assert np.max(err4[~degenerate]) < 1e-11 and np.max(err4) < 1e-7
    assert np.all(th[:, 3] <= 0) and np.all(th[:, 3] >= -np.pi)


def test_alpha_turns_the_elbow_about_the_shoulder_hand_axis():
    rng = np.random.default_rng(2)
    alphas = np.linspace(-2 * np.pi, 2 * np.pi, 97)
    hands = [_random_case(rng, 0.05, 0.95)[:5] for _ in range(20)]
    _, elbow, hand = ik_fk([hc + (al,) for hc in hands for al in alphas])
    elbow, hand = elbow.reshape(20, 97, 3), hand.reshape(20, 97, 3)
    for (rb, s, h, a, b), e_k, h_k in zip(hands, elbow, hand):
        assert np.max(np.abs(h_k - h)) < 1e-9
        e0 = e_k[48] - s  # alpha = 0
        for al, e in zip(alphas, e_k):
            np.testing.assert_allclose(e - s, _rot(e0, h - s, al), atol=1e-9)


@pytest.mark.parametrize("scale", [("above", 1.001), ("above", 3.0), ("below", 0.5),
                                   ("below", 1e-3)])  # fmt: skip
def test_unreachable_hand_reaches_the_clamped_point(scale):
    rng = np.random.default_rng(3)
    cases = [_random_case(rng, scale=scale) for _ in range(200)]
    rb, s, h, a, b, al = _stack(cases)
    _, _, hand = ik_fk(cases)
    c = h - s
    c_hat = c / np.linalg.norm(c, axis=1, keepdims=True)
    target_len = REACH_FRACTION * (a + b) if scale[0] == "above" else np.abs(a - b)
    np.testing.assert_allclose(hand, s + target_len[:, None] * c_hat, atol=1e-9)


def test_hand_at_the_shoulder_goes_along_plus_y():
    rb = _random_rb(np.random.default_rng(4))
    s = np.array([0.1, -0.2, 2.0])
    _, _, hand = ik_fk([(rb, s, s, 0.3, 0.35, 0.4)])
    np.testing.assert_allclose(hand[0], s + rb @ np.array([0, 0.05, 0]), atol=1e-12)


def _zero_rotation_hand(a, b, t4):
    """Hand of the arm with zero shoulder rotation and elbow angle t4 (closed form)."""
    return np.array([0.0, a + b * np.cos(t4), b * np.sin(t4)])


def test_zero_rotation_case_and_exact_values():
    a, b, t4 = 0.33, 0.3, -1.2
    h = _zero_rotation_hand(a, b, t4)
    assert h[2] < 0  # the forearm bends anteriorly (-z)
    th, al, _, _ = from_elbow([(np.eye(3), np.zeros(3), np.array([0, a, 0]), h)])
    np.testing.assert_allclose(th[0], [0, 0, 0, t4], atol=1e-12)
    th = ik(np.eye(3), np.zeros(3), h, a, b, al[0])
    np.testing.assert_allclose(th, [0, 0, 0, t4], atol=1e-12)
    # fully folded along +y (c = (0, a - b, 0)): the turn about the upper arm is undefined, the
    # upper arm still points down (to the ~1e-8 rad rounding noise of arccos(1 - eps) of step 5)
    # and the hand is on the target
    h = np.array([0.0, 0.05, 0.0])
    th, _, hand = ik_fk([(np.eye(3), np.zeros(3), h, 0.35, 0.3, 0.0)])
    np.testing.assert_allclose(_rodrigues(th[0, :3])[:, 1], [0, 1, 0], atol=1e-7)
    np.testing.assert_allclose(th[0, 3], -np.pi, atol=1e-7)
    np.testing.assert_allclose(hand[0], h, atol=1e-12)


def _singular_cases():
    a, b = 0.33, 0.3
    hi = REACH_FRACTION * (a + b)
    d = np.array([0.36, 0.48, -0.8])
    # alpha that makes the shoulder rotation exactly zero for the bent arm hanging down
    zero_h = _zero_rotation_hand(a, b, -1.2)
    zero_alpha = float(from_elbow([(np.eye(3), np.zeros(3), np.array([0, a, 0]), zero_h)])[1][0])
    return {
        "generic": (np.array([0.1, 0.3, -0.2]), a, b, 0.3),
        "upper clamp exactly": (hi * d, a, b, 0.3),
        "beyond reach (straight)": (0.9 * d, a, b, 1.0),
        "lower clamp exactly a>b": ((a - b) * d, a, b, 0.2),
        "lower clamp exactly a<b": ((a - b) * d, b, a, 0.2),
        "zero rotation": (zero_h, a, b, zero_alpha),
        "folded along +y": (np.array([0, a - b, 0]), a, b, 0.0),
        "hanging, bent": (np.array([0, 0.4, 0]), a, b, 0.0),
        "hand straight up": (np.array([0, -0.4, 0]), a, b, 1.1),
        "frontal plane c_z = 0": (np.array([0.3, 0.2, 0.0]), a, b, -0.4),
        "on x axis": (np.array([0.4, 0.0, 0.0]), a, b, np.pi),
        "hand at shoulder": (np.zeros(3), a, b, 0.5),
        "hand at shoulder, a = b": (np.zeros(3), a, a, 0.5),
        "alpha = pi, hanging": (np.array([0, 0.4, 0]), a, b, np.pi),
    }


def _scalar_loss(euler, s, h, a, b, al):
    rb = euler_to_matrix(euler, "yxz")
    th = arm_inverse_kinematics(rb, s, h, a, b, al)
    e, hand = arm_forward_kinematics(s, rb, th, a, b)
    return jnp.sum(th) + jnp.sum(e) + jnp.sum(hand)


_loss = jax.jit(_scalar_loss)
_grad_all = jax.jit(jax.grad(_scalar_loss, argnums=tuple(range(6))))  # reverse mode
_jacfwd_h = jax.jit(jax.jacfwd(arm_inverse_kinematics, argnums=2))  # forward mode


SINGULAR_CASES = [
    "generic", "upper clamp exactly", "beyond reach (straight)", "lower clamp exactly a>b",
    "lower clamp exactly a<b", "zero rotation", "folded along +y", "hanging, bent",
    "hand straight up", "frontal plane c_z = 0", "on x axis", "hand at shoulder",
    "hand at shoulder, a = b", "alpha = pi, hanging",
]  # fmt: skip


def test_singular_case_list_is_complete():
    assert sorted(SINGULAR_CASES) == sorted(_singular_cases())


@pytest.mark.parametrize("name", SINGULAR_CASES)
def test_gradients_are_finite_at_singular_points(name):
    c, a, b, al = _singular_cases()[name]
    s = np.array([0.2, -0.1, 1.5])
    args = (np.zeros(3), s, s + np.asarray(c, float), float(a), float(b), float(al))
    grads = _grad_all(*args)
    for g in grads:
        assert np.all(np.isfinite(np.asarray(g))), (name, grads)
    jac = _jacfwd_h(np.eye(3), s, args[2], a, b, al)
    assert np.all(np.isfinite(np.asarray(jac)))
    th = ik(np.eye(3), s, args[2], a, b, al)
    assert np.all(np.isfinite(np.asarray(th)))


def test_gradients_match_finite_differences():
    rng = np.random.default_rng(5)
    for _ in range(4):
        rb, s, h, a, b, al = _random_case(rng, 0.1, 0.9)
        euler = rng.uniform(-0.5, 0.5, 3)
        # reverse mode, all inputs (base Euler angles, s, h, a, b, alpha), against central FD
        x0 = np.concatenate([euler, s, h, [a, b, al]])
        split = lambda x: (x[:3], x[3:6], x[6:9], x[9], x[10], x[11])  # noqa: E731
        g = np.concatenate([np.ravel(v) for v in _grad_all(*split(x0))])
        fd = finite_difference_jacobian(lambda x: np.asarray(_loss(*split(x))), x0, h=1e-6)
        np.testing.assert_allclose(g, fd[0], atol=1e-6)
        # forward mode: d theta / d h
        jf = np.asarray(_jacfwd_h(rb, s, h, a, b, al))
        fd = finite_difference_jacobian(lambda x: np.asarray(ik(rb, s, x, a, b, al)), h, h=1e-6)
        np.testing.assert_allclose(jf, fd, atol=1e-6)


def test_jit_vmap_over_alpha_and_particles_match_single_calls():
    rng = np.random.default_rng(6)
    cases = [_random_case(rng) for _ in range(8)]
    batch = _stack(cases)
    alphas = np.linspace(-3, 3, 7)
    grid = jax.jit(jax.vmap(jax.vmap(arm_inverse_kinematics, in_axes=(None,) * 5 + (0,)),
                            in_axes=(0,) * 5 + (None,)))(*batch[:5], alphas)  # fmt: skip
    assert grid.shape == (8, 7, 4)
    for p in range(8):
        for k in range(7):
            np.testing.assert_allclose(grid[p, k], ik(*cases[p][:5], alphas[k]), atol=1e-13)


# ----------------------------------------------------------------------------- alpha convention

PAPER_FRAME = np.diag([-1.0, 1.0, -1.0])  # x = subject's right, y down, z front: R_y(pi)


def test_alpha_here_equals_paper_frame_alpha_plus_pi():
    """The same physical elbow: Algorithm 2 in the frame turned by pi about y, at alpha - pi."""
    rng = np.random.default_rng(7)
    cases = [_random_case(rng, 0.02, 0.98) for _ in range(300)]
    _, elbow, _ = ik_fk(cases)
    for (rb, s, h, a, b, al), e in zip(cases, elbow):
        # the base rotation of the paper's body frame B' (v_B' = P v_B) is R_b P^T
        _, _, av_paper = alg2_numpy(rb @ PAPER_FRAME.T, s, h, a, b, al - np.pi)
        _, _, av_here = alg2_numpy(rb, s, h, a, b, al)
        np.testing.assert_allclose(PAPER_FRAME.T @ av_paper, av_here, atol=1e-12)
        np.testing.assert_allclose(e - s, rb @ av_here, atol=1e-12)


def _lateral_components(side, hands, alpha, a=0.3, b=0.33):
    """Component of each elbow offset n along the subject's lateral direction (orthogonal to c)."""
    _, elbow, _ = ik_fk([(np.eye(3), np.zeros(3), c, a, b, alpha) for c in hands])
    out = []
    for c, e in zip(hands, elbow):
        c_hat = c / np.linalg.norm(c)
        n = e - np.dot(e, c_hat) * c_hat
        lat = np.array([1.0 if side == "left" else -1.0, 0, 0])
        lat = lat - np.dot(lat, c_hat) * c_hat
        out.append(np.dot(n, lat / np.linalg.norm(lat)) / np.linalg.norm(n))
    return np.array(out)


def test_alpha_bounds_put_the_elbow_on_the_lateral_side():
    # hands hanging or in front of the body (c_z < 0 is anterior)
    rng = np.random.default_rng(8)
    hands = [np.array([0.0, 0.45, 0.0]), np.array([0.0, 0.0, -0.45]), np.array([0, 0.3, -0.3])]
    while len(hands) < 100:
        d = rng.normal(size=3)
        d /= np.linalg.norm(d)
        if d[2] < -0.3:  # clearly in front: near the frontal plane n0 flips (next test)
            hands.append(0.45 * d)
    for side in ("left", "right"):
        lo, hi = alpha_bounds(side)
        mirror = np.array([1.0 if side == "left" else -1.0, 1, 1])  # mirror for the right arm
        lat = _lateral_components(side, [c * mirror for c in hands], 0.5 * (lo + hi))
        # hanging, straight forward, forward-down: the middle of the range is lateral (the 0.2 rad
        # asymmetry of the bounds tilts it by 0.1 rad)
        assert np.all(lat[:3] > 0.99 * math.cos(0.1))
        # every hand in front of the body: on the lateral half of the circle
        assert np.all(lat > 0.4)
    # the printed (paper-frame) bounds used unshifted here would put the elbow medially
    mid_printed = 0.5 * sum(PAPER_ALPHA_BOUNDS_LEFT)
    assert np.all(_lateral_components("left", hands[:3], mid_printed) < -0.9)
    assert ALPHA_BOUNDS_LEFT == pytest.approx((-np.pi - 0.2, 0.0))
    assert ALPHA_BOUNDS_RIGHT == pytest.approx((0.0, np.pi + 0.2))
    assert PAPER_ALPHA_BOUNDS_RIGHT == pytest.approx((-np.pi, 0.2))
    with pytest.raises(ValueError, match="side"):
        alpha_bounds("up")


def test_reference_flips_across_the_frontal_plane_as_printed():
    """sign(c_z) of step 8: n0 turns by pi when c_z changes sign (documented property)."""
    a, b = 0.3, 0.33
    hands = [np.array([cx, 0.2, cz]) for cx in (0.3, -0.3) for cz in (1e-9, -1e-9)]
    _, elbow, _ = ik_fk([(np.eye(3), np.zeros(3), c, a, b, 0.0) for c in hands])
    for k in (0, 2):
        c_hat = hands[k] / np.linalg.norm(hands[k])
        n = [e - np.dot(e, c_hat) * c_hat for e in elbow[k : k + 2]]
        np.testing.assert_allclose(n[0], -n[1], atol=1e-8)


# ----------------------------------------------------------------------------- known elbow


def _unit(v):
    return v / np.linalg.norm(v)


def _random_points(rng):
    s = rng.normal(size=3)
    e = s + rng.uniform(0.2, 0.4) * _unit(rng.normal(size=3))
    h = e + rng.uniform(0.2, 0.4) * _unit(rng.normal(size=3))
    return _random_rb(rng), s, e, h


def test_inverse_from_elbow_reproduces_elbow_and_hand():
    rng = np.random.default_rng(9)
    cases = [_random_points(rng) for _ in range(2000)]
    # straight and fully folded arms
    s0 = np.zeros(3)
    cases.append((np.eye(3), s0, np.array([0, 0.3, 0]), np.array([0, 0.63, 0])))
    cases.append((np.eye(3), s0, np.array([0.3, 0, 0]), np.array([0.05, 0, 0])))
    _, _, elbow, hand = from_elbow(cases)
    _, _, e, h = _stack(cases)
    assert np.max(np.abs(elbow - e)) < 1e-9
    assert np.max(np.abs(hand - h)) < 1e-9


def test_alpha_from_elbow_inverts_the_elbow_circle():
    rng = np.random.default_rng(10)
    cases = [_random_case(rng, 0.02, 0.98) for _ in range(300)]
    th, elbow, hand = ik_fk(cases)
    th2, al2, _, _ = from_elbow([(c[0], c[1], e, h) for c, e, h in zip(cases, elbow, hand)])
    for case, t, t2, a2 in zip(cases, th, th2, al2):
        assert abs(math.remainder(a2 - case[5], 2 * math.pi)) < 1e-7
        np.testing.assert_allclose(_rodrigues(t2[:3]), _rodrigues(t[:3]), atol=1e-9)
        np.testing.assert_allclose(t2[3], t[3], atol=1e-9)


_grad_from_elbow = jax.jit(jax.grad(
    lambda e, h: jnp.sum(arm_inverse_kinematics_from_elbow(jnp.eye(3), jnp.zeros(3), e, h))
    + arm_alpha_from_elbow(jnp.eye(3), jnp.zeros(3), e, h), argnums=(0, 1)))  # fmt: skip


def test_inverse_from_elbow_gradients_finite():
    for e, h in [((0, 0.3, 0), (0, 0.63, 0)), ((0.1, 0.2, -0.1), (0.3, 0.4, 0.1)),
                 ((0, 0.3, 0), (0, 0.0, 0.1)), ((0.3, 0, 0), (0.05, 0, 0))]:  # fmt: skip
        g = _grad_from_elbow(np.array(e, float), np.array(h, float))
        assert all(np.all(np.isfinite(np.asarray(x))) for x in g)


# ----------------------------------------------------------------------------- bad input


def test_bad_shapes_name_the_argument():
    with pytest.raises(ValueError, match="R_b must have shape"):
        arm_inverse_kinematics(np.eye(4), np.zeros(3), np.ones(3), 0.3, 0.3, 0.0)
    with pytest.raises(ValueError, match="h must have shape"):
        arm_inverse_kinematics(np.eye(3), np.zeros(3), np.ones(2), 0.3, 0.3, 0.0)
    with pytest.raises(ValueError, match="alpha must have shape"):
        arm_inverse_kinematics(np.eye(3), np.zeros(3), np.ones(3), 0.3, 0.3, np.zeros(2))
    with pytest.raises(ValueError, match="elbow must have shape"):
        arm_inverse_kinematics_from_elbow(np.eye(3), np.zeros(3), np.ones(4), np.ones(3))
    with pytest.raises(ValueError, match="elbow must have shape"):
        arm_alpha_from_elbow(np.eye(3), np.zeros(3), np.ones(2), np.ones(3))


def test_non_positive_lengths_raise():
    with pytest.raises(Exception, match="a and b must be > 0"):
        arm_inverse_kinematics(np.eye(3), np.zeros(3), np.ones(3), -0.3, 0.3, 0.0)
    with pytest.raises(Exception, match="a and b must be > 0"):
        jax.block_until_ready(ik(np.eye(3), np.zeros(3), np.ones(3), 0.3, 0.0, 0.0))
    with pytest.raises(Exception, match="elbow coincides with the shoulder"):
        jax.block_until_ready(from_elbow([(np.eye(3), np.zeros(3), np.zeros(3), np.ones(3))])[0])


def test_body_dimensions_refuse_non_positive_arm_lengths():
    """Algorithm 2 needs a, b > 0: checked once when the dimensions are built (the tracker then
    runs it unchecked, without a host callback)."""
    from kinematics import HumanBodyDimensions

    with pytest.raises(ValueError, match="upper_arm_length"):
        HumanBodyDimensions.from_height(1.75, upper_arm_length=0.0)
    with pytest.raises(ValueError, match="forearm_length"):
        HumanBodyDimensions.from_height(1.75, forearm_length=-0.5)
