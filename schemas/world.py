"""World domain: what the robot knows of the objects around it (thesis section 3.1.1, the near-space map).

The robot finds salient objects (colour blobs that are not its hand), foveates each in turn with symmetric
vergence and memorises where it looked: in proprioceptive coordinates (the gaze ``pan, tilt, vergence`` [rad]
that fixates the object) and as a point in the head frame [m] (``head_base``: Table A.1's frame 0, fixed to the
torso; x forward, y right, z down, see sim/README.md "Frames"), with the vergence distance ``d = (b/2) tan psi``.

* ``eyes/attend`` (:class:`AttendGoal`): which colour the eyes fixate (None: their configured target, the hand).
* ``world/near_space`` (:class:`NearSpaceMap`): the whole map, published whenever an object is (re)memorised.
"""

from __future__ import annotations

from pydantic import Field

from schemas.base import Frozen, Message
from schemas.registry import KEYS


class AttendGoal(Message):
    """Fixate the blob of ``colour`` (a name of :data:`skills.blobs.DEFAULT_RANGES`); None: the eyes' own target."""

    colour: str | None = None


class NearSpaceObject(Frozen):
    """One memorised object."""

    id: str = Field(description="stable within a run: the colour's name (one object per colour)")
    colour: str
    pan: float = Field(allow_inf_nan=False, description="gaze that fixated it [rad]")
    tilt: float = Field(allow_inf_nan=False)
    vergence: float = Field(allow_inf_nan=False, description="mean inward vergence of the two eyes [rad]")
    distance_m: float = Field(ge=0, allow_inf_nan=False, description="d = (b/2) tan psi, from the eyes' midpoint")
    head_xyz: tuple[float, float, float] = Field(description="the fixation point in head_base [m]")
    last_seen_tick: int = Field(ge=0)
    within_reach: bool = Field(description="nearer than the farthest the robot has seen its own hand")


class NearSpaceMap(Message):
    """Every object memorised so far (section 3.1.1's peripersonal map)."""

    tick: int = Field(ge=0)
    objects: list[NearSpaceObject]
    reach_m: float | None = Field(None, ge=0, description="the farthest hand fixation seen (the reach), if any")
    passes: int = Field(0, ge=0, description="complete passes over every object in view so far")
    complete: bool = Field(False, description="the last pass has ended: every object in view was visited")
    generation: int = Field(0, ge=0, description="how many times the map was made anew (world/place, world/remap)")


class ObjectError(Frozen):
    id: str
    object: str = Field(description="the scene object of that colour (ground truth)")
    error_m: float = Field(ge=0, allow_inf_nan=False, description="|memorised - true centre| in head_base")
    true_head_xyz: tuple[float, float, float]


class NearSpaceEvaluation(Message):
    """The evaluator's comparison of a complete map with ground truth (evaluation only: no actor learns from it)."""

    tick: int = Field(ge=0)
    objects: list[ObjectError]
    missing: list[str] = Field(default_factory=list, description="scene objects the map does not have")


class PlaceObjects(Message):
    """The caregiver puts the scene's objects back on the table at new random places (seeded), between the trials
    of an experiment (issue 10's fig-3.2: "random placement" per trial). Not the robot's act: the body applies it
    at the next tick (:meth:`sim.body_sim.BodySim.place_objects`) and the near-space map is made anew."""

    seed: int = Field(ge=0, lt=2**31)
    only: list[str] | None = Field(None, description="just these scene objects on the table, the others put away "
                                                     "(one object presented at a time); None: all")


class RemapRequest(Message):
    """Forget the near-space map and make it anew (an object was knocked over or is not where it was mapped)."""

    reason: str = ""


ATTEND_KEY = KEYS.declare("eyes/attend", AttendGoal)
PLACE_KEY = KEYS.declare("world/place", PlaceObjects)
REMAP_KEY = KEYS.declare("world/remap", RemapRequest)
NEAR_SPACE_KEY = KEYS.declare("world/near_space", NearSpaceMap)
NEAR_SPACE_EVAL_KEY = KEYS.declare("evaluator/near_space", NearSpaceEvaluation)
