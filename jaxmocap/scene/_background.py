"""A cluttered room behind the person: wall, floor and boxes, drawn once per camera.

World frame: the subject's project frame at its home position (+x the subject's right, +y towards
the robot, +z up, origin on the floor). The room is a back wall at ``y = -wall_distance`` (posters,
a door, a bookshelf, a window, a whiteboard: saturated colours and strong edges), a tiled or
boarded floor at ``z = 0`` and a few boxes standing between the person and the wall. Walls and
floor are textures mapped into each camera by their plane homography ``K [r1 / ppm, r2 / ppm,
R X0 + t]`` (cv2.warpPerspective), the boxes are polygons; everything lies behind the person, so
the body is simply drawn over it. The two cameras see the same 3-D room, with its parallax.
Optional skin-coloured distractors: a face-sized poster, hand-sized patches and a wooden panel.
"""

from __future__ import annotations

from typing import NamedTuple

import cv2
import numpy as np

from ._raster import View


class Room(NamedTuple):
    """The room of one scene (textures in RGB uint8, sizes in metres)."""

    wall: np.ndarray
    """Wall texture; row 0 at ``z = wall_top``, column 0 at ``x = -wall_half_width``."""
    floor: np.ndarray
    """Floor texture; row 0 at the wall, column 0 at ``x = -wall_half_width``."""
    ppm: float
    """Texture pixels per metre."""
    wall_distance: float
    wall_half_width: float
    wall_top: float
    floor_depth: float
    boxes: tuple
    """(x0, x1, y0, y1, height, rgb, label_rgb) per box."""


_WALL_COLOURS = [
    (214, 208, 196),
    (190, 200, 210),
    (200, 212, 190),
    (225, 225, 228),
    (170, 176, 186),
]
_SATURATED = [
    (220, 30, 30),
    (30, 150, 40),
    (30, 60, 200),
    (240, 200, 20),
    (120, 30, 160),
    (20, 170, 190),
    (240, 120, 10),
    (10, 10, 10),
    (250, 250, 250),
    (200, 20, 120),
]


def _rand_colour(rng, palette=_SATURATED, jitter=20):
    c = np.asarray(palette[int(rng.integers(len(palette)))], float) + rng.uniform(
        -jitter, jitter, 3
    )
    return tuple(int(v) for v in np.clip(c, 0, 255))


def _poster(img, rng, x0, y0, x1, y1):
    bg = _rand_colour(rng)
    cv2.rectangle(img, (x0, y0), (x1, y1), bg, -1)
    cv2.rectangle(img, (x0, y0), (x1, y1), (15, 15, 15), 3, cv2.LINE_AA)
    kind = int(rng.integers(4))
    w, h = x1 - x0, y1 - y0
    if kind == 0:  # stripes
        n = int(rng.integers(3, 9))
        for k in range(0, n, 2):
            ya, yb = y0 + k * h // n, y0 + (k + 1) * h // n
            cv2.rectangle(img, (x0 + 4, ya), (x1 - 4, yb), _rand_colour(rng), -1)
    elif kind == 1:  # circles
        for _ in range(int(rng.integers(2, 6))):
            c = (int(rng.integers(x0, x1)), int(rng.integers(y0, y1)))
            cv2.circle(
                img,
                c,
                int(rng.integers(5, max(6, min(w, h) // 3))),
                _rand_colour(rng),
                -1,
                cv2.LINE_AA,
            )
    elif kind == 2:  # checkerboard
        n = int(rng.integers(4, 9))
        cs = max(2, min(w, h) // n)
        for i in range(y0, y1 - cs + 1, cs):
            for j in range(x0, x1 - cs + 1, cs):
                if ((i - y0) // cs + (j - x0) // cs) % 2 == 0:
                    cv2.rectangle(img, (j, i), (j + cs - 1, i + cs - 1), (20, 20, 20), -1)
    else:  # text-like lines
        for k in range(int(rng.integers(4, 10))):
            yy = y0 + 8 + k * max(6, h // 12)
            if yy < y1 - 4:
                cv2.line(
                    img,
                    (x0 + 6, yy),
                    (x0 + 6 + int(rng.uniform(0.3, 0.9) * (w - 12)), yy),
                    (25, 25, 25),
                    2,
                )


def make_room(
    rng: np.random.Generator, *, distance: float, distractors: bool, skin_rgb=(224, 172, 140)
) -> Room:
    """Draw the room's textures and boxes (deterministic for a given ``rng`` state)."""
    ppm = 120.0
    wall_distance = float(rng.uniform(1.5, 2.5))
    half_w, top = 6.0, 3.6
    wall = np.zeros((int(top * ppm), int(2 * half_w * ppm), 3), np.uint8)
    base = np.asarray(_rand_colour(rng, _WALL_COLOURS, 8), float)
    grad = np.linspace(0.92, 1.05, wall.shape[0])[:, None, None]
    wall[:] = np.clip(base[None, None] * grad, 0, 255).astype(np.uint8)

    def px(x, z):  # world (x, z) on the wall -> texture pixel
        return int((x + half_w) * ppm), int((top - z) * ppm)

    # skirting board and a horizontal rail
    cv2.rectangle(wall, px(-half_w, 0.12), px(half_w, 0.0), (60, 50, 45), -1)
    cv2.line(wall, px(-half_w, 0.95), px(half_w, 0.95), (120, 110, 100), 3)
    # door, window, bookshelf, whiteboard, posters at random places
    door_x = float(rng.uniform(-2.4, -1.2)) * (1 if rng.random() < 0.5 else -1)
    door_col = (
        (150, 105, 60)
        if distractors
        else _rand_colour(rng, [(90, 110, 140), (80, 80, 85), (140, 40, 40)])
    )
    cv2.rectangle(wall, px(door_x - 0.5, 2.1), px(door_x + 0.5, 0.0), (40, 40, 40), -1)
    cv2.rectangle(wall, px(door_x - 0.45, 2.05), px(door_x + 0.45, 0.0), door_col, -1)
    cv2.circle(wall, px(door_x + 0.35, 1.0), 6, (200, 200, 200), -1, cv2.LINE_AA)
    shelf_x = -door_x * float(rng.uniform(0.6, 1.1))
    x0, y0 = px(shelf_x - 0.6, 2.0)
    x1, y1 = px(shelf_x + 0.6, 0.1)
    # wood is skin-coloured: a wooden shelf only with distractors, a painted one otherwise
    shelf_col, board_col = ((90, 60, 35), (60, 40, 25)) if distractors else ((55, 75, 95), (35, 45, 60))
    cv2.rectangle(wall, (x0, y0), (x1, y1), shelf_col, -1)
    for k in range(5):
        sy = y0 + 8 + k * (y1 - y0 - 16) // 5
        sy1 = y0 + 8 + (k + 1) * (y1 - y0 - 16) // 5 - 6
        cv2.rectangle(wall, (x0 + 6, sy1), (x1 - 6, sy1 + 6), board_col, -1)
        xb = x0 + 8
        while xb < x1 - 14:
            bw = int(rng.integers(6, 16))
            bh = int(rng.uniform(0.55, 0.95) * (sy1 - sy))
            cv2.rectangle(wall, (xb, sy1 - bh), (xb + bw, sy1 - 1), _rand_colour(rng), -1)
            xb += bw + int(rng.integers(1, 3))
    win_x = float(rng.uniform(-0.6, 0.6))
    cv2.rectangle(wall, px(win_x - 0.7, 2.9), px(win_x + 0.7, 2.2), (235, 235, 235), -1)
    cv2.rectangle(wall, px(win_x - 0.65, 2.85), px(win_x + 0.65, 2.25), (150, 190, 230), -1)
    cv2.line(wall, px(win_x, 2.85), px(win_x, 2.25), (235, 235, 235), 5)
    wb = float(rng.uniform(-0.3, 0.3))
    cv2.rectangle(wall, px(wb - 0.8, 2.05), px(wb + 0.8, 1.15), (245, 245, 245), -1)
    cv2.rectangle(wall, px(wb - 0.8, 2.05), px(wb + 0.8, 1.15), (120, 120, 120), 4)
    for _ in range(6):
        pts = [
            px(wb + float(rng.uniform(-0.7, 0.7)), float(rng.uniform(1.25, 1.95))) for _ in range(3)
        ]
        cv2.polylines(
            wall,
            [np.array(pts, np.int32)],
            False,
            _rand_colour(rng, [(20, 20, 160), (160, 20, 20), (20, 20, 20)]),
            2,
            cv2.LINE_AA,
        )
    for _ in range(int(rng.integers(7, 12))):
        cx, cz = float(rng.uniform(-half_w + 0.5, half_w - 0.5)), float(rng.uniform(1.0, 3.2))
        w, h = float(rng.uniform(0.25, 0.8)), float(rng.uniform(0.25, 0.9))
        a, b = px(cx - w / 2, cz + h / 2), px(cx + w / 2, cz - h / 2)
        _poster(wall, rng, a[0], a[1], b[0], b[1])
    if distractors:
        skin = np.asarray(skin_rgb, float)
        for _ in range(3):  # face-sized skin ellipses on posters
            cx, cz = float(rng.uniform(-2.5, 2.5)), float(rng.uniform(1.1, 2.6))
            col = tuple(
                int(v)
                for v in np.clip(skin * rng.uniform(0.85, 1.1) + rng.uniform(-10, 10, 3), 0, 255)
            )
            cv2.ellipse(
                wall,
                px(cx, cz),
                (int(0.09 * ppm), int(0.12 * ppm)),
                0,
                0,
                360,
                col,
                -1,
                cv2.LINE_AA,
            )
        for _ in range(4):  # hand-sized patches
            cx, cz = float(rng.uniform(-2.5, 2.5)), float(rng.uniform(0.6, 2.4))
            col = tuple(int(v) for v in np.clip(skin * rng.uniform(0.85, 1.1), 0, 255))
            cv2.circle(wall, px(cx, cz), int(0.045 * ppm), col, -1, cv2.LINE_AA)

    floor_depth = 9.0
    floor = np.zeros((int(floor_depth * ppm), wall.shape[1], 3), np.uint8)
    fbase = np.asarray(
        _rand_colour(rng, [(120, 120, 125), (150, 120, 90), (90, 95, 110), (170, 165, 150)], 10),
        float,
    )
    floor[:] = fbase.astype(np.uint8)
    noise = rng.normal(0.0, 6.0, floor.shape[:2])[..., None]
    floor[:] = np.clip(floor.astype(float) + noise, 0, 255).astype(np.uint8)
    if rng.random() < 0.5:  # tiles
        step = int(0.5 * ppm)
        for i in range(0, floor.shape[0], step):
            cv2.line(floor, (0, i), (floor.shape[1], i), (60, 60, 60), 2)
        for j in range(0, floor.shape[1], step):
            cv2.line(floor, (j, 0), (j, floor.shape[0]), (60, 60, 60), 2)
    else:  # boards
        step = int(0.18 * ppm)
        for j in range(0, floor.shape[1], step):
            cv2.line(floor, (j, 0), (j, floor.shape[0]), tuple(int(v) for v in fbase * 0.6), 2)

    boxes = []
    for _ in range(int(rng.integers(2, 5))):
        side = 1.0 if rng.random() < 0.5 else -1.0
        x = side * float(rng.uniform(1.1, 2.6))
        w, dpt, h = (
            float(rng.uniform(0.3, 0.7)),
            float(rng.uniform(0.3, 0.5)),
            float(rng.uniform(0.3, 1.0)),
        )
        y1 = -float(rng.uniform(min(0.9, wall_distance - dpt - 0.05), wall_distance - dpt - 0.05))
        col = _rand_colour(rng)
        lab = _rand_colour(rng)
        boxes.append((x - w / 2, x + w / 2, y1 - dpt, y1, h, col, lab))
    if distractors:  # a cardboard box of skin-like colour
        x = float(rng.uniform(1.1, 1.8)) * (1 if rng.random() < 0.5 else -1)
        boxes.append((x - 0.25, x + 0.25, -0.9, -0.55, 0.45, (200, 160, 120), (170, 130, 95)))
    boxes.sort(key=lambda b: b[2])  # far (small y) first
    return Room(wall, floor, ppm, wall_distance, half_w, top, floor_depth, tuple(boxes))


def _plane_homography(view: View, origin, e_col, e_row, ppm):
    k = np.array([[view.fx, 0, view.cx], [0, view.fy, view.cy], [0, 0, 1]], dtype=np.float64)
    m = np.stack([view.R @ e_col / ppm, view.R @ e_row / ppm, view.R @ origin + view.t], axis=1)
    return k @ m


def render_room(view: View, room: Room) -> np.ndarray:
    """The room seen by an ideal pinhole ``view`` (RGB uint8, no body, no post-processing)."""
    size = (view.width, view.height)
    img = np.zeros((view.height, view.width, 3), np.uint8)
    img[:] = (128, 128, 128)
    hw = room.wall_half_width
    hf = _plane_homography(
        view,
        np.array([-hw, -room.wall_distance, 0.0]),
        np.array([1.0, 0, 0]),
        np.array([0, 1.0, 0]),
        room.ppm,
    )
    floor = cv2.warpPerspective(
        room.floor, hf, size, flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE
    )
    img[:] = floor
    hwall = _plane_homography(
        view,
        np.array([-hw, -room.wall_distance, room.wall_top]),
        np.array([1.0, 0, 0]),
        np.array([0, 0, -1.0]),
        room.ppm,
    )
    wall = cv2.warpPerspective(
        room.wall, hwall, size, flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE
    )
    # the wall covers what lies above its bottom edge (the floor line), the floor what lies below
    xs = np.array([-hw, hw])
    ends = np.stack([xs, np.full(2, -room.wall_distance), np.zeros(2)], -1) @ view.R.T + view.t
    u0, u1 = view.fx * ends[:, 0] / ends[:, 2] + view.cx
    v0, v1 = view.fy * ends[:, 1] / ends[:, 2] + view.cy
    uu = np.arange(view.width)
    v_line = v0 + (v1 - v0) * (uu - u0) / (u1 - u0)
    above = np.arange(view.height)[:, None] < v_line[None, :]
    np.copyto(img, wall, where=above[..., None])
    cam = -view.R.T @ view.t
    for x0, x1, y0, y1, h, col, lab in room.boxes:
        c = np.array(col, float)
        faces = [([(x0, y1, 0), (x1, y1, 0), (x1, y1, h), (x0, y1, h)], 1.0)]
        if cam[2] > h:
            faces.append(([(x0, y0, h), (x1, y0, h), (x1, y1, h), (x0, y1, h)], 1.12))
        if cam[0] > x1:
            faces.append(([(x1, y0, 0), (x1, y1, 0), (x1, y1, h), (x1, y0, h)], 0.75))
        elif cam[0] < x0:
            faces.append(([(x0, y0, 0), (x0, y1, 0), (x0, y1, h), (x0, y0, h)], 0.75))
        for pts, shade in faces:
            p = np.asarray(pts, float) @ view.R.T + view.t
            uv = np.stack(
                [view.fx * p[:, 0] / p[:, 2] + view.cx, view.fy * p[:, 1] / p[:, 2] + view.cy], -1
            )
            colour = tuple(int(v) for v in np.clip(c * shade, 0, 255))
            cv2.fillConvexPoly(img, np.rint(uv * 16).astype(np.int32), colour, cv2.LINE_AA, 4)
        # a label on the front face
        lx0, lx1 = x0 + 0.3 * (x1 - x0), x0 + 0.7 * (x1 - x0)
        p = (
            np.array(
                [(lx0, y1, 0.3 * h), (lx1, y1, 0.3 * h), (lx1, y1, 0.7 * h), (lx0, y1, 0.7 * h)]
            )
            @ view.R.T
            + view.t
        )
        uv = np.stack(
            [view.fx * p[:, 0] / p[:, 2] + view.cx, view.fy * p[:, 1] / p[:, 2] + view.cy], -1
        )
        cv2.fillConvexPoly(
            img, np.rint(uv * 16).astype(np.int32), tuple(int(v) for v in lab), cv2.LINE_AA, 4
        )
    return img
