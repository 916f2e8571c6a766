"""Gradient-based ablation study of the arm tracker (issue 10).

On a rendered recording (``--mismatch mild``, clutter, 30 Hz) the loss is the mean elbow error of
the arm tracker over the sequence (frames after the automatic initialisation). Its gradient with
respect to the paper's continuous parameters (t_d, s_g, s_d, the adaptive-noise gain, the
shoulder-offset noise, the IK fraction, the arm cone radii) comes from automatic differentiation
through the whole filter (:func:`jaxmocap.tracker.tracking_loss`, relaxations of
:func:`jaxmocap.tracker.differentiable_config`), averaged over keys. Reported against central finite
differences of the key-averaged loss (step ``--rel-step`` of each value), and against the discrete
ablations of ``benchmarks/track.py`` that have a continuous analogue here: no IK sampling (IK
fraction 0.6 -> 0) and static shoulder (offset noise -> 0). For those the first-order prediction
``grad . (theta_ablated - theta)`` and the measured change of the loss should have the same sign.

Usage: python benchmarks/ablation_grad.py [--quick] [--json PATH] [--plot PNG]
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


jax.config.update("jax_enable_x64", True)

import jax.numpy as jnp  # noqa: E402
import jax.random as jr  # noqa: E402
import numpy as np  # noqa: E402

from jaxmocap._capture import CaptureModel, capture_init, capture_observations  # noqa: E402
from jaxmocap._recording import open_recording  # noqa: E402
from jaxmocap.scene import SceneConfig, builtin_motion, render_recording  # noqa: E402
from jaxmocap.tracker import (  # noqa: E402
    PARAM_NAMES,
    TrackerConfig,
    differentiable_config,
    expected_loss_fd,
    sensitivity_params,
    tracking_loss,
)


# discrete ablations of benchmarks/track.py with a continuous analogue: (parameter, ablated value)
ANALOGUES = {"no_ik_sampling": ("ik_fraction", 0.0), "static_shoulder": ("offset_noise", 0.0)}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="12 frames, 48 particles, 4 keys")
    ap.add_argument("--json", metavar="PATH")
    ap.add_argument("--plot", metavar="PNG")
    ap.add_argument("--keys", type=int, help="keys averaged over (default 4 quick, 16 full)")
    ap.add_argument("--rel-step", type=float, default=0.1, help="finite-difference step per value")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args(argv)
    frames = 12 if args.quick else 40
    particles = 48 if args.quick else 150
    num_keys = args.keys or (4 if args.quick else 16)

    tmp = pathlib.Path(tempfile.mkdtemp(prefix="jaxmocap_gradabl_"))
    render_recording(builtin_motion("wave", num_frames=frames), tmp / "rec", SceneConfig(mismatch="mild", seed=args.seed),
                     num_frames=frames)  # fmt: skip
    rec = open_recording(tmp / "rec")
    lefts, rights = rec.read_all()
    colours = json.loads((tmp / "rec" / "scene.json").read_text())["colours_rgb"]
    model = CaptureModel.create(rec.rig, shirt_rgb=colours["shirt"], skin_rgb=colours["skin"])
    st = jax.jit(capture_init)(model, jnp.asarray(lefts[0]), jnp.asarray(rights[0]), key=jr.key(1))
    obs = jax.jit(capture_observations)(model, st.blobs, jnp.asarray(lefts), jnp.asarray(rights), key=jr.key(2))
    obs = jax.tree_util.tree_map(lambda x: x.astype(jnp.float64) if jnp.issubdtype(x.dtype, jnp.floating) else x, obs)
    dims = jax.tree_util.tree_map(lambda x: jnp.asarray(x, jnp.float64), model.dims)
    rig = jax.tree_util.tree_map(lambda x: jnp.asarray(x, jnp.float64) if hasattr(x, "dtype") else x, model.rig)
    elbows = jnp.asarray(rec.ground_truth.joints_left_cam[:, [2, 5]], jnp.float64)
    skip = 3

    cfg = differentiable_config(TrackerConfig(num_particles=particles))
    theta = sensitivity_params(cfg)
    keys = jr.split(jr.key(args.seed + 100), num_keys)

    def loss_fn(th, key):
        return tracking_loss(th, cfg, dims, rig, obs, elbows, key=key, skip=skip)

    grad_fn = jax.jit(lambda th: jax.vmap(lambda k: jax.grad(loss_fn)(th, k))(keys))
    t0 = time.perf_counter()
    g_all = jax.block_until_ready(grad_fn.lower(theta).compile())
    compile_s = time.perf_counter() - t0
    t0 = time.perf_counter()
    g_keys = jax.block_until_ready(g_all(theta))
    grad_s = time.perf_counter() - t0
    grads = {n: float(jnp.mean(g_keys[i])) for i, n in enumerate(PARAM_NAMES)}
    grads_sem = {n: float(jnp.std(g_keys[i]) / np.sqrt(num_keys)) for i, n in enumerate(PARAM_NAMES)}
    fd = expected_loss_fd(loss_fn, theta, keys, rel_step=args.rel_step)
    rel = {n: abs(grads[n] - fd[n]) / max(abs(fd[n]), 1e-9) for n in PARAM_NAMES}

    # the discrete ablations with a continuous analogue, measured with the exact (unrelaxed) filter
    exact = TrackerConfig(num_particles=particles)
    ablated_cfg = {"no_ik_sampling": TrackerConfig(num_particles=particles, ik_sampling=False),
                   "static_shoulder": TrackerConfig(num_particles=particles, shoulder="static")}  # fmt: skip
    th_exact = sensitivity_params(exact)

    def mean_loss(c):
        f = jax.jit(jax.vmap(lambda k: tracking_loss(th_exact, c, dims, rig, obs, elbows, key=k, skip=skip)))
        return float(jnp.mean(f(keys)))

    base = mean_loss(exact)
    ablations, agree = {}, []
    for name, (param, value) in ANALOGUES.items():
        measured = mean_loss(ablated_cfg[name]) - base
        predicted = grads[param] * (value - float(getattr(theta, param)))
        ablations[name] = {"parameter": param, "measured_loss_change_mm": 1000 * measured,
                           "predicted_loss_change_mm": 1000 * predicted}  # fmt: skip
        agree.append(float(np.sign(measured) == np.sign(predicted)))
    loss_keys = jax.jit(jax.vmap(lambda k: loss_fn(theta, k)))(keys)
    results = {
        "loss_elbow_err_mm": 1000 * float(jnp.mean(loss_keys)),
        "loss_elbow_err_mm_std_over_keys": 1000 * float(jnp.std(loss_keys)),
        "grads": grads, "grads_sem": grads_sem, "fd": fd, "rel_err": rel,
        "sign_agreement_fd": float(np.mean([np.sign(grads[n]) == np.sign(fd[n]) for n in PARAM_NAMES])),
        "sign_agreement_with_ablations": float(np.mean(agree)),
        "ablations": ablations,
        "theta": {n: float(theta[i]) for i, n in enumerate(PARAM_NAMES)},
        "frames": frames, "particles": particles, "keys": num_keys, "rel_step": args.rel_step,
        "compile_s": compile_s, "grad_s_all_keys": grad_s,
        "estimator": "pathwise (reparameterised noise, stop-gradient resampling indices), logistic "
                     "fusion step of 5 mm, soft IK gate; see jaxmocap/tracker/_sensitivity.py",
    }  # fmt: skip
    print(json.dumps(results, indent=2))
    if args.json:
        pathlib.Path(args.json).write_text(json.dumps(results, indent=2))
    if args.plot:
        _plot(pathlib.Path(args.plot), results)
    return results


def _plot(path: pathlib.Path, r: dict) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = list(PARAM_NAMES)
    # sensitivity of the elbow error (mm) to a 10 % change of each parameter: comparable units
    scale = [0.1 * abs(r["theta"][n]) * 1000 for n in names]
    g = [r["grads"][n] * s for n, s in zip(names, scale)]
    e = [r["grads_sem"][n] * s for n, s in zip(names, scale)]
    f = [r["fd"][n] * s for n, s in zip(names, scale)]
    x = np.arange(len(names))
    fig, ax = plt.subplots(figsize=(8, 3.6))
    ax.bar(x - 0.2, g, 0.4, yerr=e, label="autodiff (mean over keys)")
    ax.bar(x + 0.2, f, 0.4, label="finite differences of the mean loss")
    ax.axhline(0, color="k", lw=0.8)
    ax.set_xticks(x, names, rotation=20)
    ax.set_ylabel("elbow error change (mm) per +10 %")
    ax.set_title("Sensitivity of the tracking error to the filter's parameters")
    ax.legend(fontsize=8)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=100)
    plt.close(fig)


if __name__ == "__main__":
    main()
