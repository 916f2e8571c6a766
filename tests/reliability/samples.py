"""Small valid input files of every reader, written by the tests into tmp folders.

Each ``*_bytes`` function returns the bytes of a small, valid file; the bad-input tests damage
them (truncate, mutate, retype a field) and check the error. Nothing here reads shared data.
"""

from __future__ import annotations

import json
import pathlib
import struct

import numpy as np


BVH = """HIERARCHY
ROOT hips
{
  OFFSET 0 0 0
  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
  JOINT chest
  {
    OFFSET 0 50 0
    CHANNELS 3 Zrotation Xrotation Yrotation
    End Site
    {
      OFFSET 0 40 0
    }
  }
}
MOTION
Frames: 3
Frame Time: 0.01
0 90 0 0 0 0 0 0 0
0 91 0 0 0 0 10 0 0
0 92 0 0 0 0 20 0 0
"""

VICON_CSV = """Trajectories
100
,,ADL001:RSHO,,,ADL001:RELB,,
Frame,Sub Frame,X,Y,Z,X,Y,Z
,,mm,mm,mm,mm,mm,mm
1,0,100.5,200.25,1300,110,205,1000
2,0,101.5,201.25,1301,,,
3,0,102.5,202.25,1302,112,207,1002

"""

MMM_LEGACY = """<?xml version='1.0'?>
<MMM>
  <Motion name='m'>
    <JointOrder><Joint name='A_joint'/><Joint name='B_joint'/></JointOrder>
    <MotionFrames>
      <MotionFrame><Timestep>0.01</Timestep><RootPosition>1 2 3</RootPosition>
        <RootRotation>0 0 0.5</RootRotation><JointPosition>0.2 0.3</JointPosition></MotionFrame>
      <MotionFrame><Timestep>0.02</Timestep><RootPosition>4 5 6</RootPosition>
        <RootRotation>0 0 0.4</RootRotation><JointPosition>0.1 0.15</JointPosition></MotionFrame>
    </MotionFrames>
  </Motion>
</MMM>
"""

URDF = """<?xml version="1.0"?>
<robot name="arm">
  <link name="base"/>
  <link name="upper"/>
  <link name="fore"/>
  <joint name="shoulder" type="revolute">
    <parent link="base"/><child link="upper"/>
    <origin xyz="0 0 0.1" rpy="0 0 0"/><axis xyz="0 1 0"/>
    <limit lower="-1.5" upper="1.5" effort="1" velocity="2"/>
  </joint>
  <joint name="elbow" type="revolute">
    <parent link="upper"/><child link="fore"/>
    <origin xyz="0 0 0.3" rpy="0.1 0.2 0.3"/><axis xyz="0 1 0"/>
    <limit lower="0" upper="2.5" effort="1" velocity="2"/>
  </joint>
</robot>
"""

SIMOX = """<?xml version="1.0" encoding="UTF-8" ?>
<Robot Type="Tiny" RootNode="Base">
  <RobotNode name="Base">
    <Transform><Translation x="0" y="0" z="100" units="mm"/></Transform>
    <Child name="Elbow"/>
  </RobotNode>
  <RobotNode name="Elbow">
    <Transform><rollpitchyaw roll="0" pitch="30" yaw="0" units="degree"/></Transform>
    <Joint type="revolute"><Axis x="0" y="0" z="1"/><Limits lo="-90" hi="90" units="degree"/></Joint>
  </RobotNode>
</Robot>
"""


def bvh_bytes() -> bytes:
    return BVH.encode()


def vicon_csv_bytes() -> bytes:
    return VICON_CSV.encode()


def mmm_bytes() -> bytes:
    return MMM_LEGACY.encode()


def urdf_bytes() -> bytes:
    return URDF.encode()


def c3d_bytes(tmp: pathlib.Path, frames: int = 6, *, units: str = "mm", rate: float = 50.0) -> bytes:
    """A C3D file of 3 markers (in ``units``, at ``rate`` Hz), written by ezc3d."""
    import ezc3d

    c3d = ezc3d.c3d()
    c3d["parameters"]["POINT"]["RATE"]["value"] = [rate]
    c3d["parameters"]["POINT"]["LABELS"]["value"] = ("a", "b", "c")
    c3d["parameters"]["POINT"]["UNITS"]["value"] = [units]
    data = np.ones((4, 3, frames))
    data[:3] = np.arange(3 * 3 * frames, dtype=float).reshape(3, 3, frames) + 1.0
    c3d["data"]["points"] = data
    path = tmp / "_sample.c3d"
    c3d.write(str(path))
    out = path.read_bytes()
    path.unlink()
    return out


def calibration_bytes(tmp: pathlib.Path) -> bytes:
    """A stereo calibration YAML of the ARMAR head rig, written by write_stereo_calibration."""
    from jaxmocap.cameras import armar_head_rig, write_stereo_calibration

    path = tmp / "_sample_calib.yaml"
    write_stereo_calibration(path, armar_head_rig(), extra={"fps": 30.0})
    out = path.read_bytes()
    path.unlink()
    return out


def joint_map_dict() -> dict:
    """The shipped ARMAR-IIIb joint map as a dict (a fresh copy)."""
    from retarget import _joint_map

    path = pathlib.Path(str(_joint_map._joint_map_dir().joinpath("armar3b.json")))
    return json.loads(path.read_text())


def c3d_parameter(data: bytes, group: str, name: str) -> int:
    """Byte offset of the data-type byte of parameter GROUP:NAME in a C3D file (Intel layout).

    Walks the parameter records as the C3D format defines them: name length (int8, negative when
    locked), group id (int8, negative for a group), name, int16 offset to the next record; a
    parameter then has its type byte, dimension count, dimensions and data.
    """
    start = (data[0] - 1) * 512
    pos, groups, params = start + 4, {}, {}
    while True:
        n = abs(struct.unpack("b", data[pos : pos + 1])[0])
        if n == 0:
            break
        gid = struct.unpack("b", data[pos + 1 : pos + 2])[0]
        label = data[pos + 2 : pos + 2 + n].decode()
        (offset,) = struct.unpack("<h", data[pos + 2 + n : pos + 4 + n])
        if gid < 0:
            groups[-gid] = label
        else:
            params[(gid, label)] = pos + 4 + n
        if offset == 0:
            break
        pos = pos + 2 + n + offset
    gid = next(k for k, v in groups.items() if v == group)
    return params[(gid, name)]


def small_rig(width: int = 64, height: int = 48):
    """A small stereo rig (fast recordings): f = 60 px, 0.1 m baseline, mild distortion."""
    from jaxmocap.cameras import StereoRig

    K = np.array([[60.0, 0.0, width / 2 - 0.5], [0.0, 60.0, height / 2 - 0.5], [0.0, 0.0, 1.0]])
    D = np.array([0.01, -0.002, 0.0, 0.0, 0.0])
    return StereoRig.from_extrinsics(
        K, D, K, D, np.eye(3), np.array([-0.1, 0.0, 0.0]), width=width, height=height
    )
