"""``jaxmocap track RECORDING_DIR --out DIR``: markerless capture of both arms from a recording."""

from __future__ import annotations

import pathlib


def _rgb(text: str):
    parts = text.split(",")
    try:
        vals = [int(p) for p in parts]
    except ValueError:
        vals = []
    if len(vals) != 3 or not all(0 <= v <= 255 for v in vals):
        raise ValueError(f"colour must be R,G,B with values 0-255, got {text!r}")
    return vals


def add_track_parser(sub) -> None:
    p = sub.add_parser(
        "track",
        help="track both arms in a stereo recording folder",
        description="Track head, hands and both arms (Azad et al. 2008) in a recording folder "
        "(calib.yaml + left/ right/ PNGs or left.mp4/right.mp4). Writes tracked.csv, tracked.npz "
        "and summary.json (with errors against gt.npz when the recording has ground truth).",
    )
    p.add_argument("recording", help="recording folder")
    p.add_argument("--out", required=True, help="output folder (must not exist unless --force)")
    p.add_argument("--shirt-rgb", type=_rgb, help="shirt colour R,G,B (default: from scene.json)")
    p.add_argument("--skin-rgb", type=_rgb, help="skin colour R,G,B (default: scene.json or a broad model)")
    p.add_argument("--particles", type=int, default=150, help="particles per arm (default: %(default)s)")
    p.add_argument("--frames", type=int, help="track only the first N frames")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--force", action="store_true", help="write into an existing output folder")
    p.set_defaults(func=run_track)


def run_track(args) -> int:
    import jax.random as jr

    from ._atomic import write_json
    from ._capture import _model_for_recording, track
    from ._demo import _prepare, _tracking_errors, _write_tracking
    from ._recording import open_recording
    from .tracker import TrackerConfig

    if args.particles < 2:
        raise ValueError(f"--particles must be at least 2, got {args.particles}")
    rec = open_recording(args.recording)
    out = pathlib.Path(args.out)
    if out.resolve() == rec.path.resolve():
        raise ValueError("--out must not be the recording folder (outputs never overwrite inputs)")
    model = _model_for_recording(rec, args.shirt_rgb, TrackerConfig(num_particles=args.particles), args.skin_rgb)
    _prepare(out, args.force)  # only after every input check: a failed call leaves no folder behind
    res = track(rec, model, key=jr.key(args.seed), progress=True, stop=args.frames)
    _write_tracking(out, res)
    summary = {"recording": str(rec.path), "frames": int(res.arm_angles.shape[0]),
               "unreliable_frac": res.unreliable.mean(axis=0).tolist()}  # fmt: skip
    if rec.ground_truth is not None:
        from ._recording import GroundTruth

        gt = rec.ground_truth
        n = res.joints.shape[0]
        gt = GroundTruth(gt.fps, gt.joint_names, gt.joints_left_cam[:n], gt.arm_angles[:n],
                         gt.shoulder_offsets[:n], gt.hand_visible[:n])  # fmt: skip
        summary["errors"] = {k: v for k, v in _tracking_errors(res, gt).items() if not k.endswith("per_frame")}
    write_json(out / "summary.json", summary)
    print(f"jaxmocap track: {summary['frames']} frames -> {out}")
    if "errors" in summary:
        e = summary["errors"]
        print(f"  elbow {e['elbow_err_mm_mean']:.1f} mm, hand {e['hand_err_mm_mean']:.1f} mm, fail {100 * e['fail_frac']:.1f} %")
    return 0
