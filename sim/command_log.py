"""The log of motor commands a :class:`sim.body_sim.BodySim` was given, tick by tick, for exact restores.

PhysX keeps state that no API reads back (contact manifolds and friction anchors, the articulation's link
velocities derived from the joint ones): a scene whose positions, velocities and drive targets are set to
the values read from another one does not continue bit for bit like it (measured: it differs after one
control tick, joint velocities by 2e-7 rad/s without contacts, positions by 2e-4 rad with them). A
replay of the same calls from tick 0 is exact, so a BodySim snapshot carries its commands and a restore
re-simulates them.

One row per motor command, in the order they were applied: the tick it was applied before (``BodySim.tick``
at the time of the call, so it acts in the physics steps of that tick), the mode (0 position, 1 velocity)
and one value per motor (``motor_names`` order), NaN for the motors the command did not name. Applying the
named motors of a row in motor order is the same as applying the original call: motors are independent
and a repeated name within one call keeps its last value, as the original does.
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence

import numpy as np

MODES: tuple[str, ...] = ("position", "velocity", "place", "demo", "gesture", "task")
"""Mode codes: the index into this tuple. ``place`` is not a motor command: the world's objects put back on the
table at the placement of a seed (:meth:`sim.body_sim.BodySim.place_objects`), the seed in the first value.
``demo`` neither: a grasp demonstration started (:meth:`sim.body_sim.BodySim.demonstrate`), its spec in the first
five values (:func:`sim.demonstrator.grasp_demos.encode_spec`). ``gesture`` neither: the demonstrator sent to
gesture or out of view (:meth:`sim.body_sim.BodySim.gesture`), in the first three values: the script's code
(:func:`sim.body_sim.script_code`, the CRC-32 of its name; -1: away), the azimuth [deg] and the distance [m]
(NaN: the scene's, so the third value is absent from :meth:`CommandLog.by_tick`'s row). ``task`` neither: a
block-moving task demonstrated (:meth:`sim.body_sim.BodySim.demonstrate_task`), in the first four values: the seed,
the azimuth [deg], the distance [m] and the number of moves (NaN, so absent from the row: the scene's distance,
moves drawn by the seed)."""


class CommandLog:
    """Commands by tick; ``n_motors`` values per row. Rows live in growing numpy buffers (capacity doubles), so
    :meth:`arrays` is a view, not a copy: the body snapshots its log every tick."""

    def __init__(self, n_motors: int) -> None:
        self.n_motors = n_motors
        self._n = 0
        self._ticks = np.zeros(64, dtype=np.int64)
        self._modes = np.zeros(64, dtype=np.int8)
        self._values = np.full((64, n_motors), np.nan)

    def __len__(self) -> int:
        return self._n

    def _grow(self) -> None:
        cap = 2 * len(self._ticks)
        self._ticks = np.concatenate([self._ticks, np.zeros(cap - len(self._ticks), dtype=np.int64)])
        self._modes = np.concatenate([self._modes, np.zeros(cap - len(self._modes), dtype=np.int8)])
        self._values = np.concatenate([self._values, np.full((cap - len(self._values), self.n_motors), np.nan)])

    def append(self, tick: int, mode: str, index: Sequence[int], values: np.ndarray) -> None:
        """One command: motor indices and their (float64) values, as given (unclamped)."""
        if self._n == len(self._ticks):
            self._grow()
        i = self._n
        self._values[i] = np.nan
        self._values[i, np.asarray(index, dtype=np.int64)] = values
        self._ticks[i] = int(tick)
        self._modes[i] = MODES.index(mode)
        self._n += 1

    def arrays(self) -> dict[str, np.ndarray]:
        """``cmd_tick`` (R,) int64, ``cmd_mode`` (R,) int8, ``cmd_values`` (R, n_motors) float64: read-only views
        (rows never change once appended; a grown buffer leaves the old views valid)."""
        out = {"cmd_tick": self._ticks[: self._n], "cmd_mode": self._modes[: self._n],
               "cmd_values": self._values[: self._n]}
        for a in out.values():
            a.flags.writeable = False
        return out

    @classmethod
    def from_arrays(cls, cmd_tick: np.ndarray, cmd_mode: np.ndarray, cmd_values: np.ndarray) -> CommandLog:
        values = np.asarray(cmd_values, dtype=np.float64)
        ticks = np.asarray(cmd_tick, dtype=np.int64)
        modes = np.asarray(cmd_mode, dtype=np.int64)
        if values.ndim != 2 or ticks.shape != (values.shape[0],) or modes.shape != ticks.shape:
            raise ValueError(f"command log arrays disagree: ticks {ticks.shape}, modes {modes.shape}, "
                             f"values {values.shape}")
        if np.any(np.diff(ticks) < 0) or np.any((modes < 0) | (modes >= len(MODES))):
            raise ValueError(f"command log: ticks must not decrease and modes must be in 0..{len(MODES) - 1}")
        log = cls(values.shape[1])
        n = len(ticks)
        cap = max(64, 1 << max(0, n - 1).bit_length())
        log._ticks = np.zeros(cap, dtype=np.int64)
        log._modes = np.zeros(cap, dtype=np.int8)
        log._values = np.full((cap, values.shape[1]), np.nan)
        log._ticks[:n], log._modes[:n], log._values[:n] = ticks, modes.astype(np.int8), values
        log._n = n
        return log

    def by_tick(self) -> Iterator[tuple[int, str, np.ndarray, np.ndarray]]:
        """(tick, mode, motor indices, values) per command, in order."""
        for i in range(self._n):
            row = self._values[i]
            idx = np.flatnonzero(~np.isnan(row))
            yield int(self._ticks[i]), MODES[int(self._modes[i])], idx, row[idx]
