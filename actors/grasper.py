"""Reaching for and grasping objects (thesis sections 3.1.2-3.1.3): open loop with the arm-head map, then
Table 3.1's servo, then the approach until touch, the grasp, the lift and the robot's own verdict.

Stage 2 starts from what stage 1 learned: the learner's ``arm_head`` map (the arm posture that brings the hand to
a fixated gaze, the free upper-arm rotation kept) and ``head_arm`` map (its forward counterpart, from which the
first local Jacobian is derived), and the near-space map (:mod:`actors.near_space`) of the objects in view.

Per trial (:class:`Step`), for the next object of the map within reach:

* ``REST``, ``VIA``: the arm waits out to the side above the table (``rest``) and comes to the object from over it
  (the open-loop posture below, raised by the lift primitive), the hand taking the trial's pre-shape; the eyes hold
  the object's memorised gaze (:class:`~schemas.learning.GazeGoal`).
* ``REACH`` (open loop, 3.1.2): the arm moves, in one position command, to ``arm_head(g*, r)`` for the gaze ``g*``
  of the point ``approach_px`` above the object in the image; after ``settle_ticks`` the hand is near it, in view.
* ``SERVO`` (closed loop, Table 3.1, :func:`skills.local_jacobians.step`): the hand marker's stereo features
  ``y = [(u_l+u_r)/2, (v_l+v_r)/2, u_l-u_r]`` are driven to the object's plus the grasp's offset and the approach,
  one step every ``servo_ticks`` ticks, with local Jacobians per region (Mahalanobis in joint space), the
  model-quality switched Broyden rate and the 10 % truncated pseudo-inverse (a joint the body clamped at a limit
  sits out); until ``|y* - y| < E``, unreachable, lost or singular. The trial is published
  (:class:`~schemas.grasp.ReachToObject` on ``grasp/reach``; the evaluator measures the open-loop error in cm).

The first local Jacobian: ``d(gaze)/dq`` of the learned ``head_arm`` map (:func:`skills.lwr.jacobian`) in pixels
(``u ~ fx pan``, ``v ~ -fy tilt``, disparity ``~ 2 fx vergence``): the learned map, never the kinematics.

With ``grasp``: then ``APPROACH``, the target lowered ``descend_px`` per iteration until any touch sensor feels
contact (section 3.1.3: "the hand closing after touch"; a power grasp waits for the palm, ``touch_patience``
iterations at most); ``CLOSE``, the hand motors to the trial's :class:`GraspShape` (power or precision); ``LIFT``,
the hand raised by a motor primitive (the elbow flexes, ``lift_rad``) and held ``hold_ticks``, recording touch and
both eyes' blobs (and the left eye's hand views, ``grasp/hand_views``); the outcome judged from those senses
(:func:`skills.grasp_outcome.judge_grasp`) and published as :class:`~schemas.grasp.GraspTrial` (the affordance
learner's input); then ``RETREAT`` upwards (the lift primitive) and back to
rest. With ``place_each_trial`` the caregiver places the objects anew (``world/place``, one of ``present`` at a
time if given) and the next trial waits for the new map; an object lost on the way asks for a new map
(``world/remap``). Power grasps succeed in the simulator (32 of 33 in fig-3.2), precision grips in 5 of 17
(RESULTS.md; issue 10).

With ``on_request`` the trials are the moves of the program-level replay (thesis section 4.3.3, Fig. 4.13; issue
12 section 4), asked for by the task imitator (:class:`~schemas.program.MoveRequest` on ``imitator/move``, queued):
the block is taken as a trial's object (the map made anew at a replay's first move); once held, ``CARRY``: the eyes
to the request's place gaze ("foveate on position k") and the arm to the arm-head map's posture above the place,
raised by the lift primitive; ``PUT``: Table 3.1's servo of the marker to the place (the image centre, the eyes
fixating it) plus the marker-to-object offset it had at the touch, ``approach_px`` above; ``LOWER``: down
``descend_px`` per iteration to that height and ``lower_beyond_px`` on; ``RELEASE``: the hand opens. Each move is
answered (:class:`~schemas.program.MoveDone` on ``grasper/moved``: placed, not grasped, not put, not found).

With ``oriented_precision`` (the default) the precision grip's approach is section 3.1.3's two tasks
(:data:`ORIENTED_PRECISION`): after the marker's servo to above the object, one exploratory move per joint (the
arm's and the wrist's) measures the Jacobian of the thumb tip (the hand's lowest image point) and the marker; the
thumb tip is then servoed from above the object down to its touch (approaching), the marker in that task's null
space (orienting: how the hand is turned), with the object's features from its most complete view
(:mod:`skills.orienting`); after the close both points are servoed back up the same way (the lift).
"""

from __future__ import annotations

import json
import logging
import math
from enum import StrEnum
from typing import Any

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, model_validator

from runtime.actor import Actor, ActorConfig, Outputs
from runtime.lockstep import TickFrame, port
from runtime.registry import register
from runtime.state import ActorState, Array
from schemas.base import Message, NDArray
from schemas.body import (
    EYE_KEYS,
    JOINTS_KEY,
    MOTORS_KEY,
    TOUCH_KEY,
    EyeImage,
    JointState,
    MotorCommand,
    MotorState,
    Touch,
    command_key,
)
from schemas.grasp import HAND_VIEWS_KEY, REACH_KEY, TRIAL_KEY, GraspTrial, GraspType, HandViews, ReachToObject
from schemas.learning import GAZE_GOAL_KEY, MODEL_KEY, GazeGoal, ModelMessage
from schemas.metrics import METRIC_KEY, Metric, metric_key
from schemas.program import MOVE_DONE_KEY, MOVE_REQUEST_KEY, MoveDone, MoveOutcome, MoveRequest
from schemas.vision import BLOBS_KEY, BlobFeatures, BlobObservation
from schemas.world import (
    NEAR_SPACE_KEY,
    PLACE_KEY,
    REMAP_KEY,
    NearSpaceMap,
    NearSpaceObject,
    PlaceObjects,
    RemapRequest,
)
from skills import grasp_outcome as go
from skills import joint_limits as jl
from skills import local_jacobians as lj
from skills import lwr
from skills import put_down as pd
from skills.arm_features import fixating_gaze
from skills.hand_segment import hand_vector, lowest_point, segment_hand
from skills.orienting import orienting_step, probe_column
from skills.stereo import stereo_features
from skills.task_view import HeadGeometry

log = logging.getLogger(__name__)

COMMAND_KEY = command_key("grasper")


class PutHeight(StrEnum):
    """The height a replay's put-down lets its block go at (the places' frame, :mod:`skills.task_view`)."""

    PLACE = "place"
    """The place's own, as the demonstration's block was seen coming to rest."""
    GRASPED = "grasped"
    """The height the near-space map saw the block resting at before its grasp: the table's, under every place.
    (The demonstration's rest heights are 1-3 cm off, and were 8-9 cm too high for one move in five of a 20-task run,
    where the segmentation had put the release in the air: every such put-down failed.)"""


class PutOffset(StrEnum):
    """Where the put-down aims the hand marker: at the place plus which offset of the marker from the block."""

    TOUCH = "touch"
    """The offset seen at the touch, before the lift (the hand's turn then)."""
    HELD = "held"
    """The offset seen while holding the block over the place, refreshed with every sight of it in both eyes in
    the servo there and kept through the lowering (the touch's until then): a hand turned since the touch (the
    grip slipped, or the servo's redundancy moved) carries the block, 7 cm from the marker, elsewhere."""


class GrasperConfig(ActorConfig):
    joints: list[str] = Field(default_factory=lambda: ["arm_1", "arm_2", "arm_3", "arm_4"])
    rest: dict[str, float] = Field(
        default_factory=lambda: {"arm_1": -0.785, "arm_2": -1.3, "arm_3": -0.84, "arm_4": -1.2, "arm_5": -0.813,
                                 "arm_6": 0.067},
        description="where the arm waits and each trial starts: raised out to the side, beyond the table's edge and "
                    "above the objects (from over the table a hanging arm would be pushed into it; from below it the "
                    "hand would sweep them off), hiding none; arm_3, the arm-head map's free joint, as in the "
                    "babbling; the wrist at the body's home (the two-point approach turns it: each trial starts "
                    "afresh)")
    hand_colour: str = "green"
    approach_px: float = Field(30.0, description="the hand marker's target this far above the object's [px]")
    settle_ticks: int = Field(20, ge=1)
    reach_ramp_ticks: int = Field(0, ge=0, description="the open-loop reach goes from the via posture to its own "
                                                       "along a straight line in joint space over this many ticks, "
                                                       "then settles (0: one position command, which the drives "
                                                       "follow as fast as they can: a block under the hand's way "
                                                       "down is struck, in a program replay thrown at 3 m/s)")
    servo_ticks: int = Field(3, ge=1, description="ticks per servo iteration (the arm moves, then is measured)")
    trials: int = Field(0, ge=0, description="reaches to make (0: none)")
    step_rad: float = Field(0.03, gt=0, description="K of Table 3.1 [rad]")
    tolerance_px: float = Field(5.0, gt=0, description="E of Table 3.1 [px]: about 1 cm at the objects (the local "
                                                       "models stall at 3-6 px near the arm's limits)")
    region_spacing_rad: float = Field(0.1745, gt=0, description="between region centres (thesis: 10 deg)")
    max_iterations: int = Field(80, ge=1)
    reach_accept_px: float | None = Field(None, gt=0, description="a reach whose servo ends unreachable within this "
                                          "of its target [px] goes on to the grasp's approach, which servoes the "
                                          "hand on from there (ours; None: only within tolerance_px, Table 3.1's E)")
    weights: list[float] | None = Field([1.0, 1.0, 3.0], description="feature weights for the inversion (the "
                                        "disparity row is weak: without, the truncation drops depth)")
    fx: float = Field(207.8, gt=0, description="the eyes' focal length [px], for the first Jacobian")
    grasp: bool = Field(False, description="after the servo: approach until touch, close, lift, judge")
    grasp_types: list[GraspType] = Field(default_factory=lambda: ["power", "precision"],
                                         description="the grasps tried in turn: trial i (of n objects in reach) "
                                                     "takes grasp_types[(i // n) % len]")
    attempt_types: list[GraspType] = Field(default_factory=list,
                                           description="the grasp of each attempt of a trial, the last one for "
                                                       "any further attempts (empty: the trial's, from grasp_for "
                                                       "or grasp_types, for all): an object that affords both is "
                                                       "tried with the other grasp when one fails")
    grasp_for: dict[str, GraspType] = Field(default_factory=dict,
                                            description="the experimenter's grasp per object id (fig-3.2); the "
                                                        "others take grasp_types in turn")
    descend_px: float = Field(3.0, gt=0, description="the approach lowers the target this much per iteration")
    align_px: float = Field(3.0, gt=0, description="a grasp whose approach servos another hand point than the "
                                                   "marker lowers the target only while that point is within this "
                                                   "of it [px, with the feature weights]: aligned over the "
                                                   "object, then down")
    oriented_precision: bool = Field(True, description="the precision grip approached with the orienting task "
                                                       "(ORIENTED_PRECISION; False: the marker's approach of "
                                                       "SHAPES['precision'], which lifted 0 of 17 in fig-3.2)")
    stall_iterations: int = Field(0, ge=0, description="the two-point approach stalled (the grip point's error not "
                                                       "1 px below its best for this many iterations, unaligned): "
                                                       "the hand is raised by the lift primitive and the two "
                                                       "points' Jacobian probed anew, at most max_stalls times "
                                                       "(0: never)")
    max_stalls: int = Field(1, ge=0, description="... per attempt")
    oriented_iterations: int = Field(120, ge=1, description="approach_iterations of the two-point approach (its "
                                                          "probe and alignment take some)")
    orient_weights: list[float] | None = Field(default_factory=lambda: [1.0, 1.0, 3.0, 1.0, 1.0, 1.0],
                                               min_length=6, max_length=6,
                                               description="the two-point approach's feature weights, the thumb "
                                                           "tip's then the marker's (dev harness, 8 small spheres: "
                                                           "unweighted, the tip's weak disparity row was truncated "
                                                           "and the approach stalled in depth, 3 lifted; [1, 1, 3] "
                                                           "for both points, 1; [1, 1, 2] for both, 2; this, 4)")
    orient_rest: dict[str, float] = Field(default_factory=lambda: {"arm_5": -0.813, "arm_6": 0.067},
                                          description="the two-point approach's third task, along the turn both "
                                                      "points leave unseen (skills.orienting.orienting_step's "
                                                      "posture_error): these joints towards these [rad] (the "
                                                      "wrist's home, where the point offsets were measured; left "
                                                      "free, the turn drifted and the pinch ended 0.6-1.5 cm off); "
                                                      "empty: none")
    orient_rest_gain: float = Field(0.2, ge=0.0, description="... its gain (a fraction of the error per step)")
    probe_rad: float = Field(0.05, gt=0, description="the approach's exploratory move per joint [rad] (0.02 moved "
                                                     "the thumb tip by a pixel or less: columns in the noise)")
    orient_joints: list[str] = Field(default_factory=lambda: ["arm_5", "arm_6"],
                                     description="joints the two-point approach moves besides ``joints`` (the "
                                                 "wrist, arm_5 and arm_6: six joints for the two points' six "
                                                 "features, where four leave the orientation short)")
    descend_steps: int = Field(16, ge=1, description="... in this many aligned iterations from above to the touch "
                                                     "(3 mm a step: the back-off to the step before the touch "
                                                     "then stays within the pinch's few mm of height)")
    descend_from: float = Field(-0.8, le=0.0, description="... starting this fraction of the way above the "
                                                          "'above' pose (-0.8: 9 cm over the touch, clear of it "
                                                          "with the marker's servo within E)")
    touch_from: float = Field(0.5, description="... whose touches count from this fraction of the way on (before, "
                                               "the hand is not where the touch was planned)")
    descend_beyond: float = Field(1.6, ge=1.0, description="... and on down, to this fraction of the way at "
                                                           "most, until a touch")
    approach_iterations: int = Field(40, ge=1, description="no touch within this: the trial fails")
    occluded_iterations: int = Field(10, ge=0, description="approach iterations the object may stay unseen (the "
                                     "hand hides a small one from above) before it counts as lost")
    oriented_occluded_iterations: int = Field(30, ge=0, description="... in the two-point approach, which goes on "
                                                                    "with the object's most complete view while "
                                                                    "the hand over it hides it in one eye")
    touch_patience: int = Field(4, ge=1, description="iterations the approach goes on while only sensors other than "
                                                      "the grasp's close_on touch; then it closes anyway")
    close_ticks: int = Field(20, ge=1, description="ticks for the hand to close")
    lift_rad: dict[str, float] = Field(default_factory=lambda: {"arm_4": -0.4},
                                       description="the lift: these joints move this much [rad] (the elbow flexes: "
                                                   "the hand rises 9-13 cm over the table)")
    grasp_lift_rad: dict[str, float] | None = Field(
        default_factory=lambda: {"arm_4": -0.4, "arm_1": -0.15},
        description="the lift after a grasp, where it is not lift_rad (None: lift_rad, which also raises the via "
                    "posture and the retreat): the elbow as lift_rad and the shoulder flexed (at the table's far "
                    "side the elbow is near its 90 deg limit and lift_rad alone raised a large sphere 4.5-6 cm, "
                    "under the evaluator's 5 cm; dev harness, 4 large spheres there: held at 5.4-8.1 cm, with the "
                    "shoulder 9.8-13.3 cm)")
    lift_iterations: int = Field(30, ge=1, description="ticks over which the lift goes there, in equal joint steps")
    lift_to: float | None = Field(-1.0, description="the two-point approach lifts by servoing both hand points back up "
                                                    "its way down, to this fraction of it (-1: 10 cm over the touch; "
                                                    "None: the lift primitive, whose elbow flexion turns the hand "
                                                    "23 deg and rolls a pinched ball out)")
    lift_lead_rad: float = Field(0.1, ge=0.0, description="the two-point lift steps from its last command, at most "
                                                           "this far ahead of the measured joints [rad]")
    shapes: dict[GraspType, GraspShape] = Field(default_factory=lambda: dict(SHAPES),
                                          description="per grasp type: how the hand is shaped, placed and closed")
    open_hand: dict[str, float] = Field(default_factory=lambda: {"m_thumb_rot": 0.0, "m_index": 0.0,
                                                                  "m_thumb_close": 0.0, "m_fingers": 0.0})
    hold_ticks: int = Field(30, ge=0, description="after the lift the hand holds still this long (1 s), sensing")
    empty_map_retries: int = Field(2, ge=0, description="a complete near-space map with no object within reach "
                                                        "while trials remain (an object the eyes did not fixate "
                                                        "twice is left out) is asked for anew this many times "
                                                        "before the grasper stops")
    attempts: int = Field(1, ge=1, description="attempts per trial: a grasp the robot senses has failed (touch not "
                                               "held, the object not risen in both eyes) or a reach that did not "
                                               "converge is tried again, from rest and a fresh near-space map (the "
                                               "object may have been pushed), up to this many times")
    place_each_trial: bool = Field(False, description="after each trial the caregiver places the objects anew "
                                                      "(world/place; fig-3.2's random placement per trial)")
    place_seed: int = Field(1000, ge=0, description="trial i's placement: seed place_seed + i")
    present: list[str] = Field(default_factory=list,
                               description="the caregiver presents one scene object per trial, these in turn "
                                           "(the others put away: no neighbour in the arm's way); empty: all")
    place_first: bool = Field(False, description="the caregiver places the objects anew before the first trial "
                                                 "(stage 2 after stage 1's babbling, which may have moved them)")
    block_ticks: int = Field(15, ge=1, description="a joint clamped at its limit sits out the servo this long")
    joint_ranges: dict[str, tuple[float, float]] = Field(
        default_factory=lambda: {"arm_1": (-0.785, 2.356), "arm_2": (-1.920, 0.175), "arm_3": (-1.571, 0.0),
                                 "arm_4": (-1.571, 0.0), "arm_5": (-1.571, 1.571), "arm_6": (-0.785, 0.785)},
        description="the arm's joint ranges [rad] (thesis Table A.2), which the robot knows as the babbler does; "
                    "for limit_margin_rad")
    limit_margin_rad: float | None = Field(None, ge=0.0, description="joint-limit avoidance (skills.joint_limits, "
                                           "not in the thesis): a joint within this of its range's end is moved "
                                           "back in the servo's null space, in the reach, the marker's servo and "
                                           "the two-point approach (None: off, the thesis' servo)")
    limit_gain: float = Field(0.5, ge=0.0, description="... a fraction of the way back per iteration")
    view_every: int = Field(5, ge=1, description="while holding, keep the left eye's hand view every this many ticks")
    view_size: tuple[int, int] = Field((32, 32), description="the hand views' crop size [px]")
    hand_motors: list[str] = Field(default_factory=lambda: ["m_index", "m_thumb_rot", "m_thumb_close", "m_fingers"])
    on_request: bool = Field(False, description="the trials are the task imitator's moves (imitator/move, the "
                                                "program-level replay): each takes the block, and once it is "
                                                "held carries it to the request's place, puts it down and lets "
                                                "go (CARRY, PUT, LOWER, RELEASE), answering on grasper/moved; "
                                                "``trials`` is then not used")
    carry_ticks: int = Field(40, ge=1, description="the carry's move to above the place, open loop [ticks]")
    carry_keep_lift: bool = Field(False, description="the carry keeps the lift joints at least as far lifted as the "
                                                     "lift after the grasp left them (its target's otherwise as "
                                                     "above the place): across at the lift's height")
    carry_ramp_ticks: int = Field(0, ge=0, description="the carry goes along a joint-space ramp of this many ticks "
                                                       "(then carry_ticks to settle), not one position command "
                                                       "(0): a block held at its top swings less")
    carry_arch_rad: dict[str, float] = Field(default_factory=dict, description="joint offsets the carry's ramp "
                                                                            "adds in sin(pi a) (a: the way along, "
                                                                            "0 .. 1): higher in its middle, over "
                                                                            "the blocks between [rad]")
    carry_block_over: bool = Field(False, description="the carry's posture and the put-down's start are the "
                                                      "arm-head map's at the gaze of the place plus the touch's "
                                                      "offset: the held block over the place, not the marker")
    put_approach_px: float | None = Field(None, gt=0, description="the put-down's servo brings the marker this "
                                                                  "far above the place plus the touch's offset "
                                                                  "from where the carry left the arm (no open-loop "
                                                                  "posture first), and the lowering starts there "
                                                                  "[px]; None: approach_px, from the arm-head "
                                                                  "map's posture that far above")
    put_ramp_ticks: int = Field(0, ge=0, description="the way from above the place, raised, down to the put-down "
                                                     "servo's start goes along a ramp of this many ticks, not one "
                                                     "position command (0)")
    lower_beyond_px: float = Field(4.0, ge=0.0, description="the put-down lowers the hand this far below where it "
                                                            "touched the block on the table [px], pressing it "
                                                            "down before letting go")
    lower_settle_iterations: int = Field(0, ge=0, description="at the lowest target the put-down's servo goes on "
                                                              "until the marker is there (within tolerance_px) or "
                                                              "this many iterations have passed; 0: the hand opens "
                                                              "at once, wherever it got to")
    release_ticks: int = Field(20, ge=1, description="ticks for the hand to open at the place")
    raise_after_put: bool = Field(False, description="once the hand has opened, servo it back up the way it was "
                                                     "lowered (descend_px per iteration, to approach_px above the "
                                                     "touch) before the retreat and the answer: the retreat's "
                                                     "elbow flexion from down at the block dragged it")
    put_correction: bool = Field(True, description="aim each put-down at the place less the median miss of the "
                                                   "put-downs before it, seen in the next move's near-space map "
                                                   "(skills.put_down)")
    put_height: PutHeight = Field(PutHeight.PLACE, description="the height the put-down aims at: the place's "
                                                               "or the grasped block's resting height")
    put_offset: PutOffset = Field(PutOffset.TOUCH, description="the marker's offset from the block the put-down "
                                                               "keeps: the touch's, or the held block's")
    put_offset_smoothing: float = Field(0.5, gt=0.0, le=1.0, description="... held: the weight of each new sight")
    put_miss_max_m: float = Field(0.06, gt=0, description="a block seen farther than this from where it was put "
                                                          "down was pushed after: no miss [m]")
    head: HeadGeometry = Field(default_factory=HeadGeometry, description="the innate head model that fixates a "
                                                                         "corrected place (skills.arm_features)")


class HandPoint(StrEnum):
    """The point of the hand whose stereo features a servo drives."""

    MARKER = "marker"
    """The marker on the back of the hand (Table 3.1's features)."""
    LOWEST = "lowest"
    """The hand's lowest point in each eye (:func:`skills.hand_segment.lowest_point`): for the precision grip's
    pre-shape the thumb tip, about 2 cm from the grip's centre (the marker is about 10 cm from it, so its offset
    from the object changes with the hand's orientation, which the servo leaves free, by 1-2 cm)."""


class PointOffset(BaseModel):
    """A hand point's image offset from the object ``[du, dv, d disparity]`` [px] for one hand pose relative to
    the object, as a function of the object's gaze: ``at_ref`` at the gaze ``gaze_ref`` (pan, tilt) [rad], plus
    ``slope @ (gaze - gaze_ref)`` (``slope``: 3 x 2 [px/rad]; the same pose seen from another gaze)."""

    model_config = ConfigDict(frozen=True, extra="forbid")
    at_ref: tuple[float, float, float]
    gaze_ref: tuple[float, float] = (0.0, 0.0)
    slope: tuple[tuple[float, float], tuple[float, float], tuple[float, float]] = ((0.0, 0.0),) * 3

    def at(self, pan: float, tilt: float) -> np.ndarray:
        """The offset for an object fixated at ``(pan, tilt)`` [rad] -> (3,) [px]."""
        g = np.array([pan - self.gaze_ref[0], tilt - self.gaze_ref[1]])
        return np.asarray(self.at_ref) + np.asarray(self.slope) @ g


class GraspShape(BaseModel):
    """How the hand takes an object with one grasp type (sections 3.1.3, 3.2.4).

    ``preshape``: hand motor targets while reaching (e.g. the thumb turned to oppose the index for a precision
    grip); ``close``: the targets on touch [rad]; ``wrist``: arm_5/arm_6 during the trial (the orienting task of
    the thesis: the index-thumb line across the object), None to keep the posture; ``offset_px``: where the hand
    marker is put relative to the object's stereo features ``[u, v, disparity]`` before the descent [px] (the
    grasp point is under the palm for power, between thumb and index for precision, and the marker is on the back
    of the hand)."""

    model_config = ConfigDict(frozen=True, extra="forbid")
    preshape: dict[str, float] = Field(default_factory=dict)
    close: dict[str, float]
    wrist: dict[str, float] | None = None
    offset_px: tuple[float, float, float] = (0.0, 0.0, 0.0)
    close_on: tuple[str, ...] = ()
    """The touch sensors whose contact closes the hand (empty: any); others touching only let the approach go on,
    ``touch_patience`` iterations at most (a power grasp closes when the palm is on the object)."""
    back_off: bool = False
    """On touch the arm first goes back to the previous approach posture (a few mm up), so that a fingertip on the
    table does not stop the closing."""
    close_ramp_ticks: int = 0
    """The closing targets are reached linearly from the pre-shape over this many ticks (0: at once)."""
    hold_on: tuple[str, ...] = ()
    """While closing, once all these sensors touch, the hand motors hold the targets reached so far: a pinch that
    squeezes on pushes a small ball out sideways."""
    hold_squeeze: dict[str, float] = Field(default_factory=dict)
    """... plus these [rad] per motor: the targets just past the first touch of both give a grip too weak to lift
    (about 1.4 N a pad in the dev probe placing the hand by IK, against 3.8 N in the lifts)."""
    approach_point: HandPoint = HandPoint.MARKER
    """The hand point the approach servos down onto the object (the servo before it always servos the marker).
    Other than the marker, it goes from ``point_above`` to ``point_touch`` (a straight line in feature space, for
    the hand's straight way down), one ``1 / descend_steps`` of the way per iteration aligned within ``align_px``."""
    point_above: PointOffset | None = None
    """Where that point is put, relative to the object's stereo features, with the hand 5 cm above the touch."""
    point_touch: PointOffset | None = None
    """... and at the touch (the thumb tip on the table, beside the object)."""
    marker_above: PointOffset | None = None
    """With ``point_above``: the marker's offset from the object then, servoed with the point's (the orienting
    task of section 3.1.3: two points of the hand fix where it is and how it is turned about the vertical)."""
    marker_touch: PointOffset | None = None
    """... and at the touch."""

    @property
    def two_point(self) -> bool:
        """Whether the approach servos the other hand point with the marker (approaching and orienting)."""
        return self.approach_point != HandPoint.MARKER

    @model_validator(mode="after")
    def _offsets_for_the_point(self) -> GraspShape:
        if self.two_point and None in (self.point_above, self.point_touch,
                                                                 self.marker_above, self.marker_touch):
            raise ValueError(f"approach_point {self.approach_point.value} needs point_above, point_touch, "
                             "marker_above and marker_touch")
        return self


SHAPES: dict[GraspType, GraspShape] = {
    # the object under the palm's distal half: the marker 10 px right of, 22 px above it at touch (measured in the
    # grasp scene, 320 x 240 eyes of 60 deg fixating the object); every tendon fully closed
    "power": GraspShape(close={"m_thumb_rot": 1.57, "m_index": 1.57, "m_thumb_close": 1.57, "m_fingers": 1.57},
                        offset_px=(10.0, -22.0, 2.0), close_on=("palm",)),
    # fingertip to fingertip at the object's mid-height, about 75 mm below the palm: the thumb turned to oppose the
    # index and both a little flexed while reaching; down until a touch (the thumb tip on the table), 6 mm back up,
    # then both tips close over 20 ticks and hold once both touch; the other fingers stay straight, at palm height
    # (a dev probe placing the hand by IK: 8/10 small spheres and 9/10 boxes lifted, the failures all bumps
    # into a neighbouring object); the marker 17 px right of and 21 px above the object at touch
    "precision": GraspShape(preshape={"m_thumb_rot": 1.57, "m_index": 0.4, "m_thumb_close": 0.2, "m_fingers": 0.0},
                            close={"m_thumb_rot": 1.57, "m_index": 1.57, "m_thumb_close": 1.57, "m_fingers": 0.0},
                            offset_px=(17.0, -21.0, 2.0), back_off=True, close_ramp_ticks=20,
                            hold_on=("thumb", "index")),
}
"""The default shapes, measured in the ``grasp`` scene (320 x 240 eyes of 60 deg)."""

ORIENTED_PRECISION: GraspShape = SHAPES["precision"].model_copy(update=dict(
    approach_point=HandPoint.LOWEST,
    # held 0.05 rad past the first touch of both pads (the dev probe, 8 placements: 7 lifted at the planned
    # pinch, 7 with it 5 mm off either way across it; without, 7, 6 and 1)
    hold_squeeze={"m_index": 0.05, "m_thumb_close": 0.05},
    # the thumb tip and the marker 5 cm above the touch and at it (the thumb tip 11 px below the object): fitted
    # (residuals <= 0.8 px) on the 10 lifts of 12 of the dev probe above, at gazes pan 0.42-0.78, tilt -1.01 to
    # -0.83 rad
    point_above=PointOffset(at_ref=(12.46, 4.09, 1.28), gaze_ref=(0.65, -0.9),
                            slope=((10.7, -48.01), (-10.22, 16.01), (2.18, -7.33))),
    point_touch=PointOffset(at_ref=(11.8, 11.23, 0.39), gaze_ref=(0.65, -0.9),
                            slope=((15.3, -56.39), (-15.83, 33.27), (5.84, -12.48))),
    marker_above=PointOffset(at_ref=(19.03, -27.41, 3.65), gaze_ref=(0.65, -0.9),
                             slope=((11.37, -49.05), (-9.07, 21.3), (6.32, -22.19))),
    marker_touch=PointOffset(at_ref=(16.47, -20.12, 2.38), gaze_ref=(0.65, -0.9),
                             slope=((17.3, -56.08), (-8.73, 23.76), (8.08, -23.37)))))
"""The precision grip approached with the orienting task (``oriented_precision``, the default; 5 of 17 small
spheres lifted in fig-3.2, RESULTS.md): after the marker's servo, one exploratory move per joint
measures the Jacobian of the thumb tip's and the marker's features, and both are servoed from above the object
down to the touch, which fixes where the hand is and how it is turned. The marker alone leaves the turn free:
its offset from the grip, 10 cm, then changes by 1-2 cm, beyond the grip's tolerance (about 5 mm)."""


class Step(StrEnum):
    WAIT = "wait"
    REST = "rest"
    VIA = "via"
    REACH = "reach"
    SERVO = "servo"
    APPROACH = "approach"
    CLOSE = "close"
    LIFT = "lift"
    RETREAT = "retreat"
    PLACED = "placed"
    CARRY = "carry"  #: held and lifted: the arm goes above the place, the eyes to the place's gaze
    RAISE = "raise"  #: let go: the open hand servoed back up the way it was lowered (``raise_after_put``)
    PUT = "put"  #: the servo brings the held block above the place
    LOWER = "lower"  #: down to the height where it was taken
    RELEASE = "release"  #: the hand opens
    DONE = "done"


class GrasperState(ActorState):
    step: Step = Step.WAIT
    rested: bool = False
    wait: int = 0
    trial: int = 0
    attempt: int = 0
    """The attempt at this trial (0: the first; see ``attempts``)."""
    object: str | None = None
    models: dict[str, ModelMessage] = {}
    near_space: NearSpaceMap | None = None
    servo: dict[str, Any] | None = None
    """The local-Jacobian state (:meth:`skills.local_jacobians.LocalJacobiansState.to_dict`), kept across trials."""
    point_region: dict[str, Any] | None = None
    """The approach's two-point Jacobian (:class:`skills.local_jacobians.Region`), measured by the probe."""
    point_last: list[list[float]] | None = None
    """The joints and both points' features at the last two-point step (the Broyden update's pair)."""
    tick_open_loop: int = 0
    open_loop_error: float | None = None
    errors: list[float] = []
    target: list[float] | None = None
    approach_left: float = 0.0
    lower_settle: int = 0
    """Iterations of the put-down's servo at its lowest target so far (``lower_settle_iterations``)."""
    descent: float = 0.0
    """With an approach point other than the marker: how far down the way from above to the touch (0 .. 1, and
    from ``descend_from`` below 0 to ``descend_beyond`` above 1)."""
    ramp: list[list[float]] | None = None
    """The open-loop reach's ramp (``reach_ramp_ticks``): the joints it started from and the posture it goes to."""
    ramp_k: int = 0
    """... and the ticks of it done."""
    ramp_arch: list[float] | None = None
    """The carry's arch (``carry_arch_rad``, per joint) [rad], added to its ramp in sin(pi a)."""
    lift_y0: list[float] | None = None
    """The two-point lift: both points' features when it began [px] (6,)."""
    lift_q: list[float] | None = None
    """The two-point lift's last command to :meth:`Grasper._approach_joints` [rad] (where its next starts from)."""
    probe_k: int = -1
    """The joint the approach's exploratory move is at (-1: none yet; ``len(joints)``: done)."""
    probe_y: list[float] | None = None
    """Both points' features before that move [px]."""
    probe_J: list[list[float]] | None = None
    """The two points' Jacobian measured so far (6 x n) [px/rad]."""
    iterations: int = 0
    touched: int = 0
    """Approach iterations so far with a touch that is not the grasp's ``close_on``."""
    unseen: int = 0
    """Approach iterations so far without the object in view (it was last seen at ``object_y``)."""
    approach_counts: list[int] = [0, 0, 0]
    """The two-point approach's iterations so far with a hand point unseen, with no step (the servo's step below
    the least motion), and with the grip point aligned over its target (then it descends): why it found no touch."""
    approach_error: float | None = None
    """... and the grip point's last distance from its target [px, with the feature weights]."""
    approach_best: list[float] | None = None
    """... its best so far and the iteration it was reached at (``stall_iterations``)."""
    stalls: int = 0
    """... and how often it stalled and was raised and probed anew in this attempt."""
    object_seen: list[float] | None = None
    """The object's stereo features from its most complete view in this trial (the two-point approach's)."""
    object_area: float = 0.0
    """... and that view's blob area (the smaller eye's) [px]."""
    object_y: list[float] | None = None
    """The object's last seen stereo features [px] (from the servo's start on)."""
    q_prev: list[float] | None = None
    """The arm joints at the previous approach iteration [rad] (where ``back_off`` returns)."""
    close_k: int = 0
    hand_hold: dict[str, float] | None = None
    """The hand motor targets held once ``hold_on`` touched."""
    lift: list[dict[str, Any]] = []
    """The lift's senses per tick: touch, the object's and the hand's blob per eye (for skills.grasp_outcome)."""
    tick_closed: int | None = None
    lift_from: list[float] | None = None
    """The arm joints when the hand closed [rad]: the lift primitive starts there."""
    blocked: dict[str, int] = {}
    """Arm joints whose command the body clamped at a limit, and for how many more ticks they sit out the servo."""
    q_last: list[float] | None = None
    """The arm joints at the last tick [rad] (where the retreat starts from)."""
    views: Array = np.zeros((0, 0), dtype=np.float16)
    """The hand views kept in this trial's lift and hold (N x D), labelled by ``views_q`` (N x 4) [rad]."""
    views_q: Array = np.zeros((0, 4), dtype=np.float32)
    map_generation: int = 0
    """The near-space map generation the next trial needs (a newer one after the objects were placed anew)."""
    empty_maps: int = 0
    """Complete maps in a row with no object within reach (see ``empty_map_retries``)."""
    requests: list[MoveRequest] = []
    """With ``on_request``: the moves asked for and not yet done, the first being made."""
    put_failed: str | None = None
    """Why the put-down did not get over the place (the hand lets go where it is)."""
    put_gaze: list[float] | None = None
    """The gaze of this put-down's place: the request's, or that of the place less the misses so far (pan, tilt,
    vergence) [rad]."""
    last_put: list[Any] | None = None
    """The last block put down and not yet seen again: [colour, place (3,) [m], the map generation then]."""
    put_misses: list[list[float]] = []
    """Where the put-downs landed, less their places (N x 2, the places' frame: x, y) [m] (skills.put_down)."""
    touch_offset: list[float] | None = None
    """The marker's stereo features minus the object's when the hand touched it [px]: where the marker is when
    the held block rests on the table below it (the put-down's target, over the place)."""
    held_offset: list[float] | None = None
    """The marker's offset from the held block, as last seen over the place (``put_offset`` held) [px]."""


class GrasperFrame(TickFrame):
    joints: JointState | None = port(JOINTS_KEY)
    motors: MotorState | None = port(MOTORS_KEY)
    left: EyeImage | None = port(EYE_KEYS["left"])
    right: EyeImage | None = port(EYE_KEYS["right"])
    blobs: BlobFeatures | None = port(BLOBS_KEY)
    touch: Touch | None = port(TOUCH_KEY)


def _pair(blobs: BlobFeatures | None, colour: str) -> tuple[BlobObservation | None, BlobObservation | None]:
    """The ``colour`` blob in each eye (None where lost or at the image border)."""
    if blobs is None:
        return None, None
    left = next((b for b in blobs.left if b.name == colour and not b.at_border), None)
    right = next((b for b in blobs.right if b.name == colour and not b.at_border), None)
    return left, right


def _features(blobs: BlobFeatures | None, colour: str) -> np.ndarray | None:
    return stereo_features(*_pair(blobs, colour))


@register
class Grasper(Actor):
    name = "grasper"
    inputs = {MODEL_KEY: "on_model", NEAR_SPACE_KEY: "on_near_space", MOVE_REQUEST_KEY: "on_move"}
    Frame = GrasperFrame
    State = GrasperState
    state: GrasperState
    outputs = (COMMAND_KEY, GAZE_GOAL_KEY, REACH_KEY, TRIAL_KEY, METRIC_KEY, PLACE_KEY, REMAP_KEY, HAND_VIEWS_KEY,
               MOVE_DONE_KEY)
    Config = GrasperConfig
    checkpoint_on = "clock"

    def __init__(self, config: GrasperConfig | None = None) -> None:
        super().__init__(config)
        self.config: GrasperConfig
        self._lwr: dict[str, lwr.LwrState] = {}

    # ------------------------------------------------------------------------------------------ events

    def on_model(self, msg: ModelMessage) -> Outputs:
        old = self.state.models.get(msg.map)
        if msg.kind == "lwr" and msg.map in ("arm_head", "head_arm") and (old is None or msg.version >= old.version):
            self.state.models[msg.map] = msg
            self._lwr.pop(msg.map, None)
        return None

    def on_near_space(self, msg: NearSpaceMap) -> Outputs:
        st = self.state
        if msg.complete and msg.generation >= st.map_generation:
            st.near_space = msg
            if st.last_put is not None and msg.generation > st.last_put[2]:
                self._see_put_down(msg)
        return None

    def _see_put_down(self, msg: NearSpaceMap) -> None:
        """The first map made after a put-down: where that block lies, less its place, is the put-down's miss."""
        st, c = self.state, self.config
        colour, place, _ = st.last_put
        st.last_put = None
        seen = next((o.head_xyz for o in msg.objects if o.colour == colour), None)
        seen = None if seen is None else pd.task_frame(seen)
        miss = None if seen is None else pd.put_miss(seen, place, c.put_miss_max_m)
        if miss is not None:
            st.put_misses = [*st.put_misses, list(miss)]
        where = "out of the map" if seen is None else f"at ({seen[0]:.3f}, {seen[1]:.3f}) m, " + (
            f"({100 * miss[0]:+.1f}, {100 * miss[1]:+.1f}) cm from its place" if miss is not None else
            f"over {100 * c.put_miss_max_m:.0f} cm from its place ({place[0]:.3f}, {place[1]:.3f}): pushed after, "
            "no miss")
        log.info("grasper: the %s block put down lies %s", colour, where)

    def on_move(self, msg: MoveRequest) -> Outputs:
        """A move of the replay (``on_request``): queued, made after those before it."""
        if not self.config.on_request:
            log.warning("grasper: move request %d.%d ignored: not configured on_request", msg.sequence, msg.move)
            return None
        st = self.state
        if st.step == Step.DONE:
            st.step = Step.WAIT
        if msg.move == 0:
            st.last_put = None  # a new replay: the blocks were put back
        first = not st.requests
        st.requests = [*st.requests, msg]
        # the first of a replay: the blocks were put back since the last map, which is made anew for it
        return self._remap("a replay's first move") if first else None

    def _map(self, name: str) -> lwr.LwrState:
        if name not in self._lwr:
            self._lwr[name] = lwr.from_dict(json.loads(self.state.models[name].params_json))
        return self._lwr[name]

    # ------------------------------------------------------------------------------------------ the tick

    def on_clock(self, tick: int, frame: TickFrame) -> Outputs:
        assert isinstance(frame, GrasperFrame)
        st, c = self.state, self.config
        if st.step == Step.DONE or frame.joints is None:
            return None
        q_all = dict(zip(frame.joints.names, frame.joints.q.to_numpy().tolist(), strict=False))
        q = np.array([q_all[j] for j in c.joints])
        st.q_last = q.tolist()
        clamped = set() if frame.motors is None else set(frame.motors.clamped)
        blocked = {j: n - 1 for j, n in st.blocked.items() if n > 1}
        for j in clamped & set(c.joints + c.orient_joints):  # at a limit: the others do the servo's steps for a while
            blocked[j] = c.block_ticks
        st.blocked = blocked
        if st.step in (Step.REACH, Step.SERVO, Step.APPROACH) and c.grasp and self._shape().two_point:
            self._see_object(frame.blobs)
        if st.step == Step.WAIT:
            if not st.rested:  # out of the way while the eyes map the objects
                st.rested, st.wait = True, c.settle_ticks
                return [self._move(None, c.rest)]
            st.wait -= 1
            if st.wait > 0:
                return None
            if c.place_first and st.map_generation == 0:
                return self._place()  # a fresh table for the first trial, once the arm is out of the way
            ready = {"arm_head", "head_arm"} <= set(st.models) and st.near_space is not None
            if not ready:
                return None
            if c.on_request:
                return self._next_move()
            if st.trial < c.trials and not self._objects():
                out = self._empty_map()
                if out is not None:
                    return out
            if st.trial >= c.trials or not self._objects():
                st.step = Step.DONE
                return [(metric_key(self.name, "done"), Metric(name="done", value=1.0))]
            return self._rest()
        st.wait -= 1
        if st.wait > 0:
            return None
        if st.step == Step.PLACED:
            return self._place()
        if st.step == Step.RETREAT:
            return self._to_rest()
        if st.step == Step.REST:
            return self._via(q)
        if st.step == Step.VIA:
            return self._reach(tick, q)
        if st.step == Step.REACH:
            if st.ramp is not None:
                return self._ramp_step()
            return self._start_servo(tick, q, frame.blobs)
        if st.step == Step.SERVO:
            return self._servo_step(tick, q, frame.blobs)
        if st.step in (Step.CARRY, Step.PUT, Step.LOWER, Step.RELEASE, Step.RAISE):
            return self._put_step(tick, q, frame)
        return self._grasp_step(tick, q, frame)

    # ------------------------------------------------------------------------------------------ the replay's moves

    def _next_move(self) -> Outputs:
        """The first queued move, once the map is made: its block reached for like a trial's object (from rest);
        a block the map lacks is answered ``not_found`` at once."""
        st, c = self.state, self.config
        if not st.requests:
            return None
        request = st.requests[0]
        if request.object not in self._objects():
            st.requests = st.requests[1:]
            # an attempt failed and left the block out of the map: that move's trial is over, and the next move's
            # grasp gets all its attempts (it got only the last one)
            if st.attempt:
                st.trial, st.attempt = st.trial + 1, 0
            mapped = next((o for o in st.near_space.objects if o.colour == request.object), None) \
                if st.near_space is not None else None
            # in the map but beyond the reach (the farthest hand fixation seen, and the fingers' margin): a block
            # put down or pushed out there is not reached for
            reason = "not in the near-space map" if mapped is None else \
                f"in the near-space map {mapped.distance_m:.2f} m away, beyond reach"
            log.warning("grasper: move %d.%d: %s %s", request.sequence, request.move, request.object, reason)
            return [self._move_done(request, MoveOutcome.NOT_FOUND, reason)]
        st.object, st.empty_maps, st.touch_offset = request.object, 0, None
        st.step, st.wait = Step.REST, c.settle_ticks
        return [self._move(None, c.rest)]

    def _move_done(self, request: MoveRequest, outcome: MoveOutcome, reason: str = "") -> tuple[str, Message]:
        log.info("grasper: move %d.%d (%s): %s%s", request.sequence, request.move, request.object, outcome.value,
                 f" ({reason})" if reason else "")
        return (MOVE_DONE_KEY, MoveDone(sequence=request.sequence, move=request.move, object=request.object,
                                        outcome=outcome, reason=reason))

    def _place_features(self, blobs: BlobFeatures | None) -> np.ndarray | None:
        """The place's stereo features [px]: the eyes hold its gaze, so it is at both image centres (no disparity)."""
        if blobs is None or blobs.camera is None:
            return None
        return np.array([blobs.camera[2], blobs.camera[3], 0.0])

    def _carry(self, q: np.ndarray) -> list[tuple[str, Message]]:
        """Held and lifted: the eyes to the place's gaze ("foveate on position k", section 4.3.3; with
        ``put_correction``, the place less the misses seen) and the arm, in one position command or along a ramp
        (``carry_ramp_ticks``), to the arm-head map's posture above the place raised by the lift primitive (with
        ``carry_keep_lift`` no lower than the lift left it: the held block clear of the others; ``carry_arch_rad``
        raises the ramp's middle); the hand stays closed."""
        st, c = self.state, self.config
        pan, tilt, vergence = st.put_gaze = self._put_gaze(st.requests[0])
        st.step, st.wait, st.target, st.put_failed = Step.CARRY, c.carry_ticks, None, None
        above = self._raised(self._posture_above(q, c.approach_px, gaze=self._marker_gaze((pan, tilt, vergence))))
        if c.carry_keep_lift:
            above = self._kept_lift(q, above)
        gaze = (GAZE_GOAL_KEY, GazeGoal(hold=True, pan=pan, tilt=tilt, vergence=vergence))
        if c.carry_ramp_ticks == 0:
            return [gaze, self._move(above)]
        st.ramp, st.ramp_k = [q.tolist(), above.tolist()], 0
        st.ramp_arch = [c.carry_arch_rad.get(j, 0.0) for j in c.joints] if c.carry_arch_rad else None
        return [gaze, *self._ramp_step(c.carry_ramp_ticks, c.carry_ticks)]

    def _marker_gaze(self, gaze: tuple[float, float, float]) -> tuple[float, float, float]:
        """With ``carry_block_over``: the gaze of where the marker is when the held block is at ``gaze``'s point,
        the touch's offset (marker less block, [px]) turned into gaze angles as the first Jacobian's scales have it
        (pan to u: fx; tilt to -v: fx; vergence to disparity: 2 fx); else ``gaze``. (The grip holds the block 7 cm
        ahead and 7 cm to the left of the palm: with the marker over the place, the block hung over the neighbour
        on its left, and the way down put it onto that block.)"""
        c, offset = self.config, self.state.touch_offset
        if not c.carry_block_over or offset is None:
            return gaze
        pan, tilt, vergence = gaze
        du, dv, dd = offset
        return pan + math.atan(du / c.fx), tilt - math.atan(dv / c.fx), vergence + dd / (2.0 * c.fx)

    def _kept_lift(self, q: np.ndarray, target: np.ndarray) -> np.ndarray:
        """``target`` with each lift joint (the after-grasp lift's: ``grasp_lift_rad`` or ``lift_rad``) at least as
        far in its lift's direction as at ``q``: the carry goes across as high as the lift left the block (the
        posture above the place, raised, had the elbow 0.25 rad less flexed than the lift, and the carry's way there
        came down onto the neighbour between)."""
        c = self.config
        lift = c.grasp_lift_rad if c.grasp_lift_rad is not None else c.lift_rad
        out = np.array(target, float)
        for k, j in enumerate(c.joints):
            sign = np.sign(lift.get(j, 0.0))
            if sign != 0.0:
                out[k] = sign * max(sign * out[k], sign * q[k])
        return out

    def _put_step(self, tick: int, q: np.ndarray, frame: GrasperFrame) -> Outputs:
        """CARRY -> PUT (Table 3.1's servo of the marker to above the place, the touch's offset kept) -> LOWER
        (down ``descend_px`` per iteration to the touch's height and ``lower_beyond_px`` on) -> RELEASE (the hand
        opens) -> RAISE (with ``raise_after_put``: back up the way down) -> the move is answered, the map made anew (the
        blocks have moved) -> the retreat and rest."""
        st, c = self.state, self.config
        request = st.requests[0]
        y_place = self._place_features(frame.blobs)
        hand = _features(frame.blobs, c.hand_colour)
        offset = self._put_offset(hand, frame.blobs)
        if st.step == Step.CARRY and st.ramp is not None:
            return self._ramp_step(c.carry_ramp_ticks, c.carry_ticks)
        if st.step == Step.CARRY:
            pan, tilt, vergence = st.put_gaze or request.place_gaze
            st.step, st.wait = Step.PUT, c.settle_ticks
            if c.put_approach_px is not None:
                # servoed from the carry's height: an open-loop posture 5 cm above the place, a few cm off as the
                # arm-head map's are, put the held block onto its neighbour's edge (their gaps are 3.5 cm)
                return None
            start = self._posture_above(q, c.approach_px, gaze=self._marker_gaze((pan, tilt, vergence)))
            if c.put_ramp_ticks == 0:
                return [self._move(start)]
            st.ramp, st.ramp_k, st.ramp_arch = [q.tolist(), start.tolist()], 0, None
            return self._ramp_step(c.put_ramp_ticks)
        if st.step == Step.PUT and st.ramp is not None:
            return self._ramp_step(c.put_ramp_ticks)
        if st.step == Step.PUT:
            if st.target is None:
                if y_place is None:
                    return None
                st.target = self._above(y_place, offset, self._put_approach()).tolist()
                st.errors = []
                assert st.servo is not None
                st.servo = lj.start(lj.LocalJacobiansState.from_dict(st.servo)).to_dict()
            # (no joint-limit avoidance while holding the block: its null-space motion turns the hand about the
            # marker, and with it the block held 7 cm away; in a 6-task run the put-downs landed 6 cm off with it)
            servo = lj.step(lj.LocalJacobiansState.from_dict(st.servo), q, hand, np.asarray(st.target),
                            blocked=self._blocked())
            st.servo = servo.to_dict()
            if servo.outcome == "running":
                st.wait = c.servo_ticks
                return [self._move(q + servo.command)]
            # singular: the error left lies along what the 10 % truncation drops (depth, mostly), where the
            # lowering's own steps go on; unreachable or lost: the hand is not over the place, but from
            # put_approach_px above it an unreachable target is most often too high for the arm there: the
            # lowering's targets come within reach (let go at that height, the block fell 11 cm and landed 5-10 cm off)
            if servo.outcome == "unreachable" and c.put_approach_px is not None:
                log.info("grasper: move %d.%d: the servo over the place did not get %.0f px above it (%.1f px off); "
                         "lowering from where the hand is", request.sequence, request.move, c.put_approach_px,
                         servo.error)
            elif servo.outcome not in ("converged", "singular"):
                st.put_failed = f"servo over the place {servo.outcome}"
                log.warning("grasper: move %d.%d: %s; letting go where the hand is", request.sequence, request.move,
                            st.put_failed)
                return self._release()
            st.step, st.approach_left = Step.LOWER, self._put_approach()
        if st.step == Step.LOWER:
            return self._lower(q, hand, y_place, offset)
        if st.step == Step.RELEASE and c.raise_after_put and not st.put_failed:
            st.step = Step.RAISE  # the hand has opened: back up the way it came down, then the retreat
        if st.step == Step.RAISE:
            st.approach_left += c.descend_px
            if y_place is not None and st.approach_left <= c.approach_px:
                return self._servo_over_place(q, hand, y_place, offset)
        # the hand has opened (and risen): the move is done
        outcome = MoveOutcome.NOT_PUT if st.put_failed else MoveOutcome.PLACED
        out = [self._move_done(request, outcome, st.put_failed or "")]
        if outcome == MoveOutcome.PLACED:  # the next map sees where it landed
            st.last_put = [request.object, list(request.place), st.map_generation]
        st.requests, st.put_failed, st.target, st.put_gaze = st.requests[1:], None, None, None
        st.held_offset = None
        st.trial, st.attempt = st.trial + 1, 0
        # the blocks have moved: a new map for the next move (none after the last: the eyes are then the
        # watcher's, and a replay's first move asks for its own)
        return out + (self._remap("moved") if st.requests else []) + self._end_trial()

    def _put_offset(self, hand: np.ndarray | None, blobs: BlobFeatures | None) -> np.ndarray:
        """The marker's offset from the block the put-down keeps ``(3,)`` [px] (``put_offset``): the touch's, or
        the held block's, seen in the servo over the place (smoothed) and kept from there until the hand opens."""
        st, c = self.state, self.config
        touch = np.asarray(st.touch_offset if st.touch_offset is not None else self._shape().offset_px)
        if c.put_offset != PutOffset.HELD:
            return touch
        # (refreshed in the servo over the place only: in the lowering, a block that meets the table stops while
        # the hand goes on, and the offset seen then would take the hand further down onto it; in a dev run it
        # threw a block off the table)
        if st.step == Step.PUT and hand is not None:
            block = _features(blobs, st.requests[0].object)
            if block is not None:
                seen = hand - block
                old = seen if st.held_offset is None else np.asarray(st.held_offset)
                st.held_offset = (old + c.put_offset_smoothing * (seen - old)).tolist()
        return touch if st.held_offset is None else np.asarray(st.held_offset)

    def _put_approach(self) -> float:
        """How far above the place the put-down's servo brings the marker first [px]."""
        c = self.config
        return c.approach_px if c.put_approach_px is None else c.put_approach_px

    def _lower(self, q: np.ndarray, hand: np.ndarray | None, y_place: np.ndarray | None,
               offset: np.ndarray) -> Outputs:
        """One iteration of the put-down's LOWER: the target ``descend_px`` lower, to ``lower_beyond_px`` below the
        touch's height; there (``lower_settle_iterations``) the servo goes on until the marker has come down to it
        or the iterations are spent, then the hand opens. (Opened when the target got there, the hand had not
        always followed: at the table's far right the servo's steps are short, and in a 20-task run blocks let go
        4-5 cm above the table toppled, or hung in the open fingers and went off the table's edge with them.)"""
        st, c = self.state, self.config
        bottom = -c.lower_beyond_px
        if y_place is None:
            return self._release()
        if c.lower_settle_iterations == 0:
            st.approach_left -= c.descend_px
            if st.approach_left < bottom:
                return self._release()
            return self._servo_over_place(q, hand, y_place, offset)
        if st.approach_left > bottom:
            st.approach_left, st.lower_settle = max(st.approach_left - c.descend_px, bottom), 0
            return self._servo_over_place(q, hand, y_place, offset)
        st.lower_settle += 1
        step = self._servo_over_place(q, hand, y_place, offset)
        if step is not None and st.lower_settle <= c.lower_settle_iterations:
            return step
        request = st.requests[0]
        above = np.nan if hand is None else float(self._above(y_place, offset, bottom)[1] - hand[1])
        log.info("grasper: move %d.%d: letting go after %d iterations at the lowest target, the marker %.1f px "
                 "above it", request.sequence, request.move, st.lower_settle, above)
        return self._release()

    def _servo_over_place(self, q: np.ndarray, hand: np.ndarray | None, y_place: np.ndarray,
                          offset: np.ndarray) -> Outputs:
        """One servo step of the marker to ``approach_left`` above the place, the touch's offset kept (the
        put-down's LOWER and RAISE); no step this tick when it is there."""
        move = self._servo_to(q, hand, self._above(y_place, offset, self.state.approach_left), avoid=False)
        self.state.wait = self.config.servo_ticks
        return [move] if move is not None else None

    @staticmethod
    def _above(y: np.ndarray, offset: np.ndarray, px: float) -> np.ndarray:
        """The marker's stereo target ``px`` above the point ``y`` (the place or the object), ``offset`` kept [px];
        v grows downwards."""
        return y + offset - np.array([0.0, px, 0.0])

    def _put_gaze(self, request: MoveRequest) -> list[float]:
        """The gaze the put-down goes to: the request's, or the gaze that fixates the place less the median miss
        (``put_correction``, with misses seen: :func:`skills.put_down.aim`) at the height ``put_height`` says (the
        grasped block's: where the map saw it resting before the grasp, in the places' frame)."""
        st, c = self.state, self.config
        place = list(request.place)
        if c.put_height == PutHeight.GRASPED:
            place[2] = pd.task_frame(self._map_object().head_xyz)[2]
        corrected = c.put_correction and bool(st.put_misses)
        if not corrected and place == list(request.place):
            return list(request.place_gaze)
        aimed = pd.aim(place, st.put_misses if corrected else [])
        try:
            gaze = fixating_gaze(aimed, c.head.baseline, eye_offset=c.head.eye_offset)
        except ValueError:
            return list(request.place_gaze)
        log.info("grasper: move %d.%d: the put-down aimed at (%.3f, %.3f, %.3f) m for the place (%.3f, %.3f, %.3f) "
                 "(the median of %d misses)", request.sequence, request.move, *aimed, *request.place,
                 len(st.put_misses) if corrected else 0)
        return list(gaze)

    def _release(self) -> Outputs:
        st, c = self.state, self.config
        st.step, st.wait = Step.RELEASE, c.release_ticks
        return [self._move(None, c.open_hand)]

    def _empty_map(self) -> Outputs:
        """A complete map with no object within reach while trials remain: after a failed attempt the object is
        gone (off the table) and the trial ends, the caregiver placing anew; else the map is asked for anew,
        ``empty_map_retries`` times. None: neither (the grasper stops, or goes on if the trial ended)."""
        st, c = self.state, self.config
        if st.attempt > 0:
            log.warning("grasper: trial %d: the object is gone after attempt %d; the trial ends", st.trial,
                        st.attempt)
            st.trial, st.attempt = st.trial + 1, 0
            if c.place_each_trial and st.trial < c.trials:
                return self._place()
        if st.trial < c.trials and st.empty_maps < c.empty_map_retries:
            st.empty_maps += 1
            log.warning("grasper: trial %d: no object within reach in the near-space map; it is made anew",
                        st.trial)
            return self._remap("no object within reach in the map")
        return None

    def _objects(self) -> list[str]:
        m = self.state.near_space
        return [] if m is None else [o.id for o in m.objects if o.within_reach]

    def _move(self, q: np.ndarray | None, also: dict[str, float] | None = None) -> tuple[str, Message]:
        """One position command (one per tick: the host keeps one message per key and tick): the arm joints to
        ``q`` (None: not the arm) and the motors of ``also``."""
        names = list(self.config.joints) if q is not None else []
        values = [float(x) for x in q] if q is not None else []
        for k, v in (also or {}).items():
            if k not in names:
                names.append(k)
                values.append(float(v))
        return (COMMAND_KEY, MotorCommand(mode="position", names=names, values=values))

    def _rest(self) -> Outputs:
        st, c = self.state, self.config
        objects = self._objects()
        st.object, st.empty_maps = objects[st.trial % len(objects)], 0
        st.step, st.wait = Step.REST, c.settle_ticks
        return [self._move(None, c.rest)]

    def _posture_above(self, q: np.ndarray, px: float,
                       gaze: tuple[float, float, float] | None = None) -> np.ndarray:
        """The arm-head map's posture for the gaze of the point ``px`` above the object (or, given, the gaze
        ``(pan, tilt, vergence)``'s point) in the image."""
        st, c = self.state, self.config
        if gaze is None:
            obj = self._map_object()
            gaze = (obj.pan, obj.tilt, obj.vergence)
        pan, tilt0, vergence = gaze
        tilt = tilt0 + math.atan(px / c.fx)  # above in the image: up
        m = st.models["arm_head"]
        free = [j for j in m.inputs if j in c.joints]
        x = np.array([pan, tilt, vergence, *[q[c.joints.index(j)] for j in free]])
        y = lwr.predict(self._map("arm_head"), x)
        by_name = {**dict(zip(m.outputs, y.tolist(), strict=True)),
                   **{j: float(q[c.joints.index(j)]) for j in free}}
        return np.array([by_name[j] for j in c.joints])

    def _raised(self, q: np.ndarray) -> np.ndarray:
        """``q`` with the lift primitive applied (``lift_rad``: the elbow flexed, the hand 9-13 cm higher)."""
        c = self.config
        return q + np.array([c.lift_rad.get(j, 0.0) for j in c.joints])

    def _via(self, q: np.ndarray) -> Outputs:
        """First the open-loop posture raised by the lift primitive: the arm then comes down on the object from
        above it, never sweeping across the table; the hand takes the trial's pre-shape on the way. (A via
        posture from the arm-head map for a point high above the object is clamped at the shoulder's limit at the
        table's far side and ends lower, beside the object: the next move pushed a ball away.)"""
        st, c = self.state, self.config
        obj = self._map_object()
        st.step, st.wait = Step.VIA, c.settle_ticks
        st.object_seen, st.object_area = None, 0.0
        hand = {**c.open_hand, **self._shape().preshape, **(self._shape().wrist or {})} if c.grasp else {}
        return [(GAZE_GOAL_KEY, GazeGoal(hold=True, pan=obj.pan, tilt=obj.tilt, vergence=obj.vergence)),
                self._move(self._raised(self._posture_above(q, c.approach_px)), hand)]

    def _reach(self, tick: int, q: np.ndarray) -> Outputs:
        """Open loop: the arm-head map at the gaze of the point ``approach_px`` above the object; in one command, or
        along a ramp of ``reach_ramp_ticks`` (:meth:`_ramp_step`)."""
        st, c = self.state, self.config
        st.step, st.wait = Step.REACH, c.settle_ticks
        posture = self._posture_above(q, c.approach_px)
        if c.reach_ramp_ticks == 0:
            return [self._move(posture)]
        st.ramp, st.ramp_k = [q.tolist(), posture.tolist()], 0
        return self._ramp_step()

    def _ramp_step(self, ticks: int | None = None, then_wait: int | None = None) -> Outputs:
        """One tick of a joint-space ramp, ``k / ticks`` of the way (the reach's: ``reach_ramp_ticks``; the
        carry's: ``carry_ramp_ticks``, with its arch ``carry_arch_rad``; the put-down's: ``put_ramp_ticks``); at its
        end the arm settles ``then_wait`` ticks (``settle_ticks``)."""
        st, c = self.state, self.config
        assert st.ramp is not None
        ticks = c.reach_ramp_ticks if ticks is None else ticks
        st.ramp_k += 1
        a = min(1.0, st.ramp_k / ticks)
        start, end = (np.asarray(v) for v in st.ramp)
        target = start + a * (end - start)
        if st.ramp_arch is not None:  # the carry's arch: none at either end
            target = target + math.sin(math.pi * a) * np.asarray(st.ramp_arch)
        if st.ramp_k >= ticks:
            st.ramp, st.ramp_arch, st.wait = None, None, c.settle_ticks if then_wait is None else then_wait
        else:
            st.wait = 1
        return [self._move(target)]

    def _first_jacobian(self, q: np.ndarray) -> np.ndarray:
        """``dy/dq`` (3 x n) from the learned head_arm map: gaze per joint, in pixels."""
        c = self.config
        m = self.state.models["head_arm"]
        idx = [c.joints.index(j) for j in m.inputs]
        scale = np.array([c.fx, -c.fx, 2.0 * c.fx])  # pan -> u, tilt -> -v, vergence -> disparity
        J = np.zeros((3, len(c.joints)))
        J[:, idx] = scale[:, None] * lwr.jacobian(self._map("head_arm"), q[idx])[:3]
        return J

    def _params(self) -> lj.GraspServoParams:
        c = self.config
        D, C = lj.metric_for_spacing(c.region_spacing_rad, len(c.joints))
        return lj.GraspServoParams(D=D, C=C, K=c.step_rad, E=c.tolerance_px, max_iterations=c.max_iterations,
                                   weights=None if c.weights is None else np.asarray(c.weights))

    def _object_features(self, blobs: BlobFeatures | None) -> np.ndarray | None:
        """The object's stereo features [px]; unseen (the hand above hides a small object), its fixation: the eyes
        hold its memorised gaze, with symmetric vergence on it, so it is at the image centre with zero disparity."""
        y = _features(blobs, self.state.object or "")
        if y is None and blobs is not None and blobs.camera is not None:
            y = np.array([blobs.camera[2], blobs.camera[3], 0.0])
        return y

    def _target(self, y_obj: np.ndarray | None) -> np.ndarray | None:
        shape, c = self._shape(), self.config
        if y_obj is None:
            return None
        if c.grasp and shape.two_point:  # the marker where the two-point approach starts
            return self._point_target(y_obj, c.descend_from)[3:]
        offset = np.asarray(shape.offset_px) if c.grasp else np.zeros(3)
        return self._above(y_obj, offset, c.approach_px)

    def _start_servo(self, tick: int, q: np.ndarray, blobs: BlobFeatures | None) -> Outputs:
        st, c = self.state, self.config
        y_obj = self._object_features(blobs)
        y, y_star = _features(blobs, c.hand_colour), self._target(y_obj)
        st.object_y = None if y_obj is None else y_obj.tolist()
        st.tick_open_loop = tick
        st.open_loop_error = None if y is None or y_star is None else float(np.linalg.norm(y_star - y))
        st.target = None if y_star is None else y_star.tolist()
        st.errors = []
        servo = lj.init_state(self._params(), self._first_jacobian(q)) if st.servo is None else \
            lj.start(lj.LocalJacobiansState.from_dict(st.servo))
        st.servo = servo.to_dict()
        st.step = Step.SERVO
        return self._servo_step(tick, q, blobs)

    def _servo_step(self, tick: int, q: np.ndarray, blobs: BlobFeatures | None) -> Outputs:
        st, c = self.state, self.config
        assert st.servo is not None
        servo = lj.LocalJacobiansState.from_dict(st.servo)
        y = _features(blobs, c.hand_colour)
        y_star = np.asarray(st.target) if st.target is not None else None
        if y_star is None:  # the object was not seen at the start: nothing to servo to
            y = None
        servo = lj.step(servo, q, y, y_star if y_star is not None else np.zeros(3), blocked=self._blocked(),
                        avoid=self._avoid(c.joints))
        if y is not None and y_star is not None and servo.outcome != "running":
            log.info("grasper: at the end y* - y = %s px", np.round(y_star - y, 1).tolist())
        st.servo = servo.to_dict()
        if math.isfinite(servo.error):
            st.errors.append(servo.error)
        if servo.outcome == "running":
            st.wait = c.servo_ticks
            return [self._move(q + servo.command)]
        return self._finish(tick, servo)

    def _finish(self, tick: int, servo: lj.LocalJacobiansState) -> Outputs:
        st = self.state

        trial = ReachToObject(trial=st.trial, object=st.object or "", tick_open_loop=st.tick_open_loop,
                              tick_servoed=tick, open_loop_error_px=st.open_loop_error,
                              servo_iterations=servo.iteration, outcome=servo.outcome,  # type: ignore[arg-type]
                              error_px=list(st.errors), regions=len(servo.regions), attempt=st.attempt)
        log.info("grasper: trial %d (%s): %s after %d iterations; open-loop error %s px, then %s", st.trial,
                 st.object, servo.outcome, servo.iteration, st.open_loop_error,
                 [round(e, 1) for e in st.errors[::10]])
        out: list[tuple[str, Message]] = [(REACH_KEY, trial)]
        c = self.config
        near = (servo.outcome == "unreachable" and c.reach_accept_px is not None
                and math.isfinite(servo.error) and servo.error <= c.reach_accept_px)
        if near:
            log.info("grasper: trial %d (%s): %.1f px from the target after %d iterations, within %.0f px: on to the "
                     "approach", st.trial, st.object, servo.error, servo.iteration, c.reach_accept_px)
        if self.config.grasp and (servo.outcome == "converged" or near):
            st.step, st.approach_left, st.iterations, st.lift = Step.APPROACH, self.config.approach_px, 0, []
            st.descent, st.probe_k, st.probe_y, st.probe_J = self.config.descend_from, -1, None, None
            st.point_region, st.point_last = None, None  # a fresh Jacobian each trial, from the probe
            st.touched, st.unseen, st.q_prev, st.close_k, st.hand_hold = 0, 0, None, 0, None
            st.approach_counts, st.approach_error, st.approach_best, st.stalls = [0, 0, 0], None, None, 0
            st.tick_closed = None
            return out
        if self.config.grasp:  # no grasp without the hand at the object: a failed trial, not a failed grasp
            trial = GraspTrial(trial=st.trial, object=st.object or "", grasp=self._grasp_type(), success=False,
                               touch_fraction=0.0, rise_px=(None, None), reason=f"reach {servo.outcome}",
                               reached=False, attempt=st.attempt)
            out.append((TRIAL_KEY, trial))
            if servo.outcome == "lost":
                out += self._remap("lost while reaching")
        return out + self._next(not self.config.grasp)  # a reach alone is not tried again

    def _next(self, success: bool) -> list[tuple[str, Message]]:
        """After an attempt: the next trial, or, where it failed with ``attempts`` left, this trial again, from rest
        and a fresh near-space map (a failed grasp may have pushed the object: the map is made anew)."""
        st, c = self.state, self.config
        out: list[tuple[str, Message]] = []
        if success or st.attempt + 1 >= c.attempts:
            st.trial, st.attempt = st.trial + 1, 0
            if c.on_request and st.requests:  # a move whose grasp failed for good: nothing carried
                out.append(self._move_done(st.requests[0], MoveOutcome.NOT_GRASPED, "the grasp failed"))
                st.requests = st.requests[1:]
                if st.near_space is not None and st.requests:
                    out += self._remap("a grasp failed")
        else:
            st.attempt += 1
            if st.near_space is not None:  # (not yet asked for)
                out += self._remap(f"attempt {st.attempt} failed, trying again")
        return out + self._end_trial()

    def _end_trial(self) -> list[tuple[str, Message]]:
        """The hand opens and the arm retreats upwards (the lift primitive from where it is), then goes to rest."""
        st, c = self.state, self.config
        out: list[tuple[str, Message]] = [(GAZE_GOAL_KEY, GazeGoal(hold=False)),
                                          (metric_key(self.name, "trials"), Metric(name="trials", value=st.trial))]
        q = np.asarray(st.q_last) if st.q_last is not None else None
        above = self._raised(q) if q is not None else None
        st.step, st.wait = Step.RETREAT, c.settle_ticks
        out.append(self._move(above, c.open_hand if c.grasp else None))
        return out

    def _to_rest(self) -> Outputs:
        st, c = self.state, self.config
        # (a trial tried again keeps its placement)
        placed = c.place_each_trial and st.trial < c.trials and st.attempt == 0
        st.step, st.wait = (Step.PLACED if placed else Step.WAIT), c.settle_ticks
        return [self._move(None, c.rest)]

    def _place(self) -> Outputs:
        """The caregiver places the objects anew; the next trial waits for the map made after it."""
        st, c = self.state, self.config
        st.near_space, st.map_generation = None, st.map_generation + 1
        st.step = Step.WAIT
        only = [c.present[st.trial % len(c.present)]] if c.present else None
        return [(PLACE_KEY, PlaceObjects(seed=c.place_seed + st.trial, only=only))]

    def _remap(self, why: str) -> list[tuple[str, Message]]:
        """The object is not where the map has it (knocked over, rolled away): the map is made anew."""
        st = self.state
        st.near_space, st.map_generation = None, st.map_generation + 1
        return [(REMAP_KEY, RemapRequest(reason=f"{st.object}: {why}"))]

    # ------------------------------------------------------------------------------------------ the grasp

    def _grasp_type(self) -> GraspType:
        c, st = self.config, self.state
        if c.attempt_types:
            return c.attempt_types[min(st.attempt, len(c.attempt_types) - 1)]
        if st.object in c.grasp_for:
            return c.grasp_for[st.object]
        # cycle the types per object, so that every object gets every type in turn
        n = len(c.present) or len(self._objects()) or 1
        return c.grasp_types[(st.trial // n) % len(c.grasp_types)]

    def _shape(self) -> GraspShape:
        kind = self._grasp_type()
        return ORIENTED_PRECISION if kind == "precision" and self.config.oriented_precision else \
            self.config.shapes[kind]

    def _avoid(self, joints: list[str]) -> jl.LimitAvoidance | None:
        """The joint-limit avoidance for ``joints`` (None: off, or a joint with no range)."""
        c = self.config
        if c.limit_margin_rad is None or not set(joints) <= set(c.joint_ranges):
            return None
        lower, upper = np.array([c.joint_ranges[j] for j in joints]).T
        return jl.LimitAvoidance(lower, upper, c.limit_margin_rad, c.limit_gain)

    def _blocked(self, joints: list[str] | None = None) -> np.ndarray:
        return np.array([self.state.blocked.get(j, 0) > 0 for j in (joints or self.config.joints)])

    def _approach_joints(self) -> list[str]:
        """The two-point approach's joints: the arm's and ``orient_joints``."""
        c = self.config
        return c.joints + [j for j in c.orient_joints if j not in c.joints]

    def _move_approach(self, qx: np.ndarray) -> tuple[str, Message]:
        """A position command for :meth:`_approach_joints` at ``qx``."""
        n = len(self.config.joints)
        return self._move(qx[:n], dict(zip(self._approach_joints()[n:], qx[n:].tolist(), strict=True)))

    def _servo_to(self, q: np.ndarray, y: np.ndarray | None, y_star: np.ndarray,
                  avoid: bool = True) -> tuple[str, Message] | None:
        """One Table 3.1 step towards ``y_star`` with the regions learned so far (no stop test); ``avoid``: with the
        joint-limit avoidance, where configured."""
        st = self.state
        assert st.servo is not None
        servo = lj.LocalJacobiansState.from_dict(st.servo)
        # one-step episodes: the regions and Jacobians carry on
        servo = lj.step(lj.start(servo), q, y, y_star, blocked=self._blocked(),
                        avoid=self._avoid(self.config.joints) if avoid else None)
        st.servo = servo.to_dict()
        return self._move(q + servo.command) if servo.outcome == "running" else None

    def _orient_to(self, q: np.ndarray, y: np.ndarray | None, y_star: np.ndarray,
                   base: np.ndarray | None = None) -> tuple[str, Message] | None:
        """One step of the two prioritised tasks (:func:`skills.orienting.orienting_step`) with the two points'
        Jacobian, Broyden-updated first with the last step's effect (Table 3.1 step 4); the command is ``base``
        (default: ``q``, the measured joints) plus the step."""
        st, c = self.state, self.config
        if y is None or st.point_region is None:
            st.point_last = None
            return None
        params = self._params()
        region = lj.Region.from_dict(st.point_region)
        if st.point_last is not None:
            last_q, last_y = (np.asarray(v) for v in st.point_last)
            region = lj.update_region(region, q - last_q, y - last_y, params)
        st.point_region = region.to_dict()
        w = None if c.orient_weights is None else np.asarray(c.orient_weights, dtype=float)
        rest = np.array([c.orient_rest.get(j, np.nan) for j in self._approach_joints()])
        posture = (q - rest) if c.orient_rest else None
        avoid = self._avoid(self._approach_joints())
        if avoid is not None:  # a joint near its range's end: back to the margin's edge, before any rest
            posture = jl.with_limits(posture, avoid.request(q))
        dq = orienting_step(region.J, y, y_star, 3, c.step_rad, free=~self._blocked(self._approach_joints()),
                            weights=w, posture_error=posture, posture_gain=c.orient_rest_gain)
        if not np.linalg.norm(dq) >= params.min_motion:
            st.point_last = None
            return None
        st.point_last = [q.tolist(), y.tolist()]
        return self._move_approach((q if base is None else base) + dq)

    def _approach_summary(self) -> str:
        """Why the two-point approach found no touch, for its verdict: how far down it got, how far the grip point
        was from its target, and its iterations with a point unseen, with no step and aligned."""
        st = self.state
        unseen, still, aligned = st.approach_counts
        error = "unseen" if st.approach_error is None else f"{st.approach_error:.1f} px"
        return (f": {st.descent:.2f} of the way down, the grip point {error} from its target; of {st.iterations - 1} "
                f"iterations, {unseen} with a hand point unseen, {still} with no step, {aligned} aligned"
                + (f"; raised and probed anew {st.stalls} time{'s' if st.stalls > 1 else ''} after stalling"
                   if st.stalls else ""))

    def _point_target(self, y_obj: np.ndarray, descent: float | None = None) -> np.ndarray:
        """Both points' targets ``(6,)`` [px], the grip point's then the marker's: ``descent`` (default: the
        state's) of the way from above the object (0) to the touch (1), along a straight line in feature space (the
        hand's way down)."""
        shape, obj = self._shape(), self._map_object()
        assert shape.point_above and shape.point_touch and shape.marker_above and shape.marker_touch
        a = self.state.descent if descent is None else descent
        return np.concatenate([y_obj + (1.0 - a) * up.at(obj.pan, obj.tilt) + a * down.at(obj.pan, obj.tilt)
                               for up, down in ((shape.point_above, shape.point_touch),
                                                (shape.marker_above, shape.marker_touch))])

    def _stalled(self) -> bool:
        """The two-point approach has not brought the grip point 1 px nearer its target for ``stall_iterations``
        and is not aligned: a finger held against the block or the table (the probe's Jacobian then is not that of
        a free hand, and the servo turns the arm while the points stay put). Keeps the best error so far, and
        when it came."""
        st, c = self.state, self.config
        if not c.stall_iterations or st.approach_error is None or st.stalls >= c.max_stalls:
            return False
        if st.approach_error <= c.align_px:
            st.approach_best = None
            return False
        if st.approach_best is None or st.approach_error < st.approach_best[0] - 1.0:
            st.approach_best = [st.approach_error, float(st.iterations)]
            return False
        return st.iterations - st.approach_best[1] >= c.stall_iterations

    def _unstall(self, q: np.ndarray) -> Outputs:
        """Stalled: the hand up by the lift primitive (clear of what holds it), the descent back to its start, and
        the two points' Jacobian probed anew from there."""
        st, c = self.state, self.config
        st.stalls += 1
        log.info("grasper: trial %d (%s): the two-point approach stalled %.1f px from its target for %d iterations; "
                 "raised, probed anew", st.trial, st.object, st.approach_error, c.stall_iterations)
        st.descent, st.probe_k, st.probe_y, st.probe_J = c.descend_from, -1, None, None
        st.point_region, st.point_last, st.approach_best = None, None, None
        st.wait = c.settle_ticks
        return [self._move_approach(np.concatenate([self._raised(q[:len(c.joints)]), q[len(c.joints):]]))]

    def _probe(self, q: np.ndarray, y: np.ndarray | None) -> Outputs:
        """One exploratory move: joint ``probe_k`` by ``probe_rad``; the change of both points' features gives
        that column of their Jacobian (6 x n [px/rad]; a turn of the hand moves them differently, which the
        marker's learned Jacobian cannot tell)."""
        st, c = self.state, self.config
        st.wait = c.servo_ticks
        n = len(self._approach_joints())
        if y is None:  # a point unseen: the learned marker Jacobian for both, the turn unknown
            st.probe_k, st.probe_y = n, None
            J = np.zeros((6, n))
            J[:, :len(c.joints)] = np.vstack([self._first_jacobian(q[:len(c.joints)])] * 2)
        else:
            k = st.probe_k
            J = np.asarray(st.probe_J) if st.probe_J is not None else np.zeros((6, n))
            if k >= 0 and st.probe_y is not None:
                J[:, k] = probe_column(np.asarray(st.probe_y), y, c.probe_rad)
            st.probe_k, st.probe_y, st.probe_J = k + 1, y.tolist(), J.tolist()
        if st.probe_k >= n:
            D, _ = lj.metric_for_spacing(c.region_spacing_rad, n)
            st.point_region = lj.Region(x=q, D=D, J=J).to_dict()
            st.point_last = None
            return None
        dq = np.zeros(n)
        dq[st.probe_k] = c.probe_rad
        return [self._move_approach(q + dq)]

    def _see_object(self, blobs: BlobFeatures | None) -> None:
        """Keep the object's stereo features from its most complete view (the largest blob, in the eye that sees
        less of it) since the eyes hold its gaze: the hand coming over a small object hides part of it in one
        eye, which shifts that blob's centre and the disparity (1.6 px, 4 cm in depth, measured)."""
        st = self.state
        left, right = _pair(blobs, st.object or "")
        if left is None or right is None:
            return
        area = min(left.area, right.area)
        y = stereo_features(left, right)
        if y is not None and area >= st.object_area:
            st.object_area, st.object_seen = float(area), y.tolist()

    def _map_object(self) -> NearSpaceObject:
        """The trial's object in the near-space map."""
        st = self.state
        assert st.near_space is not None
        return next(o for o in st.near_space.objects if o.id == st.object)

    def _hand_point(self, frame: GrasperFrame) -> np.ndarray | None:
        """The stereo features ``[(u_l + u_r) / 2, (v_l + v_r) / 2, u_l - u_r]`` [px] of the hand's lowest point
        (:func:`skills.hand_segment.lowest_point` of the hand segmented around its marker in each eye), or None
        when either eye lacks the image, the marker or a whole hand."""
        if frame.left is None or frame.right is None:
            return None
        uv = []
        for image, marker in zip((frame.left, frame.right), _pair(frame.blobs, self.config.hand_colour),
                                 strict=True):
            if marker is None:
                return None
            p = lowest_point(segment_hand(image.rgb.to_numpy(), (marker.u, marker.v), marker.area))
            if p is None:
                return None
            uv.append(p)
        (ul, vl), (ur, vr) = uv
        return np.array([(ul + ur) / 2.0, (vl + vr) / 2.0, ul - ur])

    def _grasp_step(self, tick: int, q: np.ndarray, frame: GrasperFrame) -> Outputs:
        """Approach until touch (section 3.1.3: "the hand closing after touch"), close, lift, hold, judge."""
        st, c = self.state, self.config
        touching = [] if frame.touch is None else [n for n, on in zip(frame.touch.sensors, frame.touch.contact,
                                                                       strict=True) if on]
        hand, obj = _features(frame.blobs, c.hand_colour), _features(frame.blobs, st.object or "")
        st.iterations += 1
        if st.step == Step.APPROACH:
            shape = self._shape()
            close_on = set(shape.close_on)
            if shape.two_point and st.descent < c.touch_from:
                touching = []  # far above the planned touch: a finger on the table, the servo lifts it off
            st.touched += bool(touching)
            if touching and (not close_on or close_on & set(touching) or st.touched > c.touch_patience):
                st.step, st.close_k, st.hand_hold = Step.CLOSE, 0, None
                if hand is not None and st.object_y is not None:
                    st.touch_offset = (hand - np.asarray(st.object_y)).tolist()
                back = np.asarray(st.q_prev) if shape.back_off and st.q_prev is not None else None
                return self._close_step(touching, back)
            if obj is not None:
                st.unseen = 0
                if not shape.two_point:
                    # (the other point's offset holds for the object's features from before the hand came over
                    # it: the hand hides part of a small one, which shifts its blob's centre)
                    st.object_y = obj.tolist()
            else:
                st.unseen += 1
            patience = c.oriented_occluded_iterations if shape.two_point else c.occluded_iterations
            if obj is None and (st.unseen > patience or st.object_y is None):
                # knocked over or rolled out of view: the map is made anew
                return [*self._remap("lost while approaching"), *self._judged(tick, "object lost while approaching")]
            if st.iterations > (c.oriented_iterations if shape.two_point else c.approach_iterations):
                return self._judged(tick, "no touch while approaching" + (self._approach_summary()
                                                                          if shape.two_point else ""))
            st.q_prev = q.tolist()
            y_obj = np.asarray(st.object_y)
            if not shape.two_point:
                st.approach_left -= c.descend_px
                offset = np.asarray(shape.offset_px)
                move = self._servo_to(q, hand, self._above(y_obj, offset, st.approach_left))
            else:  # approaching and orienting (section 3.1.3): aligned over the object first, then straight down
                qx, both = self._two_point_seen(frame)
                if st.probe_k < len(qx):  # the two points' Jacobian: one small move per joint
                    return self._probe(qx, both)
                if st.object_seen is not None:
                    y_obj = np.asarray(st.object_seen)
                target = self._point_target(y_obj)
                w = np.ones(3) if c.weights is None else np.asarray(c.weights)
                counts = list(st.approach_counts)
                if both is None:
                    counts[0] += 1
                else:
                    st.approach_error = float(np.linalg.norm(w * (target[:3] - both[:3])))
                if both is not None and self._stalled():
                    return self._unstall(qx)
                if both is not None and st.approach_error is not None and st.approach_error <= c.align_px:
                    counts[2] += 1
                    st.descent = min(st.descent + 1.0 / c.descend_steps, c.descend_beyond)
                    target = self._point_target(y_obj)
                move = self._orient_to(qx, both, target)
                if move is None and both is not None:
                    counts[1] += 1
                st.approach_counts = counts
            st.wait = c.servo_ticks
            return [move] if move is not None else None
        if st.step == Step.CLOSE:
            st.close_k += 1
            if st.close_k < c.close_ticks + self._shape().close_ramp_ticks:
                return self._close_step(touching, None)
            st.step, st.iterations, st.tick_closed, st.lift_from = Step.LIFT, 0, tick, q.tolist()
            st.lift_y0, st.lift_q, st.point_last = None, None, None
        # LIFT, then hold: raise the hand, recording what the eyes and the touch sense each tick.
        st.lift.append({"touch": touching, "object": self._per_eye(frame.blobs, st.object or ""),
                        "hand": self._per_eye(frame.blobs, c.hand_colour)})
        if st.iterations % c.view_every == 0:
            self._keep_view(frame)
        st.wait = 1
        if st.iterations >= c.lift_iterations + c.hold_ticks:
            return self._judged(tick, None)
        if st.iterations > c.lift_iterations:
            return None  # holding still
        if self._shape().two_point and c.lift_to is not None and st.point_region is not None:
            move = self._lift_two_point(frame)
            return [move] if move is not None else None
        return [self._move(self._lift_posture(st.iterations / c.lift_iterations))]

    def _two_point_seen(self, frame: GrasperFrame) -> tuple[np.ndarray, np.ndarray | None]:
        """The two-point approach's joints (:meth:`_approach_joints`) and both points' features ``(6,)`` [px] (None:
        either unseen)."""
        assert frame.joints is not None
        q_all = dict(zip(frame.joints.names, frame.joints.q.to_numpy().tolist(), strict=False))
        qx = np.array([q_all[j] for j in self._approach_joints()])
        point, hand = self._hand_point(frame), _features(frame.blobs, self.config.hand_colour)
        return qx, None if point is None or hand is None else np.concatenate([point, hand])

    def _lift_two_point(self, frame: GrasperFrame) -> tuple[str, Message] | None:
        """One tick of the two-point lift: both points go back up the approach's way down (its feature-space line,
        the hand's straight way down), ``lift_to`` reached at ``lift_iterations``; relative to where they were at
        the close, since the closed thumb's lowest point is not the open one's. The hand keeps its turn."""
        st, c = self.state, self.config
        assert c.lift_to is not None
        qx, both = self._two_point_seen(frame)
        y_obj = np.asarray(st.object_seen if st.object_seen is not None else st.object_y)
        if st.lift_y0 is None:
            if both is None:
                return None
            st.lift_y0 = both.tolist()
        # (the descent stays where the hand closed)
        a = st.descent + (c.lift_to - st.descent) * min(1.0, st.iterations / c.lift_iterations)
        y0 = np.asarray(st.lift_y0)
        # from the last command, not the measured joints: holding the object the arm lags its command (gravity),
        # and steps from where it is stalled the lift halfway (3-5 cm, the sphere judged not risen)
        base = qx if st.lift_q is None else np.clip(st.lift_q, qx - c.lift_lead_rad, qx + c.lift_lead_rad)
        move = self._orient_to(qx, both, y0 + self._point_target(y_obj, a) - self._point_target(y_obj), base)
        if move is not None:
            named = dict(zip(move[1].names, move[1].values, strict=True))  # type: ignore[attr-defined]
            st.lift_q = [named[j] for j in self._approach_joints()]
        return move

    def _close_step(self, touching: list[str], arm: np.ndarray | None) -> Outputs:
        """One tick of the closing: the hand motors ``close_k / close_ramp_ticks`` of the way from the pre-shape to
        the grasp's closing targets, or held where they are once ``hold_on`` all touch; ``arm``: also this posture."""
        st, shape = self.state, self._shape()
        if st.hand_hold is None and shape.hold_on and set(shape.hold_on) <= set(touching) and st.close_k > 0:
            st.hand_hold = {m: v + shape.hold_squeeze.get(m, 0.0) for m, v in self._closing(st.close_k - 1).items()}
        st.wait = 1
        if st.hand_hold is not None:
            return [self._move(arm, st.hand_hold)] if arm is not None else None
        if shape.close_ramp_ticks == 0 and st.close_k > 0 and arm is None:
            return None  # closed at once, waiting for the fingers
        return [self._move(arm, self._closing(st.close_k))]

    def _closing(self, k: int) -> dict[str, float]:
        shape = self._shape()
        start = {**self.config.open_hand, **shape.preshape}
        a = 1.0 if shape.close_ramp_ticks == 0 else min(1.0, (k + 1) / shape.close_ramp_ticks)
        return {m: start.get(m, 0.0) + a * (v - start.get(m, 0.0)) for m, v in shape.close.items()}

    def _lift_posture(self, fraction: float) -> np.ndarray:
        """The lift, a motor primitive: from the posture where the hand closed, the ``grasp_lift_rad`` joints (else
        ``lift_rad``'s) move in equal steps (the elbow and the shoulder flex). Image servoing up at a fixed
        disparity stalls: at the table's far side the shoulder is near its flexion limit (45 deg) and the hand can
        rise only by coming back; the arm-head posture for a point above is clamped there too. A slow motion keeps
        the grip."""
        c, q0 = self.config, np.asarray(self.state.lift_from)
        lift = c.lift_rad if c.grasp_lift_rad is None else c.grasp_lift_rad
        return q0 + fraction * np.array([lift.get(j, 0.0) for j in c.joints])

    def _keep_view(self, frame: GrasperFrame) -> None:
        """The left eye's view of the hand (segmented around its marker), with the hand motors' positions."""
        st, c = self.state, self.config
        if frame.left is None or frame.motors is None or frame.blobs is None:
            return
        marker = next((b for b in frame.blobs.left if b.name == c.hand_colour and not b.at_border), None)
        motors = dict(zip(frame.motors.names, frame.motors.position.to_numpy().tolist(), strict=False))
        if marker is None or not all(m in motors for m in c.hand_motors):
            return
        v = hand_vector(frame.left.rgb.to_numpy(), (marker.u, marker.v), marker.area, size=c.view_size)
        if v is None:
            return
        views = st.views if st.views.size else np.zeros((0, v.size), dtype=np.float16)
        st.views = np.vstack([views, v.astype(np.float16)[None]])
        st.views_q = np.vstack([st.views_q, np.array([[motors[m] for m in c.hand_motors]], dtype=np.float32)])

    @staticmethod
    def _per_eye(blobs: BlobFeatures | None, colour: str) -> dict[str, list[float] | None]:
        out: dict[str, list[float] | None] = {"left": None, "right": None}
        if blobs is not None:
            for eye, seen in (("left", blobs.left), ("right", blobs.right)):
                b = next((b for b in seen if b.name == colour), None)
                out[eye] = None if b is None else [b.u, b.v]
        return out

    def _judged(self, tick: int, failed: str | None) -> Outputs:
        st = self.state
        grasp = self._grasp_type()
        if failed is None:
            ticks = [go.LiftTick(touch=frozenset(t["touch"]) & set(go.TOUCH_SENSORS),
                                 object_px={k: tuple(v) if v else None for k, v in t["object"].items()},
                                 hand_px={k: tuple(v) if v else None for k, v in t["hand"].items()})
                     for t in st.lift]
            outcome = go.judge_grasp(ticks, grasp)
            rise = {e.eye: e.rise_px for e in outcome.eyes}
            trial = GraspTrial(trial=st.trial, object=st.object or "", grasp=grasp, success=outcome.success,
                               touch_fraction=outcome.touch_fraction,
                               rise_px=(rise.get("left"), rise.get("right")), reason="; ".join(outcome.reasons),
                               tick_closed=st.tick_closed, tick_end=tick, attempt=st.attempt)
        else:
            trial = GraspTrial(trial=st.trial, object=st.object or "", grasp=grasp, success=False,
                               touch_fraction=0.0, rise_px=(None, None), reason=failed, attempt=st.attempt)
        log.info("grasper: trial %d (attempt %d): %s grasp of %s %s%s", st.trial, st.attempt, grasp, st.object,
                 "succeeded" if trial.success else "failed", f" ({trial.reason})" if trial.reason else "")
        out: list[tuple[str, Message]] = [(TRIAL_KEY, trial)]
        if st.views.size:
            out.append((HAND_VIEWS_KEY, HandViews(
                trial=st.trial, object=st.object or "", grasp=grasp, success=trial.success,
                size=self.config.view_size, motors=list(self.config.hand_motors),
                views=NDArray.from_numpy(st.views), q=NDArray.from_numpy(st.views_q))))
        st.views, st.views_q = np.zeros((0, 0), dtype=np.float16), np.zeros((0, 4), dtype=np.float32)
        if self.config.on_request and trial.success and st.requests:
            return out + self._carry(np.asarray(st.q_last))
        return out + self._next(trial.success)
