"""skills.imitation_choice: the level and the metric from the demonstration (issue 12 section 5)."""

from __future__ import annotations

import numpy as np
import pytest

from skills.imitation_choice import ArmMetric, ChoiceConfig, Evidence, Level, choose, displacement, lift


def test_objects_moved_is_the_program_level_whatever_the_arm_did() -> None:
    c = choose(Evidence(moves=2, hand_displacement_m=0.5, elbow_lift_m=0.3, elbow_frames=100))
    assert (c.level, c.metric) == (Level.PROGRAM, None)
    assert "2 object move" in c.reason


@pytest.mark.parametrize("lifted,metric", [(0.25, ArmMetric.FULL_ARM), (0.04, ArmMetric.FREE_ELBOW)])
def test_the_arm_moved_without_objects_is_the_action_level_with_the_elbow_deciding(lifted, metric) -> None:
    c = choose(Evidence(moves=0, hand_displacement_m=0.3, elbow_lift_m=lifted, elbow_frames=50))
    assert (c.level, c.metric) == (Level.ACTION, metric)


def test_an_elbow_not_seen_enough_gives_the_free_elbow() -> None:
    for e in (Evidence(0, 0.3, None, 0), Evidence(0, 0.3, 0.4, 3)):
        c = choose(e)
        assert (c.level, c.metric) == (Level.ACTION, ArmMetric.FREE_ELBOW) and "not seen" in c.reason


def test_nothing_moved_or_no_hand_is_nothing_to_imitate() -> None:
    assert choose(Evidence(0, 0.03, 0.2, 50)).level is Level.NONE
    assert choose(Evidence(0, None, None)).level is Level.NONE


def test_config_overrides_the_rules() -> None:
    e = Evidence(moves=1, hand_displacement_m=0.3, elbow_lift_m=0.0, elbow_frames=50)
    c = choose(e, level=Level.ACTION)
    assert (c.level, c.metric) == (Level.ACTION, ArmMetric.FREE_ELBOW)
    c = choose(e, level=Level.ACTION, metric=ArmMetric.FULL_ARM)
    assert (c.level, c.metric) == (Level.ACTION, ArmMetric.FULL_ARM)
    assert choose(Evidence(0, 0.3, 0.3, 50), ChoiceConfig(elbow_lift_m=0.5)).metric is ArmMetric.FREE_ELBOW


def test_displacement_and_lift_are_robust_to_a_few_wrong_frames() -> None:
    rng = np.random.default_rng(0)
    p = np.zeros((100, 3)) + rng.normal(0, 0.005, (100, 3))
    p[50:] += (0.2, 0.0, 0.0)  # the hand goes 20 cm and stays
    p[30] = (5.0, 5.0, 5.0)  # one wild frame
    p[31] = np.nan
    assert displacement(p) == pytest.approx(0.2, abs=0.02)
    z = np.full(100, 0.8) + rng.normal(0, 0.003, 100)
    z[3] = 2.0  # one wrong frame
    assert lift(z) < 0.02
    z[40:60] += 0.15
    assert lift(z) == pytest.approx(0.15, abs=0.02)
    assert displacement([]) is None and lift([np.nan]) is None


def test_bad_config() -> None:
    with pytest.raises(ValueError):
        ChoiceConfig(hand_moved_m=0.0)
    with pytest.raises(ValueError):
        ChoiceConfig(min_elbow_frames=0)


def test_an_object_displaced_without_a_segmented_move_is_still_the_program_level() -> None:
    # a move whose release was missed: no move in the description, but the world's state changed
    c = choose(Evidence(moves=0, hand_displacement_m=0.3, elbow_lift_m=0.3, elbow_frames=50, displaced=1))
    assert (c.level, c.metric) == (Level.PROGRAM, None) and "1 object(s) displaced" in c.reason
