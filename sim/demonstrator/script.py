"""Demonstration scripts as data: ``sim/demos/<name>.toml`` (:class:`DemoScript` of :class:`Keyframe`) and
the named arm and hand poses of ``sim/demos/poses.toml`` (:func:`pose_library`); loading and validation,
against the joints' limits and, with a scene, against the scene's objects and targets. No SAPIEN."""

from __future__ import annotations

import difflib
import math
import re
import tomllib
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any, Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

from sim.demonstrator.joints import ARM_JOINTS, HAND_JOINTS, JOINT_NAMES, SIDES, joint_limits
from sim.scene_config import SceneConfig, one_line_error

if TYPE_CHECKING:
    from sim.world import World

DEMOS_DIR = Path(__file__).resolve().parents[1] / "demos"
POSES_FILE = DEMOS_DIR / "poses.toml"


class DemoScriptError(ValueError):
    """An invalid demonstration script; the message is one line."""



class _Model(BaseModel):
    model_config = ConfigDict(frozen=True, extra="forbid")


NonNeg = Annotated[float, Field(ge=0.0, allow_inf_nan=False)]
Vec3 = tuple[float, float, float]
_EVENT_RE = re.compile(r"^\s*(grasp|release)(?:\s+(\S+))?\s*$")


class Keyframe(_Model):
    """One keyframe. ``arm`` picks the side that ``pose``, ``hand``, reaches and events apply to.

    * ``pose``: a named arm pose (``poses.toml`` [arm.*] or the script's ``arm_poses``).
    * ``hand``: a named hand pose ([hand.*]: open, relaxed, power, precision, point, fist).
    * ``joints``: explicit targets by full joint name (``r_elbow``, ``head_pan``, ``waist_pitch``...).
    * ``reach``: an object or target name, or a table-frame ``[x, y]`` point on the table top; the palm goes
      there palm ``palm`` (default down). For an object the palm surface touches its near side; with an
      object in the hand, the held object's centre goes to the target (on the table: resting on it).
    * ``reach_point`` (world) / ``reach_local`` (demonstrator frame): a point for the palm surface (or the
      held object's centre).
    * ``point``: an object/target name or table ``[x, y]``: the arm aims at it, hand pose unchanged (use
      ``hand = "point"``).
    * ``offset``: world-frame vector added to any reach target (e.g. hover above).
    * ``palm_local``: the palm normal (out of the palm) as a direction in the demonstrator frame (x forward,
      y left, z up); it replaces ``palm``. ``fingers_local``: the direction the fingers point (the palm's x
      axis), demonstrator frame, made perpendicular to the palm normal: with a palm normal it fixes the
      hand's whole orientation (the rotation about the normal is otherwise left to the IK).
    * ``grip``: which point of the empty hand goes to the target: ``palm`` (the palm surface touches the
      object's near side: power grasp) or ``pinch`` (the point between thumb and index tips of the
      ``precision`` hand pose goes to the object's centre). ``auto``: pinch for a small sphere (it allows
      only a precision grip), palm otherwise.
    * ``event``: ``"grasp NAME"``, ``"release"`` or ``"release NAME"``, fired when the keyframe time is
      reached.
    """

    t: NonNeg
    arm: Literal["right", "left", "both"] = "right"
    pose: str | None = None
    hand: str | None = None
    joints: dict[str, float] = {}
    reach: str | tuple[float, float] | None = None
    reach_point: Vec3 | None = None
    reach_local: Vec3 | None = None
    point: str | tuple[float, float] | None = None
    offset: Vec3 = (0.0, 0.0, 0.0)
    palm: Literal["down", "forward", "up", "any"] = "down"
    palm_local: Vec3 | None = None
    fingers_local: Vec3 | None = None
    grip: Literal["auto", "palm", "pinch"] = "auto"
    event: str | None = None

    @model_validator(mode="after")
    def _check(self) -> Keyframe:
        kinds = [k for k in ("reach", "reach_point", "reach_local", "point") if getattr(self, k) is not None]
        if len(kinds) > 1:
            raise ValueError(f"at most one of reach, reach_point, reach_local, point (got {kinds})")
        for name in ("palm_local", "fingers_local"):
            v = getattr(self, name)
            if v is not None and not (all(math.isfinite(c) for c in v) and math.hypot(*v) > 1e-6):
                raise ValueError(f"{name} must be a finite non-zero direction (got {list(v)})")
        if self.fingers_local is not None and self.palm == "any" and self.palm_local is None:
            raise ValueError("fingers_local needs a palm normal (palm 'down', 'up', 'forward' or palm_local)")
        if self.palm_local is not None and self.fingers_local is not None:
            n = np.asarray(self.palm_local, dtype=float)
            f = np.asarray(self.fingers_local, dtype=float)
            if np.linalg.norm(np.cross(n, f)) < 1e-3 * np.linalg.norm(n) * np.linalg.norm(f):
                raise ValueError("fingers_local must not be parallel to palm_local")
        if (kinds or self.event) and self.arm == "both":
            raise ValueError("a reach, point or event needs arm = 'right' or 'left'")
        if self.event is not None:
            m = _EVENT_RE.match(self.event)
            if not m or (m.group(1) == "grasp" and not m.group(2)):
                raise ValueError(
                    f"event must be 'grasp NAME', 'release' or 'release NAME' (got {self.event!r})"
                )
        return self

    @property
    def side(self) -> str:
        return self.arm[0]

    @property
    def sides(self) -> tuple[str, ...]:
        return SIDES if self.arm == "both" else (self.arm[0],)

    @property
    def event_kind(self) -> tuple[str, str | None] | None:
        if self.event is None:
            return None
        m = _EVENT_RE.match(self.event)
        assert m
        return m.group(1), m.group(2)

    def names_used(self) -> list[str]:
        """Object/target names this keyframe refers to."""
        out = [v for v in (self.reach, self.point) if isinstance(v, str)]
        ev = self.event_kind
        if ev and ev[1]:
            out.append(ev[1])
        return out


class DemoScript(_Model):
    """A demonstration: keyframes in time order, played from the time it is started. ``arm`` is the
    default of the keyframes' ``arm``. ``arm_poses``/``hand_poses`` add named poses to the library's."""

    name: str = "demo"
    description: str = ""
    intent: Literal["full_arm", "free_elbow"] | None = None
    """The metric a gesture's imitation is judged by (issue 12 section 5, choosing what to imitate).
    ``full_arm``: the arm's posture is the gesture, the elbow lifted away from its hanging rest (the 3D
    view-point transformation and the full-arm sensory-motor map, im_3D). ``free_elbow``: the hand's path is
    the gesture, the elbow stays low near its rest (the 2D view-point transformation and the free-elbow
    sensory-motor map, im_2D). None: a script that is not a gesture (``grasp_carry_release``)."""
    arm: Literal["right", "left", "both"] = "right"
    interpolation: Literal["minimum_jerk", "cubic"] = "minimum_jerk"
    loop: bool = False
    duration: NonNeg | None = None
    grasp_tolerance: Annotated[float, Field(gt=0.0)] = 0.03
    arm_poses: dict[str, dict[str, float]] = {}
    hand_poses: dict[str, dict[str, float]] = {}
    keyframes: list[Keyframe] = Field(min_length=1)

    @model_validator(mode="before")
    @classmethod
    def _default_arm(cls, data: Any) -> Any:
        if isinstance(data, dict) and "arm" in data and isinstance(data.get("keyframes"), list):
            arm = data["arm"]
            kfs = [dict(k, arm=k.get("arm", arm)) if isinstance(k, dict) else k for k in data["keyframes"]]
            data = {**data, "keyframes": kfs}
        return data

    @model_validator(mode="after")
    def _check(self) -> DemoScript:
        lib = pose_library()
        for kind, table, allowed in (
            ("arm pose", self.arm_poses, ARM_JOINTS),
            ("hand pose", self.hand_poses, HAND_JOINTS),
        ):
            for pname, values in table.items():
                for jn, v in values.items():
                    _check_joint_value(jn, v, allowed, f"{kind} '{pname}'")
        arm_names = set(lib.arm) | set(self.arm_poses)
        hand_names = set(lib.hand) | set(self.hand_poses)
        times = [k.t for k in self.keyframes]
        for i, k in enumerate(self.keyframes):
            where = f"keyframe {i} (t={k.t:g})"
            if i and times[i] <= times[i - 1]:
                raise ValueError(f"{where}: times must increase strictly")
            if k.pose is not None and k.pose not in arm_names:
                raise ValueError(f"{where}: unknown arm pose '{k.pose}'{_suggest(k.pose, arm_names)}")
            if k.hand is not None and k.hand not in hand_names:
                raise ValueError(f"{where}: unknown hand pose '{k.hand}'{_suggest(k.hand, hand_names)}")
            for jn, v in k.joints.items():
                _check_joint_value(jn, v, JOINT_NAMES, where)
        if self.duration is not None and self.duration < times[-1]:
            raise ValueError(f"duration {self.duration} is before the last keyframe (t={times[-1]})")
        has_events = any(k.event for k in self.keyframes)
        if has_events and self.loop:
            raise ValueError("a looping script cannot have grasp/release events")
        if has_events and self.interpolation != "minimum_jerk":
            raise ValueError("scripts with grasp/release events must use interpolation = 'minimum_jerk'")
        return self

    @property
    def length(self) -> float:
        return self.duration if self.duration is not None else self.keyframes[-1].t

    def names_used(self) -> set[str]:
        return {n for k in self.keyframes for n in k.names_used()}

    def arm_pose(self, name: str) -> dict[str, float]:
        return self.arm_poses.get(name) or pose_library().arm[name]

    def hand_pose(self, name: str) -> dict[str, float]:
        return self.hand_poses.get(name) or pose_library().hand[name]

    def check_scene(self, scene: SceneConfig | World) -> None:
        """Raise :class:`DemoScriptError` if the script names objects or targets the scene lacks."""
        cfg = scene if isinstance(scene, SceneConfig) else scene.config
        objects, targets = set(cfg.object_names), set(cfg.target_names)
        for i, k in enumerate(self.keyframes):
            for n in k.names_used():
                ev = k.event_kind
                if ev and ev[1] == n and ev[0] == "grasp":
                    ok, known = n in objects, objects
                else:
                    ok, known = n in objects or n in targets, objects | targets
                if not ok:
                    raise DemoScriptError(
                        f"demo '{self.name}': keyframe {i} (t={k.t:g}): no object '{n}' in scene "
                        f"'{cfg.name}'{_suggest(n, known)} (has: {', '.join(sorted(known)) or 'none'})"
                    )


def _suggest(name: str, known: Any) -> str:
    close = difflib.get_close_matches(name, list(known), n=1)
    return f" (did you mean '{close[0]}'?)" if close else ""


def _check_joint_value(name: str, value: float, allowed: Any, where: str) -> None:
    if name not in allowed:
        raise ValueError(f"{where}: unknown joint '{name}'{_suggest(name, allowed)}")
    lo, hi = joint_limits(name)
    if not math.isfinite(value) or not lo - 1e-9 <= value <= hi + 1e-9:
        raise ValueError(f"{where}: joint '{name}' = {value} outside its limits [{lo}, {hi}]")


@dataclass(frozen=True)
class PoseLibrary:
    arm: dict[str, dict[str, float]]
    hand: dict[str, dict[str, float]]


@lru_cache(maxsize=1)
def pose_library() -> PoseLibrary:
    """Named arm and hand poses from ``sim/demos/poses.toml`` (side-agnostic joint names)."""
    data = tomllib.loads(POSES_FILE.read_text())
    extra = set(data) - {"arm", "hand"}
    if extra:
        raise DemoScriptError(f"{POSES_FILE.name}: unknown sections {sorted(extra)}")
    arm = {k: dict(v) for k, v in data.get("arm", {}).items()}
    hand = {k: dict(v) for k, v in data.get("hand", {}).items()}
    try:
        for pname, values in arm.items():
            for jn, v in values.items():
                _check_joint_value(jn, v, ARM_JOINTS, f"arm pose '{pname}'")
        for pname, values in hand.items():
            for jn, v in values.items():
                _check_joint_value(jn, v, HAND_JOINTS, f"hand pose '{pname}'")
    except ValueError as e:
        raise DemoScriptError(f"{POSES_FILE.name}: {e}") from None
    for need in ("rest", "reach_seed"):
        if need not in arm:
            raise DemoScriptError(f"{POSES_FILE.name}: missing arm pose '{need}'")
    return PoseLibrary(arm, hand)


def demo_names() -> list[str]:
    """The shipped demonstration scripts (``sim/demos/*.toml`` except the pose library)."""
    return sorted(p.stem for p in DEMOS_DIR.glob("*.toml") if p != POSES_FILE)


def demo_from_dict(data: dict[str, Any], source: str = "<dict>") -> DemoScript:
    try:
        return DemoScript.model_validate(data)
    except ValidationError as e:
        raise DemoScriptError(f"demo {source}: {one_line_error(e)}") from None


def load_demo(name_or_path: str | Path, scene: SceneConfig | World | None = None) -> DemoScript:
    """Load a script: a bare name picks ``sim/demos/<name>.toml``. With ``scene``, also check that the
    objects and targets it names exist. Errors raise :class:`DemoScriptError` (one line)."""
    s = str(name_or_path)
    path = (
        Path(s)
        if (s.endswith(".toml") or "/" in s or isinstance(name_or_path, Path))
        else DEMOS_DIR / f"{s}.toml"
    )
    if not path.is_file():
        raise DemoScriptError(f"demo '{s}': no such file {path} (shipped demos: {', '.join(demo_names())})")
    try:
        data = tomllib.loads(path.read_text())
    except tomllib.TOMLDecodeError as e:
        raise DemoScriptError(f"demo {path.name}: TOML error: {e}".replace("\n", " ")) from None
    data.setdefault("name", path.stem)
    script = demo_from_dict(data, source=path.name)
    if scene is not None:
        script.check_scene(scene)
    return script

