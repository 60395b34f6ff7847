"""Skin segmentation of the demonstrator's hand (skills/skin.py, thesis section 3.2.4) on drawn images, and once
on a rendered eye image.

The drawn scenes use the simulator's albedos (sim/scene_config.py, sim/scenes/grasp.toml, sim/params.py) under
its Lambert shader with white light, ``pixel = round(255 * min(albedo * L, 1))``, with a light level ``L`` that
varies over the image between 0.45 (ambient only) and 1.2 (ambient + directional), so that every surface,
the hand included, is seen at every brightness.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

cv2 = pytest.importorskip("cv2")

from skills.hand_map import HandPCA  # noqa: E402
from skills.skin import (  # noqa: E402
    HandDetection,
    SkinModel,
    chroma,
    find_hand,
    fit_skin_model,
    hand_crop,
    open_mask,
    projection_bbox,
    select_hand,
    skin_blobs,
    skin_distance,
    skin_mask,
    skin_model_from_samples,
)

LIGHT = np.linspace(0.45, 1.2, 151)  # ambient .. ambient + directional (sim/world.py LightingConfig)

ALBEDO: dict[str, tuple[float, float, float]] = {
    "floor": (0.35, 0.35, 0.37),
    "table": (0.82, 0.82, 0.80),
    "shirt": (0.16, 0.20, 0.42),
    "skin": (0.87, 0.66, 0.53),
    "hair": (0.15, 0.10, 0.07),
    "small_sphere": (0.90, 0.10, 0.10),
    "large_sphere": (0.95, 0.82, 0.10),
    "box": (0.10, 0.30, 0.90),
    "robot_hand": (0.90, 0.90, 0.86),
    "robot_arm": (0.35, 0.45, 0.60),
    "robot_torso": (0.25, 0.25, 0.27),
    "table_leg": (0.45, 0.45, 0.47),
    "grey_post": (0.75, 0.75, 0.75),
    "hand_marker": (0.0, 1.0, 0.0),
    "elbow_marker": (0.0, 1.0, 1.0),
    "sky": (0.0, 0.0, 0.0),
}
NAMES = list(ALBEDO)
NOT_SKIN = [n for n in NAMES if n != "skin"]


def shade(albedo: tuple[float, float, float], light: np.ndarray | float) -> np.ndarray:
    """8-bit colour(s) of a Lambert surface of ``albedo`` under white light of intensity ``light``."""
    light = np.asarray(light, np.float64)[..., None]
    return np.round(255 * np.minimum(np.asarray(albedo) * light, 1.0)).astype(np.uint8)


def light_field(shape: tuple[int, int], period: float = 90.0) -> np.ndarray:
    """Light level per pixel in [0.45, 1.2], spanning the whole range over every ``period`` pixels."""
    v, u = np.mgrid[: shape[0], : shape[1]].astype(np.float64)
    s = 0.5 + 0.5 * np.sin(2 * np.pi * u / period + 0.7) * np.cos(2 * np.pi * v / (1.3 * period))
    return 0.45 + 0.75 * s


def render(labels: np.ndarray, light: np.ndarray | float | None = None) -> np.ndarray:
    """RGB image of a label image (indices into :data:`NAMES`) under ``light`` (default :func:`light_field`)."""
    light = light_field(labels.shape) if light is None else np.broadcast_to(light, labels.shape)
    albedo = np.array([ALBEDO[n] for n in NAMES])[labels]
    return np.round(255 * np.minimum(albedo * light[..., None], 1.0)).astype(np.uint8)


def draw_hand(labels: np.ndarray, centre: tuple[int, int], scale: float = 1.0, label: int | None = None) -> None:
    """A hand seen from above, palm down, fingers towards -v: a palm, four fingers (gaps of 2 pixels) and a
    thumb to the side; ``centre`` (u, v) is the palm's centre."""
    lab = NAMES.index("skin") if label is None else label
    cu, cv_ = centre
    s = scale
    palm = np.array([[cu - 11 * s, cv_ - 10 * s], [cu + 11 * s, cv_ - 10 * s], [cu + 9 * s, cv_ + 12 * s],
                     [cu - 9 * s, cv_ + 12 * s]], np.int32)
    cv2.fillPoly(labels, [palm], lab)
    for k, length in enumerate((18, 22, 20, 15)):
        x = int(round(cu - 8 * s + k * 5.5 * s))
        cv2.line(labels, (x, int(cv_ - 10 * s)), (x, int(cv_ - (10 + length) * s)), lab, max(2, int(round(3 * s))))
    cv2.line(labels, (int(cu - 10 * s), int(cv_ + 2 * s)), (int(cu - 24 * s), int(cv_ - 8 * s)), lab,
             max(2, int(round(4 * s))))
    # the wrist, into the sleeve
    cv2.rectangle(labels, (int(cu - 6 * s), int(cv_ + 12 * s)), (int(cu + 6 * s), int(cv_ + 18 * s)), lab, -1)


def draw_scene(
    hand_centre: tuple[int, int] = (200, 160),
    under: str = "table",
    canvas: tuple[int, int] = (240, 320),
    hand: bool = True,
    face: bool = True,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """RGB image, the true hand mask and the true all-skin mask of a drawn scene: floor, the demonstrator's
    torso (shirt), head (skin face and neck, hair), one arm in its sleeve ending in the hand (on ``under``:
    table, floor or shirt), the table with the three grasp objects, the robot's arm and white hand."""
    idx = NAMES.index
    lab = np.full(canvas, idx("floor"), np.int32)
    cv2.rectangle(lab, (0, 0), (canvas[1] - 1, 14), idx("sky"), -1)
    cv2.fillPoly(lab, [np.array([[0, 150], [319, 120], [319, 239], [0, 239]], np.int32)], idx("table"))
    cv2.rectangle(lab, (20, 60), (110, 150), idx("shirt"), -1)  # torso
    if face:
        cv2.rectangle(lab, (56, 45), (74, 62), idx("skin"), -1)  # neck
        cv2.circle(lab, (65, 28), 20, idx("skin"), -1)  # face
        cv2.ellipse(lab, (65, 14), (20, 8), 0, 180, 360, idx("hair"), -1)
    # the objects on the table
    cv2.circle(lab, (250, 200), 9, idx("small_sphere"), -1)
    cv2.circle(lab, (150, 195), 22, idx("large_sphere"), -1)
    cv2.rectangle(lab, (280, 140), (305, 175), idx("box"), -1)
    # the robot's arm and white hand, bottom right
    cv2.line(lab, (319, 235), (275, 225), idx("robot_arm"), 14)
    cv2.rectangle(lab, (245, 215), (272, 236), idx("robot_hand"), -1)
    cv2.circle(lab, (262, 225), 4, idx("hand_marker"), -1)
    if under == "floor":
        cv2.rectangle(lab, (hand_centre[0] - 40, hand_centre[1] - 45), (hand_centre[0] + 40, hand_centre[1] + 30),
                      idx("floor"), -1)
    elif under == "shirt":
        cv2.rectangle(lab, (hand_centre[0] - 40, hand_centre[1] - 45), (hand_centre[0] + 40, hand_centre[1] + 30),
                      idx("shirt"), -1)
    # the sleeve from the shoulder to the wrist
    cv2.line(lab, (100, 75), (hand_centre[0], hand_centre[1] + 22), idx("shirt"), 12)
    hand_lab = np.zeros(canvas, np.uint8)
    if hand:
        draw_hand(lab, hand_centre)
        draw_hand(hand_lab, hand_centre, label=255)
    rgb = render(lab)
    return rgb, hand_lab, np.where(lab == idx("skin"), 255, 0).astype(np.uint8)


def rates(mask: np.ndarray, truth: np.ndarray) -> tuple[float, float]:
    m, t = mask > 0, truth > 0
    return float((m & t).sum() / max(m.sum(), 1)), float((m & t).sum() / max(t.sum(), 1))


@pytest.fixture(scope="module")
def model() -> SkinModel:
    rgb, _, _ = draw_scene()
    m = fit_skin_model(rgb)
    assert m is not None
    return m


def expected_feature(albedo: tuple[float, float, float]) -> np.ndarray:
    """The luma-normalised chroma of an unclipped Lambert surface (independent of the light level)."""
    r, g, b = albedo
    y = 0.299 * r + 0.587 * g + 0.114 * b
    return np.array([128 + 128 * 0.713 * (r - y) / y, 128 + 128 * 0.564 * (b - y) / y])


# -------------------------------------------------------------------------------------------- colour feature


def test_luma_normalised_chroma_is_independent_of_the_light_level_raw_chroma_is_not() -> None:
    row = shade(ALBEDO["skin"], LIGHT)[None]
    ycrcb = cv2.cvtColor(row, cv2.COLOR_RGB2YCrCb)[0]
    unclipped = LIGHT * ALBEDO["skin"][0] <= 1.0
    raw, norm = chroma(ycrcb, luma_normalised=False), chroma(ycrcb)
    # white light scales Cr - 128 and Cb - 128 with the light, like Y: raw Cr runs over 17 levels
    assert np.ptp(raw[:, 0]) > 15 and np.ptp(raw[:, 1]) > 15
    # normalised to Y = 128 they stay within the 8-bit rounding (of R, G, B and of Y, Cr, Cb: up to +-0.8 level
    # at the darkest skin, Y = 81) where nothing clips, and within 5 levels with the clipped highlights
    assert np.ptp(norm[unclipped], axis=0).max() < 3.0
    assert np.ptp(norm, axis=0).max() < 5.0
    np.testing.assert_allclose(np.median(norm, axis=0), expected_feature(ALBEDO["skin"]), atol=0.5)


# -------------------------------------------------------------------------------------------- fitting


def test_fit_from_an_image_finds_the_skin_cluster(model: SkinModel) -> None:
    np.testing.assert_allclose(model.mean, expected_feature(ALBEDO["skin"]), atol=1.5)
    # a tight Gaussian: 8-bit rounding and the clipped highlights, a few levels
    assert np.sqrt(np.linalg.eigvalsh(model.cov_array)).max() < 2.5
    assert model.luma_normalised and model.threshold == 3.0


def test_every_skin_shade_passes_and_no_other_scene_colour_does(model: SkinModel) -> None:
    rows = np.stack([shade(ALBEDO[n], LIGHT) for n in NAMES])  # (colours, lights, 3)
    d = skin_distance(rows, model)
    skin = d[NAMES.index("skin")]
    assert np.all(skin <= model.threshold), LIGHT[skin > model.threshold]
    for n in NOT_SKIN:
        dn = d[NAMES.index(n)]
        # far beyond the threshold: measured 22 for the nearest (the robot's hand, then the table), 42 for yellow
        assert dn.min() > 3 * model.threshold, f"{n}: distance {dn.min():.1f} at L {LIGHT[np.argmin(dn)]:.2f}"


def test_skin_model_from_labelled_samples_matches_the_fitted_one(model: SkinModel) -> None:
    rgb, _, skin = draw_scene()
    samples = cv2.cvtColor(rgb, cv2.COLOR_RGB2YCrCb)[skin > 0]
    labelled = skin_model_from_samples(samples)
    np.testing.assert_allclose(labelled.mean, model.mean, atol=1.0)
    p, r = rates(skin_mask(rgb, labelled), skin)
    assert p > 0.99 and r > 0.97
    with pytest.raises(ValueError, match="no skin sample"):
        skin_model_from_samples(np.zeros((10, 3), np.uint8))


def test_fit_is_deterministic() -> None:
    rgb, _, _ = draw_scene()
    a = fit_skin_model(rgb)
    np.random.default_rng(1).random(10)
    cv2.setRNGSeed(12345)
    cv2.kmeans(np.random.default_rng(2).random((50, 2)).astype(np.float32), 3, None,
               (cv2.TERM_CRITERIA_MAX_ITER, 5, 0), 1, cv2.KMEANS_RANDOM_CENTERS)
    b = fit_skin_model(rgb)
    assert a == b
    da, db = find_hand(rgb, a, (200, 150)), find_hand(rgb, b, (200, 150))
    assert da is not None and db is not None and da.bbox == db.bbox
    np.testing.assert_array_equal(da.vector, db.vector)


def test_model_round_trip_and_validation(model: SkinModel) -> None:
    d = json.loads(json.dumps(model.to_dict()))
    assert SkinModel.from_dict(d) == model
    with pytest.raises(ValueError, match="positive definite"):
        SkinModel(mean=(150.0, 110.0), cov=((1.0, 2.0), (2.0, 1.0)))
    with pytest.raises(ValueError, match="threshold"):
        SkinModel(mean=(150.0, 110.0), cov=((1.0, 0.0), (0.0, 1.0)), threshold=0.0)


# -------------------------------------------------------------------------------------------- masks


@pytest.mark.parametrize("under", ["table", "floor", "shirt"])
def test_mask_precision_and_recall_on_drawn_scenes(model: SkinModel, under: str) -> None:
    rgb, hand, skin = draw_scene(under=under)
    mask = skin_mask(rgb, model)
    p, r = rates(mask, skin)
    # measured: precision 1.000, recall 0.997 (1.000 before the opening, which takes 7 pixels of thumb tips and
    # corners)
    assert p >= 0.999, f"precision {p:.4f}"
    assert r >= 0.99, f"recall {r:.4f}"
    _, hr = rates(mask, hand)
    assert hr >= 0.99, f"hand recall {hr:.4f}"


def test_open_mask_removes_specks_keeps_two_pixel_fingers_unshifted() -> None:
    m = np.zeros((40, 40), np.uint8)
    m[10:30, 10:12] = 255  # a 2-pixel-wide finger
    m[5, 30] = m[35, 35] = m[20, 36] = 255  # specks
    m[30:32, 25] = 255  # a 1-pixel line
    opened = open_mask(m, 2)
    expected = np.zeros_like(m)
    expected[10:30, 10:12] = 255
    np.testing.assert_array_equal(opened, expected)
    assert np.array_equal(open_mask(m, 0), m)
    three = open_mask(m, 3)
    assert not three.any()  # a 3 x 3 opening would remove the finger


# -------------------------------------------------------------------------------------------- which skin


def test_select_hand_picks_the_component_near_near_uv_not_the_face(model: SkinModel) -> None:
    rgb, hand, skin = draw_scene()
    mask = skin_mask(rgb, model)
    labels, blobs = skin_blobs(mask, min_area=30)
    assert len(blobs) == 2 and blobs[0].area > blobs[1].area  # face + neck, then the hand
    near = select_hand(mask, near_uv=(250, 200))  # the small sphere, right of the hand
    assert near is not None
    p, r = rates(near, hand)
    assert p == 1.0 and r >= 0.99
    largest = select_hand(mask)  # without a hint: the face, the largest skin blob
    assert largest is not None and largest[32, 65] and not largest[160, 200]
    near_face = select_hand(mask, near_uv=(20, 20))
    assert near_face is not None and near_face[32, 65]
    assert select_hand(mask, near_uv=(250, 200), max_distance=5.0) is None  # too far from the sphere
    assert select_hand(mask, min_area=10_000) is None
    assert select_hand(np.zeros_like(mask)) is None


def test_none_when_there_is_no_skin(model: SkinModel) -> None:
    rgb, _, skin = draw_scene(hand=False, face=False)
    assert not skin.any()
    assert fit_skin_model(rgb) is None  # no cluster near the skin prior
    assert not skin_mask(rgb, model).any()
    assert find_hand(rgb, model) is None
    assert find_hand(rgb, model, near_uv=(200, 160)) is None


# -------------------------------------------------------------------------------------------- box and crop


def test_projection_bbox_ignores_a_few_stray_pixels() -> None:
    m = np.zeros((100, 120), np.uint8)
    m[20:60, 30:70] = 255
    tight = (30, 20, 40, 40)
    assert projection_bbox(m) == tight
    strays = m.copy()
    for u, v in ((5, 5), (110, 90), (100, 30), (50, 95), (71, 40), (72, 41)):
        strays[v, u] = 255
    assert projection_bbox(strays) == tight
    assert projection_bbox(strays, frac=0.0) == (5, 5, 106, 91)  # every pixel counts
    assert projection_bbox(np.zeros_like(m)) is None
    with pytest.raises(ValueError, match="frac"):
        projection_bbox(m, frac=1.0)


def test_projection_bbox_of_the_drawn_hand_is_its_box_within_a_few_pixels(model: SkinModel) -> None:
    rgb, hand, _ = draw_scene()
    det = find_hand(rgb, model, near_uv=(250, 200))
    assert det is not None
    x, y, w, h = cv2.boundingRect(cv2.findNonZero(hand))
    bx, by, bw, bh = det.bbox
    # the thin fingertips and the thumb tip fall below 5 % of the projections' maxima: a few pixels shorter
    assert x <= bx <= x + 4 and y <= by <= y + 4
    assert x + w - 4 <= bx + bw <= x + w and y + h - 2 <= by + bh <= y + h
    assert det.area == int((skin_mask(rgb, model) > 0)[hand > 0].sum())
    vs, us = np.nonzero(hand)
    assert np.hypot(det.centre_uv[0] - us.mean(), det.centre_uv[1] - vs.mean()) < 0.5


def test_crop_vector_is_unit_norm_scale_normalised_and_feeds_the_pca(model: SkinModel) -> None:
    vectors, silhouettes = [], []
    for scale in (1.0, 2.0):
        lab = np.full((240, 320), NAMES.index("table"), np.int32)
        draw_hand(lab, (160, 130), scale)
        rgb = render(lab, 0.9)  # one light level: the grey appearance depends on where the light falls
        det = find_hand(rgb, model, near_uv=(160, 130), size=(32, 32))
        assert isinstance(det, HandDetection)
        assert det.vector.shape == (32 * 32,) and det.vector.dtype == np.float32
        assert np.linalg.norm(det.vector) == pytest.approx(1.0, abs=1e-5)
        assert abs(float(det.vector.mean())) < 1e-5
        mask = select_hand(skin_mask(rgb, model), (160, 130))
        silhouettes.append(hand_crop(rgb, mask, det.bbox, silhouette=True))
        vectors.append(det.vector)
    # the same hand twice as large gives (almost) the same normalised image: measured 0.93 for both (the drawn
    # masks themselves give 0.95, their finger gaps are 2 and 5 pixels wide)
    assert float(vectors[0] @ vectors[1]) > 0.9
    assert float(silhouettes[0] @ silhouettes[1]) > 0.9
    # under one light level the grey appearance is the silhouette; under varying light it is not
    assert float(silhouettes[0] @ vectors[0]) > 0.999
    rgb, _, _ = draw_scene()
    shaded = find_hand(rgb, model, near_uv=(250, 200))
    flat = find_hand(rgb, model, near_uv=(250, 200), silhouette=True)
    assert shaded is not None and flat is not None and shaded.bbox == flat.bbox
    assert float(shaded.vector @ flat.vector) < 0.98
    d = HandDetection.from_dict(json.loads(json.dumps(det.to_dict())))
    assert d.bbox == det.bbox and np.array_equal(d.vector, det.vector)
    pca = HandPCA.fit(np.stack(vectors + silhouettes), n_components=3)
    assert pca.project(det.vector).shape == (3,)


# -------------------------------------------------------------------------------------------- rendered


@pytest.mark.sim
def test_finds_the_demonstrators_hand_in_a_rendered_eye_image() -> None:
    """The grasp scene with the demonstrator playing grasp_carry_release, stopped when its left hand is at the
    small sphere; the robot's head raised from HOME so that the demonstrator's face, neck and both hands are in
    the left eye's view, with the robot's own white hand in front of the demonstrator's. Truth: the renderer's
    segmentation picture (channel 1 = entity id)."""
    pytest.importorskip("sapien")
    from sim import robot as rb
    from sim.body_sim import BodySim, BodySimConfig

    sim = BodySim(BodySimConfig(scene="grasp", demo_script="grasp_carry_release",
                                initial={**rb.HOME, "head_tilt": -0.5, "head_pan": 0.32}))
    try:
        while sim.sim_time < 2.5:  # the script's keyframe at the sphere
            sim.step_control()
        rgb = sim.render_eyes()[0]
        seg = sim.cameras[0].get_picture("Segmentation")[..., 1]
        d = sim.demonstrator
        links = {lk.name: lk.entity.per_scene_id for lk in d.articulation.links}

        def truth(*parts: str) -> np.ndarray:
            return np.isin(seg, [i for n, i in links.items() if any(p in n for p in parts)])

        fingers = ("palm", "thumb", "index", "middle", "ring", "little")
        hands = truth(*fingers)
        left_hand = truth(*(f"demo_l_{p}" for p in fingers))
        skin_links = hands | truth("head", "neck", "forearm")  # the links that carry skin (and hair, shirt)

        cam = np.linalg.inv(sim.link_pose("eye_left_cam"))
        fx, fy, cx, cy = sim.intrinsics

        def project(p: np.ndarray) -> np.ndarray:
            x, y, z = cam[:3, :3] @ p + cam[:3, 3]
            return np.array([cx - fx * y / x, cy - fy * z / x]) - 0.5  # pixel centres at integers

        model = fit_skin_model(rgb)
        assert model is not None
        mask = skin_mask(rgb, model) > 0
        p = (mask & skin_links).sum() / mask.sum()
        r = (mask & hands).sum() / hands.sum()
        # measured: precision 1.000 (no table, floor, object, shirt or robot pixel), recall 0.994
        assert p >= 0.995 and r >= 0.97, f"precision {p:.3f}, recall {r:.3f}"

        sphere_uv = project(sim.world.object_position("small_sphere"))
        det = find_hand(rgb, model, near_uv=sphere_uv)
        assert det is not None
        hand = select_hand(skin_mask(rgb, model), sphere_uv) > 0
        hp = (hand & truth("demo_l_")).sum() / hand.sum()
        hr = (hand & left_hand).sum() / left_hand.sum()
        # measured: 1.000 and 0.977 (the robot's fingers hide the demonstrator's and cut a few off the palm)
        assert hp >= 0.99 and hr >= 0.9, f"hand component precision {hp:.3f}, recall {hr:.3f}"
        print(f"\nrendered eye: skin mask precision {p:.3f} recall {r:.3f}; hand component precision {hp:.3f} "
              f"recall {hr:.3f}, area {det.area} px, bbox {det.bbox}")
        x, y, w, h = det.bbox
        palm_uv = project(d.palm_transform("l")[:3, 3])
        assert x <= palm_uv[0] <= x + w and y <= palm_uv[1] <= y + h, (det.bbox, palm_uv)
        assert 300 < det.area < 3000
        # without the hint the largest skin blob is the face
        face = find_hand(rgb, model)
        assert face is not None and face.bbox[1] == 0 and face.area > det.area
    finally:
        sim.close()
