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

Entry points for other packages (stable API):

* ``to_robot(motion, robot="armar3b", joint_map=None, *, method="optimized",
  config=OPERATING_CONFIG, online=False) -> RetargetResult``: a whole MMM motion (an
  :class:`MMMMotion` or an MMM XML path) onto ARMAR-IIIb, a URDF robot (``robot=<urdf path>``,
  ``joint_map=`` a shipped name such as ``"g1"``, a JSON path or a dict) or a compiled
  :class:`RobotModel`. Returns the robot trajectory ``q`` [T, J] (``joint_names``,
  ``timestamps``) with per-frame, per-arm ``tcp_error`` (m), ``joint_error`` (rad) and
  ``reachable`` (unreachable targets are reported, not raised). ``jaxmocap retarget`` calls it.
* ``arm_ik(robot, arm, target, posture=None, *, posture_weight=1e-3, tcp_weight=1.0,
  q_robot=None, start=None, multi_start=True, config=IK_CONFIG) -> ArmIKResult``: single-arm
  inverse kinematics to a Cartesian TCP point ``target`` (m, robot root frame) with a posture (joint reference)
  term, within the joint limits (paper B's Eq. 7 residuals and bounded Levenberg-Marquardt).
  ``robot = robot_model("armar3b")``, ``arm`` = ``"left"``/``"right"``; ``posture`` is the
  arm's joint reference in ``robot.arm(arm).joint_names`` order (default: those joints of
  ``q_robot``, itself default ``robot.reference``). Returns arm ``q``, the whole ``q_robot``,
  ``tcp``, ``tcp_error``, ``reachable`` and ``num_steps``; jit- and vmap-able over targets.
  ``posture_weight=0`` is pure position IK (a reachable target is met to ~1e-7 m).

Conventions: root rotation is roll-pitch-yaw, R = Rz(yaw) Ry(pitch) Rx(roll)
(:data:`ROOT_ROTATION_CONVENTION`, :func:`root_rotation_matrix`); the MMM model frame is +x the
subject's right, +y forward, +z up (DESIGN.md). ``retarget`` imports only ``kinematics``.
"""

from ._api import (
    IK_CONFIG as IK_CONFIG,
    OPERATING_CONFIG as OPERATING_CONFIG,
    ArmIKResult as ArmIKResult,
    arm_ik as arm_ik,
    to_robot as to_robot,
)
from ._baselines import (
    jacobian_transpose_arm as jacobian_transpose_arm,
    jacobian_transpose_ik as jacobian_transpose_ik,
    one_to_one_arm as one_to_one_arm,
)
from ._chain import (
    SerialChain as SerialChain,
    chain_tcp as chain_tcp,
    chain_tcp_jacobian as chain_tcp_jacobian,
    grid_tcps as grid_tcps,
)
from ._converters import (
    TCP_TARGET_NAMES as TCP_TARGET_NAMES,
    TRACKER_TO_MMM_AXES as TRACKER_TO_MMM_AXES,
    MarkerFit as MarkerFit,
    bvh_to_mmm as bvh_to_mmm,
    list_mmm_maps as list_mmm_maps,
    load_mmm_map as load_mmm_map,
    markers_to_mmm as markers_to_mmm,
    tcp_targets_from_points as tcp_targets_from_points,
    tracker_to_mmm as tracker_to_mmm,
)
from ._decompose import group_angles as group_angles, group_rotation as group_rotation
from ._interpolate import (
    Trajectory as Trajectory,
    hermite_resample as hermite_resample,
    interpolate_trajectory as interpolate_trajectory,
    velocity_limit as velocity_limit,
)
from ._joint_map import (
    ArmChain as ArmChain,
    JointMap as JointMap,
    RobotModel as RobotModel,
    joint_map_from_dict as joint_map_from_dict,
    list_joint_maps as list_joint_maps,
    load_joint_map as load_joint_map,
    map_configuration as map_configuration,
    measured_joints as measured_joints,
    robot_model as robot_model,
)
from ._mmm_motion import (
    MM_PER_M as MM_PER_M,
    MMM_FORMATS as MMM_FORMATS,
    ROOT_ROTATION_CONVENTION as ROOT_ROTATION_CONVENTION,
    TCP_TARGET_SENSOR_TYPE as TCP_TARGET_SENSOR_TYPE,
    MMMModel as MMMModel,
    MMMMotion as MMMMotion,
    list_mmm_motions as list_mmm_motions,
    mmm_xml as mmm_xml,
    read_mmm as read_mmm,
    resample as resample,
    root_rotation_matrix as root_rotation_matrix,
    root_rotation_rpy as root_rotation_rpy,
    root_transforms as root_transforms,
    select_joints as select_joints,
    validate_mmm_motion as validate_mmm_motion,
    write_mmm as write_mmm,
)
from ._retarget import (
    METHODS as METHODS,
    OnlineOutput as OnlineOutput,
    OnlineRetargeter as OnlineRetargeter,
    RetargetProblem as RetargetProblem,
    RetargetResult as RetargetResult,
    arm_kinematics as arm_kinematics,
    mmm_configurations as mmm_configurations,
    retarget as retarget,
    retarget_online as retarget_online,
    retarget_problem as retarget_problem,
)
from ._similarity import objective as objective, residuals as residuals, similarity as similarity
from ._solve import (
    ArmFrame as ArmFrame,
    ArmKinematics as ArmKinematics,
    ArmSolution as ArmSolution,
    BoundedLevenbergMarquardt as BoundedLevenbergMarquardt,
    SolverConfig as SolverConfig,
    bounded_least_squares as bounded_least_squares,
    candidate_digits as candidate_digits,
    candidate_scores as candidate_scores,
    initial_estimate as initial_estimate,
    solve_arm as solve_arm,
)
from ._stream import (
    Packet as Packet,
    StreamStats as StreamStats,
    UdpReceiver as UdpReceiver,
    UdpSender as UdpSender,
    decode_packet as decode_packet,
    encode_packet as encode_packet,
    relay as relay,
)
from ._implicit import HESSIANS as HESSIANS
from ._implicit import ArmParameters as ArmParameters
from ._implicit import ImplicitSolution as ImplicitSolution
from ._implicit import retarget_implicit as retarget_implicit
from ._implicit import solution_jacobian as solution_jacobian
from ._implicit import solve_arm_implicit as solve_arm_implicit
