"""The Rerun blueprint shipped with each recording: the layout the viewer opens on (``baltazar view``).

One tab per developmental stage (the run's ``[[stages]]``, in order; a single ``run`` tab if none are
given), each the same layout around that stage's gate:

* left, two thirds of the width: the 3D scene the simulator logs (``/world``: bodies, the eyes' frustums)
  above the two eye images side by side (``/body/eyes/left`` and ``/body/eyes/right``, each under its
  pinhole);
* right: the stage's gate metrics (the metric keys of its ``advance`` conditions, each plotted at
  ``/metrics/<actor>/<name>``; all of ``/metrics`` for a stage without conditions), the learner's learning
  curves (``/metrics/learner``) and the supervisor's text events (``/supervisor``: stage transitions,
  crashes).
* far right, in a stage with an actor that has views of its own (:data:`ACTOR_VIEWS`): those views. The
  recogniser's: its mixture kernels in feature space (``/recogniser/likelihood``), the per-frame grasp posterior
  (``/recogniser/posterior``) and the hand crop it came from.

The time panel starts on the ``sim_time`` timeline. Pure construction: nothing is sent here; the recorder
sends it with :meth:`rerun.RecordingStream.send_blueprint` when it starts.
"""

from __future__ import annotations

from collections.abc import Sequence

import rerun as rr
import rerun.blueprint as rrb

from schemas.base import Frozen

WORLD = "/world"
EYES = ("/body/eyes/left", "/body/eyes/right")
METRICS = "/metrics"
LEARNER = "/metrics/learner"
EVENTS = "/supervisor"
TIMELINE = "sim_time"


class StageLayout(Frozen):
    """A stage's name and its gate's metric keys (``metrics/<actor>/<name>``), for its tab."""

    name: str
    metrics: tuple[str, ...] = ()
    actors: tuple[str, ...] = ()
    """The stage's actors: those in :data:`ACTOR_VIEWS` add their views to the tab."""


def _recogniser_views() -> list[rrb.View]:
    return [rrb.Spatial3DView(name="grasp likelihood (feature space)", origin="/recogniser/likelihood"),
            rrb.TimeSeriesView(name="grasp posterior", origin="/recogniser/posterior/posterior"),
            rrb.Spatial2DView(name="hand crop", origin="/recogniser/posterior/crop")]


ACTOR_VIEWS = {"recogniser": _recogniser_views}
"""Actor name -> the views of what it logs, added to the tab of a stage it is in."""


def metric_path(key: str) -> str:
    """The entity path the recorder logs a metric key at: ``metrics/a/b`` -> ``/metrics/a/b``."""
    return "/" + "/".join(rr.escape_entity_path_part(p) for p in key.split("/") if p)


def gate_view(stage: StageLayout) -> rrb.TimeSeriesView:
    """The stage's gate metrics in one plot (every metric if the stage has no gate)."""
    if not stage.metrics:
        return rrb.TimeSeriesView(name=f"{stage.name}: metrics", origin=METRICS)
    contents = [f"+ {metric_path(m)}" for m in stage.metrics]
    return rrb.TimeSeriesView(name=f"{stage.name}: gate", origin=METRICS, contents=contents)


def stage_tab(stage: StageLayout) -> rrb.Horizontal:
    """One stage's layout (see the module docstring)."""
    eyes = rrb.Horizontal(*(rrb.Spatial2DView(name=f"{path.rsplit('/', 1)[-1]} eye", origin=path)
                            for path in EYES))
    scene = rrb.Vertical(rrb.Spatial3DView(name="scene", origin=WORLD), eyes, row_shares=[2, 1])
    plots = rrb.Vertical(
        gate_view(stage),
        rrb.TimeSeriesView(name="learning curves", origin=LEARNER),
        rrb.TextLogView(name="events", origin=EVENTS),
        row_shares=[2, 2, 1],
    )
    extra = [v for a in stage.actors if a in ACTOR_VIEWS for v in ACTOR_VIEWS[a]()]
    if extra:
        return rrb.Horizontal(scene, plots, rrb.Vertical(*extra), column_shares=[2, 1, 1], name=stage.name)
    return rrb.Horizontal(scene, plots, column_shares=[2, 1], name=stage.name)


def recording_blueprint(stages: Sequence[StageLayout] = ()) -> rrb.Blueprint:
    """The whole blueprint: a tab per stage (the first one active), the time panel on ``sim_time``."""
    layouts = list(stages) or [StageLayout(name="run")]
    return rrb.Blueprint(
        rrb.Tabs(*(stage_tab(s) for s in layouts), active_tab=0),
        rrb.TimePanel(timeline=TIMELINE),
        collapse_panels=False,
    )
