"""Grasp and release: a ``grasp NAME`` event attaches an object to the palm (kinematic, following the palm
with the relative pose it had at the grasp), ``release`` makes it dynamic again at rest. Mixed into
:class:`sim.demonstrator.puppet.Demonstrator`."""

from __future__ import annotations

import logging
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from sim.demonstrator.script import DemoScript, Keyframe
from skills.rotations import matrix_to_quat, pose

if TYPE_CHECKING:
    from sim.demonstrator.kinematics import Kinematics
    from sim.world import World

log = logging.getLogger("sim.demonstrator")


@dataclass
class DemoEvent:
    t: float
    kind: str  # "grasp" | "release"
    side: str
    obj: str | None
    ok: bool
    detail: str = ""


@dataclass
class Held:
    name: str
    rel: np.ndarray  # object pose in the palm frame (4x4)




class GraspMixin:
    """Held objects (``held``: side -> :class:`Held`) and the grasp/release events (``events``)."""

    world: World | None
    kin: Kinematics
    root: np.ndarray
    held: dict[str, Held]
    events: list[DemoEvent]
    t: float
    _pinch: dict[str, Any]

    def _fire(self, script: DemoScript, kf: Keyframe, qk: np.ndarray) -> None:
        kind, obj = kf.event_kind  # type: ignore[misc]
        side = kf.side
        palm = self.kin.palm(self.root, qk, side)
        assert self.world is not None
        if kind == "grasp":
            assert obj is not None
            for other, h in list(self.held.items()):
                if h.name == obj:
                    del self.held[other]
            d = min(
                self.world.distance_to_surface(obj, palm[:3, :3] @ g + palm[:3, 3])
                for g in (self.kin.hand.grasp_point, self._pinch[side])
            )
            if d > script.grasp_tolerance:
                msg = f"hand {d * 100:.1f} cm from '{obj}' (tolerance {script.grasp_tolerance * 100:.1f} cm)"
                log.warning("demonstrator grasp at t=%.2f failed: %s", self.t, msg)
                self.events.append(DemoEvent(self.t, kind, side, obj, False, msg))
                return
            if side in self.held:
                self._release(side, palm)
            op = self.world.object_pose(obj)
            self.world.hold(obj)
            self.held[side] = Held(obj, np.linalg.inv(palm) @ pose(op.position, op.quaternion))
            self.events.append(DemoEvent(self.t, kind, side, obj, True))
        else:
            h = self.held.get(side)
            if h is None or (obj is not None and h.name != obj):
                self.events.append(DemoEvent(self.t, kind, side, obj, False, "nothing held"))
                return
            self._release(side, palm)
            self.events.append(DemoEvent(self.t, kind, side, h.name, True))

    def _release(self, side: str, palm: np.ndarray) -> None:
        h = self.held.pop(side)
        T = palm @ h.rel
        assert self.world is not None
        self.world.release(h.name, T[:3, 3], matrix_to_quat(T[:3, :3]))

