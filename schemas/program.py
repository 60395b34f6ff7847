"""Program-level imitation domain: block-moving tasks shown by the demonstrator and the robot's segmentation of them
(thesis sections 4.2 "Program-level imitation" and 4.3.3; issue 12 section 4).

* ``world/task`` (:class:`TaskRequest`): the caregiver (the ``task_teacher`` actor) asks for task ``sequence``: the
  blocks placed at random by ``seed`` and the demonstrator, at ``azimuth_deg``, moving them in a random chain of
  2-4 moves (:func:`sim.demonstrator.task_demos.random_task`). The world's message: the body applies it
  (:meth:`sim.body_sim.BodySim.demonstrate_task`).
* ``truth/task`` (:class:`ScriptedTask`): the script the body plays, with the times of its grasps and releases and
  where the blocks start and end. Ground truth, for the teacher's schedule and the evaluation only.
* ``teacher/task`` (:class:`TaskCue`): what the robot is told: a demonstration starts, it ends.
* ``imitator/task`` (:class:`TaskObserved`): at a demonstration's end, the robot's description of it: the grasp and
  release events it detected and the chain of world states (Fig. 4.6).
* ``evaluator/program`` (:class:`ProgramScore`): per task, the detected events against the script's.
* The replay (step 5 of section 4.2's algorithm): the caregiver puts the blocks back where the task started and
  cues ``replay``; the task imitator asks the grasper for the moves one at a time (``imitator/move``,
  :class:`MoveRequest`: take this block, put it at this place), the grasper answers each (``grasper/moved``,
  :class:`MoveDone`) and the imitator reports the whole (``imitator/replayed``, :class:`TaskReplayed`); the
  caregiver cues ``replayed`` and the evaluator scores the blocks' true final places against the demonstration's
  (``evaluator/replay``, :class:`ReplayScore`).

Positions in the robot's head-base frame (x forward, y to the robot's left, z up) [m], as its eyes triangulate
them; the script's are in the table frame (x away from the robot, y to its left, origin the table top's centre).
"""

from __future__ import annotations

from enum import StrEnum

from pydantic import Field

from schemas.base import Frozen, Message
from schemas.registry import KEYS

Point2 = tuple[float, float]
Point3 = tuple[float, float, float]


class TaskEventKind(StrEnum):
    GRASP = "grasp"
    RELEASE = "release"


class TaskCueEvent(StrEnum):
    START = "start"  #: a demonstration starts
    END = "end"  #: it ends
    REPLAY = "replay"  #: the blocks are back where the task started: the robot's turn
    REPLAYED = "replayed"  #: the robot's turn is over (its report, or the caregiver's patience, ran out)


class MoveOutcome(StrEnum):
    PLACED = "placed"  #: taken, carried and let go at the place
    NOT_GRASPED = "not_grasped"  #: the grasp failed (not reached, no touch, not held): nothing carried
    NOT_PUT = "not_put"  #: held, but the hand did not get over the place (the servo stalled or lost it)
    NOT_FOUND = "not_found"  #: the block is not in the near-space map


class TaskRequest(Message):
    """Task ``sequence``: the blocks placed by ``seed``, the demonstrator at ``azimuth_deg`` (``distance`` m from
    the table centre, None: the scene's) moving them in ``n_moves`` moves (None: 2-4 at random)."""

    sequence: int = Field(ge=0)
    seed: int = Field(ge=0, lt=2**31)
    azimuth_deg: float = Field(180.0, allow_inf_nan=False)
    distance: float | None = Field(None, gt=0, allow_inf_nan=False)
    n_moves: int | None = Field(None, ge=1, le=8)


class ScriptedMove(Frozen):
    """One move of the script: ``block`` from where it lies to ``dest`` (a target place or a free spot) at
    ``dest_xy`` (table frame [m]); grasped ``t_grasp`` and released ``t_release`` seconds after the script's
    start."""

    block: str
    dest: str
    dest_xy: Point2
    t_grasp: float = Field(ge=0)
    t_release: float = Field(ge=0)


class BlockXY(Frozen):
    """Where a block lies (table frame [m])."""

    name: str
    xy: Point2


class ScriptedTask(Message):
    """The task the body plays for request ``sequence`` (ground truth): started at sim time ``start_s``, ``length_s``
    long; the blocks' places before (``initial``) and after (``final``)."""

    sequence: int = Field(ge=0)
    seed: int = Field(ge=0)
    start_s: float = Field(ge=0)
    length_s: float = Field(ge=0)
    moves: list[ScriptedMove]
    initial: list[BlockXY]
    final: list[BlockXY]


class TaskCue(Message):
    """The caregiver's word: demonstration ``sequence`` starts or ends; ``last``: no other follows. ``shown``: what
    is shown, "task" or a gesture script's name, for the evaluation (the robot uses none of it: it finds out)."""

    sequence: int = Field(ge=0)
    event: TaskCueEvent
    last: bool = False
    shown: str | None = None


class ObservedEvent(Frozen):
    """A grasp or a release the robot detected (:class:`skills.task_program.TaskEvent`): of ``object``, marked at
    ``time`` (seconds since the demonstration's start) and decided at ``detected_time``; the object at
    ``position`` (head-base frame [m]); ``cue`` what gave it away (motion, occlusion, still)."""

    kind: TaskEventKind
    object: str
    time: float
    detected_time: float
    position: Point3
    cue: str


class ObjectPosition(Frozen):
    name: str
    position: Point3


class ObservedState(Frozen):
    """A world state of the chain (Fig. 4.6): at ``time`` [s since the start], every object's metric position and
    the spatial relations between them ("block_red left of block_blue", "A between B and C"), in the robot's
    view (left: its y)."""

    time: float
    positions: list[ObjectPosition]
    relations: list[str]


class ObservedMove(Frozen):
    object: str
    grasp_time: float
    release_time: float
    start: Point3
    end: Point3


class TaskObserved(Message):
    """The robot's description of demonstration ``sequence`` (section 4.2's steps 2-4): the events, the chain of
    states and the moves; ``frames`` the frames watched, ``hand_frames`` those with the hand found, ``unknown``
    the coloured things seen that are not a known object (reported, not replayed). Times are seconds since
    ``start_s``, the sim time of the first frame watched."""

    sequence: int = Field(ge=0)
    start_s: float = Field(ge=0)
    frames: int = Field(ge=0)
    hand_frames: int = Field(ge=0)
    hand_displacement_m: float | None = Field(None, ge=0)
    """How far the hand went from where it started (skills.imitation_choice.displacement; None: never seen)."""
    elbow_lift_m: float | None = Field(None, ge=0)
    """The range of the elbow marker's height near the hand (skills.imitation_choice.lift; None: never seen)."""
    elbow_frames: int = Field(0, ge=0)
    events: list[ObservedEvent]
    states: list[ObservedState]
    moves: list[ObservedMove]
    unknown: list[str] = []


class ProgramScore(Message):
    """Task ``sequence`` as segmented, against the script (evaluation only): events matched by object and kind
    within ``max_lag_s`` (``matched`` of ``detected`` detected and ``scripted`` scripted), the median timing error
    [s] of the matched; ``moves_correct`` whether the detected moves are the script's (same objects, same order);
    ``relations_correct`` whether the last observed world state's spatial relations are those of the blocks'
    true final places (along the robot's y, the same margin); ``relations`` the observed final ones."""

    sequence: int = Field(ge=0)
    scripted: int = Field(ge=0)
    detected: int = Field(ge=0)
    matched: int = Field(ge=0)
    timing_error_s: float | None = Field(None, ge=0)
    moves_correct: bool
    relations_correct: bool
    relations: list[str]


class MoveRequest(Message):
    """Move ``move`` of the replay of task ``sequence``: take the block seen as colour ``object`` and put it down at
    ``place`` (head-base frame [m], where the demonstration's block came to rest), which the eyes fixate at
    ``place_gaze`` (pan, tilt, symmetric vergence [rad]: :func:`skills.arm_features.fixating_gaze`)."""

    sequence: int = Field(ge=0)
    move: int = Field(ge=0)
    object: str = Field(min_length=1)
    place: Point3
    place_gaze: Point3


class MoveDone(Message):
    """The grasper's answer to a :class:`MoveRequest`: its ``outcome``, why (``reason``)."""

    sequence: int = Field(ge=0)
    move: int = Field(ge=0)
    object: str
    outcome: MoveOutcome
    reason: str = ""


class ReplayedMove(Frozen):
    object: str
    place: Point3
    outcome: MoveOutcome


class TaskReplayed(Message):
    """The robot's replay of task ``sequence``: each move asked of the grasper and its outcome; ``unknown``: the
    colours seen in the demonstration that are no known block (reported, not replayed); ``skipped``: moves of
    blocks not seen (no place to take them from)."""

    sequence: int = Field(ge=0)
    moves: list[ReplayedMove]
    unknown: list[str] = []
    skipped: int = Field(0, ge=0)


class ReplayScore(Message):
    """The replay of task ``sequence`` against its demonstration (evaluation only, from the true poses): ``success``
    when the blocks' final spatial relations (along the robot's y, :func:`skills.task_program.relations`) are the
    demonstration's and every block lies within ``tolerance_m`` of where the demonstration left it;
    ``errors_m`` per block (table plane)."""

    sequence: int = Field(ge=0)
    success: bool
    relations_correct: bool
    max_error_m: float = Field(ge=0)
    tolerance_m: float = Field(gt=0)
    errors_m: list[BlockXY]
    relations: list[str]
    placed: int = Field(ge=0)
    moves: int = Field(ge=0)


TASK_KEY = KEYS.declare("world/task", TaskRequest)
TASK_TRUTH_KEY = KEYS.declare("truth/task", ScriptedTask)
TASK_CUE_KEY = KEYS.declare("teacher/task", TaskCue)
TASK_OBSERVED_KEY = KEYS.declare("imitator/task", TaskObserved)
PROGRAM_SCORE_KEY = KEYS.declare("evaluator/program", ProgramScore)
MOVE_REQUEST_KEY = KEYS.declare("imitator/move", MoveRequest)
MOVE_DONE_KEY = KEYS.declare("grasper/moved", MoveDone)
TASK_REPLAYED_KEY = KEYS.declare("imitator/replayed", TaskReplayed)
REPLAY_SCORE_KEY = KEYS.declare("evaluator/replay", ReplayScore)
