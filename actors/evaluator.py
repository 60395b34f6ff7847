"""Evaluation of the open-loop reaches against ground truth (section 3.1.3): how far the hand landed from its
target, in metres. Evaluation only: it reads ``truth/poses`` (the hand marker's world position per tick), which
no learning or control actor may; what it computes goes to metrics and reports, never back to the robot.

For each :class:`~schemas.learning.ReachTrial` the distance is ``|p(tick_reached) - p(tick_target)|`` of the
``hand_marker`` link (the target gaze was recorded while the hand was at ``p(tick_target)``). Metrics
(``metrics/evaluator/*``): ``reach_trials``, ``reach_within_8cm`` (fraction within ``within_m``),
``reach_distance_median`` [m], and the ``reach`` report after every trial.
"""

from __future__ import annotations

import json
import logging
from typing import Any

import numpy as np
from pydantic import Field

from runtime.actor import Actor, ActorConfig, Outputs
from runtime.registry import register
from schemas.base import Message
from schemas.learning import REPORT_KEY, TRIAL_KEY, ExperimentReport, ReachTrial, report_key
from schemas.metrics import METRIC_KEY, Metric, metric_key
from schemas.truth import POSES_KEY, Poses

log = logging.getLogger(__name__)


class EvaluatorConfig(ActorConfig):
    link: str = "hand_marker"
    within_m: float = Field(0.08, gt=0, description="section 3.1.3: the reach lands within 8 cm")
    keep_ticks: int = Field(600, ge=10, description="hand positions kept (a trial spans < 100 ticks)")


@register
class ReachEvaluator(Actor):
    name = "evaluator"
    inputs = {POSES_KEY: "on_poses", TRIAL_KEY: "on_trial"}
    outputs = (METRIC_KEY, REPORT_KEY)
    Config = EvaluatorConfig

    def __init__(self, config: EvaluatorConfig | None = None) -> None:
        super().__init__(config)
        self.config: EvaluatorConfig
        self.hand_at: dict[int, list[float]] = {}
        self.trials: list[dict[str, Any]] = []

    def on_poses(self, msg: Poses) -> Outputs:
        if self.config.link in msg.names:
            p = msg.position.to_numpy().reshape(-1, 3)[msg.names.index(self.config.link)]
            self.hand_at[msg.tick] = [float(x) for x in p]
            if len(self.hand_at) > self.config.keep_ticks:
                del self.hand_at[min(self.hand_at)]
        return None

    def on_trial(self, msg: ReachTrial) -> Outputs:
        target, reached = self.hand_at.get(msg.tick_target), self.hand_at.get(msg.tick_reached)
        if target is None or reached is None:
            log.warning("evaluator: no hand position for trial %d (ticks %d, %d)", msg.trial, msg.tick_target,
                        msg.tick_reached)
            return None
        d = float(np.linalg.norm(np.subtract(reached, target)))
        self.trials.append({"trial": msg.trial, "distance_m": d, "in_view": msg.in_left and msg.in_right,
                            "in_fovea": msg.in_fovea, "image_error_rad": msg.image_error_rad,
                            "target_m": target, "reached_m": reached})
        dist = [t["distance_m"] for t in self.trials]
        within = float(np.mean([x <= self.config.within_m for x in dist]))
        report = {"trials": len(self.trials), "distance_m": dist,
                  "in_view_fraction": float(np.mean([t["in_view"] for t in self.trials])),
                  "in_fovea_fraction": float(np.mean([t["in_fovea"] for t in self.trials])),
                  "within_m": self.config.within_m, "within_fraction": within,
                  "image_error_rad": [t["image_error_rad"] for t in self.trials], "per_trial": self.trials}
        out: list[tuple[str, Message]] = [
            (metric_key(self.name, "reach_trials"), Metric(name="reach_trials", value=len(dist))),
            (metric_key(self.name, "reach_within_8cm"), Metric(name="reach_within_8cm", value=within)),
            (metric_key(self.name, "reach_distance_median"),
             Metric(name="reach_distance_median", value=float(np.median(dist)), unit="m")),
            (report_key("reach"), ExperimentReport(name="reach", data_json=json.dumps(report))),
        ]
        return out

    def state_dict(self) -> dict[str, Any]:
        ticks = sorted(self.hand_at)
        return {"ticks": np.array(ticks, dtype=np.int64),
                "hand": np.array([self.hand_at[t] for t in ticks], dtype=float).reshape(-1, 3),
                "trials": self.trials}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.hand_at = {int(t): [float(x) for x in p] for t, p in zip(state["ticks"], state["hand"], strict=True)}
        self.trials = list(state["trials"])
