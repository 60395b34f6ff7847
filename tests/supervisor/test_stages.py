"""The stage machine, as pure functions: ``observe(stages, state, key, value)``."""

from __future__ import annotations

import pytest

from supervisor.config import Condition, StageSpec
from supervisor.stages import StageState, Transition, holds, observe, protocol_over

A, B = "metrics/worker/handled", "metrics/body/balance"


def stage(name: str, *conditions: tuple[str, str, float]) -> StageSpec:
    return StageSpec(name=name, actors=[], advance=[Condition(metric=m, op=op, threshold=t) for m, op, t in conditions])


def feed(stages: list[StageSpec], state: StageState, *updates: tuple[str, float]):
    transitions = []
    for key, value in updates:
        state, t = observe(stages, state, key, value)
        if t is not None:
            transitions.append(t)
    return state, transitions


def test_advances_when_the_condition_holds() -> None:
    stages = [stage("one", (A, ">=", 3)), stage("two")]
    state, t = observe(stages, StageState(), A, 2)
    assert (state.index, t) == (0, None)
    state, t = observe(stages, state, A, 3)
    assert state.index == 1
    assert isinstance(t, Transition)
    assert (t.previous, t.stage) == ("one", "two")


def test_advances_only_when_all_conditions_hold() -> None:
    stages = [stage("one", (A, ">=", 10), (B, ">", 0.5)), stage("two")]
    state, ts = feed(stages, StageState(), (A, 10), (A, 11))
    assert state.index == 0 and ts == []  # B never seen
    state, ts = feed(stages, state, (B, 0.5))
    assert state.index == 0 and ts == []  # B not > 0.5
    state, ts = feed(stages, state, (B, 0.6))
    assert state.index == 1 and len(ts) == 1


def test_uses_the_latest_value_of_each_metric() -> None:
    stages = [stage("one", (A, ">=", 10), (B, ">=", 10)), stage("two")]
    state, ts = feed(stages, StageState(), (A, 10), (A, 0), (B, 10))
    assert state.index == 0 and ts == []  # A held once but no longer does
    assert state.latest == {A: 0, B: 10}
    state, ts = feed(stages, state, (A, 12))
    assert state.index == 1
    assert ts[0].metrics == {A: 12, B: 10}


def test_unrelated_metrics_are_remembered_but_do_not_advance() -> None:
    stages = [stage("one", (A, ">=", 1)), stage("two")]
    state, ts = feed(stages, StageState(), ("metrics/other/x", 99), (B, 5))
    assert state.index == 0 and ts == []
    assert state.latest == {"metrics/other/x": 99, B: 5}


def test_last_stage_never_advances() -> None:
    stages = [stage("one", (A, ">=", 1)), stage("last", (A, ">=", 1))]
    state, ts = feed(stages, StageState(), (A, 5), (A, 6), (A, 1e9))
    assert state.index == 1
    assert [t.stage for t in ts] == ["last"]


def test_single_stage_never_advances() -> None:
    stages = [stage("only", (A, ">=", 0))]
    state, ts = feed(stages, StageState(), (A, 1), (A, 2))
    assert state.index == 0 and ts == []


def test_a_stage_without_conditions_does_not_advance() -> None:
    stages = [stage("open"), stage("next")]
    state, ts = feed(stages, StageState(), (A, 1))
    assert state.index == 0 and ts == []


def test_one_stage_per_observation() -> None:
    stages = [stage("one", (A, ">=", 1)), stage("two", (A, ">=", 1)), stage("three")]
    state, t = observe(stages, StageState(), A, 5)
    assert state.index == 1 and t.stage == "two"
    state, t = observe(stages, state, B, 0)  # any later observation re-checks the new stage
    assert state.index == 2 and (t.previous, t.stage) == ("two", "three")


def test_walks_through_every_stage_in_order() -> None:
    stages = [stage("s0", (A, ">=", 10)), stage("s1", (A, ">=", 20)), stage("s2", (A, ">=", 30)), stage("s3")]
    state, ts = feed(stages, StageState(), *((A, float(v)) for v in range(40)))
    assert state.index == 3
    assert [(t.previous, t.stage) for t in ts] == [("s0", "s1"), ("s1", "s2"), ("s2", "s3")]
    assert [t.metrics[A] for t in ts] == [10, 20, 30]


@pytest.mark.parametrize(
    "op,threshold,value,advances",
    [
        (">=", 5, 5, True),
        (">=", 5, 5.1, True),
        (">=", 5, 4.9, False),
        (">", 5, 5, False),
        (">", 5, 5.1, True),
        (">", 5, 4.9, False),
        ("<=", 5, 5, True),
        ("<=", 5, 4.9, True),
        ("<=", 5, 5.1, False),
        ("<", 5, 5, False),
        ("<", 5, 4.9, True),
        ("<", 5, 5.1, False),
        ("<", 0, -1e-9, True),
        (">=", -2, -2, True),
    ],
)
def test_ops(op: str, threshold: float, value: float, advances: bool) -> None:
    stages = [stage("one", (A, op, threshold)), stage("two")]
    state, t = observe(stages, StageState(), A, value)
    assert (state.index == 1) is advances
    assert (t is not None) is advances
    assert holds(Condition(metric=A, op=op, threshold=threshold), {A: value}) is advances


def test_holds_is_false_for_an_unseen_metric() -> None:
    assert not holds(Condition(metric=A, op="<", threshold=1e9), {})
    assert not holds(Condition(metric=A, op=">=", threshold=0), {B: 1})


def test_default_op_is_at_least() -> None:
    assert Condition(metric=A, threshold=2).op == ">="


def test_transition_carries_previous_stage_reason_and_metrics() -> None:
    stages = [stage("warm-up", (A, ">=", 100), (B, "<", 0.25)), stage("practice")]
    state, _ = observe(stages, StageState(), B, 0.125)
    state, t = observe(stages, state, A, 100)
    assert t.previous == "warm-up"
    assert t.stage == "practice"
    assert t.metrics == {A: 100, B: 0.125}
    assert A in t.reason and B in t.reason
    assert "100 >= 100" in t.reason and "0.125 < 0.25" in t.reason
    assert " and " in t.reason
    assert "\n" not in t.reason


def test_observe_does_not_mutate_its_inputs() -> None:
    stages = [stage("one", (A, ">=", 1)), stage("two")]
    start = StageState()
    before = dict(start.latest)
    state, _ = observe(stages, start, A, 5)
    assert start.index == 0 and dict(start.latest) == before
    assert state is not start and state.latest is not start.latest
    with pytest.raises(AttributeError):
        state.index = 0  # type: ignore[misc]


def test_a_protocol_is_over_when_all_its_done_when_conditions_hold() -> None:
    done = StageSpec(name="one", actors=[], advance=[Condition(metric=A, threshold=10)],
                     done_when=[Condition(metric="metrics/reacher/done", threshold=1),
                                Condition(metric=B, threshold=2)])
    assert not protocol_over(done, {})
    assert not protocol_over(done, {"metrics/reacher/done": 1.0})  # B unseen
    assert not protocol_over(done, {"metrics/reacher/done": 0.0, B: 5.0})
    assert protocol_over(done, {"metrics/reacher/done": 1.0, B: 2.0, A: 0.0})  # whatever the gate says


def test_a_stage_without_done_when_never_ends_its_protocol() -> None:
    assert not protocol_over(stage("one", (A, ">=", 1)), {A: 5.0, "metrics/reacher/done": 1.0})
