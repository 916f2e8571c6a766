"""Image pipeline against OpenCV: cvtColor (HSV, grey), inRange, dilate, Sobel, magnitude, integral.

The references are OpenCV's own functions on the same uint8 images: synthetic "real-looking"
images (textured clutter, anti-aliased skin and shirt shapes, blur, sensor noise) and frames of
the scene generator (a rendered person in a cluttered room). Every public function is also run
under jit and vmap, and the stereo pipeline inside lax.scan.
"""

import cv2
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxmocap import images as ji


SKIN_RGB = (205, 150, 115)
SHIRT_RGB = (36, 68, 160)


def cluttered_image(seed: int, h: int = 240, w: int = 320) -> np.ndarray:
    """Textured clutter with a shirt-coloured torso, skin-coloured head and hands, blur, noise."""
    rng = np.random.default_rng(seed)
    img = cv2.GaussianBlur((rng.random((h, w, 3)) * 255).astype(np.uint8), (0, 0), 2.0)
    for _ in range(25):
        c = tuple(int(x) for x in rng.integers(0, 256, 3))
        x0, x1 = sorted(rng.integers(0, w, 2))
        y0, y1 = sorted(rng.integers(0, h, 2))
        if rng.random() < 0.5:
            cv2.rectangle(img, (int(x0), int(y0)), (int(x1), int(y1)), c, -1)
        else:
            cv2.line(
                img, (int(x0), int(y0)), (int(x1), int(y1)), c, int(rng.integers(1, 5)), cv2.LINE_AA
            )
    s = w / 320
    torso = np.array([[125, 100], [195, 100], [210, 240], [110, 240]]) * s
    cv2.fillPoly(img, [torso.astype(np.int32)], SHIRT_RGB, cv2.LINE_AA)
    for x, y, r in ((160, 70, 22), (100, 150, 9), (222, 160, 9)):
        cv2.circle(img, (int(x * s), int(y * s)), int(r * s), SKIN_RGB, -1, cv2.LINE_AA)
    img = cv2.GaussianBlur(img, (0, 0), 0.7)
    return np.clip(img + rng.normal(0, 3, img.shape), 0, 255).astype(np.uint8)


def all_colours(part: int, parts: int = 4) -> np.ndarray:
    """A slice of all 2^24 RGB colours as an image."""
    n = (1 << 24) // parts
    a = np.arange(part * n, (part + 1) * n, dtype=np.uint32)
    rgb = np.stack([(a >> 16) & 255, (a >> 8) & 255, a & 255], -1).astype(np.uint8)
    return rgb.reshape(1024, -1, 3)


def cv_in_model(hsv: np.ndarray, model: ji.ColourModel) -> np.ndarray:
    """cv2.inRange, with a wrapped hue interval as the union of two inRange calls."""
    lo, hi = np.asarray(model.lower), np.asarray(model.upper)
    if lo[0] <= hi[0]:
        return cv2.inRange(hsv, tuple(int(v) for v in lo), tuple(int(v) for v in hi)) > 0
    a = cv2.inRange(hsv, (int(lo[0]), int(lo[1]), int(lo[2])), (179, int(hi[1]), int(hi[2])))
    b = cv2.inRange(hsv, (0, int(lo[1]), int(lo[2])), (int(hi[0]), int(hi[1]), int(hi[2])))
    return (a | b) > 0


def cv_pipeline(img: np.ndarray, pipe: ji.ImagePipeline):
    """The pipeline written with OpenCV calls (the reference)."""
    hsv = cv2.cvtColor(img, cv2.COLOR_RGB2HSV)
    skin = cv_in_model(hsv, pipe.skin)
    shirt = cv_in_model(hsv, pipe.shirt)
    k = pipe.dilation
    figure = cv2.dilate(shirt.astype(np.uint8), np.ones((k, k), np.uint8)) > 0
    gray = cv2.cvtColor(img, cv2.COLOR_RGB2GRAY)
    mag = cv2.magnitude(cv2.Sobel(gray, cv2.CV_32F, 1, 0), cv2.Sobel(gray, cv2.CV_32F, 0, 1))
    grad = np.where(figure, np.minimum(mag / float(pipe.gradient_saturation), 1.0), 0.0).astype(np.float32)
    if pipe.edge_blur > 0:
        grad = np.minimum(cv2.GaussianBlur(grad, (0, 0), pipe.edge_blur) * float(pipe.edge_gain), 1.0)
    return skin, shirt, grad.astype(np.float32)


@pytest.fixture(scope="module")
def rendered_frames():
    """Two stereo frames of the scene generator (mild mismatch, skin-like distractors)."""
    scene = pytest.importorskip("jaxmocap.scene")
    cfg = scene.SceneConfig(mismatch="mild", seed=3, distractors=True)
    sc = scene.make_scene("builtin:wave", cfg, num_frames=12)
    return [sc.frame(k) for k in (0, 11)], sc.colours


# ----------------------------------------------------------------------------- colour


@pytest.mark.parametrize("part", range(4))
def test_hsv_and_gray_match_opencv_on_every_colour(part):
    img = all_colours(part)
    hsv = np.asarray(jax.jit(ji.rgb_to_hsv)(img))
    np.testing.assert_array_equal(hsv, cv2.cvtColor(img, cv2.COLOR_RGB2HSV))
    np.testing.assert_array_equal(ji.rgb_to_hsv_numpy(img), cv2.cvtColor(img, cv2.COLOR_RGB2HSV))
    gray = np.asarray(jax.jit(ji.rgb_to_gray)(img)).astype(int)
    ref = cv2.cvtColor(img, cv2.COLOR_RGB2GRAY).astype(int)
    # OpenCV 5 arithmetic is reproduced exactly; other versions round differently in places
    assert np.max(np.abs(gray - ref)) <= 1 and np.mean(gray == ref) >= 0.995
    if cv2.__version__.startswith("5"):
        np.testing.assert_array_equal(gray, ref)


def test_planes_and_masks_equal_stacked_forms():
    img = cluttered_image(0)
    h, s, v = ji.hsv_planes(jnp.asarray(img))
    np.testing.assert_array_equal(np.stack([h, s, v], -1), cv2.cvtColor(img, cv2.COLOR_RGB2HSV))
    model = ji.default_skin_model()
    np.testing.assert_array_equal(
        ji.mask_from_planes(h, s, v, model), ji.colour_mask(ji.rgb_to_hsv(img), model)
    )


@pytest.mark.parametrize(
    "model",
    [
        ji.default_skin_model(),  # hue wraps through red
        ji.colour_model_from_rgb(SHIRT_RGB),
        ji.skin_model_from_rgb(SKIN_RGB),
        ji.ColourModel((0, 0, 200), (179, 40, 255)),  # whites
    ],
    ids=["default_skin", "shirt", "skin_rgb", "white"],
)
@pytest.mark.parametrize("seed", [0, 1])
def test_colour_mask_matches_inrange(model, seed):
    img = cluttered_image(seed)
    hsv = cv2.cvtColor(img, cv2.COLOR_RGB2HSV)
    ours = np.asarray(jax.jit(ji.colour_mask)(hsv, model))
    ref = cv_in_model(hsv, model)
    assert np.mean(ours == ref) >= 0.995
    np.testing.assert_array_equal(ours, ref)  # exact, in fact


def test_colour_mask_on_rendered_frames(rendered_frames):
    frames, colours = rendered_frames
    models = (
        ji.skin_model_from_rgb(colours["skin"]),
        ji.colour_model_from_rgb(colours["shirt"]),
        ji.default_skin_model(),
    )
    for model in models:
        for left, right in frames:
            for img in (left, right):
                hsv = cv2.cvtColor(img, cv2.COLOR_RGB2HSV)
                np.testing.assert_array_equal(ji.colour_mask(hsv, model), cv_in_model(hsv, model))


def test_colour_models_find_their_colours():
    img = cluttered_image(2)
    skin = np.asarray(ji.colour_mask(ji.rgb_to_hsv(img), ji.skin_model_from_rgb(SKIN_RGB)))
    # centre of the head disc and of both hands are skin; the shirt is not
    assert skin[70, 160] and skin[150, 100] and skin[160, 222]
    assert not skin[180, 160]
    shirt = np.asarray(ji.colour_mask(ji.rgb_to_hsv(img), ji.colour_model_from_rgb(SHIRT_RGB)))
    assert shirt[180, 160] and not shirt[70, 160]


def test_learn_colour_model_from_region():
    img = cluttered_image(3)
    model = ji.learn_colour_model(img, (140, 150, 40, 60))  # inside the torso
    mask = np.asarray(ji.colour_mask(ji.rgb_to_hsv(img), model))
    assert mask[150:210, 140:180].mean() >= 0.99
    # the learned box holds the shirt colour and not the skin colour
    for rgb, inside in ((SHIRT_RGB, True), (SKIN_RGB, False)):
        hsv = ji.rgb_to_hsv_numpy(np.array([[rgb]], np.uint8))
        assert bool(ji.colour_mask(hsv, model)[0, 0]) == inside
    # the same from a boolean mask
    region = np.zeros(img.shape[:2], bool)
    region[150:210, 140:180] = True
    model2 = ji.learn_colour_model(img, region)
    np.testing.assert_array_equal(model2.lower, model.lower)
    np.testing.assert_array_equal(model2.upper, model.upper)


def test_learned_red_model_wraps_hue():
    rng = np.random.default_rng(0)
    img = np.zeros((40, 40, 3), np.uint8)
    # reds on both sides of hue 0
    img[:, :20] = (200, 30, 45)
    img[:, 20:] = (200, 45, 30)
    img = np.clip(img + rng.normal(0, 2, img.shape), 0, 255).astype(np.uint8)
    model = ji.learn_colour_model(img, (0, 0, 40, 40))
    assert int(model.lower[0]) > int(model.upper[0])  # wraps through 0
    assert np.asarray(ji.colour_mask(ji.rgb_to_hsv(img), model)).mean() >= 0.99
    grey = ji.learn_colour_model(np.full((20, 20, 3), 128, np.uint8), (0, 0, 20, 20))
    assert (int(grey.lower[0]), int(grey.upper[0])) == (0, 179)  # no hue for a grey


def test_colour_model_bad_input():
    with pytest.raises(ValueError, match="out of range"):
        ji.ColourModel((0, 0, 0), (180, 255, 255))
    with pytest.raises(ValueError, match="lower <= upper"):
        ji.ColourModel((0, 200, 0), (10, 100, 255))
    with pytest.raises(ValueError, match=r"\(h, s, v\) triples"):
        ji.ColourModel((0, 0), (1, 1))
    with pytest.raises(ValueError, match="three values"):
        ji.colour_model_from_rgb((300, 0, 0))
    img = cluttered_image(0)
    with pytest.raises(ValueError, match="not inside"):
        ji.learn_colour_model(img, (300, 200, 50, 50))
    with pytest.raises(ValueError, match="at least 10"):
        ji.learn_colour_model(img, (0, 0, 3, 3))
    with pytest.raises(ValueError, match=r"region mask must have shape \(240, 320\)"):
        ji.learn_colour_model(img, np.zeros((5, 5), bool))
    with pytest.raises(ValueError, match="boolean mask"):
        ji.learn_colour_model(img, (1, 2, 3))


# ----------------------------------------------------------------------------- filters


@pytest.mark.parametrize("size", [1, 3, 9, 15])
@pytest.mark.parametrize("dtype", ["bool", "uint8", "float32"])
def test_dilate_matches_opencv(size, dtype):
    rng = np.random.default_rng(size)
    if dtype == "bool":
        x = rng.random((97, 131)) > 0.97
        ref = cv2.dilate(x.astype(np.uint8), np.ones((size, size), np.uint8)) > 0
    elif dtype == "uint8":
        x = rng.integers(0, 256, (97, 131), dtype=np.uint8)
        ref = cv2.dilate(x, np.ones((size, size), np.uint8))
    else:
        x = rng.normal(size=(97, 131)).astype(np.float32)
        ref = cv2.dilate(x, np.ones((size, size), np.uint8))
    ours = np.asarray(jax.jit(ji.dilate, static_argnums=1)(x, size))
    assert ours.dtype == x.dtype
    np.testing.assert_array_equal(ours, ref)


def test_sobel_and_magnitude_match_opencv():
    for seed in range(3):
        gray = cv2.cvtColor(cluttered_image(seed), cv2.COLOR_RGB2GRAY)
        gx, gy = jax.jit(ji.sobel)(gray)
        rx = cv2.Sobel(gray, cv2.CV_32F, 1, 0)  # BORDER_REFLECT_101 by default
        ry = cv2.Sobel(gray, cv2.CV_32F, 0, 1)
        np.testing.assert_array_equal(gx, rx)
        np.testing.assert_array_equal(gy, ry)
        mag = np.asarray(jax.jit(ji.gradient_magnitude)(gray))
        np.testing.assert_allclose(mag, cv2.magnitude(rx, ry), rtol=1e-6, atol=1e-4)
    # extreme values: a 0/255 checkerboard reaches |g| = 1020 without overflow
    board = (np.indices((16, 16)).sum(0) % 2 * 255).astype(np.uint8)
    np.testing.assert_array_equal(ji.sobel(board)[0], cv2.Sobel(board, cv2.CV_32F, 1, 0))


def test_gaussian_blur_matches_opencv():
    rng = np.random.default_rng(1)
    img = rng.random((37, 52)).astype(np.float32)
    for sigma in (0.8, 1.5, 2.5):
        ours = np.asarray(jax.jit(ji.gaussian_blur, static_argnums=1)(img, sigma))
        np.testing.assert_allclose(ours, cv2.GaussianBlur(img, (0, 0), sigma), atol=1.5e-4)  # fixed point
    with pytest.raises(ValueError, match="sigma"):
        ji.gaussian_blur(img, 0.0)
    with pytest.raises(ValueError, match="too small"):
        ji.gaussian_blur(img[:5], 2.5)
    with pytest.raises(ValueError, match="edge_blur"):
        ji.ImagePipeline(ji.colour_model_from_rgb(SHIRT_RGB), edge_blur=-1.0)


def test_integral_image_matches_opencv():
    rng = np.random.default_rng(0)
    m = rng.random((61, 83)) > 0.6
    np.testing.assert_array_equal(ji.integral_image(m), cv2.integral(m.astype(np.uint8)))


# ----------------------------------------------------------------------------- pipeline


def _compare(img, pipe):
    feats = jax.jit(ji.process_image)(pipe, img)
    skin, shirt, grad = cv_pipeline(img, pipe)
    assert np.mean(np.asarray(feats.skin) == skin) >= 0.995
    assert np.mean(np.asarray(feats.shirt) == shirt) >= 0.995
    # the blur is in fixed point (1 / 2^14 per value and weight, times the gain)
    np.testing.assert_allclose(np.asarray(feats.gradient), grad, atol=6e-4)
    # without the blur the gradient map is OpenCV's Sobel to float rounding
    sharp = ji.ImagePipeline(pipe.shirt, pipe.skin, gradient_saturation=float(pipe.gradient_saturation),
                             min_contrast=float(pipe.min_contrast), dilation=pipe.dilation, edge_blur=0.0)
    _, _, grad_sharp = cv_pipeline(img, sharp)
    np.testing.assert_allclose(np.asarray(jax.jit(ji.process_image)(sharp, img).gradient), grad_sharp, atol=1e-6)
    assert feats.gradient.dtype == jnp.float32 and bool(feats.valid)
    # the grey image the blob tracker matches is cvtColor's, exactly
    np.testing.assert_array_equal(np.asarray(feats.gray), cv2.cvtColor(img, cv2.COLOR_RGB2GRAY))
    return feats


def test_pipeline_matches_opencv_on_synthetic_images():
    pipe = ji.ImagePipeline.from_shirt_colour(SHIRT_RGB, skin=ji.skin_model_from_rgb(SKIN_RGB))
    for seed in range(3):
        feats = _compare(cluttered_image(seed), pipe)
        g = np.asarray(feats.gradient)
        assert g.min() >= 0.0 and g.max() <= 1.0 and g.max() > 0.5
        # edges survive only on the figure (the dilated shirt mask), and do survive there
        img = cluttered_image(seed)
        shirt = cv_in_model(cv2.cvtColor(img, cv2.COLOR_RGB2HSV), pipe.shirt).astype(np.uint8)
        figure = cv2.dilate(shirt, np.ones((9, 9), np.uint8)) > 0
        assert g[figure].max() > 0.5
        # the smoothing spreads them by at most the Gaussian's half-width
        near = cv2.dilate(figure.astype(np.uint8), np.ones((2 * 10 + 1,) * 2, np.uint8)) > 0
        assert np.all(g[~near] == 0.0)


def test_pipeline_matches_opencv_on_rendered_frames(rendered_frames):
    frames, colours = rendered_frames
    pipe = ji.ImagePipeline.from_shirt_colour(
        colours["shirt"], skin=ji.skin_model_from_rgb(colours["skin"])
    )
    for left, right in frames:
        for img in (left, right):
            feats = _compare(img, pipe)
            assert 0.001 < float(np.mean(feats.skin)) < 0.2


def test_stereo_vmap_scan_and_sequence_vmap_agree():
    pipe = ji.ImagePipeline.from_shirt_colour(SHIRT_RGB)
    lefts = np.stack([cluttered_image(s) for s in range(3)])
    rights = np.stack([cluttered_image(s + 10) for s in range(3)])
    stereo = jax.jit(ji.process_stereo)
    seq = jax.jit(jax.vmap(ji.process_stereo, in_axes=(None, 0, 0)))(pipe, lefts, rights)

    def body(carry, lr):
        return carry, ji.process_stereo(pipe, lr[0], lr[1])

    _, scanned = jax.jit(lambda a, b: jax.lax.scan(body, 0, (a, b)))(lefts, rights)
    for t in range(3):
        one = stereo(pipe, lefts[t], rights[t])
        for c, img in enumerate((lefts[t], rights[t])):
            single = ji.process_image(pipe, img)
            for field in ("skin", "shirt", "gradient", "valid"):
                a = np.asarray(getattr(single, field))
                np.testing.assert_array_equal(np.asarray(getattr(one, field))[c], a)
                np.testing.assert_array_equal(np.asarray(getattr(seq, field))[t, c], a)
                np.testing.assert_array_equal(np.asarray(getattr(scanned, field))[t, c], a)
    assert seq.skin.shape == (3, 2, 240, 320) and seq.valid.shape == (3, 2)


def test_a_scan_over_a_sequence_reads_each_frame_once_into_its_own_buffer():
    # fused into the colour loop, the slice of the frame out of the sequence made that loop 2.6x
    # slower: the only loops that read the whole sequence may copy the frame out (or read the
    # loop's trip-count probe), never compute from it
    import re

    pipe = ji.ImagePipeline.from_shirt_colour(SHIRT_RGB)
    lefts = np.stack([cluttered_image(s) for s in range(3)])
    rights = np.stack([cluttered_image(s + 10) for s in range(3)])

    def body(carry, lr):
        f = ji.process_stereo(pipe, lr[0], lr[1])
        return carry + jnp.sum(f.gradient) + jnp.sum(f.skin) + jnp.sum(f.shirt), None

    hlo = jax.jit(lambda a, b: jax.lax.scan(body, 0.0, (a, b))[0]).lower(lefts, rights).compile().as_text()
    seq = r"u8\[3,240,320,3\]"
    readers = [m.group(1) for m in re.finditer(r"^%fused_computation\S* \(([^\n]*)\{$", hlo, re.M)
               if re.search(seq, m.group(1).split("->")[0])]  # fmt: skip
    assert readers, "no fused loop reads the sequence: the test no longer sees the program"
    outputs = sorted({r.split("->")[1].strip() for r in readers})
    assert set(outputs) <= {"u8[240,320,3]", "u8[]", "s32[]", "pred[]"}, outputs


def test_colour_models_are_data_not_recompiled():
    """Swapping a colour model (same shapes) reuses the compiled pipeline."""
    f = jax.jit(ji.process_image)
    img = cluttered_image(4)
    f(ji.ImagePipeline.from_shirt_colour(SHIRT_RGB), img)
    n = f._cache_size()
    out = f(ji.ImagePipeline.from_shirt_colour((150, 30, 40)), img)
    assert f._cache_size() == n
    hsv = cv2.cvtColor(img, cv2.COLOR_RGB2HSV)
    np.testing.assert_array_equal(
        out.shirt, cv_in_model(hsv, ji.colour_model_from_rgb((150, 30, 40)))
    )


def test_pipeline_bad_input_and_blank_frames():
    pipe = ji.ImagePipeline.from_shirt_colour(SHIRT_RGB)
    img = cluttered_image(0)
    with pytest.raises(ValueError, match="uint8"):
        ji.process_image(pipe, img.astype(np.float32))
    with pytest.raises(ValueError, match=r"\(H, W, 3\)"):
        ji.process_image(pipe, img[..., :2])
    with pytest.raises(ValueError, match=r"\(H, W, 3\)"):
        ji.process_image(pipe, img[..., 0])
    with pytest.raises(ValueError, match="same size"):
        ji.process_stereo(pipe, img, img[:-1])
    with pytest.raises(ValueError, match="right image"):
        ji.process_stereo(pipe, img, img.astype(np.int16))
    with pytest.raises(ValueError, match="odd"):
        ji.ImagePipeline(ji.colour_model_from_rgb(SHIRT_RGB), dilation=4)
    with pytest.raises(ValueError, match="ColourModel"):
        ji.ImagePipeline((1, 2, 3))
    with pytest.raises(ValueError, match="gradient_saturation"):
        ji.ImagePipeline(ji.colour_model_from_rgb(SHIRT_RGB), gradient_saturation=float("nan"))
    for blank in (np.zeros_like(img), np.full_like(img, 255), np.full_like(img, 128)):
        f = jax.jit(ji.process_stereo)(pipe, blank, img)
        assert not bool(f.valid[0]) and bool(f.valid[1])
        assert np.all(np.asarray(f.gradient[0]) == 0.0)
        assert np.all(np.isfinite(np.asarray(f.gradient)))
    black = ji.process_image(pipe, np.zeros_like(img))
    assert not np.any(black.skin) and not np.any(black.shirt)
