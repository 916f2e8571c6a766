"""Vicon Nexus CSV reader: the UE-ADL files (frame counts, rate, marker positions as in the text,
empty cells as NaN) and written files (other sections, units, bad input)."""

import numpy as np
import pytest

from jaxmocap import io as jio

FILES = [("ADL001DR1.csv", 770, 1), ("ADL001FR1.csv", 339, 1), ("ADL001_static.csv", 41, 41)]
LANDMARKS = ["RGTH", "RLEP", "RMEP", "RSPR", "RSPU", "LGTH", "LLEP", "LMEP", "LSPR", "LSPU"]


def _text_rows(path):
    """The data rows as lists of strings, straight from the text (no csv module)."""
    lines = path.read_text(encoding="utf-8-sig").splitlines()
    assert lines[0] == "Trajectories" and lines[1] == "100"
    labels = [c for c in lines[2].split(",") if c]
    rows = [ln.split(",") for ln in lines[5:] if ln.strip()]
    return labels, rows


@pytest.mark.parametrize("name, frames, first", FILES)
def test_ue_adl_files(shared_data, name, frames, first):
    path = shared_data / "motion" / "ue_adl" / name
    rec = jio.read_motion(path)
    labels, rows = _text_rows(path)
    assert rec.format == "vicon_csv" and rec.fps == 100.0 and rec.units_in_file == "mm"
    assert rec.num_frames == len(rows) == frames and len(rec.names) == 49
    assert rec.names == tuple(labels) and rec.names[0] == "ADL001:RSHO1"
    assert rec.metadata["first_frame"] == first and rec.metadata["subjects"] == ("ADL001",)
    for t in (0, frames // 2, frames - 1):
        cells = rows[t]
        assert int(cells[0]) == first + t
        for k in (0, 16, 34, 48):  # RSHO1, RFTP, STRN, LTHUM
            text = cells[2 + 3 * k : 5 + 3 * k]
            expect = [float(c) / 1000 if c else np.nan for c in text]
            np.testing.assert_allclose(rec.positions[t, k], expect, rtol=0, atol=1e-12)


@pytest.mark.parametrize("name, frames, first", FILES[:2])
def test_dynamic_trials_lack_landmarks(shared_data, name, frames, first):
    rec = jio.read_vicon_csv(shared_data / "motion" / "ue_adl" / name)
    for lm in LANDMARKS:
        assert np.all(np.isnan(rec.positions[:, jio.resolve_name(rec.names, lm)]))
    clusters = [
        k for k, n in enumerate(rec.names) if n.split(":")[1][:4] in ("RSHO", "RUAR", "RLAR")
    ]
    assert len(clusters) == 12 and np.all(np.isfinite(rec.positions[:, clusters]))


CSV = """Devices
1000
,,Force Plate 1
Frame,Sub Frame,Fx
,,N
1,0,0.5

Trajectories
50
,,S:A,,,S:B,,,
Frame,Sub Frame,X,Y,Z,X,Y,Z
,,{u},{u},{u},{u},{u},{u}
7,0,1,2,3,4,5,6
8,0,1.5,2.5,3.5,,,
9,0,-1,-2,-3,4,,6

Model Outputs
50
"""


def test_written_file(tmp_path):
    for unit, scale in (("mm", 1e-3), ("m", 1.0)):
        path = tmp_path / f"t_{unit}.csv"
        path.write_text(CSV.format(u=unit))
        rec = jio.read_motion(path)
        assert rec.names == ("S:A", "S:B") and rec.fps == 50.0 and rec.num_frames == 3
        assert rec.metadata["first_frame"] == 7
        expect = np.array(
            [[[1, 2, 3], [4, 5, 6]], [[1.5, 2.5, 3.5], [np.nan] * 3], [[-1, -2, -3], [np.nan] * 3]]
        )
        np.testing.assert_allclose(rec.positions, expect * scale, equal_nan=True)


def test_bad_files(tmp_path):
    path = tmp_path / "short.csv"
    text = CSV.format(u="mm")
    path.write_text(text.replace("9,0,-1,-2,-3,4,,6", "9,0,-1,-2"))
    with pytest.raises(ValueError, match=r"line 15: truncated Vicon CSV"):
        jio.read_motion(path)
    path.write_text(text.split("7,0,")[0])
    with pytest.raises(ValueError, match="no frames"):
        jio.read_motion(path)
    path.write_text(text.replace("Trajectories", "Joints"))
    with pytest.raises(ValueError, match="no 'Trajectories' section"):
        jio.read_motion(path)
    path.write_text(text.replace("mm", "furlong", 1))
    with pytest.raises(ValueError, match="one length unit"):
        jio.read_motion(path)
    path.write_text(text.replace("7,0,1,2", "7,0,x,2"))
    with pytest.raises(ValueError, match="line 13: not a number: 'x'"):
        jio.read_motion(path)
    path.write_text("Trajectories\n50\n")
    with pytest.raises(
        ValueError, match="truncated Vicon CSV: the file ends before the marker label"
    ):
        jio.read_motion(path)
