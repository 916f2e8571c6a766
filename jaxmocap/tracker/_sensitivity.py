"""A differentiable tracking loss: how accuracy depends on the tracker's continuous parameters.

The loss is the mean elbow error of the arm tracker over a sequence of observations (gradient maps
and blob measurements, computed once: they do not depend on the parameters) against ground truth.
Its gradient with respect to the paper's continuous parameters comes from automatic
differentiation through all annealing runs and frames of the ``lax.scan``.

The estimator and its bias. A particle filter is not differentiable as it stands: resampling
draws integer indices, and Algorithm 1 step 3 is a hard threshold. With a fixed key the loss is a
piecewise-smooth function of the parameters; the gradient computed here is the exact derivative of
that function at fixed indices (the pathwise, "reparameterised" estimator: sampling noise enters
as ``scale * sigma * eps`` with ``eps`` fixed by the key, particle positions carry gradients,
resampling indices do not). It is unbiased for the within-piece change of the loss but misses the
contribution of indices that switch when a parameter moves (the jumps between pieces), so it is a
biased estimator of the gradient of the *expected* loss. Three relaxations, all in
:class:`TrackerConfig` and all off by default (the paper's exact algorithm):

* ``fusion_softness > 0``: a logistic step for ``|p_h - f_d(s)| < t_d``, else the loss is flat in
  t_d almost everywhere;
* ``ik_gate="soft"``: the share of IK particles blends the boundary slot, else the loss is flat in
  the IK fraction;
* ``resampling="soft"`` (Karkus et al. 2018): indices drawn from ``a w + (1 - a)/P``, with the
  importance weights ``w / q`` carried on, so part of the resampling's dependence on the weights
  reaches the gradient (bias shrinks as ``a`` decreases, variance grows).

``benchmarks/ablation_grad.py`` measures the bias: it compares these gradients with central
finite differences of the loss averaged over keys.
"""

from __future__ import annotations

import dataclasses
from typing import NamedTuple

import equinox as eqx
import jax
import jax.numpy as jnp
from jaxtyping import Array, Float, PRNGKeyArray

import kinematics as kin

from ..cameras import StereoRig
from ._config import FilterParams, TrackerConfig
from ._tracker import FrameObservation, track_arms


class SensitivityParams(NamedTuple):
    """The continuous parameters a tracking loss is differentiated with respect to."""

    t_d: Float[Array, ""]
    """Algorithm 1's distance threshold (m; paper 0.03)."""
    s_g: Float[Array, ""]
    """Edge-cue weight (paper 10)."""
    s_d: Float[Array, ""]
    """Distance-cue weight (paper 10)."""
    angle_noise: Float[Array, ""]
    """Adaptive-noise gain: angle noise (rad) at edge error 1."""
    offset_noise: Float[Array, ""]
    """Shoulder-offset noise (m) at edge error 1 (0: the offsets never move, Section VI off)."""
    ik_fraction: Float[Array, ""]
    """Share of IK particles in run 1 (paper 0.6); needs ``ik_gate='soft'``."""
    radius_scale: Float[Array, ""]
    """Factor on the arm cone radii (shoulder, elbow, wrist) of the body model."""


PARAM_NAMES = SensitivityParams._fields


def sensitivity_params(config: TrackerConfig, dtype=jnp.float64) -> SensitivityParams:
    """The configuration's values (and radius scale 1) as a :class:`SensitivityParams`."""
    return SensitivityParams(*(jnp.asarray(getattr(config, f), dtype) for f in PARAM_NAMES[:-1]),
                             jnp.asarray(1.0, dtype))  # fmt: skip


def differentiable_config(config: TrackerConfig, *, fusion_softness: float = 0.005,
                          resampling: str = "systematic", soft_resampling_mix: float = 0.5) -> TrackerConfig:  # fmt: skip
    """``config`` with the relaxations a gradient study needs (see the module docstring)."""
    return dataclasses.replace(config, fusion_softness=fusion_softness, ik_gate="soft", resampling=resampling,
                               soft_resampling_mix=soft_resampling_mix)  # fmt: skip


def _scaled_dims(dims: kin.HumanBodyDimensions, scale: Array) -> kin.HumanBodyDimensions:
    radii = lambda d: (d.shoulder_radius, d.elbow_radius, d.wrist_radius)  # noqa: E731
    return eqx.tree_at(radii, dims, tuple(r * scale for r in radii(dims)))


def tracking_loss(theta: SensitivityParams, config: TrackerConfig, dims: kin.HumanBodyDimensions, rig: StereoRig,
                  observations: FrameObservation, true_elbows: Float[Array, "T 2 3"], *,
                  key: PRNGKeyArray, skip: int = 0) -> Float[Array, ""]:  # fmt: skip
    """Mean elbow error (m) of both arms over frames ``skip:`` of a sequence.

    Args:
        theta: the parameters to differentiate with respect to.
        config: static configuration (use :func:`differentiable_config` for useful gradients).
        dims: body model; its cone radii are scaled by ``theta.radius_scale``.
        rig: the stereo rig of the observations.
        observations: per-frame gradient maps and blob measurements (leading T axis).
        true_elbows: ground-truth elbows (left, right) in the rig's frame.
        key: PRNG key; the same key gives the same loss (common random numbers across theta).
        skip: frames left out of the mean (e.g. the automatic initialisation).
    """
    t = observations.head.shape[0]
    if true_elbows.shape != (t, 2, 3):
        raise ValueError(f"true_elbows must be ({t}, 2, 3) for {t} frames, got {true_elbows.shape}")
    if not 0 <= skip < t:
        raise ValueError(f"skip must be in [0, {t}), got {skip}")
    params = FilterParams(theta.t_d, theta.s_g, theta.s_d, theta.angle_noise, theta.offset_noise, theta.ik_fraction)
    _, info = track_arms(config, _scaled_dims(dims, theta.radius_scale), rig, observations, key=key,
                         params=params)  # fmt: skip
    err = kin.safe_norm(info.elbow - true_elbows, axis=-1)
    return jnp.mean(err[skip:])


def expected_loss_fd(loss_fn, theta: SensitivityParams, keys: PRNGKeyArray, rel_step: float = 0.05):
    """Central finite differences of the key-averaged loss, one parameter at a time.

    ``loss_fn(theta, key)``; the step is ``rel_step`` times each parameter's value (large enough
    to average over the loss's jumps, the part the pathwise gradient misses).
    """
    mean_loss = jax.jit(lambda th: jnp.mean(jax.vmap(lambda k: loss_fn(th, k))(keys)))
    out = {}
    for i, name in enumerate(PARAM_NAMES):
        h = rel_step * jnp.abs(theta[i]) + 1e-12
        up = theta._replace(**{name: theta[i] + h})
        down = theta._replace(**{name: theta[i] - h})
        out[name] = float((mean_loss(up) - mean_loss(down)) / (2 * h))
    return out
