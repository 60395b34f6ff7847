"""The recorder: every message on the bus goes into one Rerun recording per run.

Layout of the recording (rerun-sdk 0.41):

* **Entity paths mirror the key-expression tree**: key ``metrics/worker/handled`` is entity
  ``/metrics/worker/handled`` (each chunk escaped with :func:`rerun.escape_entity_path_part`).
* **Two timelines** on every row: ``sim_time`` (a duration, seconds, from ``msg.header.sim_time``) and
  ``wall_time`` (a timestamp, the recorder's wall clock when the message came). (Rows are written in batches
  with :func:`rerun.send_columns`, which adds no ``log_time``; ``batch = false`` logs each with ``rr.log``,
  which does.)
* **Scalars**: every field of :meth:`~schemas.base.Message.scalars` is an :class:`rerun.Scalars` time
  series at ``<key>/<field>``. A :class:`~schemas.metrics.Metric` is the exception: it is one number, so
  its ``value`` is logged at the key path itself (``/metrics/worker/handled``, nothing below it), with a
  static :class:`rerun.SeriesLines` naming the series ``"<name> [<unit>]"``.
* **Arrays**: an :class:`~schemas.base.NDArray` field of dtype uint8 and shape HxW, HxWx1, HxWx3 or HxWx4
  is an :class:`rerun.Image` at ``<key>/<field>``; any other array is an :class:`rerun.Tensor` there.
* **Text events** (:class:`rerun.TextLog` with a level) at the key path: stage transitions
  (``supervisor/stage``), lifecycle events (``supervisor/events``; crashed/timeout WARN, gave_up ERROR),
  rejected payloads (``rt/rejected/*``, WARN) and handler failures (``rt/failed/*``, ERROR). A message
  that yields nothing else is logged as a DEBUG text line summarising its fields, so nothing is silent.

* **Body domain** (:mod:`schemas.body`), one series per named entry rather than a vector tensor:
  :class:`~schemas.body.JointState` -> ``/body/joints/<joint>/q`` and ``.../dq``;
  :class:`~schemas.body.MotorState` -> ``/body/motors/<motor>/position``, ``.../target``, ``.../effort``
  (a WARN text at ``/body/motors`` when the set of clamped motors changes);
  :class:`~schemas.body.Touch` -> ``/body/touch/<sensor>`` (force, N);
  :class:`~schemas.body.EyeImage` -> :class:`rerun.Image` at ``/body/eyes/<eye>/rgb`` (optionally only
  every ``eye_every``-th frame, optionally JPEG-compressed) under a :class:`rerun.Pinhole` at
  ``/body/eyes/<eye>`` from ``fx, fy, cx, cy`` (logged when the intrinsics change; ``eye_pinhole``),
  and the same pinhole, without the image, as a frustum in the 3D scene under the eye's camera link
  (``/world/robot/eye_<eye>_cam/frustum``, camera axes x forward, y left, z up) once that link's
  geometry is known;
  :class:`~schemas.body.CommandRejected` is a WARN text.
* **3D scene from ground truth** (:mod:`schemas.truth`): a :class:`~schemas.truth.SceneGeometry` logs,
  static, each body's primitives under ``/world/<group>/<body>/<kind>_<i>`` (a static
  :class:`rerun.Transform3D` for the shape's pose in the body frame, then :class:`rerun.Boxes3D`,
  :class:`rerun.Ellipsoids3D`, :class:`rerun.Capsules3D` or :class:`rerun.Cylinders3D`, solid, coloured),
  plus ``/world`` as :data:`rerun.ViewCoordinates.RIGHT_HAND_Z_UP`. Each :class:`~schemas.truth.Poses`
  logs a :class:`rerun.Transform3D` (world pose; quaternion reordered to Rerun's x, y, z, w) at
  ``/world/<group>/<body>`` on the timelines. A body missing from the geometry goes to
  ``/world/unknown/<body>``. A body that has not moved (:data:`POSE_TOLERANCE`) since its pose was last
  logged is not logged again. Capsules and cylinders are along the body's x axis with ``size = (radius,
  half_length)`` (SAPIEN's convention); Rerun draws them along z, so each carries a fixed z -> x
  rotation. A re-published geometry overwrites the static shapes (a shape that disappeared stays).

The conversion is pure (:func:`to_entries`, :func:`geometry_entries`, :func:`pose_entries`), testable
without a file: it defines the recording's content, and ``batch = false`` logs its archetypes row by row.
The batching :class:`Recorder` writes the same rows without building an archetype per value: it holds plain
numbers (see Chunks) and builds the columns once per write; ``tests/actors/test_recorder.py`` checks that
both record the same rows.

Files: ``{out_dir}/{run_id}.rrd``. If that file exists already (the recorder was restarted or swapped
within the run) the next free ``{run_id}.part<N>.rrd`` is used instead, never overwriting; all parts
share the recording id ``run_id`` so the viewer merges them when opened together
(:func:`supervisor.view.run_files`).

Chunks: every Rerun chunk costs about 1.6 kB of framing whatever it holds, so one chunk per entity per
0.2 s (the SDK batcher's tick, 2.9 rows of a stage-1 run's ~15 ticks/s) made a 566 MB file of 338k chunks.
The recorder holds the rows of each entity (:class:`~actors.recorder_columns.RowBatcher`: the floats of the
scalar series, the bodies' positions and quaternions, the text lines and their time stamps as plain numbers
and strings; images, pinholes and tensors as archetypes) and every ``flush_s`` (:data:`FLUSH_S`, 5 s of its
wall clock) builds the columns (``rr.Scalars.columns``, ``rr.Transform3D.columns``, ``rr.TextLog.columns``,
``rr.TimeColumn``), writes each entity's rows as one chunk (:func:`rerun.send_columns`) and starts the
SDK's flush to the file; a message after the period, or the host's :meth:`Recorder.on_tick` every
:data:`TICK_S` when none comes, triggers the write. ``scripts/bench_recording.py`` measures it against
``batch = false`` (one ``rr.log`` per row, flushed every 0.2 s: the recorder before batching): on 1000
synthetic stage-1 ticks, 89 % smaller, and 0.16 of its CPU time (1.1 ms a tick, a fifth of it JPEG encoding;
holding archetypes per row instead of plain numbers took 4.3 ms). Static data (the geometry, series styles)
goes through the SDK batcher as before.

Durability: a hard kill (SIGKILL) loses the rows held since the last write, at most the last ``flush_s``
(5 s, about 70 ticks of a stage-1 run; ``flush_s + TICK_S`` when messages stop coming), and whatever the
SDK had not written yet (a fraction of a second); everything before is in the file.
:meth:`Recorder.on_stop` (run by the host on SIGTERM/SIGINT too) writes the held rows, flushes and
disconnects, which writes the RRD footer. A file cut short by SIGKILL has its chunks but no footer: the
viewer opens it, ``rerun rrd verify --check-footers false`` accepts it, and ``rerun rrd merge cut.rrd -o
fixed.rrd`` rewrites it with a footer.

Blueprint: on start the recorder sends :func:`actors.blueprint.recording_blueprint` of its ``stages``
(a tab per stage: the 3D scene, both eyes, the stage's gate metrics, the learning curves, the events), so
the viewer (``baltazar view``) opens every recording on that layout.
"""

from __future__ import annotations

import io
import logging
import os
import socket
import threading
import time
from collections.abc import Callable, Mapping
from datetime import timedelta
from pathlib import Path
from typing import Any

import numpy as np
import rerun as rr
from pydantic import Field

from actors.blueprint import StageLayout, recording_blueprint
from actors.recorder_columns import RowBatcher
from runtime.actor import Actor, ActorConfig, Outputs
from runtime.registry import register
from schemas.base import Message, NDArray
from schemas.body import CommandRejected, EyeImage, JointState, MotorState, Touch
from schemas.learning import ModelMessage
from schemas.metrics import Metric
from schemas.recognition import GraspLikelihoodModel
from schemas.registry import key_matches
from schemas.runtime import HandlerFailed, Rejected
from schemas.supervisor import LifecycleEvent, StageTransition
from schemas.truth import Poses, SceneGeometry, Shape

log = logging.getLogger("baltazar.recorder")

Entry = tuple[str, Any]
"""One thing to log: ``(entity_path, rerun archetype)``."""

FLUSH_S = 5.0
"""How often [s, wall clock] the recorder writes the rows it holds: each entity's rows of that time become one
chunk. The most data a hard kill of the recorder can lose (see the module docstring)."""

TICK_S = 0.5
"""The host calls :meth:`Recorder.on_tick` this often [s]: it writes the rows held when no message comes."""

UNBATCHED_FLUSH_S = 0.2
"""The flush period of ``batch = false``: one row per ``rr.log``, the SDK batcher flushed this often (the
recorder before batching, kept to measure against: ``scripts/bench_recording.py``)."""

START_EVENT_PATH = "/supervisor/events"

_LIFECYCLE_LEVELS = {
    "crashed": rr.TextLogLevel.WARN,
    "timeout": rr.TextLogLevel.WARN,
    "gave_up": rr.TextLogLevel.ERROR,
}


# ------------------------------------------------------------------------------------- pure conversion


def entity_path(key: str, *fields: str) -> str:
    """The entity path of a key (plus optional field chunks): ``a/b`` -> ``/a/b``."""
    parts = [p for p in key.split("/") if p] + list(fields)
    return "/" + "/".join(rr.escape_entity_path_part(p) for p in parts)


def scalar_entries(key: str, msg: Message) -> list[Entry]:
    """Numeric fields as time series: ``<key>/<field>``; a Metric's value at ``<key>`` itself."""
    if isinstance(msg, Metric):
        return [(entity_path(key), rr.Scalars(msg.value))]
    return [(entity_path(key, name), rr.Scalars(value)) for name, value in msg.scalars().items()]


def scalars_and_arrays(msg: Message) -> tuple[dict[str, float], dict[str, NDArray]]:
    """One pass over the fields: :meth:`~schemas.base.Message.scalars` (bools and numbers but the header, as
    floats) and the :class:`~schemas.base.NDArray` fields (what :func:`array_entries` logs)."""
    scalars: dict[str, float] = {}
    arrays: dict[str, NDArray] = {}
    for name, value in msg.__dict__.items():  # the fields (extra="forbid": nothing else), as iter(msg) gives
        if isinstance(value, bool) or (isinstance(value, int | float) and name != "header"):
            scalars[name] = float(value)
        elif isinstance(value, NDArray):
            arrays[name] = value
        elif isinstance(value, dict) and value and all(
                isinstance(v, int | float) and not isinstance(v, bool) for v in value.values()):
            scalars.update({f"{name}/{k}": float(v) for k, v in value.items()})  # e.g. a posterior per grasp
    return scalars, arrays


def array_archetype(array: NDArray, jpeg_quality: int | None = None) -> Any:
    """uint8 HxW / HxWx{1,3,4} -> :class:`rerun.Image` (with ``jpeg_quality``, HxW and HxWx{1,3}: a JPEG
    :class:`rerun.EncodedImage`, :func:`jpeg_image`); anything else -> :class:`rerun.Tensor`."""
    a = array.to_numpy()
    if a.dtype == np.uint8 and (a.ndim == 2 or (a.ndim == 3 and a.shape[2] in (1, 3, 4))) and a.size:
        if jpeg_quality is not None and (a.ndim == 2 or a.shape[2] != 4):
            return jpeg_image(a, jpeg_quality)
        return rr.Image(a)
    if a.dtype == np.bool_:
        a = a.astype(np.uint8)  # Rerun tensors have no boolean type
    return rr.Tensor(a)


def jpeg_image(a: np.ndarray, quality: int) -> rr.EncodedImage:
    """A uint8 HxW, HxWx1 or HxWx3 (RGB) picture as a JPEG :class:`rerun.EncodedImage`: the bytes of
    ``rr.Image(a).compress(jpeg_quality=quality)`` (the same PIL encoder), without the round trip through
    ``rr.Image``."""
    from PIL import Image as PILImage

    out = io.BytesIO()
    PILImage.fromarray(a[:, :, 0] if a.ndim == 3 and a.shape[2] == 1 else a).save(out, format="JPEG",
                                                                                   quality=quality)
    return rr.EncodedImage(contents=out.getvalue(), media_type="image/jpeg")


def array_entries(key: str, msg: Message) -> list[Entry]:
    return [
        (entity_path(key, name), array_archetype(value))
        for name, value in msg
        if isinstance(value, NDArray)
    ]


def text_line(msg: Message) -> tuple[str, str] | None:
    """``(text, level)`` of a stage transition, lifecycle event, rejection or handler failure; else None."""
    if isinstance(msg, StageTransition):
        return f"stage {msg.previous or '(none)'} -> {msg.stage}: {msg.reason}", rr.TextLogLevel.INFO
    if isinstance(msg, LifecycleEvent):
        text = f"{msg.actor} {msg.kind}" + (f": {msg.detail}" if msg.detail else "")
        return text, _LIFECYCLE_LEVELS.get(msg.kind, rr.TextLogLevel.INFO)
    if isinstance(msg, Rejected):
        return (f"{msg.header.source or '?'} rejected a payload on {msg.key} "
                f"from {msg.offending_source or 'unknown source'}: {msg.reason}"), rr.TextLogLevel.WARN
    if isinstance(msg, HandlerFailed):
        return f"{msg.header.source or '?'} handler failed on {msg.key}: {msg.error}", rr.TextLogLevel.ERROR
    if isinstance(msg, CommandRejected):
        return (f"{msg.header.source or '?'} rejected a command from {msg.command_source or '?'}: "
                f"{msg.reason}"), rr.TextLogLevel.WARN
    return None


def text_entries(key: str, msg: Message) -> list[Entry]:
    """Text events (:func:`text_line`) at the key path."""
    line = text_line(msg)
    return [] if line is None else [(entity_path(key), rr.TextLog(line[0], level=line[1]))]


# ------------------------------------------------------------------------------------ body domain


def named_values(key: str, n: int, fields: Mapping[str, NDArray | np.ndarray]) -> dict[str, np.ndarray]:
    """The fields that hold one float per name (``n``), flattened to float64; the others are skipped."""
    columns = {}
    for f, a in fields.items():
        column = np.asarray(a.to_numpy() if isinstance(a, NDArray) else a, dtype=np.float64).reshape(-1)
        if column.size == n:
            columns[f] = column
        else:
            log.debug("%s: %d names but %d values of %s; skipped", key, n, column.size, f)
    return columns


def _named_series(key: str, names: list[str], fields: Mapping[str, NDArray | np.ndarray]) -> list[Entry]:
    """``<key>/<name>/<field>`` scalars for each name (one entry per name and field)."""
    columns = named_values(key, len(names), fields)
    return [(entity_path(key, name, f), rr.Scalars(column[i]))
            for i, name in enumerate(names) for f, column in columns.items()]


def body_fields(msg: JointState | MotorState) -> dict[str, NDArray]:
    """The per-name series fields of a joint or motor state (``q``, ``dq``; ``position``, ``target``, ``effort``)."""
    if isinstance(msg, JointState):
        return {"q": msg.q, "dq": msg.dq}
    return {"position": msg.position, "target": msg.target, "effort": msg.effort}


def joint_entries(key: str, msg: JointState) -> list[Entry]:
    """``/body/joints/<joint>/q`` and ``/dq`` per joint."""
    return _named_series(key, msg.names, body_fields(msg))


def motor_entries(key: str, msg: MotorState) -> list[Entry]:
    """``/body/motors/<motor>/position``, ``/target`` and ``/effort`` per motor."""
    return _named_series(key, msg.names, body_fields(msg))


def touch_entries(key: str, msg: Touch) -> list[Entry]:
    """``/body/touch/<sensor>``: the contact force [N] of each sensor, at the sensor's path itself."""
    force = np.asarray(msg.force.to_numpy(), dtype=np.float64).reshape(-1)
    if force.size != len(msg.sensors):
        log.debug("%s: %d sensors but %d forces; skipped", key, len(msg.sensors), force.size)
        return []
    return [(entity_path(key, s), rr.Scalars(f)) for s, f in zip(msg.sensors, force, strict=True)]


def pinhole_entry(key: str, msg: EyeImage) -> Entry:
    """The eye's intrinsics at ``<key>`` (the parent of ``<key>/rgb``): resolution from the image."""
    h, w = msg.rgb.shape[:2]
    return entity_path(key), rr.Pinhole(focal_length=[msg.fx, msg.fy], principal_point=[msg.cx, msg.cy],
                                        width=w, height=h)


FRUSTUM_DISTANCE = 0.15
"""Depth [m] at which the eyes' frustums are drawn in the 3D view."""


def camera_link(eye: str) -> str:
    """The truth body an eye's camera is mounted on (x forward, y left, z up: SAPIEN's camera axes)."""
    return f"eye_{eye}_cam"


def frustum_entry(group: str, msg: EyeImage) -> Entry:
    """The eye's frustum in the 3D scene: a :class:`rerun.Pinhole` (no image) under its camera link."""
    h, w = msg.rgb.shape[:2]
    return f"{body_path(group, camera_link(msg.eye))}/frustum", rr.Pinhole(
        focal_length=[msg.fx, msg.fy], principal_point=[msg.cx, msg.cy], width=w, height=h,
        camera_xyz=rr.ViewCoordinates.FLU, image_plane_distance=FRUSTUM_DISTANCE)


def eye_entries(key: str, msg: EyeImage, *, pinhole: bool = True, jpeg_quality: int | None = None
                ) -> list[Entry]:
    """The eye's image at ``<key>/rgb`` (plus its :class:`rerun.Pinhole` at ``<key>`` if ``pinhole``)."""
    image = array_archetype(msg.rgb, jpeg_quality=jpeg_quality)
    entries = [pinhole_entry(key, msg)] if pinhole else []
    return entries + [(entity_path(key, "rgb"), image)]


# --------------------------------------------------------------------------------------- 3D scene

WORLD_PATH = "/world"
UNKNOWN_GROUP = "unknown"
_Z_TO_X = rr.Quaternion(xyzw=[0.0, float(np.sqrt(0.5)), 0.0, float(np.sqrt(0.5))])
"""Rotation about y by +90 degrees: Rerun's capsules and cylinders lie along z, ours along x."""


def body_path(group: str, body: str) -> str:
    return "/".join((WORLD_PATH, rr.escape_entity_path_part(group), rr.escape_entity_path_part(body)))


def _rgba8(rgba: tuple[float, ...]) -> np.ndarray:
    return np.clip(np.round(np.asarray(rgba, dtype=np.float64) * 255.0), 0, 255).astype(np.uint8)


def _xyzw(wxyz) -> rr.Quaternion:
    w, x, y, z = (float(v) for v in wxyz)
    return rr.Quaternion(xyzw=[x, y, z, w])


def shape_archetype(shape: Shape) -> Any:
    """The Rerun archetype of one primitive, centred at its entity's origin (see the module docstring)."""
    size = [float(v) for v in shape.size]
    color = _rgba8(shape.rgba)
    solid = rr.components.FillMode.Solid
    if shape.kind == "box":
        half = (size * 3)[:3] if len(size) == 1 else size[:3]
        return rr.Boxes3D(half_sizes=[half], colors=[color], fill_mode=solid)
    radius = size[0] if size else 0.0
    if shape.kind == "sphere":
        return rr.Ellipsoids3D(half_sizes=[[radius] * 3], colors=[color], fill_mode=solid)
    half_length = size[1] if len(size) > 1 else 0.0
    if shape.kind == "capsule":  # Rerun's capsule runs from its translation along +z for `length`
        return rr.Capsules3D(lengths=[2 * half_length], radii=[radius], translations=[[-half_length, 0, 0]],
                             quaternions=[_Z_TO_X], colors=[color], fill_mode=solid)
    if shape.kind == "cylinder":  # centred, along z
        return rr.Cylinders3D(lengths=[2 * half_length], radii=[radius], quaternions=[_Z_TO_X],
                              colors=[color], fill_mode=solid)
    raise ValueError(f"unknown shape kind {shape.kind!r}")


def geometry_entries(msg: SceneGeometry) -> list[Entry]:
    """Static entries: the view coordinates of ``/world`` and every body's shapes at their local poses."""
    entries: list[Entry] = [(WORLD_PATH, rr.ViewCoordinates.RIGHT_HAND_Z_UP)]
    for body in msg.bodies:
        base = body_path(body.group, body.name)
        for i, shape in enumerate(body.shapes):
            path = f"{base}/{shape.kind}_{i}"
            entries.append((path, rr.Transform3D(translation=list(shape.position),
                                                 quaternion=_xyzw(shape.quaternion))))
            entries.append((path, shape_archetype(shape)))
    return entries


def body_groups(msg: SceneGeometry) -> dict[str, str]:
    """Body name -> group, from the geometry."""
    return {body.name: body.group for body in msg.bodies}


def pose_array(msg: Poses) -> np.ndarray | None:
    """N x 7 (x, y, z, qw, qx, qy, qz), or None if the shapes do not match the names."""
    position = np.asarray(msg.position.to_numpy(), dtype=np.float64)
    quaternion = np.asarray(msg.quaternion.to_numpy(), dtype=np.float64)
    n = len(msg.names)
    if position.shape != (n, 3) or quaternion.shape != (n, 4):
        log.debug("poses: %d names, position %s, quaternion %s; skipped", n, position.shape, quaternion.shape)
        return None
    return np.concatenate([position, quaternion], axis=1)


def pose_entries(msg: Poses, groups: Mapping[str, str], only: np.ndarray | None = None) -> list[Entry]:
    """A :class:`rerun.Transform3D` per body at ``/world/<group>/<body>`` (group ``unknown`` if not in
    ``groups``); with ``only`` (a boolean mask over the names), for those bodies alone."""
    poses = pose_array(msg)
    if poses is None:
        return []
    return [
        (body_path(groups.get(name, UNKNOWN_GROUP), name),
         rr.Transform3D(translation=poses[i, :3].tolist(), quaternion=_xyzw(poses[i, 3:])))
        for i, name in enumerate(msg.names) if only is None or only[i]
    ]


POSE_TOLERANCE = 1e-6
"""A body whose position [m] and quaternion moved less than this since it was last logged is not logged
again (Rerun shows the latest pose at any time): a still scene costs almost nothing."""


def moved(poses: np.ndarray, last: np.ndarray | None, tolerance: float = POSE_TOLERANCE) -> np.ndarray:
    """Boolean mask of the rows of ``poses`` (N x 7) that differ from ``last`` by more than ``tolerance``
    (all of them if ``last`` is None or of another shape)."""
    if last is None or last.shape != poses.shape:
        return np.ones(len(poses), dtype=bool)
    return np.any(np.abs(poses - last) > tolerance, axis=1)


def summary_text(msg: Message, limit: int = 300) -> str:
    """``Schema: field=value, ...`` without the header and arrays, cut at ``limit`` characters."""
    fields = ", ".join(
        f"{name}={value!r}" for name, value in msg if name != "header" and not isinstance(value, NDArray)
    )
    text = f"{type(msg).__name__}: {fields}" if fields else type(msg).__name__
    return text if len(text) <= limit else text[: limit - 1] + "…"


def model_entries(key: str, msg: ModelMessage) -> list[Entry]:
    """An LWR map's kernels in the plane of its first two inputs (for the SMMs: the hand direction az, el):
    centres as points, and each receptive field as a box of one kernel width either side; plus one line."""
    import json

    text = f"{msg.map} v{msg.version} ({msg.kind}): {msg.samples} samples"
    entries: list[Entry] = []
    if msg.kind == "lwr":
        d = json.loads(msg.params_json)
        centres = np.asarray(d["centres"], dtype=float).reshape(-1, int(d["n_in"]))
        width = 1.0 / np.sqrt(np.diag(np.asarray(d["W"], dtype=float)))
        text += f", {len(centres)} kernels, widths {np.round(width, 3).tolist()} over {msg.inputs}"
        if len(centres) and centres.shape[1] >= 2:
            base = entity_path(key)
            entries += [
                (f"{base}/kernels", rr.Points2D(centres[:, :2], radii=0.004, labels=None)),
                (f"{base}/receptive_fields", rr.Boxes2D(centers=centres[:, :2],
                                                         half_sizes=np.tile(width[:2], (len(centres), 1)))),
            ]
    return [(entity_path(key), rr.TextLog(text)), *entries]


GRASP_COLOURS: dict[str, tuple[int, int, int]] = {"precision": (230, 120, 30), "power": (40, 140, 230)}
"""The kernels' colours by grasp in the recording."""


def likelihood_entries(key: str, msg: GraspLikelihoodModel) -> list[Entry]:
    """The recogniser's mixture kernels in feature space (thesis 3.2.3): one ellipsoid per kernel, its one-sigma
    axes, in the three feature dimensions where the kernel means spread most (named in the line beside it), coloured
    by grasp and labelled ``grasp/object weight``; the per-object kernels, the pooled ones apart."""
    from skills.rotations import matrix_to_quat

    means = np.array([k.mean.to_numpy() for k in msg.kernels], dtype=np.float64)
    d = means.shape[1]
    dims = sorted(np.argsort(-means.std(axis=0), kind="stable")[: min(3, d)].tolist())
    names = [msg.feature_names[i] if i < len(msg.feature_names) else f"f{i}" for i in dims]
    centres, half, quats, colours, labels = [], [], [], [], []
    for k, mu in zip(msg.kernels, means, strict=True):
        cov = k.covariance.to_numpy().astype(np.float64)[np.ix_(dims, dims)]
        val, vec = np.linalg.eigh(0.5 * (cov + cov.T))
        if np.linalg.det(vec) < 0:  # a rotation, not a reflection
            vec[:, 0] = -vec[:, 0]
        pad = 3 - len(dims)  # fewer than three features: flat along the missing axes
        c3 = np.concatenate([mu[dims], np.zeros(pad)])
        h3 = np.concatenate([np.sqrt(np.maximum(val, 0.0)), np.zeros(pad)])
        r3 = np.eye(3)
        r3[: len(dims), : len(dims)] = vec
        centres.append(c3)
        half.append(h3)
        quats.append(_xyzw(matrix_to_quat(r3)))
        colours.append(GRASP_COLOURS.get(k.grasp, (200, 200, 200)))
        labels.append(f"{k.grasp}/{k.object or 'any'} {k.weight:.2f}")
    base = entity_path(key, msg.label) if msg.label else entity_path(key)
    which = f" ({msg.label})" if msg.label else ""
    text = (f"p(F | G, O){which} on {msg.trained_on} demonstrations: {len(msg.kernels)} kernels in {msg.features} "
            f"space, drawn in {', '.join(names)}")
    entries: list[Entry] = [(base, rr.TextLog(text))]
    for pooled in (False, True):
        sel = [i for i, k in enumerate(msg.kernels) if (k.object is None) == pooled]
        if sel:
            entries.append((f"{base}/{'pooled' if pooled else 'kernels'}", rr.Ellipsoids3D(
                centers=[centres[i] for i in sel], half_sizes=[half[i] for i in sel],
                quaternions=[quats[i] for i in sel], colors=[colours[i] for i in sel],
                labels=[labels[i] for i in sel])))
    return entries


def to_entries(key: str, msg: Message, groups: Mapping[str, str] | None = None) -> list[Entry]:
    """Everything the recorder logs on the timelines for one message received on ``key``.

    ``groups`` (body -> group, from the last :class:`~schemas.truth.SceneGeometry`) places poses. The
    geometry itself is static (:func:`geometry_entries`); here it is one DEBUG line.
    """
    if isinstance(msg, JointState):
        return joint_entries(key, msg)
    if isinstance(msg, MotorState):
        return motor_entries(key, msg)
    if isinstance(msg, Touch):
        return touch_entries(key, msg)
    if isinstance(msg, EyeImage):
        return eye_entries(key, msg)
    if isinstance(msg, Poses):
        return pose_entries(msg, groups or {})
    if isinstance(msg, ModelMessage):
        return model_entries(key, msg)
    if isinstance(msg, GraspLikelihoodModel):
        return likelihood_entries(key, msg)
    if isinstance(msg, SceneGeometry):
        shapes = sum(len(b.shapes) for b in msg.bodies)
        text = f"scene geometry: {len(msg.bodies)} bodies, {shapes} shapes"
        return [(entity_path(key), rr.TextLog(text, level=rr.TextLogLevel.DEBUG))]
    entries = text_entries(key, msg) + scalar_entries(key, msg) + array_entries(key, msg)
    if not entries:
        entries = [(entity_path(key), rr.TextLog(summary_text(msg), level=rr.TextLogLevel.DEBUG))]
    return entries


def series_style(key: str, msg: Message) -> Entry | None:
    """The static series styling logged once per Metric path: its name and unit."""
    if not isinstance(msg, Metric):
        return None
    label = f"{msg.name} [{msg.unit}]" if msg.unit else msg.name
    return entity_path(key), rr.SeriesLines(names=label)


def recording_path(out_dir: Path, run_id: str) -> Path:
    """``{out_dir}/{run_id}.rrd``, or the first free ``{run_id}.part<N>.rrd`` (N >= 2) if it exists."""
    path = out_dir / f"{run_id}.rrd"
    n = 2
    while path.exists():
        path = out_dir / f"{run_id}.part{n}.rrd"
        n += 1
    return path


def port_is_free(host: str, port: int) -> bool:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            s.bind((host, port))
        except OSError:
            return False
    return True


# ------------------------------------------------------------------------------------------ the actor


class RecorderConfig(ActorConfig):
    run_id: str = Field(pattern=r"^[A-Za-z0-9][A-Za-z0-9._-]*$", description="names the file and recording")
    out_dir: str = Field("recordings", description="folder of the .rrd files (created if missing)")
    serve: bool = Field(False, description="also serve the recording over gRPC for a live viewer")
    grpc_port: int = Field(9876, ge=1, le=65535)
    grpc_bind: str = Field("127.0.0.1", description="gRPC server interface; 0.0.0.0 for remote viewers")
    application_id: str = "baltazar"
    exclude: tuple[str, ...] = Field((), description="key expressions not to record (e.g. bench/**)")
    eye_pinhole: bool = Field(True, description="log each eye's intrinsics as a rerun Pinhole")
    eye_every: int = Field(1, ge=1, description="record every n-th image of each eye")
    eye_jpeg_quality: int | None = Field(None, ge=1, le=100,
                                         description="JPEG-compress eye images (default: raw RGB)")
    batch: bool = Field(True, description="hold rows and write each entity's as one chunk every flush_s "
                        "(false: one rr.log per row, flushed every 0.2 s, as before batching)")
    flush_s: float = Field(FLUSH_S, gt=0, le=60, description="seconds between writes: what a hard kill loses")
    stages: tuple[StageLayout, ...] = Field((), description="the run's stages and their gate metrics: a "
                                             "blueprint tab each (the supervisor fills it from [[stages]])")


@register
class Recorder(Actor):
    """Logs every message on the bus to ``{out_dir}/{run_id}.rrd`` (and to a gRPC server if ``serve``)."""

    name = "recorder"
    impl = "default"
    inputs = {"**": "on_any"}
    outputs = ()
    period_s = TICK_S
    observer = True  # watches every key: no tick frame of its own (lockstep hosts that know the flag)
    Config = RecorderConfig

    def __init__(
        self, config: RecorderConfig | None = None, *, wall_clock: Callable[[], float] = time.time,
        batcher_config: rr.ChunkBatcherConfig | None = None,
    ) -> None:
        """``wall_clock`` stamps ``wall_time`` and times the writes; ``batcher_config`` replaces the SDK
        batcher's (by default it flushes every flush period itself: rows logged with ``rr.log``)."""
        super().__init__(config)
        self.cfg: RecorderConfig = self.config  # type: ignore[assignment]
        self.wall_clock = wall_clock
        self.batcher_config = batcher_config
        self.flush_period = self.cfg.flush_s if self.cfg.batch else UNBATCHED_FLUSH_S
        self.held = RowBatcher()
        self._flushed_at: float | None = None
        self._lock = threading.RLock()  # handlers, the periodic tick and on_stop may come from other threads
        self.sim_time = 0.0
        self.stream: rr.RecordingStream | None = None
        self.path: Path | None = None
        self.uri: str | None = None
        self.logged = 0
        self._styled: set[str] = set()
        self.groups: dict[str, str] = {}  # body -> group, from the last SceneGeometry
        self._unknown_bodies: set[str] = set()
        self._intrinsics: dict[str, tuple[float, ...]] = {}  # eye key -> last logged pinhole
        self._eye_frames: dict[str, int] = {}
        self._clamped: dict[str, tuple[str, ...]] = {}
        self._last_poses: np.ndarray | None = None  # N x 7, the poses as last logged
        self._last_pose_names: tuple[str, ...] = ()
        self._groups_version = 0  # counts the geometries: pose paths depend on the body -> group map
        self._pose_layout: tuple[Any, ...] | None = None  # (names, groups version) of the last poses
        self._paths: dict[str, str] = {}  # key -> entity path
        self._excluded: dict[str, bool] = {}  # key -> in cfg.exclude
        self._full = False  # some held entity reached its chunk limits: write at the end of this message

    def on_start(self) -> Outputs:
        cfg = self.cfg
        out_dir = Path(cfg.out_dir)
        out_dir.mkdir(parents=True, exist_ok=True)
        self.path = recording_path(out_dir, cfg.run_id)
        if self.path.name != f"{cfg.run_id}.rrd":
            log.warning("recording %s.rrd exists; this instance writes %s", cfg.run_id, self.path.name)
        batcher = self.batcher_config or rr.ChunkBatcherConfig(flush_tick=timedelta(seconds=self.flush_period))
        stream = rr.RecordingStream(cfg.application_id, recording_id=cfg.run_id, batcher_config=batcher)
        sinks: list[Any] = [rr.FileSink(str(self.path))]
        if cfg.serve:
            if port_is_free(cfg.grpc_bind, cfg.grpc_port):
                server = rr.GrpcServerSink(cfg.grpc_bind, cfg.grpc_port)
                sinks.append(server)
                self.uri = server.uri
            else:
                log.warning("port %s:%d is in use: not serving, recording to %s only",
                            cfg.grpc_bind, cfg.grpc_port, self.path)
        stream.set_sinks(*sinks)
        self.stream = stream
        self._flushed_at = self.wall_clock()
        stream.send_blueprint(recording_blueprint(cfg.stages))
        stream.send_recording_name(cfg.run_id)
        stream.send_property(
            "baltazar",
            rr.AnyValues(run_id=cfg.run_id, file=self.path.name, pid=os.getpid(), host=socket.gethostname()),
        )
        where = f"; live at {self.uri}" if self.uri else ""
        now = self.wall_clock()
        self._log(0.0, now, self._line(START_EVENT_PATH, f"recording started, run {cfg.run_id}{where}",
                                       rr.TextLogLevel.INFO, 0.0, now))
        log.info("recording run %s to %s%s", cfg.run_id, self.path, where)
        return None

    def on_any(self, key: str, msg: Message) -> Outputs:
        if self.stream is None:
            return None
        excluded = self._excluded.get(key)
        if excluded is None:
            excluded = self._excluded[key] = any(key_matches(p, key) for p in self.cfg.exclude)
        if excluded:
            return None
        with self._lock:
            self._record(key, msg)
        return None

    def on_tick(self, sim_time: float) -> Outputs:
        """Write the held rows if the flush period has passed since the last write (no message came)."""
        with self._lock:
            if self.stream is not None:
                self._maybe_flush(self.wall_clock())
        return None

    def _record(self, key: str, msg: Message) -> None:
        assert self.stream is not None
        style = series_style(key, msg)
        if style is not None and style[0] not in self._styled:
            self._styled.add(style[0])
            self.stream.log(style[0], style[1], static=True)
        sim_time, now = msg.header.sim_time, self.wall_clock()
        if isinstance(msg, EyeImage):
            entries = self._eye(key, msg)
            if entries is None:
                return
        elif isinstance(msg, SceneGeometry):
            self.groups = body_groups(msg)
            self._groups_version += 1
            for path, archetype in geometry_entries(msg):
                self.stream.log(path, archetype, static=True)
            entries = to_entries(key, msg)
        elif isinstance(msg, Poses):
            entries = self._poses(msg, sim_time, now)
        elif self.cfg.batch and not isinstance(msg, ModelMessage | GraspLikelihoodModel):  # models: drawn, not rows
            entries = self._columns(key, msg, sim_time, now)
        else:
            entries = to_entries(key, msg)
        if isinstance(msg, MotorState):
            clamped = tuple(sorted(msg.clamped))
            if clamped != self._clamped.get(key, ()):
                self._clamped[key] = clamped
                text = f"clamped: {', '.join(clamped)}" if clamped else "no motor clamped"
                level = rr.TextLogLevel.WARN if clamped else rr.TextLogLevel.INFO
                entries += self._line(self._path(key), text, level, sim_time, now)
        self._log(sim_time, now, entries)

    def _path(self, key: str) -> str:
        path = self._paths.get(key)
        if path is None:
            path = self._paths[key] = entity_path(key)
        return path

    def _line(self, path: str, text: str, level: str, sim_time: float, now: float) -> list[Entry]:
        """A text line at ``path``: held as plain text (batching; returns nothing) or as a TextLog entry."""
        if not self.cfg.batch:
            return [(path, rr.TextLog(text, level=level))]
        self._full |= self.held.text(path, text, level, sim_time, now)
        return []

    def _columns(self, key: str, msg: Message, sim_time: float, now: float) -> list[Entry]:
        """Batching: what :func:`to_entries` gives for ``msg``, its series and text lines held as plain numbers
        and strings (:class:`~actors.recorder_columns.RowBatcher`); returns the rest (arrays) as entries."""
        held = self.held
        if isinstance(msg, JointState | MotorState):
            names = tuple(msg.names)
            columns = named_values(key, len(names), body_fields(msg))
            if columns:
                fields = tuple(columns)
                self._full |= held.series(("named", key, names, fields),
                                          lambda: [entity_path(key, n, f) for f in fields for n in names],
                                          np.concatenate(list(columns.values())), sim_time, now)
            return []
        if isinstance(msg, Touch):
            sensors = tuple(msg.sensors)
            force = named_values(key, len(sensors), {"force": msg.force}).get("force")
            if force is not None:
                self._full |= held.series(("touch", key, sensors), lambda: [entity_path(key, s) for s in sensors],
                                          force, sim_time, now)
            return []
        path = self._path(key)
        line = text_line(msg)
        if line is not None:
            self._full |= held.text(path, line[0], line[1], sim_time, now)
        if isinstance(msg, Metric):
            values, arrays = {"": float(msg.value)}, {}
        else:
            values, arrays = scalars_and_arrays(msg)
        if values:
            self._full |= held.series(
                ("scalars", key, tuple(values)),
                lambda: [path if isinstance(msg, Metric) else entity_path(key, n) for n in values],
                list(values.values()), sim_time, now)
        entries = [(entity_path(key, name), array_archetype(a)) for name, a in arrays.items()]
        if line is None and not values and not entries:
            self._full |= held.text(path, summary_text(msg), rr.TextLogLevel.DEBUG, sim_time, now)
        return entries

    def _poses(self, msg: Poses, sim_time: float, now: float) -> list[Entry]:
        """Transforms of the bodies that moved since they were last logged (see :data:`POSE_TOLERANCE`); held
        as plain poses when batching (returns nothing), else as entries."""
        poses = pose_array(msg)
        if poses is None:
            return []
        names = tuple(msg.names)
        last = self._last_poses if names == self._last_pose_names else None
        mask = moved(poses, last)
        if last is None:
            self._last_poses, self._last_pose_names = poses.copy(), names
        else:
            self._last_poses[mask] = poses[mask]
        layout = (names, self._groups_version)
        if layout != self._pose_layout:
            self._pose_layout = layout
            unknown = set(names) - self.groups.keys() - self._unknown_bodies
            if unknown:
                self._unknown_bodies |= unknown
                log.warning("poses of bodies not in the scene geometry go to %s/%s: %s", WORLD_PATH,
                            UNKNOWN_GROUP, ", ".join(sorted(unknown)))
        if not self.cfg.batch:
            return pose_entries(msg, self.groups, only=mask)
        if mask.any():
            groups = self.groups
            self._full |= self.held.poses(
                ("poses", *layout), lambda: [body_path(groups.get(n, UNKNOWN_GROUP), n) for n in names],
                poses, mask, sim_time, now)
        return []

    def _eye(self, key: str, msg: EyeImage) -> list[Entry] | None:
        """The eye's entries, the pinhole only when it changed; None for a frame skipped by ``eye_every``."""
        n = self._eye_frames.get(key, 0)
        self._eye_frames[key] = n + 1
        if n % self.cfg.eye_every:
            return None
        entries = eye_entries(key, msg, pinhole=False, jpeg_quality=self.cfg.eye_jpeg_quality)
        if self.cfg.eye_pinhole:
            intrinsics = (msg.fx, msg.fy, msg.cx, msg.cy, *msg.rgb.shape[:2])
            if self._intrinsics.get(key) != intrinsics:
                self._intrinsics[key] = intrinsics
                entries.insert(0, pinhole_entry(key, msg))
                group = self.groups.get(camera_link(msg.eye))
                if group is not None:
                    entries.append(frustum_entry(group, msg))
        return entries

    def _log(self, sim_time: float, now: float, entries: list[Entry]) -> None:
        """Log (or hold) the entries of one message received at wall-clock time ``now``."""
        stream = self.stream
        assert stream is not None
        self.sim_time = max(self.sim_time, sim_time)
        if self.cfg.batch:
            full, self._full = self._full, False
            for path, archetype in entries:
                full |= self.held.add(path, archetype, sim_time, now)
            if full:
                self.flush(now)
        else:
            # Timeline state is per thread: set both before every message, whichever thread logs it.
            stream.set_time("sim_time", duration=sim_time)
            stream.set_time("wall_time", timestamp=now)
            for path, archetype in entries:
                stream.log(path, archetype)
        self.logged += 1
        self._maybe_flush(now)

    def _maybe_flush(self, now: float) -> None:
        last = self._flushed_at
        if last is None or not 0.0 <= now - last < self.flush_period:  # (a clock stepped back: write too)
            self.flush(now)

    def flush(self, now: float | None = None) -> None:
        """Write the held rows (one chunk per entity) and start the SDK's flush to the file, without waiting."""
        with self._lock:
            stream = self.stream
            if stream is None:
                return
            self.held.flush(stream)
            stream.flush(timeout_sec=0.0)
            self._flushed_at = self.wall_clock() if now is None else now

    def on_stop(self) -> Outputs:
        with self._lock:
            self._close()
        return None

    def _close(self) -> None:
        stream = self.stream
        if stream is None:
            return
        try:
            now = self.wall_clock()
            stop = self._line(START_EVENT_PATH, f"recording stopped, run {self.cfg.run_id}", rr.TextLogLevel.INFO,
                              self.sim_time, now)
            if self.cfg.batch:
                self.held.flush(stream)
            else:
                stream.set_time("sim_time", duration=self.sim_time)
                stream.set_time("wall_time", timestamp=now)
                for path, archetype in stop:
                    stream.log(path, archetype)
            stream.flush(timeout_sec=10.0)
        except Exception as e:  # noqa: BLE001 - closing must go on; disconnect still writes what it has
            log.warning("recorder flush failed: %r", e)
        finally:
            self.stream = None
            stream.disconnect()  # closes the file (writes the RRD footer) and stops the gRPC server
        log.info("recording %s closed after %d messages (%d chunks of rows)", self.path, self.logged,
                 self.held.chunks_sent)
