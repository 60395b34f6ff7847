"""The recorder's held rows: plain numbers per entity, turned into Rerun columns once per write.

A message costs the recorder a few list appends: scalar series keep their floats (one row of ``N`` values for
the ``N`` series of a message, :class:`SeriesBlock`), body poses their positions and quaternions
(:class:`PoseBlock`), text events their strings (:class:`TextBlock`), and each its two time stamps. Only
:meth:`RowBatcher.flush`, every flush period, builds the archetype columns (:meth:`rerun.Scalars.columns`,
:meth:`rerun.Transform3D.columns`, :meth:`rerun.TextLog.columns`) and the :class:`rerun.TimeColumn` s, and
sends each entity's rows as one chunk with :func:`rerun.send_columns`. What is rarer and heavier (images,
pinholes, tensors, model plots) is held as archetypes, converted to arrow per row (:meth:`RowBatcher.add`).

Every row is on the ``sim_time`` (duration, s) and ``wall_time`` (timestamp, s since the epoch) timelines:
what ``rr.log`` of the same archetype at those times writes, in far fewer chunks and Python calls.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
import pyarrow as pa
import rerun as rr

MAX_CHUNK_ROWS = 4096
MAX_CHUNK_BYTES = 8 * 1024 * 1024
"""An entity's held rows are written early when they reach this many rows or bytes (images)."""

_XYZW = [4, 5, 6, 3]
"""Columns of an ``(x, y, z, qw, qx, qy, qz)`` pose that make Rerun's ``(qx, qy, qz, qw)`` quaternion."""


class _Timed:
    """Held rows' time stamps: ``sim_time`` [s] and ``wall_time`` [s since the epoch], one each per row."""

    __slots__ = ("sim_time", "wall_time")

    def __init__(self) -> None:
        self.sim_time: list[float] = []
        self.wall_time: list[float] = []

    def __len__(self) -> int:
        return len(self.sim_time)

    def stamp(self, sim_time: float, wall_time: float) -> None:
        self.sim_time.append(sim_time)
        self.wall_time.append(wall_time)

    def indexes(self, rows: np.ndarray | None = None) -> list[rr.TimeColumn]:
        """The two time columns (of the rows selected by the boolean mask ``rows``, if given)."""
        sim, wall = np.asarray(self.sim_time, dtype=np.float64), np.asarray(self.wall_time, dtype=np.float64)
        if rows is not None:
            sim, wall = sim[rows], wall[rows]
        return [rr.TimeColumn("sim_time", duration=sim), rr.TimeColumn("wall_time", timestamp=wall)]


class SeriesBlock(_Timed):
    """Rows of ``N`` scalar series that come together (one message's): ``T x N`` floats, one chunk per series."""

    __slots__ = ("paths", "values")

    def __init__(self, paths: Sequence[str]) -> None:
        super().__init__()
        self.paths = list(paths)
        self.values: list[Any] = []  # T rows of N floats (lists or 1-D arrays)

    def add(self, values: Any, sim_time: float, wall_time: float) -> None:
        self.values.append(values)
        self.stamp(sim_time, wall_time)

    def send(self, stream: rr.RecordingStream) -> int:
        values = np.asarray(self.values, dtype=np.float64).reshape(len(self), len(self.paths))
        indexes = self.indexes()
        for j, path in enumerate(self.paths):
            rr.send_columns(path, indexes, rr.Scalars.columns(scalars=values[:, j]), recording=stream)
        return len(self.paths)


class PoseBlock(_Timed):
    """Rows of the poses of ``N`` bodies (``T x N x 7``: x, y, z [m], qw, qx, qy, qz, world frame) and which of
    them to log (``T x N`` booleans: the bodies that moved); one :class:`rerun.Transform3D` chunk per body."""

    __slots__ = ("paths", "poses", "masks")

    def __init__(self, paths: Sequence[str]) -> None:
        super().__init__()
        self.paths = list(paths)
        self.poses: list[np.ndarray] = []
        self.masks: list[np.ndarray] = []

    def add(self, poses: np.ndarray, mask: np.ndarray, sim_time: float, wall_time: float) -> None:
        self.poses.append(poses)
        self.masks.append(mask)
        self.stamp(sim_time, wall_time)

    def send(self, stream: rr.RecordingStream) -> int:
        poses, masks = np.stack(self.poses), np.stack(self.masks)
        chunks = 0
        for i, path in enumerate(self.paths):
            rows = masks[:, i]
            if not rows.any():
                continue
            pose = poses[rows, i]
            rr.send_columns(path, self.indexes(rows), rr.Transform3D.columns(
                translation=pose[:, :3], quaternion=pose[:, _XYZW]), recording=stream)
            chunks += 1
        return chunks


class TextBlock(_Timed):
    """Rows of :class:`rerun.TextLog` at one entity: a text and a level (``"INFO"``, ``"WARN"``, ...) each."""

    __slots__ = ("path", "texts", "levels")

    def __init__(self, path: str) -> None:
        super().__init__()
        self.path = path
        self.texts: list[str] = []
        self.levels: list[str] = []

    def add(self, text: str, level: str, sim_time: float, wall_time: float) -> None:
        self.texts.append(text)
        self.levels.append(str(level))
        self.stamp(sim_time, wall_time)

    def send(self, stream: rr.RecordingStream) -> int:
        rr.send_columns(self.path, self.indexes(), rr.TextLog.columns(text=self.texts, level=self.levels),
                        recording=stream)
        return 1


class _Concatenated:
    """One component of many rows: its per-row arrow arrays, joined when sent (a ``ComponentBatchLike``)."""

    def __init__(self, arrays: list[pa.Array]) -> None:
        self.arrays = arrays

    def as_arrow_array(self) -> pa.Array:
        return pa.concat_arrays(self.arrays)


class ArchetypeRows(_Timed):
    """Rows of one entity with one set of components, held as arrow arrays (one future chunk)."""

    __slots__ = ("path", "descriptors", "arrays", "nbytes")

    def __init__(self, path: str, descriptors: tuple[Any, ...]) -> None:
        super().__init__()
        self.path, self.descriptors = path, descriptors
        self.arrays: list[list[pa.Array]] = [[] for _ in descriptors]
        self.nbytes = 0

    def add(self, arrays: list[pa.Array], sim_time: float, wall_time: float) -> None:
        for column, array in zip(self.arrays, arrays, strict=True):
            column.append(array)
            self.nbytes += array.nbytes
        self.stamp(sim_time, wall_time)

    def send(self, stream: rr.RecordingStream) -> int:
        columns = [rr.ComponentColumn(d, _Concatenated(arrays), lengths=[len(a) for a in arrays])
                   for d, arrays in zip(self.descriptors, self.arrays, strict=True)]
        rr.send_columns(self.path, self.indexes(), columns, recording=stream)
        return 1


Block = SeriesBlock | PoseBlock | TextBlock | ArchetypeRows


class RowBatcher:
    """Rows held per entity until :meth:`flush` writes each entity's as one chunk (:func:`rerun.send_columns`).

    :meth:`series`, :meth:`poses` and :meth:`text` take plain numbers and strings (the cheap, frequent rows);
    :meth:`add` takes any archetype. Each returns True when its entity's rows reached ``max_rows`` or
    ``max_bytes``: time to flush. ``rows`` counts the held entity rows, ``chunks_sent`` the chunks written.
    """

    def __init__(self, max_rows: int = MAX_CHUNK_ROWS, max_bytes: int = MAX_CHUNK_BYTES) -> None:
        self.max_rows, self.max_bytes = max_rows, max_bytes
        self._held: dict[Any, Block] = {}
        self.rows = 0
        self.chunks_sent = 0

    def series(self, key: Any, paths: Callable[[], Sequence[str]], values: Any, sim_time: float,
               wall_time: float) -> bool:
        """One row of the series ``paths()`` (called when ``key`` is new: the key names the path list)."""
        block = self._held.get(key)
        if block is None:
            block = self._held[key] = SeriesBlock(paths())
        assert isinstance(block, SeriesBlock)
        block.add(values, sim_time, wall_time)
        self.rows += len(block.paths)
        return len(block) >= self.max_rows

    def poses(self, key: Any, paths: Callable[[], Sequence[str]], poses: np.ndarray, mask: np.ndarray,
              sim_time: float, wall_time: float) -> bool:
        """One row of the poses (``N x 7``) of the bodies at ``paths()``, logged where ``mask`` is True."""
        block = self._held.get(key)
        if block is None:
            block = self._held[key] = PoseBlock(paths())
        assert isinstance(block, PoseBlock)
        block.add(poses, mask, sim_time, wall_time)
        self.rows += int(np.count_nonzero(mask))
        return len(block) >= self.max_rows

    def text(self, path: str, text: str, level: str, sim_time: float, wall_time: float) -> bool:
        """One :class:`rerun.TextLog` row at ``path``."""
        key = ("text", path)
        block = self._held.get(key)
        if block is None:
            block = self._held[key] = TextBlock(path)
        assert isinstance(block, TextBlock)
        block.add(text, level, sim_time, wall_time)
        self.rows += 1
        return len(block) >= self.max_rows

    def add(self, path: str, archetype: Any, sim_time: float, wall_time: float) -> bool:
        """One row of any archetype at ``path`` (its components as arrow arrays now)."""
        batches = archetype.as_component_batches()
        if not batches:
            return False
        arrays = [b.as_arrow_array() for b in batches]
        descriptors = tuple(b.component_descriptor() for b in batches)
        key = (path, descriptors, tuple(a.type for a in arrays))
        block = self._held.get(key)
        if block is None:
            block = self._held[key] = ArchetypeRows(path, descriptors)
        assert isinstance(block, ArchetypeRows)
        block.add(arrays, sim_time, wall_time)
        self.rows += 1
        return len(block) >= self.max_rows or block.nbytes >= self.max_bytes

    def flush(self, stream: rr.RecordingStream) -> int:
        """Send every held row (one chunk per entity and set of components); returns the rows sent."""
        held, self._held = self._held, {}
        sent, self.rows = self.rows, 0
        for block in held.values():
            self.chunks_sent += block.send(stream)
        return sent
