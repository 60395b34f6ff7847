"""What the figures of section 2.4.4 measure in a servo episode (:class:`schemas.servo.ServoEpisode`).

* The **perturbation** of the first task (centering, px) when task ``k`` joins the stack at iteration ``t_k``:
  ``||e_1||`` over the iterations from ``t_k`` to the next task's start (or the end), its maximum and mean
  (Figs. 2.11 and 2.13: "the amplitude of the perturbation", "the perturbation average").
* The **recovery**: iterations from ``t_k`` until ``||e_1||`` is back under ``recovered_px`` (2 px) after its peak
  (0 when it never left); None when it never came back (Fig. 2.11: "eliminate the error after 30 iterations").
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from schemas.servo import Outcome, ServoEpisode

RECOVERED_PX = 2.0


@dataclass(frozen=True)
class Perturbation:
    task: str  #: the task that joined
    start: int  #: the iteration it joined
    max_px: float
    mean_px: float
    recovery_iterations: int | None


def perturbations(ep: ServoEpisode, recovered_px: float = RECOVERED_PX) -> list[Perturbation]:
    """One :class:`Perturbation` per task after the first that joined the stack, in order."""
    e1 = np.array([row[0] for row in ep.errors], dtype=np.float64)
    joined = sorted((s, i) for i, s in enumerate(ep.task_start) if i > 0 and s > 0)
    out = []
    for n, (start, i) in enumerate(joined):
        end = joined[n + 1][0] if n + 1 < len(joined) else len(e1)
        seg = e1[start:end] if end > start else e1[start:start + 1]
        if seg.size == 0:
            continue
        peak = int(np.argmax(seg))
        after = seg[peak:]
        if seg[peak] < recovered_px:
            rec: int | None = 0
        else:
            below = np.flatnonzero(after < recovered_px)
            rec = int(peak + below[0]) if below.size else None
        out.append(Perturbation(ep.tasks[i], start, float(seg.max()), float(seg.mean()), rec))
    return out


def converged(ep: ServoEpisode) -> bool:
    return ep.outcome == Outcome.CONVERGED
