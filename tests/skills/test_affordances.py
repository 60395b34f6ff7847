"""Grasp affordances p(G | O) from the robot's own successful grasps (thesis sections 3.1.4, 3.2.1, 3.2.3)."""

from __future__ import annotations

import json

import pytest

from skills.affordances import (
    GRASPS,
    Affordances,
    AffordanceState,
    GraspCounts,
    afforded_grasps,
    affords,
    counts,
    p_grasp_given_object,
    p_table,
    success_rate,
    tries_table,
    update,
)


def tried(outcomes: dict[tuple[str, str], list[bool]]) -> AffordanceState:
    state = AffordanceState()
    for (obj, grasp), results in outcomes.items():
        for ok in results:
            state = update(state, obj, grasp, ok)
    return state


def thesis_scene(n: int = 10) -> AffordanceState:
    """Section 3.2.4's objects: the small sphere allows only a precision grip, the large one only a power grasp,
    the box both. ``n`` tries per object and grasp type."""
    return tried({
        ("small_sphere", "precision"): [True] * n,
        ("small_sphere", "power"): [False] * n,
        ("large_sphere", "precision"): [False] * n,
        ("large_sphere", "power"): [True] * n,
        ("box", "precision"): [True] * (n - 1) + [False],
        ("box", "power"): [True] * (n - 1) + [False],
    })


def test_small_sphere_affords_precision_only() -> None:
    state = thesis_scene()
    assert p_grasp_given_object(state, "small_sphere") == {"precision": 1.0, "power": 0.0}
    assert afforded_grasps(state, "small_sphere") == ("precision",)


def test_large_sphere_affords_power_only() -> None:
    state = thesis_scene()
    assert p_grasp_given_object(state, "large_sphere") == {"precision": 0.0, "power": 1.0}
    assert afforded_grasps(state, "large_sphere") == ("power",)


def test_box_affords_both() -> None:
    state = thesis_scene()
    p = p_grasp_given_object(state, "box")
    assert p["precision"] == pytest.approx(0.5) and p["power"] == pytest.approx(0.5)
    assert afforded_grasps(state, "box") == ("precision", "power")
    # Unequal successes give their relative frequency: 3 precision and 1 power success -> 0.75 / 0.25.
    uneven = tried({("box", "precision"): [True] * 3, ("box", "power"): [True, False, False]})
    assert p_grasp_given_object(uneven, "box") == pytest.approx({"precision": 0.75, "power": 0.25})


def test_p_counts_successes_not_tries() -> None:
    # Many failed power tries do not make power likely; the frequency is over successful grasps.
    state = tried({("box", "precision"): [True, True], ("box", "power"): [False] * 20})
    assert p_grasp_given_object(state, "box") == {"precision": 1.0, "power": 0.0}
    assert counts(state, "box", "power") == GraspCounts(tries=20, successes=0)


def test_unknown_object_and_no_success_are_uniform() -> None:
    state = thesis_scene()
    uniform = {g: 1.0 / len(GRASPS) for g in GRASPS}
    assert p_grasp_given_object(state, "teapot") == uniform
    failed = tried({("cube", "precision"): [False] * 3, ("cube", "power"): [False]})
    assert p_grasp_given_object(failed, "cube") == uniform
    # A given prior replaces the uniform fallback.
    assert p_grasp_given_object(state, "teapot", prior={"power": 3.0, "precision": 1.0}) == pytest.approx(
        {"precision": 0.25, "power": 0.75})


def test_laplace_smoothing() -> None:
    state = thesis_scene()
    # a = 1: (10 + 1) / (10 + 2) and (0 + 1) / (10 + 2).
    p = p_grasp_given_object(state, "small_sphere", smoothing=1.0)
    assert p == pytest.approx({"precision": 11 / 12, "power": 1 / 12})
    assert sum(p.values()) == pytest.approx(1.0)
    # With smoothing an unknown object is still uniform; a huge smoothing tends to the prior.
    assert p_grasp_given_object(state, "teapot", smoothing=2.0) == pytest.approx({"precision": 0.5, "power": 0.5})
    big = p_grasp_given_object(state, "small_sphere", smoothing=1e6)
    assert big["precision"] == pytest.approx(0.5, abs=1e-4)
    with pytest.raises(ValueError, match="smoothing"):
        p_grasp_given_object(state, "box", smoothing=-1.0)
    # The holder's smoothing is used by its p().
    holder = Affordances(smoothing=1.0, state=state)
    assert holder.p("small_sphere") == pytest.approx(p)


def test_success_rate_and_affords_thresholds() -> None:
    state = tried({("box", "precision"): [True, True, False, True], ("box", "power"): [True, False, False, False]})
    assert success_rate(state, "box", "precision") == pytest.approx(0.75)
    assert success_rate(state, "box", "power") == pytest.approx(0.25)
    assert success_rate(state, "teapot", "power") is None
    assert affords(state, "box", "precision", threshold=0.5, min_tries=4)
    assert not affords(state, "box", "precision", threshold=0.5, min_tries=5)  # not enough tries yet
    assert not affords(state, "box", "power", threshold=0.5, min_tries=4)
    assert not affords(state, "box", "precision", threshold=0.75, min_tries=4)  # above, not at, the threshold
    assert not affords(state, "teapot", "precision", min_tries=0)


def test_update_is_pure() -> None:
    s0 = AffordanceState()
    s1 = update(s0, "box", "power", True)
    s2 = update(s1, "box", "power", False)
    assert s0.objects == ()
    assert counts(s1, "box", "power") == GraspCounts(1, 1)
    assert counts(s2, "box", "power") == GraspCounts(2, 1)
    assert counts(s2, "box", "precision") == GraspCounts(0, 0)
    with pytest.raises(TypeError):
        s2.table["box"]["power"] = GraspCounts(9, 9)  # type: ignore[index]


def test_round_trip_json() -> None:
    state = thesis_scene(12)
    d = json.loads(json.dumps(state.to_dict()))
    back = AffordanceState.from_dict(d)
    assert back == state
    assert tries_table(back) == tries_table(state)
    assert p_table(back) == p_table(state)
    assert tries_table(back)["box"] == {"precision": 12, "power": 12}
    assert set(p_table(back, ["small_sphere", "teapot"])) == {"small_sphere", "teapot"}


def test_bad_grasp_names_are_rejected() -> None:
    state = thesis_scene()
    with pytest.raises(ValueError, match="unknown grasp type 'pinch'.*'precision', 'power'"):
        update(state, "box", "pinch", True)
    with pytest.raises(ValueError, match="unknown grasp type"):
        success_rate(state, "box", "Power")
    with pytest.raises(ValueError, match="unknown grasp type"):
        p_grasp_given_object(state, "box", prior={"hook": 1.0})
    with pytest.raises(ValueError, match="unknown grasp type"):
        AffordanceState.from_dict({"counts": {"box": {"pinch": {"tries": 1, "successes": 1}}}})
    with pytest.raises(ValueError, match="successes <= tries"):
        AffordanceState.from_dict({"counts": {"box": {"power": {"tries": 1, "successes": 2}}}})
    with pytest.raises(ValueError, match="object"):
        update(state, "", "power", True)
