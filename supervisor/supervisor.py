"""The supervisor: embedded Zenoh router, actor processes, stage machine, swaps, status.

Threads: Zenoh callbacks only enqueue; the main loop owns all state (processes, stages), so no
locks are needed and every decision happens in one place.
"""

from __future__ import annotations

import faulthandler
import logging
import os
import queue
import secrets
import shutil
import signal
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import zenoh
from pydantic import BaseModel, ConfigDict

import schemas.all  # noqa: F401 - declares every key
from runtime.transport import Payload, Reply
from runtime.zenoh_config import router_config
from runtime.zenoh_transport import ZenohTransport
from schemas.base import Header, Message
from schemas.learning import PROGRESS_KEY
from schemas.metrics import Metric
from schemas.runtime import ActorStatus, Handover, Rejected, alive_key, control_key
from schemas.supervisor import (
    CURRENT_KEY,
    EVENT_KEY,
    STAGE_KEY,
    ActorSummary,
    GateCondition,
    LifecycleEvent,
    RunStatus,
    StageInfo,
    StageTransition,
    SwapRequest,
    SwapResult,
)
from schemas.wire import WireError, decode, encode
from supervisor import processes
from supervisor.config import ConfigError, SupervisorConfig, stage_index
from supervisor.processes import LaunchSpec, ManagedActor, RestartTracker
from supervisor.progress import progress_line
from supervisor.stages import StageState, Transition, holds, observe, protocol_over

log = logging.getLogger("baltazar.supervisor")

RECORDER = "recorder"


class SupervisorError(RuntimeError):
    """A failure to start, explained in one line."""


def new_run_id() -> str:
    return time.strftime("%Y%m%d-%H%M%S") + "-" + secrets.token_hex(2)


RUN_RECORD = "run.json"


class RunRecord(BaseModel):
    """``<run dir>/run.json``, rewritten on every stage entry."""

    model_config = ConfigDict(frozen=True, extra="forbid")
    run_id: str
    stage: str
    resumed_from: str | None = None


@dataclass
class Options:
    listen: str | None = None  # default tcp/127.0.0.1:<config port>
    zenoh_file: Path | None = None  # router config layered under ours (TLS, auth, ACL)
    actor_zenoh_file: Path | None = None
    serve: bool = False
    run_id: str | None = None
    duration_s: float | None = None
    progress_every_s: float | None = None  # say a "progress" line this often (for output that is no terminal)
    resume: str | None = None  # a finished run's id (in the config's out_dir): start at its last stage, its state
    start_at_stage: str | None = None  # enter this stage first (resuming: instead of the one the run ended in)


class Supervisor:
    def __init__(self, config: SupervisorConfig, options: Options, on_event: Callable[[str, str], None]) -> None:
        self.config, self.options = config, options
        self.say = on_event  # (level, text) for the user: progress display or log lines
        self.run_id = options.run_id or new_run_id()
        self.out_dir = Path(config.run.out_dir)
        self.run_dir = self.out_dir / self.run_id
        self.listen = options.listen or f"tcp/127.0.0.1:{config.run.port}"
        self.connect = self.listen.replace("0.0.0.0", "127.0.0.1")
        self.actors: dict[str, ManagedActor] = {}
        self.order: list[str] = []  # start order; shutdown goes in reverse
        self.stage = StageState()
        self.metrics: dict[str, float] = {}
        self.inbox: queue.SimpleQueue = queue.SimpleQueue()
        self.stop_requested = threading.Event()
        self.stop_signal: str | None = None  # the signal's name, said by the main loop (not in the handler)
        self.stopping = threading.Event()  # a signal came or shutdown began: the watchdog's clock starts
        self.stopped = threading.Event()  # shutdown finished
        self.stop_at: float | None = None  # set when run.stop_at_stage is entered or a protocol is over
        self.stop_message = ""
        self.stop_cancellable = False  # a stage's protocol over before its gate: a late gate still advances
        self.started_at = time.monotonic()
        self.progress_at = self.started_at + (options.progress_every_s or 0.0)  # next progress line
        self.learner_progress: bytes | None = None  # the last learner/progress payload, decoded when said
        self.seq = 0
        self.session: zenoh.Session | None = None
        self.bus: ZenohTransport | None = None

    # ---------------------------------------------------------------- messaging

    def publish(self, key: str, msg: Message) -> None:
        self.seq += 1
        self.bus.publish(key, encode(msg.stamped(Header(seq=self.seq, source="supervisor"))))

    def event(self, actor: str, kind: str, detail: str = "", level: str = "info") -> None:
        self.say(level, f"{actor}: {kind}{' - ' + detail if detail else ''}")
        self.publish(EVENT_KEY, LifecycleEvent(actor=actor, kind=kind, detail=detail))

    @property
    def stage_name(self) -> str:
        return self.config.stages[self.stage.index].name

    # ---------------------------------------------------------------- start

    def open_router(self) -> None:
        try:
            self.session = zenoh.open(router_config([self.listen], self.options.zenoh_file))
        except zenoh.ZError as e:
            text = str(e)
            if "Address already in use" in text:
                raise SupervisorError(
                    f"cannot listen on {self.listen}: the port is taken (another `baltazar run`?); "
                    "choose another with --port"
                ) from None
            raise SupervisorError(f"cannot open the Zenoh router on {self.listen}: {text.split(' at ')[0]}") from None
        self.bus = ZenohTransport(session=self.session)
        self.bus.subscribe("metrics/**", self._enqueue("metric"))
        self.bus.subscribe("rt/rejected/*", self._enqueue("rejected"))
        if self.options.progress_every_s:
            self.bus.subscribe(PROGRESS_KEY, lambda key, payload: setattr(self, "learner_progress", bytes(payload)))
        self.bus.watch_alive("rt/alive/**", lambda key, alive: self.inbox.put(("alive", key, alive)))
        # Queries are answered from the main loop: a router callback must never block.
        self.bus.serve("supervisor/status", self._on_status_query)
        self.bus.serve("supervisor/swap", self._on_swap_query)

    def _enqueue(self, kind: str) -> Callable[[str, Payload], None]:
        return lambda key, payload: self.inbox.put((kind, key, bytes(payload)))

    def _stamp(self, msg: Message) -> Message:
        return msg.stamped(Header(seq=1, source="supervisor"))

    def _launch(self, name: str, config: dict | None = None) -> ManagedActor:
        """Start actor ``name`` for the first time in this run, with ``config`` (default: its ``[actors]`` one)."""
        spec = self.config.actors.get(name)
        if name == RECORDER:
            cfg = {**self.config.run.recorder, "run_id": self.run_id, "out_dir": str(self.out_dir),
                   "serve": self.options.serve, "grpc_port": self.config.run.grpc_port,
                   # the recording's blueprint: a tab per stage with its gate's metrics
                   "stages": [{"name": s.name, "metrics": [c.metric for c in s.advance], "actors": s.actors}
                              for s in self.config.stages]}
            impl = "default"
        else:
            cfg, impl = (spec.config if config is None else config), spec.impl or self._default_impl(name)
        launch = LaunchSpec(name, impl, self.connect, self.run_dir, cfg, self.options.actor_zenoh_file)
        managed = ManagedActor(launch, RestartTracker(self.config.restart))
        self.actors[name] = managed
        self.order.append(name)
        self._start(managed)
        return managed

    @staticmethod
    def _default_impl(name: str) -> str:
        from runtime import registry

        return registry.lookup(name).impl

    def _start(self, managed: ManagedActor, kind: str = "started") -> None:
        managed.instance = managed.next_instance()
        managed.proc = processes.spawn(managed.spec, managed.instance)
        managed.state = "running"
        managed.started_at = time.monotonic()
        self.event(managed.spec.name, kind, f"impl {managed.spec.impl}, pid {managed.proc.pid}")

    def wait_alive(self, name: str, instance: str, timeout_s: float = 20.0) -> bool:
        deadline = time.monotonic() + timeout_s
        key = alive_key(name, instance)
        while time.monotonic() < deadline:
            if key in self.bus.alive(key):
                return True
            managed = self.actors.get(name)
            if managed and managed.proc and managed.proc.poll() is not None and managed.instance == instance:
                return False
            time.sleep(0.05)
        return False

    def start(self) -> None:
        reason = self._pick_stage()
        self.open_router()
        self.run_dir.mkdir(parents=True, exist_ok=True)
        if self.config.run.record:
            rec = self._launch(RECORDER)
            if not self.wait_alive(RECORDER, rec.instance):
                raise SupervisorError(f"the recorder did not start; see {self.run_dir / 'logs'}")
        self._enter_stage(None, reason)

    def _pick_stage(self) -> str:
        """The stage the run enters first: the first one; resuming, the one the old run ended in; or
        ``options.start_at_stage`` (resuming, its actors still start from the old run's checkpoints). Returns the
        reason said on entering it; raises :class:`SupervisorError` in one line."""
        start, previous = self.options.start_at_stage, self.options.resume
        try:  # checked before any checkpoint is copied
            index = stage_index(self.config, start, "start_at_stage") if start is not None else None
        except ConfigError as e:
            raise SupervisorError(str(e)) from None
        ended = self._resume(previous) if previous else None
        reason = f"resumed from run {previous}" if previous else "run started"
        if index is not None:
            self.stage = StageState(index)
            if previous and start != ended:
                reason += f", which ended in stage {ended}"
            elif not previous and self.stage.index:
                reason += f" in stage {start}, not {self.config.stages[0].name}"
        return reason

    def _resume(self, previous: str) -> str:
        """Start where run ``previous`` ended: its last stage (``run.json``) and every actor's checkpoint (what it
        learned; the body's world), copied into this run. Returns that stage's name; raises
        :class:`SupervisorError` in one line."""
        old = self.out_dir / previous
        record = old / RUN_RECORD
        if not record.is_file():
            raise SupervisorError(f"cannot resume {previous!r}: no {record}" + (
                "" if old.is_dir() else f" (no run {previous!r} in {self.out_dir})"))
        try:
            stage = RunRecord.model_validate_json(record.read_text()).stage
        except ValueError as e:
            raise SupervisorError(f"cannot resume {previous!r}: unreadable {record}: {e}") from None
        names = [s.name for s in self.config.stages]
        if stage in names:
            self.stage = StageState(names.index(stage))
        elif self.options.start_at_stage is None:  # with a stage to start at, the old one need not be in this config
            raise SupervisorError(f"cannot resume {previous!r}: it ended in stage {stage!r}, which this config does "
                                  f"not have ({', '.join(names)}); name one to enter with --start-at-stage")
        target = self.run_dir / "checkpoints"
        target.mkdir(parents=True, exist_ok=True)
        for f in sorted((old / "checkpoints").glob("*.ckpt*")):
            if not f.name.startswith(RECORDER + "."):  # a new run, a new recording
                shutil.copy2(f, target / f.name)
        return stage

    def _record(self) -> None:
        """``run.json``: where the run is, so that ``--resume`` can go on from it."""
        self.run_dir.mkdir(parents=True, exist_ok=True)
        (self.run_dir / RUN_RECORD).write_text(RunRecord(run_id=self.run_id, stage=self.stage_name,
                                                         resumed_from=self.options.resume).model_dump_json())

    def _set_aside(self, name: str, stage: str) -> None:
        """A fresh start for ``name`` in ``stage``: its checkpoint files renamed ``NAME.before-STAGE.ckpt...``
        (kept, not deleted: nothing learned is lost; ``--resume`` copies them along)."""
        folder = self.run_dir / "checkpoints"
        kept = []
        for f in sorted(folder.glob(f"{name}.ckpt*")):
            kept.append(f.rename(folder / f"{name}.before-{stage}{f.name[len(name):]}").name)
        self.event(name, "reconfigured", f"a fresh start for stage {stage}" + (
            f": its checkpoint kept as {', '.join(kept)}" if kept else ""))

    def _enter_stage(self, transition: Transition | None, reason: str) -> None:
        stage = self.config.stages[self.stage.index]
        for name in stage.actors:
            want = self.config.actor_config(name, stage)
            over = stage.configure.get(name)
            fresh = over is not None and over.fresh
            managed = self.actors.get(name)
            if managed is not None and managed.state not in ("stopped",):
                if managed.spec.config == want and not fresh:
                    continue  # goes on as it is
                self._stop_actor(name)  # (it exits before its checkpoint is set aside or read anew)
            if managed is not None and managed.spec.config != want and not fresh:
                self.event(name, "reconfigured", f"for stage {stage.name}, from its checkpoint: config {want}")
            if fresh:
                self._set_aside(name, stage.name)
            if managed is None:
                self._launch(name, want)
            else:
                managed.spec.config = want
                self._start(managed)
        for name in list(self.actors):
            if name != RECORDER and name not in stage.actors and self.actors[name].state != "stopped":
                self._stop_actor(name)
        previous = transition.previous if transition else None
        self.publish(STAGE_KEY, StageTransition(
            previous=previous, stage=stage.name, reason=reason, metrics=dict(transition.metrics) if transition else {},
        ))
        self.say("stage", f"stage {previous + ' -> ' if previous else ''}{stage.name}: {reason}")
        self._record()
        self._announce_stage()
        if self.stop_cancellable:  # the gate passed within the linger after the last stage's protocol ended
            self.stop_at, self.stop_cancellable = None, False
        if stage.name == self.config.run.stop_at_stage and self.stop_at is None:
            self._stop_after_linger(f"stage {stage.name} reached: the run is complete")

    def _stop_after_linger(self, message: str, cancellable: bool = False) -> None:
        self.stop_at = time.monotonic() + self.config.run.linger_s
        self.stop_message, self.stop_cancellable = message, cancellable

    def _announce_stage(self) -> None:
        stage = self.config.stages[self.stage.index]
        last = self.stage.index + 1 >= len(self.config.stages)
        # The gate goes with it: the lockstep clock enters the next stage at the tick it passed (runtime.lockstep).
        advance = [] if last else [GateCondition(metric=c.metric, op=c.op, threshold=c.threshold)
                                   for c in stage.advance]
        self.publish(CURRENT_KEY, StageInfo(stage=stage.name, participants=stage.participants, advance=advance))

    # ---------------------------------------------------------------- main loop

    def run(self) -> int:
        duration = self.options.duration_s if self.options.duration_s is not None else self.config.run.duration_s
        deadline = self.started_at + duration if duration else None
        while not self.stop_requested.is_set():
            if deadline and time.monotonic() >= deadline:
                self.say("info", f"duration of {duration:g} s reached")
                break
            if self.stop_at is not None and time.monotonic() >= self.stop_at:
                self.say("info", self.stop_message)
                break
            try:
                item = self.inbox.get(timeout=0.1)
            except queue.Empty:
                item = None
            if item is not None:
                self._handle(item)
            self._watch_processes()
            self._say_progress(time.monotonic())
        if self.stop_signal is not None:
            self.say("info", f"{self.stop_signal}: shutting down")
        return 0

    def _say_progress(self, now: float) -> None:
        """Every ``progress_every_s``: one ``progress`` line (:func:`supervisor.progress.progress_line`)."""
        every = self.options.progress_every_s
        if not every or now < self.progress_at:
            return
        self.progress_at = now + every
        learner = None
        if self.learner_progress is not None:
            try:
                learner = decode(PROGRESS_KEY, self.learner_progress)
            except WireError:
                pass
        self.say("progress", progress_line(now - self.started_at, self.stage_name, learner, self.metrics,
                                           self.config.stages[self.stage.index].advance))

    def _handle(self, item: tuple) -> None:
        kind = item[0]
        if kind == "metric":
            self._on_metric(item[1], item[2])
        elif kind == "rejected":
            try:
                r = decode(item[1], item[2])
                assert isinstance(r, Rejected)
                self.say("warn", f"{r.header.source} rejected a message on {r.key}: {r.reason}")
            except WireError:
                pass
        elif kind == "call":
            item[1]()
        elif kind == "alive" and item[2]:
            self._announce_stage()  # a newcomer (say, the body) learns the stage and its participants

    def _on_metric(self, key: str, payload: bytes) -> None:
        try:
            msg = decode(key, payload)
        except WireError as e:
            self.say("warn", f"supervisor rejected a metric on {key}: {e.reason}")
            return
        assert isinstance(msg, Metric)
        self.metrics[key] = msg.value
        self.stage, transition = observe(self.config.stages, self.stage, key, msg.value)
        if transition:
            self._enter_stage(transition, transition.reason)
        stop_on = self.config.run.stop_on
        if stop_on and self.stop_at is None and all(holds(c, self.metrics) for c in stop_on):
            self._stop_after_linger("the run's stop_on conditions hold: the run is complete")
            self._say_gate()
        stage = self.config.stages[self.stage.index]
        if self.stop_at is None and protocol_over(stage, self.metrics):
            self._stop_after_linger(f"stage {stage.name}: its protocol is over and its gate did not pass: the run "
                                    "ends", cancellable=True)
            self._say_gate()

    def _say_gate(self) -> None:
        """At a protocol's end: which conditions of the current stage's gate still fail, if any."""
        stage = self.config.stages[self.stage.index]
        failing = [c for c in stage.advance if not holds(c, self.metrics)]
        for c in failing:
            value = self.metrics.get(c.metric)
            self.say("warn", f"stage {stage.name} gate not passed: {c.metric} = "
                             f"{'none' if value is None else f'{value:.4g}'} (needs {c.op} {c.threshold:g})")

    def _watch_processes(self) -> None:
        now = time.monotonic()
        for name, managed in self.actors.items():
            if managed.state == "running" and managed.proc.poll() is not None:
                code = managed.proc.returncode
                delay = managed.tracker.record_crash(now)
                if delay is None:
                    managed.state = "gave_up"
                    self.event(name, "gave_up", f"exit code {code}; {self.config.restart.max_failures} crashes within "
                               f"{self.config.restart.window_s:g} s; not restarting (see {self.run_dir}/logs)", "error")
                else:
                    managed.state = "backoff"
                    managed.restart_at = now + delay
                    self.event(name, "crashed", f"exit code {code}; restarting in {delay:.1f} s", "warn")
            elif managed.state == "backoff" and now >= managed.restart_at:
                managed.restarts += 1
                self._start(managed, "restarting")

    # ---------------------------------------------------------------- swap

    def _on_status_query(self, key: str, payload: Payload | None, reply: Reply) -> None:
        self.inbox.put(("call", lambda: reply(encode(self._stamp(self.run_status())))))

    def _on_swap_query(self, key: str, payload: Payload | None, reply: Reply) -> None:
        try:
            request = decode("supervisor/swap", payload or b"")
            assert isinstance(request, SwapRequest)
        except WireError as e:
            reply(encode(self._stamp(SwapResult(ok=False, detail=f"bad swap request: {e.reason}"))))
            return
        self.inbox.put(("call", lambda: reply(encode(self._stamp(self.swap(request.actor, request.impl))))))

    def swap(self, name: str, impl: str) -> SwapResult:
        """Start ``impl`` in standby, hand over at a message boundary, then retire the old process."""
        from runtime import registry

        managed = self.actors.get(name)
        if managed is None or managed.state != "running" or name == RECORDER:
            return SwapResult(ok=False, detail=f"actor {name!r} is not running (running: {', '.join(self._running())})")
        try:
            registry.lookup(name, impl)
        except registry.UnknownActor as e:
            return SwapResult(ok=False, detail=str(e))
        old_proc, old_instance, old_impl = managed.proc, managed.instance, managed.spec.impl
        new_spec = LaunchSpec(name, impl, managed.spec.connect, managed.spec.run_dir,
                              self._config_for(name, impl), managed.spec.zenoh_file)
        managed.spec, managed.state = new_spec, "swapping"
        new_instance = managed.next_instance()
        new_proc = processes.spawn(new_spec, new_instance, standby=True)

        def fail(detail: str) -> SwapResult:
            processes.terminate(new_proc)
            managed.spec.impl = old_impl
            managed.state = "running"
            self.event(name, "swapped", f"failed: {detail}", "error")
            return SwapResult(ok=False, detail=detail)

        if not self._wait_standby(name, new_instance, new_proc):
            return fail(f"the {impl} replacement did not become ready")
        replies = self.bus.query(control_key(name, old_instance, "handover"), timeout_s=10.0)
        if not replies:
            return fail("the running instance did not hand over")
        try:
            cut = decode(control_key(name, old_instance, "handover"), replies[0][1])
            assert isinstance(cut, Handover)
        except WireError as e:
            return fail(f"bad handover: {e.reason}")
        # From here the old instance handles nothing more; the new one must take over.
        managed.proc, managed.instance, managed.state = new_proc, new_instance, "running"
        replies = self.bus.query(control_key(name, new_instance, "activate"), encode(cut), timeout_s=10.0)
        ack = decode(control_key(name, new_instance, "activate"), replies[0][1]) if replies else None
        processes.terminate(old_proc)
        if ack is None or not ack.ok:
            detail = ack.detail if ack else "no answer"
            self.event(name, "swapped", f"activation failed: {detail}", "error")
            return SwapResult(ok=False, detail=f"activation failed: {detail}")
        self.event(name, "swapped", f"{old_impl} -> {impl} ({ack.detail})")
        return SwapResult(ok=True, detail=f"{name}: {old_impl} -> {impl}; {ack.detail}")

    def _config_for(self, name: str, impl: str) -> dict:
        """Keep the configured fields that the new implementation's config also has."""
        from runtime import registry

        fields = registry.lookup(name, impl).Config.model_fields
        configured = self.config.actor_config(name, self.config.stages[self.stage.index])
        return {k: v for k, v in configured.items() if k in fields}

    def _wait_standby(self, name: str, instance: str, proc, timeout_s: float = 20.0) -> bool:
        deadline = time.monotonic() + timeout_s
        key = control_key(name, instance, "status")
        while time.monotonic() < deadline and proc.poll() is None:
            for _, payload in self.bus.query(key, timeout_s=1.0):
                try:
                    status = decode(key, payload)
                except WireError:
                    continue
                if isinstance(status, ActorStatus) and status.state == "standby":
                    return True
            time.sleep(0.05)
        return False

    # ---------------------------------------------------------------- status and stop

    def _running(self) -> list[str]:
        return [n for n, m in self.actors.items() if m.state == "running"]

    def run_status(self) -> RunStatus:
        alive = set(self.bus.alive("rt/alive/**")) if self.bus else set()
        return RunStatus(
            run_id=self.run_id,
            stage=self.stage_name,
            uptime_s=time.monotonic() - self.started_at,
            actors=[
                ActorSummary(
                    name=n, impl=m.spec.impl, instance=m.instance, pid=m.proc.pid if m.proc else None,
                    alive=alive_key(n, m.instance) in alive, restarts=m.restarts, state=m.state,
                )
                for n, m in self.actors.items()
            ],
        )

    def _stop_actor(self, name: str) -> None:
        managed = self.actors[name]
        if managed.proc is not None:
            code = processes.terminate(managed.proc)
            self.event(name, "stopped", f"exit code {code}")
        managed.state = "stopped"

    def shutdown(self) -> None:
        """Stop actors in reverse start order, the recorder last so it records every stop."""
        self.stopping.set()
        try:
            for name in reversed(self.order):
                if name != RECORDER and self.actors[name].state in ("running", "backoff", "swapping"):
                    self._stop_actor(name)
            if RECORDER in self.actors and self.actors[RECORDER].state == "running":
                time.sleep(0.2)  # let the last events reach the recorder before it closes the file
                processes.terminate(self.actors[RECORDER].proc, timeout_s=15.0)
                self.actors[RECORDER].state = "stopped"
        finally:
            # Whatever happened above: a session left open with Python callbacks can hang the interpreter's exit.
            try:
                if self.bus:
                    self.bus.close()
            finally:
                if self.session:
                    self.session.close()
                self.stopped.set()

    def shutdown_budget_s(self) -> float:
        """The longest an orderly shutdown may take: each actor's SIGTERM wait and SIGKILL (5 + 2 s), the
        recorder's (15 + 2 s), and 10 s for the sessions to close."""
        others = [n for n in self.actors if n != RECORDER]
        return 7.0 * len(others) + (17.0 if RECORDER in self.actors else 0.0) + 10.0

    def _watch_shutdown(self) -> None:
        """A daemon thread: once stopping, wait the shutdown budget; if shutdown has not finished by then, say
        where every thread is, kill the actors and exit, so that a stop always ends the process."""
        self.stopping.wait()
        budget = self.shutdown_budget_s()
        if self.stopped.wait(budget):
            return
        # os.write and faulthandler: the stuck thread may hold the locks of sys.stdout and sys.stderr.
        os.write(2, f"supervisor: shutdown did not finish within {budget:g} s; killing the actors. Where each "
                    "thread was:\n".encode())
        faulthandler.dump_traceback(file=2, all_threads=True)
        for managed in self.actors.values():
            if managed.proc is not None and managed.proc.poll() is None:
                managed.proc.kill()
        os._exit(3)

    def install_signal_handlers(self) -> None:
        def handler(signum, frame):  # noqa: ARG001
            # Only flags: printing or publishing here could re-enter a stream or a lock the interrupted code
            # holds. The main loop says it when it stops; the watchdog bounds what follows.
            if self.stop_signal is None:
                self.stop_signal = signal.Signals(signum).name
            self.stop_requested.set()
            self.stopping.set()

        threading.Thread(target=self._watch_shutdown, name="shutdown-watchdog", daemon=True).start()
        signal.signal(signal.SIGINT, handler)
        signal.signal(signal.SIGTERM, handler)


def run_supervisor(config: SupervisorConfig, options: Options, on_event: Callable[[str, str], None]) -> Supervisor:
    sup = Supervisor(config, options, on_event)
    sup.install_signal_handlers()
    try:
        sup.start()
        sup.run()
    finally:
        sup.shutdown()
    return sup

