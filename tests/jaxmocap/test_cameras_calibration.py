"""Stereo calibration files: OpenCV FileStorage YAML round trip, interoperability and errors."""

import cv2
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxmocap import cameras as jc


K1 = np.array([[561.25, 0.0, 318.5], [0.0, 559.75, 241.125], [0.0, 0.0, 1.0]])
K2 = np.array([[548.0, 0.0, 324.0], [0.0, 551.0, 236.0], [0.0, 0.0, 1.0]])
D1 = np.array([-0.2512345678901234, 0.0812, 8.1e-4, -4.3e-4, -0.0123])
D2 = np.array([-0.24, 0.07, 6e-4, -3e-4, -0.01, 0.012, -0.006, 0.0015])
R = cv2.Rodrigues(np.array([0.0123, -0.0871, 0.0042]))[0]
T = np.array([-0.0901234567890123, 0.0021, 0.0037])


def make_rig():
    return jc.StereoRig.from_extrinsics(K1, D1, K2, D2, R, T, width=640, height=480)


def write_cv(path, **fields):
    """Write fields with cv2.FileStorage directly (as an OpenCV calibration tool would)."""
    fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_WRITE)
    for name, value in fields.items():
        fs.write(name, value)
    fs.release()


def opencv_fields(**override):
    fields = dict(
        image_width=640, image_height=480, K1=K1, D1=D1[None, :], K2=K2, D2=D2[None, :], R=R,
        T=T[:, None],
    )
    fields.update(override)
    return {k: v for k, v in fields.items() if v is not None}


def test_round_trip_is_exact(tmp_path):
    path = tmp_path / "calib.yaml"
    rig = make_rig()
    assert jc.write_stereo_calibration(path, rig) == path
    back = jc.read_stereo_calibration(path)
    for a, b in zip(jax.tree.leaves(rig), jax.tree.leaves(back)):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
    assert back.left.image_size == (640, 480) and back.right.image_size == (640, 480)
    # the rig read back works under jit and vmap like the original
    X = jnp.array([[0.1, -0.05, 1.2], [0.3, 0.2, 2.5]])
    xl = jax.vmap(lambda p: jc.project(back.left, p).pixels)(X)
    xr = jax.jit(lambda r, p: jc.project(r.right, p).pixels)(back, X)
    np.testing.assert_allclose(np.asarray(jax.jit(jc.triangulate)(back, xl, xr)), X, atol=1e-9)


def test_file_is_readable_by_cv2_filestorage(tmp_path):
    path = tmp_path / "calib.yml"
    jc.write_stereo_calibration(path, make_rig())
    fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_READ)
    assert fs.getNode("image_width").isInt() and int(fs.getNode("image_width").real()) == 640
    assert int(fs.getNode("image_height").real()) == 480
    np.testing.assert_array_equal(fs.getNode("K1").mat(), K1)
    np.testing.assert_array_equal(fs.getNode("K2").mat(), K2)
    np.testing.assert_array_equal(fs.getNode("D1").mat(), D1[None, :])
    np.testing.assert_array_equal(fs.getNode("D2").mat(), D2[None, :])
    np.testing.assert_array_equal(fs.getNode("R").mat(), R)
    np.testing.assert_array_equal(fs.getNode("T").mat(), T[:, None])
    fs.release()


def test_reads_file_written_by_opencv(tmp_path):
    """Column distortion vectors, a 4-coefficient D, a plain YAML sequence and extra fields."""
    path = tmp_path / "from_opencv.yaml"
    write_cv(
        path, **opencv_fields(D1=D1[:4, None], E=np.eye(3), F=np.eye(3), P1=np.zeros((3, 4))),
        rms=0.21,
    )
    rig = jc.read_stereo_calibration(path)
    np.testing.assert_array_equal(np.asarray(rig.left.distortion), D1[:4])
    np.testing.assert_array_equal(np.asarray(rig.right.distortion), D2)
    R_got, T_got = jc.stereo_extrinsics(rig)
    np.testing.assert_array_equal(np.asarray(R_got), R)
    np.testing.assert_array_equal(np.asarray(T_got), T)

    seq = tmp_path / "seq.yaml"
    text = path.read_text()
    start = text.index("D2:")
    end = text.index("R: !!opencv-matrix")
    as_sequence = "D2: [ " + ", ".join(repr(float(v)) for v in D2) + " ]\n"
    seq.write_text(text[:start] + as_sequence + text[end:])
    np.testing.assert_array_equal(np.asarray(jc.read_stereo_calibration(seq).right.distortion), D2)


def test_stereo_calibrate_convention(tmp_path):
    """cv2.stereoCalibrate's (R, T), written by cv2.FileStorage, read back as our extrinsics."""
    rig = make_rig()
    rng = np.random.default_rng(0)
    grid = np.stack(np.meshgrid(np.arange(9), np.arange(6)), -1).reshape(-1, 2) * 0.03
    board = np.concatenate([grid, np.zeros((len(grid), 1))], 1)
    obj, img_l, img_r = [], [], []
    for _ in range(4):
        R_b = cv2.Rodrigues(rng.normal(size=3) * 0.25)[0]
        X = board @ R_b.T + np.array([-0.1, -0.08, 0.9]) + rng.normal(size=3) * 0.05
        obj.append(board.astype(np.float32))
        img_l.append(np.asarray(jc.project(rig.left, X).pixels, dtype=np.float32)[:, None])
        img_r.append(np.asarray(jc.project(rig.right, X).pixels, dtype=np.float32)[:, None])
    out = cv2.stereoCalibrate(
        obj, img_l, img_r, K1, np.r_[D1, 0, 0, 0], K2, D2, (640, 480),
        flags=cv2.CALIB_FIX_INTRINSIC | cv2.CALIB_RATIONAL_MODEL,
    )
    R_cv, T_cv = out[5], out[6]
    path = tmp_path / "stereo_calibrate.yaml"
    write_cv(path, **opencv_fields(R=R_cv, T=T_cv))
    R_got, T_got = jc.stereo_extrinsics(jc.read_stereo_calibration(path))
    # float32 pixels (OpenCV's input type) limit the recovered pose to ~1e-6
    np.testing.assert_allclose(np.asarray(R_got), R, atol=2e-6)
    np.testing.assert_allclose(np.asarray(T_got), T, atol=2e-6)


def test_never_overwrites_without_permission(tmp_path):
    path = tmp_path / "calib.yaml"
    path.write_text("precious user data\n")
    with pytest.raises(FileExistsError, match=r"calib\.yaml exists; pass overwrite=True"):
        jc.write_stereo_calibration(path, make_rig())
    assert path.read_text() == "precious user data\n"
    jc.write_stereo_calibration(path, make_rig(), overwrite=True)
    np.testing.assert_array_equal(np.asarray(jc.read_stereo_calibration(path).left.K), K1)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["calib.yaml"]  # no temporary left


def test_write_errors(tmp_path):
    with pytest.raises(FileNotFoundError, match="folder .* does not exist"):
        jc.write_stereo_calibration(tmp_path / "missing" / "calib.yaml", make_rig())
    with pytest.raises(ValueError, match="must end in one of"):
        jc.write_stereo_calibration(tmp_path / "calib.txt", make_rig())
    small = jc.Camera(K2, D2, width=320, height=240, R_cam_from_world=R, t_cam_from_world=T)
    mixed = jc.StereoRig(left=make_rig().left, right=small)
    with pytest.raises(ValueError, match="share one image size"):
        jc.write_stereo_calibration(tmp_path / "mixed.yaml", mixed)
    bad = jc.StereoRig.from_extrinsics(K1, D1, K2, D2 * np.nan, R, T, width=640, height=480)
    with pytest.raises(ValueError, match="field 'D2' holds non-finite values"):
        jc.write_stereo_calibration(tmp_path / "nan.yaml", bad)
    assert not any(tmp_path.iterdir())


def test_missing_file(tmp_path):
    with pytest.raises(FileNotFoundError, match=r"calibration file not found: .*nope\.yaml"):
        jc.read_stereo_calibration(tmp_path / "nope.yaml")
    with pytest.raises(ValueError, match="not a file"):
        jc.read_stereo_calibration(tmp_path)


@pytest.mark.parametrize("field", jc.CALIBRATION_FIELDS)
def test_missing_field_names_field_and_file(tmp_path, field):
    path = tmp_path / f"no_{field}.yaml"
    write_cv(path, **opencv_fields(**{field: None}))
    with pytest.raises(ValueError, match=rf"no_{field}\.yaml: missing field '{field}'"):
        jc.read_stereo_calibration(path)


@pytest.mark.parametrize(
    "field, value, message",
    [
        ("K1", np.eye(3, 4), r"'K1' must be a 3x3 camera matrix; got shape \(3, 4\)"),
        ("K2", np.array([[500.0, 1.0, 320], [0, 500, 240], [0, 0, 1]]), "'K2' must have the form"),
        ("K1", np.diag([-500.0, 500.0, 1.0]), "'K1' must have positive focal lengths"),
        ("D1", np.zeros((1, 6)), "'D1' must hold 4, 5 or 8 distortion coefficients"),
        ("D2", np.zeros((2, 4)), r"'D2' must be a 1xN or Nx1 vector; got shape \(2, 4\)"),
        ("R", np.eye(2), r"'R' must be a 3x3 rotation matrix; got shape \(2, 2\)"),
        ("R", np.diag([1.0, 1.0, -1.0]), "'R' is not a rotation matrix"),
        ("R", np.eye(3) * 1.01, "'R' is not a rotation matrix"),
        ("T", np.zeros((4, 1)), r"'T' must be a 3x1 translation; got shape \(4, 1\)"),
        ("T", np.array([[-90.0], [0.0], [0.0]]), "'T' has norm 90 m; .* millimetres"),
        ("K1", "hello", "'K1' must be a matrix"),
        ("image_width", -640, "'image_width' must be a positive integer"),
        ("image_height", 480.5, "'image_height' must be a positive integer"),
        ("image_width", "640", "'image_width' must be a positive integer"),
    ],
)
def test_bad_field_values(tmp_path, field, value, message):
    path = tmp_path / "bad.yaml"
    write_cv(path, **opencv_fields(**{field: value}))
    with pytest.raises(ValueError, match=rf"bad\.yaml: field {message}"):
        jc.read_stereo_calibration(path)


@pytest.mark.parametrize("field, bad", [("K2", np.nan), ("T", np.inf), ("D1", -np.inf)])
def test_non_finite_values(tmp_path, field, bad):
    path = tmp_path / "nonfinite.yaml"
    value = opencv_fields()[field].astype(np.float64).copy()
    value.flat[0] = bad
    write_cv(path, **opencv_fields(**{field: value}))
    with pytest.raises(ValueError, match=rf"nonfinite\.yaml: field '{field}' holds non-finite"):
        jc.read_stereo_calibration(path)


def test_millimetre_file_with_t_scale(tmp_path):
    path = tmp_path / "mm.yaml"
    write_cv(path, **opencv_fields(T=T[:, None] * 1000.0))
    _, T_got = jc.stereo_extrinsics(jc.read_stereo_calibration(path, t_scale=1e-3))
    np.testing.assert_allclose(np.asarray(T_got), T, rtol=1e-15)


@pytest.mark.parametrize("content", ["K1: [1, 2\n  :: !!", "", "\x00\x01{{{"])
def test_unreadable_file(tmp_path, content):
    path = tmp_path / "broken.yaml"
    path.write_text(content)
    with pytest.raises(ValueError, match=r"broken\.yaml: not a readable OpenCV FileStorage file"):
        jc.read_stereo_calibration(path)


def test_rig_without_distortion_round_trips(tmp_path):
    """A rig with no distortion coefficients writes D as 5 zeros (OpenCV cannot read an empty
    matrix back) and reads back with identical projections."""
    import jax.numpy as jnp

    from jaxmocap.cameras import armar_head_rig, project, read_stereo_calibration, write_stereo_calibration

    rig = armar_head_rig()
    write_stereo_calibration(tmp_path / "c.yaml", rig, extra={"fps": 30.0})
    back = read_stereo_calibration(tmp_path / "c.yaml")
    pts = jnp.array([[0.1, -0.2, 2.0], [0.5, 0.3, 1.5]])
    np.testing.assert_allclose(project(back.right, pts).pixels, project(rig.right, pts).pixels, atol=1e-9)
    fs = cv2.FileStorage(str(tmp_path / "c.yaml"), cv2.FILE_STORAGE_READ)
    assert fs.getNode("fps").real() == 30.0
    fs.release()
    with pytest.raises(ValueError, match="reserved"):
        write_stereo_calibration(tmp_path / "d.yaml", rig, extra={"K1": 1.0})
