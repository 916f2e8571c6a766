"""Faults in tracking: recovery, NaN, jumps and flags of the whole capture chain on faulty scenes.

Each fault is a rendered scene (``SceneConfig(faults=...)``, :class:`jaxmocap.scene.Fault`) of the
built-in ``wave`` (mild body mismatch, cluttered room, 30 Hz); the fault starts at frame
``FAULT_START`` (the tracker has locked on by then) and is tracked by :func:`jaxmocap.track`
from the recording on disk, as a user would. The same seed without the fault is the reference.

Measures per fault (``A``: the arms whose hand the fault hides, both for the others):

- ``recovery_frames``: frames from the end of the fault (from its onset for ``lighting_step``,
  which lasts to the end) to the first frame ``k`` from which, for three frames in a row, every
  arm in ``A`` has ``max(elbow error, hand error) <= max(60 mm, 1.5 x the clean run's error at
  that frame)``; None when that never happens before the recording ends.
- ``nan_outputs``: non-finite values in any output array (all faults, all seeds).
- ``max_jump_mm_during_fault``: the largest frame-to-frame displacement of any of the 7 output
  joints over the fault's frames (``max_jump_mm_clean``: the same over the whole clean run).
- ``max_jump_mm_clean_same_frames``: the clean run's largest jump over the same frames (the
  tracker's own jitter, for comparison); ``max_jump_mm_clean``: over the whole clean run.
- ``hands_measured_again_after_frames``: frames from the recovery's start until the blob tracker
  reports every hand of ``A`` measured again (the hand tracker's part of the recovery).
- ``flagged_frac_during_fault``: the fraction of (frame, arm in ``A``) of the fault flagged
  ``unreliable`` by the tracker (which includes "hand not measured").

Usage: python benchmarks/faults.py [--quick] [--json PATH] [--seeds N] [--data DIR]
"""

from __future__ import annotations

import argparse
import json
import os
import pathlib
import sys
import tempfile
import time


os.environ.setdefault("XLA_FLAGS", "--xla_cpu_multi_thread_eigen=false")
sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

import jax  # noqa: E402
import jax.random as jr  # noqa: E402
import numpy as np  # noqa: E402

from jaxmocap._capture import track  # noqa: E402
from jaxmocap._recording import open_recording  # noqa: E402
from jaxmocap.scene import Fault, SceneConfig, render_recording  # noqa: E402
from jaxmocap.scene._faults import fault_metadata  # noqa: E402


FAULT_START = 15
"""Frame at which every fault starts (after the tracker has locked on)."""
AFTER = 15
"""Frames after the longest fault (30 frames) for the tracker to recover."""
NUM_FRAMES = FAULT_START + 30 + AFTER
THRESHOLD_MM = 60.0
RELATIVE = 1.5
HOLD = 3


def fault_set(quick: bool) -> dict[str, tuple[Fault, ...]]:
    """The faults measured (name -> faults of the scene), all starting at ``FAULT_START``."""
    s = FAULT_START
    hidden = (1, 5, 30) if quick else (1, 2, 5, 10, 20, 30)
    faults = {f"hide_hand_{n}": (Fault("hide_hand", s, s + n, hand="right"),) for n in hidden}
    faults.update({
        "leave_view": (Fault("leave_view", s, s + 15),),
        "black": (Fault("black", s, s + 3),),
        "saturated": (Fault("saturated", s, s + 3),),
        "lighting_step_dim": (Fault("lighting_step", s, None, gain=0.55),),
    })
    if not quick:
        faults["hide_both_hands_10"] = (Fault("hide_hand", s, s + 10, hand="both"),)
        faults["black_15"] = (Fault("black", s, s + 15),)
        faults["lighting_step_bright"] = (Fault("lighting_step", s, None, gain=1.5, offset=10.0),)
    return faults


def _errors(res, gt_joints):
    """(T, 2) per arm: max of elbow and hand error (mm)."""
    el = np.linalg.norm(res.joints[:, [2, 5]] - gt_joints[:, [2, 5]], axis=-1)
    ha = np.linalg.norm(res.joints[:, [3, 6]] - gt_joints[:, [3, 6]], axis=-1)
    return np.maximum(el, ha) * 1000.0


def recovery_frames(err, err_clean, arms, begin: int, *, threshold_mm=THRESHOLD_MM, relative=RELATIVE,
                    hold=HOLD):  # fmt: skip
    """Frames from ``begin`` until the error of ``arms`` is back under the threshold (None: never).

    Args:
        err: (T, 2) per-arm error (mm) of the faulty run; err_clean: the same of the clean run.
        arms: the arms that must recover.
        begin: the frame from which recovery is counted (the fault's end, or onset).
    """
    arms = list(arms)
    limit = np.maximum(threshold_mm, relative * err_clean[:, arms])
    ok = np.all(err[:, arms] <= limit, axis=1)
    t = ok.shape[0]
    for k in range(begin, t):
        if ok[k : min(k + hold, t)].all():
            return k - begin
    return None


def _max_jump(joints, lo: int, hi: int) -> float:
    """Largest displacement (mm) of any joint between consecutive frames k-1, k for k in [lo, hi)."""
    lo = max(lo, 1)
    if hi <= lo:
        return 0.0
    d = np.linalg.norm(joints[lo:hi] - joints[lo - 1 : hi - 1], axis=-1)
    return float(d.max() * 1000.0)


def _non_finite(res) -> int:
    n = 0
    for x in res:
        a = np.asarray(x)
        if a.dtype.kind == "f":
            n += int(np.count_nonzero(~np.isfinite(a)))
    return n


def _over_seeds(values) -> dict:
    """Mean and std of the recoveries over seeds, and how many seeds did not recover."""
    done = [v for v in values if v is not None]
    out = {"not_recovered": len(values) - len(done)}
    if done:
        out.update(mean=float(np.mean(done)), std=float(np.std(done)))
    return out


def _render(tmp: pathlib.Path, name: str, faults, seed: int, frames: int) -> pathlib.Path:
    out = tmp / f"{name}_{seed}_{frames}"
    if not out.exists():
        render_recording("builtin:wave", out, SceneConfig(mismatch="mild", seed=seed, faults=faults),
                         num_frames=frames)  # fmt: skip
    return out


def fault_recovery(tmp: str | os.PathLike, *, quick: bool = True, seeds: int = 1, faults=None,
                   frames: int = NUM_FRAMES, log=None) -> dict:  # fmt: skip
    """Render and track every fault of :func:`fault_set` (and the clean scenes) over seeds.

    Args:
        tmp: folder for the rendered recordings (reused when they exist).
        quick: the short fault list.
        seeds: seeds 0..seeds-1 (scene and tracker key).
        faults: name -> faults, instead of :func:`fault_set`.
        frames: frames per recording.
        log: optional callable for progress lines.

    Returns:
        ``{"recovery_frames": {fault: worst over seeds (None: not recovered)}, "nan_outputs": n,
        "max_jump_mm_during_fault": {...}, "flagged_frac_during_fault": {...}, ...}``.
    """
    tmp = pathlib.Path(tmp)
    faults = fault_set(quick) if faults is None else faults
    per: dict = {name: {"recovery": [], "jump": [], "flagged": [], "clean_jump": [], "remeasured": []}
                 for name in faults}  # fmt: skip
    clean_jumps, nan_total, t0 = [], 0, time.perf_counter()
    for seed in range(seeds):
        key = jr.key(seed)
        clean_rec = _render(tmp, "clean", (), seed, frames)
        gt = open_recording(clean_rec).ground_truth.joints_left_cam
        clean = track(clean_rec, key=key)
        nan_total += _non_finite(clean)
        err_clean = _errors(clean, gt)
        clean_jumps.append(_max_jump(clean.joints, 1, frames))
        for name, fs in faults.items():
            res = track(_render(tmp, name, fs, seed, frames), key=key)
            nan_total += _non_finite(res)
            err = _errors(res, gt)
            f = fs[0]
            arms = f.arms() or (0, 1)
            end = f.end(frames)
            begin = f.start if f.stop is None else end
            per[name]["recovery"].append(recovery_frames(err, err_clean, arms, begin))
            per[name]["jump"].append(_max_jump(res.joints, f.start, end))
            per[name]["flagged"].append(float(res.unreliable[f.start : end][:, list(arms)].mean()))
            per[name]["clean_jump"].append(_max_jump(clean.joints, f.start, end))
            seen = np.nonzero(res.hands_measured[begin:, list(arms)].all(axis=1))[0]
            per[name]["remeasured"].append(int(seen[0]) if len(seen) else None)
            if log:
                a = list(arms)
                after = err[end:, a].mean() if end < frames else float("nan")
                log(f"seed {seed} {name:22s} recovery {per[name]['recovery'][-1]} "
                    f"jump {per[name]['jump'][-1]:.0f} mm flagged {per[name]['flagged'][-1]:.2f} "
                    f"err during {err[f.start:end, a].mean():.0f} (clean {err_clean[f.start:end, a].mean():.0f}) "
                    f"after {after:.0f} mm [{time.perf_counter() - t0:.0f} s]")  # fmt: skip

    def worst(v):
        return None if any(x is None for x in v) else int(max(v))

    hidden = {n: worst(v["recovery"]) for n, v in per.items() if n.startswith("hide_hand_")}
    return {
        "recovery_frames": {n: worst(v["recovery"]) for n, v in per.items()},
        "nan_outputs": nan_total,
        "max_jump_mm_during_fault": {n: float(max(v["jump"])) for n, v in per.items()},
        "max_jump_mm_clean": float(max(clean_jumps)),
        "max_jump_mm_clean_same_frames": {n: float(max(v["clean_jump"])) for n, v in per.items()},
        "hands_measured_again_after_frames": {n: worst(v["remeasured"]) for n, v in per.items()},
        "flagged_frac_during_fault": {n: float(np.mean(v["flagged"])) for n, v in per.items()},
        "recovery_frames_over_seeds": {n: _over_seeds(v["recovery"]) for n, v in per.items()},
        "hidden_hand_recovers_within_5": bool(all(r is not None and r <= 5 for r in hidden.values())),
        "faults": {n: [fault_metadata(f) for f in fs] for n, fs in faults.items()},
        "protocol": {
            "motion": "builtin:wave", "mismatch": "mild", "frames": frames, "fault_start": FAULT_START,
            "seeds": seeds, "recovered": f"{HOLD} frames in a row with max(elbow, hand) error <= "
            f"max({THRESHOLD_MM:g} mm, {RELATIVE:g} x clean run's error)",
        },  # fmt: skip
    }


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer faults, 1 seed")
    ap.add_argument("--json", metavar="PATH")
    ap.add_argument("--seeds", type=int, default=None, help="number of seeds (default 5, quick 1)")
    ap.add_argument("--data", metavar="DIR", help="where to render the recordings (default: a temp dir)")
    args = ap.parse_args(argv)
    seeds = args.seeds or (1 if args.quick else 5)
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="jaxmocap_faults_") as td:
        tmp = pathlib.Path(args.data or td)
        tmp.mkdir(parents=True, exist_ok=True)
        results = fault_recovery(tmp, quick=args.quick, seeds=seeds, log=lambda s: print(s, flush=True))
    results["wall_s"] = time.perf_counter() - t0
    results["machine"] = f"{os.cpu_count()} cores, jax {jax.__version__}"
    text = json.dumps(results, indent=2)
    print(text)
    if args.json:
        pathlib.Path(args.json).write_text(text + "\n")
    return results


if __name__ == "__main__":
    main()
