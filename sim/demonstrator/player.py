"""The trajectory player: a script's keyframes played from a start time, minimum-jerk or C1 cubic between
them, optionally looping; keyframes are resolved (reaches solved) when the player enters the segment that
leads to them. Mixed into :class:`sim.demonstrator.puppet.Demonstrator`."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from sim.demonstrator.joints import JOINT_NAMES, joint_limits
from sim.demonstrator.script import DemoScript, DemoScriptError, load_demo

if TYPE_CHECKING:
    from sim.world import World


@dataclass
class Playback:
    script: DemoScript
    start: float
    loop: bool
    q_start: np.ndarray
    resolved: dict[int, np.ndarray] = field(default_factory=dict)
    next_kf: int = 0
    cycle: int = 0



class PlayerMixin:
    """``playback`` (or None), ``t`` [s]; needs ``_resolve``, ``_fire`` and ``_write`` of the puppet."""

    world: World | None
    q: np.ndarray
    t: float
    playback: Playback | None

    def play(
        self, script: DemoScript | str | Path, start_time: float | None = None, loop: bool | None = None
    ) -> DemoScript:
        """Start a script at ``start_time`` (default: the last stepped time). Before its first keyframe the
        puppet moves from its current posture. Objects the script names must exist in the world."""
        s = script if isinstance(script, DemoScript) else load_demo(script)
        if any(n for n in s.names_used()):
            if self.world is None:
                raise DemoScriptError(f"demo '{s.name}' names objects but the demonstrator has no world")
            s.check_scene(self.world)
        self.playback = Playback(
            s,
            self.t if start_time is None else float(start_time),
            s.loop if loop is None else loop,
            self.q.copy(),
        )
        return s

    def stop(self) -> None:
        """Stop the script; the puppet holds its posture (and whatever it holds)."""
        self.playback = None


    @property
    def finished(self) -> bool:
        pb = self.playback
        return pb is None or (not pb.loop and self.t - pb.start >= pb.script.length)

    def step(self, t: float) -> None:
        """Advance to simulation time ``t``: fire the events passed, interpolate, write joints, move held
        objects."""
        self.t = float(t)
        pb = self.playback
        if pb is not None and self.t >= pb.start:
            tau = self.t - pb.start
            n = len(pb.script.keyframes)
            period = pb.script.length
            if pb.loop and period > 0:
                cycle = int(tau // period)
                if cycle != pb.cycle:
                    pb.q_start = self._q_kf(pb, n - 1).copy()
                    pb.resolved.clear()
                    pb.next_kf, pb.cycle = 0, cycle
                tau -= cycle * period
            while pb.next_kf < n and pb.script.keyframes[pb.next_kf].t <= tau:
                k = pb.next_kf
                qk = self._q_kf(pb, k)
                if pb.script.keyframes[k].event:
                    self._fire(pb.script, pb.script.keyframes[k], qk)
                pb.next_kf += 1
            self.q = self._interpolate(pb, tau)
        self._write()

    def _q_kf(self, pb: Playback, k: int) -> np.ndarray:
        if k < 0:
            return pb.q_start
        if k not in pb.resolved:
            prev = self._q_kf(pb, k - 1)
            pb.resolved[k] = self._resolve(pb.script, pb.script.keyframes[k], prev)
        return pb.resolved[k]

    def _interpolate(self, pb: Playback, tau: float) -> np.ndarray:
        kfs = pb.script.keyframes
        times = [kf.t for kf in kfs]
        n = len(kfs)
        if tau >= times[-1]:
            return self._q_kf(pb, n - 1).copy()
        if tau < times[0]:
            k0, t0, t1 = -1, 0.0, times[0]
        else:
            k0 = max(i for i in range(n) if times[i] <= tau)
            t0, t1 = times[k0], times[k0 + 1]
        qa, qb = self._q_kf(pb, k0), self._q_kf(pb, k0 + 1)
        u = (tau - t0) / (t1 - t0) if t1 > t0 else 1.0
        if pb.script.interpolation == "minimum_jerk" or k0 < 0:
            s = u * u * u * (10.0 - 15.0 * u + 6.0 * u * u)
            return qa + (qb - qa) * s
        # cubic Hermite with Catmull-Rom tangents (zero at the ends unless the loop closes on itself)
        closed = pb.loop and np.allclose(self._q_kf(pb, 0), self._q_kf(pb, n - 1), atol=1e-6)

        def tangent(i: int) -> np.ndarray:
            if 0 < i < n - 1:
                return (self._q_kf(pb, i + 1) - self._q_kf(pb, i - 1)) / (times[i + 1] - times[i - 1])
            if closed and n > 2:
                return (self._q_kf(pb, 1) - self._q_kf(pb, n - 2)) / (
                    (times[1] - times[0]) + (times[-1] - times[-2])
                )
            return np.zeros_like(qa)

        h = t1 - t0
        m0, m1 = tangent(k0) * h, tangent(k0 + 1) * h
        u2, u3 = u * u, u * u * u
        q = (2 * u3 - 3 * u2 + 1) * qa + (u3 - 2 * u2 + u) * m0 + (-2 * u3 + 3 * u2) * qb + (u3 - u2) * m1
        lo = np.array([joint_limits(jn)[0] for jn in JOINT_NAMES])
        hi = np.array([joint_limits(jn)[1] for jn in JOINT_NAMES])
        return np.clip(q, lo, hi)

