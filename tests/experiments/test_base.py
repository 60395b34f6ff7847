"""The experiment registry and report validation: lookup by name, one-line errors, strict report models."""

from __future__ import annotations

import pytest

from experiments.base import Experiment, Report, ReportError, UnknownExperiment, lookup, names, register
from tests.experiments.conftest import stored

STAGE1 = ["fig-2.7", "fig-2.8", "hand-map", "learning-curve", "reach", "table-2.1"]
SERVO = ["fig-2.11", "fig-2.13", "fig-2.14"]
STAGE2 = ["near-space"]
GRASPING = ["affordances", "fig-3.2"]
RECOGNITION = ["table-3.2"]
IMITATION = ["fig-4.9", "fig-4.10"]
PROGRAM = ["program", "metric-choice"]


def test_every_experiment_is_registered_with_its_reporter_and_config():
    assert sorted(names()) == sorted(STAGE1 + SERVO + STAGE2 + GRASPING + RECOGNITION + IMITATION + PROGRAM)
    reporters = {n: lookup(n).reporter for n in names()}
    assert reporters == {"fig-2.7": "learner", "fig-2.8": "reacher", "hand-map": "learner",
                         "learning-curve": "learner", "reach": "evaluator", "table-2.1": "learner",
                         "fig-2.11": "servo", "fig-2.13": "servo", "fig-2.14": "servo", "near-space": "evaluator",
                         "affordances": "evaluator", "fig-3.2": "evaluator", "table-3.2": "recogniser",
                         "fig-4.9": "evaluator", "fig-4.10": "evaluator", "program": "task_evaluator",
                         "metric-choice": "task_evaluator"}
    assert {n: lookup(n).config for n in names()} == {**{n: "stage1" for n in STAGE1}, **{n: "servo" for n in SERVO},
                                                      "near-space": "near_space",
                                                      **{n: "grasping" for n in GRASPING},
                                                      "table-3.2": "recognition",
                                                      **{n: "gestures" for n in IMITATION},
                                                      "program": "program", "metric-choice": "metric_choice"}
    assert all(lookup(n).variants(0) for n in SERVO + STAGE2)
    assert not any(lookup(n).variants(0) for n in STAGE1 + GRASPING)
    assert all(lookup(n).all_stages for n in GRASPING + RECOGNITION + IMITATION)
    assert not any(lookup(n).all_stages for n in STAGE1 + SERVO + ["metric-choice"])  # one stage: watch
    assert lookup("program").all_stages  # babble, then watch and replay
    assert [label for label, _ in lookup("near-space").variants(3, seed=7)] == ["7", "8", "9"]
    for n in names():
        exp = lookup(n)
        assert exp.name == n and exp.description and "\n" not in exp.description
        assert issubclass(exp.report, Report)


def test_unknown_experiment_lists_the_known_ones():
    with pytest.raises(UnknownExperiment) as e:
        lookup("fig-9.9")
    assert "fig-9.9" in str(e.value) and all(n in str(e.value) for n in STAGE1) and "\n" not in str(e.value)


def test_registering_another_class_under_a_taken_name_fails():
    with pytest.raises(ValueError, match="already registered"):
        @register
        class Again(Experiment):
            name = "reach"


@pytest.mark.parametrize("name", STAGE1)
def test_a_missing_or_unknown_key_is_an_error(name):
    exp = lookup(name)
    data = stored(name).model_dump(exclude_unset=True)
    assert exp.validate(data) == stored(name)
    required = next(k for k, f in exp.report.model_fields.items() if f.is_required())
    with pytest.raises(ReportError, match=f"{required}: Field required"):
        exp.validate({k: v for k, v in data.items() if k != required})
    with pytest.raises(ReportError, match="surprise: Extra inputs are not permitted"):
        exp.validate({**data, "surprise": 1})


def test_reports_are_frozen_and_typed():
    report = stored("reach")
    with pytest.raises(ValueError):
        report.trials = 3  # type: ignore[misc]
    data = report.model_dump()
    with pytest.raises(ReportError, match="per_trial.0.in_view"):
        lookup("reach").validate({**data, "per_trial": [{**data["per_trial"][0], "in_view": "maybe"}]})
