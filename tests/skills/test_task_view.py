"""skills.task_view: the blocks and the demonstrator's hand triangulated from both eyes (section 4.2, step 1)."""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
import pytest

from skills import skin, task_view
from tests import head_model

CAMERA = (277.0, 277.0, 160.0, 120.0)
ANGLES = (0.45, -1.0, 0.05, 0.05)
HEAD = task_view.HeadGeometry()


def project(p: np.ndarray, eye: str, angles=ANGLES, camera=CAMERA, head=HEAD) -> tuple[float, float]:
    """The innate head model's pixel of head-base point ``p`` in one eye (:func:`tests.head_model.project`)."""
    return head_model.project(p, eye, angles, camera, head)


@dataclass
class Blob:
    name: str
    u: float
    v: float
    area: float = 200.0
    at_border: bool = False


def blobs_of(points: dict[str, np.ndarray], eye: str) -> list[Blob]:
    return [Blob(colour, *project(p, eye)) for colour, p in points.items()]


def test_objects_are_triangulated_where_they_are() -> None:
    pts = {"red": np.array([0.62, -0.35, -0.55]), "blue": np.array([0.55, -0.10, -0.56])}
    got = task_view.object_positions(blobs_of(pts, "left"), blobs_of(pts, "right"), ANGLES, CAMERA)
    assert got["block_red"] == pytest.approx(tuple(pts["red"]), abs=1e-6)
    assert got["block_blue"] == pytest.approx(tuple(pts["blue"]), abs=1e-6)
    assert got["block_yellow"] is None  # not seen at all


def test_an_object_seen_by_one_eye_small_or_at_the_border_is_not_seen() -> None:
    p = np.array([0.6, -0.3, -0.55])
    left = [Blob("red", *project(p, "left")), Blob("blue", *project(p, "left"), area=3.0),
            Blob("yellow", *project(p, "left"), at_border=True)]
    right = [Blob("blue", *project(p, "right")), Blob("yellow", *project(p, "right"))]
    got = task_view.object_positions(left, right, ANGLES, CAMERA)
    assert got == {"block_red": None, "block_yellow": None, "block_blue": None}


def test_unknown_colours_are_reported_and_the_robots_markers_are_not() -> None:
    p = np.array([0.6, -0.3, -0.55])
    left = [Blob(c, *project(p, "left")) for c in ("red", "magenta", "green", "cyan")]
    right = [Blob(c, *project(p, "right")) for c in ("red", "magenta", "green")]
    assert task_view.unknown_colours(left, right) == ["magenta"]
    assert task_view.unknown_colours(left[:1], right[:1]) == []


def test_head_angles_need_every_head_joint() -> None:
    q = dict(zip(task_view.HEAD_JOINTS, ANGLES, strict=True))
    assert task_view.head_angles(q) == ANGLES
    assert task_view.head_angles({**q, "head_tilt": float("nan")}) is None
    assert task_view.head_angles({k: v for k, v in q.items() if k != "eye_right_verge"}) is None


SKIN_RGB = (224, 172, 140)


def skin_model() -> skin.SkinModel:
    patch = np.zeros((20, 20, 3), np.uint8)
    patch[:] = SKIN_RGB
    return skin.skin_model_from_samples(cv2.cvtColor(patch, cv2.COLOR_RGB2YCrCb))


def image_with_hands(centres: list[tuple[int, int]], size: int = 12) -> np.ndarray:
    img = np.full((240, 320, 3), (200, 200, 195), np.uint8)  # the table's grey-white
    for u, v in centres:
        img[v - size // 2 : v + size // 2, u - size // 2 : u + size // 2] = SKIN_RGB
    return img


def test_the_working_hand_is_the_one_near_the_objects_then_the_one_tracked() -> None:
    model = skin_model()
    hand = np.array([0.58, -0.25, -0.50])
    idle = np.array([0.60, 0.20, -0.52])
    ul, ur = project(hand, "left"), project(hand, "right")
    il, ir = project(idle, "left"), project(idle, "right")
    left = image_with_hands([tuple(map(round, ul)), tuple(map(round, il))])
    right = image_with_hands([tuple(map(round, ur)), tuple(map(round, ir))])
    near_objects = (project(np.array([0.6, -0.35, -0.55]), "left"), project(np.array([0.6, -0.35, -0.55]), "right"))
    p, track = task_view.hand_position(left, right, model, task_view.HandTrack(), ANGLES, CAMERA, near_objects)
    assert p is not None and np.linalg.norm(np.asarray(p) - hand) < 0.03  # pixel rounding
    assert track.left == pytest.approx(ul, abs=1.0)
    # the next frame, with no objects to go by: the track keeps the working hand, not the idle one
    p2, _ = task_view.hand_position(left, right, model, track, ANGLES, CAMERA)
    assert p2 is not None and np.linalg.norm(np.asarray(p2) - hand) < 0.03


def test_no_hand_in_one_eye_is_no_hand() -> None:
    model = skin_model()
    hand = np.array([0.58, -0.25, -0.50])
    left = image_with_hands([tuple(map(round, project(hand, "left")))])
    right = image_with_hands([])
    p, track = task_view.hand_position(left, right, model, task_view.HandTrack(), ANGLES, CAMERA)
    assert p is None
    assert track.left is not None and track.right is None


def test_mean_uv() -> None:
    assert task_view.mean_uv([Blob("red", 10, 20), Blob("blue", 30, 40), Blob("green", 0, 0)], ["red", "blue"]) == \
        (20.0, 30.0)
    assert task_view.mean_uv([Blob("green", 0, 0)], ["red"]) is None


def test_a_block_partly_hidden_in_one_eye_is_not_seen() -> None:
    # its full areas, then a frame where the hand hides half of it from the left eye: the centroids are of
    # different parts of it, so it is taken as not seen rather than triangulated centimetres off
    p = np.array([0.62, -0.35, -0.55])
    left, right = [Blob("red", *project(p, "left"), area=200.0)], [Blob("red", *project(p, "right"), area=190.0)]
    full = task_view.full_areas({}, left, right)
    assert full == {"block_red": (200.0, 190.0), "block_yellow": (0.0, 0.0), "block_blue": (0.0, 0.0)}
    half = [Blob("red", left[0].u + 3, left[0].v, area=100.0)]
    full = task_view.full_areas(full, half, right)
    assert full["block_red"] == (200.0, 190.0)  # the largest so far
    assert task_view.object_positions(half, right, ANGLES, CAMERA, full=full)["block_red"] is None
    assert task_view.object_positions(half, right, ANGLES, CAMERA)["block_red"] is not None  # without: a guess
    got = task_view.object_positions(left, right, ANGLES, CAMERA, full=full)["block_red"]
    assert got == pytest.approx(tuple(p), abs=1e-6)


def test_a_block_seen_larger_nearer_the_eyes_is_still_seen_at_rest_farther_when_areas_are_taken_at_1_m() -> None:
    # carried nearer the eyes (a fifth of its distance), its blob is 1 / 0.8^2 = 1.56 times larger; back at rest
    # the raw area is under 70 % of that largest one (not seen: its release would never be found); at 1 m the
    # two sizes are the same
    rest = np.array([0.62, -0.35, -0.55])
    near = 0.8 * rest
    def seen(p: np.ndarray, area: float) -> tuple[list[Blob], list[Blob]]:
        return [Blob("red", *project(p, "left"), area=area)], [Blob("red", *project(p, "right"), area=area)]
    left, right = seen(near, 200.0 / 0.64)
    raw = task_view.full_areas({}, left, right)
    at_1m = task_view.full_areas({}, left, right, angles=ANGLES, camera=CAMERA)
    assert at_1m["block_red"][0] == pytest.approx(200.0 / 0.64 * float(near @ near), rel=1e-6)
    left, right = seen(rest, 200.0)
    assert task_view.object_positions(left, right, ANGLES, CAMERA, full=raw)["block_red"] is None
    got = task_view.object_positions(left, right, ANGLES, CAMERA, full=at_1m, scaled=True)["block_red"]
    assert got == pytest.approx(tuple(rest), abs=1e-6)
    # half hidden at rest, it is still not seen
    half = [Blob("red", left[0].u + 3, left[0].v, area=100.0)]
    assert task_view.object_positions(half, right, ANGLES, CAMERA, full=at_1m, scaled=True)["block_red"] is None
    # a block not at rest (lifted, showing its sides) does not set its size: only the named ones are updated
    larger = task_view.full_areas(at_1m, [Blob("red", *project(near, "left"), area=500.0)],
                                  [Blob("red", *project(near, "right"), area=500.0)], angles=ANGLES, camera=CAMERA,
                                  only=["block_blue"])
    assert larger["block_red"] == at_1m["block_red"]
    # seen by one eye only it has no distance: its raw area does not enter the sizes at 1 m
    one_eye = task_view.full_areas(at_1m, [Blob("red", *project(rest, "left"), area=500.0)], [], angles=ANGLES,
                                   camera=CAMERA)
    assert one_eye["block_red"] == at_1m["block_red"]


def test_the_elbow_marker_is_the_stereo_pair_whose_rays_meet_not_the_nearest_blob_in_each_eye() -> None:
    from skills.blobs import CYAN

    elbow = np.array([0.68, -0.32, -0.47])  # the working arm's elbow
    other = np.array([0.72, -0.10, -0.47])  # the other arm's
    hand = np.array([0.62, -0.25, -0.50])

    def draw(eye: str) -> np.ndarray:
        img = np.full((240, 320, 3), (200, 200, 195), np.uint8)
        for p in (elbow, other):
            u, v = (round(x) for x in project(p, eye))
            cv2.circle(img, (u, v), 5, (0, 255, 255), -1)
        return img

    track = task_view.HandTrack(project(hand, "left"), project(hand, "right"))
    got = task_view.marker_point(draw("left"), draw("right"), CYAN, track, ANGLES, CAMERA, max_px=400.0)
    assert got is not None and np.linalg.norm(np.asarray(got) - elbow) < 0.03
    # the components near the hand, nearest first: the working elbow before the other one
    near = task_view.markers_near(draw("left"), CYAN, track.left, 400.0)
    assert len(near) == 2 and np.hypot(*np.subtract(near[0], project(elbow, "left"))) < 1.5
    assert task_view.marker_point(draw("left"), draw("right"), CYAN, task_view.HandTrack(), ANGLES, CAMERA,
                                  max_px=400.0) is None  # no hand, no elbow


def test_a_hand_lost_for_a_few_frames_keeps_its_track_and_is_taken_anew_after_that() -> None:
    model = skin_model()
    hand, idle = np.array([0.58, -0.25, -0.50]), np.array([0.72, -0.10, -0.47])  # both in view, 85 px apart
    both = [image_with_hands([tuple(map(round, project(p, e))) for p in (hand, idle)]) for e in ("left", "right")]
    only_idle = [image_with_hands([tuple(map(round, project(idle, e)))]) for e in ("left", "right")]
    cfg = task_view.TaskViewConfig(hand_reacquire_frames=3)
    near = (project(hand, "left"), project(hand, "right"))
    _, track = task_view.hand_position(*both, model, task_view.HandTrack(), ANGLES, CAMERA, near, cfg)
    kept = track.left
    for k in range(2):  # the working hand out of view: no hand, and the track stays where it was
        p, track = task_view.hand_position(*only_idle, model, track, ANGLES, CAMERA, config=cfg)
        assert p is None and track.left == kept and track.lost_left == k + 1
    p, track = task_view.hand_position(*only_idle, model, track, ANGLES, CAMERA, config=cfg)  # the third: anew
    assert p is not None and np.linalg.norm(np.asarray(p) - idle) < 0.03 and track.lost_left == 0
