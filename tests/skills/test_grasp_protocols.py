"""Table 3.2's protocols on synthetic demonstrations: visual features that change with the view do not generalise
across views; view-invariant (motor) features do."""

from __future__ import annotations

import numpy as np

from skills.grasp_protocols import DemoSequence, motor_features, run_protocol, split_by_view, visual_features
from skills.hand_map import HandMap

P = 64  # pixels of a toy crop


def toy_sequences(rng: np.random.Generator, views: list[int], per: int, frames: int = 12) -> list[DemoSequence]:
    """Each grasp has a motor shape (2 numbers); a crop is a view-dependent projection of it plus noise: the same
    grasp looks different from another view, as a hand does."""
    out = []
    basis = {v: np.random.default_rng(100 + v).normal(size=(3, P)) for v in range(6)}
    motor = {"precision": np.array([1.0, 0.0]), "power": np.array([0.0, 1.0])}
    for v in views:
        for g in ("precision", "power"):
            for _ in range(per):
                m = motor[g] + 0.05 * rng.normal(size=(frames, 2))
                x = np.c_[m, np.ones(frames)] @ basis[v] + 0.05 * rng.normal(size=(frames, P))
                out.append(DemoSequence(crops=x, grasp=g, object="blue", view=v))
    return out


def test_visual_features_learn_one_view_but_do_not_generalise_to_others() -> None:
    rng = np.random.default_rng(0)
    seqs = toy_sequences(rng, [0, 1, 2, 3], per=6)
    train, test_same = split_by_view(seqs, [0], 8, seed=1)
    assert len(train) == 8 and {s.grasp for s in train} == {"precision", "power"}
    one = run_protocol(train, test_same, visual_features(5))
    assert one.train_rate == 1.0 and one.test_rate == 1.0
    others = [s for s in seqs if s.view != 0]
    across = run_protocol(train, others, visual_features(5))
    assert across.test_rate < 0.8  # a view it never saw
    train4, test4 = split_by_view(seqs, [0, 1, 2, 3], 32, seed=1)
    four = run_protocol(train4, test4, visual_features(5))
    assert four.test_rate > across.test_rate


def test_motor_features_through_the_map_generalise_across_views() -> None:
    rng = np.random.default_rng(1)
    seqs = toy_sequences(rng, [0, 1, 2, 3], per=6)
    # the visuo-motor map, learned from crops of every view labelled with the motors (self-observation)
    crops = np.concatenate([s.crops for s in seqs[::2]])
    q = np.concatenate([np.tile([1.0, 0.0] if s.grasp == "precision" else [0.0, 1.0], (len(s.crops), 1))
                        for s in seqs[::2]])
    vmm = HandMap(size=(8, 8), n_components=6, epochs=300, seed=0).fit(crops, q)
    train, _ = split_by_view(seqs, [0], 8, seed=1)
    others = [s for s in seqs if s.view != 0]
    motor = run_protocol(train, others, motor_features(vmm))
    visual = run_protocol(train, others, visual_features(5))
    assert motor.test_rate >= 0.95 > visual.test_rate
    assert sum(motor.modes.values()) <= sum(visual.modes.values()) + 1


def test_a_sequence_without_a_hand_is_a_miss_not_a_guess() -> None:
    rng = np.random.default_rng(2)
    seqs = toy_sequences(rng, [0], per=4)
    empty = DemoSequence(crops=np.zeros((0, P)), grasp="power", object="blue", view=0)
    r = run_protocol(seqs, [empty, *seqs[:2]], visual_features(3))
    assert r.test_decisions[0] is None
    assert r.test_rate == 2 / 3
