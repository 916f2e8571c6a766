"""``jaxmocap demo --quick``: every stage runs and writes what the README promises."""

import json

import cv2
import numpy as np

from jaxmocap._cli import main

HEADLINE = ("elbow_err_mm_mean", "hand_err_mm_mean", "tracking_fps", "tcp_err_mm_max", "joint_err_deg_mean",
            "dmp_goal_err_mm", "frames")


def test_demo_quick_writes_everything(tmp_path, capsys):
    out = tmp_path / "demo"
    assert main(["demo", "--quick", "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "tracking" in printed and "retarget" in printed
    summary = json.loads((out / "summary.json").read_text())
    for key in HEADLINE:
        assert key in summary and np.isfinite(summary[key]), key
    frames = summary["frames"]
    assert "retarget_warmup_error" not in summary  # the thread that compiles the retargeting ran through
    # the tracked trajectories agree with the summary's error (recomputed from the files)
    tracked = np.load(out / "tracked.npz")
    gt = np.load(out / "recording" / "gt.npz")
    elbow = np.linalg.norm(tracked["joints_left_cam"][:, [2, 5]] - gt["joints_left_cam"][:, [2, 5]], axis=-1)
    np.testing.assert_allclose(1000 * elbow.mean(), summary["elbow_err_mm_mean"], rtol=1e-5)
    # the DMP reach settles on its new goal; recomputed from the written rollout, whose goal is the
    # end of the demonstrated reach (the tracked right hand's farthest point from its start) moved
    # by (+0.10, -0.05, 0) m
    reach = np.loadtxt(out / "dmp_reach.csv", delimiter=",", skiprows=1)
    hand = tracked["joints_left_cam"][:, 6]
    far = int(np.argmax(np.linalg.norm(hand - hand[0], axis=-1)))
    assert summary["dmp"]["demonstration_frames"] == max(far + 1, 10)
    goal = hand[summary["dmp"]["demonstration_frames"] - 1] + np.array([0.10, -0.05, 0.0])
    err_mm = 1000 * np.linalg.norm(reach[-1, 1:] - goal)
    assert err_mm < 1.0 and abs(err_mm - summary["dmp_goal_err_mm"]) < 0.01
    csv = np.loadtxt(out / "tracked.csv", delimiter=",", skiprows=1)
    assert csv.shape[0] == frames
    # the robot trajectory and the MMM motion
    robot = np.load(out / "robot" / "robot_trajectory.npz")
    assert robot["q"].shape[0] == frames and np.all(np.isfinite(robot["q"]))
    assert (out / "robot" / "motion.mmm.xml").stat().st_size > 1000
    # figures are not blank, the overlay video has one frame per recording frame
    pngs = list(out.rglob("*.png"))
    assert len(pngs) >= 6
    for png in pngs:
        img = cv2.imread(str(png))
        assert img is not None and img.std() > 5, png
    cap = cv2.VideoCapture(str(out / "figures" / "overlay_left.mp4"))
    assert int(cap.get(cv2.CAP_PROP_FRAME_COUNT)) == frames
    assert (out / "robot" / "figures" / "robot.mp4").stat().st_size > 10000
