"""Marker-set mappings: the built-in sets on every shared file (plausible, constant segment lengths,
frames), the extraction rules against closed forms, and clear errors."""

import json

import numpy as np
import pytest

from jaxmocap import io as jio

# data set -> (files, expected present mask: head, l_sh, l_el, l_ha, r_sh, r_el, r_ha)
SETS = {
    "bandai_bvh": (
        [
            "bandai/dataset-2_wave-right-hand_normal_001.bvh",
            "bandai/dataset-2_wave-both-hands_normal_001.bvh",
            "bandai/dataset-2_raise-up-right-hand_normal_001.bvh",
        ],
        [1, 1, 1, 1, 1, 1, 1],
    ),
    "cmu_bvh": (["cmu/131_01.bvh"], [1, 1, 1, 1, 1, 1, 1]),
    "ue_adl_vicon_csv": (
        ["ue_adl/ADL001DR1.csv", "ue_adl/ADL001FR1.csv", "ue_adl/ADL001_static.csv"],
        [0, 1, 1, 1, 1, 1, 1],
    ),
    "ezc3d_vicon_c3d": (["c3d/ezc3d-testFiles_Vicon.c3d"], [0, 0, 0, 0, 1, 1, 1]),
    "qualisys_c3d": (["c3d/ezc3d-testFiles_Qualisys.c3d"], [1, 1, 1, 1, 1, 1, 1]),
}
CASES = [(name, rel, mask) for name, (files, mask) in SETS.items() for rel in files]
P = {n: i for i, n in enumerate(jio.UPPER_BODY_POINTS)}


def test_builtin_sets_load():
    assert set(jio.list_marker_sets()) == set(SETS)
    for name in SETS:
        ms = jio.load_marker_set(name)
        assert ms.name == name and ms.up_axis and ms.forward_axis and ms.description
        assert tuple(ms.points) == jio.UPPER_BODY_POINTS


@pytest.fixture(scope="module")
def extracted():
    cache = {}

    def get(root, name, rel):
        if rel not in cache:
            rec = jio.read_motion(root / "motion" / rel)
            cache[rel] = (rec, *jio.extract_upper_body(rec, name))
        return cache[rel]

    return get


@pytest.mark.parametrize("name, rel, mask", CASES)
def test_segment_lengths(shared_data, extracted, name, rel, mask):
    rec, points, present = extracted(shared_data, name, rel)
    assert points.shape == (rec.num_frames, 7, 3)
    np.testing.assert_array_equal(present, np.asarray(mask, bool))
    assert np.all(np.isnan(points[:, ~present]))
    for side in "lr":
        if not present[P[f"{side}_shoulder"]]:
            continue
        sh, el, ha = (points[:, P[f"{side}_{j}"]] for j in ("shoulder", "elbow", "hand"))
        upper = np.linalg.norm(sh - el, axis=-1)
        fore = np.linalg.norm(ha - el, axis=-1)
        seen = np.isfinite(upper) & np.isfinite(fore)
        assert seen.mean() > 0.9
        assert 0.2 < np.mean(upper[seen]) < 0.4, np.mean(upper[seen])
        assert 0.2 < np.mean(fore[seen]) < 0.35, np.mean(fore[seen])
        # rigid segments: the spread comes only from skin motion and scapular landmarks
        assert np.std(upper[seen]) < 0.015 and np.std(fore[seen]) < 0.01


@pytest.mark.parametrize("name, rel, mask", CASES)
def test_project_frame_orientation(shared_data, extracted, name, rel, mask):
    """In the body frame (+x right, +y forward, +z up) the points sit where anatomy says."""
    rec, _, present = extracted(shared_data, name, rel)
    ms = jio.load_marker_set(name)
    proj = jio.to_project_frame(rec, up_axis=ms.up_axis, forward_axis=ms.forward_axis)
    points, _ = jio.extract_upper_body(proj, ms)
    if present[P["l_shoulder"]] and present[P["r_shoulder"]]:
        across = points[:, P["r_shoulder"]] - points[:, P["l_shoulder"]]
        assert np.nanmedian(across[:, 0]) > 0.15  # right shoulder to the subject's right
        assert abs(np.nanmedian(across[:, 2])) < 0.05  # at one height
    if present[P["head"]]:
        assert np.nanmin(points[:, P["head"], 2] - points[:, P["r_shoulder"], 2]) > 0.1
    if name == "ezc3d_vicon_c3d":  # one arm only: the sternum is in front of the spine
        ster, t1 = (
            proj.positions[:, proj.index("Daphnee:STER")],
            proj.positions[:, proj.index("Daphnee:T1")],
        )
        assert np.all(ster[:, 1] - t1[:, 1] > 0.1)
    assert jio.find_marker_set(rec).name == name


def test_closed_form_rules(shared_data):
    """Weighted means and BVH local offsets, against direct computation."""
    rec = jio.read_motion(
        shared_data / "motion" / "bandai" / "dataset-2_wave-right-hand_normal_001.bvh"
    )
    spec = {
        "points": {
            "head": {"mean": ["Head", "Neck"], "weights": [3, 1]},
            "r_hand": {"joint": "Hand_R", "local_offset": [-0.05, 0.01, 0.02]},
            "r_elbow": "LowerArm_R",
        }
    }
    points, present = jio.extract_upper_body(rec, jio.marker_set_from_dict(spec))
    np.testing.assert_array_equal(present, [1, 0, 0, 0, 0, 1, 1])
    pos = rec.positions
    np.testing.assert_allclose(
        points[:, 0],
        0.75 * pos[:, rec.index("Head")] + 0.25 * pos[:, rec.index("Neck")],
        atol=1e-15,
    )
    np.testing.assert_allclose(points[:, 5], pos[:, rec.index("LowerArm_R")], atol=0)
    # the offset is carried by the hand's world rotation: the product of the local rotations
    # down the chain
    k = rec.index("Hand_R")
    chain = []
    while k >= 0:
        chain.append(k)
        k = rec.skeleton.parents[k]
    world = np.broadcast_to(np.eye(3), (rec.num_frames, 3, 3))
    for j in reversed(chain):
        world = world @ rec.rotations[:, j]
    expect = pos[:, rec.index("Hand_R")] + world @ np.array([-0.05, 0.01, 0.02])
    np.testing.assert_allclose(points[:, 6], expect, atol=1e-12)
    # |offset| is kept
    np.testing.assert_allclose(
        np.linalg.norm(points[:, 6] - pos[:, rec.index("Hand_R")], axis=-1),
        np.linalg.norm([-0.05, 0.01, 0.02]),
    )


def test_static_trial_by_subject(shared_data):
    folder = shared_data / "motion" / "ue_adl"
    rec = jio.read_motion(folder / "ADL001FR1.csv")
    auto, _ = jio.extract_upper_body(rec, "ue_adl_vicon_csv")
    given, _ = jio.extract_upper_body(
        rec, "ue_adl_vicon_csv", static=jio.read_motion(folder / "ADL001_static.csv")
    )
    np.testing.assert_array_equal(auto, given)
    ms = jio.load_marker_set("ue_adl_vicon_csv")
    moved = rec._replace(source="/nowhere/ADL001FR1.csv")
    with pytest.raises(FileNotFoundError, match="ADL001_static.csv"):
        jio.extract_upper_body(moved, ms)
    with pytest.raises(ValueError, match="pass the static trial"):
        jio.extract_upper_body(rec, ms._replace(static_trial=None))


def test_errors(shared_data, tmp_path):
    rec = jio.read_motion(shared_data / "motion" / "c3d" / "ezc3d-testFiles_Qualisys.c3d")
    bad = jio.marker_set_from_dict({"points": {"r_elbow": {"mean": ["R_HLE", "R_ELBOW_X"]}}})
    with pytest.raises(ValueError, match="unknown joint/marker name.*R_ELBOW_X"):
        jio.extract_upper_body(rec, bad)
    with pytest.raises(ValueError, match="unknown joint/marker name.*Hand_L"):
        jio.extract_upper_body(rec, "bandai_bvh")
    offset = jio.marker_set_from_dict(
        {"points": {"r_hand": {"joint": "R_RSP", "local_offset": [0, 0, 0.05]}}}
    )
    with pytest.raises(ValueError, match="needs joint rotations"):
        jio.extract_upper_body(rec, offset)
    with pytest.raises(ValueError, match="no built-in marker set fits"):
        jio.find_marker_set(rec._replace(names=tuple(f"m{k}" for k in range(len(rec.names)))))
    bad_specs = [
        ({"points": {"r_wrist": "X"}}, "unknown point names"),
        ({"points": {"r_hand": {"mean": ["a", "b"], "weights": [1]}}}, "2 positive numbers"),
        ({"points": {"r_hand": {"joint": "a", "marker": "b"}}}, "exactly one of"),
        ({"points": {"r_hand": {"mean": ["a", "b"], "local_offset": [0, 0, 1]}}}, "single 'joint'"),
        ({"points": {"r_hand": "a"}, "colour": "red"}, "unknown keys"),
        ({"points": {"r_hand": None}}, "every point is null"),
        ({"points": {"r_hand": "a"}, "landmarks": {"a": ["x", "y"]}}, "at least 3 cluster"),
        ({"points": {"r_hand": "a"}, "up_axis": "+w"}, "up_axis"),
    ]
    for spec, message in bad_specs:
        with pytest.raises(ValueError, match=message):
            jio.marker_set_from_dict(spec)
    path = tmp_path / "mine.json"
    path.write_text(json.dumps({"name": "mine", "points": {"head": {"mean": ["L_HDF", "R_HDF"]}}}))
    points, present = jio.extract_upper_body(rec, str(path))
    assert present.tolist() == [True] + [False] * 6
    np.testing.assert_allclose(
        points[:, 0],
        0.5 * (rec.positions[:, rec.index("L_HDF")] + rec.positions[:, rec.index("R_HDF")]),
    )
    path.write_text("{not json")
    with pytest.raises(ValueError, match="not valid JSON"):
        jio.load_marker_set(path)
    with pytest.raises(ValueError, match="unknown marker set 'nope'"):
        jio.load_marker_set("nope")
    with pytest.raises(FileNotFoundError, match="marker set file not found"):
        jio.load_marker_set(tmp_path / "absent.json")
