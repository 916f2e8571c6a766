"""retarget: the Master Motor Map (MMM) interface of jaxmocap (paper B, Do et al. 2008).

The MMM is the one representation between capture systems and robots: the joint angles and root
pose of the MMM reference human model over time, optionally with designated TCP (hand) target
positions. This package holds

* the MMM motion file format: :func:`read_mmm` / :func:`write_mmm` for the v2.0 (``<Sensors>``)
  and legacy (``<MotionFrames>``) XML forms, as :class:`MMMMotion` (SI units: m, rad, s), with
  :func:`resample` and :func:`select_joints`;
* converters into the MMM from each capture system (this project's tracker, BVH, marker data);
* the MMM -> robot optimisation (paper B Sec. V: similarity measure, candidate initial estimates,
  bounded Levenberg-Marquardt) with its baselines, interpolation to the robot's control rate and
  streaming.

Conventions: root rotation is roll-pitch-yaw, R = Rz(yaw) Ry(pitch) Rx(roll)
(:data:`ROOT_ROTATION_CONVENTION`, :func:`root_rotation_matrix`); the MMM model frame is +x the
subject's right, +y forward, +z up (DESIGN.md). ``retarget`` imports only ``kinematics``.
"""

from ._mmm_motion import MM_PER_M as MM_PER_M
from ._mmm_motion import MMM_FORMATS as MMM_FORMATS
from ._mmm_motion import ROOT_ROTATION_CONVENTION as ROOT_ROTATION_CONVENTION
from ._mmm_motion import TCP_TARGET_SENSOR_TYPE as TCP_TARGET_SENSOR_TYPE
from ._mmm_motion import MMMModel as MMMModel
from ._mmm_motion import MMMMotion as MMMMotion
from ._mmm_motion import list_mmm_motions as list_mmm_motions
from ._mmm_motion import mmm_xml as mmm_xml
from ._mmm_motion import read_mmm as read_mmm
from ._mmm_motion import resample as resample
from ._mmm_motion import root_rotation_matrix as root_rotation_matrix
from ._mmm_motion import root_rotation_rpy as root_rotation_rpy
from ._mmm_motion import root_transforms as root_transforms
from ._mmm_motion import select_joints as select_joints
from ._mmm_motion import validate_mmm_motion as validate_mmm_motion
from ._mmm_motion import write_mmm as write_mmm
