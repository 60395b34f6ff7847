"""The progress line printed every few seconds when the output is not a terminal (no live display): elapsed
time, stage, the learner's samples and the current stage's gate metrics against their thresholds."""

from __future__ import annotations

from collections.abc import Mapping, Sequence

from schemas.learning import LearnerProgress
from supervisor.config import Condition
from supervisor.stages import holds

SAMPLES_METRIC = "metrics/learner/samples"


def _elapsed(seconds: float) -> str:
    minutes, s = divmod(int(max(0.0, seconds)), 60)
    return f"{minutes}:{s:02d}"


def progress_line(elapsed_s: float, stage: str, learner: LearnerProgress | None, metrics: Mapping[str, float],
                  gate: Sequence[Condition]) -> str:
    """E.g. ``progress 2:05 stage stage-1, samples 812/2000 (babbling), gate learner/smm_within_0_05 0.95 >= 0.9
    met, reacher/reach_in_view none (needs >= 0.99)``. ``learner``: its last ``learner/progress`` (else the
    ``metrics/learner/samples`` metric, else none); ``metrics``: the latest value of each metric key."""
    if learner is not None:
        samples = f"{learner.samples}/{learner.budget} ({learner.phase})"
    elif SAMPLES_METRIC in metrics:
        samples = f"{metrics[SAMPLES_METRIC]:g}"
    else:
        samples = "none yet"
    parts = []
    for c in gate:
        value = metrics.get(c.metric)
        name = c.metric.removeprefix("metrics/")
        if value is None:
            parts.append(f"{name} none (needs {c.op} {c.threshold:g})")
        else:
            parts.append(f"{name} {value:.4g} {c.op} {c.threshold:g} met" if holds(c, metrics)
                         else f"{name} {value:.4g} (needs {c.op} {c.threshold:g})")
    return (f"progress {_elapsed(elapsed_s)} stage {stage}, samples {samples}, "
            + (f"gate {', '.join(parts)}" if parts else "no gate"))
