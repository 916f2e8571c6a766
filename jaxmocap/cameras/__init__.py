"""Cameras: pinhole projection with OpenCV distortion, stereo rigs, triangulation, calibration.

Conventions: OpenCV camera frames (x right, y down, z forward), pixels with (0, 0) at the centre of
the top-left pixel, metres. A :class:`Camera` stores its pose world-to-camera
(``X_cam = R_cam_from_world X_world + t_cam_from_world``, OpenCV's rvec/tvec). A :class:`StereoRig`
uses the left camera as reference; its OpenCV extrinsics are ``x_right = R x_left + T``. Functions
take one point or any leading batch of points (``*batch 3`` / ``*batch 2``) and work under ``jit``,
``vmap`` and ``grad``; vmap over cameras by stacking Camera pytrees.
"""

from ._calibration import CALIBRATION_FIELDS as CALIBRATION_FIELDS
from ._calibration import read_stereo_calibration as read_stereo_calibration
from ._calibration import write_stereo_calibration as write_stereo_calibration
from ._pinhole import SUPPORTED_NUM_DISTORTION as SUPPORTED_NUM_DISTORTION
from ._pinhole import Camera as Camera
from ._pinhole import Projection as Projection
from ._pinhole import Ray as Ray
from ._pinhole import backproject as backproject
from ._pinhole import camera_center as camera_center
from ._pinhole import camera_to_world as camera_to_world
from ._pinhole import distort as distort
from ._pinhole import pixels_to_normalized as pixels_to_normalized
from ._pinhole import project as project
from ._pinhole import project_jacobian as project_jacobian
from ._pinhole import projection_matrix as projection_matrix
from ._pinhole import undistort_normalized as undistort_normalized
from ._pinhole import undistort_points as undistort_points
from ._pinhole import unproject as unproject
from ._pinhole import world_to_camera as world_to_camera
from ._stereo import StereoRig as StereoRig
from ._stereo import armar_head_rig as armar_head_rig
from ._stereo import baseline as baseline
from ._stereo import stereo_extrinsics as stereo_extrinsics
from ._stereo import stereo_reprojection_residuals as stereo_reprojection_residuals
from ._stereo import stereo_rig_with_pose as stereo_rig_with_pose
from ._stereo import triangulate as triangulate
from ._stereo import triangulate_linear as triangulate_linear
from ._stereo import triangulate_linear_homogeneous as triangulate_linear_homogeneous
from ._stereo import triangulate_midpoint as triangulate_midpoint
from ._stereo import triangulate_refined as triangulate_refined
