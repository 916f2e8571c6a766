"""``jaxmocap retarget``: a motion file through the MMM onto ARMAR-IIIb; outputs and bad input."""

import json

import cv2
import numpy as np

from jaxmocap._cli import main


def test_retarget_mmm_file(shared_data, tmp_path):
    src = shared_data / "mmm" / "wave_left01.xml"
    out = tmp_path / "out"
    assert main(["retarget", str(src), "--out", str(out), "--frames", "12", "--rate", "50"]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["frames"] == 12 and summary["robot"] == "armar3b"
    traj = np.load(out / "robot_trajectory.npz")
    # recompute the reported errors from the written arrays (independent of summary.json)
    err = np.linalg.norm(traj["tcp"] - traj["targets"], axis=-1)
    np.testing.assert_allclose(err, traj["tcp_error"], atol=1e-9)
    reach = traj["reachable"]
    np.testing.assert_allclose(summary["tcp_err_mm_max"], 1000 * err[reach].max(), rtol=1e-6)
    # within the robot's joint limits, at the control rate
    import kinematics as kin

    tree = kin.armar3b().tree
    q = np.loadtxt(out / "robot_trajectory.csv", delimiter=",", skiprows=1)
    assert np.all(q[:, 1:] >= np.asarray(tree.lower) - 1e-9) and np.all(q[:, 1:] <= np.asarray(tree.upper) + 1e-9)
    np.testing.assert_allclose(np.diff(q[:, 0]), 1 / 50, atol=1e-9)
    cap = cv2.VideoCapture(str(out / "figures" / "robot.mp4"))
    assert int(cap.get(cv2.CAP_PROP_FRAME_COUNT)) > 0
    for name in ("retarget_errors.png", "retarget_joints.png"):
        img = cv2.imread(str(out / "figures" / name))
        assert img is not None and img.std() > 10
    assert (out / "motion.mmm.xml").stat().st_size > 1000


def test_retarget_bad_input(tmp_path, capsys):
    assert main(["retarget", str(tmp_path / "none.xml"), "--out", str(tmp_path / "o")]) == 2
    printed = capsys.readouterr()
    assert "motion file not found" in printed.err and printed.out == ""  # no "converting ..." first
    odd = tmp_path / "motion.txt"
    odd.write_text("hello")
    assert main(["retarget", str(odd), "--out", str(tmp_path / "o")]) == 2
    assert "unknown motion format" in capsys.readouterr().err
    npz = tmp_path / "tracked.npz"
    np.savez(npz, something=np.zeros(3))
    assert main(["retarget", str(npz), "--out", str(tmp_path / "o")]) == 2
    assert "not a tracked.npz" in capsys.readouterr().err
    assert not (tmp_path / "o").exists()
