"""The arm tracker of Azad et al. (2008): one annealed particle filter per arm with prioritized
fusion (Algorithm 1), adaptive noise, adaptive shoulder position and IK sampling (Algorithm 2)."""

from .._resampling import systematic_resample as systematic_resample
from ._config import FilterParams as FilterParams, TrackerConfig as TrackerConfig, filter_params as filter_params
from ._filter import (
    ArmInfo as ArmInfo,
    ArmObservation as ArmObservation,
    ArmParams as ArmParams,
    ArmState as ArmState,
    arm_params as arm_params,
    arm_step as arm_step,
    init_arm_state as init_arm_state,
    particle_errors as particle_errors,
)
from ._likelihood import (
    bilinear_lookup as bilinear_lookup,
    edge_error as edge_error,
    fuse as fuse,
    fuse_prioritized as fuse_prioritized,
    fuse_product as fuse_product,
)
from ._postprocess import smooth_arm_trajectory as smooth_arm_trajectory, unreliable_frames as unreliable_frames
from ._sensitivity import (
    PARAM_NAMES as PARAM_NAMES,
    SensitivityParams as SensitivityParams,
    differentiable_config as differentiable_config,
    expected_loss_fd as expected_loss_fd,
    sensitivity_params as sensitivity_params,
    tracking_loss as tracking_loss,
)
from ._tracker import (
    FrameObservation as FrameObservation,
    TrackerState as TrackerState,
    init_tracker as init_tracker,
    track_arms as track_arms,
    tracker_step as tracker_step,
)
