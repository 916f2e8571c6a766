"""``jaxmocap demo``: the whole chain on built-in data, with results, figures and a summary."""

from __future__ import annotations

import pathlib
import threading
import time

import numpy as np

from ._atomic import atomic_path, write_json


def _prepare(out: pathlib.Path, force: bool) -> None:
    if out.exists() and (not out.is_dir() or any(out.iterdir())) and not force:
        raise FileExistsError(f"output folder exists and is not empty: {out} (use --force to write into it)")
    out.mkdir(parents=True, exist_ok=True)


def _write_tracking(out: pathlib.Path, res) -> None:
    with atomic_path(out / "tracked.npz") as tmp:
        _savez_tracking(tmp, res)
    with atomic_path(out / "tracked.csv") as tmp:
        _savetxt_tracking(tmp, res)


def _savez_tracking(path: pathlib.Path, res) -> None:
    np.savez(path, fps=res.fps, arm_angles=res.arm_angles, arm_angles_raw=res.arm_angles_raw,
             shoulder_offsets=res.shoulder_offsets, joints_left_cam=res.joints,
             hands_measured=res.hands_measured, edge_error=res.edge_error,
             distance_error=res.distance_error, unreliable=res.unreliable)  # fmt: skip


def _tracking_header() -> list[str]:
    names = ["head", "l_shoulder", "l_elbow", "l_hand", "r_shoulder", "r_elbow", "r_hand"]
    header = ["frame", "time_s"]
    header += [f"{arm}_theta{j + 1}_rad" for arm in ("left", "right") for j in range(4)]
    header += [f"{n}_{c}_m" for n in names for c in "xyz"]
    header += ["left_unreliable", "right_unreliable"]
    return header


def _savetxt_tracking(path: pathlib.Path, res) -> None:
    header = _tracking_header()
    t = res.arm_angles.shape[0]
    rows = np.concatenate([np.arange(t)[:, None], (np.arange(t) / res.fps)[:, None],
                           res.arm_angles.reshape(t, -1), res.joints.reshape(t, -1),
                           res.unreliable.astype(float)], axis=1)  # fmt: skip
    np.savetxt(path, rows, delimiter=",", header=",".join(header), comments="", fmt="%.6g")


def _tracking_errors(res, gt) -> dict:
    el = np.linalg.norm(res.joints[:, [2, 5]] - gt.joints_left_cam[:, [2, 5]], axis=-1) * 1000
    ha = np.linalg.norm(res.joints[:, [3, 6]] - gt.joints_left_cam[:, [3, 6]], axis=-1) * 1000
    return {
        "elbow_err_mm_mean": float(el.mean()),
        "elbow_err_mm_p95": float(np.percentile(el, 95)),
        "hand_err_mm_mean": float(ha.mean()),
        "fail_frac": float(np.mean(el > 100.0)),
        "elbow_err_mm_per_frame": el.tolist(),
    }


RETARGET_RATE = 100.0
"""Control rate (Hz) of the demo's robot trajectory."""

SETTLE_TAU = 3.0
"""Length of the demo's DMP rollouts in units of tau (the demonstration's duration)."""


def reach_segment(path: np.ndarray, min_frames: int = 10) -> int:
    """Frames of the reach in a hand path ``(T, 3)``: from the first frame to the one farthest
    from it (at least ``min_frames``, at most all). A clip that returns near its start (a wave) is
    a poor demonstration for goal scaling: its small start-goal displacement scales the whole
    excursion (measured: the 150-frame demo's new-goal rollout swung 3 m out)."""
    far = int(np.argmax(np.linalg.norm(path - path[0], axis=-1)))
    return int(min(max(far + 1, min_frames), len(path)))


def _dmp_stage(out: pathlib.Path, figs: pathlib.Path, res) -> dict:
    """Learn a DMP from the reach of the tracked right-hand path and send it to a goal 10 cm
    further out."""
    import dmp

    from . import _plots

    whole = res.joints[:, 6].astype(np.float64)
    t_whole = np.arange(len(whole)) / res.fps
    hand = whole[: reach_segment(whole)]
    t = t_whole[: len(hand)]
    model = dmp.learn_dmp(t, hand, num_basis=min(30, len(hand) // 2))
    # the DMP's phase is 0.01 at t = tau (the demonstration's duration). A tracked clip seldom
    # ends at rest (the wave is cut mid-motion), so the transformation system still carries the
    # clip's final velocity at tau and settles on the goal over the next tau or two: the rollout
    # runs to SETTLE_TAU tau and the goal error is taken there
    steps = int(SETTLE_TAU * len(hand))
    demo = dmp.rollout(model, num_steps=len(hand), dt=1.0 / res.fps)
    goal = hand[-1] + np.array([0.10, -0.05, 0.0])
    reach = dmp.rollout(model, goal=goal, num_steps=steps, dt=1.0 / res.fps)
    y_demo, y_new = np.asarray(demo.y), np.asarray(reach.y)
    rows = np.concatenate([np.asarray(reach.t)[:, None], y_new], axis=1)
    np.savetxt(out / "dmp_reach.csv", rows, delimiter=",", header="time_s,x_m,y_m,z_m", comments="", fmt="%.9g")
    plt = _plots._mpl()
    fig, axes = plt.subplots(1, 3, figsize=(12, 3.4))
    for k, name in enumerate("xyz"):
        axes[k].plot(t_whole, whole[:, k], "k:", label="tracked hand")
        axes[k].plot(np.asarray(demo.t), y_demo[:, k], "-", label="DMP, demonstrated goal")
        axes[k].plot(np.asarray(reach.t), y_new[:, k], "--", label="DMP, new goal")
        axes[k].set_title(f"right hand {name} (left camera frame)")
        axes[k].set_xlabel("time [s]")
        axes[k].set_ylabel("m")
    axes[0].legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(figs / "dmp_reach.png", dpi=90)
    plt.close(fig)
    return {
        "reproduction_rmse_mm": float(np.sqrt(np.mean((y_demo[: len(hand)] - hand) ** 2)) * 1000),
        "new_goal_err_mm": float(np.linalg.norm(y_new[-1] - goal) * 1000),
        "new_goal_err_mm_at_tau": float(np.linalg.norm(y_new[len(hand) - 1] - goal) * 1000),
        "rollout_tau": SETTLE_TAU,
        "demonstration_frames": len(hand),
        "variant": model.variant,
    }


class _RetargetWarmup(threading.Thread):
    """Loads ARMAR-IIIb and compiles the retargeting of a motion like the tracked one (the
    recording's ground truth: the same frames, names and shapes, so the same compiled program)
    while the main thread tracks: XLA compiles without the GIL, so on two cores the
    retargeting's compilation (~20 s here) overlaps the tracker's instead of following it.
    Only a cache warm-up: if anything fails here, the retarget stage does the work itself and
    reports the error there (``error`` keeps what happened)."""

    def __init__(self, gt, fps: float):
        super().__init__(name="jaxmocap-retarget-warmup", daemon=True)
        self.gt, self.fps = gt, fps
        self.robot = None
        self.error: Exception | None = None

    def run(self) -> None:
        try:
            import retarget

            robot = retarget.robot_model("armar3b")
            like = retarget.tracker_to_mmm(self.gt.arm_angles, self.fps, points=self.gt.joints_left_cam,
                                           name="demo_wave")  # fmt: skip
            from ._retarget_command import warm_retarget_outputs

            warm_retarget_outputs(retarget.to_robot(like, robot), robot, RETARGET_RATE)
            self.robot = robot
        except Exception as e:  # noqa: BLE001 - a warm-up; the real stage raises
            self.error = e


def _retarget_stage(out: pathlib.Path, res, robot=None) -> dict:
    """The tracked arms -> MMM (hands as TCP targets) -> ARMAR-IIIb, with figures and video."""
    import retarget

    from ._retarget_command import write_retarget_outputs

    motion = retarget.tracker_to_mmm(res.arm_angles, res.fps, points=res.joints, name="demo_wave")
    robot = retarget.robot_model("armar3b") if robot is None else robot
    result = retarget.to_robot(motion, robot)
    stage = out / "robot"
    stage.mkdir(exist_ok=True)
    summary = write_retarget_outputs(stage, motion, result, robot, rate=RETARGET_RATE)
    write_json(stage / "summary.json", summary)
    return summary


def run_demo(out: str, quick: bool = False, force: bool = False, seed: int = 0) -> int:
    from . import _plots
    from ._capture import chunk_frames_per_s, track
    from ._recording import open_recording
    from .scene import SceneConfig, render_recording

    out = pathlib.Path(out)
    _prepare(out, force)
    timings: dict[str, float] = {}
    summary: dict = {"quick": quick, "seed": seed}

    # 1. a built-in scene with ground truth
    frames = 45 if quick else 150
    t0 = time.perf_counter()
    render_recording("builtin:wave", out / "recording", SceneConfig(mismatch="mild", seed=seed),
                     num_frames=frames, force=force)  # fmt: skip
    timings["render_s"] = time.perf_counter() - t0
    rec = open_recording(out / "recording")
    gt = rec.ground_truth
    warmup = _RetargetWarmup(gt, rec.fps)
    warmup.start()

    # 2. markerless capture of both arms
    import jax.random as jr

    t0 = time.perf_counter()
    res = track(rec, key=jr.key(seed), progress=True)
    timings["track_s"] = time.perf_counter() - t0
    _write_tracking(out, res)
    errors = _tracking_errors(res, gt)
    summary["tracking"] = {k: v for k, v in errors.items() if not k.endswith("per_frame")}
    summary["tracking"]["frames"] = int(rec.num_frames)
    summary["tracking"]["frames_per_s_incl_compile"] = rec.num_frames / timings["track_s"]
    # the run rate without compilation: the compiled chunk once more
    summary["tracking"]["frames_per_s"] = chunk_frames_per_s(rec, key=jr.key(seed + 1))

    # 3. figures and videos
    t0 = time.perf_counter()
    figs = out / "figures"
    figs.mkdir(exist_ok=True)
    measured_ok = np.concatenate([np.ones((rec.num_frames, 1), bool), res.hands_measured], axis=1)
    overlays = _plots.overlay_frames((left for left, _ in rec.iter_frames()), rec.rig.left, res.joints,
                                     res.joints[:, [0, 3, 6]], measured_ok, gt.joints_left_cam)  # fmt: skip
    _plots.write_overlay_video(figs / "overlay_left.mp4", overlays, rec.fps)
    step = max(1, len(overlays) // 12) if quick else 60 if len(overlays) >= 240 else max(1, len(overlays) // 12)
    pick = list(range(0, len(overlays), step))
    _plots.contact_sheet(figs / "contact_sheet.png", [overlays[i] for i in pick], [f"frame {i + 1}" for i in pick])
    _plots.plot_arm_angles(figs / "arm_angles.png", rec.fps, res.arm_angles, truth=gt.arm_angles)
    _plots.plot_error_curves(
        figs / "errors.png",
        {"left arm": (res.distance_error[:, 0] * 1000, res.edge_error[:, 0]),
         "right arm": (res.distance_error[:, 1] * 1000, res.edge_error[:, 1])},
        title="distance and edge error of the estimate per frame")  # fmt: skip
    timings["figures_s"] = time.perf_counter() - t0

    # 4. through the MMM onto ARMAR-IIIb (paper B)
    t0 = time.perf_counter()
    warmup.join()
    timings["retarget_warmup_wait_s"] = time.perf_counter() - t0
    if warmup.error is not None:  # only slower: the stage below compiles what the warm-up did not
        summary["retarget_warmup_error"] = f"{type(warmup.error).__name__}: {warmup.error}"
    summary["retarget"] = _retarget_stage(out, res, warmup.robot)
    timings["retarget_s"] = time.perf_counter() - t0

    # 5. a reaching DMP learned from the tracked right hand, sent to a new goal
    t0 = time.perf_counter()
    summary["dmp"] = _dmp_stage(out, figs, res)
    timings["dmp_s"] = time.perf_counter() - t0

    # the headline numbers, at the top level
    tr, rt, dm = summary["tracking"], summary["retarget"], summary["dmp"]
    summary.update({
        "frames": tr["frames"], "elbow_err_mm_mean": tr["elbow_err_mm_mean"], "hand_err_mm_mean": tr["hand_err_mm_mean"],
        "tracking_fps": tr["frames_per_s"], "tcp_err_mm_max": rt["tcp_err_mm_max"],
        "joint_err_deg_mean": rt["joint_err_deg_mean"], "dmp_goal_err_mm": dm["new_goal_err_mm"],
    })  # fmt: skip

    summary["timings_s"] = timings
    write_json(out / "summary.json", summary)
    t = summary["tracking"]
    print(f"jaxmocap demo -> {out}")
    print(f"  tracking   {t['frames']} frames  elbow {t['elbow_err_mm_mean']:.1f} mm (p95 "
          f"{t['elbow_err_mm_p95']:.1f})  hand {t['hand_err_mm_mean']:.1f} mm  fail {100 * t['fail_frac']:.1f} %")  # fmt: skip
    d = summary["dmp"]
    r = summary["retarget"]
    print(f"  retarget   ARMAR-IIIb  TCP max {r['tcp_err_mm_max']:.1f} mm, mean joint error "
          f"{r['joint_err_deg_mean']:.2f} deg, reachable {100 * r['reachable_frac']:.0f} %")
    print(f"  dmp        reproduction {d['reproduction_rmse_mm']:.2f} mm RMSE, new goal reached within "
          f"{d['new_goal_err_mm']:.3f} mm at t = {d['rollout_tau']:g} tau")
    print(f"  speed      tracking {t['frames_per_s']:.1f} frames/s after compilation "
          f"(render {timings['render_s']:.1f} s, track {timings['track_s']:.1f} s incl. compile, "
          f"retarget {timings['retarget_s']:.1f} s)")
    return 0
