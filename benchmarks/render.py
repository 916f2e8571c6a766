"""Render speed of the synthetic stereo scene generator (jaxmocap.scene) against a naive peer.

Measures, in one run on the same machine and the same scenes:
  * stereo frames per second of ``Scene.frame`` (640x480 x 2: ray casting inside each primitive's
    pixel box, compositing over the pre-drawn room, lighting, vignetting, blur, noise), for a
    few motions and mismatch levels, long sleeves and short;
  * the same frames drawn by the naive peer: the same NumPy ray caster run over every pixel of
    the image for every primitive (``full_frame=True``); the images must be identical;
  * the time per stage (ray casting / compositing / post-processing), scene set-up, ground
    truth, and writing PNGs, apart.
Target: >= 20 stereo frames/s on a 2-core machine.

Usage: python benchmarks/render.py [--quick] [--json PATH]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import tempfile
import time


os.environ.setdefault("XLA_FLAGS", "--xla_cpu_multi_thread_eigen=false")
sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

import cv2  # noqa: E402
import numpy as np  # noqa: E402

from jaxmocap.scene import SceneConfig, make_scene, render_recording  # noqa: E402
from jaxmocap.scene._raster import compose, rasterize, to_camera  # noqa: E402


def _rate(scene, frames, *, full_frame=False, repeats=1):
    """(stereo frames per wall-clock second, per CPU second of this process), best of repeats.

    The CPU-time rate is the one to compare across runs on a shared machine: it does not count
    the time the process waits for a core (OpenCV may use two threads; their time is summed).
    """
    best, best_cpu = np.inf, np.inf
    for _ in range(repeats):
        t0, c0 = time.perf_counter(), time.process_time()
        for k in frames:
            scene.frame(k, full_frame=full_frame)
        best = min(best, time.perf_counter() - t0)
        best_cpu = min(best_cpu, time.process_time() - c0)
    return len(frames) / best, len(frames) / best_cpu


def _stages(scene, frames):
    """Seconds per stereo frame in ray casting, compositing and post-processing."""
    t_cast = t_comp = t_post = 0.0
    rng = np.random.default_rng(0)
    for k in frames:
        for cam in (0, 1):
            view, buf = scene.views[cam], scene._buffers[cam]
            t0 = time.perf_counter()
            prims = to_camera(view, scene.poses.cones, scene.poses.quadrics, k)
            box = rasterize(view, prims, view.R @ scene.light[k], buf)
            t1 = time.perf_counter()
            img = compose(scene.backgrounds[cam], buf, box, scene.table)
            t2 = time.perf_counter()
            scene._post(img, cam, k, rng)
            t3 = time.perf_counter()
            t_cast += t1 - t0
            t_comp += t2 - t1
            t_post += t3 - t2
    n = len(frames)
    return {
        "ray_casting_ms": 1e3 * t_cast / n,
        "compositing_ms": 1e3 * t_comp / n,
        "post_ms": 1e3 * t_post / n,
    }


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer frames and scenes")
    ap.add_argument("--json", metavar="PATH", help="write the results as JSON to PATH")
    args = ap.parse_args(argv)

    cases = [
        ("builtin:wave", "none", False),
        ("builtin:cross_arms", "strong", False),
        ("builtin:raise_both_arms", "mild", True),
    ]
    if args.quick:
        cases = cases[:2]
    n = 20 if args.quick else 60
    n_peer = 3 if args.quick else 8
    results = []
    for motion, level, short in cases:
        t0 = time.perf_counter()
        scene = make_scene(
            motion, SceneConfig(mismatch=level, seed=1, short_sleeves=short), fps=30.0
        )
        setup = time.perf_counter() - t0
        frames = list(np.linspace(0, scene.num_frames - 1, n).astype(int))
        scene.frame(frames[0])  # warm-up
        fps, fps_cpu = _rate(scene, frames, repeats=1 if args.quick else 2)
        peer_frames = frames[:: max(1, len(frames) // n_peer)][:n_peer]
        fps_peer, fps_peer_cpu = _rate(scene, peer_frames, full_frame=True)
        same = all(
            np.array_equal(a, b)
            for k in peer_frames[:2]
            for a, b in zip(scene.frame(k), scene.frame(k, full_frame=True))
        )
        stages = _stages(scene, frames[: min(len(frames), 20)])
        cover = float(np.mean([(scene.layers(k).label > 0).mean() for k in peer_frames[:3]]))
        results.append(
            {
                "motion": motion,
                "mismatch": level,
                "short_sleeves": short,
                "stereo_frames_per_s": fps,
                "stereo_frames_per_cpu_s": fps_cpu,
                "naive_full_frame_stereo_frames_per_s": fps_peer,
                "naive_full_frame_stereo_frames_per_cpu_s": fps_peer_cpu,
                "speedup_vs_naive": fps / fps_peer,
                "speedup_vs_naive_cpu": fps_cpu / fps_peer_cpu,
                "identical_to_naive": bool(same),
                "setup_s": setup,
                "body_pixel_fraction": cover,
                **stages,
            }
        )
        print(
            f"{motion:24s} {level:6s} short={short!s:5s}  {fps:6.1f} stereo fps "
            f"({fps_cpu:5.1f} per CPU s)   naive {fps_peer:5.2f} fps ({fps_peer_cpu:5.2f})   "
            f"x{fps / fps_peer:5.1f}   identical={same}   "
            f"cast {stages['ray_casting_ms']:.1f} ms  compose {stages['compositing_ms']:.1f} ms  "
            f"post {stages['post_ms']:.1f} ms  (setup {setup:.2f} s)"
        )

    # whole command path: render + ground truth + PNG writing (30 frames)
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        summ = render_recording(
            "builtin:wave", os.path.join(tmp, "rec"), SceneConfig(seed=1), num_frames=30
        )
        total = time.perf_counter() - t0
    end_to_end = {
        "frames": 30,
        "total_s": total,
        "render_only_fps": summ.num_frames / summ.render_seconds,
        "note": "total includes scene set-up, the ground-truth fit (JAX compiles on the first "
        "call) and PNG writing",
    }
    print(
        f"render_recording 30 frames: {total:.2f} s in all, "
        f"rendering {end_to_end['render_only_fps']:.1f} stereo fps"
    )
    mean_fps = float(np.mean([r["stereo_frames_per_s"] for r in results]))
    mean_cpu = float(np.mean([r["stereo_frames_per_cpu_s"] for r in results]))
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    print(
        f"mean {mean_fps:.1f} stereo frames/s wall clock, {mean_cpu:.1f} per CPU second "
        f"(target >= 20; load average {load:.1f} on {os.cpu_count()} cores), "
        f"{np.mean([r['speedup_vs_naive'] for r in results]):.1f}x the naive full-frame peer"
    )
    out = {
        "benchmark": "render",
        "quick": args.quick,
        "machine": platform.processor() or platform.machine(),
        "cpus": os.cpu_count(),
        "opencv_threads": cv2.getNumThreads(),
        "numpy": np.__version__,
        "image": "640x480 stereo",
        "target_stereo_fps": 20.0,
        "mean_stereo_fps": mean_fps,
        "mean_stereo_fps_per_cpu_s": mean_cpu,
        "load_average_1min": load,
        "cases": results,
        "end_to_end": end_to_end,
    }
    if args.json:
        with open(args.json, "w") as f:
            json.dump(out, f, indent=2)
    return 0


if __name__ == "__main__":
    sys.exit(main())
