"""Table-top scenes seen from the robot's eyes: a coloured ball on a table among clutter.

The renderer is plain OpenCV drawing of projected geometry (painter's algorithm), enough for the
colour segmentation of :mod:`jaxmocap.reaching._segment` and independent of it:

* floor and wall quads, clipped against the camera's near plane and projected with
  ``cv2.projectPoints`` (distortion included), then ``cv2.fillPoly`` with 1/16-pixel precision;
* the table and clutter as boxes: front faces only, Lambertian shading ``0.45 + 0.55 max(0, n.l)``;
* balls (the target, distractors) by their exact silhouette: seen from the optical centre ``o`` a
  sphere ``(c, r)`` at distance ``d = |c - o|`` is bounded by the circle of centre
  ``o + (c - o)(1 - r^2/d^2)`` and radius ``r sqrt(1 - r^2/d^2)`` (the tangent cone's contact
  circle), whose projection is the outline; a brighter, smaller disc towards the light shades it;
* objects sorted far to near; Gaussian sensor noise last.
"""

from __future__ import annotations

from typing import NamedTuple

import cv2
import numpy as np

from ..cameras import Camera


_SHIFT = 4  # fillPoly fixed-point bits: 1/16 pixel
_NEAR = 0.02  # near clipping plane, m
_LIGHT = np.array([0.3, -0.5, 0.8]) / np.linalg.norm([0.3, -0.5, 0.8])

OBJECT_RGB = (200, 30, 30)
"""Default target colour (red), matched by :func:`jaxmocap.reaching.default_object_model`."""
CLUTTER_RGB = ((40, 150, 60), (40, 70, 180), (220, 200, 40), (225, 225, 225), (90, 60, 140), (30, 30, 30))
"""Clutter colours: none of them inside the default red colour model."""


class Box(NamedTuple):
    """An axis-aligned box."""

    centre: np.ndarray
    """(3,) m, base frame."""
    size: np.ndarray
    """(3,) edge lengths, m."""
    rgb: tuple[int, int, int]


class Ball(NamedTuple):
    """A sphere."""

    centre: np.ndarray
    radius: float
    rgb: tuple[int, int, int]


class TableScene(NamedTuple):
    """A table-top scene in the robot base frame (x right, y forward, z up)."""

    target: Ball | None
    """The object to reach (None: a scene without it)."""
    table: Box
    clutter: tuple
    """Boxes and balls standing on the table."""
    noise_sigma: float = 2.0
    """Standard deviation of the Gaussian sensor noise (8-bit units)."""


def make_table_scene(
    object_position: np.ndarray | None,
    *,
    seed: int = 0,
    radius: float = 0.035,
    object_rgb: tuple[int, int, int] = OBJECT_RGB,
    num_clutter: int = 5,
    table_height: float | None = None,
    noise_sigma: float = 2.0,
) -> TableScene:
    """A ball resting on a table in front of the robot, with random clutter around it.

    Args:
        object_position: ball centre (3,) in the base frame, or None for a scene without the ball
            (clutter only; the table then stands at ``table_height``).
        seed: random seed of the clutter.
        radius: ball radius (m).
        object_rgb: ball colour.
        num_clutter: number of clutter objects (boxes and balls of other colours).
        table_height: table top height (default: the ball rests on it).
        noise_sigma: sensor noise.

    Returns:
        The :class:`TableScene`.
    """
    rng = np.random.default_rng(seed)
    if object_position is not None:
        p = np.asarray(object_position, np.float64)
        if p.shape != (3,) or not np.all(np.isfinite(p)):
            raise ValueError(f"object_position must be a finite (3,) point; got {p!r}")
        top = p[2] - radius if table_height is None else float(table_height)
        target = Ball(p, float(radius), tuple(int(c) for c in object_rgb))
        anchor = p
    else:
        top = 1.0 if table_height is None else float(table_height)
        target = None
        anchor = np.array([0.15, 0.6, top])
    table = Box(np.array([0.0, 0.75, top / 2.0]), np.array([1.4, 0.7, top]), (185, 170, 150))
    clutter = []
    tries = 0
    while len(clutter) < num_clutter and tries < 200:
        tries += 1
        xy = np.array([rng.uniform(-0.55, 0.6), rng.uniform(0.45, 1.05)])
        if np.linalg.norm(xy - anchor[:2]) < 0.14:
            continue  # keep the target free (and visible)
        if any(np.linalg.norm(xy - c.centre[:2]) < 0.12 for c in clutter):
            continue
        rgb = CLUTTER_RGB[rng.integers(len(CLUTTER_RGB))]
        if rng.random() < 0.6:
            size = np.array([rng.uniform(0.04, 0.1), rng.uniform(0.04, 0.1), rng.uniform(0.04, 0.18)])
            clutter.append(Box(np.array([xy[0], xy[1], top + size[2] / 2.0]), size, rgb))
        else:
            r = rng.uniform(0.02, 0.045)
            clutter.append(Ball(np.array([xy[0], xy[1], top + r]), r, rgb))
    return TableScene(target=target, table=table, clutter=tuple(clutter), noise_sigma=float(noise_sigma))


def _camera_arrays(camera: Camera):
    R = np.asarray(camera.R_cam_from_world, np.float64)
    t = np.asarray(camera.t_cam_from_world, np.float64)
    fx, fy, cx, cy = (float(v) for v in np.asarray(camera.intrinsics))
    K = np.array([[fx, 0.0, cx], [0.0, fy, cy], [0.0, 0.0, 1.0]])
    dist = np.asarray(camera.distortion, np.float64)
    return R, t, K, (dist if dist.size else np.zeros(5))


def _clip_near(poly: np.ndarray) -> np.ndarray:
    """Sutherland-Hodgman clip of a camera-frame polygon (N, 3) to z >= _NEAR."""
    out = []
    n = len(poly)
    for i in range(n):
        a, b = poly[i], poly[(i + 1) % n]
        ina, inb = a[2] >= _NEAR, b[2] >= _NEAR
        if ina:
            out.append(a)
        if ina != inb:
            s = (_NEAR - a[2]) / (b[2] - a[2])
            out.append(a + s * (b - a))
    return np.asarray(out).reshape(-1, 3)


def _fill(img, pts_cam, K, dist, rgb):
    poly = _clip_near(pts_cam)
    if len(poly) < 3:
        return
    uv, _ = cv2.projectPoints(poly.reshape(-1, 1, 3), np.zeros(3), np.zeros(3), K, dist)
    uv = uv.reshape(-1, 2)
    if not np.all(np.isfinite(uv)) or np.max(np.abs(uv)) > 1e5:
        return
    pts = np.round(uv * (1 << _SHIFT)).astype(np.int32)
    cv2.fillPoly(img, [pts], tuple(int(c) for c in rgb), lineType=cv2.LINE_AA, shift=_SHIFT)


def _shade(rgb, normal):
    k = 0.45 + 0.55 * max(0.0, float(np.dot(normal, _LIGHT)))
    return tuple(int(min(255, round(c * k))) for c in rgb)


_FACES = (  # (axis, sign) of each box face
    (0, 1), (0, -1), (1, 1), (1, -1), (2, 1), (2, -1),
)  # fmt: skip


def _draw_box(img, box: Box, R, t, K, dist, centre_world):
    half = np.asarray(box.size) / 2.0
    for axis, sign in _FACES:
        n = np.zeros(3)
        n[axis] = sign
        fc = box.centre + n * half
        if np.dot(n, centre_world - fc) <= 0:  # back face
            continue
        u, v = [a for a in range(3) if a != axis]
        corners = []
        for su, sv in ((-1, -1), (1, -1), (1, 1), (-1, 1)):
            c = fc.copy()
            c[u] += su * half[u]
            c[v] += sv * half[v]
            corners.append(c)
        _fill(img, (np.asarray(corners) @ R.T) + t, K, dist, _shade(box.rgb, n))


def _draw_ball(img, ball: Ball, R, t, K, dist, centre_world):
    c = np.asarray(ball.centre, np.float64)
    r = float(ball.radius)
    d = c - centre_world
    dn = np.linalg.norm(d)
    if dn <= r * 1.001:
        return
    k = r * r / (dn * dn)
    rim_c = centre_world + d * (1.0 - k)
    rim_r = r * np.sqrt(1.0 - k)
    w = d / dn
    a = np.cross(w, [0.0, 0.0, 1.0])
    if np.linalg.norm(a) < 1e-6:
        a = np.cross(w, [1.0, 0.0, 0.0])
    a /= np.linalg.norm(a)
    b = np.cross(w, a)
    ang = np.linspace(0.0, 2.0 * np.pi, 96, endpoint=False)
    rim = rim_c + rim_r * (np.cos(ang)[:, None] * a + np.sin(ang)[:, None] * b)
    base = tuple(int(round(x * 0.72)) for x in ball.rgb)
    _fill(img, rim @ R.T + t, K, dist, base)
    # highlight: a smaller disc shifted towards the light (stays inside the outline)
    lit = _LIGHT - np.dot(_LIGHT, w) * w
    hi = rim_c + 0.35 * rim_r * lit + 0.55 * rim_r * (np.cos(ang)[:, None] * a + np.sin(ang)[:, None] * b)
    _fill(img, hi @ R.T + t, K, dist, ball.rgb)


def render_view(camera: Camera, scene: TableScene, *, seed: int = 0) -> np.ndarray:
    """Render the scene as seen by one camera (RGB ``uint8``, ``(height, width, 3)``).

    Args:
        camera: the camera, posed world (= robot base) to camera.
        scene: the :class:`TableScene`.
        seed: seed of the sensor noise.

    Returns:
        The image.
    """
    R, t, K, dist = _camera_arrays(camera)
    o = -R.T @ t  # optical centre, base frame
    img = np.empty((camera.height, camera.width, 3), np.uint8)
    img[:] = (120, 130, 140)
    floor = np.array([[-3.0, -1.0, 0.0], [3.0, -1.0, 0.0], [3.0, 3.0, 0.0], [-3.0, 3.0, 0.0]])
    _fill(img, floor @ R.T + t, K, dist, (95, 90, 85))
    wall = np.array([[-3.0, 3.0, 0.0], [3.0, 3.0, 0.0], [3.0, 3.0, 3.0], [-3.0, 3.0, 3.0]])
    _fill(img, wall @ R.T + t, K, dist, (160, 165, 175))
    for k in range(4):  # posters on the wall (fixed layout)
        x0 = -2.0 + k * 1.1
        poster = np.array([[x0, 2.99, 1.2], [x0 + 0.5, 2.99, 1.2], [x0 + 0.5, 2.99, 1.9], [x0, 2.99, 1.9]])
        _fill(img, poster @ R.T + t, K, dist, CLUTTER_RGB[k % len(CLUTTER_RGB)])
    _draw_box(img, scene.table, R, t, K, dist, o)
    items = list(scene.clutter) + ([scene.target] if scene.target is not None else [])
    items.sort(key=lambda it: -float(np.linalg.norm(np.asarray(it.centre) - o)))
    for it in items:
        if isinstance(it, Ball):
            _draw_ball(img, it, R, t, K, dist, o)
        else:
            _draw_box(img, it, R, t, K, dist, o)
    if scene.noise_sigma > 0:
        rng = np.random.default_rng(seed)
        noisy = img.astype(np.float32) + rng.normal(0.0, scene.noise_sigma, img.shape).astype(np.float32)
        img = np.clip(np.round(noisy), 0, 255).astype(np.uint8)
    return img


def render_stereo(rig, scene: TableScene, *, seed: int = 0) -> np.ndarray:
    """Both eye images of a rig, ``(2, H, W, 3)`` (left, right)."""
    return np.stack([render_view(rig.left, scene, seed=seed), render_view(rig.right, scene, seed=seed + 1)])
