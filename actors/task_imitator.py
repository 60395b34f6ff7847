"""The task imitator: program-level imitation of block-moving tasks (thesis sections 4.2 and 4.3.3; issue 12
section 4).

"1. Detect and localize objects around the demonstrator [...]. 2. Observe the sequence of task execution.
3. Segment the sequence by detecting interesting points (changes in the tracker state), in time and space.
4. Make a description of the task, as a chain of meaningful events such as grasp and release objects.
5. Perform the same task." This actor does steps 1-4:

* It holds its gaze over the table (``look_at``; its arm at ``rest``, out of its own view) with its own head
  command, so that blocks, places and the demonstrator's hands are all in view.
* Between the caregiver's ``start`` and ``end`` cues (``teacher/task``) it watches every frame: the blocks'
  colour blobs (:func:`skills.blobs.find_blobs`) and the demonstrator's working hand (skin, chapter 3's colour
  clustering fitted on the first frame it watches) in both eyes, triangulated into its head-base frame
  (:mod:`skills.task_view`), feed one rest/moving tracker per block and the grasp/release machine of Fig. 4.5
  (:mod:`skills.task_program`).
* At the end it publishes the task's description (:class:`~schemas.program.TaskObserved` on ``imitator/task``):
  the grasps and releases, the chain of world states with their spatial relations and metric positions, the moves.
  A coloured thing that is none of the known blocks is reported (``unknown``) and takes no part.

The positions are the robot's own (its stereo in its head-base frame): the demonstrator and the robot share the
table, so the VPT of the objects' positions (section 4.2, step 1) is its own view; "left of" is along the robot's
``y``.

**The replay** (``replay``, step 5: "Perform the same task"): the caregiver puts the blocks back where the task
started and cues ``replay``; the imitator then asks the grasper (``on_request``) for the observed moves in their
order (:class:`~schemas.program.MoveRequest` on ``imitator/move``, one at a time, the next when the last is
answered on ``grasper/moved``): the block by its colour, the place where the demonstration's block came to rest,
and the gaze that fixates that place (:func:`skills.arm_features.fixating_gaze`, the head model that triangulated
it: "Foveate on position k"). The whole is reported on ``imitator/replayed``; colours that are no known block are
reported there, not replayed. With ``replay`` the eyes actor runs (the grasper's gaze goals go to it), so the
watching gaze is asked of the eyes too (a held :class:`~schemas.learning.GazeGoal`, released at the demonstration's
end for the near-space map) and the arm's rest is the grasper's.

State (checkpointed): the skin model, the segmentation of the demonstration being watched, its start time.
"""

from __future__ import annotations

import logging
from typing import Any

import numpy as np
from pydantic import Field

from runtime.actor import Actor, ActorConfig, Outputs
from runtime.lockstep import TickFrame, port
from runtime.registry import register
from runtime.state import ActorState
from schemas.base import Message
from schemas.body import EYE_KEYS, JOINTS_KEY, EyeImage, JointState, MotorCommand, command_key
from schemas.imitation import CHOICE_KEY, ArmMetric, ImitationChoice, ImitationLevel
from schemas.learning import GAZE_GOAL_KEY, GazeGoal
from schemas.program import (
    MOVE_DONE_KEY,
    MOVE_REQUEST_KEY,
    TASK_CUE_KEY,
    TASK_OBSERVED_KEY,
    TASK_REPLAYED_KEY,
    MoveDone,
    MoveOutcome,
    MoveRequest,
    ObjectPosition,
    ObservedEvent,
    ObservedMove,
    ObservedState,
    ReplayedMove,
    TaskCue,
    TaskCueEvent,
    TaskEventKind,
    TaskObserved,
    TaskReplayed,
)
from skills import blobs, imitation_choice, skin, task_program, task_view
from skills.arm_features import fixating_gaze

log = logging.getLogger(__name__)

HEAD = ("head_pan", "head_tilt", "eye_left_verge", "eye_right_verge")


class TaskImitatorConfig(ActorConfig):
    look_at: tuple[float, float, float] = Field((0.45, -1.0, 0.05), description="the gaze held while watching "
                                                "(pan, tilt, vergence [rad]): the blocks scene's table, every block "
                                                "and place in both eyes")
    rest: dict[str, float] = Field(
        default_factory=lambda: {"arm_1": -0.785, "arm_2": -1.3, "arm_3": -0.84, "arm_4": -1.2, "arm_5": -0.813,
                                 "arm_6": 0.067},
        description="the arm out to the side, out of the eyes' view of the table (the grasper's rest)")
    objects: dict[str, str] = Field(default_factory=lambda: {"red": "block_red", "yellow": "block_yellow",
                                                             "blue": "block_blue"},
                                    description="blob colour -> object name: the blocks the robot knows")
    min_area: float = Field(15.0, gt=0, description="an object's blob in each eye [px]")
    hand_min_area: int = Field(40, ge=1, description="a skin component [px]")
    hand_reacquire_frames: int = Field(1, ge=1, description="frames the working hand may be lost before the skin "
                                                            "component nearest the blocks is taken instead (1: at "
                                                            "once; more keeps its track while a raised hand is out "
                                                            "of view)")
    move_threshold_m: float = Field(0.02, gt=0, description="skills.task_program.TrackerConfig.move_threshold")
    rest_velocity_m_s: float = Field(0.1, gt=0, description="... rest_velocity: a block set down is still")
    rest_frames: int = Field(5, ge=2, description="... rest_frames (at the body's frame rate)")
    visible_fraction: float = Field(0.7, gt=0, le=1, description="skills.task_view: a block partly hidden (its blob "
                                                                 "below this fraction of its full area) is not seen")
    occlusion_radius_m: float = Field(0.08, gt=0)
    hand_away_m: float = Field(0.05, gt=0)
    max_hold_offset_m: float = Field(0.10, gt=0, description="... max_hold_offset: a held block is this near the "
                                                             "hand's centroid")
    follow_tolerance: float = Field(0.5, gt=0)
    margin_m: float = Field(0.02, ge=0, description="relations: coordinates closer than this are in no order")
    elbow_max_px: float = Field(120.0, gt=0, description="the elbow marker is within this of the hand [px]")
    seen_frames: int = Field(10, ge=1, description="observations of a block at the start and at the end compared "
                                                   "for its displacement (the choice of level)")
    displaced_m: float = Field(0.04, gt=0, description="a block this far from where it was seen at the start is "
                                                       "displaced: the world's state changed")
    hand_moved_m: float = Field(0.10, gt=0, description="skills.imitation_choice: the arm moved")
    elbow_lift_m: float = Field(0.10, gt=0, description="skills.imitation_choice: the elbow's pose carries "
                                                        "information")
    level: ImitationLevel | None = Field(None, description="the level to imitate at, whatever the context (None: "
                                                           "chosen from it)")
    metric: ArmMetric | None = Field(None, description="the action level's metric (None: chosen from the elbow)")
    seed: int = Field(0, ge=0)
    settle_s: float = Field(0.0, ge=0, description="the first this of a demonstration is not watched: the caregiver "
                                                   "has just put the blocks at the task's start (the script's first "
                                                   "second is the demonstrator at rest)")
    look_tolerance_rad: float = Field(0.05, gt=0, description="with ``replay``: frames count once the eyes hold "
                                                              "the watching gaze to within this on each joint")
    replay: bool = Field(False, description="replay each task at the caregiver's cue, through the grasper's moves "
                                            "(the eyes, the near-space map and the grasper on_request run too)")


class TaskImitatorState(ActorState):
    held: bool = False
    """The gaze and the arm's rest commanded from a tick (:meth:`TaskImitator.on_clock`)."""
    skin: dict[str, Any] | None = None
    """The skin model (skills.skin.SkinModel's fields), fitted on the first frame watched."""
    sequence: int | None = None
    """The demonstration being watched (None: none)."""
    start_s: float | None = None
    segmenter: dict[str, Any] | None = None
    hand_left: list[float] | None = None
    hand_right: list[float] | None = None
    hand_lost: list[int] = [0, 0]
    """Frames since the hand was last found in each eye."""
    frames: int = 0
    hand_frames: int = 0
    unknown: list[str] = []
    last_time: float | None = None
    hand_path: list[list[float]] = []
    """The hand's head-base positions in this demonstration [m], where seen."""
    elbow_z: list[float] = []
    """The elbow marker's height near the hand, where seen [m]."""
    first_seen: dict[str, list[list[float]]] = {}
    """Each block's first ``seen_frames`` observations in this demonstration [m]."""
    last_seen: dict[str, list[list[float]]] = {}
    """... and its last ``seen_frames``."""
    full_area: dict[str, list[float]] = {}
    """Each block's largest blob area in each eye so far, at 1 m [px m^2] (skills.task_view.full_areas)."""
    plan: list[dict[str, Any]] = []
    """The last demonstration's moves to replay: object, its end place [m]; with its sequence in ``plan_for``."""
    plan_for: int | None = None
    replaying: int | None = None
    """The task being replayed (None: none)."""
    outcomes: list[str] = []
    """The replay's answered moves so far (MoveOutcome values)."""


class TaskImitatorFrame(TickFrame):
    left: EyeImage | None = port(EYE_KEYS["left"])
    right: EyeImage | None = port(EYE_KEYS["right"])
    joints: JointState | None = port(JOINTS_KEY)


@register
class TaskImitator(Actor):
    name = "task_imitator"
    inputs = {TASK_CUE_KEY: "on_cue", MOVE_DONE_KEY: "on_move_done"}
    Frame = TaskImitatorFrame
    State = TaskImitatorState
    state: TaskImitatorState
    outputs = (TASK_OBSERVED_KEY, CHOICE_KEY, command_key("task_imitator"), GAZE_GOAL_KEY, MOVE_REQUEST_KEY,
               TASK_REPLAYED_KEY)
    Config = TaskImitatorConfig
    checkpoint_on = "clock"

    def __init__(self, config: TaskImitatorConfig | None = None) -> None:
        super().__init__(config)
        self.config: TaskImitatorConfig
        c = self.config
        self._view = task_view.TaskViewConfig(objects=dict(c.objects), min_area=c.min_area,
                                              visible_fraction=c.visible_fraction, hand_min_area=c.hand_min_area,
                                              hand_reacquire_frames=c.hand_reacquire_frames)
        self._tracker = task_program.TrackerConfig(
            move_threshold=c.move_threshold_m, follow_tolerance=c.follow_tolerance, rest_velocity=c.rest_velocity_m_s,
            rest_frames=c.rest_frames, occlusion_radius=c.occlusion_radius_m, hand_away=c.hand_away_m,
            max_hold_offset=c.max_hold_offset_m)
        self._axis = task_program.RelationAxis(axis=1, left_positive=True, margin=c.margin_m)
        self._ranges = [r for r in blobs.DEFAULT_RANGES if r.name in c.objects or r.name not in ("green", "cyan")]
        self._choice = imitation_choice.ChoiceConfig(hand_moved_m=c.hand_moved_m, elbow_lift_m=c.elbow_lift_m)

    def on_start(self) -> Outputs:
        c = self.config
        pan, tilt, verge = c.look_at
        if c.replay:  # the eyes command the head, the grasper the arm
            return [(GAZE_GOAL_KEY, GazeGoal(hold=True, pan=pan, tilt=tilt, vergence=verge))]
        names = [*HEAD, *c.rest]
        return [(command_key(self.name), MotorCommand(names=names, values=[pan, tilt, verge, verge,
                                                                            *c.rest.values()]))]

    def on_cue(self, msg: TaskCue) -> Outputs:
        st = self.state
        if msg.event == TaskCueEvent.REPLAY:
            return self._replay(msg.sequence)
        if msg.event == TaskCueEvent.REPLAYED:
            # the caregiver's patience ran out first: what was done is reported
            return self._replayed() if st.replaying == msg.sequence else None
        if msg.event == TaskCueEvent.START:
            hold = self.on_start() if self.config.replay else None
            st.sequence, st.start_s, st.frames, st.hand_frames, st.unknown = msg.sequence, None, 0, 0, []
            st.segmenter = task_program.new_state(self.config.objects.values(), self._tracker, self._axis).to_dict()
            st.hand_left = st.hand_right = None
            st.hand_lost = [0, 0]
            st.last_time, st.full_area, st.hand_path, st.elbow_z = None, {}, [], []
            st.first_seen, st.last_seen = {}, {}
            return hold
        if st.sequence != msg.sequence:
            return None
        out = self._describe()
        st.sequence, st.segmenter = None, None
        if self.config.replay:  # the eyes free for the near-space map of the blocks put back
            out = [*(out or []), (GAZE_GOAL_KEY, GazeGoal(hold=False))]
        return out

    # ------------------------------------------------------------------------------------------ the replay

    def _replay(self, sequence: int) -> Outputs:
        st = self.state
        if not self.config.replay:
            return None
        if st.plan_for != sequence:
            log.warning("task_imitator: replay of task %d asked, but its demonstration was not watched", sequence)
            st.plan = []
        st.replaying, st.outcomes = sequence, []
        return self._ask_next() or self._replayed()

    def _ask_next(self) -> Outputs:
        """The next move of the plan (None: none left)."""
        st = self.state
        k = len(st.outcomes)
        if st.replaying is None or k >= len(st.plan):
            return None
        move = st.plan[k]
        colour = {v: c for c, v in self.config.objects.items()}[move["object"]]
        place = tuple(float(x) for x in move["place"])
        try:
            gaze = fixating_gaze(place, self._view.head.baseline, eye_offset=self._view.head.eye_offset)
        except ValueError as e:
            log.warning("task_imitator: task %d move %d: %s; skipped", st.replaying, k, e)
            st.outcomes = [*st.outcomes, MoveOutcome.NOT_PUT.value]
            return self._ask_next()
        log.info("task_imitator: task %d: move %d: %s to %s", st.replaying, k, move["object"],
                 [round(x, 3) for x in place])
        return [(MOVE_REQUEST_KEY, MoveRequest(sequence=st.replaying, move=k, object=colour, place=place,
                                               place_gaze=gaze))]

    def on_move_done(self, msg: MoveDone) -> Outputs:
        st = self.state
        if st.replaying != msg.sequence or msg.move != len(st.outcomes):
            return None
        st.outcomes = [*st.outcomes, msg.outcome.value]
        return self._ask_next() or self._replayed()

    def _replayed(self) -> Outputs:
        st = self.state
        assert st.replaying is not None
        moves = [ReplayedMove(object=m["object"], place=tuple(m["place"]), outcome=MoveOutcome(o))
                 for m, o in zip(st.plan, st.outcomes, strict=False)]
        msg = TaskReplayed(sequence=st.replaying, moves=moves, unknown=list(st.unknown),
                           skipped=len(st.plan) - len(moves))
        log.info("task_imitator: task %d replayed: %s", st.replaying, ", ".join(o for o in st.outcomes) or "no move")
        st.replaying = None
        return [(TASK_REPLAYED_KEY, msg)]

    # ------------------------------------------------------------------------------------------ frames

    def on_clock(self, tick: int, frame: TickFrame) -> Outputs:
        st = self.state
        hold = None
        if not st.held:
            # on_start's command is lost when the body is not yet listening (both start with the run, in either
            # order; measured: the arm left over the table knocked the blocks from under the demonstrator's hand);
            # a tick's output reaches it, so the gaze and the arm are held from the first tick, the same every run
            st.held, hold = True, self.on_start()
        return self._watch(frame) or hold

    def _watch(self, frame: TickFrame) -> Outputs:
        assert isinstance(frame, TaskImitatorFrame)
        st = self.state
        if st.sequence is None or frame.left is None or frame.right is None or frame.joints is None:
            return None
        assert frame.left.header is not None
        now = frame.left.header.sim_time
        q = dict(zip(frame.joints.names, frame.joints.q.to_numpy().tolist(), strict=True))
        angles = task_view.head_angles(q)
        if angles is None:
            return None
        if self.config.replay and not self._at_look(angles):
            # the eyes still turning to the watching gaze (images and joints of a moving head: not used), or taken
            # by another (the near-space map's search, or its end letting go of the eyes): asked for again
            return self.on_start()
        if st.start_s is None:
            st.start_s = now  # the first frame watched
        t = now - st.start_s
        if t < self.config.settle_s:
            return None  # the blocks just placed anew (jumped there from where the last task left them) settle
        if st.last_time is not None and t <= st.last_time:
            return None  # a replayed tick
        rgb_l, rgb_r = frame.left.rgb.to_numpy(), frame.right.rgb.to_numpy()
        camera = (frame.left.fx, frame.left.fy, frame.left.cx, frame.left.cy)
        found_l = [b for b in blobs.find_blobs(rgb_l, self._ranges).values() if b is not None]
        found_r = [b for b in blobs.find_blobs(rgb_r, self._ranges).values() if b is not None]
        seg = task_program.SegmenterState.from_dict(st.segmenter) if st.segmenter else \
            task_program.new_state(self.config.objects.values(), self._tracker, self._axis)
        resting = [tr.name for tr in seg.tracks if tr.mode is task_program.ObjectState.REST]
        full = task_view.full_areas({k: (v[0], v[1]) for k, v in st.full_area.items()}, found_l, found_r,
                                    self._view, angles, camera, only=resting)
        st.full_area = {k: [a, b] for k, (a, b) in full.items()}
        objects = task_view.object_positions(found_l, found_r, angles, camera, self._view, full, scaled=True)
        for colour in task_view.unknown_colours(found_l, found_r, self._view):
            if colour not in st.unknown:
                log.warning("task_imitator: a %s object that is none of the known blocks: reported, not replayed",
                            colour)
                st.unknown = [*st.unknown, colour]
        hand = None
        model = self._skin(rgb_l)
        if model is not None:
            track = task_view.HandTrack(None if st.hand_left is None else tuple(st.hand_left),  # type: ignore[arg-type]
                                        None if st.hand_right is None else tuple(st.hand_right),  # type: ignore[arg-type]
                                        st.hand_lost[0], st.hand_lost[1])
            colours = list(self.config.objects)
            start = (task_view.mean_uv(found_l, colours), task_view.mean_uv(found_r, colours))
            hand, track = task_view.hand_position(rgb_l, rgb_r, model, track, angles, camera, start, self._view)
            st.hand_left = None if track.left is None else list(track.left)
            st.hand_right = None if track.right is None else list(track.right)
            st.hand_lost = [track.lost_left, track.lost_right]
            if hand is not None:
                st.hand_path = [*st.hand_path, list(hand)]
            # the elbow near the hand, or where the hand was last seen (a raised hand may leave the view first)
            elbow = self._elbow(rgb_l, rgb_r, track, angles, camera)
            if elbow is not None:
                st.elbow_z = [*st.elbow_z, elbow[2]]
        n = self.config.seen_frames
        for name, p in objects.items():
            if p is not None:
                first = st.first_seen.get(name, [])
                if len(first) < n:
                    st.first_seen = {**st.first_seen, name: [*first, list(p)]}
                st.last_seen = {**st.last_seen, name: [*st.last_seen.get(name, []), list(p)][-n:]}
        seg, events = task_program.update(seg, task_program.Frame(time=t, hand=hand, objects=objects))
        for ev in events:
            log.info("task_imitator: task %s: %s %s at %.2f s", st.sequence, ev.kind.value, ev.obj, ev.time)
        st.segmenter, st.last_time = seg.to_dict(), t
        st.frames += 1
        st.hand_frames += hand is not None
        return None

    def _at_look(self, angles: tuple[float, float, float, float]) -> bool:
        """The head at the watching gaze (``look_at``), within ``look_tolerance_rad`` on each joint."""
        pan, tilt, verge = self.config.look_at
        return max(abs(a - b) for a, b in zip(angles, (pan, tilt, verge, verge), strict=True)) <= \
            self.config.look_tolerance_rad

    def _elbow(self, rgb_l: np.ndarray, rgb_r: np.ndarray, track: task_view.HandTrack,
               angles: tuple[float, float, float, float],
               camera: tuple[float, float, float, float]) -> tuple[float, float, float] | None:
        """The demonstrator's elbow marker next to its working hand, triangulated [m] (None: not in both eyes)."""
        return task_view.marker_point(rgb_l, rgb_r, blobs.CYAN, track, angles, camera, self.config.elbow_max_px,
                                      config=self._view)

    def _skin(self, rgb: np.ndarray) -> skin.SkinModel | None:
        st = self.state
        if st.skin is not None:
            return skin.SkinModel(**st.skin)
        model = skin.fit_skin_model(rgb, seed=self.config.seed)
        if model is not None:
            st.skin = {"mean": list(model.mean), "cov": [list(r) for r in model.cov], "threshold": model.threshold,
                       "min_luma": model.min_luma, "luma_normalised": model.luma_normalised}
        return model

    def _describe(self) -> Outputs:
        st = self.state
        assert st.sequence is not None
        if st.segmenter is None:
            seg = task_program.new_state(self.config.objects.values(), self._tracker, self._axis)
        else:
            seg = task_program.SegmenterState.from_dict(st.segmenter)
        task = task_program.describe_task(seg)
        events = [ObservedEvent(kind=TaskEventKind(e.kind.value), object=e.obj, time=e.time,
                                detected_time=float(e.detected_time or e.time), position=_p3(e.position),
                                cue="" if e.cue is None else e.cue.value)
                  for e in task_program.confirmed_events(seg) if e.position is not None]
        states = [ObservedState(time=s.time,
                                positions=[ObjectPosition(name=n, position=_p3(p)) for n, p in s.positions.items()],
                                relations=s.relation_strings()) for s in task.states]
        moves = [ObservedMove(object=m.obj, grasp_time=float(m.grasp_time or 0.0),
                              release_time=float(m.release_time or 0.0),
                              start=_p3(m.from_position if m.from_position is not None else m.to_position),
                              end=_p3(m.to_position)) for m in task.moves]
        displaced = sum(
            float(np.linalg.norm(np.median(st.last_seen[k], axis=0) - np.median(v, axis=0))) > self.config.displaced_m
            for k, v in st.first_seen.items() if st.last_seen.get(k))
        evidence = imitation_choice.Evidence(moves=len(moves), displaced=displaced,
                                             hand_displacement_m=imitation_choice.displacement(st.hand_path),
                                             elbow_lift_m=imitation_choice.lift(st.elbow_z),
                                             elbow_frames=len(st.elbow_z))
        c = self.config
        choice = imitation_choice.choose(
            evidence, self._choice, level=None if c.level is None else imitation_choice.Level(c.level.value),
            metric=None if c.metric is None else imitation_choice.ArmMetric(c.metric.value))
        msg: Message = TaskObserved(sequence=st.sequence, start_s=st.start_s or 0.0, frames=st.frames,
                                    hand_frames=st.hand_frames, hand_displacement_m=evidence.hand_displacement_m,
                                    elbow_lift_m=evidence.elbow_lift_m, elbow_frames=evidence.elbow_frames,
                                    events=events, states=states, moves=moves, unknown=list(st.unknown))
        chosen = ImitationChoice(sequence=st.sequence, level=ImitationLevel(choice.level.value),
                                 metric=None if choice.metric is None else ArmMetric(choice.metric.value),
                                 reason=choice.reason, moves=evidence.moves, displaced=displaced,
                                 hand_displacement_m=evidence.hand_displacement_m,
                                 elbow_lift_m=evidence.elbow_lift_m, elbow_frames=evidence.elbow_frames)
        log.info("task_imitator: demonstration %d: imitate at the %s level%s: %s", st.sequence, choice.level.value,
                 "" if choice.metric is None else f" ({choice.metric.value})", choice.reason)
        # the program (section 4.3.3's list): foveate on the object, grasp it, foveate on position k, release it;
        # one request to the grasper per grasp, with the place that follows it
        actions = task_program.replay_actions(task)
        st.plan = [{"object": g.obj, "place": [float(x) for x in p.position]}
                   for g, p in zip(actions[1::4], actions[2::4], strict=True) if p.position is not None]
        st.plan_for = st.sequence
        log.info("task_imitator: task %d: %d events, %d moves (%s), %d/%d frames with the hand", st.sequence,
                 len(events), len(moves), ", ".join(m.object for m in moves), st.hand_frames, st.frames)
        return [(TASK_OBSERVED_KEY, msg), (CHOICE_KEY, chosen)]


def _p3(p: Any) -> tuple[float, float, float]:
    a = [float(x) for x in p]
    return a[0], a[1], a[2]
