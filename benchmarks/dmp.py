"""DMP benchmark: accuracy of the goal-scaling variants and of generalisation, and rollout speed.

One fixed protocol (issue 7): a 3-D reach of 1 s sampled at 500 steps from (0.40, -0.20, 0.10) to
(0.55, 0.25, 0.12) m, minimum jerk plus a bump ``64 s^3 (1 - s)^3`` of 150 mm in z and 50 mm in x
(its peak, the via point, at 0.5 s); 50 basis functions; 1000 new goals ``g + U(+-0.3 m)^3``
(seed 0). "Shape error" is the RMSE between a rollout and the same family's path to that goal
(minimum jerk to the new goal plus the same bump). Generalisation uses 27 examples of the family
with goals on the 3 x 3 x 3 grid ``g + {-0.3, 0, 0.3}^3``.

Speed is compared, in the same run, with a NumPy reference of the same equations (classical
RK4 written step by step, float64): vectorised over the goals, and as a loop over goals like
movement_primitives runs; and with movement_primitives itself when it is installed
(``pip install movement-primitives``). JAX times exclude compilation (reported apart); each
timing is the median of repeated calls, with ``block_until_ready``.

Usage: ``python benchmarks/dmp.py [--quick] [--json PATH]``.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import sys
import time
from pathlib import Path


sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import jax  # noqa: E402


jax.config.update("jax_enable_x64", True)

import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

import dmp  # noqa: E402


T_DEMO = 1.0
N_STEPS = 500
START = np.array([0.40, -0.20, 0.10])
GOAL = np.array([0.55, 0.25, 0.12])
BUMP = np.array([0.05, 0.0, 0.15])
NUM_BASIS = 50


def family(t, goal):
    """Minimum jerk from START to ``goal`` plus the bump, sampled at ``t`` (s)."""
    s = np.asarray(t)[:, None] / T_DEMO
    m = 10 * s**3 - 15 * s**4 + 6 * s**5
    return START + (np.asarray(goal) - START) * m + 64 * s**3 * (1 - s) ** 3 * BUMP


def _timeit(fn, repeats):
    """Median and minimum wall time (ms) of ``fn()`` (which must block)."""
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return 1e3 * float(np.median(times)), 1e3 * float(np.min(times))


def _rmse_mm(a, b):
    return 1e3 * float(np.sqrt(np.mean(np.sum((np.asarray(a) - np.asarray(b)) ** 2, axis=-1))))


# ------------------------------------------------------------------------------------------
# NumPy reference: the same equations, classical RK4 written out, float64


def numpy_rollout(d: dmp.DMP, goals: np.ndarray, start: np.ndarray, n: int) -> np.ndarray:
    """Roll out ``d`` to each goal (G, D) from ``start``; returns positions (G, n, D)."""
    w = np.asarray(d.weights, np.float64)
    tau = float(d.tau)
    dt = tau / (n - 1)
    nb = w.shape[0]
    c = np.exp(-d.alpha_x * np.linspace(0, 1, nb))
    sigma2 = 1.0 / (2.0 * math.log(1.0 / d.overlap)) / (nb - 1) ** 2
    h = 1.0 / (2.0 * sigma2 * d.alpha_x**2 * c**2)
    th = np.arange(2 * n + 1) * 0.5 * dt
    x = np.exp(-d.alpha_x * th / tau)
    e = -h[None, :] * (x[:, None] - c[None, :]) ** 2
    psi = np.exp(e - e.max(axis=1, keepdims=True))
    f = x[:, None] * (psi @ w) / psi.sum(axis=1, keepdims=True)  # (2n+1, D)
    u = np.asarray(d.goal) - np.asarray(d.start)
    un = goals - start[None, :]  # (G, D)
    g_count, dim = goals.shape
    if d.variant == "original":
        us = np.where(np.abs(u) >= d.eps, u, np.where(u < 0, -d.eps, d.eps))
        m = np.zeros((g_count, dim, dim))
        idx = np.arange(dim)
        m[:, idx, idx] = 1.0 + (un - u) / us
        sh = 0.0
    elif d.variant == "hoffmann":
        m = np.broadcast_to(np.eye(dim), (g_count, dim, dim))
        sh = 1.0
    else:
        m = np.eye(dim)[None] + (un - u)[:, :, None] * (u / max(u @ u, d.eps**2))[None, None, :]
        sh = 0.0
    az, k = d.alpha_z, d.alpha_z * d.beta_z
    mf = np.einsum("gij,tj->tgi", m, f)  # (2n+1, G, D)
    drive = k * goals[None] + mf - sh * k * un[None] * x[:, None, None]

    def zdot(y, z, j):
        return (drive[j] - k * y - az * z) / tau

    y = np.broadcast_to(start, goals.shape).copy()
    z = np.zeros_like(y)
    out = np.empty((n, g_count, dim))
    for i in range(n):
        out[i] = y
        k1y, k1z = z / tau, zdot(y, z, 2 * i)
        y2, z2 = y + 0.5 * dt * k1y, z + 0.5 * dt * k1z
        k2y, k2z = z2 / tau, zdot(y2, z2, 2 * i + 1)
        y3, z3 = y + 0.5 * dt * k2y, z + 0.5 * dt * k2z
        k3y, k3z = z3 / tau, zdot(y3, z3, 2 * i + 1)
        k4y, k4z = (z + dt * k3z) / tau, zdot(y + dt * k3y, z + dt * k3z, 2 * i + 2)
        y = y + dt / 6 * (k1y + 2 * k2y + 2 * k3y + k4y)
        z = z + dt / 6 * (k1z + 2 * k2z + 2 * k3z + k4z)
    return out.transpose(1, 0, 2)


# ------------------------------------------------------------------------------------------


def variant_accuracy(t, demo, goals, num_goals):
    out = {}
    fam = np.stack([family(t, g) for g in goals])
    for variant in dmp.VARIANTS:
        d = dmp.learn_dmp(t, demo, num_basis=NUM_BASIS, variant=variant)
        d_lwr = dmp.learn_dmp(t, demo, num_basis=NUM_BASIS, variant=variant, method="lwr")
        rep = dmp.rollout(d, num_steps=N_STEPS)
        rep_lwr = dmp.rollout(d_lwr, num_steps=N_STEPS)
        roll = jax.jit(jax.vmap(lambda g, d=d: dmp.rollout(d, goal=g, num_steps=N_STEPS).y))
        ys = np.asarray(roll(jnp.asarray(goals)))
        # the same goals, run for 3 tau (phase 1e-6): does the variant converge at all?
        late = jax.jit(jax.vmap(lambda g, d=d: dmp.rollout(
            d, goal=g, num_steps=N_STEPS, dt=3.0 * d.tau / (N_STEPS - 1)).y[-1]))  # fmt: skip
        y_late = np.asarray(late(jnp.asarray(goals)))
        goal_err = 1e3 * np.linalg.norm(ys[:, -1] - goals, axis=1)
        goal_err_late = 1e3 * np.linalg.norm(y_late - goals, axis=1)
        out[variant] = {
            "reproduction_rmse_mm": _rmse_mm(rep.y, demo),
            "goal_err_mm_median": float(np.median(goal_err)),
            "goal_err_mm_max": float(np.max(goal_err)),
            "shape_err_mm": _rmse_mm(ys, fam),
            "reproduction_rmse_mm_lwr": _rmse_mm(rep_lwr.y, demo),
            "goal_err_mm_max_at_3tau": float(np.max(goal_err_late)),
            "max_excursion_from_family_mm": 1e3 * float(np.max(np.linalg.norm(ys - fam, axis=-1))),
        }
    out["_goals"] = num_goals
    return out


def generalization_accuracy(t, goals, fit_hyperparameters):
    grid = GOAL + np.stack(np.meshgrid(*[[-0.3, 0.0, 0.3]] * 3, indexing="ij"), -1).reshape(-1, 3)
    trajs = np.stack([family(t, g) for g in grid])
    lib = dmp.learn_library(grid, np.tile(t, (len(grid), 1)), trajs, num_basis=NUM_BASIS)
    fam = np.stack([family(t, g) for g in goals])
    roll = jax.jit(jax.vmap(lambda d: dmp.rollout(d, num_steps=N_STEPS).y))
    methods = {
        "lwr": lambda q: dmp.generalize_lwr(lib, q),
        "gpr": lambda q: dmp.generalize_gpr(lib, q),
        "gpr_constant_mean": lambda q: dmp.generalize_gpr(lib, q, mean="constant"),
    }
    if fit_hyperparameters:
        hp = dmp.fit_gpr_hyperparameters(lib, mean="constant")
        methods["gpr_constant_mean_fitted"] = lambda q: dmp.generalize_gpr(
            lib, q, hyperparameters=hp, mean="constant")  # fmt: skip
    out = {}
    for name, fn in methods.items():
        ys = np.asarray(roll(jax.jit(jax.vmap(fn))(jnp.asarray(goals))))
        out[name] = {"generalization_shape_err_mm": _rmse_mm(ys, fam)}
    out["_examples"] = len(grid)
    out["_note"] = (
        "the family is affine in the goal, so local-linear LWR and GPR with a linear mean are "
        "exact up to the DMP's own learning error; the constant-mean GPR shows what a GP alone "
        "gives with default (and, without --quick, marginal-likelihood-fitted) hyperparameters"
    )
    return out


def timings(t, demo, goals, repeats, loop_goals):
    res = {}
    tj, yj = jnp.asarray(t), jnp.asarray(demo)
    learn = jax.jit(lambda a, b: dmp.learn_dmp(a, b, num_basis=NUM_BASIS))
    t0 = time.perf_counter()
    learn_c = learn.lower(tj, yj).compile()
    res["learn_compile_ms"] = 1e3 * (time.perf_counter() - t0)
    res["learn_ms"], res["learn_ms_min"] = _timeit(
        lambda: jax.block_until_ready(learn_c(tj, yj)), repeats)  # fmt: skip
    d64 = dmp.learn_dmp(t, demo, num_basis=NUM_BASIS)
    g64 = jnp.asarray(goals)
    for label, dtype in (("", jnp.float32), ("_float64", jnp.float64)):
        d = jax.tree_util.tree_map(lambda a: a.astype(dtype), d64)
        gs = g64.astype(dtype)
        one = jax.jit(lambda g, d=d: dmp.rollout(d, goal=g, num_steps=N_STEPS).y)
        many = jax.jit(jax.vmap(lambda g, d=d: dmp.rollout(d, goal=g, num_steps=N_STEPS).y))
        t0 = time.perf_counter()
        one_c = one.lower(gs[0]).compile()
        res[f"rollout_compile_ms_1{label}"] = 1e3 * (time.perf_counter() - t0)
        t0 = time.perf_counter()
        many_c = many.lower(gs).compile()
        res[f"rollout_compile_ms_1000_batched{label}"] = 1e3 * (time.perf_counter() - t0)
        jax.block_until_ready(one_c(gs[0]))
        jax.block_until_ready(many_c(gs))
        res[f"rollout_ms_1{label}"], res[f"rollout_ms_1_min{label}"] = _timeit(
            lambda: jax.block_until_ready(one_c(gs[0])), 5 * repeats)  # fmt: skip
        res[f"rollout_ms_1000_batched{label}"], res[f"rollout_ms_1000_batched_min{label}"] = (
            _timeit(lambda: jax.block_until_ready(many_c(gs)), repeats))  # fmt: skip
        if dtype == jnp.float32:
            y32 = np.asarray(many_c(gs), np.float64)
    roll64 = jax.jit(jax.vmap(lambda g: dmp.rollout(d64, goal=g, num_steps=N_STEPS).y))
    y64 = np.asarray(roll64(g64))
    res["float32_vs_float64_max_abs_diff_mm"] = 1e3 * float(np.max(np.abs(y32 - y64)))

    # NumPy reference of the same equations (float64)
    ref = numpy_rollout(d64, goals, START, N_STEPS)
    res["jax_vs_numpy_max_abs_diff_m"] = float(np.max(np.abs(ref - y64)))
    res["numpy_ms_1000_vectorized"], _ = _timeit(
        lambda: numpy_rollout(d64, goals, START, N_STEPS), max(2, repeats // 5))  # fmt: skip
    res["numpy_rollout_ms_1"], _ = _timeit(
        lambda: numpy_rollout(d64, goals[:1], START, N_STEPS), repeats)  # fmt: skip
    t0 = time.perf_counter()
    for g in goals[:loop_goals]:
        numpy_rollout(d64, g[None], START, N_STEPS)
    per = (time.perf_counter() - t0) / loop_goals
    res["numpy_ms_1000_loop"] = 1e3 * per * 1000
    res["numpy_ms_1000_loop_measured_on"] = loop_goals
    res["speedup_1000_vs_numpy_vectorized"] = (
        res["numpy_ms_1000_vectorized"] / res["rollout_ms_1000_batched_float64"])
    res["speedup_1000_vs_numpy_loop"] = res["numpy_ms_1000_loop"] / res["rollout_ms_1000_batched"]
    res["speedup_1_vs_numpy"] = res["numpy_rollout_ms_1"] / res["rollout_ms_1_float64"]
    return res


def movement_primitives_timings(t, demo, goals, loop_goals, repeats):
    try:
        from movement_primitives.dmp import DMP as MPDMP
    except ImportError:
        return {
            "movement_primitives_rollout_ms_1": None,
            "movement_primitives_ms_1000": None,
            "speedup_1000_vs_movement_primitives": None,
            "movement_primitives": "not installed (pip install movement-primitives)",
        }
    import movement_primitives

    dt = T_DEMO / (N_STEPS - 1)
    mp = MPDMP(n_dims=3, execution_time=T_DEMO, dt=dt, n_weights_per_dim=NUM_BASIS)
    mp.imitate(t, demo)
    mp.configure(start_y=START, goal_y=GOAL)
    _, y = mp.open_loop()
    res = {"movement_primitives": getattr(movement_primitives, "__version__", "unknown")}
    res["movement_primitives_reproduction_rmse_mm"] = _rmse_mm(y[: len(demo)], demo)

    def one():
        mp.configure(goal_y=goals[0])
        mp.open_loop()

    res["movement_primitives_rollout_ms_1"], _ = _timeit(one, repeats)
    t0 = time.perf_counter()
    for g in goals[:loop_goals]:
        mp.configure(goal_y=g)
        mp.open_loop()
    res["movement_primitives_ms_1000"] = 1e3 * (time.perf_counter() - t0) / loop_goals * 1000
    res["movement_primitives_ms_1000_measured_on"] = loop_goals
    return res


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="fewer repeats, no GP fit")
    parser.add_argument("--json", type=Path, help="write the results to this file")
    args = parser.parse_args(argv)
    if args.json is not None and args.json.exists():
        raise FileExistsError(f"{args.json} exists; refusing to overwrite it")
    repeats = 10 if args.quick else 50
    loop_goals = 50 if args.quick else 1000

    t = np.linspace(0.0, T_DEMO, N_STEPS)
    demo = family(t, GOAL)
    goals = GOAL + np.random.default_rng(0).uniform(-0.3, 0.3, (1000, 3))

    results = {
        "protocol": {
            "demo": "min jerk (0.40,-0.20,0.10) -> (0.55,0.25,0.12) m in 1 s, 500 samples, "
            "+ 64 s^3 (1-s)^3 * (50, 0, 150) mm",
            "num_basis": NUM_BASIS, "goals": "g + U(+-0.3 m)^3, 1000, seed 0",
            "integrator": "rk4", "learning": "lstsq (lwr reported as *_lwr)",
            "goal_error_at": "t = tau (the given time)",
        },  # fmt: skip
        "machine": {
            "platform": platform.platform(), "processor": platform.processor(),
            "cpu_count": os.cpu_count(), "load_average": os.getloadavg(),
            "jax": jax.__version__, "numpy": np.__version__,
            "XLA_FLAGS": os.environ.get("XLA_FLAGS", ""), "quick": args.quick,
        },  # fmt: skip
    }
    results["variants"] = variant_accuracy(t, demo, goals, len(goals))
    results["generalization"] = generalization_accuracy(t, goals, not args.quick)
    results.update(timings(t, demo, goals, repeats, loop_goals))
    results.update(movement_primitives_timings(t, demo, goals, loop_goals, repeats))
    if results.get("movement_primitives_ms_1000") is not None:
        results["speedup_1000_vs_movement_primitives"] = (
            results["movement_primitives_ms_1000"] / results["rollout_ms_1000_batched"])
    text = json.dumps(results, indent=2)
    print(text)
    if args.json is not None:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(text + "\n")


if __name__ == "__main__":
    main()
