"""The affordance learner: p(G | O) from the robot's own grasp trials (sections 3.1.4, 3.2.1)."""

from __future__ import annotations

import pytest

from actors.affordance_learner import AffordanceLearner, AffordanceLearnerState
from schemas.grasp import AFFORDANCES_KEY, Affordances, GraspTrial


def trial(i: int, obj: str, grasp: str, success: bool) -> GraspTrial:
    return GraspTrial(trial=i, object=obj, grasp=grasp, success=success, touch_fraction=1.0 if success else 0.2,
                      rise_px=(30.0, 31.0) if success else (0.0, 0.0), reason="" if success else "touch not held")


def feed(actor: AffordanceLearner, trials: list[GraspTrial]) -> list:
    return [actor.on_trial(t) for t in trials]


def scripted() -> list[GraspTrial]:
    """What the grasp trials should find: small sphere precision only, large sphere power only, box both."""
    out, i = [], 0
    for obj, works in (("small_sphere", {"precision"}), ("large_sphere", {"power"}),
                       ("box", {"precision", "power"})):
        for k in range(10):
            for grasp in ("precision", "power"):
                ok = grasp in works and not (obj == "box" and k % 5 == 0)  # the box fails now and then
                out.append(trial(i, obj, grasp, ok))
                i += 1
    return out


def test_the_table_is_the_relative_frequency_of_successful_grasps() -> None:
    actor = AffordanceLearner()
    outs = feed(actor, scripted())
    table: Affordances = [m for k, m in outs[-1] if k == AFFORDANCES_KEY][0]
    by = {o.object: o for o in table.objects}
    assert table.trials == 60
    assert by["small_sphere"].p_grasp == {"precision": 1.0, "power": 0.0}
    assert by["large_sphere"].p_grasp == {"precision": 0.0, "power": 1.0}
    assert by["box"].p_grasp == pytest.approx({"precision": 0.5, "power": 0.5})
    assert by["small_sphere"].afforded == ["precision"] and by["large_sphere"].afforded == ["power"]
    assert sorted(by["box"].afforded) == ["power", "precision"]
    assert by["box"].counts["power"].tries == 10 and by["box"].counts["power"].successes == 8


def test_tries_are_metrics_for_the_gate_and_the_counts_survive_a_checkpoint() -> None:
    actor = AffordanceLearner()
    outs = feed(actor, scripted()[:4])
    metrics = {k: m.value for out in outs for k, m in out if k.startswith("metrics/")}
    assert metrics["metrics/affordances/tries_small_sphere_power"] == 2
    assert metrics["metrics/affordances/tries_min"] == 2
    restored = AffordanceLearner()
    restored.state = AffordanceLearnerState.from_tree(actor.state.tree())
    out = restored.on_trial(trial(99, "small_sphere", "power", False))
    table = [m for k, m in out if k == AFFORDANCES_KEY][0]
    assert table.trials == 5 and table.objects[0].counts["power"].tries == 3


def test_a_trial_of_an_unknown_grasp_type_is_refused_by_its_schema() -> None:
    with pytest.raises(ValueError):
        GraspTrial(trial=0, object="box", grasp="pinch", success=True, touch_fraction=1.0, rise_px=(1.0, 1.0))


def test_a_trial_whose_reach_never_got_to_the_object_counts_as_a_trial_but_teaches_nothing() -> None:
    actor = AffordanceLearner()
    missed = trial(0, "red", "power", False).model_copy(update={"reached": False, "reason": "reach unreachable"})
    ((key, table),) = actor.on_trial(missed)
    assert key == AFFORDANCES_KEY and table.trials == 1 and table.objects == []
    out = actor.on_trial(trial(1, "red", "power", True))
    table = next(m for k, m in out if k == AFFORDANCES_KEY)
    assert table.trials == 2 and table.objects[0].counts["power"].tries == 1


def test_a_newcomer_gets_the_table_when_the_stage_is_announced() -> None:
    from schemas.supervisor import StageInfo

    actor = AffordanceLearner()
    assert actor.on_stage(StageInfo(stage="stage-2", participants=[])) is None  # nothing learned yet
    feed(actor, scripted()[:6])
    ((key, table),) = actor.on_stage(StageInfo(stage="recognition", participants=["recogniser"]))
    assert key == AFFORDANCES_KEY and table.trials == 6
    (small,) = table.objects
    assert small.object == "small_sphere" and small.counts["precision"].tries == 3
