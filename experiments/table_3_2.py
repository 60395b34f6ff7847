"""``table-3.2``: grasp recognition in visual and in motor space (thesis Table 3.2, sections 3.2.3-3.2.4).

One run of the ``recognition`` config: the robot learns its arm maps and, by self-observation, a hand map (stage
"learn"); then the caregiver plays the mirror game (one reach per object and grasp at each of the six places, the
demonstrator's hand copying the robot's hand shape), from which the recogniser learns the visuo-motor map it uses
(``hand_map`` mirror: crops of the other's hand labelled with the robot's own hand motors); then the teacher has the
demonstrator grasp the three objects of the ``grasp`` scene at four places around the table (126, 162, 198 and 234
deg; ``--trials`` box demonstrations per grasp and place, a third as many of each sphere), and the robot watches with
its own eyes: skin by colour clustering in Y-Cr-Cb, the hand's box from the projections, the scale-normalised crop,
kept while the hand holds the object (lifted, or hidden by the hand: ``frames`` held). After the last demonstration
the recogniser runs Table 3.2's columns on the box (the ambiguous object):

* Exp. I: visual features (PCA, 5), trained and tested on one view (162 deg), different demonstrations;
* Exp. II: visual, trained on that view, tested on the four;
* Exp. III: visual, trained and tested on the four views;
* Exp. IV: motor features (the visuo-motor map's hand motors), trained on one view, tested on the four,

and the full set (all three objects, trained at 162 deg, tested at the other three) with the prior on and off.

Targets (issue 11): I >= 0.95; II <= 0.6; III between; IV >= 0.95; fewer modes in motor than in visual space.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from experiments.base import Experiment, Report, fmt, register

COLUMNS = ("I", "II", "III", "IV")
OBJECTS = ("small_sphere", "large_sphere", "box")


class Column(Report):
    train_rate: float
    test_rate: float
    features: str  #: visual | motor
    feature_dim: int
    modes: dict[str, int]  #: mixture kernels per grasp (pooled over the training objects)
    train_sequences: int
    test_sequences: int
    train_views: list[int]
    test_views: list[int]


class FullSetResult(Report):
    test_rate: float
    test_sequences: int


class Table32Report(Report):
    sequences: int
    frames: int
    objects: list[str]  #: the robot's ids (colours)
    ambiguous_object: str
    experiments: dict[str, Column]
    full_set: dict[str, Any]  #: prior_on / prior_off: FullSetResult fields; features
    vmm_rmse_rad: dict[str, float]  #: the visuo-motor map's held-out RMSE [rad] (mirror: on the mirror game's
    #: crops of the demonstrator's hand; self: the learner's, on the robot's own hand)
    empty_sequences: int  #: demonstrations in which the hand was never found at the object


THESIS = {"I": {"train_rate": 1.0, "test_rate": 1.0, "modes": "5-7", "train": 16, "test": 8},
          "II": {"train_rate": 1.0, "test_rate": 0.30, "modes": "5-7", "train": 24, "test": 96},
          "III": {"train_rate": 0.97, "test_rate": 0.80, "modes": "5-7", "train": 64, "test": 32},
          "IV": {"train_rate": 0.98, "test_rate": 0.97, "modes": "1-2", "train": 24, "test": 96}}


@register
class Table32(Experiment[Table32Report]):
    name = "table-3.2"
    description = "grasp recognition: visual vs motor features, one view vs four (Table 3.2, 3.2.3-3.2.4)"
    reporter = "recogniser"
    report = Table32Report
    config = "recognition"
    all_stages = True
    default_trials = 12  # the thesis' numbers: 24 box demonstrations at one view (Exp. I: 16 for training, 8 for
    # testing), 96 on the four (Exp. III: 64 and 32)
    seconds_per_trial = 4 * 2 * 30.0  # a "trial": a box demonstration of each grasp at each of the 4 places (and a
    # third as many of each sphere)

    def overrides(self, trials: int) -> dict[str, dict[str, Any]]:
        return {"learner": {"stop": "learned", "body_maps": True},
                "teacher": {"all_labelled": True, "train_views": [1, 2, 3, 4], "test_views": [],
                            "train_per_view": max(1, trials // 3), "per_object": {"box": trials}},
                "recogniser": {"table": True, "k_max": 6}}  # the table's fits come after the last demonstration

    def plot(self, fig: Any, report: Table32Report) -> None:
        ax = fig.subplots()
        cols = [c for c in COLUMNS if c in report.experiments]
        x = np.arange(len(cols))
        ours = [report.experiments[c].test_rate for c in cols]
        thesis = [THESIS[c]["test_rate"] for c in cols]
        ax.bar(x - 0.2, ours, 0.38, label="ours (test)")
        ax.bar(x + 0.2, thesis, 0.38, color="tab:grey", label="thesis (test)")
        for i, c in enumerate(cols):
            e = report.experiments[c]
            ax.annotate(f"{e.features}\nmodes {'/'.join(str(v) for v in e.modes.values())}", (x[i] - 0.2, ours[i]),
                        ha="center", va="bottom", fontsize="small")
        ax.set_xticks(x, [f"Exp. {c}" for c in cols])
        ax.set(ylabel="classification rate", ylim=(0, 1.2),
               title=f"Grasp recognition on the {report.ambiguous_object} ({report.sequences} demonstrations)")
        ax.legend(loc="upper right")

    def summary(self, report: Table32Report) -> list[str]:
        lines = [f"Table 3.2: {report.sequences} demonstrations ({report.frames} hand frames, "
                 f"{report.empty_sequences} without a hand at the object); the ambiguous object: "
                 f"{report.ambiguous_object}"]
        for c in COLUMNS:
            if c in report.experiments:
                e, t = report.experiments[c], THESIS[c]
                lines.append(f"  Exp. {c} ({e.features}, {e.feature_dim}): train {fmt(e.train_rate)} "
                             f"({e.train_sequences}), test {fmt(e.test_rate)} ({e.test_sequences}), modes "
                             f"{e.modes}; thesis train {t['train_rate']}, test {t['test_rate']}, modes {t['modes']}")
        full = [f"{k.replace('_', ' ')} {fmt(report.full_set[k]['test_rate'])} ({report.full_set[k]['test_sequences']})"
                for k in ("prior_on", "prior_off") if k in report.full_set]
        if full:
            lines.append(f"  full set, test: {', '.join(full)}")
        return lines
