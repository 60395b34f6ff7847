"""The near-space map (thesis section 3.1.1): find the objects in view, foveate each in turn, memorise where.

"By having an exploratory behavior, we create a map of the localization of objects around - the peripersonal
map: 1. find an object in the visual space, 2. foveate on this object, 3. memorize the object position in body
centered (proprioceptive) coordinates."

Per tick it sees what the eyes see (``eyes/blobs``, ``eyes/features``, ``eyes/gaze``, ``eyes/fixation``):

* **Search** (``SEARCH``): the eyes hold ``search_gaze`` (where the table is) for ``search_ticks``: after the
  babbling they may be looking anywhere, following the hand.
* **Find** (:class:`Step` ``FIND``): the salient objects are the colour blobs that are not the robot's own markers
  (``hand_colours``: the hand's green, the elbow's cyan). The next one not visited in this pass (the nearest to
  the image centre, so the saccades are short) is asked of the eyes (:class:`~schemas.world.AttendGoal` on
  ``eyes/attend``).
* **Foveate** (``FOVEATE``): the eyes' reflexes saccade to it and verge symmetrically; once they have been
  ``fixating`` it for ``settle_ticks`` ticks, the gaze ``(pan, tilt, vergence)`` and the vergence distance
  ``d = (b/2) tan psi`` are memorised, with the fixation point in the head base (:func:`skills.stereo.
  head_base_point`). An object not fixated within ``timeout_ticks`` is skipped.
* When no object is left in view, those seen in this pass but not visited (out of view since a saccade) and
  those not fixated in time are looked for once more from the search gaze; then the pass ends. After
  ``passes`` passes the eyes go back to their own target (the hand) and the map is ``complete``.

**Within reach**: nearer than the farthest the robot has fixated its own hand: the eyes report the hand's fixation
distance whenever they follow it, and the learned arm-head map (``learner/model``, map ``arm_head``) covers the hand
fixations of the babbling: its smallest kernel-centre vergence is the farthest of those (``d = (b/2) tan psi``).
``default_reach_m`` until either is known.

Every memorisation publishes the whole :class:`~schemas.world.NearSpaceMap` on ``world/near_space``.

**Made anew** (re-detection): when the caregiver places the objects anew (``world/place``) or another actor finds
an object not where it was mapped, knocked over or moved (``world/remap``), the map is forgotten and the passes
start again; the map's ``generation`` counts these, so a reader can tell a new map from an old one.
"""

from __future__ import annotations

import logging
import math
from enum import StrEnum

import numpy as np
from pydantic import Field

from runtime.actor import Actor, ActorConfig, Outputs
from runtime.lockstep import TickFrame, port
from runtime.registry import register
from runtime.state import ActorState
from schemas.base import Message
from schemas.learning import GAZE_GOAL_KEY, MODEL_KEY, GazeGoal, ModelMessage
from schemas.metrics import METRIC_KEY, Metric, metric_key
from schemas.vision import (
    BLOBS_KEY,
    FEATURES_KEY,
    FIXATION_KEY,
    GAZE_KEY,
    BlobFeatures,
    FixationPoint,
    GazeState,
    StereoFeatures,
)
from schemas.world import (
    ATTEND_KEY,
    NEAR_SPACE_KEY,
    PLACE_KEY,
    REMAP_KEY,
    AttendGoal,
    NearSpaceMap,
    NearSpaceObject,
    PlaceObjects,
    RemapRequest,
)
from skills.stereo import head_base_point, psi_from_vergence, vergence_distance

log = logging.getLogger(__name__)


class NearSpaceConfig(ActorConfig):
    hand_colours: list[str] = Field(default_factory=lambda: ["green", "cyan"],
                                    description="the robot's own markers: never objects")
    settle_ticks: int = Field(8, ge=1, description="ticks of steady fixation before an object is memorised")
    timeout_ticks: int = Field(90, ge=1, description="an object not fixated within this is skipped")
    passes: int = Field(1, ge=1, description="passes over every object in view")
    default_reach_m: float = Field(0.6, gt=0, description="the reach before the hand has been fixated [m]")
    reach_margin_m: float = Field(0.1, ge=0, description="the fingers reach beyond the hand marker the eyes fixate "
                                                         "(marker to fingertips, about 0.1 m)")
    tilt_offset_m: float = Field(0.15, ge=0, description="a_1 of Table A.1: the head's geometry")
    baseline_m: float = Field(0.07, gt=0, description="interocular distance b [m] (the eyes' innate geometry)")
    image_centre: tuple[float, float] = Field((160.0, 120.0), description="to pick the nearest blob first [px]")
    search_gaze: tuple[float, float, float] | None = Field(
        (0.502, -0.953, 0.063), description="(pan, tilt, vergence) [rad] the eyes hold at the start of each pass, "
                                            "where the robot's workspace (the table) is: its HOME gaze; None: none")
    empty_after_ticks: int = Field(300, ge=1, description="nothing in view this long after the search gaze: the "
                                                          "map is complete with no object (one knocked off the "
                                                          "table; its readers go on rather than wait for ever)")
    search_ticks: int = Field(15, ge=1, description="ticks the search gaze is held before looking for objects")


class Step(StrEnum):
    SEARCH = "search"
    FIND = "find"
    FOVEATE = "foveate"
    DONE = "done"


class NearSpaceState(ActorState):
    step: Step = Step.SEARCH
    attending: str | None = None
    waited: int = 0
    fixating_for: int = 0
    visited: list[str] = []
    passes: int = 0
    objects: dict[str, NearSpaceObject] = {}
    reach_m: float | None = None
    generation: int = 0
    seen: list[str] = []
    """Objects seen in this pass (visited or not)."""
    searched_for: list[str] = []
    """The unvisited objects when the search gaze was last held in this pass (a second search for the same ones
    ends the pass: they are not to be found)."""
    skipped: list[str] = []
    """Objects not fixated in time in this pass (tried once more from the search gaze)."""
    idle: int = 0
    """Ticks in this pass with nothing in view and nothing visited yet (see ``empty_after_ticks``)."""


class NearSpaceFrame(TickFrame):
    blobs: BlobFeatures | None = port(BLOBS_KEY)
    features: StereoFeatures | None = port(FEATURES_KEY)
    gaze: GazeState | None = port(GAZE_KEY)
    fixation: FixationPoint | None = port(FIXATION_KEY)


@register
class NearSpace(Actor):
    """Builds the near-space map from the eyes' fixations."""

    name = "near_space"
    Frame = NearSpaceFrame
    State = NearSpaceState
    state: NearSpaceState
    outputs = (ATTEND_KEY, NEAR_SPACE_KEY, METRIC_KEY, GAZE_GOAL_KEY)
    Config = NearSpaceConfig
    inputs = {PLACE_KEY: "on_place", REMAP_KEY: "on_remap", MODEL_KEY: "on_model"}

    def __init__(self, config: NearSpaceConfig | None = None) -> None:
        super().__init__(config)
        self.config: NearSpaceConfig

    def on_model(self, msg: ModelMessage) -> Outputs:
        """The arm-head map's domain: the farthest hand fixation it was learned from is within reach."""
        if msg.map != "arm_head" or msg.kind != "lwr" or "vergence*" not in msg.inputs:
            return None
        import json

        from skills import lwr

        centres = lwr.from_dict(json.loads(msg.params_json)).centres
        if not len(centres):
            return None
        v = float(np.min(centres[:, msg.inputs.index("vergence*")]))
        if v > 0:
            far = vergence_distance(self.config.baseline_m, psi_from_vergence(v))
            self.state.reach_m = max(self.state.reach_m or 0.0, far)
        return None

    def on_place(self, msg: PlaceObjects) -> Outputs:
        return self._anew(f"objects placed anew (seed {msg.seed})")

    def on_remap(self, msg: RemapRequest) -> Outputs:
        return self._anew(msg.reason or "asked to")

    def _anew(self, why: str) -> Outputs:
        st = self.state
        log.info("near_space: the map is made anew: %s", why)
        st.step = Step.SEARCH if self.config.search_gaze is not None else Step.FIND
        st.attending, st.waited, st.fixating_for = None, 0, 0
        st.visited, st.passes, st.objects = [], 0, {}
        st.seen, st.searched_for, st.skipped, st.idle = [], [], [], 0
        st.generation += 1
        return None

    def on_clock(self, tick: int, frame: TickFrame) -> Outputs:
        assert isinstance(frame, NearSpaceFrame)
        st, c = self.state, self.config
        fixating = (frame.gaze is not None and frame.gaze.mode == "fixating" and frame.fixation is not None
                    and frame.fixation.valid and frame.features is not None and not frame.features.lost)
        if fixating and frame.features.target in c.hand_colours and frame.fixation.distance is not None:
            st.reach_m = max(st.reach_m or 0.0, frame.fixation.distance)  # how far its own hand has been
        if st.step == Step.DONE:
            return None
        if st.step == Step.SEARCH:
            return self._search()
        if st.step == Step.FIND:
            return self._find(tick, frame)
        st.waited += 1
        on_it = fixating and frame.features.target == st.attending
        st.fixating_for = st.fixating_for + 1 if on_it else 0
        if st.fixating_for >= c.settle_ticks:
            return self._memorise(tick, frame)
        if st.waited > c.timeout_ticks:
            log.warning("near_space: %s not fixated within %d ticks; skipped in this pass", st.attending,
                        c.timeout_ticks)
            st.visited.append(st.attending or "")
            if st.attending not in st.searched_for:
                st.skipped.append(st.attending or "")
            st.step = Step.FIND
        return None

    def _search(self) -> Outputs:
        """Look where the objects may be (the eyes hold the search gaze for ``search_ticks``), then find them."""
        st, c = self.state, self.config
        if c.search_gaze is None:
            st.step = Step.FIND
            return None
        st.waited += 1
        if st.waited == 1:
            pan, tilt, vergence = c.search_gaze
            return [(GAZE_GOAL_KEY, GazeGoal(hold=True, pan=pan, tilt=tilt, vergence=vergence))]
        if st.waited > c.search_ticks:
            st.step, st.waited = Step.FIND, 0
            return [(GAZE_GOAL_KEY, GazeGoal(hold=False))]
        return None

    def _candidates(self, blobs: BlobFeatures | None) -> list[str]:
        if blobs is None:
            return []
        cx, cy = self.config.image_centre
        seen: dict[str, float] = {}
        for b in [*blobs.left, *blobs.right]:
            if b.name in self.config.hand_colours or b.name in self.state.visited:
                continue
            seen[b.name] = min(seen.get(b.name, math.inf), math.hypot(b.u - cx, b.v - cy))
        return sorted(seen, key=lambda n: (seen[n], n))

    def _find(self, tick: int, frame: NearSpaceFrame) -> Outputs:
        st = self.state
        candidates = self._candidates(frame.blobs)
        st.seen = sorted({*st.seen, *candidates})
        if not candidates:
            # objects seen in this pass but not visited (out of view since the last saccade), or skipped once:
            # back to the search gaze to look for them again, once per such set
            left = sorted({*(n for n in st.seen if n not in st.visited), *st.skipped})
            if left and left != st.searched_for and self.config.search_gaze is not None:
                st.searched_for, st.step, st.waited = left, Step.SEARCH, 0
                st.visited = [n for n in st.visited if n not in st.skipped]
                st.skipped = []
                return None
        if candidates:
            log.info("near_space: in view %s; attending to %s (gaze %s)", candidates, candidates[0],
                     None if frame.gaze is None else (round(frame.gaze.pan, 3), round(frame.gaze.tilt, 3),
                                                      frame.gaze.mode))
            st.step, st.attending, st.waited, st.fixating_for = Step.FOVEATE, candidates[0], 0, 0
            return [(ATTEND_KEY, AttendGoal(colour=candidates[0]))]
        if not st.visited:
            st.idle += 1
            if st.idle <= self.config.empty_after_ticks:
                return None  # nothing in view yet
            log.warning("near_space: no object in view within %d ticks; the map is complete without any",
                        self.config.empty_after_ticks)
        st.idle = 0
        st.passes += 1
        st.visited, st.seen, st.searched_for, st.skipped = [], [], [], []
        out: list[tuple[str, Message]] = []
        if st.passes >= self.config.passes:
            st.step, st.attending = Step.DONE, None
            out.append((ATTEND_KEY, AttendGoal(colour=None)))  # the eyes go back to the hand
            out.append((metric_key(self.name, "objects"), Metric(name="objects", value=len(st.objects))))
        return out + [(NEAR_SPACE_KEY, self._map(tick))]

    def _memorise(self, tick: int, frame: NearSpaceFrame) -> Outputs:
        st, c = self.state, self.config
        g, f = frame.gaze, frame.fixation
        assert g is not None and f is not None and f.x is not None and f.distance is not None
        colour = st.attending or ""
        head = head_base_point(g.pan, g.tilt, (f.x, f.y or 0.0, f.z or 0.0), c.tilt_offset_m)
        reach = st.reach_m if st.reach_m is not None else c.default_reach_m
        st.objects[colour] = NearSpaceObject(
            id=colour, colour=colour, pan=g.pan, tilt=g.tilt, vergence=g.vergence, distance_m=f.distance,
            head_xyz=(float(head[0]), float(head[1]), float(head[2])), last_seen_tick=tick,
            within_reach=f.distance <= reach + c.reach_margin_m)
        st.visited.append(colour)
        st.step = Step.FIND
        return [(NEAR_SPACE_KEY, self._map(tick))]

    def _map(self, tick: int) -> NearSpaceMap:
        st = self.state
        return NearSpaceMap(tick=tick, objects=[st.objects[k] for k in sorted(st.objects)], reach_m=st.reach_m,
                            passes=st.passes, complete=st.step == Step.DONE, generation=st.generation)
