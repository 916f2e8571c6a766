"""The MMM reference model: the source XML, pytorch-kinematics, height scaling, errors."""

import importlib.util
import math
import xml.etree.ElementTree as ET

import jax
import numpy as np
import pytest

import kinematics as k
from kinematics._mmm_model import MMM_JOINT_GROUPS, MMM_JSON, MMMModel, mmm_model
from kinematics._simox import tree_from_simox
from kinematics._urdf_writer import fix_joints, subtree
from tests.helpers import pk_chain_float64, pk_fk_all

FK = jax.jit(k.forward_kinematics)


def random_q(tree, n, seed=0):
    rng = np.random.default_rng(seed)
    return rng.uniform(np.asarray(tree.lower), np.asarray(tree.upper), size=(n, tree.num_joints))


def _xml_nodes(shared_data):
    root = ET.parse(shared_data / "mmm" / "mmm.xml").getroot()
    return root, {n.get("name"): n for n in root.iter("RobotNode")}


# ----------------------------------------------------------------------------- without shared data


def test_structure_groups_and_frames():
    m = mmm_model(1.8)
    assert isinstance(m, MMMModel) and m.num_joints == 50 and m.height == 1.8
    t = m.tree
    assert t.frame_names[0] == "root_joint"
    assert t.joint_names[:9] == (
        "BPx_joint",
        "BPz_joint",
        "BPy_joint",
        "BTx_joint",
        "BTz_joint",
        "BTy_joint",
        "LSCx_joint",
        "LSCz_joint",
        "LSCy_joint",
    )
    assert tuple(t.joint_names[i] for i in m.left_arm) == (
        "LSx_joint",
        "LSz_joint",
        "LSy_joint",
        "LEx_joint",
        "LEz_joint",
        "LWx_joint",
        "LWy_joint",
    )
    assert tuple(t.joint_names[i] for i in m.right_arm) == (
        "RSx_joint",
        "RSz_joint",
        "RSy_joint",
        "REx_joint",
        "REz_joint",
        "RWx_joint",
        "RWy_joint",
    )
    assert sorted(
        i for g in ("pelvis", "torso", "lower_neck", "upper_neck") for i in m.group(g)
    ) == sorted(
        t.joint_index(n)
        for n in (
            "BPx_joint",
            "BPz_joint",
            "BPy_joint",
            "BTx_joint",
            "BTz_joint",
            "BTy_joint",
            "BLNx_joint",
            "BLNz_joint",
            "BLNy_joint",
            "BUNx_joint",
            "BUNz_joint",
            "BUNy_joint",
        )
    )
    covered = sorted(i for g, idx in m.groups if g not in ("left_arm", "right_arm") for i in idx)
    assert covered == list(range(50))  # the named groups partition the 50 body joints
    for f in m.tcp_frames:
        t.frame_index(f)
    # ball joints are chains x -> z -> y about the local axes
    for side in "LR":
        x, z, y = (t.joint_frame(f"{side}S{a}_joint") for a in "xzy")
        assert t.parents[z] == x and t.parents[y] == z
        np.testing.assert_array_equal(np.asarray(t.axes)[[x, z, y]], np.eye(3)[[0, 2, 1]])
    assert mmm_model(1.8) is m  # cached
    full = mmm_model(1.8, fingers=True, markers=True)
    assert full.num_joints == 94 and full.tree.num_frames == 182
    assert sum(f.startswith("MARKER_") for f in full.tree.frame_names) == 53
    assert mmm_model(1.8, markers=True).tree.num_frames == 134  # finger markers go with the fingers


def test_model_frame_convention():
    """DESIGN.md: +x the subject's right, +y forward, +z up."""
    m = mmm_model(1.75, markers=True)
    names = (
        "RSsegment_joint",
        "LSsegment_joint",
        "HeadSegment_joint",
        "LAsegment_joint",
        "MARKER_LFHD",
        "MARKER_LBHD",
        "Hand_R_TCP",
    )
    p = np.asarray(FK(m.tree, np.zeros(m.num_joints)))[
        [m.tree.frame_index(n) for n in names], :3, 3
    ]
    rs, ls, head, lankle, front, back, rhand = p
    assert rs[0] > 0.1 and ls[0] < -0.1 and abs(rs[0] + ls[0]) < 1e-12
    assert head[2] > 0.8 and lankle[2] < -0.8
    assert front[1] > 0 > back[1]
    assert rhand[0] > 0 and rhand[2] < 0  # arms hang down at the zero pose


def test_heights_scale_every_position_linearly():
    q = random_q(mmm_model(1.5).tree, 300, seed=1)
    a = np.asarray(FK(mmm_model(1.5, markers=True).tree, q))
    b = np.asarray(FK(mmm_model(1.9, markers=True).tree, q))
    np.testing.assert_allclose(b[..., :3, 3], a[..., :3, 3] * (1.9 / 1.5), rtol=0, atol=1e-14)
    np.testing.assert_allclose(b[..., :3, :3], a[..., :3, :3], rtol=0, atol=1e-15)
    for name, frac in (
        ("left_upper_arm", 0.188),
        ("left_forearm", 0.145),
        ("right_upper_arm", 0.188),
        ("left_thigh", 0.245),
        ("left_shank", 0.246),
        ("shoulder_width", 0.22),
    ):
        for h in (1.5, 1.75, 1.9):
            assert abs(mmm_model(h).segment_length(name) - frac * h) < 1e-12, (name, h)


def test_jit_vmap_and_errors():
    m = mmm_model(1.7)
    q = random_q(m.tree, 5, seed=2)
    batched = m.tcp_poses(q)
    np.testing.assert_allclose(jax.vmap(m.tcp_poses)(q), batched, atol=1e-15)
    np.testing.assert_allclose(jax.jit(lambda mm, x: mm.tcp_poses(x))(m, q), batched, atol=1e-15)
    for bad in (0.0, -1.7, float("nan"), float("inf")):
        with pytest.raises(ValueError, match="height must be a positive number"):
            mmm_model(bad)
    with pytest.raises(ValueError, match="unknown MMM joint group 'tail'"):
        m.group("tail")
    with pytest.raises(ValueError, match="unknown MMM segment 'tail'"):
        m.segment_length("tail")
    with pytest.raises(ValueError, match=r"shape \(\.\.\., 50\)"):
        m.tcp_poses(np.zeros(94))


# ------------------------------------------------------------------------ against the source data


def test_joint_order_and_limits_from_the_xml(shared_data):
    root, nodes = _xml_nodes(shared_data)
    order = next(ns for ns in root.iter("RobotNodeSet") if ns.get("name") == "Joints_Revolute")
    names = [n.get("name") for n in order.iter("Node") if n.get("name") != "root_joint"]
    full = mmm_model(1.8, fingers=True)
    assert list(full.tree.joint_names) == names
    body = mmm_model(1.8)
    assert list(body.tree.joint_names) == [n for n in names if "Finger" not in n]
    for j, n in enumerate(full.tree.joint_names):
        lim = nodes[n].find("Joint").find("limits")
        assert lim.get("units") == "radian"
        assert float(full.tree.lower[j]) == float(lim.get("lo")) and float(
            full.tree.upper[j]
        ) == float(lim.get("hi"))
        ax = nodes[n].find("Joint").find("axis")
        np.testing.assert_array_equal(
            full.tree.axes[full.tree.joint_frame(j)], [float(ax.get(c)) for c in "xyz"]
        )
    for g, js in MMM_JOINT_GROUPS.items():
        assert all(n in nodes for n in js), g


def test_segment_lengths_are_the_xml_fractions(shared_data):
    """The normalised model stores segment offsets in mm of a 1000 mm subject."""
    _, nodes = _xml_nodes(shared_data)

    def offset(name):
        rows = nodes[name].find("Transform").find("Matrix4x4")
        return np.array([float(rows.find(f"row{i}").get("c4")) for i in (1, 2, 3)]) / 1000.0

    m = mmm_model(1.8)
    for seg, node in (
        ("left_upper_arm", "LEsegment_joint"),
        ("left_forearm", "LWsegment_joint"),
        ("right_upper_arm", "REsegment_joint"),
        ("right_forearm", "RWsegment_joint"),
        ("left_thigh", "LKsegment_joint"),
        ("left_shank", "LAsegment_joint"),
    ):
        assert abs(m.segment_length(seg) - 1.8 * np.linalg.norm(offset(node))) < 1e-12, seg


def _scaled(tree, h):
    o = np.asarray(tree.origins).copy()
    o[:, :3, 3] *= h
    return k.KinematicTree(
        origins=o,
        axes=tree.axes,
        lower=tree.lower,
        upper=tree.upper,
        velocity_limits=tree.velocity_limits,
        frame_names=tree.frame_names,
        parents=tree.parents,
        joint_types=tree.joint_types,
        frame_joints=tree.frame_joints,
        joint_names=tree.joint_names,
    )


def test_matches_simox_parse_of_mmm_xml(shared_data):
    """mmm_model(1.8) (from the shipped JSON) == tree_from_simox(mmm.xml) scaled by 1.8: the same
    frames, parents, joint types, axes, limits and origins (which together fix the FK)."""
    parsed = tree_from_simox(
        shared_data / "mmm" / "mmm.xml", sanitize_names=True, include_sensors=True
    )
    prismatic = [
        n for n in parsed.joint_names if parsed.joint_types[parsed.joint_frame(n)] == "prismatic"
    ]
    ref = _scaled(subtree(fix_joints(parsed, [*prismatic, "root_joint"]), "root_joint"), 1.8)
    t = mmm_model(1.8, fingers=True, markers=True).tree
    assert sorted(ref.frame_names) == sorted(t.frame_names)
    worst = 0.0
    for i, f in enumerate(t.frame_names):
        r = ref.frame_index(f)
        parent = None if t.parents[i] < 0 else t.frame_names[t.parents[i]]
        assert parent == (None if ref.parents[r] < 0 else ref.frame_names[ref.parents[r]]), f
        assert t.joint_types[i] == ref.joint_types[r], f
        worst = max(
            worst, float(np.abs(np.asarray(t.origins[i]) - np.asarray(ref.origins[r])).max())
        )
        if t.joint_types[i] != "fixed":
            np.testing.assert_array_equal(t.axes[i], ref.axes[r])
            j, jr = t.frame_joints[i], ref.frame_joints[r]
            assert (float(t.lower[j]), float(t.upper[j])) == (
                float(ref.lower[jr]),
                float(ref.upper[jr]),
            )
    assert worst <= 1e-15


def test_matches_pytorch_kinematics_on_the_reference_urdf(shared_data, monkeypatch):
    """mmm_model(1.8) vs pytorch-kinematics FK of reference_mmm_H1.8_kinematics.urdf (float64).

    The reference writes xyz with 6 decimals (m): where 1.8 x the normalised offset needs more
    (all finger offsets, the right toe's -14.3922 mm), it is off by up to 5e-7 m. Frames whose
    whole chain has exactly representable offsets must agree to 1e-9; the others to the bound
    that rounding allows, and their offsets must differ by no more than that rounding.
    """
    text = (shared_data / "mmm" / "reference_mmm_H1.8_kinematics.urdf").read_text()
    m = mmm_model(1.8, fingers=True)
    t = m.tree
    ref_tree = k.tree_from_urdf(text)
    exact = {}
    for i, f in enumerate(t.frame_names):
        d = np.abs(
            np.asarray(t.origins[i, :3, 3])
            - np.asarray(ref_tree.origins[ref_tree.frame_index(f), :3, 3])
        )
        assert d.max() <= 5e-7 + 1e-12, f  # 6-decimal rounding of the reference
        p = t.parents[i]
        exact[f] = bool(d.max() <= 1e-12) and (p < 0 or exact[t.frame_names[p]])
    chain = pk_chain_float64(text, monkeypatch)
    pk_joints = chain.get_joint_parameter_names()
    assert sorted(pk_joints) == sorted(t.joint_names)
    q = random_q(t, 1000, seed=4)
    ours = np.asarray(FK(t, q))
    ref = pk_fk_all(chain, t.frame_names, q[:, [t.joint_index(n) for n in pk_joints]])
    err = np.abs(ours - ref).max(axis=(0, 2, 3))
    ex = np.array([exact[f] for f in t.frame_names])
    assert err[ex].max() <= 1e-9
    assert err[~ex].max() <= 2e-6
    body = {f for f in t.frame_names if "Finger" not in f} - {"RFx_joint"}
    assert body <= {f for f, e in exact.items() if e}  # arms, TCPs, legs, head: all exact
    for f in (*m.tcp_frames, "LWy_joint", "RWy_joint"):
        assert exact[f]


def test_generator_reproduces_the_shipped_file(shared_data):
    path = MMM_JSON.parents[2] / "tools" / "generate_models.py"
    spec = importlib.util.spec_from_file_location("generate_models", path)
    gen = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(gen)
    assert gen.mmm_json(shared_data) == MMM_JSON.read_text()
    assert math.isclose(gen.mmm_description(shared_data)["frames"][0]["xyz"][2], 0.0)
