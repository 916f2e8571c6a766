"""Throughput of batch tracking (jaxmocap._batch.track_many): sequences per second against batch size.

Rendered stereo sequences (built-in motions, ``--mismatch mild``, cluttered room) go through the
whole capture chain as one vmapped program per batch size (1, 8, 32 sequences); run time is
measured after a separate compile call (block_until_ready on the outputs), best of ``--repeats``.
The peer is the same chain one sequence at a time (batch 1). In a subprocess started with
``XLA_FLAGS=--xla_force_host_platform_device_count=2`` the same batch is run sharded over two
host devices and unsharded, and ``sharded_equals_unsharded`` says whether the outputs agree
(max absolute difference of the hand positions within 1e-5 m); four sequences, two per device.
The "unsharded" run here is a one-device mesh in the same two-device process. That subprocess
uses the XLA options of the ``jaxmocap`` command and the tests (:mod:`jaxmocap._xla_flags`). The
two programs are compiled apart and may round differently in the last bit; the check reports the
largest difference in the first frame (rounding) and, per sequence, the first frame where the
difference exceeds 1e-5 m (a particle filter can turn rounding into another, equally valid draw).

``XLA_FLAGS=--xla_cpu_multi_thread_eigen=false`` is set before JAX starts (DESIGN.md: faster here).

Usage: python benchmarks/batch.py [--quick] [--json PATH] [--frames T] [--size WxH]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import textwrap
import time


os.environ.setdefault("XLA_FLAGS", "--xla_cpu_multi_thread_eigen=false")
ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)

import jax  # noqa: E402
import numpy as np  # noqa: E402

from jaxmocap import CaptureModel  # noqa: E402
from jaxmocap._batch import track_many  # noqa: E402
from jaxmocap._xla_flags import cpu_flags  # noqa: E402
from jaxmocap.cameras import armar_head_rig  # noqa: E402
from jaxmocap.scene import SceneConfig, make_scene  # noqa: E402
from jaxmocap.tracker import TrackerConfig  # noqa: E402


BATCHES = (1, 8, 32)
MOTIONS = ("wave", "circle", "raise_both_arms", "cross_arms")


def render(num: int, frames: int, width: int, height: int):
    """``num`` distinct rendered sequences (motion and seed vary): (lefts, rights, colours)."""
    rig = armar_head_rig(width=width, height=height)
    ls, rs, colours = [], [], None
    for k in range(num):
        sc = make_scene(f"builtin:{MOTIONS[k % len(MOTIONS)]}", SceneConfig(rig=rig, seed=k, mismatch="mild"),
                        num_frames=frames)  # fmt: skip
        if colours is None:  # the subject's colours are drawn from the seed: keep the first
            colours = {"shirt_rgb": sc.colours["shirt"], "skin_rgb": sc.colours["skin"]}
        pairs = [sc.frame(t) for t in range(frames)]
        ls.append(np.stack([p[0] for p in pairs]))
        rs.append(np.stack([p[1] for p in pairs]))
    return np.stack(ls), np.stack(rs), rig, colours


def _tile(x, b):
    return np.concatenate([x] * (-(-b // len(x))))[:b]


def measure(model, lefts, rights, batch: int, repeats: int):
    bl, br = _tile(lefts, batch), _tile(rights, batch)
    keys = jax.random.split(jax.random.key(0), batch)
    t0 = time.perf_counter()
    jax.block_until_ready(track_many(model, bl, br, key=keys))  # compiles
    compile_s = time.perf_counter() - t0
    best = np.inf
    for _ in range(repeats):
        t0 = time.perf_counter()
        jax.block_until_ready(track_many(model, bl, br, key=keys))
        best = min(best, time.perf_counter() - t0)
    return batch / best, compile_s, best


SHARDED_CHECK = textwrap.dedent("""
    import json, sys
    import numpy as np
    sys.path.insert(0, {root!r})
    import jax
    from jax.sharding import Mesh
    sys.argv = ["batch"]
    import benchmarks.batch as bb
    from jaxmocap import CaptureModel
    from jaxmocap._batch import track_many
    from jaxmocap.tracker import TrackerConfig
    lefts, rights, rig, colours = bb.render({num}, {frames}, {width}, {height})
    model = CaptureModel.create(rig, **colours, config=TrackerConfig(num_particles={particles}, num_runs={runs}))
    keys = jax.random.split(jax.random.key(3), {num})
    sharded = track_many(model, lefts, rights, key=keys)  # default mesh: both host devices
    one = Mesh(np.array(jax.devices()[:1]), ("batch",))
    plain = track_many(model, lefts, rights, key=keys, mesh=one)
    half = {num} // 2
    parts = [track_many(model, lefts[s], rights[s], key=keys[s], mesh=one) for s in (slice(0, half), slice(half, None))]
    a, b = np.asarray(sharded.frames.hands), np.asarray(plain.frames.hands)
    c = np.concatenate([np.asarray(p.frames.hands) for p in parts])
    per_frame = np.abs(a - b).reshape(a.shape[0], a.shape[1], -1).max(-1)  # (B, T)
    over = per_frame > 1e-5
    print(json.dumps({{"devices": jax.device_count(), "shards": len(sharded.frames.hands.sharding.device_set),
                      "max_abs_diff_m": float(np.max(np.abs(a - b))),
                      "max_abs_diff_first_frame_m": float(per_frame[:, 0].max()),
                      "first_frame_over_1e-5_m": [int(np.argmax(o)) if o.any() else None for o in over],
                      "max_abs_diff_same_local_batch_m": float(np.max(np.abs(a - c)))}}))
""")


def sharded_check(frames, width, height, particles, runs, num=4):
    # the XLA options of the jaxmocap command and the tests (jaxmocap/_xla_flags.py), two host devices
    env = dict(os.environ, XLA_FLAGS=f"--xla_force_host_platform_device_count=2 {cpu_flags()}", JAX_PLATFORMS="cpu")
    code = SHARDED_CHECK.format(root=ROOT, num=num, frames=frames, width=width, height=height, particles=particles,
                                runs=runs)  # fmt: skip
    proc = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, cwd=ROOT)
    if proc.returncode != 0:
        raise RuntimeError(f"sharded check failed:\n{proc.stderr[-3000:]}")
    info = json.loads(proc.stdout.strip().splitlines()[-1])
    info["equal"] = bool(info["devices"] == 2 and info["shards"] == 2 and info["max_abs_diff_m"] <= 1e-5)
    return info


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="8 frames of 320x240, 1 repeat")
    ap.add_argument("--json", metavar="PATH")
    ap.add_argument("--frames", type=int, default=None, help="frames per sequence (default 30, quick 8)")
    ap.add_argument("--size", default=None, help="image size WxH (default 640x480, quick 320x240)")
    ap.add_argument("--repeats", type=int, default=None, help="timed runs per batch size (default 3, quick 1)")
    args = ap.parse_args(argv)
    if args.json and os.path.exists(args.json):
        raise SystemExit(f"refusing to overwrite existing file {args.json}")
    frames = args.frames or (8 if args.quick else 30)
    width, height = (int(v) for v in (args.size or ("320x240" if args.quick else "640x480")).split("x"))
    repeats = args.repeats or (1 if args.quick else 3)
    config = TrackerConfig()  # the paper's: 150 particles, 4 annealing runs
    t0 = time.perf_counter()
    lefts, rights, rig, colours = render(4, frames, width, height)
    render_s = time.perf_counter() - t0
    model = CaptureModel.create(rig, **colours, config=config)
    rates, compile_s, run_s = {}, {}, {}
    for b in BATCHES:
        rate, c, r = measure(model, lefts, rights, b, repeats)
        rates[str(b)], compile_s[str(b)], run_s[str(b)] = rate, c, r
        print(f"batch {b:3d}: {rate:8.2f} sequences/s ({rate * frames:8.1f} frames/s), run {r:.3f} s, "
              f"compile {c:.1f} s", flush=True)  # fmt: skip
    check = sharded_check(frames, width, height, config.num_particles, config.num_runs)
    print(f"2 host devices: sharded equals unsharded: {check['equal']} (max |diff| {check['max_abs_diff_m']:.2e} m)")
    result = {
        "sequences_per_s": rates,
        "devices": jax.device_count(),
        "sharded_equals_unsharded": check["equal"],
        "frames_per_sequence": frames,
        "image_size": [width, height],
        "particles": config.num_particles,
        "annealing_runs": config.num_runs,
        "frames_per_s": {k: v * frames for k, v in rates.items()},
        "speedup_vs_batch_1": {k: v / rates["1"] for k, v in rates.items()},
        "compile_s": compile_s,
        "run_s": run_s,
        "render_s": render_s,
        "sharded_check": check,
        "xla_flags": os.environ.get("XLA_FLAGS", ""),
        "cpu_count": os.cpu_count(),
    }
    if args.json:
        with open(args.json, "x") as f:
            json.dump(result, f, indent=2)
    return result


if __name__ == "__main__":
    main()
