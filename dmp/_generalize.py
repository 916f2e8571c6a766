r"""Generalisation of DMPs from a library of example movements (Ude, Gams, Asfour, Morimoto 2010).

Each example ``j`` is a demonstration with a known task parameter (query) ``q_j`` (e.g. the goal
position of a reach). Its DMP parameters ``theta_j = (w_j, y0_j, g_j, tau_j)`` are learned
separately; for a new query ``q`` the parameters are regressed from the examples, then rolled out
as a DMP whose reference start/goal are the predicted ones (so no goal scaling is applied on top):

* locally weighted regression: a local affine model around ``q``,
  ``theta(q') ~ b_0 + B (q' - q)``, fitted by weighted least squares with Gaussian kernel
  weights ``a_j = exp(-1/2 |(q_j - q) / h|^2)``; the prediction is ``b_0``;
* Gaussian process regression with a squared-exponential kernel and an explicit mean
  (``"linear"``: basis ``[1, q]``, ``"constant"``: ``[1]``, or ``"zero"``), the predictive mean
  of Rasmussen & Williams (2006), Sec. 2.7 (vague prior on the mean coefficients); the
  hyperparameters can be fitted by maximising the marginal likelihood (same section).

References:
    A. Ude, A. Gams, T. Asfour, J. Morimoto, "Task-specific generalization of discrete and
    periodic dynamic movement primitives", IEEE Trans. Robotics 26(5), 2010.
    C. E. Rasmussen, C. K. I. Williams, "Gaussian Processes for Machine Learning", MIT Press 2006.
"""

from __future__ import annotations

from collections.abc import Sequence

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import optimistix as optx
from jaxtyping import Array, ArrayLike, Float

from ._checks import as_float_array, check_demonstration, check_vector, float_leaf
from ._dmp import DEFAULT_ALPHA_X, DMP, learn_dmp


MEANS = ("linear", "constant", "zero")


class MovementLibrary(eqx.Module):
    """Learned DMP parameters of ``E`` examples together with their queries."""

    queries: Float[Array, "E Q"] = eqx.field(converter=float_leaf)
    """Task parameters of the examples."""
    weights: Float[Array, "E N D"] = eqx.field(converter=float_leaf)
    """Forcing-term weights of each example."""
    starts: Float[Array, "E D"] = eqx.field(converter=float_leaf)
    """Start of each example."""
    goals: Float[Array, "E D"] = eqx.field(converter=float_leaf)
    """Goal of each example."""
    taus: Float[Array, " E"] = eqx.field(converter=float_leaf)
    """Duration of each example (s)."""
    variant: str = eqx.field(static=True, default="scaled")
    """Goal scaling variant of the generalised DMPs."""
    alpha_z: float = eqx.field(static=True, default=25.0)
    """Transformation-system gain."""
    beta_z: float = eqx.field(static=True, default=6.25)
    """Spring gain."""
    alpha_x: float = eqx.field(static=True, default=DEFAULT_ALPHA_X)
    """Canonical-system gain."""
    overlap: float = eqx.field(static=True, default=0.05)
    """Basis overlap."""
    eps: float = eqx.field(static=True, default=1e-3)
    """Goal-scaling floor."""

    def __check_init__(self):
        e = jnp.shape(self.queries)[0]
        if jnp.ndim(self.queries) != 2:
            raise ValueError(f"queries must be (E, Q), got shape {jnp.shape(self.queries)}")
        for name in ("weights", "starts", "goals", "taus"):
            if jnp.shape(getattr(self, name))[0] != e:
                raise ValueError(
                    f"{name} has {jnp.shape(getattr(self, name))[0]} rows, queries {e}"
                )

    @property
    def num_examples(self) -> int:
        """Number of examples ``E``."""
        return self.queries.shape[0]


def learn_library(
    queries: Float[ArrayLike, "E Q"],
    times: Float[ArrayLike, "E T"] | Sequence[Float[ArrayLike, " T"]],
    trajectories: Float[ArrayLike, "E T D"] | Sequence[Float[ArrayLike, "T D"]],
    **learn_kwargs,
) -> MovementLibrary:
    """Learn one DMP per example and collect their parameters.

    Args:
        queries: task parameter of each example, ``(E, Q)`` (a 1-D array is taken as ``Q = 1``).
        times: time stamps per example; one ``(E, T)`` array (learned under ``vmap``) or a
            sequence of arrays of any lengths.
        trajectories: samples per example, ``(E, T, D)`` or a sequence of ``(T_j, D)`` arrays.
        **learn_kwargs: options of :func:`learn_dmp` (``num_basis``, ``method``, ``variant``, ...).

    Returns:
        The :class:`MovementLibrary`.
    """
    queries = as_float_array(queries, "queries")
    if queries.ndim == 1:
        queries = queries[:, None]
    if queries.ndim != 2:
        raise ValueError(f"queries must be (E, Q), got shape {tuple(queries.shape)}")
    e = queries.shape[0]
    if len(times) != e or len(trajectories) != e:
        raise ValueError(
            f"{e} queries but {len(times)} time arrays and {len(trajectories)} trajectories"
        )
    if e < 2:
        raise ValueError(f"a library needs at least 2 examples, got {e}")
    stacked = not isinstance(times, (list, tuple)) and not isinstance(trajectories, (list, tuple))
    if stacked:
        times_a = as_float_array(times, "times")
        traj_a = as_float_array(trajectories, "trajectories")
        if times_a.ndim != 2 or traj_a.ndim != 3:
            raise ValueError(
                f"stacked times must be (E, T) and trajectories (E, T, D), got "
                f"{tuple(times_a.shape)} and {tuple(traj_a.shape)}"
            )
        min_samples = max(
            learn_kwargs.get("num_basis", 50), 2 * learn_kwargs.get("half_window", 2) + 1
        )
        for j in range(e):  # value checks with clear messages before the vmapped learning
            check_demonstration(times_a[j], traj_a[j], min_samples=min_samples, name=f"example {j}")
        dmps = jax.vmap(lambda t, y: learn_dmp(t, y, **learn_kwargs))(times_a, traj_a)
        ws, y0s, gs, taus, proto = dmps.weights, dmps.start, dmps.goal, dmps.tau, dmps
    else:
        learned = []
        for j in range(e):
            try:
                learned.append(learn_dmp(times[j], trajectories[j], **learn_kwargs))
            except ValueError as err:
                raise ValueError(f"example {j}: {err}") from err
        shapes = {d.weights.shape for d in learned}
        if len(shapes) != 1:
            raise ValueError(f"all examples must have the same (num_basis, D), got {shapes}")
        ws = jnp.stack([d.weights for d in learned])
        y0s = jnp.stack([d.start for d in learned])
        gs = jnp.stack([d.goal for d in learned])
        taus = jnp.stack([d.tau for d in learned])
        proto = learned[0]
    return MovementLibrary(
        queries=queries.astype(ws.dtype), weights=ws, starts=y0s, goals=gs, taus=taus,
        variant=proto.variant, alpha_z=proto.alpha_z, beta_z=proto.beta_z,
        alpha_x=proto.alpha_x, overlap=proto.overlap, eps=proto.eps,
    )  # fmt: skip


def _outputs(lib: MovementLibrary) -> Float[Array, "E P"]:
    e = lib.num_examples
    return jnp.concatenate(
        [lib.weights.reshape(e, -1), lib.starts, lib.goals, lib.taus[:, None]], axis=1
    )


def _dmp_from_output(lib: MovementLibrary, out: Float[Array, " P"]) -> DMP:
    n, d = lib.weights.shape[1:]
    w = out[: n * d].reshape(n, d)
    y0 = out[n * d : n * d + d]
    g = out[n * d + d : n * d + 2 * d]
    tau = out[-1]
    return DMP(
        weights=w, start=y0, goal=g, tau=tau, variant=lib.variant, alpha_z=lib.alpha_z,
        beta_z=lib.beta_z, alpha_x=lib.alpha_x, overlap=lib.overlap, eps=lib.eps,
    )  # fmt: skip


def _check_query(lib: MovementLibrary, query) -> Array:
    q = as_float_array(query, "query")
    if q.ndim == 0:
        q = q[None]
    return check_vector(q, lib.queries.shape[1], "query").astype(lib.queries.dtype)


def default_bandwidth(lib: MovementLibrary) -> Float[Array, " Q"]:
    """Per query dimension: the standard deviation of the example queries (1 where it is 0)."""
    s = jnp.std(lib.queries, axis=0)
    return jnp.where(s > 0, s, 1.0)


def generalize_lwr(
    lib: MovementLibrary,
    query: Float[ArrayLike, " Q"],
    *,
    bandwidth: Float[ArrayLike, " Q"] | None = None,
    ridge: float = 1e-12,
) -> DMP:
    """DMP parameters for ``query`` by locally weighted (affine) regression over the examples.

    Args:
        lib: the example library.
        query: task parameter of the new movement.
        bandwidth: kernel width ``h`` per query dimension (default :func:`default_bandwidth`).
        ridge: Tikhonov term on the slopes, relative to the weighted query spread.

    Returns:
        The generalised :class:`DMP` (its start/goal/tau are the predicted ones).
    """
    q = _check_query(lib, query)
    h = default_bandwidth(lib) if bandwidth is None else jnp.asarray(bandwidth, q.dtype)
    return _generalize_lwr_jit(lib, q, h, ridge)


@eqx.filter_jit
def _generalize_lwr_jit(lib, q, h, ridge):
    dq = lib.queries - q[None, :]
    a = jnp.exp(-0.5 * jnp.sum((dq / h) ** 2, axis=1))
    a = a / jnp.max(a)
    x = jnp.concatenate([jnp.ones_like(a)[:, None], dq / h], axis=1)  # (E, Q + 1)
    xtw = x.T * a[None, :]
    gram = xtw @ x
    reg = ridge * jnp.trace(gram) * jnp.diag(jnp.concatenate([jnp.zeros(1), jnp.ones(q.shape[0])]))
    beta = jnp.linalg.solve(gram + reg.astype(gram.dtype), xtw @ _outputs(lib))
    return _dmp_from_output(lib, beta[0])


class GPRHyperparameters(eqx.Module):
    """Squared-exponential kernel ``s^2 exp(-1/2 |(a - b) / l|^2)`` plus noise ``n^2 I``."""

    length_scales: Float[Array, " Q"] = eqx.field(converter=float_leaf)
    """Length scale ``l`` per query dimension."""
    signal_std: Float[Array, ""] = eqx.field(converter=float_leaf)
    """Signal standard deviation ``s``."""
    noise_std: Float[Array, ""] = eqx.field(converter=float_leaf)
    """Noise standard deviation ``n`` (relative to ``s`` it sets how closely examples are fit)."""


def default_gpr_hyperparameters(lib: MovementLibrary) -> GPRHyperparameters:
    """Length scales = query standard deviations, ``s = 1``, ``n = 1e-4``."""
    dtype = lib.queries.dtype
    return GPRHyperparameters(
        default_bandwidth(lib), jnp.asarray(1.0, dtype), jnp.asarray(1e-4, dtype)
    )


def _kernel(hp: GPRHyperparameters, a: Array, b: Array) -> Array:
    d = (a[:, None, :] - b[None, :, :]) / hp.length_scales
    return hp.signal_std**2 * jnp.exp(-0.5 * jnp.sum(d * d, axis=-1))


def _mean_basis(mean: str, q: Array) -> Array:
    """Rows of ``H^T``: the explicit mean functions at queries ``q`` (E, m)."""
    if mean not in MEANS:
        raise ValueError(f"mean must be one of {MEANS}, got {mean!r}")
    ones = jnp.ones((q.shape[0], 1), q.dtype)
    if mean == "linear":
        return jnp.concatenate([ones, q], axis=1)
    if mean == "constant":
        return ones
    return jnp.zeros((q.shape[0], 0), q.dtype)


def _gp_solve(hp: GPRHyperparameters, mean: str, q: Array, y: Array):
    """Cholesky factor of K, log det of H K^-1 H^T, GLS mean coefficients, K^-1 (y - H^T b).

    The generalised least squares is solved in whitened form, ``L^-1 H^T b ~ L^-1 y`` by QR,
    which stays accurate when K is nearly singular (tiny noise).
    """
    e = q.shape[0]
    k = _kernel(hp, q, q) + hp.noise_std**2 * jnp.eye(e, dtype=q.dtype)
    chol = jnp.linalg.cholesky(k)
    ht = _mean_basis(mean, q)  # (E, m)
    if ht.shape[1] > 0:
        hw = jax.scipy.linalg.solve_triangular(chol, ht, lower=True)
        yw = jax.scipy.linalg.solve_triangular(chol, y, lower=True)
        qm, r = jnp.linalg.qr(hw)
        coef = jax.scipy.linalg.solve_triangular(r, qm.T @ yw, lower=False)  # (m, P)
        logdet_a = 2.0 * jnp.sum(jnp.log(jnp.abs(jnp.diag(r))))
        resid = y - ht @ coef
    else:
        coef = jnp.zeros((0, y.shape[1]), q.dtype)
        logdet_a = jnp.zeros((), q.dtype)
        resid = y
    alpha = jax.scipy.linalg.cho_solve((chol, True), resid)
    return chol, logdet_a, ht.shape[1], coef, alpha, resid


def generalize_gpr(
    lib: MovementLibrary,
    query: Float[ArrayLike, " Q"],
    *,
    hyperparameters: GPRHyperparameters | None = None,
    mean: str = "linear",
) -> DMP:
    """DMP parameters for ``query`` as the GP predictive mean (R&W Sec. 2.7).

    ``theta(q*) = h(q*)^T b + k(q*)^T K^-1 (Y - H^T b)`` with ``b = (H K^-1 H^T)^-1 H K^-1 Y``.

    Args:
        lib: the example library.
        query: task parameter of the new movement.
        hyperparameters: kernel parameters (default :func:`default_gpr_hyperparameters`).
        mean: explicit mean: ``"linear"``, ``"constant"`` or ``"zero"``.

    Returns:
        The generalised :class:`DMP`.
    """
    q = _check_query(lib, query)
    if mean not in MEANS:
        raise ValueError(f"mean must be one of {MEANS}, got {mean!r}")
    hp = default_gpr_hyperparameters(lib) if hyperparameters is None else hyperparameters
    return _generalize_gpr_jit(lib, q, hp, mean)


@eqx.filter_jit
def _generalize_gpr_jit(lib, q, hp, mean):
    _, _, _, coef, alpha, _ = _gp_solve(hp, mean, lib.queries, _outputs(lib))
    kstar = _kernel(hp, q[None, :], lib.queries)[0]  # (E,)
    out = _mean_basis(mean, q[None, :])[0] @ coef + kstar @ alpha
    return _dmp_from_output(lib, out)


def _standardized_outputs(lib: MovementLibrary, mean: str) -> Array:
    """Outputs with an ordinary least-squares mean removed and unit variance per column."""
    y = _outputs(lib)
    ht = _mean_basis(mean, lib.queries)
    if ht.shape[1] > 0:
        qm, r = jnp.linalg.qr(ht)
        y = y - ht @ jax.scipy.linalg.solve_triangular(r, qm.T @ y, lower=False)
    s = jnp.std(y, axis=0)
    keep = s > 1e-12 * (1.0 + jnp.max(jnp.abs(_outputs(lib)), axis=0))
    return jnp.where(keep, y / jnp.where(keep, s, 1.0), 0.0)


@eqx.filter_jit
def gpr_log_marginal_likelihood(
    hp: GPRHyperparameters, lib: MovementLibrary, *, mean: str = "linear"
) -> Float[Array, ""]:
    """Log marginal likelihood (R&W Sec. 2.7), summed over the standardised output columns.

    Constant columns (e.g. a start shared by all examples) contribute nothing.
    """
    y = _standardized_outputs(lib, mean)
    chol, logdet_a, m, _, alpha, resid = _gp_solve(hp, mean, lib.queries, y)
    e, p = y.shape
    logdet_k = 2.0 * jnp.sum(jnp.log(jnp.diag(chol)))
    quad = jnp.sum(resid * alpha)
    return -0.5 * quad - 0.5 * p * (logdet_k + logdet_a) - 0.5 * p * (e - m) * jnp.log(2 * jnp.pi)


def fit_gpr_hyperparameters(
    lib: MovementLibrary,
    *,
    mean: str = "linear",
    init: GPRHyperparameters | None = None,
    min_noise_std: float = 1e-6,
    max_steps: int = 200,
) -> GPRHyperparameters:
    """Maximise :func:`gpr_log_marginal_likelihood` over log length scales, signal and noise.

    Uses ``optimistix.BFGS``; the noise is kept above ``min_noise_std`` (in standardised
    output units) by the parameterisation ``n = min_noise_std + exp(v)``.

    Returns:
        The fitted :class:`GPRHyperparameters`.
    """
    hp0 = default_gpr_hyperparameters(lib) if init is None else init
    v0 = (
        jnp.log(hp0.length_scales),
        jnp.log(hp0.signal_std),
        jnp.log(jnp.maximum(hp0.noise_std - min_noise_std, 1e-3 * min_noise_std + 1e-12)),
    )

    def unpack(v):
        return GPRHyperparameters(jnp.exp(v[0]), jnp.exp(v[1]), min_noise_std + jnp.exp(v[2]))

    def loss(v, _):
        return -gpr_log_marginal_likelihood(unpack(v), lib, mean=mean)

    sol = optx.minimise(
        loss, optx.BFGS(rtol=1e-6, atol=1e-6), v0, max_steps=max_steps, throw=False
    )
    hp = unpack(sol.value)
    better = loss(sol.value, None) <= loss(v0, None)
    return jax.tree_util.tree_map(lambda a, b: jnp.where(better, a, b), hp, unpack(v0))


def library_outputs(lib: MovementLibrary) -> np.ndarray:
    """The regression targets ``[w (N*D), y0 (D), g (D), tau]`` of each example, ``(E, P)``."""
    return np.asarray(_outputs(lib))
