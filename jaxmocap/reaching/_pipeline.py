"""The reaching stage end to end: scene -> gaze -> estimate -> DMP -> IK -> grasp (:func:`run_reach`).

Frames are rendered from the robot's eyes at the current joint state (:func:`render_stereo`), the
object is segmented in both and triangulated in the base frame (:func:`locate_object`), and the
closed gaze loop (:func:`gaze_step`) turns head and eyes towards it; while it has not been seen the
head scans the table (fixating a fixed list of table points in turn). Once the object is fixated
(measured image error below 1 pixel in both eyes for ``settle_frames`` frames) the mean of those
frames' estimates instantiates the reaching DMP (:func:`plan_reach`); the arm executes it while
the eyes keep tracking, and the hand closes when the arm has reached its final configuration.
"""

from __future__ import annotations

import csv
import json
import pathlib
import time

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from kinematics import Armar3b, armar3b, forward_kinematics

from .._atomic import atomic_paths
from ._eyes import EyeCalibration, eye_calibration, eye_rig, with_head
from ._gaze import GazeConfig, GazeState, fixation_errors, gaze_step
from ._reach import (
    ReachArm,
    ReachConfig,
    arm_tcp_in_base,
    closest_reachable,
    learn_reach_dmp,
    minimum_jerk_demo,
    plan_reach,
    reach_arm,
)
from ._render import StickCamera, compose_frame, draw_robot, plot_reach, write_video
from ._scene import make_table_scene, render_stereo
from ._segment import ObjectModel, default_object_model, locate_object


REST_POSTURE = {  # arm hanging in front of the body, elbow bent (rad)
    "right": (-0.45, 0.15, 0.0, -1.5, 1.2, 0.0, 0.0),
    "left": (-0.45, -0.15, 0.0, -1.5, -1.2, 0.0, 0.0),
}
DEMO_GOAL = {"right": (0.22, 0.55, 1.06), "left": (-0.22, 0.55, 1.06)}
"""Goal of the generated demonstration (base frame, m)."""
SEARCH_POINTS = (
    (0.15, 0.65, 1.0), (-0.2, 0.6, 1.0), (0.45, 0.6, 1.0), (0.15, 0.95, 1.0), (-0.3, 0.95, 1.0),
    (0.5, 0.95, 1.0), (0.15, 0.45, 1.0),
)  # fmt: skip
"""Table points the head fixates in turn while the object has not been seen."""
OUTPUT_FILES = ("trajectory.csv", "trajectory.npz", "reach.png", "reach.mp4", "summary.json")


def rest_configuration(robot: Armar3b, dtype=None) -> jax.Array:
    """Full configuration with both arms at :data:`REST_POSTURE`, torso and head at 0."""
    q = np.zeros(robot.num_joints)
    for side in ("left", "right"):
        q[list(robot.group(f"{side}_arm"))] = REST_POSTURE[side]
    q = jnp.asarray(q, dtype or robot.tree.origins.dtype)
    return jnp.clip(q, robot.tree.lower, robot.tree.upper)


def default_demonstration(arm: ReachArm, q_rest) -> tuple[np.ndarray, np.ndarray]:
    """The generated human-like demonstration from the rest posture's grasp centre to
    :data:`DEMO_GOAL` (:func:`minimum_jerk_demo`)."""
    start = np.asarray(_tcps(arm, jnp.asarray(q_rest)[jnp.asarray(arm.joint_index)][None]))[0]
    return minimum_jerk_demo(start, np.asarray(DEMO_GOAL[arm.side]))


def sample_reachable_positions(arm: ReachArm, num: int, *, seed: int = 0, margin: float = 0.001) -> np.ndarray:
    """``num`` object centres on the table in front of the arm that its grasp centre reaches.

    Candidates are drawn uniformly from a box in front of the arm (x within 0..0.42 m to its side,
    y 0.40..0.62 m forward, z 1.0..1.15 m) and kept when the bounded position IK of
    :func:`closest_reachable` gets within ``margin`` of them.
    """
    rng = np.random.default_rng(seed)
    sign = 1.0 if arm.side == "right" else -1.0
    fn = jax.jit(jax.vmap(lambda g: closest_reachable(arm, g, arm.ready)[2]))
    out = []
    while sum(len(o) for o in out) < num:
        c = np.stack([sign * rng.uniform(0.0, 0.42, 4 * num), rng.uniform(0.40, 0.62, 4 * num),
                      rng.uniform(1.0, 1.15, 4 * num)], 1)  # fmt: skip
        d = np.asarray(fn(jnp.asarray(c)))
        out.append(c[d <= margin])
    return np.concatenate(out)[:num]


@eqx.filter_jit
def _perceive_and_gaze(robot, q, state, images, model, cal, config, dt, search_point):
    qh = with_head(robot, q, state.head)
    est = locate_object(robot, qh, images, model, cal, fallback=state.estimate)
    new, info = gaze_step(robot, q, state, est.detections.centroid, est.seen, dt, cal, config, search_point,
                          est.position)  # fmt: skip
    return new, info, est


_rig_jit = eqx.filter_jit(eye_rig)
_fixation_errors_jit = eqx.filter_jit(fixation_errors)


@eqx.filter_jit
def _tcps(arm, q_arm):
    return jax.vmap(lambda q: arm_tcp_in_base(arm, q))(q_arm)


@eqx.filter_jit
def _plan(arm, reach_dmp, q0, goal, config):
    return plan_reach(arm, reach_dmp, q0, goal, config)


def _check_out_dir(out_dir, overwrite: bool) -> pathlib.Path:
    out = pathlib.Path(out_dir)
    if out.exists() and not out.is_dir():
        raise NotADirectoryError(f"{out} exists and is not a directory")
    out.mkdir(parents=True, exist_ok=True)
    existing = [f for f in OUTPUT_FILES if (out / f).exists()]
    if existing and not overwrite:
        raise FileExistsError(f"{out} already holds {existing}; choose another folder or pass overwrite=True")
    return out


def run_reach(
    out_dir,
    *,
    quick: bool = False,
    seed: int = 0,
    object_position=None,
    arm: str = "right",
    demo=None,
    object_model: ObjectModel | None = None,
    scene_object: bool = True,
    calibration: EyeCalibration | None = None,
    gaze_config: GazeConfig = GazeConfig(),
    reach_config: ReachConfig | None = None,
    overwrite: bool = False,
    video: bool = True,
) -> dict:
    """Run the reaching stage and write its outputs (module docstring).

    Args:
        out_dir: output folder (created); gets ``trajectory.csv`` / ``.npz``, ``reach.png``,
            ``reach.mp4`` and ``summary.json``. Existing outputs are never replaced unless
            ``overwrite``.
        quick: fewer frames and waypoints (a short run for tests and smoke checks).
        seed: seed of the scene (clutter, object position when not given, start head, noise).
        object_position: true object centre (3,) in the base frame (default: a random reachable
            one).
        arm: ``"right"`` or ``"left"``.
        demo: a UE-ADL Vicon CSV of a human reach (mapped with
            :func:`human_reach_demonstration`), or None for the generated minimum-jerk demo.
        object_model: the colour/size model of the object (default red ball).
        scene_object: False renders the scene without the object (the never-seen case).
        calibration: eye calibration.
        gaze_config: gaze settings.
        reach_config: reach settings (default: 50 waypoints, 30 when ``quick``).
        overwrite: replace existing outputs.
        video: write the mp4.

    Returns:
        A summary dict (also written as ``summary.json``): true and estimated object position,
        estimate error, gaze error, reachability, final TCP error, grasp trigger, messages.
    """
    out = _check_out_dir(out_dir, overwrite)
    t_start = time.perf_counter()
    robot = armar3b()
    dtype = robot.tree.origins.dtype
    cal = calibration if calibration is not None else eye_calibration(dtype=dtype)
    model = object_model if object_model is not None else default_object_model()
    rc = reach_config if reach_config is not None else ReachConfig(arm=arm, num_steps=30 if quick else 50)
    if rc.arm != arm:
        raise ValueError(f"reach_config.arm {rc.arm!r} differs from arm={arm!r}")
    q = rest_configuration(robot, dtype)
    rarm = reach_arm(robot, q, arm)
    idx = jnp.asarray(rarm.joint_index)
    if demo is None:
        t_demo, y_demo = default_demonstration(rarm, q)
        demo_name = "generated minimum-jerk reach"
    else:
        from ._demo import human_reach_demonstration

        start = np.asarray(_tcps(rarm, q[idx][None]))[0]
        t_demo, y_demo = human_reach_demonstration(demo, start, float(rarm.kin.length), side=arm)
        demo_name = f"human reach {pathlib.Path(demo).name}"
    reach_dmp = learn_reach_dmp(t_demo, y_demo)

    rng = np.random.default_rng(seed)
    if object_position is None:
        obj = sample_reachable_positions(rarm, 1, seed=seed)[0]
    else:
        obj = np.asarray(object_position, np.float64)
        if obj.shape != (3,) or not np.all(np.isfinite(obj)):
            raise ValueError(f"object_position must be a finite (3,) point in metres; got {object_position!r}")
    scene = make_table_scene(obj if scene_object else None, seed=seed, radius=float(model.radius),
                             table_height=None if scene_object else float(obj[2] - model.radius))  # fmt: skip
    messages: list[str] = []

    tau = float(reach_dmp.tau) if rc.tau is None else rc.tau
    dt = tau / (rc.num_steps - 1)
    dt_arr = jnp.asarray(dt, dtype)
    search = np.asarray(SEARCH_POINTS, np.float64)
    # start looking roughly at the table's middle: neck pitched down, then random head motion
    head0 = np.array([-0.35, 0.0, 0.0, -0.35, 0.35, 0.0, 0.0]) + rng.uniform(-0.15, 0.15, 7) * np.array(
        [1, 0.3, 1, 1, 1, 1, 1])  # fmt: skip
    lo = np.asarray(robot.tree.lower)[list(robot.head)]
    hi = np.asarray(robot.tree.upper)[list(robot.head)]
    head0 = np.clip(head0, lo, hi)
    state = GazeState(head=jnp.asarray(head0, dtype), estimate=jnp.zeros(3, dtype), has_estimate=jnp.array(False))
    max_track = 45 if quick else 90
    settle_frames = 4 if quick else 6
    rec = {k: [] for k in ("t", "phase", "head", "arm", "closure", "estimate", "seen", "gaze_px", "det")}
    eye_images = []
    cam = StickCamera()
    k_search = 0
    fixated_run = 0
    found_frame = -1

    def record(t, phase, head, q_arm, closure, est, seen, px, det):
        rec["t"].append(t)
        rec["phase"].append(phase)
        rec["head"].append(np.asarray(head))
        rec["arm"].append(np.asarray(q_arm))
        rec["closure"].append(closure)
        rec["estimate"].append(np.asarray(est))
        rec["seen"].append(bool(seen))
        rec["gaze_px"].append(np.asarray(px))
        rec["det"].append(np.asarray(det))

    def frame_images(head, q_now, k):
        rig = _rig_jit(robot, q_now.at[jnp.asarray(robot.head)].set(jnp.asarray(head, dtype)), cal)
        return render_stereo(rig, scene, seed=seed * 100000 + 2 * k)

    frame = 0
    tracking_estimates = []
    while frame < max_track:
        ims = frame_images(state.head, q, frame)
        head_before = np.asarray(state.head)
        if k_search >= len(search):
            break
        state_new, info, est = _perceive_and_gaze(robot, q, state, jnp.asarray(ims), model, cal, gaze_config, dt_arr,
                                                  jnp.asarray(search[k_search], dtype))  # fmt: skip
        if not bool(state_new.has_estimate):
            # scanning: fixate the next table point once this one is reached
            if np.max(np.abs(np.asarray(info.command) - head_before)) <= 1e-3:
                k_search += 1
        elif found_frame < 0:
            found_frame = frame
        record(frame * dt, "track", head_before, q[idx], 0.0, est.position, est.seen, info.pixel_error,
               est.detections.centroid[0])  # fmt: skip
        eye_images.append(ims[0])
        ok = bool(est.seen) and float(jnp.max(info.pixel_error)) < 1.0
        fixated_run = fixated_run + 1 if ok else 0
        if ok:
            tracking_estimates.append(np.asarray(est.position))
        state = state_new
        frame += 1
        if fixated_run >= settle_frames:
            break
    seen_ever = found_frame >= 0
    summary: dict = {
        "object_true": obj.tolist(),
        "arm": arm,
        "demonstration": demo_name,
        "seen": bool(seen_ever),
        "found_frame": int(found_frame),
        "tracking_frames": int(frame),
    }
    plan = None
    if not seen_ever:
        messages.append(
            f"object never seen: not found in either eye image after scanning {len(search)} table points "
            f"({frame} frames); no reach planned"
        )
        goal = None
    else:
        recent = tracking_estimates[-settle_frames:] if fixated_run >= settle_frames else [np.asarray(state.estimate)]
        if fixated_run < settle_frames:
            messages.append(f"object not fixated within {max_track} frames; reaching for the last estimate")
        goal = np.mean(np.stack(recent), axis=0)
        summary["object_estimate"] = goal.tolist()
        summary["estimate_error_mm"] = float(np.linalg.norm(goal - obj) * 1000.0)
        err_true, _ = _fixation_errors_jit(robot, q.at[jnp.asarray(robot.head)].set(state.head),
                                           jnp.asarray(obj, dtype), cal)  # fmt: skip
        summary["gaze_error_px_true_object"] = [float(v) for v in np.asarray(err_true)]
        at_lim = (np.asarray(state.head) <= lo + 1e-6) | (np.asarray(state.head) >= hi - 1e-6)
        if at_lim.any():
            names = [robot.tree.joint_names[robot.head[k]] for k in np.nonzero(at_lim)[0]]
            messages.append(f"head joints at their limits while fixating: {names}")
        plan = _plan(rarm, reach_dmp, q[idx], jnp.asarray(goal, dtype), rc)
        if not bool(plan.reachable):
            messages.append(
                f"goal out of reach: the closest reachable grasp-centre position is "
                f"{float(plan.closest_distance) * 1000:.1f} mm from the object estimate; the arm goes there"
            )
        if not bool(plan.grasp_triggered):
            messages.append("no grasp: the arm did not reach its final configuration at the goal")
        t0 = frame * dt
        for k in range(plan.t.shape[0]):
            q_now = q.at[idx].set(plan.q_arm[k])
            ims = frame_images(state.head, q_now, frame + k)
            head_before = np.asarray(state.head)
            state, info, est = _perceive_and_gaze(robot, q_now, state, jnp.asarray(ims), model, cal, gaze_config,
                                                  dt_arr, jnp.asarray(search[0], dtype))  # fmt: skip
            record(t0 + float(plan.t[k]), "reach", head_before, plan.q_arm[k], float(plan.closure[k]), est.position,
                   est.seen, info.pixel_error, est.detections.centroid[0])  # fmt: skip
            eye_images.append(ims[0])
        summary.update(
            reachable=bool(plan.reachable),
            closest_reachable_distance_mm=float(plan.closest_distance) * 1000.0,
            final_tcp_error_to_estimate_mm=float(plan.final_error) * 1000.0,
            final_tcp_error_to_object_mm=float(np.linalg.norm(np.asarray(plan.tcp[-1]) - obj) * 1000.0),
            grasp_triggered=bool(plan.grasp_triggered),
            grasp_trigger_time_s=float(plan.trigger_time) + t0 if bool(plan.grasp_triggered) else None,
        )
    summary["messages"] = messages

    # ------------------------------------------------------------------ outputs
    n = len(rec["t"])
    head = np.stack(rec["head"])
    q_arm = np.stack(rec["arm"])
    est = np.stack(rec["estimate"])
    gaze_px = np.stack(rec["gaze_px"])
    q_all = np.tile(np.asarray(q), (n, 1))
    q_all[:, list(robot.head)] = head
    q_all[:, list(rarm.joint_index)] = q_arm
    frames_all = np.asarray(forward_kinematics(robot.tree, jnp.asarray(q_all)))
    tcp_all = np.asarray(_tcps(rarm, jnp.asarray(q_arm)))
    seen_arr = np.asarray(rec["seen"])
    est_err = np.where(seen_arr, np.linalg.norm(est - obj, axis=1) * 1000.0, np.nan)
    arrays = {
        "t": np.asarray(rec["t"]),
        "phase": np.asarray(rec["phase"]),
        "head": head,
        "arm": q_arm,
        "closure": np.asarray(rec["closure"]),
        "tcp": tcp_all,
        "estimate": est,
        "seen": seen_arr,
        "gaze_error_px": gaze_px,
        "object": obj,
        "demo_t": t_demo,
        "demo_y": y_demo,
    }
    if plan is not None:
        arrays.update(dmp_path=np.asarray(plan.dmp_path), plan_t=np.asarray(plan.t), hand=np.asarray(plan.hand))
    head_names = [robot.tree.joint_names[j] for j in robot.head]
    arm_names = [robot.tree.joint_names[j] for j in rarm.joint_index]
    if plan is not None:
        figure = {
            "t": np.asarray(plan.t), "tcp": np.asarray(plan.tcp), "dmp_path": np.asarray(plan.dmp_path),
            "object": obj, "t_all": arrays["t"], "head": head, "estimate_error_mm": est_err,
            "gaze_error_px": gaze_px.mean(1), "closure": np.asarray(plan.closure),
            "dmp_goal": np.asarray(plan.dmp_goal), "trigger_time": float(plan.trigger_time),
        }  # fmt: skip
    else:
        figure = {
            "t": arrays["t"], "tcp": tcp_all, "dmp_path": tcp_all, "object": obj, "t_all": arrays["t"],
            "head": head, "estimate_error_mm": est_err, "gaze_error_px": gaze_px.mean(1),
            "closure": arrays["closure"], "dmp_goal": tcp_all[-1], "trigger_time": float("inf"),
        }  # fmt: skip
    files = [f for f in OUTPUT_FILES if video or f != "reach.mp4"]
    summary["files"] = files
    # every file is written under a temporary name and all are renamed together at the end
    # (summary.json last): an interrupted run leaves no output that looks complete
    with atomic_paths(*(out / f for f in files)) as tmps:
        tmp = dict(zip(files, tmps))
        np.savez(tmp["trajectory.npz"], **arrays)
        _write_trajectory_csv(tmp["trajectory.csv"], rec, head_names, arm_names, head, q_arm, tcp_all, est,
                              seen_arr, gaze_px)  # fmt: skip
        plot_reach(tmp["reach.png"], figure)
        if video:
            stride = 2 if quick else 1
            frames_video = []
            for k in range(0, n, stride):
                fix = est[k] if rec["seen"][k] else None
                cap = f"t={rec['t'][k]:.2f}s {rec['phase'][k]}" + (" GRASP" if rec["closure"][k] > 0 else "")
                stick = draw_robot(cam, frames_all[k], robot.tree.parents, robot.tree.frame_names, scene=scene,
                                   estimate=fix, fixation=fix, closure=rec["closure"][k], side=arm,
                                   text=cap)  # fmt: skip
                frames_video.append(compose_frame(stick, eye_images[k], rec["det"][k] if rec["seen"][k] else None))
            write_video(tmp["reach.mp4"], frames_video, fps=1.0 / (dt * stride))
        summary["wall_time_s"] = time.perf_counter() - t_start
        tmp["summary.json"].write_text(json.dumps(summary, indent=2) + "\n")
    return summary


def _write_trajectory_csv(path, rec, head_names, arm_names, head, q_arm, tcp, est, seen, gaze_px) -> None:
    """One row per recorded step: time, phase, joints, hand closure, TCP, estimate, gaze errors."""
    with open(path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["t_s", "phase", *head_names, *arm_names, "hand_closure", "tcp_x_m", "tcp_y_m", "tcp_z_m",
                    "estimate_x_m", "estimate_y_m", "estimate_z_m", "seen", "gaze_err_left_px",
                    "gaze_err_right_px"])  # fmt: skip
        for k in range(len(rec["t"])):
            w.writerow([f"{rec['t'][k]:.4f}", rec["phase"][k], *[f"{v:.6f}" for v in head[k]],
                        *[f"{v:.6f}" for v in q_arm[k]], f"{rec['closure'][k]:.4f}",
                        *[f"{v:.5f}" for v in tcp[k]], *[f"{v:.5f}" for v in est[k]], int(seen[k]),
                        *[f"{v:.3f}" for v in gaze_px[k]]])  # fmt: skip
