"""The human upper-body model: dimensions, forward kinematics against NumPy, offset clamping, and
the occluding contours of truncated cones and spheres against closed-form tangency and a
brute-force OpenCV projection of the densely sampled surfaces."""

import cv2
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from kinematics._human_model import (
    BASE_EULER_ORDER,
    POINT_NAMES,
    HumanBodyDimensions,
    UpperBodyPose,
    arm_contour_points,
    arm_forward_kinematics,
    base_rotation,
    clamp_shoulder_offsets,
    shoulder_positions,
    sphere_contour,
    truncated_cone_contour,
    upper_body_points,
)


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


def _arm_fk_numpy(s, rb, th, a, b):
    r = rb @ _rodrigues(th[:3])
    e = s + r @ np.array([0, a, 0])
    return e, e + r @ _rx(th[3]) @ np.array([0, b, 0])


# ----------------------------------------------------------------------------- dimensions


def test_dimensions_scale_with_height_by_winter_fractions():
    H = 1.8
    d = HumanBodyDimensions.from_height(H)
    np.testing.assert_allclose(d.a, 0.186 * H)
    np.testing.assert_allclose(d.forearm_length, 0.146 * H)
    np.testing.assert_allclose(d.hand_centre_offset, 0.054 * H)
    np.testing.assert_allclose(d.b, (0.146 + 0.054) * H)
    # shoulders: half the biacromial width to each side (x = subject's left), at acromion height
    # 0.818 H, i.e. 0.117 H below the head centre (vertex - 0.130 H / 2); y is down
    np.testing.assert_allclose(d.left_shoulder, [0.1295 * H, 0.117 * H, 0.0], atol=1e-12)
    np.testing.assert_allclose(d.right_shoulder, [-0.1295 * H, 0.117 * H, 0.0], atol=1e-12)
    # the offset cuboid contains zero, is a few cm each way, and is mirrored in x
    cuboids = ((d.left_offset_min, d.left_offset_max), (d.right_offset_min, d.right_offset_max))
    for lo, hi in cuboids:
        assert np.all(np.asarray(lo) < 0) and np.all(np.asarray(hi) > 0)
        assert np.all(np.asarray(hi) - np.asarray(lo) < 0.15)
    np.testing.assert_allclose(d.right_offset_min[0], -d.left_offset_max[0])
    # radii taper from shoulder to wrist
    assert d.shoulder_radius > d.elbow_radius > d.wrist_radius > 0
    np.testing.assert_allclose(HumanBodyDimensions.from_height(0.9).a, 0.5 * d.a)


def test_dimensions_overrides_and_errors():
    d = HumanBodyDimensions.from_height(1.7, upper_arm_length=0.31, left_shoulder=[0.2, 0.2, 0.01])
    np.testing.assert_allclose(d.a, 0.31)
    np.testing.assert_allclose(d.left_shoulder, [0.2, 0.2, 0.01])
    with pytest.raises(ValueError, match="unknown field.*upper_arm"):
        HumanBodyDimensions.from_height(1.7, upper_arm=0.3)
    with pytest.raises(ValueError, match="height must be a positive"):
        HumanBodyDimensions.from_height(-1.0)
    with pytest.raises(ValueError, match="left_shoulder must have shape"):
        HumanBodyDimensions.from_height(1.7, left_shoulder=[0.1, 0.2])
    # vmappable over subjects
    dims = jax.vmap(HumanBodyDimensions.from_height)(jnp.array([1.6, 1.8]))
    np.testing.assert_allclose(dims.b, [0.2 * 1.6, 0.2 * 1.8])


# ----------------------------------------------------------------------------- kinematics


def test_arm_forward_kinematics_matches_numpy_and_the_conventions():
    rng = np.random.default_rng(0)
    fk = jax.jit(jax.vmap(arm_forward_kinematics))
    n = 500
    s = rng.normal(size=(n, 3))
    rb = np.stack([_ry(x) @ _rx(y) @ _rz(z) for x, y, z in rng.uniform(-2, 2, (n, 3))])
    th = np.concatenate([rng.normal(size=(n, 3)), -rng.uniform(0, np.pi, (n, 1))], axis=1)
    a, b = rng.uniform(0.2, 0.4, n), rng.uniform(0.2, 0.4, n)
    e, h = (np.asarray(x) for x in fk(s, rb, th, a, b))
    for i in range(n):
        e_ref, h_ref = _arm_fk_numpy(s[i], rb[i], th[i], a[i], b[i])
        np.testing.assert_allclose(e[i], e_ref, atol=1e-13)
        np.testing.assert_allclose(h[i], h_ref, atol=1e-13)
    # conventions: hanging along +y at zero rotation; theta4 < 0 bends the forearm to -z (front)
    e, h = arm_forward_kinematics(np.zeros(3), np.eye(3), np.zeros(4), 0.3, 0.25)
    np.testing.assert_allclose(e, [0, 0.3, 0], atol=1e-15)
    np.testing.assert_allclose(h, [0, 0.55, 0], atol=1e-15)
    bent = np.array([0, 0, 0, -np.pi / 2])
    _, h = arm_forward_kinematics(np.zeros(3), np.eye(3), bent, 0.3, 0.25)
    np.testing.assert_allclose(h, [0, 0.3, -0.25], atol=1e-15)
    with pytest.raises(ValueError, match="theta must have shape"):
        arm_forward_kinematics(np.zeros(3), np.eye(3), np.zeros(3), 0.3, 0.25)


def _random_pose(rng):
    return UpperBodyPose(
        head=rng.normal(size=3), base_euler=rng.uniform(-1, 1, 3),
        left_arm=np.concatenate([rng.normal(size=3), [-rng.uniform(0, 3)]]),
        right_arm=np.concatenate([rng.normal(size=3), [-rng.uniform(0, 3)]]),
        left_shoulder_offset=rng.uniform(-0.1, 0.1, 3),
        right_shoulder_offset=rng.uniform(-0.1, 0.1, 3),
    )  # fmt: skip


def test_upper_body_points_match_numpy_reference_under_jit_and_vmap():
    rng = np.random.default_rng(1)
    dims = HumanBodyDimensions.from_height(1.75)
    poses = [_random_pose(rng) for _ in range(50)]
    stacked = jax.tree_util.tree_map(lambda *x: jnp.stack(x), *poses)
    pts = np.asarray(jax.jit(jax.vmap(upper_body_points, in_axes=(None, 0)))(dims, stacked))
    assert pts.shape == (50, 7, 3) and len(POINT_NAMES) == 7
    assert BASE_EULER_ORDER == "yxz"
    for p, got in zip(poses, pts):
        rb = _ry(p.base_euler[0]) @ _rx(p.base_euler[1]) @ _rz(p.base_euler[2])
        ls = p.head + rb @ (np.asarray(dims.left_shoulder) + p.left_shoulder_offset)
        rs = p.head + rb @ (np.asarray(dims.right_shoulder) + p.right_shoulder_offset)
        le, lh = _arm_fk_numpy(ls, rb, p.left_arm, float(dims.a), float(dims.b))
        re, rh = _arm_fk_numpy(rs, rb, p.right_arm, float(dims.a), float(dims.b))
        np.testing.assert_allclose(got, np.stack([p.head, ls, le, lh, rs, re, rh]), atol=1e-13)
    np.testing.assert_allclose(base_rotation(poses[0].base_euler),
                               _ry(poses[0].base_euler[0]) @ _rx(poses[0].base_euler[1])
                               @ _rz(poses[0].base_euler[2]), atol=1e-15)  # fmt: skip
    # un-jitted single call, and the zero pose: arms hang from the default shoulders
    np.testing.assert_allclose(upper_body_points(dims, poses[3]), pts[3], atol=1e-13)
    z = np.asarray(upper_body_points(dims, UpperBodyPose.zeros(head=(0.0, 0.0, 2.0))))
    np.testing.assert_allclose(z[1], np.array([0, 0, 2.0]) + np.asarray(dims.left_shoulder))
    np.testing.assert_allclose(z[3] - z[1], [0, float(dims.a + dims.b), 0], atol=1e-15)
    assert z[1, 0] > 0 > z[4, 0]  # left shoulder at +x (image right)
    ls, rs = shoulder_positions(dims, poses[0])
    np.testing.assert_allclose(np.stack([ls, rs]), pts[0, [1, 4]], atol=1e-13)
    # finite gradients at the zero pose and at shoulder rotations of exactly pi
    total = lambda v: jnp.sum(upper_body_points(dims, UpperBodyPose.from_vector(v)))  # noqa: E731
    grad = jax.jit(jax.grad(total))
    v_pi = np.zeros(20)
    v_pi[6:9], v_pi[10:13] = [np.pi, 0, 0], [0, 0, np.pi]
    for v in (np.zeros(20), v_pi):
        assert np.all(np.isfinite(np.asarray(grad(v))))


def test_pose_vector_round_trip_and_shape_errors():
    p = _random_pose(np.random.default_rng(2))
    v = p.to_vector()
    assert v.shape == (20,)
    q = UpperBodyPose.from_vector(v)
    for x, y in zip(jax.tree_util.tree_leaves(p), jax.tree_util.tree_leaves(q)):
        np.testing.assert_array_equal(x, y)
    batch = jax.vmap(UpperBodyPose.from_vector)(jnp.stack([v, 2 * v]))
    np.testing.assert_allclose(batch.left_arm[1], 2 * np.asarray(p.left_arm))
    with pytest.raises(ValueError, match="last axis of 20"):
        UpperBodyPose.from_vector(np.zeros(19))
    with pytest.raises(ValueError, match="left_arm must have a last axis of 4"):
        UpperBodyPose(np.zeros(3), np.zeros(3), np.zeros(3), np.zeros(4), np.zeros(3), np.zeros(3))


def test_clamp_shoulder_offsets_to_the_cuboid():
    dims = HumanBodyDimensions.from_height(1.75)
    rng = np.random.default_rng(3)
    poses = [_random_pose(rng) for _ in range(30)]
    stacked = jax.tree_util.tree_map(lambda *x: jnp.stack(x), *poses)
    out = jax.jit(jax.vmap(clamp_shoulder_offsets, in_axes=(None, 0)))(dims, stacked)
    lo, hi = np.asarray(dims.left_offset_min), np.asarray(dims.left_offset_max)
    rlo, rhi = np.asarray(dims.right_offset_min), np.asarray(dims.right_offset_max)
    for i, p in enumerate(poses):
        np.testing.assert_allclose(out.left_shoulder_offset[i],
                                   np.clip(p.left_shoulder_offset, lo, hi))  # fmt: skip
        np.testing.assert_allclose(out.right_shoulder_offset[i],
                                   np.clip(p.right_shoulder_offset, rlo, rhi))  # fmt: skip
        np.testing.assert_array_equal(out.left_arm[i], p.left_arm)
    inside = eqx_tree_replace(poses[0], 0.5 * (lo + hi), 0.5 * (rlo + rhi))
    np.testing.assert_array_equal(clamp_shoulder_offsets(dims, inside).left_shoulder_offset,
                                  inside.left_shoulder_offset)  # fmt: skip


def eqx_tree_replace(pose, left, right):
    import equinox as eqx

    return eqx.tree_at(lambda p: (p.left_shoulder_offset, p.right_shoulder_offset), pose,
                       (jnp.asarray(left), jnp.asarray(right)))  # fmt: skip


# ----------------------------------------------------------------------------- contours

K_CAM = np.array([[600.0, 0, 320], [0, 600, 240], [0, 0, 1]])


def _look_at(o, target):
    """(rvec, tvec) of a camera at o looking at target (world -> camera)."""
    z = (target - o) / np.linalg.norm(target - o)
    x = np.cross([0.0, 1.0, 0.3], z)
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    r = np.stack([x, y, z])
    return cv2.Rodrigues(r)[0], -r @ o


def _project(pts, o, target):
    rvec, tvec = _look_at(o, target)
    pts = np.asarray(pts, np.float64).reshape(-1, 1, 3)
    uv, _ = cv2.projectPoints(pts, rvec, tvec, K_CAM, None)
    return uv.reshape(-1, 2)


def _frustum_samples(p0, p1, r0, r1, n_phi=1440, n_t=60, n_r=25):
    """Dense samples of the solid truncated cone: lateral surface and both end disks."""
    u = (p1 - p0) / np.linalg.norm(p1 - p0)
    e1 = np.cross(u, [0.3, 0.5, 0.7])
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(u, e1)
    phi = np.linspace(0, 2 * np.pi, n_phi, endpoint=False) + 1e-3  # no sample on the contour
    d = np.cos(phi)[:, None] * e1 + np.sin(phi)[:, None] * e2
    t = np.linspace(0, 1, n_t)
    lat = p0 + t[:, None, None] * (p1 - p0) + (r0 + (r1 - r0) * t)[:, None, None] * d[None]
    rr = np.linspace(0, 1, n_r)[:, None, None]
    caps = [p + rr * r * d[None] for p, r in ((p0, r0), (p1, r1))]
    return np.concatenate([lat.reshape(-1, 3)] + [c.reshape(-1, 3) for c in caps])


def _hull_distance(samples_uv, query_uv):
    hull = cv2.convexHull(samples_uv.astype(np.float32))
    return np.array([cv2.pointPolygonTest(hull, (float(x), float(y)), True) for x, y in query_uv])


def _implicit_cone(x, p0, p1, r0, r1):
    """F = distance from the axis - radius at that axial position (zero on the lateral surface)."""
    u = (p1 - p0) / jnp.linalg.norm(p1 - p0)
    t = jnp.dot(x - p0, u)
    radial = jnp.linalg.norm(x - p0 - t * u)
    return radial - (r0 + (r1 - r0) * t / jnp.linalg.norm(p1 - p0))


CONES = [
    # p0, p1, r0, r1, camera centre, target of the optical axis
    (np.array([0.1, 0.0, 0.8]), np.array([0.15, 0.3, 0.7]), 0.06, 0.02, np.zeros(3)),
    (np.array([-0.2, 0.1, 1.5]), np.array([0.1, 0.15, 1.2]), 0.03, 0.05, np.zeros(3)),
    (np.array([0.0, -0.1, 0.6]), np.array([0.0, 0.2, 0.9]), 0.05, 0.05, np.array([0.05, 0, 0])),
    (np.array([0.3, 0.3, 2.5]), np.array([0.32, 0.6, 2.4]), 0.055, 0.04, np.zeros(3)),
    # strongly tapered, close and seen obliquely (a hand reaching towards the camera)
    (np.array([0.0, 0.0, 0.4]), np.array([0.0, 0.106, 0.506]), 0.08, 0.01, np.zeros(3)),
]


@pytest.mark.parametrize("k", range(len(CONES)))
def test_cone_contour_lies_on_the_boundary_of_the_projected_surface(k):
    p0, p1, r0, r1, o = CONES[k]
    pts, valid = jax.jit(truncated_cone_contour, static_argnums=5)(p0, p1, r0, r1, o, 12)
    pts = np.asarray(pts)
    assert bool(valid) and pts.shape == (2, 12, 3)
    target = 0.5 * (p0 + p1)
    samples = _project(_frustum_samples(p0, p1, r0, r1), o, target)
    dist = _hull_distance(samples, _project(pts.reshape(-1, 3), o, target))
    assert np.max(np.abs(dist)) < 0.005  # pixels: on the silhouette
    # closed-form tangency: on the surface and the viewing ray orthogonal to the surface normal
    grad_f = jax.vmap(jax.grad(_implicit_cone), in_axes=(0, None, None, None, None))
    for line in pts:
        f = jax.vmap(_implicit_cone, in_axes=(0, None, None, None, None))(line, p0, p1, r0, r1)
        np.testing.assert_allclose(f, 0, atol=1e-13)
        nrm = np.asarray(grad_f(line, p0, p1, r0, r1))
        ray = (line - o) / np.linalg.norm(line - o, axis=1, keepdims=True)
        cos = np.sum(nrm * ray, 1) / np.linalg.norm(nrm, axis=1)
        np.testing.assert_allclose(cos, 0, atol=1e-12)
    # the naive "+- r n" lines (n orthogonal to the axis and the ray to the segment middle) are
    # far off the silhouette for the near, strongly tapered, oblique cone (24.5 px; for the
    # arm-like cones above they are 0.001-0.25 px off, the exact lines 0.0002 px)
    if k == 4:
        u = (p1 - p0) / np.linalg.norm(p1 - p0)
        nn = np.cross(u, target - o)
        nn /= np.linalg.norm(nn)
        t = (np.arange(12) + 0.5) / 12
        naive = p0 + t[:, None] * (p1 - p0) + (r0 + (r1 - r0) * t)[:, None] * nn
        assert np.max(np.abs(_hull_distance(samples, _project(naive, o, target)))) > 1.0


def test_cylinder_contour_closed_form_and_validity():
    # cylinder along y at distance D in front of the camera: tangent points at cos(delta) = -r/D
    r, D = 0.05, 0.8
    pts, valid = truncated_cone_contour(np.array([0, 0, D]), np.array([0, 0.4, D]), r, r,
                                        np.zeros(3), 4)  # fmt: skip
    assert bool(valid)
    z = D - r * r / D  # (r cos(delta), towards the camera)
    x = r * np.sqrt(1 - (r / D) ** 2)
    np.testing.assert_allclose(np.abs(np.asarray(pts)[:, :, 0]), x, atol=1e-15)
    np.testing.assert_allclose(np.asarray(pts)[:, :, 2], z, atol=1e-15)
    np.testing.assert_allclose(np.asarray(pts)[0, :, 1], (np.arange(4) + 0.5) * 0.1, atol=1e-15)
    assert np.sign(pts[0, 0, 0]) != np.sign(pts[1, 0, 0])
    # looking along the axis (camera on it) or from inside the cone: no contour generator
    _, valid = truncated_cone_contour(np.array([0, 0, 1.0]), np.array([0, 0, 1.3]), 0.05, 0.03,
                                      np.zeros(3), 4)  # fmt: skip
    assert not bool(valid)
    _, valid = truncated_cone_contour(np.array([0, 0, 1.0]), np.array([0, 0, 1.3]), 0.05, 0.03,
                                      np.array([0.01, 0.0, 0.0]), 4)  # fmt: skip
    assert not bool(valid)
    with pytest.raises(ValueError, match="positive int"):
        truncated_cone_contour(np.zeros(3), np.ones(3), 0.1, 0.1, np.zeros(3), 0)
    with pytest.raises(ValueError, match="p1 must have shape"):
        truncated_cone_contour(np.zeros(3), np.ones(2), 0.1, 0.1, np.zeros(3), 3)


def test_cone_contour_vmaps_over_particles_and_has_finite_gradients():
    rng = np.random.default_rng(4)
    n = 64
    p0 = rng.normal(size=(n, 3)) * 0.2 + np.array([0, 0, 1.5])
    p1 = p0 + rng.normal(size=(n, 3)) * 0.2
    r0, r1 = rng.uniform(0.02, 0.06, n), rng.uniform(0.02, 0.06, n)
    batched = jax.vmap(truncated_cone_contour, in_axes=(0, 0, 0, 0, None, None))
    f = jax.jit(batched, static_argnums=5)
    pts, valid = f(p0, p1, r0, r1, np.zeros(3), 8)
    assert pts.shape == (n, 2, 8, 3) and valid.shape == (n,)
    for i in (0, 17, 63):
        single, ok = truncated_cone_contour(p0[i], p1[i], r0[i], r1[i], np.zeros(3), 8)
        np.testing.assert_allclose(pts[i], single, atol=1e-14)
        assert bool(ok) == bool(valid[i])

    def loss(p0, p1, o):
        return jnp.sum(truncated_cone_contour(p0, p1, 0.05, 0.03, o, 5)[0])

    g = jax.jit(jax.grad(loss, argnums=(0, 1, 2)))
    degenerate = [
        (np.array([0, 0, 1.0]), np.array([0, 0, 1.3]), np.zeros(3)),  # camera on the axis
        (np.array([0, 0, 1.0]), np.array([0, 0, 1.0]), np.zeros(3)),  # zero length
        (np.array([0.1, 0, 1.0]), np.array([0, 0.3, 1.2]), np.zeros(3)),  # regular
    ]
    for args in degenerate:
        assert all(np.all(np.isfinite(np.asarray(x))) for x in g(*args))


def test_sphere_contour_tangency_and_projected_boundary():
    c, r, o = np.array([0.1, -0.05, 0.7]), 0.08, np.zeros(3)
    pts, valid = jax.jit(sphere_contour, static_argnums=3)(c, r, o, 64)
    pts = np.asarray(pts)
    assert bool(valid) and pts.shape == (64, 3)
    np.testing.assert_allclose(np.linalg.norm(pts - c, axis=1), r, atol=1e-14)
    np.testing.assert_allclose(np.sum((pts - o) * (pts - c), axis=1), 0, atol=1e-14)
    rng = np.random.default_rng(5)
    dirs = rng.normal(size=(200000, 3))
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    samples = _project(c + r * dirs, o, c)
    dist = _hull_distance(samples, _project(pts, o, c))
    assert np.max(np.abs(dist)) < 0.05
    _, valid = sphere_contour(c, r, c + 0.01, 8)
    assert not bool(valid)
    g = jax.grad(lambda c, o: jnp.sum(sphere_contour(c, 0.05, o, 6)[0]), argnums=(0, 1))
    for cc, oo in ((c, o), (np.zeros(3), np.zeros(3)), (np.array([0, 1.0, 0]), np.zeros(3))):
        assert all(np.all(np.isfinite(np.asarray(x))) for x in g(cc, oo))


def test_arm_contour_points_combine_both_segments():
    dims = HumanBodyDimensions.from_height(1.75)
    rng = np.random.default_rng(6)
    poses = [_random_pose(rng) for _ in range(16)]
    stacked = jax.tree_util.tree_map(lambda *x: jnp.stack(x), *poses)

    def per_particle(pose):
        p = upper_body_points(dims, pose)
        cam = jnp.array([0.0, 0.0, -2.5])
        return arm_contour_points(dims, p[1], p[2], p[3], cam, 10)

    pts, valid = jax.jit(jax.vmap(per_particle))(stacked)
    assert pts.shape == (16, 4, 10, 3) and valid.shape == (16, 4)
    cam = np.array([0.0, 0.0, -2.5])
    for i in (0, 9):
        p = np.asarray(upper_body_points(dims, poses[i]))
        s, e, h = p[1], p[2], p[3]
        wrist = e + float(dims.forearm_length) * (h - e) / np.linalg.norm(h - e)
        up, _ = truncated_cone_contour(s, e, dims.shoulder_radius, dims.elbow_radius, cam, 10)
        lo, _ = truncated_cone_contour(e, wrist, dims.elbow_radius, dims.wrist_radius, cam, 10)
        np.testing.assert_allclose(pts[i], np.concatenate([up, lo]), atol=1e-12)
