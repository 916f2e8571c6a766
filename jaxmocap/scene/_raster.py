"""Analytic ray casting of round cones, ellipsoids and elliptic cylinders with a depth buffer.

Rays. For a pinhole camera (OpenCV frame, x right, y down, z forward) the ray of the pixel
``(u, v)`` is ``P(t) = t d`` with ``d = (x, y, 1)``, ``x = (u - c_x) / f_x``,
``y = (v - c_y) / f_y``:
the ray parameter ``t`` *is* the depth ``Z``, and every dot product ``d . v = v_x x + v_y y + v_z``
separates into a row term and a column term, so it costs one addition per pixel; a quadratic form
``d^T G d`` costs three. Lens distortion is applied afterwards by remapping the ideal image
(:func:`distortion_maps`).

Primitives (camera frame, first intersection ``t > 0``; each is convex, so the union's first hit is
the smallest first hit of its parts and a depth buffer resolves occlusion exactly):

- sphere ``|t d - c|^2 = r^2``: ``D t^2 - 2 (d.c) t + |c|^2 - r^2 = 0`` with ``D = |d|^2``;
- round cone (convex hull of the spheres ``(a, r_a)`` and ``(b, r_b)``): the two spheres and the
  tangent cone between them. With ``L = |b - a|``, axis ``u``, ``sin(alpha) = (r_a - r_b) / L``,
  the cone's points at axial coordinate ``s = (P - a).u`` have distance ``rho`` from the axis with
  ``rho cos(alpha) = r_a - s sin(alpha)``; squaring and using ``rho^2 = |P - a|^2 - s^2`` gives
  ``cos^2(alpha) |P - a|^2 - s^2 + 2 r_a sin(alpha) s - r_a^2 = 0``, a quadratic in ``t``; a root
  counts where ``r_a sin(alpha) <= s <= L + r_b sin(alpha)`` (between the circles where the cone
  touches the spheres);
- ellipsoid ``(P - c)^T G (P - c) = 1`` with ``G = A diag(1 / s^2) A^T`` (A: local axes);
  elliptic cylinder: the same with the axial term dropped from ``G``, cut to ``0 <= z <= L``
  along its axis.

Shading is Lambertian, ``ambient + diffuse max(0, n . l)`` with the analytic normal of the hit.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import cv2
import jax
import numpy as np

from ._body import PART, Quadrics, RoundCones


_F = np.float32
SHADE_LEVELS = 128
AMBIENT = 0.55
DIFFUSE = 0.55


class PixelRays(NamedTuple):
    """Ray terms of a window of pixels (float32, broadcastable to (h, w))."""

    x: np.ndarray
    """(1, w) normalised x of the columns."""
    y: np.ndarray
    """(h, 1) normalised y of the rows."""
    xx: np.ndarray
    """(1, w) x^2."""
    yy: np.ndarray
    """(h, 1) y^2."""
    xy: np.ndarray
    """(h, w) x y."""
    dd: np.ndarray
    """(h, w) |d|^2 = x^2 + y^2 + 1."""


def pixel_rays(x: np.ndarray, y: np.ndarray) -> PixelRays:
    """Ray terms for the grid of columns ``x`` (w,) and rows ``y`` (h,) (normalised coords)."""
    xr = np.asarray(x, dtype=_F).reshape(1, -1)
    yc = np.asarray(y, dtype=_F).reshape(-1, 1)
    xx, yy = xr * xr, yc * yc
    return PixelRays(xr, yc, xx, yy, yc * xr, (xx + yy) + _F(1.0))


class View(NamedTuple):
    """A camera prepared for rendering (NumPy, float64 pose)."""

    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float
    R: np.ndarray
    """(3, 3) camera-from-world rotation."""
    t: np.ndarray
    """(3,) camera-from-world translation."""
    distortion: np.ndarray
    """OpenCV coefficients (may be empty)."""
    rays: PixelRays
    """Ray terms of the whole image."""
    maps: tuple[np.ndarray, np.ndarray] | None
    """Remap tables ideal -> distorted image, None without distortion."""


def distortion_maps(camera) -> tuple[np.ndarray, np.ndarray]:
    """cv2.remap tables that turn an ideal pinhole image into the distorted one of ``camera``.

    For each pixel of the distorted image, the pixel of the ideal image (same K) that the lens
    maps there: :func:`jaxmocap.cameras.undistort_points`, the exact inverse of the project's
    :func:`jaxmocap.cameras.project`.
    """
    from ..cameras import undistort_points

    w, h = int(camera.width), int(camera.height)
    uu, vv = np.meshgrid(np.arange(w, dtype=np.float64), np.arange(h, dtype=np.float64))
    pix = np.stack([uu, vv], axis=-1)
    und = np.asarray(jax.jit(undistort_points)(camera, pix))
    return und[..., 0].astype(np.float32), und[..., 1].astype(np.float32)


def make_view(camera) -> View:
    """A :class:`View` of a :class:`jaxmocap.cameras.Camera` (its pose maps world to camera)."""
    fx, fy, cx, cy = (float(v) for v in np.asarray(camera.intrinsics))
    w, h = int(camera.width), int(camera.height)
    dist = np.asarray(camera.distortion, dtype=np.float64)
    rays = pixel_rays((np.arange(w) - cx) / fx, (np.arange(h) - cy) / fy)
    maps = distortion_maps(camera) if np.any(dist != 0) else None
    return View(
        w,
        h,
        fx,
        fy,
        cx,
        cy,
        np.asarray(camera.R_cam_from_world, np.float64),
        np.asarray(camera.t_cam_from_world, np.float64),
        dist,
        rays,
        maps,
    )


def project_points(view: View, points_world: np.ndarray) -> np.ndarray:
    """Pixels (..., 2) of world points with the view's full camera model (cv2.projectPoints)."""
    p = np.asarray(points_world, dtype=np.float64)
    rvec, _ = cv2.Rodrigues(view.R)
    k = np.array([[view.fx, 0, view.cx], [0, view.fy, view.cy], [0, 0, 1]], dtype=np.float64)
    dist = view.distortion if view.distortion.size else np.zeros(5)
    uv, _ = cv2.projectPoints(p.reshape(-1, 1, 3), rvec, view.t, k, dist)
    return uv.reshape(*p.shape[:-1], 2)


# ----------------------------------------------------------------------------- primitives (camera)


class CameraPrimitives(NamedTuple):
    """One frame's primitives in a camera frame."""

    cone_a: np.ndarray
    cone_b: np.ndarray
    cone_ra: np.ndarray
    cone_rb: np.ndarray
    cone_part: np.ndarray
    q_centre: np.ndarray
    q_axes: np.ndarray
    """(m, 3, 3) local axes (columns) in the camera frame."""
    q_semi: np.ndarray
    q_length: np.ndarray
    q_part: np.ndarray
    q_split: np.ndarray
    q_part_below: np.ndarray
    q_hair: np.ndarray


def to_camera(
    view: View,
    cones: RoundCones,
    quads: Quadrics,
    k: int | None = None,
    blend: tuple[int, int, float] | None = None,
) -> CameraPrimitives:
    """Frame ``k``'s primitives (or a blend ``(k0, k1, w)`` of two frames) in the view's frame."""
    if blend is not None:
        k0, k1, w = blend

        def at(x):
            return (1.0 - w) * x[k0] + w * x[k1]
    else:

        def at(x):
            return x[k]

    r, t = view.R, view.t
    axes = np.einsum("ij,mjk->mik", r, at(quads.axes))
    if blend is not None:  # re-orthonormalise the blended axes (polar factor)
        u, _, vt = np.linalg.svd(axes)
        axes = u @ vt
    return CameraPrimitives(
        at(cones.a) @ r.T + t,
        at(cones.b) @ r.T + t,
        cones.ra,
        cones.rb,
        cones.part,
        at(quads.centre) @ r.T + t,
        axes,
        quads.semi,
        quads.length,
        quads.part,
        quads.split,
        quads.part_below,
        quads.hair,
    )


# ----------------------------------------------------------------------------- kernels


def _lin(g: PixelRays, v) -> np.ndarray:
    """d . v per pixel."""
    return _F(v[0]) * g.x + (_F(v[1]) * g.y + _F(v[2]))


def _quad(g: PixelRays, m: np.ndarray) -> np.ndarray:
    """d^T M d per pixel (M symmetric)."""
    row = _F(m[0, 0]) * g.xx + _F(2.0 * m[0, 2]) * g.x
    col = _F(m[1, 1]) * g.yy + _F(2.0 * m[1, 2]) * g.y + _F(m[2, 2])
    return (row + col) + _F(2.0 * m[0, 1]) * g.xy


def _sphere_t(dd, dc, c2r2, front: bool = True):
    """First hit of a sphere: dc = d.c, c2r2 = |c|^2 - r^2 (front: the sphere lies in z > 0)."""
    disc = dc * dc - dd * _F(c2r2)
    t = (dc - np.sqrt(disc)) / dd
    ok = disc >= 0 if front else (disc >= 0) & (t > 0)
    return np.where(ok, t, _F(np.inf))


def sphere_hit(g: PixelRays, c, r, light):
    """(t, n.l) of the sphere (c, r) for the rays of ``g`` (t = inf where missed)."""
    c = np.asarray(c, np.float64)
    t = _sphere_t(g.dd, _lin(g, c), float(c @ c - r * r), front=bool(c[2] - r > 0))
    nl = (t * _lin(g, light) - _F(c @ light)) * _F(1.0 / r)
    return t, nl


def _sub(g: PixelRays, box) -> PixelRays:
    v0, v1, u0, u1 = box
    return PixelRays(
        g.x[:, u0:u1],
        g.y[v0:v1],
        g.xx[:, u0:u1],
        g.yy[v0:v1],
        g.xy[v0:v1, u0:u1],
        g.dd[v0:v1, u0:u1],
    )


def round_cone_hit(g: PixelRays, a, b, ra, rb, light, sphere_boxes=None):
    """(t, n.l) of the round cone with end spheres (a, ra), (b, rb) (see the module docstring).

    ``sphere_boxes``: optional (box_a, box_b) sub-windows of ``g`` (v0, v1, u0, u1) outside of
    which the end spheres are not seen (None: not seen at all); by default the whole window.
    """
    a, b, light = (np.asarray(v, np.float64) for v in (a, b, light))
    axis = b - a
    length = float(np.sqrt(axis @ axis))
    if length <= abs(ra - rb) * (1.0 + 1e-9) or length == 0.0:  # one sphere holds the other
        return sphere_hit(g, a, ra, light) if ra >= rb else sphere_hit(g, b, rb, light)
    h, w = g.dd.shape
    if sphere_boxes is None:
        sphere_boxes = ((0, h, 0, w), (0, h, 0, w))
    front = bool(min(a[2] - ra, b[2] - rb) > 0)
    u = axis / length
    sa = (ra - rb) / length
    ca2 = 1.0 - sa * sa
    wu = -float(a @ u)  # (o - a).u with the camera centre o = 0
    du, da, dl = _lin(g, u), _lin(g, a), _lin(g, light)
    qa = _F(ca2) * g.dd - du * du
    nqb = _F(ca2) * da - _F(ra * sa - wu) * du  # minus the half linear coefficient
    qc = _F(ca2 * float(a @ a) - wu * wu + 2.0 * ra * sa * wu - ra * ra)
    sq = np.sqrt(nqb * nqb - qa * qc)
    lo, hi = _F(ra * sa), _F(length + rb * sa)
    # at most one root lies on the patch between the tangent circles when qa < 0 (the other is
    # on the far nappe); when qa > 0 the smaller root (-) is the entry
    t1 = (nqb - sq) / qa
    s1 = _F(wu) + t1 * du
    t2 = (nqb + sq) / qa
    s2 = _F(wu) + t2 * du
    ok1 = (s1 >= lo) & (s1 <= hi)
    ok2 = (s2 >= lo) & (s2 <= hi)
    if not front:
        ok1 &= t1 > 0
        ok2 &= t2 > 0
    t = np.where(ok1, t1, np.where(ok2, t2, _F(np.inf)))
    # cone normal cos(alpha) e_radial + sin(alpha) u; sphere parts (P - c) / r
    ul, al = float(u @ light), float(a @ light)
    s = _F(wu) + t * du
    nl = (t * dl - _F(al) - s * _F(ul)) * (_F(ca2) / (_F(ra) - s * _F(sa))) + _F(sa * ul)
    for c, r, box in ((a, ra, sphere_boxes[0]), (b, rb, sphere_boxes[1])):
        if box is None:
            continue
        sg = _sub(g, box)
        ts = _sphere_t(sg.dd, _lin(sg, c), float(c @ c - r * r), front)
        v0, v1, u0, u1 = box
        tv, nv = t[v0:v1, u0:u1], nl[v0:v1, u0:u1]
        m = ts < tv
        np.copyto(tv, ts, where=m)
        np.copyto(nv, (ts * dl[v0:v1, u0:u1] - _F(c @ light)) * _F(1.0 / r), where=m)
    return t, nl


def quadric_hit(g: PixelRays, c, axes, semi, length, light):
    """(t, n.l, (ly, lz)) of an ellipsoid (length 0) or elliptic cylinder (length > 0).

    The cylinder's axis is local axis 3 from ``c`` to ``c + length axes[:, 2]``. Also returns the
    hit's local unit coordinates along axes 2 and 3 (forward, up), used for the hairline, and
    for the cylinder the height along its axis.
    """
    c, axes, light = (np.asarray(v, np.float64) for v in (c, axes, light))
    inv2 = 1.0 / np.asarray(semi, np.float64) ** 2
    if length > 0:
        inv2 = inv2 * np.array([1.0, 1.0, 0.0])
    gm = (axes * inv2) @ axes.T
    gc = gm @ c
    qa = _quad(g, gm)
    qb = _lin(g, gc)
    disc = qb * qb - qa * _F(c @ gc - 1.0)
    t = (qb - np.sqrt(disc)) / qa
    ok = disc >= 0
    if length > 0:
        z_min = min(c[2], c[2] + length * axes[2, 2]) - max(semi[0], semi[1])
    else:
        z_min = c[2] - np.max(semi)
    if z_min <= 0:  # the primitive may reach behind the camera
        ok &= t > 0
    z = None
    if length > 0:
        e3 = axes[:, 2]
        z = t * _lin(g, e3) - _F(e3 @ c)
        ok &= (z >= 0) & (z <= _F(length))
    t = np.where(ok, t, _F(np.inf))
    # n ~ G (t d - c): n.l = t d.(G l) - (G c).l ; |n|^2 = t^2 d^T G^2 d - 2 t d.(G^2 c) + |G c|^2
    g2 = gm @ gm
    nl = (t * _lin(g, gm @ light) - _F(gc @ light)) / np.sqrt(
        (t * t) * _quad(g, g2) - _F(2.0) * t * _lin(g, g2 @ c) + _F(gc @ gc)
    )
    return t, nl, z


def _hair(g: PixelRays, t, c, axes, semi):
    """Hair on the upper back of the head: 0.8 l_up - 0.6 l_forward > 0.15 (local unit coords)."""
    e2, e3 = axes[:, 1], axes[:, 2]
    ly = (t * _lin(g, e2) - _F(e2 @ c)) * _F(1.0 / semi[1])
    lz = (t * _lin(g, e3) - _F(e3 @ c)) * _F(1.0 / semi[2])
    return _F(0.8) * lz - _F(0.6) * ly > _F(0.15)


# ----------------------------------------------------------------------------- boxes


def sphere_box(view: View, c, r, *, clip: bool = True):
    """Pixel box (v0, v1, u0, u1) (half-open) holding the image of a sphere.

    The bounds are exact: the tangent planes through the camera centre that contain the y axis
    (``x = k z``) satisfy ``(X - k Z)^2 = r^2 (1 + k^2)``; likewise for ``y = m z``. A sphere that
    reaches the camera plane gets the whole image. With ``clip`` the box is cut to the image and
    None returned when it is empty; without, it may extend beyond the image (for unions).
    """
    x, y, z = (float(v) for v in c)
    if z - r <= 1e-3:  # reaches the camera plane (or lies behind it): be conservative
        box = (0, view.height, 0, view.width)
    else:
        den = z * z - r * r

        def bounds(p):
            root = r * math.sqrt(max(p * p + den, 0.0))
            return (p * z - root) / den, (p * z + root) / den

        kx0, kx1 = bounds(x)
        ky0, ky1 = bounds(y)
        box = (
            math.floor(view.fy * ky0 + view.cy) - 1,
            math.ceil(view.fy * ky1 + view.cy) + 2,
            math.floor(view.fx * kx0 + view.cx) - 1,
            math.ceil(view.fx * kx1 + view.cx) + 2,
        )
    return _clip(view, box) if clip else box


def _clip(view: View, box):
    if box is None:
        return None
    v0, v1, u0, u1 = box
    u0, v0 = max(u0, 0), max(v0, 0)
    u1, v1 = min(u1, view.width), min(v1, view.height)
    if u0 >= u1 or v0 >= v1:
        return None
    return v0, v1, u0, u1


def _union(boxes):
    boxes = [b for b in boxes if b is not None]
    if not boxes:
        return None
    return (
        min(b[0] for b in boxes),
        max(b[1] for b in boxes),
        min(b[2] for b in boxes),
        max(b[3] for b in boxes),
    )


def hull_box(view: View, spheres) -> tuple[int, int, int, int] | None:
    """Clipped pixel box of the convex hull of spheres ``[(c, r), ...]`` (the union of their
    unclipped boxes: the bounding box of a union contains its convex hull)."""
    return _clip(view, _union([sphere_box(view, c, r, clip=False) for c, r in spheres]))


def _window(rays: PixelRays, box) -> PixelRays:
    v0, v1, u0, u1 = box
    return PixelRays(
        rays.x[:, u0:u1],
        rays.y[v0:v1],
        rays.xx[:, u0:u1],
        rays.yy[v0:v1],
        rays.xy[v0:v1, u0:u1],
        rays.dd[v0:v1, u0:u1],
    )


# ----------------------------------------------------------------------------- depth buffer


class Buffers(NamedTuple):
    """Per-view work buffers (reused frame to frame): depth, label, n.l."""

    depth: np.ndarray
    label: np.ndarray
    nl: np.ndarray


def make_buffers(view: View) -> Buffers:
    shape = (view.height, view.width)
    return Buffers(np.full(shape, np.inf, _F), np.zeros(shape, np.uint8), np.zeros(shape, _F))


def _relative(box, outer):
    if box is None:
        return None
    return box[0] - outer[0], box[1] - outer[0], box[2] - outer[2], box[3] - outer[2]


def _primitive_jobs(view: View, prims: CameraPrimitives, full_frame: bool):
    """(box, kind, index, sphere sub-boxes) of every primitive that may be seen."""
    full = (0, view.height, 0, view.width)
    jobs = []
    for i in range(prims.cone_part.shape[0]):
        ends = [(prims.cone_a[i], prims.cone_ra[i]), (prims.cone_b[i], prims.cone_rb[i])]
        box = hull_box(view, ends)
        if box is None:
            continue
        if full_frame:  # the naive peer: every ray of the image against every surface
            jobs.append((full, 0, i, None))
        else:
            subs = tuple(_relative(sphere_box(view, c, r), box) for c, r in ends)
            jobs.append((box, 0, i, subs))
    for i in range(prims.q_part.shape[0]):
        c, semi, length = prims.q_centre[i], prims.q_semi[i], prims.q_length[i]
        if length > 0:
            r = float(max(semi[0], semi[1]))
            box = hull_box(view, [(c, r), (c + length * prims.q_axes[i][:, 2], r)])
        else:
            box = hull_box(view, [(c, float(semi.max()))])
        if box is not None:
            jobs.append((full if full_frame else box, 1, i, None))
    return jobs


def cast_primitive(g: PixelRays, prims: CameraPrimitives, kind: int, i: int, light, sub=None):
    """(t, n.l, part) of one primitive over the rays ``g``; part is a scalar or an array."""
    if kind == 0:
        t, nl = round_cone_hit(
            g,
            prims.cone_a[i],
            prims.cone_b[i],
            float(prims.cone_ra[i]),
            float(prims.cone_rb[i]),
            light,
            sub,
        )
        return t, nl, prims.cone_part[i]
    c, axes, semi, length = (
        prims.q_centre[i],
        prims.q_axes[i],
        prims.q_semi[i],
        float(prims.q_length[i]),
    )
    t, nl, z = quadric_hit(g, c, axes, semi, length, light)
    part = prims.q_part[i]
    if prims.q_hair[i]:
        part = np.where(_hair(g, t, c, axes, semi), np.uint8(PART["hair"]), part)
    elif length > 0 and prims.q_split[i] > 0:
        part = np.where(z < _F(prims.q_split[i]), prims.q_part_below[i], part)
    return t, nl, part


def rasterize(
    view: View, prims: CameraPrimitives, light_cam, buf: Buffers, *, full_frame: bool = False
):
    """Depth-buffer all primitives into ``buf``; returns the box that was touched (or None).

    Each primitive is cast only inside the pixel box of its bounding spheres (``full_frame``:
    every primitive over the whole image, the naive peer that checks the boxes). Ties keep the
    earlier primitive.
    """
    jobs = _primitive_jobs(view, prims, full_frame)
    with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
        for box, kind, i, sub in jobs:
            g = _window(view.rays, box)
            t, nl, part = cast_primitive(g, prims, kind, i, light_cam, sub)
            v0, v1, u0, u1 = box
            zb = buf.depth[v0:v1, u0:u1]
            m = t < zb
            np.copyto(zb, t, where=m)
            np.copyto(buf.label[v0:v1, u0:u1], part, where=m)
            np.copyto(buf.nl[v0:v1, u0:u1], nl, where=m)
    return _union([j[0] for j in jobs])


def first_hits(prims: CameraPrimitives, points_cam: np.ndarray, light_cam=(0.0, 0.0, -1.0)):
    """Part label and depth of the first surface along the rays through camera-frame points.

    Args:
        prims: one frame's primitives in the camera frame.
        points_cam: (n, 3) points with z > 0.

    Returns:
        (labels (n,) uint8 (0: no hit), depths (n,) float32 (inf: no hit)).
    """
    p = np.asarray(points_cam, np.float64)
    x, y = p[:, 0] / p[:, 2], p[:, 1] / p[:, 2]
    g = pixel_rays(x, y)
    n = p.shape[0]
    depth = np.full((n, n), np.inf, _F)
    label = np.zeros((n, n), np.uint8)
    light = np.asarray(light_cam, np.float64)
    with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
        for kind, count in ((0, prims.cone_part.shape[0]), (1, prims.q_part.shape[0])):
            for i in range(count):
                t, _, part = cast_primitive(g, prims, kind, i, light)
                m = t < depth
                np.copyto(depth, t, where=m)
                np.copyto(label, np.broadcast_to(part, (n, n)), where=m)
    idx = np.arange(n)
    return label[idx, idx], depth[idx, idx]


# ----------------------------------------------------------------------------- colour


def colour_table(base_rgb: np.ndarray) -> np.ndarray:
    """(len(PARTS) * SHADE_LEVELS,) uint32: packed RGB0 colour of each part at each n.l level.

    ``base_rgb`` (len(PARTS), 3) are the parts' base colours (shade 1); a pixel gets
    ``base (AMBIENT + DIFFUSE q)`` with q = n.l clipped to [0, 1] and quantised.
    """
    q = np.linspace(0.0, 1.0, SHADE_LEVELS)
    shade = AMBIENT + DIFFUSE * q
    tab = np.asarray(base_rgb, np.float64)[:, None, :] * shade[None, :, None]
    rgba = np.zeros((tab.shape[0] * SHADE_LEVELS, 4), np.uint8)
    rgba[:, :3] = np.clip(np.rint(tab), 0, 255).astype(np.uint8).reshape(-1, 3)
    return rgba.view(np.uint32).reshape(-1)


def compose(
    background: np.ndarray, buf: Buffers, box, table: np.ndarray, *, reset: bool = True
) -> np.ndarray:
    """The background with the shaded body drawn over it (RGB uint8); clears the buffers in box."""
    img = background.copy()
    if box is None:
        return img
    v0, v1, u0, u1 = box
    lab = buf.label[v0:v1, u0:u1]
    q = np.clip(buf.nl[v0:v1, u0:u1], _F(0.0), _F(1.0))
    q *= _F(SHADE_LEVELS - 1)
    q += _F(0.5)
    idx = q.astype(np.int32)
    idx += lab.astype(np.int32) * SHADE_LEVELS
    col = cv2.cvtColor(
        np.take(table, idx).view(np.uint8).reshape(v1 - v0, u1 - u0, 4), cv2.COLOR_RGBA2RGB
    )
    cv2.copyTo(col, (lab > 0).view(np.uint8), img[v0:v1, u0:u1])
    if reset:
        clear(buf, box)
    return img


def clear(buf: Buffers, box) -> None:
    if box is None:
        return
    v0, v1, u0, u1 = box
    buf.depth[v0:v1, u0:u1] = np.inf
    buf.label[v0:v1, u0:u1] = 0
    buf.nl[v0:v1, u0:u1] = 0.0
