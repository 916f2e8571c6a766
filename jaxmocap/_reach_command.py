"""``jaxmocap reach --out DIR``: active 3-D vision and reaching on ARMAR-IIIb (deliverable 1.2).

Scene -> gaze (head and eyes fixate the object) -> triangulation in the base frame while the head
moves -> a DMP reach learned from one demonstration, sent to the object -> arm IK -> power grasp.
"""

from __future__ import annotations

import pathlib


def add_reach_parser(sub) -> None:
    p = sub.add_parser(
        "reach",
        help="see an object with the robot's eyes and reach for it",
        description="Render a table scene seen by ARMAR-IIIb's eyes, fixate and triangulate the "
        "coloured object while the head moves, instantiate a reaching DMP (learned from one "
        "demonstration) with the estimated position, execute it by arm IK and close the hand. "
        "Writes trajectory.csv/.npz, reach.png, reach.mp4 and summary.json to --out.",
    )
    p.add_argument("--out", required=True, help="output folder (must not exist unless --force)")
    p.add_argument("--quick", action="store_true", help="fewer frames and waypoints")
    p.add_argument("--seed", type=int, default=0, help="scene seed (default: %(default)s)")
    p.add_argument("--arm", choices=("right", "left"), default="right")
    p.add_argument("--object", nargs=3, type=float, metavar=("X", "Y", "Z"),
                   help="object centre in the robot base frame, m (default: random within reach)")
    p.add_argument("--demo", help="UE-ADL Vicon CSV of a human reach (default: a generated minimum-jerk reach)")
    p.add_argument("--object-model", help="object colour model JSON (default: a red ball)")
    p.add_argument("--no-video", action="store_true", help="skip reach.mp4")
    p.add_argument("--force", action="store_true", help="write into an existing output folder")
    p.set_defaults(func=run_reach_command)


def run_reach_command(args) -> int:
    from ._atomic import write_json
    from ._demo import _prepare
    from .reaching import read_object_model, run_reach

    if args.demo is not None and not pathlib.Path(args.demo).is_file():
        raise FileNotFoundError(f"--demo: no such file: {args.demo}")
    model = read_object_model(args.object_model) if args.object_model else None
    out = pathlib.Path(args.out)
    _prepare(out, args.force)
    summary = run_reach(out, quick=args.quick, seed=args.seed, arm=args.arm, object_position=args.object,
                        demo=args.demo, object_model=model, overwrite=args.force, video=not args.no_video)  # fmt: skip
    print(f"jaxmocap reach -> {out}")
    for line in summary.get("messages", []):
        print(f"  {line}")
    keys = [k for k in ("estimate_error_mm", "final_tcp_error_to_object_mm", "grasp_triggered") if k in summary]
    print("  " + ", ".join(f"{k} {summary[k]:.3g}" if isinstance(summary[k], float) else f"{k} {summary[k]}"
                           for k in keys))  # fmt: skip
    if not (out / "summary.json").is_file():
        write_json(out / "summary.json", summary, default=str)
    return 0
