"""Dynamic movement primitives: learned from one demonstration, scaled, generalised from examples.

Notation: ``T`` samples, ``D`` degrees of freedom, ``N`` basis functions, ``E`` library examples,
``Q`` query (task parameter) dimensions. ``y`` position, ``z = tau dy/dt`` scaled velocity,
``x`` phase, ``g`` goal, ``y0`` start, ``tau`` duration (s). Quaternions are (w, x, y, z).
Everything is written for one movement; ``jax.vmap`` over goals, starts, durations or queries at
the call site. ``rollout`` is a ``lax.scan``, jittable and differentiable with respect to the
weights, start, goal and ``tau``.

Goal scaling variants (``DMP.variant``): ``"original"`` (Ijspeert et al. 2013), ``"hoffmann"``
(Hoffmann et al. 2009 / Pastor et al. 2009) and ``"scaled"`` (the default): the forcing term is
multiplied by ``M = I + (u' - u) u^T / |u|^2`` with ``u`` the demonstrated and ``u'`` the new
displacement ``g - y0``. See ``dmp._dmp`` for the equations and the trade-off.
"""

from ._cartesian import (
    CartesianDMP as CartesianDMP,
    CartesianTrajectory as CartesianTrajectory,
    angular_kinematics as angular_kinematics,
    continuous_quaternions as continuous_quaternions,
    learn_cartesian_dmp as learn_cartesian_dmp,
    rollout_cartesian as rollout_cartesian,
    rollout_orientation as rollout_orientation,
)
from ._coupling import JointLimits as JointLimits, ObstacleAvoidance as ObstacleAvoidance
from ._derivatives import local_polynomial_derivatives as local_polynomial_derivatives
from ._dmp import (
    DEFAULT_ALPHA_X as DEFAULT_ALPHA_X,
    DMP as DMP,
    INTEGRATORS as INTEGRATORS,
    METHODS as METHODS,
    VARIANTS as VARIANTS,
    GoalScaling as GoalScaling,
    Trajectory as Trajectory,
    basis_centers_and_widths as basis_centers_and_widths,
    fit_weights as fit_weights,
    forcing_targets as forcing_targets,
    forcing_term as forcing_term,
    goal_scaling as goal_scaling,
    goal_scaling_matrix as goal_scaling_matrix,
    learn_dmp as learn_dmp,
    normalized_basis as normalized_basis,
    phase as phase,
    rollout as rollout,
)
from ._generalize import (
    MEANS as MEANS,
    GPRHyperparameters as GPRHyperparameters,
    MovementLibrary as MovementLibrary,
    default_bandwidth as default_bandwidth,
    default_gpr_hyperparameters as default_gpr_hyperparameters,
    fit_gpr_hyperparameters as fit_gpr_hyperparameters,
    generalize_gpr as generalize_gpr,
    generalize_lwr as generalize_lwr,
    gpr_log_marginal_likelihood as gpr_log_marginal_likelihood,
    learn_library as learn_library,
    library_outputs as library_outputs,
)
