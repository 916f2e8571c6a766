"""Kinematics for jaxmocap: rotations, rigid transforms, kinematic trees and the body models.

Notation: rotation matrices ``R`` are ``(..., 3, 3)``, quaternions are ``(w, x, y, z)``, rigid
transforms are 4x4 homogeneous matrices, axis-angle vectors are ``angle * unit_axis``. Lengths in
metres, angles in radians. Everything broadcasts over leading ``*batch`` axes and is jittable,
vmappable and differentiable with finite gradients at singular poses.
"""

from ._rotations import (
    angle_between as angle_between,
    axis_angle_from_axis as axis_angle_from_axis,
    axis_angle_to_matrix as axis_angle_to_matrix,
    axis_angle_to_quaternion as axis_angle_to_quaternion,
    elementary_rotation as elementary_rotation,
    euler_to_matrix as euler_to_matrix,
    matrix_to_axis_angle as matrix_to_axis_angle,
    matrix_to_euler as matrix_to_euler,
    matrix_to_quaternion as matrix_to_quaternion,
    normalize as normalize,
    quaternion_conjugate as quaternion_conjugate,
    quaternion_exp as quaternion_exp,
    quaternion_log as quaternion_log,
    quaternion_multiply as quaternion_multiply,
    quaternion_to_axis_angle as quaternion_to_axis_angle,
    quaternion_to_matrix as quaternion_to_matrix,
    rotate_about_axis as rotate_about_axis,
    rotation_about_axis as rotation_about_axis,
    rotation_between_vectors as rotation_between_vectors,
    safe_arccos as safe_arccos,
    safe_norm as safe_norm,
    safe_sqrt as safe_sqrt,
    signed_angle as signed_angle,
    skew as skew,
)
from ._transforms import (
    invert_transform as invert_transform,
    make_transform as make_transform,
    transform_points as transform_points,
    translation_transform as translation_transform,
)
from ._tree import (
    JOINT_TYPES as JOINT_TYPES,
    KinematicTree as KinematicTree,
    clamp_to_limits as clamp_to_limits,
    forward_kinematics as forward_kinematics,
    frame_poses as frame_poses,
    frame_positions as frame_positions,
    jacobian as jacobian,
    within_limits as within_limits,
)
from ._urdf import rpy_to_matrix as rpy_to_matrix, tree_from_urdf as tree_from_urdf
from ._arm_ik import (
    ALPHA_BOUNDS_LEFT as ALPHA_BOUNDS_LEFT,
    ALPHA_BOUNDS_RIGHT as ALPHA_BOUNDS_RIGHT,
    PAPER_ALPHA_BOUNDS_LEFT as PAPER_ALPHA_BOUNDS_LEFT,
    PAPER_ALPHA_BOUNDS_RIGHT as PAPER_ALPHA_BOUNDS_RIGHT,
    PAPER_FRAME_ALPHA_SHIFT as PAPER_FRAME_ALPHA_SHIFT,
    REACH_FRACTION as REACH_FRACTION,
    alpha_bounds as alpha_bounds,
    arm_alpha_from_elbow as arm_alpha_from_elbow,
    arm_inverse_kinematics as arm_inverse_kinematics,
    arm_inverse_kinematics_from_elbow as arm_inverse_kinematics_from_elbow,
)
from ._human_model import (
    BASE_EULER_ORDER as BASE_EULER_ORDER,
    POINT_NAMES as POINT_NAMES,
    HumanBodyDimensions as HumanBodyDimensions,
    UpperBodyPose as UpperBodyPose,
    arm_contour_points as arm_contour_points,
    arm_forward_kinematics as arm_forward_kinematics,
    base_rotation as base_rotation,
    clamp_shoulder_offsets as clamp_shoulder_offsets,
    shoulder_positions as shoulder_positions,
    sphere_contour as sphere_contour,
    truncated_cone_contour as truncated_cone_contour,
    upper_body_points as upper_body_points,
)
from ._armar3 import Armar3b as Armar3b, armar3b as armar3b
from ._mmm_model import (
    MMM_JOINT_GROUPS as MMM_JOINT_GROUPS,
    MMM_SEGMENTS as MMM_SEGMENTS,
    MMMModel as MMMModel,
    mmm_model as mmm_model,
)
from ._simox import find_simox_robot_file as find_simox_robot_file, tree_from_simox as tree_from_simox
from ._urdf_writer import (
    add_fixed_frame as add_fixed_frame,
    fix_joints as fix_joints,
    matrix_to_rpy as matrix_to_rpy,
    remove_frames as remove_frames,
    rename_frames as rename_frames,
    subtree as subtree,
    tree_to_urdf as tree_to_urdf,
)
from ._mjcf import tree_from_mjcf as tree_from_mjcf
