"""The whole reaching stage (:func:`jaxmocap.reaching.run_reach`): files, success, bad input.

References: the scene's ground-truth object position, the tree FK of the written joints.
"""

import csv
import json

import cv2
import jax.numpy as jnp
import numpy as np
import pytest

import kinematics
from jaxmocap.reaching import OUTPUT_FILES, ReachConfig, rest_configuration, run_reach


RC = ReachConfig(num_steps=15, hold_steps=8)


def test_run_reach_end_to_end(tmp_path):
    obj = np.array([0.2, 0.52, 1.06])
    out = tmp_path / "reach"
    s = run_reach(out, quick=True, seed=1, object_position=obj, reach_config=RC)
    for f in OUTPUT_FILES:
        assert (out / f).is_file(), f
    assert s["seen"] and s["reachable"] and s["grasp_triggered"]
    assert s["estimate_error_mm"] < 5.0
    assert s["final_tcp_error_to_object_mm"] < 20.0
    assert max(s["gaze_error_px_true_object"]) < 2.0
    assert json.loads((out / "summary.json").read_text())["object_true"] == obj.tolist()
    data = np.load(out / "trajectory.npz")
    robot = kinematics.armar3b()
    q = np.tile(np.asarray(rest_configuration(robot)), (len(data["t"]), 1))
    q[:, list(robot.head)] = data["head"]
    q[:, list(robot.right_arm)] = data["arm"]
    gcp = np.asarray(kinematics.frame_positions(robot.tree, jnp.asarray(q), ("GCP_R",)))[:, 0]
    np.testing.assert_allclose(gcp, data["tcp"], atol=1e-9)
    assert np.linalg.norm(gcp[-1] - obj) < 0.02
    assert data["closure"][-1] == 1.0 and data["closure"][0] == 0.0
    with open(out / "trajectory.csv") as f:
        rows = list(csv.reader(f))
    assert rows[0][0] == "t_s" and len(rows) == len(data["t"]) + 1
    cap = cv2.VideoCapture(str(out / "reach.mp4"))
    assert cap.isOpened() and int(cap.get(cv2.CAP_PROP_FRAME_COUNT)) > 5
    ok, frame = cap.read()
    assert ok and frame.shape[2] == 3
    # never overwrites
    with pytest.raises(FileExistsError, match="overwrite"):
        run_reach(out, quick=True, seed=1, object_position=obj, reach_config=RC)


def test_run_reach_object_never_seen_and_out_of_reach(tmp_path):
    s = run_reach(tmp_path / "none", quick=True, seed=2, object_position=[0.2, 0.52, 1.06], scene_object=False,
                  reach_config=RC, video=False)  # fmt: skip
    assert not s["seen"] and "reachable" not in s
    assert any("never seen" in m for m in s["messages"])
    assert (tmp_path / "none" / "summary.json").is_file()
    far = run_reach(tmp_path / "far", quick=True, seed=3, object_position=[0.6, 1.05, 1.0], reach_config=RC,
                    video=False)  # fmt: skip
    assert far["seen"] and not far["reachable"] and not far["grasp_triggered"]
    assert any("out of reach" in m for m in far["messages"])
    assert far["closest_reachable_distance_mm"] > 50
    with pytest.raises(ValueError, match="object_position"):
        run_reach(tmp_path / "bad", quick=True, object_position=[0.1, np.nan, 1.0], reach_config=RC)


def test_reach_command_bad_input(tmp_path, capsys):
    """`jaxmocap reach`: a missing demonstration file and an existing output folder, one line each."""
    from jaxmocap._cli import main

    assert main(["reach", "--out", str(tmp_path / "o"), "--demo", str(tmp_path / "none.csv")]) == 2
    assert "no such file" in capsys.readouterr().err
    (tmp_path / "keep").mkdir()
    (tmp_path / "keep" / "x.txt").write_text("user data")
    assert main(["reach", "--out", str(tmp_path / "keep"), "--quick"]) == 2
    assert (tmp_path / "keep" / "x.txt").read_text() == "user data"
