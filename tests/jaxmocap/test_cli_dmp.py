"""``jaxmocap dmp``: learns from a CSV/NPZ demonstration, reaches the new goal, refuses bad input."""

import json

import numpy as np

from jaxmocap._cli import main


def _minimum_jerk(t, start, goal):
    s = t / t[-1]
    return start + (goal - start) * (10 * s**3 - 15 * s**4 + 6 * s**5)[:, None]


def test_dmp_command_reaches_new_goal(tmp_path, capsys):
    t = np.linspace(0.0, 1.5, 91)
    y = _minimum_jerk(t, np.array([0.1, 0.3, 1.6]), np.array([0.4, 0.1, 1.2]))
    y[:, 1] += 0.05 * np.sin(np.pi * t / t[-1]) ** 2  # a curved path, so the forcing term matters
    csv = tmp_path / "demo.csv"
    np.savetxt(csv, np.column_stack([np.arange(len(t)), t, y]), delimiter=",", comments="",
               header="frame,time_s,r_hand_x_m,r_hand_y_m,r_hand_z_m")
    out = tmp_path / "out"
    assert main(["dmp", str(csv), "--out", str(out), "--goal", "0.5,0.0,1.3", "--tau", "2.0"]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["dofs"] == ["r_hand_x_m", "r_hand_y_m", "r_hand_z_m"]
    assert summary["goal_err"] < 1e-3 and summary["reproduction_err_max"] < 2e-3
    roll = np.loadtxt(out / "rollout.csv", delimiter=",", skiprows=1)
    # duration 2 s at the demonstration's 60 Hz, ending at the goal (independent of summary.json)
    assert roll.shape[0] == 121 and abs(roll[-1, 0] - 2.0) < 1e-9
    np.testing.assert_allclose(roll[-1, 1:4], [0.5, 0.0, 1.3], atol=1e-3)
    assert (out / "dmp.png").stat().st_size > 5000
    # NPZ input, one DoF
    npz = tmp_path / "demo.npz"
    np.savez(npz, t=t, y=y[:, 2])
    assert main(["dmp", str(npz), "--out", str(tmp_path / "o2")]) == 0
    assert json.loads((tmp_path / "o2" / "summary.json").read_text())["goal_err"] < 1e-3


def test_dmp_command_bad_input(tmp_path, capsys):
    assert main(["dmp", str(tmp_path / "none.csv"), "--out", str(tmp_path / "o")]) == 2
    assert "not found" in capsys.readouterr().err
    bad = tmp_path / "bad.csv"
    bad.write_text("a,b\n1,2\n")
    assert main(["dmp", str(bad), "--out", str(tmp_path / "o")]) == 2
    assert "header row and at least 2 samples" in capsys.readouterr().err
    nt = tmp_path / "notime.csv"
    nt.write_text("x,y\n1,2\n2,3\n3,4\n")
    assert main(["dmp", str(nt), "--out", str(tmp_path / "o")]) == 2
    assert "give --fps" in capsys.readouterr().err
    assert main(["dmp", str(nt), "--fps", "30", "--columns", "z", "--out", str(tmp_path / "o")]) == 2
    assert "no column named z" in capsys.readouterr().err
    assert main(["dmp", str(nt), "--fps", "30", "--goal", "1,2,3", "--out", str(tmp_path / "o")]) == 2
    assert "--goal must be 2" in capsys.readouterr().err
    nan = tmp_path / "nan.csv"
    nan.write_text("time_s,x\n0,1\n1,nan\n2,3\n")
    assert main(["dmp", str(nan), "--out", str(tmp_path / "o")]) == 2
    assert "NaN" in capsys.readouterr().err
    assert not (tmp_path / "o").exists()
