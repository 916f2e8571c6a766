"""``jaxmocap track`` and ``demo`` argument handling: bad input is one line and exit status 2."""

import pytest

from jaxmocap._cli import main
from jaxmocap._recording import RecordingWriter
from jaxmocap.cameras import armar_head_rig


def test_track_bad_input(tmp_path, capsys):
    assert main(["track", str(tmp_path / "missing"), "--out", str(tmp_path / "o")]) == 2
    assert "recording folder not found" in capsys.readouterr().err
    rec = tmp_path / "rec"
    import numpy as np

    with RecordingWriter(rec, armar_head_rig(), fps=30) as w:
        w.add(np.zeros((480, 640, 3), np.uint8), np.zeros((480, 640, 3), np.uint8))
    assert main(["track", str(rec), "--out", str(rec)]) == 2
    assert "must not be the recording folder" in capsys.readouterr().err
    # a recording without a scene.json needs the shirt colour
    assert main(["track", str(rec), "--out", str(tmp_path / "o2")]) == 2
    assert "shirt colour" in capsys.readouterr().err
    assert not (tmp_path / "o2").exists()
    assert main(["track", str(rec), "--out", str(tmp_path / "o3"), "--particles", "1"]) == 2
    assert "--particles" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(["track", str(rec), "--out", str(tmp_path / "o4"), "--shirt-rgb", "1,2"])
    (tmp_path / "demo_out").mkdir()
    (tmp_path / "demo_out" / "keep.txt").write_text("user data")
    assert main(["demo", "--out", str(tmp_path / "demo_out")]) == 2
    assert (tmp_path / "demo_out" / "keep.txt").read_text() == "user data"
