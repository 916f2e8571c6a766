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

from ._cartesian import CartesianDMP as CartesianDMP
from ._cartesian import CartesianTrajectory as CartesianTrajectory
from ._cartesian import angular_kinematics as angular_kinematics
from ._cartesian import continuous_quaternions as continuous_quaternions
from ._cartesian import learn_cartesian_dmp as learn_cartesian_dmp
from ._cartesian import rollout_cartesian as rollout_cartesian
from ._cartesian import rollout_orientation as rollout_orientation
from ._coupling import JointLimits as JointLimits
from ._coupling import ObstacleAvoidance as ObstacleAvoidance
from ._derivatives import local_polynomial_derivatives as local_polynomial_derivatives
from ._dmp import DEFAULT_ALPHA_X as DEFAULT_ALPHA_X
from ._dmp import DMP as DMP
from ._dmp import INTEGRATORS as INTEGRATORS
from ._dmp import METHODS as METHODS
from ._dmp import VARIANTS as VARIANTS
from ._dmp import GoalScaling as GoalScaling
from ._dmp import Trajectory as Trajectory
from ._dmp import basis_centers_and_widths as basis_centers_and_widths
from ._dmp import fit_weights as fit_weights
from ._dmp import forcing_targets as forcing_targets
from ._dmp import forcing_term as forcing_term
from ._dmp import goal_scaling as goal_scaling
from ._dmp import goal_scaling_matrix as goal_scaling_matrix
from ._dmp import learn_dmp as learn_dmp
from ._dmp import normalized_basis as normalized_basis
from ._dmp import phase as phase
from ._dmp import rollout as rollout
from ._generalize import MEANS as MEANS
from ._generalize import GPRHyperparameters as GPRHyperparameters
from ._generalize import MovementLibrary as MovementLibrary
from ._generalize import default_bandwidth as default_bandwidth
from ._generalize import default_gpr_hyperparameters as default_gpr_hyperparameters
from ._generalize import fit_gpr_hyperparameters as fit_gpr_hyperparameters
from ._generalize import generalize_gpr as generalize_gpr
from ._generalize import generalize_lwr as generalize_lwr
from ._generalize import gpr_log_marginal_likelihood as gpr_log_marginal_likelihood
from ._generalize import learn_library as learn_library
from ._generalize import library_outputs as library_outputs
