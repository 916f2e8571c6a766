"""Ray casting of the generator's primitives against ray marching of their inside tests."""

import cv2
import numpy as np
import pytest

from jaxmocap.cameras import armar_head_rig
from jaxmocap.scene import PART, SceneConfig, make_scene, pixel_rays, quadric_hit, round_cone_hit
from jaxmocap.scene._raster import first_hits, make_view, sphere_box


# ----------------------------------------------------------------------------- references


def _ternary_min(fun, n_points, iters=48):
    """argmin over lambda in [0, 1] of a convex function, per point (vectorised)."""
    lo, hi = np.zeros(n_points), np.ones(n_points)
    for _ in range(iters):
        m1, m2 = lo + (hi - lo) / 3, hi - (hi - lo) / 3
        left = fun(m1) < fun(m2)
        hi = np.where(left, m2, hi)
        lo = np.where(left, lo, m1)
    return 0.5 * (lo + hi)


def round_cone_sdf(p, a, b, ra, rb):
    """min over the interpolated spheres of |P - c(lam)| - r(lam): <= 0 inside the convex hull of
    the spheres (a, ra), (b, rb); also the minimising centre (for the normal)."""
    p = np.atleast_2d(p)

    def f(lam):
        c = a + lam[:, None] * (b - a)
        return np.linalg.norm(p - c, axis=-1) - (ra + lam * (rb - ra))

    lam = _ternary_min(f, p.shape[0])
    return f(lam), a + lam[:, None] * (b - a)


def sphere_trace(dirs, sdf, t0, t1, eps=1e-8, steps=400):
    """First t along rays d (n, 3) where an exact distance function reaches 0; inf where none."""
    t = np.full(dirs.shape[0], float(t0))
    norm = np.linalg.norm(dirs, axis=-1)  # t is depth, the rays are not unit vectors
    for _ in range(steps):
        d = sdf(dirs * t[:, None])
        t = np.where(t < t1, t + np.maximum(d, 0.0) / norm, t)
        if np.all((d < eps) | (t >= t1)):
            break
    return np.where(t < t1, t, np.inf)


def march(dirs, inside, t0, t1, step=2e-3):
    """First t in [t0, t1] with inside(t d) along unit-free rays d (n, 3), by marching + bisection;
    inf where none."""
    n = dirs.shape[0]
    ts = np.arange(t0, t1, step)
    hit = np.full(n, np.inf)
    prev = np.full(n, t0)
    found = np.zeros(n, bool)
    for t in ts:
        now = inside(dirs * t) & ~found
        lo, hi = prev[now], np.full(now.sum(), t)
        for _ in range(40):
            mid = 0.5 * (lo + hi)
            ins = inside(dirs[now] * mid[:, None])
            hi = np.where(ins, mid, hi)
            lo = np.where(ins, lo, mid)
        hit[now] = hi
        found |= now
        prev = np.where(found, prev, t)
    return hit


def _rays(rng, centre, spread, n):
    """Ray grid through pixels around the projection of a point (normalised coordinates)."""
    x = centre[0] / centre[2] + rng.uniform(-spread, spread, n)
    y = centre[1] / centre[2] + rng.uniform(-spread, spread, n)
    return x, y


# ----------------------------------------------------------------------------- kernels


@pytest.mark.parametrize(
    "case",
    [
        (np.array([0.05, -0.1, 2.0]), np.array([0.25, 0.15, 1.8]), 0.06, 0.035),  # tapered, oblique
        (np.array([-0.1, 0.0, 2.2]), np.array([-0.1, 0.3, 2.2]), 0.04, 0.04),  # cylinder-like
        (np.array([0.0, 0.0, 1.9]), np.array([0.02, 0.01, 2.25]), 0.05, 0.03),  # along the view
        (np.array([0.1, 0.1, 2.0]), np.array([0.1, 0.16, 2.05]), 0.03, 0.07),  # short, flaring
    ],
)
def test_round_cone_first_hit_matches_ray_marching(case):
    a, b, ra, rb = case
    rng = np.random.default_rng(0)
    mid = 0.5 * (a + b)
    proj = [p[:2] / p[2] for p in (a, b, mid)]
    spread = 1.2 * (
        max(np.abs(proj[0] - proj[2]).max(), np.abs(proj[1] - proj[2]).max())
        + max(ra / a[2], rb / b[2])
    )
    x, y = _rays(rng, mid, spread, 24)
    g = pixel_rays(x, y)
    light = np.array([0.3, -0.5, -0.8]) / np.linalg.norm([0.3, -0.5, -0.8])
    with np.errstate(invalid="ignore", divide="ignore"):
        t, nl = round_cone_hit(g, a, b, ra, rb, light)
    d = (
        np.stack(np.broadcast_arrays(g.x, g.y, np.ones_like(g.dd)), -1)
        .reshape(-1, 3)
        .astype(np.float64)
    )
    # the sdf is the exact distance to the hull outside it (the hull is the union of the
    # interpolated spheres), so sphere tracing finds the first hit
    ref = sphere_trace(d, lambda p: round_cone_sdf(p, a, b, ra, rb)[0], 1.0, 3.0)
    t = t.reshape(-1).astype(np.float64)
    both = np.isfinite(ref) & np.isfinite(t)
    # hit/miss agree except on grazing rays (sphere tracing stalls on a tangent ray)
    disagree = np.isfinite(ref) != np.isfinite(t)
    assert disagree.sum() <= 0.01 * t.size
    assert both.sum() > 0.08 * t.size
    # float32 kernels: 0.02 mm typically, up to 0.2 mm on rays that graze the surface
    err = np.abs(t[both] - ref[both])
    assert np.mean(err < 2e-5) > 0.9 and err.max() < 2e-4
    # normals: the gradient of the sdf at the hit is (P - c*) / |P - c*|
    p = d[both] * t[both, None]
    _, c = round_cone_sdf(p, a, b, ra, rb)
    n_ref = (p - c) / np.linalg.norm(p - c, axis=-1, keepdims=True)
    # (within one of the 128 shade levels, float32 near the sphere/cone seams)
    np.testing.assert_allclose(nl.reshape(-1)[both], n_ref @ light, atol=7e-3)


@pytest.mark.parametrize("length", [0.0, 0.45])
def test_quadric_first_hit_matches_ray_marching(length):
    rng = np.random.default_rng(1)
    q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    axes = q * np.sign(np.linalg.det(q))
    if length > 0:  # a torso-like cylinder: axis mostly along the image's vertical, tilted
        e3 = np.array([0.3, -0.9, 0.3]) / np.linalg.norm([0.3, -0.9, 0.3])
        e1 = np.cross(e3, [0.0, 0.0, 1.0])
        e1 /= np.linalg.norm(e1)
        axes = np.stack([e1, np.cross(e3, e1), e3], axis=1)
    semi = np.array([0.09, 0.06, 0.12])
    c = np.array([0.05, -0.05, 2.1])
    mid = c + 0.5 * length * axes[:, 2]
    x, y = _rays(rng, mid, 1.2 * (semi.max() + 0.5 * length) / mid[2], 24)
    g = pixel_rays(x, y)
    light = np.array([0.0, -0.6, -0.8])
    with np.errstate(invalid="ignore", divide="ignore"):
        t, nl, _ = quadric_hit(g, c, axes, semi, length, light)

    def inside(p):
        loc = (p - c) @ axes / semi
        if length > 0:
            z = (p - c) @ axes[:, 2]
            return (loc[:, 0] ** 2 + loc[:, 1] ** 2 <= 1) & (z >= 0) & (z <= length)
        return np.sum(loc**2, axis=-1) <= 1

    d = (
        np.stack(np.broadcast_arrays(g.x, g.y, np.ones_like(g.dd)), -1)
        .reshape(-1, 3)
        .astype(np.float64)
    )
    ref = march(d, inside, 1.0, 3.2)
    t = t.reshape(-1).astype(np.float64)
    both = np.isfinite(ref) & np.isfinite(t)
    assert both.sum() > 0.08 * t.size
    # a cylinder's end caps are open (the generator covers them): rays entering through a cap
    # hit the lateral surface later or not at all, so compare where the marcher hits the side
    if length > 0:
        p = d * np.where(np.isfinite(ref), ref, 0)[:, None]
        z = (p - c) @ axes[:, 2]
        side = (z > 1e-4) & (z < length - 1e-4)
        both &= side
        assert (np.isfinite(ref) & side & ~np.isfinite(t)).sum() <= 0.01 * t.size
    else:
        assert (np.isfinite(ref) != np.isfinite(t)).sum() <= 0.01 * t.size
    err = np.abs(t[both] - ref[both])
    assert np.mean(err < 2e-5) > 0.9 and err.max() < 2e-4
    # normal of the implicit function at the hit
    p = d[both] * t[both, None]
    gm = (axes / semi**2 * (np.array([1, 1, 0.0]) if length > 0 else 1.0)) @ axes.T
    n = (p - c) @ gm
    n /= np.linalg.norm(n, axis=-1, keepdims=True)
    np.testing.assert_allclose(nl.reshape(-1)[both], n @ light, atol=2e-3)


def test_sphere_box_holds_the_projected_sphere():
    rig = armar_head_rig()
    view = make_view(rig.left)
    rng = np.random.default_rng(2)
    k = np.array([[view.fx, 0, view.cx], [0, view.fy, view.cy], [0, 0, 1]])
    for _ in range(20):
        c = np.array([rng.uniform(-0.8, 0.8), rng.uniform(-0.6, 0.6), rng.uniform(1.2, 3.0)])
        r = rng.uniform(0.02, 0.3)
        v = rng.normal(size=(4000, 3))
        pts = c + r * v / np.linalg.norm(v, axis=-1, keepdims=True)
        uv, _ = cv2.projectPoints(pts.reshape(-1, 1, 3), np.zeros(3), np.zeros(3), k, np.zeros(5))
        uv = uv.reshape(-1, 2)
        v0, v1, u0, u1 = sphere_box(view, c, r, clip=False)
        assert uv[:, 0].min() >= u0 and uv[:, 0].max() <= u1 - 1
        assert uv[:, 1].min() >= v0 and uv[:, 1].max() <= v1 - 1
        # and tight: within a few pixels of the extremes
        assert uv[:, 0].min() - u0 < 3 and u1 - uv[:, 0].max() < 4
        assert uv[:, 1].min() - v0 < 3 and v1 - uv[:, 1].max() < 4


# ----------------------------------------------------------------------------- whole frames


@pytest.fixture(scope="module")
def cross_scene():
    return make_scene("builtin:cross_arms", SceneConfig(mismatch="mild", seed=4, distance=1.9))


def test_pixel_boxes_give_the_full_frame_result(cross_scene):
    for k in (10, 42, 82):
        fast = cross_scene.layers(k)
        slow = cross_scene.layers(k, full_frame=True)
        np.testing.assert_array_equal(fast.label, slow.label)
        np.testing.assert_array_equal(fast.depth, slow.depth)
        np.testing.assert_array_equal(fast.clean, slow.clean)
        assert (fast.label > 0).sum() > 5000


def test_hand_in_front_of_the_face_shows_the_hand(cross_scene):
    sc = cross_scene
    joints = sc.joints_camera(0)
    head, rhand = joints[:, 0], joints[:, 6]
    # frames where the right hand centre is in front of the face, near the head's line of sight
    lat = (
        np.linalg.norm(head[:, :2] / head[:, 2:] - rhand[:, :2] / rhand[:, 2:], axis=-1)
        * sc.views[0].fx
    )
    front = np.flatnonzero((lat < 15) & (rhand[:, 2] < head[:, 2] - 0.1))
    assert front.size >= 5
    k = int(front[front.size // 2])
    lay = sc.layers(k)
    u, v = np.rint(
        head[k, :2] / head[k, 2] * [sc.views[0].fx, sc.views[0].fy]
        + [sc.views[0].cx, sc.views[0].cy]
    ).astype(int)
    assert lay.label[0, v, u] in (PART["r_hand"], PART["r_forearm"], PART["r_forearm_skin"])
    assert lay.depth[0, v, u] < head[k, 2] - sc.shape.head_axes[1]
    # at rest (first frame) the same pixel shows the face
    rest = sc.layers(0)
    h0 = joints[0, 0]
    u, v = np.rint(
        h0[:2] / h0[2] * [sc.views[0].fx, sc.views[0].fy] + [sc.views[0].cx, sc.views[0].cy]
    ).astype(int)
    assert rest.label[0, v, u] == PART["head"]
    np.testing.assert_allclose(rest.depth[0, v, u], h0[2] - sc.shape.head_axes[1], atol=5e-3)


def test_crossed_forearms_right_in_front(cross_scene):
    sc = cross_scene
    k = int(np.argmax((sc.poses.joints[:, 6, 0] < -0.1) & (sc.poses.joints[:, 3, 0] > 0.1)))
    lay = sc.layers(k)
    lab = lay.label[0]
    r_fore = (lab == PART["r_forearm"]).sum()
    l_fore = (lab == PART["l_forearm"]).sum()
    assert r_fore > 200 and l_fore > 50
    # every arm pixel in front of the torso: the torso's depth there is larger (checked by
    # casting the torso alone along those rays)
    prims = sc.camera_primitives(0, k)
    vs, us = np.nonzero(np.isin(lab, [PART["r_forearm"], PART["l_forearm"]]))
    sel = np.random.default_rng(0).choice(vs.size, 30, replace=False)
    x = (us[sel] - sc.views[0].cx) / sc.views[0].fx
    y = (vs[sel] - sc.views[0].cy) / sc.views[0].fy
    g = pixel_rays(x, y)
    ti = np.flatnonzero(prims.q_part == PART["torso"])[0]
    with np.errstate(invalid="ignore", divide="ignore"):
        tt, _, _ = quadric_hit(
            g,
            prims.q_centre[ti],
            prims.q_axes[ti],
            prims.q_semi[ti],
            float(prims.q_length[ti]),
            np.array([0, 0, -1.0]),
        )
    t_torso = np.diag(tt)
    d_arm = lay.depth[0, vs[sel], us[sel]]
    ok = np.isfinite(t_torso)
    assert ok.sum() > 10 and np.all(d_arm[ok] < t_torso[ok])


def test_first_hits_agree_with_the_label_image(cross_scene):
    sc = cross_scene
    k = 60
    lay = sc.layers(k)
    prims = sc.camera_primitives(1, k)
    rng = np.random.default_rng(5)
    vs, us = np.nonzero(lay.label[1] > 0)
    sel = rng.choice(vs.size, 40, replace=False)
    v = sc.views[1]
    x = (us[sel] - v.cx) / v.fx
    y = (vs[sel] - v.cy) / v.fy
    pts = np.stack([x, y, np.ones_like(x)], -1) * 2.0
    lab, dep = first_hits(prims, pts)
    np.testing.assert_array_equal(lab, lay.label[1, vs[sel], us[sel]])
    np.testing.assert_allclose(dep, lay.depth[1, vs[sel], us[sel]], rtol=1e-6)
