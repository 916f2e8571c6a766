"""``jaxmocap live``: online capture from two cameras (or two videos), frame by frame.

Each stereo pair goes through the compiled online step (:func:`jaxmocap.online_step`) as soon as
it is grabbed. Results can be streamed as UDP datagrams (the format of :mod:`retarget`'s stream, one
frame per datagram, to a process on this machine, e.g. ``retarget``'s receiver feeding a robot) and
written to a CSV file. The values of one frame, in this order (metres, radians, left camera frame):

    arm angles theta1..theta4 of the left then right arm (8), shoulder, elbow and hand of the left
    then right arm (18), hand-measured flags left, right (2), head (3)
"""

from __future__ import annotations

import os
import pathlib
import time
from collections.abc import Iterator

import numpy as np


LIVE_FIELDS = (
    [f"{arm}_theta{j + 1}_rad" for arm in ("left", "right") for j in range(4)]
    + [f"{arm}_{joint}_{c}_m" for arm in ("left", "right") for joint in ("shoulder", "elbow", "hand") for c in "xyz"]
    + ["left_hand_measured", "right_hand_measured"]
    + [f"head_{c}_m" for c in "xyz"]
)
"""Names of the values of one live frame (UDP datagram and CSV column order)."""


def frame_values(out) -> np.ndarray:
    """The :data:`LIVE_FIELDS` vector of one :class:`jaxmocap.CaptureFrame` (float64)."""
    pts = np.stack([np.asarray(out.shoulders), np.asarray(out.elbows), np.asarray(out.hands)], axis=1)  # (2, 3, 3)
    return np.concatenate([
        np.asarray(out.arm_angles, np.float64).ravel(), pts.astype(np.float64).ravel(),
        np.asarray(out.hands_measured, np.float64).ravel(), np.asarray(out.head, np.float64).ravel(),
    ])  # fmt: skip


def _open_source(src: str, side: str):
    import cv2

    if src.isdigit():
        cap = cv2.VideoCapture(int(src))
        what = f"camera {src}"
    else:
        if not os.path.exists(src):
            raise FileNotFoundError(f"--{side}: no such video file: {src}")
        cap = cv2.VideoCapture(src)
        what = src
    if not cap.isOpened():
        raise ValueError(f"--{side}: cannot open {what} (not a camera index or a video OpenCV can read)")
    return cap, what


def stereo_frames(left: str, right: str, size: tuple[int, int]) -> Iterator[tuple[np.ndarray, np.ndarray]]:
    """RGB pairs from two OpenCV sources until either ends; each frame checked against ``size``."""
    import cv2

    caps = [_open_source(left, "left"), _open_source(right, "right")]
    try:
        k = 0
        while True:
            imgs = []
            for (cap, what), side in zip(caps, ("left", "right")):
                ok, bgr = cap.read()
                if not ok:
                    if k == 0:
                        raise ValueError(f"--{side}: {what} delivered no frame (unreadable or empty video)")
                    return
                if (bgr.shape[1], bgr.shape[0]) != size:
                    raise ValueError(f"--{side}: frame {k} of {what} is {bgr.shape[1]}x{bgr.shape[0]}, "
                                     f"the calibration says {size[0]}x{size[1]}")  # fmt: skip
                imgs.append(cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB))
            yield imgs[0], imgs[1]
            k += 1
    finally:
        for cap, _ in caps:
            cap.release()


def run_live(left: str, right: str, calib: str, *, shirt_rgb, skin_rgb=None, particles: int = 150,
             udp_port: int | None = None, csv_path: str | None = None, max_frames: int | None = None,
             seed: int = 0, force: bool = False, report=print) -> dict:  # fmt: skip
    """Track two live sources online; returns timing statistics.

    Args:
        left, right: camera index (``"0"``) or video path, each.
        calib: stereo calibration (OpenCV FileStorage YAML, see :mod:`jaxmocap.cameras`).
        shirt_rgb: the subject's shirt colour (R, G, B).
        udp_port: stream each frame's :data:`LIVE_FIELDS` to this port on 127.0.0.1.
        csv_path: also write every frame to this CSV (refused if it exists, unless ``force``);
            written under a temporary name and renamed when the run ends.
        max_frames: stop after this many frames.
    """
    import jax
    import jax.random as jr

    from ._capture import CaptureModel, capture_init, online_step
    from .cameras import read_stereo_calibration
    from .tracker import TrackerConfig

    rig = read_stereo_calibration(calib)
    size = (rig.left.width, rig.left.height)
    if particles < 2:
        raise ValueError(f"--particles must be at least 2, got {particles}")
    csv_final = None
    if csv_path is not None:
        csv_final = pathlib.Path(csv_path)
        if csv_final.exists() and not force:
            raise FileExistsError(f"{csv_final} exists (use --force to replace it)")
        for src in (left, right, calib):
            if os.path.exists(src) and csv_final.resolve() == pathlib.Path(src).resolve():
                raise ValueError(f"--csv {csv_final} is an input file (outputs never overwrite inputs)")
    model = CaptureModel.create(rig, shirt_rgb=shirt_rgb, skin_rgb=skin_rgb,
                                config=TrackerConfig(num_particles=particles))  # fmt: skip
    init = jax.jit(capture_init)
    step = online_step(model)
    key = jr.key(seed)
    sender = None
    if udp_port is not None:
        from retarget import UdpSender

        sender = UdpSender(udp_port)
    rows, times = [], []
    state = None
    frames = stereo_frames(left, right, size)
    t_start = time.perf_counter()
    compile_s = 0.0
    try:
        for k, (l_img, r_img) in enumerate(frames):
            if max_frames is not None and k >= max_frames:
                break
            t0 = time.perf_counter()
            if state is None:
                state = init(model, l_img, r_img, key=jr.fold_in(key, 2**31 - 1))
            state, out = step(state, l_img, r_img, key, k)
            values = frame_values(jax.device_get(out))
            dt = time.perf_counter() - t0
            if k == 0:
                compile_s = dt
            else:
                times.append(dt)
            if sender is not None:
                sender.send(values, timestamp=time.time(), seq=k)
            rows.append(values)
            if k % 30 == 29 and times:
                report(f"frame {k + 1}: {1.0 / np.median(times[-30:]):.1f} fps")
    finally:
        if sender is not None:
            sender.close()
        if csv_final is not None and rows:
            tmp = csv_final.with_name(csv_final.name + ".part")
            _write_csv(tmp, rows)
            os.replace(tmp, csv_final)
    if not rows:
        raise ValueError("no stereo frame was read")
    wall = time.perf_counter() - t_start
    stats = {
        "frames": len(rows),
        "compile_s": compile_s,
        "ms_per_frame_median": float(np.median(times) * 1000) if times else float("nan"),
        "fps": float(1.0 / np.median(times)) if times else float("nan"),
        "wall_s": wall,
    }
    return stats


def _write_csv(path: pathlib.Path, rows: list[np.ndarray]) -> None:
    data = np.concatenate([np.arange(len(rows))[:, None], np.asarray(rows)], axis=1)
    np.savetxt(path, data, delimiter=",", header="frame," + ",".join(LIVE_FIELDS), comments="", fmt="%.6g")


def add_live_parser(sub) -> None:
    from ._track_command import _rgb

    p = sub.add_parser(
        "live",
        help="track online from two cameras or two videos",
        description="Online capture: grab stereo pairs from two OpenCV sources (camera indices "
        "such as 0 and 1, or two video files), track head, hands and both arms frame by frame, "
        "print the rate, and optionally stream each frame over UDP to 127.0.0.1:PORT and/or write "
        "a CSV. Stops at the end of a video, after --max-frames, or on Ctrl-C.",
    )
    p.add_argument("--left", required=True, metavar="SRC", help="left camera index or video file")
    p.add_argument("--right", required=True, metavar="SRC", help="right camera index or video file")
    p.add_argument("--calib", required=True, metavar="FILE", help="stereo calibration (OpenCV YAML)")
    p.add_argument("--shirt-rgb", required=True, type=_rgb, help="shirt colour R,G,B")
    p.add_argument("--skin-rgb", type=_rgb, help="skin colour R,G,B (default: a broad skin model)")
    p.add_argument("--particles", type=int, default=150, help="particles per arm (default: %(default)s)")
    p.add_argument("--udp-port", type=int, help="stream frames to 127.0.0.1:PORT")
    p.add_argument("--csv", help="write the frames to this CSV file")
    p.add_argument("--max-frames", type=int, help="stop after N frames")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--force", action="store_true", help="replace an existing --csv file")
    p.set_defaults(func=_run)


def _run(args) -> int:
    stats = run_live(args.left, args.right, args.calib, shirt_rgb=args.shirt_rgb, skin_rgb=args.skin_rgb,
                     particles=args.particles, udp_port=args.udp_port, csv_path=args.csv,
                     max_frames=args.max_frames, seed=args.seed, force=args.force)  # fmt: skip
    print(f"jaxmocap live: {stats['frames']} frames, {stats['fps']:.1f} fps "
          f"({stats['ms_per_frame_median']:.1f} ms/frame; first frame incl. compile {stats['compile_s']:.1f} s)")  # fmt: skip
    return 0
