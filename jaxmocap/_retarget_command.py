"""``jaxmocap retarget MOTION --out DIR``: a captured motion -> MMM -> a robot (paper B).

MOTION is converted into the Master Motor Map first, by the converter of its capture system:

* an MMM motion XML file (v2.0 or legacy): used as it is;
* ``tracked.npz`` of ``jaxmocap track``: :func:`retarget.tracker_to_mmm` (hands as TCP targets);
* a BVH file: :func:`retarget.bvh_to_mmm` with the skeleton map of its skeleton;
* C3D / Vicon CSV marker data: :func:`retarget.markers_to_mmm` (the MMM model fitted to the
  markers), anatomical landmarks carried from the static trial where the marker set needs them.

Then :func:`retarget.to_robot` maps it onto the robot and the result is interpolated to the
robot's control rate within its joint velocity limits.
"""

from __future__ import annotations

import pathlib

import numpy as np


# built-in marker set (jaxmocap.io) -> shipped MMM map (retarget) of the same capture system
MMM_MAP_FOR_MARKER_SET = {
    "bandai_bvh": "bvh_bandai",
    "ue_adl_vicon_csv": "markers_ue_adl",
    "ezc3d_vicon_c3d": "markers_ezc3d_vicon",
}


def _motion_file(path: str | pathlib.Path) -> pathlib.Path:
    path = pathlib.Path(path)
    if not path.exists():
        raise FileNotFoundError(f"motion file not found: {path}")
    return path


def motion_to_mmm(path: str | pathlib.Path, *, mmm_map: str | None = None, static: str | None = None):
    """Read a motion file of any supported capture system and convert it into an MMM motion."""
    import retarget

    from . import io

    path = _motion_file(path)
    suffix = path.suffix.lower()
    if suffix == ".xml":
        return retarget.read_mmm(path)
    if suffix == ".npz":
        try:
            data = np.load(path)
            theta, fps, joints = data["arm_angles"], float(data["fps"]), data["joints_left_cam"]
        except KeyError as e:
            raise ValueError(f"{path}: not a tracked.npz of `jaxmocap track` (no field {e})") from None
        except Exception as e:  # noqa: BLE001 - numpy raises many kinds for a broken archive
            raise ValueError(f"{path}: not a readable NPZ file ({type(e).__name__}: {e})") from None
        return retarget.tracker_to_mmm(theta, fps, points=joints, name=path.parent.name or "tracker")
    if suffix not in (".bvh", ".c3d", ".csv"):
        raise ValueError(f"{path}: unknown motion format {suffix!r}; use an MMM .xml, a tracked.npz, .bvh, .c3d or .csv")
    rec = io.read_motion(path)
    ms = io.find_marker_set(rec)
    name = mmm_map or MMM_MAP_FOR_MARKER_SET.get(ms.name)
    if name is None:
        raise ValueError(f"{path}: no shipped MMM map for its skeleton/marker set {ms.name!r} "
                         f"(shipped: {', '.join(retarget.list_mmm_maps())}); write one and pass --mmm-map FILE")  # fmt: skip
    if suffix == ".bvh":
        return retarget.bvh_to_mmm(io.to_project_frame(rec), name, name=path.stem)
    if ms.landmarks and any(io.resolve_name(rec.names, m) is None or
                            not np.isfinite(rec.positions[:, io.resolve_name(rec.names, m)]).any()
                            for m in ms.landmarks):  # fmt: skip
        from .io._marker_sets import _static_for

        rec = io.carry_landmarks(_static_for(rec, ms, static), rec, ms.landmarks)
    rec = io.to_project_frame(rec, forward_axis=ms.forward_axis)
    return retarget.markers_to_mmm(rec, name, name=path.stem).motion


def add_retarget_parser(sub) -> None:
    p = sub.add_parser(
        "retarget",
        help="map a captured motion through the MMM onto a robot",
        description="Convert a motion (MMM XML, tracked.npz of `jaxmocap track`, BVH, C3D or "
        "Vicon CSV) into the Master Motor Map and map it onto a robot by paper B's bounded "
        "Levenberg-Marquardt (or a baseline). Writes motion.mmm.xml, robot_trajectory.csv/.npz "
        "(frames, and interpolated to --rate within the joint velocity limits), errors.csv, "
        "figures (joint angles, errors, a stick video of the robot) and summary.json.",
    )
    p.add_argument("motion", help="motion file")
    p.add_argument("--out", required=True, help="output folder (must not exist unless --force)")
    p.add_argument("--robot", default="armar3b", help="'armar3b' or a URDF file (default: %(default)s)")
    p.add_argument("--map", dest="joint_map", help="joint map: shipped name or JSON file (needed for a URDF)")
    p.add_argument("--method", default="optimized", choices=("optimized", "one_to_one", "jacobian_transpose"),
                   help="paper B's optimisation or a baseline (default: %(default)s)")
    p.add_argument("--mmm-map", help="skeleton/marker map into the MMM (default: by the file's marker set)")
    p.add_argument("--static", help="static trial with the anatomical landmarks (marker data)")
    p.add_argument("--rate", type=float, default=100.0, help="robot control rate in Hz (default: %(default)s)")
    p.add_argument("--frames", type=int, help="use only the first N frames")
    p.add_argument("--no-video", action="store_true", help="skip the robot stick video")
    p.add_argument("--force", action="store_true", help="write into an existing output folder")
    p.set_defaults(func=run_retarget_command)


def run_retarget_command(args) -> int:
    import retarget

    from ._atomic import write_json
    from ._demo import _prepare

    if not args.rate > 0:
        raise ValueError(f"--rate must be positive, got {args.rate}")
    _motion_file(args.motion)  # before the progress line, which would say otherwise
    print(f"jaxmocap retarget: converting {args.motion} into the MMM ...", flush=True)
    motion = motion_to_mmm(args.motion, mmm_map=args.mmm_map, static=args.static)
    if args.frames is not None:
        if args.frames < 2:
            raise ValueError(f"--frames must be at least 2, got {args.frames}")
        n = args.frames
        motion = motion._replace(timestamps=motion.timestamps[:n], root_position=motion.root_position[:n],
                                 root_rotation=motion.root_rotation[:n], joint_angles=motion.joint_angles[:n],
                                 tcp_targets={k: v[:n] for k, v in motion.tcp_targets.items()})  # fmt: skip
    out = pathlib.Path(args.out)
    src = pathlib.Path(args.motion).resolve()
    if out.resolve() == src or src.parent == out.resolve() and src.name in _OUTPUT_NAMES:
        raise ValueError(f"--out {out} would overwrite the input {args.motion}")
    robot = load_robot(args.robot, args.joint_map)
    print(f"jaxmocap retarget: mapping {len(motion.timestamps)} frames onto {args.robot} ({args.method}; a "
          "first run compiles the solver, about 20 s here, later runs reuse it) ...", flush=True)  # fmt: skip
    result = retarget.to_robot(motion, robot, method=args.method)
    _prepare(out, args.force)
    summary = write_retarget_outputs(out, motion, result, robot, args.rate, video=not args.no_video)
    summary["robot"] = str(args.robot)
    summary["motion"] = str(args.motion)
    write_json(out / "summary.json", summary)
    print(f"jaxmocap retarget: {summary['frames']} frames onto {summary['robot']} ({args.method}) -> {out}")
    reach = 100 * summary["reachable_frac"]
    print(f"  TCP error mean {summary['tcp_err_mm_mean']:.1f} mm, max {summary['tcp_err_mm_max']:.1f} mm; "
          f"joint error {summary['joint_err_deg_mean']:.2f} deg (over the reachable frames, {reach:.0f} %)")
    if reach < 100:
        # a new user read "reachable 55 %" as a failure: say what it means and where the rest is
        print(f"  {100 - reach:.0f} % of the frames' hand targets (the human hand, scaled to the robot's arm) lie "
              "outside the robot's workspace within its joint limits; there the arm keeps the human posture and "
              "gets as close as it can (per-frame errors and flags: errors.csv, robot_trajectory.npz)")
    return 0


_OUTPUT_NAMES = ("motion.mmm.xml", "robot_trajectory.csv", "robot_trajectory.npz", "errors.csv", "summary.json")


def load_robot(robot: str, joint_map: str | None):
    """The :class:`retarget.RobotModel` of ``--robot`` (``armar3b`` or a URDF) and ``--map``."""
    import kinematics
    import retarget

    if robot == "armar3b":
        return retarget.robot_model(joint_map or "armar3b")
    path = pathlib.Path(robot)
    if not path.is_file():
        raise FileNotFoundError(f"--robot {robot!r} is neither 'armar3b' nor a URDF file")
    if joint_map is None:
        raise ValueError(f"--robot {robot}: a URDF robot needs --map (a shipped joint map "
                         f"{', '.join(retarget.list_joint_maps())} or a JSON file)")  # fmt: skip
    return retarget.robot_model(joint_map, kinematics.tree_from_urdf(path))


def _control_trajectory(result, tree, rate: float) -> tuple[np.ndarray, np.ndarray]:
    """The robot trajectory resampled to the control ``rate`` within the joint limits."""
    import retarget

    t = np.asarray(result.timestamps, np.float64)
    if len(t) < 2:
        return t, np.asarray(result.q)
    traj = retarget.interpolate_trajectory(t, result.q, rate, np.asarray(tree.velocity_limits),
                                           lower=np.asarray(tree.lower), upper=np.asarray(tree.upper))  # fmt: skip
    return np.asarray(traj.times), np.asarray(traj.q)


def _video_samples(result) -> tuple[np.ndarray, float, np.ndarray]:
    """Postures, frame rate and TCP targets of the robot video: at most ~30 frames per second."""
    t = np.asarray(result.timestamps, np.float64)
    fps = 1.0 / float(np.median(np.diff(t))) if len(t) >= 2 else 30.0
    step = max(1, int(round(fps / 30.0)))
    return np.asarray(result.q)[::step], fps / step, np.asarray(result.targets)[::step]


def warm_retarget_outputs(result, robot, rate: float) -> None:
    """Run the JAX parts of :func:`write_retarget_outputs` (the control-rate resampling, the video's
    forward kinematics) and write nothing: compiles them, e.g. in a thread while other work runs."""
    import kinematics as kin

    _control_trajectory(result, robot.tree, rate)
    np.asarray(kin.forward_kinematics(robot.tree, np.asarray(_video_samples(result)[0], np.float64)))


def write_retarget_outputs(out: pathlib.Path, motion, result, robot, rate: float, *, video: bool = True) -> dict:
    """Write the MMM motion, the robot trajectory (frames and at ``rate``), errors and figures."""
    import retarget

    from . import _plots
    from ._robot_video import write_robot_video

    retarget.write_mmm(motion, out / "motion.mmm.xml", overwrite=True)
    names = list(result.joint_names)
    t = np.asarray(result.timestamps, np.float64)
    tree = robot.tree
    t_ctrl, q_ctrl = _control_trajectory(result, tree, rate)
    from ._atomic import atomic_path

    with atomic_path(out / "robot_trajectory.npz") as tmp:
        np.savez(tmp, joint_names=np.asarray(names), t=t, q=result.q, t_control=t_ctrl,
             q_control=q_ctrl, tcp=result.tcp, targets=result.targets, tcp_error=result.tcp_error,
                 joint_error=result.joint_error, reachable=result.reachable)  # fmt: skip
    with atomic_path(out / "robot_trajectory.csv") as tmp:
        np.savetxt(tmp, np.column_stack([t_ctrl, q_ctrl]), delimiter=",",
                   header=",".join(["time_s", *names]), comments="", fmt="%.17g")  # fmt: skip
    arms = list(result.arm_names)
    err_header = ["time_s"] + [f"{a}_tcp_err_m" for a in arms] + [f"{a}_joint_err_rad" for a in arms] + \
        [f"{a}_reachable" for a in arms]  # fmt: skip
    with atomic_path(out / "errors.csv") as tmp:
        np.savetxt(tmp, np.column_stack([t, result.tcp_error, result.joint_error, result.reachable]),
                   delimiter=",", header=",".join(err_header), comments="", fmt="%.6g")  # fmt: skip
    figs = out / "figures"
    figs.mkdir(exist_ok=True)
    _plots.plot_retarget_errors(figs / "retarget_errors.png", result)
    # the arm that moves most (paper B Fig. 5 shows one arm)
    arm = max(range(len(robot.arms)), key=lambda a: float(np.ptp(result.q[:, list(robot.arms[a].joint_index)], 0).sum()))
    _plots.plot_retarget_joints(figs / "retarget_joints.png", result, robot.arms[arm].joint_index,
                                title=f"{arms[arm]} arm: human (MMM, mapped) and robot")  # fmt: skip
    if video:
        qs, fps, points = _video_samples(result)
        write_robot_video(figs / "robot.mp4", tree, qs, fps, points=points)
    reach = np.asarray(result.reachable)
    tcp_mm = 1000 * np.asarray(result.tcp_error)
    jdeg = np.degrees(np.asarray(result.joint_error))
    ok = reach if reach.any() else np.ones_like(reach)
    return {
        "robot": tree.name, "method": result.method, "frames": int(len(t)),
        "tcp_err_mm_mean": float(tcp_mm[ok].mean()), "tcp_err_mm_max": float(tcp_mm[ok].max()),
        "joint_err_deg_mean": float(jdeg[ok].mean()), "reachable_frac": float(reach.mean()),
        "control_rate_hz": rate, "control_samples": int(len(t_ctrl)),
    }  # fmt: skip
