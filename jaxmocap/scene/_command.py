"""``jaxmocap render``: a synthetic stereo recording of a motion (file or built-in)."""

from __future__ import annotations

import argparse
import math
import os
import time

from ._body import MISMATCH_LEVELS
from ._motions import BUILTIN_MOTIONS, BUILTIN_PREFIX, is_builtin


def add_render_parser(subparsers) -> argparse.ArgumentParser:
    """Register the ``render`` subcommand on an ``argparse`` subparsers object."""
    builtins = ", ".join(BUILTIN_PREFIX + n for n in BUILTIN_MOTIONS)
    p = subparsers.add_parser(
        "render",
        help="render a synthetic stereo recording (with ground truth) of a motion",
        description="Render 640x480 stereo images of a person performing a motion, seen by an "
        "ARMAR-like head (baseline 90 mm, 60 deg field of view) from 1.5-2.5 m, and write a "
        "recording folder: calib.yaml, left/ and right/ PNGs (or mp4), gt.npz (ground truth of the "
        f"generator's own body) and scene.json. Built-in motions: {builtins}.",
    )
    p.add_argument(
        "--motion",
        required=True,
        metavar="FILE|builtin:NAME",
        help="a BVH, C3D or Vicon CSV file, or a built-in motion",
    )
    p.add_argument(
        "--out", required=True, metavar="DIR", help="output folder (must not exist or be empty)"
    )
    p.add_argument(
        "--frames", type=int, metavar="N", help="number of frames (default: the whole motion)"
    )
    p.add_argument(
        "--fps", type=float, metavar="F", help="frame rate (default: the file's; 30 for built-ins)"
    )
    p.add_argument(
        "--mismatch",
        choices=tuple(MISMATCH_LEVELS),
        default="none",
        help="body mismatch against the tracker's model (default: %(default)s)",
    )
    p.add_argument("--seed", type=int, default=0, help="random seed (default: %(default)s)")
    p.add_argument("--short-sleeves", action="store_true", help="short sleeves (bare forearms)")
    p.add_argument(
        "--distractors", action="store_true", help="skin-coloured objects in the background"
    )
    p.add_argument(
        "--motion-blur", action="store_true", help="motion blur (3 sub-frames per frame)"
    )
    p.add_argument(
        "--distance",
        type=float,
        metavar="M",
        help="rig to person in metres (default: 1.7-2.3 by seed)",
    )
    p.add_argument(
        "--height",
        type=float,
        metavar="M",
        help="body height in metres (default: 1.75 / from the file)",
    )
    p.add_argument(
        "--marker-set",
        metavar="NAME|FILE",
        help="marker-set mapping of a mocap file (default: picked from the file's names)",
    )
    p.add_argument(
        "--fault",
        action="append",
        default=[],
        metavar="KIND:START[:STOP][,key=value]",
        help="inject a fault into frames START..STOP-1 (repeatable): hide_hand (key hand=left|"
        "right|both), leave_view, black, saturated, lighting_step (keys gain=, offset=; no STOP: "
        "to the end); e.g. hide_hand:15:25,hand=right",
    )
    p.add_argument("--video", action="store_true", help="write left.mp4/right.mp4 instead of PNGs")
    p.add_argument(
        "--force",
        action="store_true",
        help="replace the recording in an existing, non-empty folder (calib.yaml, left/ right/ "
        "frames, mp4s, gt.npz, scene.json; other files in it are kept)",
    )
    p.set_defaults(func=run_render)
    return p


def run_render(args) -> int:
    """Run ``jaxmocap render``; bad input raises ValueError, FileNotFoundError, FileExistsError."""
    from ._faults import parse_fault
    from ._generate import SceneConfig, render_recording

    motion = args.motion
    if not is_builtin(motion) and not os.path.exists(motion):
        raise FileNotFoundError(f"motion file not found: {motion} (or use builtin:NAME)")
    if args.frames is not None and args.frames < 1:
        raise ValueError(f"--frames must be at least 1, got {args.frames}")
    if args.fps is not None and not (math.isfinite(args.fps) and args.fps > 0):
        raise ValueError(f"--fps must be positive, got {args.fps}")
    if args.distance is not None and not (1.0 <= args.distance <= 4.0):
        raise ValueError(f"--distance must be between 1.0 and 4.0 m, got {args.distance}")
    config = SceneConfig(
        mismatch=args.mismatch,
        seed=args.seed,
        short_sleeves=args.short_sleeves,
        distractors=args.distractors,
        motion_blur=args.motion_blur,
        distance=args.distance,
        height=getattr(args, "height", None),
        faults=tuple(parse_fault(f) for f in getattr(args, "fault", None) or ()),
    )
    t0 = time.perf_counter()
    summary = render_recording(
        motion,
        args.out,
        config,
        num_frames=args.frames,
        fps=args.fps,
        video=args.video,
        force=args.force,
        marker_set=getattr(args, "marker_set", None),
    )
    total = time.perf_counter() - t0
    rate = (
        summary.num_frames / summary.render_seconds if summary.render_seconds > 0 else float("inf")
    )
    print(
        f"jaxmocap render: wrote {summary.num_frames} stereo frames at {summary.fps:g} fps to "
        f"{summary.out} (rendering {rate:.1f} stereo frames/s, {total:.1f} s in all)"
    )
    return 0
