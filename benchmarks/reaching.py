"""Reaching with active 3-D vision: triangulation under head motion, gaze, DMP reach, grasp.

Protocol (deliverable Sec. 1.2): N random object centres on the table that the right arm's grasp
centre can reach (``sample_reachable_positions``), each in its own cluttered scene. The head starts
at a random posture near a fixation of a point 5 cm (s.d.) off the object, plus uniform joint
noise of +-0.1 rad; in every frame the eye images are rendered at the current joints, the ball is
segmented and triangulated in the base frame, the closed gaze loop moves head and eyes (limited to
1.5 rad/s at 10 Hz), and a random head disturbance (0.01 rad s.d. per joint and frame) is added
after each step. The reach is planned from the mean estimate of the last frames (the DMP with
goal scaling, IK by the retarget solver, vmapped over all trials, compiled once); success = the
final grasp centre within 20 mm of the true object and the grasp triggered.

Metrics: ``triangulation_err_mm_*`` over all frames in which the ball was seen (random head
states, before and after fixation; object 0.5-1 m from the eyes); ``gaze_err_px_mean`` the
distance of the *true* object's image from the principal points at the final commanded head
(includes the estimation error); ``dmp_shape_err_mm_near_goals``: for goals within 10 cm of the
demonstrated one, the mean distance between the rollout and the demonstration with the goal
displacement added in proportion to the demonstrated progress, ``y_demo(t) + (g' - g) s(t)``,
``s(t) = (y_demo(t) - y0) . u / |u|^2`` (the deformation beyond the goal shift; the ``scaled``
variant is built to keep it small, so the raw deviation ``|y - y_demo|`` is reported beside it, and
the goal error at ``t = tau`` for goals 0.3 m away shows the other side of the trade-off).
Peers in the same run: a static calibration (the eye poses
of the first frame used for the last frame's images, i.e. not updating the eye parameters under
motion) for triangulation, and the ``original`` and ``hoffmann`` DMP goal scalings.
"""

import os


os.environ.setdefault("XLA_FLAGS", "--xla_cpu_multi_thread_eigen=false")

import argparse
import json
import pathlib
import sys
import time

import jax


jax.config.update("jax_enable_x64", True)

import equinox as eqx
import jax.numpy as jnp
import numpy as np


sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[1]))

import dmp as dmp_lib
import kinematics
from jaxmocap.cameras import project
from jaxmocap.reaching import (
    GazeConfig,
    GazeState,
    ReachConfig,
    default_demonstration,
    default_object_model,
    eye_rig,
    fixation_errors,
    gaze_step,
    learn_reach_dmp,
    locate_object,
    make_table_scene,
    plan_reach,
    reach_arm,
    render_stereo,
    rest_configuration,
    sample_reachable_positions,
    solve_gaze,
    triangulate_in_base,
    with_head,
)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer frames per trial")
    ap.add_argument("--json", type=pathlib.Path, default=None, help="write the metrics here")
    ap.add_argument("--trials", type=int, default=None, help="number of object positions (default 100, 200 full)")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args(argv)
    n = args.trials or (100 if args.quick else 200)
    frames = 4 if args.quick else 6
    chunk = 20
    n = int(np.ceil(n / chunk) * chunk)
    dt = 0.1
    t_all = time.perf_counter()

    robot = kinematics.armar3b()
    q = rest_configuration(robot)
    arm = reach_arm(robot, q)
    idx = jnp.asarray(arm.joint_index)
    t_demo, y_demo = default_demonstration(arm, q)
    reach_dmp = learn_reach_dmp(t_demo, y_demo)
    model = default_object_model()
    gcfg = GazeConfig()
    rng = np.random.default_rng(args.seed)
    objects = sample_reachable_positions(arm, n, seed=args.seed)
    scenes = [make_table_scene(o, seed=args.seed * 7919 + i) for i, o in enumerate(objects)]

    # start: near a fixation of a point 5 cm off the object, plus joint noise
    gaze_v = jax.jit(jax.vmap(lambda p: solve_gaze(robot, q, p, None, gcfg)))
    heads = np.asarray(gaze_v(jnp.asarray(objects + rng.normal(0.0, 0.05, objects.shape))).head)
    lo = np.asarray(robot.tree.lower)[list(robot.head)]
    hi = np.asarray(robot.tree.upper)[list(robot.head)]
    heads = np.clip(heads + rng.uniform(-0.1, 0.1, heads.shape), lo, hi)

    rig_v = jax.jit(jax.vmap(lambda h: eye_rig(robot, with_head(robot, q, h))))

    @jax.jit
    def perceive(head, est, has, images):
        def one(h, e, s, ims):
            qh = with_head(robot, q, h)
            ob = locate_object(robot, qh, ims, model, None, e)
            st = GazeState(head=h, estimate=e, has_estimate=s)
            new, info = gaze_step(robot, q, st, ob.detections.centroid, ob.seen, dt, None, gcfg, None, ob.position)
            return new, info, ob

        return jax.vmap(one)(head, est, has, images)

    state_head = heads.copy()
    est = np.zeros((n, 3))
    has = np.zeros(n, bool)
    tri_err, seen_all = [], []
    head_first = heads.copy()
    last_est = []
    t_render = t_percept = 0.0
    command = heads.copy()
    for f in range(frames):
        t0 = time.perf_counter()
        rigs = rig_v(jnp.asarray(state_head))
        ims = np.stack([render_stereo(jax.tree.map(lambda x: x[i], rigs), scenes[i], seed=f * 100000 + 2 * i)
                        for i in range(n)])  # fmt: skip
        t_render += time.perf_counter() - t0
        t0 = time.perf_counter()
        new_head, new_est, new_has, cmd = [], [], [], []
        for c in range(0, n, chunk):
            sl = slice(c, c + chunk)
            st, info, ob = perceive(jnp.asarray(state_head[sl]), jnp.asarray(est[sl]), jnp.asarray(has[sl]),
                                    jnp.asarray(ims[sl]))  # fmt: skip
            new_head.append(np.asarray(st.head))
            new_est.append(np.asarray(st.estimate))
            new_has.append(np.asarray(st.has_estimate))
            cmd.append(np.asarray(info.command))
            seen = np.asarray(ob.seen)
            p = np.asarray(ob.position)
            err = np.linalg.norm(p - objects[sl], axis=1) * 1000.0
            tri_err.append(np.where(seen, err, np.nan))
            seen_all.append(seen)
        t_percept += time.perf_counter() - t0
        command = np.concatenate(cmd)
        est_f = np.concatenate(new_est)
        if f >= frames - 2:
            last_est.append(np.where(np.concatenate(seen_all[-(n // chunk):])[:, None], est_f, np.nan))
        # random head motion on top of the controller
        state_head = np.clip(np.concatenate(new_head) + rng.normal(0.0, 0.01, (n, 7)), lo, hi)
        est, has = est_f, np.concatenate(new_has)
    tri = np.concatenate(tri_err)
    seen = np.concatenate(seen_all)
    final_seen = np.concatenate(seen_all[-(n // chunk):])

    # gaze error of the true object at the final commanded head (OpenCV-free: project())
    fe = jax.jit(jax.vmap(lambda h, p: fixation_errors(robot, with_head(robot, q, h), p)[0]))
    gaze_px = np.asarray(fe(jnp.asarray(command), jnp.asarray(objects)))
    # peer: static calibration (first frame's eye poses) for the last frame's pixels

    @jax.jit
    def static_vs_active(h_first, h_last, p):
        rig = eye_rig(robot, with_head(robot, q, h_last))
        pl, pr = project(rig.left, p).pixels, project(rig.right, p).pixels
        a = triangulate_in_base(robot, with_head(robot, q, h_last), pl, pr)
        s = triangulate_in_base(robot, with_head(robot, q, h_first), pl, pr)
        return jnp.linalg.norm(a - p), jnp.linalg.norm(s - p)

    act_err, stat_err = jax.vmap(static_vs_active)(jnp.asarray(head_first), jnp.asarray(state_head),
                                                   jnp.asarray(objects))  # fmt: skip

    # reach, vmapped over all trials, compiled once
    goals = np.nanmean(np.stack(last_est), axis=0)
    found = np.all(np.isfinite(goals), axis=1)
    goals = np.where(found[:, None], goals, np.array([0.2, 0.55, 1.05]))  # never seen: a dummy goal
    rc = ReachConfig(num_steps=40)
    plan_v = eqx.filter_jit(jax.vmap(lambda g: plan_reach(arm, reach_dmp, q[idx], g, rc)))
    t0 = time.perf_counter()
    plans = plan_v(jnp.asarray(goals))
    jax.block_until_ready(plans)
    t_compile_plan = time.perf_counter() - t0
    t0 = time.perf_counter()
    plans = plan_v(jnp.asarray(goals))
    jax.block_until_ready(plans)
    t_plan = time.perf_counter() - t0
    final_tcp = np.asarray(plans.tcp)[:, -1]
    reach_err = np.linalg.norm(final_tcp - objects, axis=1) * 1000.0
    success = (reach_err <= 20.0) & np.asarray(plans.grasp_triggered) & found

    # DMP goal scaling near the demonstrated goal, and far goals, per variant
    u = y_demo[-1] - y_demo[0]
    s_demo = (y_demo - y_demo[0]) @ u / (u @ u)
    ball = rng.uniform(-1, 1, (400, 3))
    ball = ball[np.linalg.norm(ball, axis=1) <= 1.0][:50]
    near = y_demo[-1] + 0.1 * ball  # goals within 10 cm of the demonstrated goal
    shape, raw, far_err = {}, {}, {}
    for variant in ("scaled", "original", "hoffmann"):
        d = learn_reach_dmp(t_demo, y_demo, variant=variant)
        roll = jax.jit(jax.vmap(lambda g: dmp_lib.rollout(d, None, g, num_steps=len(t_demo)).y))
        y = np.asarray(roll(jnp.asarray(near)))
        ref = y_demo[None] + (near - y_demo[-1])[:, None, :] * s_demo[None, :, None]
        shape[variant] = float(np.mean(np.linalg.norm(y - ref, axis=2)) * 1000.0)
        raw[variant] = float(np.mean(np.linalg.norm(y - y_demo[None], axis=2)) * 1000.0)
        dirs = rng.normal(size=(50, 3))
        far = y_demo[-1] + 0.3 * dirs / np.linalg.norm(dirs, axis=1, keepdims=True)
        yf = np.asarray(roll(jnp.asarray(far)))
        far_err[variant] = float(np.mean(np.linalg.norm(yf[:, -1] - far, axis=1)) * 1000.0)

    rigs0 = rig_v(jnp.asarray(heads))
    centres = -np.einsum("nji,nj->ni", np.asarray(rigs0.left.R_cam_from_world), np.asarray(rigs0.left.t_cam_from_world))
    dist = np.linalg.norm(objects - centres, axis=1)
    result = {
        "triangulation_err_mm_mean": float(np.nanmean(tri)),
        "triangulation_err_mm_p95": float(np.nanpercentile(tri, 95)),
        "gaze_err_px_mean": float(np.mean(gaze_px[found])),
        "reach_tcp_err_mm_mean": float(np.mean(reach_err[found])),
        "reach_success_rate": float(np.mean(success)),
        "dmp_shape_err_mm_near_goals": shape["scaled"],
        "plan_ms_per_reach": float(t_plan / n * 1000.0),
        # context and peers
        "trials": int(n),
        "frames_per_trial": int(frames),
        "object_distance_m_range": [float(dist.min()), float(dist.max())],
        "seen_fraction_all_frames": float(np.mean(seen)),
        "seen_fraction_final_frame": float(np.mean(final_seen)),
        "triangulation_err_mm_mean_first_frame": float(np.nanmean(tri[:n])),
        "triangulation_err_mm_mean_last_frame": float(np.nanmean(tri[-n:])),
        "noise_free_triangulation_err_mm_max": float(np.max(np.asarray(act_err)) * 1000.0),
        "peer_static_calibration_err_mm_mean": float(np.mean(np.asarray(stat_err)) * 1000.0),
        "gaze_err_px_p95": float(np.percentile(gaze_px[found], 95)),
        "reach_tcp_err_mm_p95": float(np.percentile(reach_err[found], 95)),
        "grasp_triggered_rate": float(np.mean(np.asarray(plans.grasp_triggered))),
        "dmp_shape_err_mm_near_goals_by_variant": shape,
        "dmp_path_deviation_from_demo_mm_near_goals_by_variant": raw,
        "near_goal_offset_mm_mean": float(np.mean(np.linalg.norm(near - y_demo[-1], axis=1)) * 1000.0),
        "dmp_goal_err_mm_at_tau_far_goals_by_variant": far_err,
        "plan_compile_s": t_compile_plan,
        "render_s": t_render,
        "perception_gaze_ms_per_trial_frame": float(t_percept / (n * frames) * 1000.0),
        "failures": [
            {"trial": int(i), "object": objects[i].round(4).tolist(), "estimate_err_mm": float(np.linalg.norm(
                goals[i] - objects[i]) * 1000.0), "reach_err_mm": float(reach_err[i]),
             "grasp": bool(np.asarray(plans.grasp_triggered)[i]), "reachable": bool(np.asarray(plans.reachable)[i])}
            for i in np.nonzero(~success)[0]
        ],
        "xla_flags": os.environ.get("XLA_FLAGS", ""),
        "wall_s": time.perf_counter() - t_all,
    }
    print(json.dumps(result, indent=2))
    if args.json is not None:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(result, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
