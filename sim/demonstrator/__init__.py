"""The demonstrator: a seated human-like puppet across the table that performs scripted demonstrations.

Body (proportions in :class:`sim.scene_config.DemonstratorBody`, defaults: shoulders 1.12 m above the floor,
upper arm 0.31 m, forearm 0.28 m, palm 0.10 m): stool and legs (fixed), torso on a waist pitch joint,
neck/head on pan and tilt, and two arms. Each arm has a 3-DOF shoulder (flexion, abduction, humeral
rotation), an elbow, a 2-DOF wrist (roll = pronation/supination, then flexion: the two that orient the
palm) and a skin-coloured hand with the robot's finger structure: thumb rotation + 2 flexion joints, index
3 joints, middle, ring and little 2 joints each (12 hand joints). Shirt and sleeves are dark blue, hands,
wrists, neck and face are skin-coloured, so vision can segment the hands by colour (thesis section 3.2.4).

Frames: the demonstrator frame D has its origin on the floor under the torso centre, x forward (the way
it faces), y to its left, z up. At azimuth 180 deg it sits across the table facing the robot (-x world),
so its right hand is on the world +y side. Joint zero: arms hanging down, palms facing the thighs, thumbs
forward; positive shoulder flexion raises the arm forward, positive abduction raises it sideways, positive
humeral rotation is internal, positive elbow flexes, positive wrist roll pronates, positive wrist flexion
and finger flexion curl toward the palm, positive thumb rotation opposes the thumb.

It is a puppet: a fixed-root SAPIEN articulation built with the articulation builder, visual shapes only
(no collision: it never pushes anything), gravity off, and :meth:`Demonstrator.step` writes its joint
positions (``set_qpos``) when they changed. Truth: one :class:`~schemas.truth.BodyGeometry` (group
``demonstrator``) per link that has shapes; link frames are posed by :meth:`Demonstrator.poses`.

Scripts are data: ``sim/demos/<name>.toml`` (see :class:`DemoScript`, :class:`Keyframe`), named arm and
hand poses in ``sim/demos/poses.toml``. A keyframe sets targets for some joints (the others keep their
previous value) and the player interpolates between keyframes (minimum jerk, zero velocity at each
keyframe, or a C1 cubic through them). Reach keyframes (``reach = "small_sphere"``) are solved by the
puppet's own inverse kinematics (damped least squares on the numpy forward kinematics below, over the
arm's six joints and the waist, which leans only when the arm falls short; grasp point: the palm surface,
or for a small sphere the pinch point between thumb and index tips) when the player enters the segment
that leads to them, so they aim where the object is at that moment. ``event = "grasp NAME"`` attaches
an object to the hand: the object is made kinematic and from then on follows the palm with the relative
pose it had at the grasp; ``release`` makes it dynamic again, at rest, so it drops onto the table.

Modules, one concern each (everything public is re-exported here): :mod:`.joints` (names, limits),
:mod:`.script` (scripts and the pose library, no SAPIEN), :mod:`.hand` (hand dimensions), :mod:`.body`
(links, joints, shapes as data), :mod:`.kinematics` (numpy forward kinematics, placement at the table),
:mod:`.player` (keyframe playback), :mod:`.reach` (keyframe resolution and inverse kinematics),
:mod:`.grasp` (grasp and release), :mod:`.puppet` (the SAPIEN articulation, :class:`Demonstrator`).
:mod:`.grasp_demos` (the grasp demonstrations of thesis section 3.2.4: specs, scripts, the data set) is imported
on its own, not re-exported here (it needs :mod:`sim.world`, which imports this package).
"""

from sim.demonstrator.body import JointSpec, LinkSpec, build_links
from sim.demonstrator.grasp import DemoEvent, Held
from sim.demonstrator.hand import HandDims, hand_dims
from sim.demonstrator.joints import (
    ARM_JOINTS,
    BODY_JOINTS,
    HAND_JOINTS,
    JOINT_INDEX,
    JOINT_NAMES,
    LIMITS,
    LINK_PREFIX,
    SIDE_SIGN,
    SIDES,
    joint_limits,
    joint_names,
)
from sim.demonstrator.kinematics import Kinematics, demonstrator_geometry, demonstrator_root
from sim.demonstrator.player import Playback
from sim.demonstrator.puppet import Demonstrator, build_demonstrator, demonstrator_poses
from sim.demonstrator.script import (
    DEMOS_DIR,
    POSES_FILE,
    DemoScript,
    DemoScriptError,
    Keyframe,
    PoseLibrary,
    demo_from_dict,
    demo_names,
    load_demo,
    pose_library,
)

__all__ = [
    "ARM_JOINTS", "BODY_JOINTS", "DEMOS_DIR", "HAND_JOINTS", "JOINT_INDEX", "JOINT_NAMES", "LIMITS", "LINK_PREFIX",
    "POSES_FILE", "SIDES", "SIDE_SIGN", "DemoEvent", "DemoScript", "DemoScriptError", "Demonstrator", "HandDims",
    "Held", "JointSpec", "Keyframe", "Kinematics", "LinkSpec", "Playback", "PoseLibrary", "build_demonstrator",
    "build_links", "demo_from_dict", "demo_names", "demonstrator_geometry", "demonstrator_poses",
    "demonstrator_root", "hand_dims", "joint_limits", "joint_names", "load_demo", "pose_library",
]
