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

from ._baselines import jacobian_transpose_arm as jacobian_transpose_arm
from ._baselines import jacobian_transpose_ik as jacobian_transpose_ik
from ._baselines import one_to_one_arm as one_to_one_arm
from ._chain import SerialChain as SerialChain
from ._chain import chain_tcp as chain_tcp
from ._chain import chain_tcp_jacobian as chain_tcp_jacobian
from ._chain import grid_tcps as grid_tcps
from ._converters import TCP_TARGET_NAMES as TCP_TARGET_NAMES
from ._converters import TRACKER_TO_MMM_AXES as TRACKER_TO_MMM_AXES
from ._converters import MarkerFit as MarkerFit
from ._converters import bvh_to_mmm as bvh_to_mmm
from ._converters import list_mmm_maps as list_mmm_maps
from ._converters import load_mmm_map as load_mmm_map
from ._converters import markers_to_mmm as markers_to_mmm
from ._converters import tcp_targets_from_points as tcp_targets_from_points
from ._converters import tracker_to_mmm as tracker_to_mmm
from ._decompose import group_angles as group_angles
from ._decompose import group_rotation as group_rotation
from ._joint_map import ArmChain as ArmChain
from ._joint_map import JointMap as JointMap
from ._joint_map import RobotModel as RobotModel
from ._joint_map import joint_map_from_dict as joint_map_from_dict
from ._joint_map import list_joint_maps as list_joint_maps
from ._joint_map import load_joint_map as load_joint_map
from ._joint_map import map_configuration as map_configuration
from ._joint_map import measured_joints as measured_joints
from ._joint_map import robot_model as robot_model
from ._retarget import METHODS as METHODS
from ._retarget import OnlineOutput as OnlineOutput
from ._retarget import OnlineRetargeter as OnlineRetargeter
from ._retarget import RetargetProblem as RetargetProblem
from ._retarget import RetargetResult as RetargetResult
from ._retarget import arm_kinematics as arm_kinematics
from ._retarget import mmm_configurations as mmm_configurations
from ._retarget import retarget as retarget
from ._retarget import retarget_online as retarget_online
from ._retarget import retarget_problem as retarget_problem
from ._similarity import objective as objective
from ._similarity import residuals as residuals
from ._similarity import similarity as similarity
from ._solve import ArmFrame as ArmFrame
from ._solve import ArmKinematics as ArmKinematics
from ._solve import ArmSolution as ArmSolution
from ._solve import BoundedLevenbergMarquardt as BoundedLevenbergMarquardt
from ._solve import SolverConfig as SolverConfig
from ._solve import bounded_least_squares as bounded_least_squares
from ._solve import candidate_digits as candidate_digits
from ._solve import candidate_scores as candidate_scores
from ._solve import initial_estimate as initial_estimate
from ._solve import solve_arm as solve_arm
from ._interpolate import Trajectory as Trajectory
from ._interpolate import hermite_resample as hermite_resample
from ._interpolate import interpolate_trajectory as interpolate_trajectory
from ._interpolate import velocity_limit as velocity_limit
from ._stream import Packet as Packet
from ._stream import StreamStats as StreamStats
from ._stream import UdpReceiver as UdpReceiver
from ._stream import UdpSender as UdpSender
from ._stream import decode_packet as decode_packet
from ._stream import encode_packet as encode_packet
from ._stream import relay as relay
