"""The ``baltazar`` command line: run | status | swap | view | actor | bench.

The only module (with the benchmark entry points) that reads argv and the environment.
Errors in arguments or config print one readable line and exit with status 2.
"""

from __future__ import annotations

import json
import logging
import sys
import time
from pathlib import Path
from typing import TYPE_CHECKING, Annotated

import typer
from rich.console import Console, Group
from rich.table import Table

if TYPE_CHECKING:
    from supervisor.config import SupervisorConfig

app = typer.Typer(
    add_completion=False, no_args_is_help=True, pretty_exceptions_enable=False, rich_markup_mode=None,
    help="Baltazar: a simulated humanoid robot that develops from body learning to imitation.",
)
bench_app = typer.Typer(no_args_is_help=True, help="Benchmarks that print figures and ratios against a baseline.")
app.add_typer(bench_app, name="bench")

console = Console(stderr=True, soft_wrap=True)  # soft wrap: log lines stay whole when piped
DEFAULT_CONNECT = "tcp/127.0.0.1:7447"
PROGRESS_EVERY_S = 10.0  # a progress line this often when the console is no terminal (no live display)


def _progress_every() -> float | None:
    return None if console.is_terminal else PROGRESS_EVERY_S


class UserError(Exception):
    """Shown as one line, exit status 2."""


ConnectOpt = Annotated[str, typer.Option("--connect", help="Zenoh endpoint of the supervisor's router.")]
ZenohFileOpt = Annotated[Path | None, typer.Option("--zenoh-config", help="Zenoh JSON5 file (TLS, auth, ACL).")]


@app.command()
def run(
    config: Annotated[Path, typer.Option(help="Run config (TOML); a bare name picks a shipped one.")] = Path("stage1"),
    duration: Annotated[float | None, typer.Option(help="Seconds to run; 0 = until Ctrl-C. Default: config.")] = None,
    port: Annotated[int | None, typer.Option(help="Router port on 127.0.0.1 (default: config, 7447).")] = None,
    listen: Annotated[str | None, typer.Option(help="Router endpoint, e.g. tls/0.0.0.0:7447.")] = None,
    zenoh_config: ZenohFileOpt = None,
    actor_zenoh_config: Annotated[Path | None, typer.Option(help="Zenoh JSON5 file for the actors' sessions.")] = None,
    serve: Annotated[bool, typer.Option(help="Also serve the recording over gRPC for a live viewer.")] = False,
    run_id: Annotated[str | None, typer.Option(help="Name of this run (default: date-time-random).")] = None,
    resume: Annotated[str | None, typer.Option(
        help="A finished run's id: start in the stage it ended in (or --start-at-stage), from its actors' "
             "checkpoints (what they learned), e.g. stage 2 from a stage-1 run.")] = None,
    start_at_stage: Annotated[str | None, typer.Option(
        metavar="<stage>",
        help="Enter this stage of the config first: with --resume, instead of the one the run ended in (its actors "
             "still start from the run's checkpoints); without, a fresh run from that stage (its actors start "
             "knowing nothing).")] = None,
    stop_at_stage: Annotated[str | None, typer.Option(
        metavar="<stage>",
        help="End the run when it enters this stage of the config (default: the config's run.stop_at_stage).")] = None,
) -> None:
    """Start the router, the recorder and the stage's actors; advance stages as metrics allow."""
    from supervisor.config import load_config
    from supervisor.supervisor import Options, Supervisor

    cfg = run_config(load_config(config), port=port, stop_at_stage=stop_at_stage, start_at_stage=start_at_stage)
    for f in (zenoh_config, actor_zenoh_config):
        if f is not None and not f.exists():
            raise UserError(f"Zenoh config file {f} does not exist")
    options = Options(listen=listen, zenoh_file=zenoh_config, actor_zenoh_file=actor_zenoh_config or zenoh_config,
                      serve=serve, run_id=run_id, duration_s=duration, progress_every_s=_progress_every(),
                      resume=resume, start_at_stage=start_at_stage)
    styles = {"stage": "bold cyan", "warn": "yellow", "error": "bold red", "info": "dim", "progress": "default"}

    def on_event(level: str, text: str) -> None:
        console.print(f"[{styles.get(level, '')}]{time.strftime('%H:%M:%S')} {text}[/]", highlight=False)

    sup = Supervisor(cfg, options, on_event)
    sup.install_signal_handlers()
    from rich.live import Live

    try:
        sup.start()
        recording = f"recording to {sup.out_dir / (sup.run_id + '.rrd')}" if cfg.run.record else "not recording"
        console.print(f"run [bold]{sup.run_id}[/]: router on {sup.listen}, {recording}"
                      + (" (serving gRPC)" if serve and cfg.run.record else ""))
        with Live(get_renderable=lambda: _progress(sup), console=console, refresh_per_second=2,
                  transient=True, redirect_stderr=False):
            sup.run()
    finally:
        sup.shutdown()
    gave_up = [n for n, m in sup.actors.items() if m.state == "gave_up"]
    console.print(f"run {sup.run_id} ended in stage [bold]{sup.stage_name}[/]"
                  + (f"; recording {sup.out_dir / (sup.run_id + '.rrd')}" if cfg.run.record else ""))
    if gave_up:
        raise UserError(f"gave up on {', '.join(gave_up)} after repeated crashes; logs in {sup.run_dir / 'logs'}")


def run_config(cfg: SupervisorConfig, *, port: int | None = None, stop_at_stage: str | None = None,
               start_at_stage: str | None = None) -> SupervisorConfig:
    """The config ``baltazar run`` builds its supervisor with: ``cfg`` with the command line's overrides. Raises
    :class:`UserError` or :class:`~supervisor.config.ConfigError` in one line (a stage name that is not one of the
    config's lists them)."""
    from supervisor.config import stage_index, with_run

    if port is not None:
        cfg = cfg.model_copy(update={"run": cfg.run.model_copy(update={"port": port})})
    if not 1 <= cfg.run.port <= 65535:
        raise UserError(f"--port must be in 1..65535, not {cfg.run.port}")
    if stop_at_stage is not None:
        stage_index(cfg, stop_at_stage, "--stop-at-stage")
        cfg = with_run(cfg, stop_at_stage=stop_at_stage)
    if start_at_stage is not None:
        start, stop = stage_index(cfg, start_at_stage, "--start-at-stage"), cfg.run.stop_at_stage
        if stop is not None and start > stage_index(cfg, stop):
            raise UserError(f"--start-at-stage {start_at_stage!r} comes after the stage the run stops at, {stop!r}: "
                            "it would never stop there; choose a later one with --stop-at-stage")
    return cfg


def _progress(sup) -> Group:
    table = Table(box=None, pad_edge=False)
    for col in ("actor", "impl", "state", "restarts"):
        table.add_column(col)
    for name, m in list(sup.actors.items()):
        table.add_row(name, m.spec.impl, m.state, str(m.restarts))
    gate = [c.metric for c in sup.config.stages[sup.stage.index].advance]
    keys = [k for k in gate if k in sup.metrics] + [k for k in sup.metrics if k not in gate]
    metrics = "  ".join(f"{k.removeprefix('metrics/')}={sup.metrics[k]:.4g}" for k in keys[:8])
    elapsed = time.monotonic() - sup.started_at
    return Group(f"[bold]stage {sup.stage_name}[/]  {elapsed:5.1f} s  {metrics}", table)


def _client(connect: str, zenoh_config: Path | None):
    import zenoh

    from runtime.zenoh_config import client_config
    from runtime.zenoh_transport import ZenohTransport

    try:
        return ZenohTransport(client_config([connect], zenoh_config))
    except zenoh.ZError as e:
        raise UserError(f"cannot reach a supervisor at {connect}: {str(e).split(' at ')[0]}") from None


@app.command()
def status(
    connect: ConnectOpt = DEFAULT_CONNECT,
    zenoh_config: ZenohFileOpt = None,
    as_json: Annotated[bool, typer.Option("--json", help="Print JSON.")] = False,
) -> None:
    """Show the live actors, their implementations and counters, and the current stage."""
    import schemas.all  # noqa: F401
    from schemas.wire import decode

    bus = _client(connect, zenoh_config)
    try:
        replies = bus.query("supervisor/status", timeout_s=3.0)
        if not replies:
            raise UserError(f"no supervisor answered at {connect}; is `baltazar run` running?")
        run_status = decode("supervisor/status", replies[0][1])
        per_actor = {}
        for key, payload in bus.query("rt/control/*/*/status", timeout_s=2.0):
            s = decode(key, payload)
            per_actor[(s.name, s.instance)] = s
    finally:
        bus.close()
    if as_json:
        print(json.dumps({"run": run_status.model_dump(mode="json"),
                          "actors": [s.model_dump(mode="json") for s in per_actor.values()]}))
        return
    out = Console(width=None if sys.stdout.isatty() else 160)
    out.print(f"run [bold]{run_status.run_id}[/]  stage [bold cyan]{run_status.stage}[/]  "
              f"up {run_status.uptime_s:.0f} s")
    table = Table("actor", "impl", "instance", "state", "alive", "restarts", "uptime s", "in", "out", "rejected",
                  "errors")
    for a in run_status.actors:
        s = per_actor.get((a.name, a.instance))
        c = s.counters if s else None
        table.add_row(a.name, a.impl, a.instance, s.state if s else a.state, "yes" if a.alive else "no",
                      str(a.restarts), f"{s.uptime_s:.0f}" if s else "-",
                      *(str(v) for v in ((c.messages_in, c.messages_out, c.rejected, c.handler_errors) if c
                                         else ("-",) * 4)))
    out.print(table)


@app.command()
def swap(
    actor: Annotated[str, typer.Argument(help="Actor to replace, e.g. worker.")],
    impl: Annotated[str, typer.Option("--impl", help="Implementation to swap in.")],
    connect: ConnectOpt = DEFAULT_CONNECT,
    zenoh_config: ZenohFileOpt = None,
) -> None:
    """Replace a running actor's implementation without losing or repeating an input."""
    import schemas.all  # noqa: F401
    from schemas.base import Header
    from schemas.supervisor import SwapRequest
    from schemas.wire import decode, encode

    bus = _client(connect, zenoh_config)
    try:
        request = SwapRequest(actor=actor, impl=impl).stamped(Header(seq=1, source="cli"))
        replies = bus.query("supervisor/swap", encode(request), timeout_s=70.0)
    finally:
        bus.close()
    if not replies:
        raise UserError(f"no supervisor answered at {connect}; is `baltazar run` running?")
    result = decode("supervisor/swap/result", replies[0][1])
    if not result.ok:
        raise UserError(f"swap failed: {result.detail}")
    Console().print(f"swapped {result.detail}")


@app.command()
def view(
    rrd: Annotated[Path | None, typer.Argument(help="Recording to open (default: the newest).")] = None,
    out_dir: Annotated[Path, typer.Option(help="Where recordings are.")] = Path("recordings"),
) -> None:
    """Open the Rerun viewer on a recording."""
    from supervisor.view import open_viewer

    try:
        code = open_viewer(rrd, out_dir)
    except ValueError as e:
        raise UserError(str(e)) from None
    if code:
        raise typer.Exit(code)


@app.command()
def actor(
    name: Annotated[str, typer.Argument(help="Actor name, e.g. worker.")],
    impl: Annotated[str | None, typer.Option(help="Implementation (default: the actor's default).")] = None,
    connect: ConnectOpt = DEFAULT_CONNECT,
    instance: Annotated[str | None, typer.Option(help="Instance id (default: impl-pid).")] = None,
    standby: Annotated[bool, typer.Option(help="Buffer inputs until activated by a swap hand-over.")] = False,
    config_json: Annotated[str | None, typer.Option(help="The actor's config as JSON.")] = None,
    checkpoint_dir: Annotated[Path | None, typer.Option(help="Where to keep the actor's checkpoint.")] = None,
    zenoh_config: ZenohFileOpt = None,
) -> None:
    """Run one actor in this process (the supervisor starts these; also for other machines)."""
    import os

    import zenoh
    from pydantic import ValidationError

    import schemas.all  # noqa: F401
    from runtime.process import run_actor_process
    from runtime.registry import UnknownActor

    logging.basicConfig(level=logging.INFO, format=f"%(asctime)s %(levelname)s {name}: %(message)s")
    try:
        run_actor_process(name, impl, [connect], instance=instance or f"{impl or 'default'}-{os.getpid()}",
                          standby=standby, config_json=config_json, checkpoint_dir=checkpoint_dir,
                          zenoh_file=zenoh_config)
    except UnknownActor as e:
        raise UserError(str(e)) from None
    except ValidationError as e:
        err = e.errors()[0]
        raise UserError(f"bad config for {name}: {'.'.join(map(str, err['loc']))}: {err['msg']}") from None
    except json.JSONDecodeError as e:
        raise UserError(f"--config-json is not JSON: {e}") from None
    except zenoh.ZError as e:
        raise UserError(f"cannot connect to {connect}: {str(e).split(' at ')[0]}") from None


@bench_app.command("transport")
def bench_transport(as_json: Annotated[bool, typer.Option("--json", help="Print one JSON object.")] = False) -> None:
    """Latency and image rate between two actor processes through the router, against raw TCP."""
    from benches import transport as bench

    bench.run(as_json)


@bench_app.command("body")
def bench_body(
    as_json: Annotated[bool, typer.Option("--json", help="Print one JSON object.")] = False,
    repeat: Annotated[int, typer.Option(min=1, help="Runs; every figure is the median.")] = 1,
) -> None:
    """Physics steps/s and stereo fps of the body actor over Zenoh, against bare SAPIEN on the same scene."""
    from benches import body as bench

    bench.run(as_json, repeat=repeat)


@app.command()
def experiment(
    name: Annotated[str, typer.Argument(help="e.g. table-2.1, fig-2.7, fig-2.8 (an unknown name lists them all)")],
    seed: Annotated[int, typer.Option(help="Seed of the world, the babbling and the trials.")] = 0,
    samples: Annotated[int, typer.Option(min=10, help="Babbling samples the learner trains on.")] = 2000,
    trials: Annotated[int | None, typer.Option(min=1, help="Trials (default: the experiment's; fig-2.8 3).")] = None,
    out: Annotated[Path, typer.Option(help="Folder for NAME.json, NAME.png, NAME.rrd and the run.")] = Path("results"),
    port: Annotated[int | None, typer.Option(help="Router port on 127.0.0.1 (default: config, 7447).")] = None,
    config: Annotated[Path | None, typer.Option(
        help="Config the experiment starts from (default: the experiment's: stage1, or servo for fig-2.1x).")] = None,
) -> None:
    """Run one of the thesis' chapter-2 experiments through the real actors in lockstep."""
    from experiments.base import UnknownExperiment, lookup
    from experiments.runner import ExperimentError, run_experiment

    try:
        lookup(name)
    except UnknownExperiment as e:
        raise UserError(str(e)) from None
    styles = {"stage": "bold cyan", "warn": "yellow", "error": "bold red", "info": "dim", "progress": "default"}

    def on_event(level: str, text: str) -> None:
        if level != "info" or text.startswith("experiment"):
            console.print(f"[{styles.get(level, '')}]{time.strftime('%H:%M:%S')} {text}[/]", highlight=False)

    try:
        result = run_experiment(name, seed=seed, samples=samples, trials=trials, out=out, port=port, config=config,
                                progress_every_s=_progress_every(), on_event=on_event)
    except ExperimentError as e:
        raise UserError(str(e)) from None
    for line in result.experiment.summary(result.report):
        console.print(line, highlight=False)
    console.print("wrote " + ", ".join(str(p) for p in result.paths) + f"; the run: {result.run.recording}")


@bench_app.command("learner")
def bench_learner(
    as_json: Annotated[bool, typer.Option("--json", help="Print one JSON object.")] = False,
    repeat: Annotated[int, typer.Option(min=1, help="Runs; every figure is the median.")] = 3,
    seconds: Annotated[float, typer.Option(min=5, help="Measured window of each pipeline run [s].")] = 40.0,
    samples: Annotated[int, typer.Option(min=5, help="LWR samples timed per kernel count.")] = 200,
    kernels: Annotated[list[int] | None, typer.Option(help="Kernel counts (repeat the option).")] = None,
    port: Annotated[int | None, typer.Option(help="Router port (default: a free one).")] = None,
    pipeline: Annotated[bool, typer.Option(help="Also measure body, eyes, babbler and learner.")] = True,
) -> None:
    """LWR update/predict cost per sample against the number of kernels, and babbling samples/s through the
    whole pipeline (body, eyes, babbler, learner) in lockstep against body and eyes alone."""
    from benches import learner as bench

    bench.run(as_json, samples=samples, kernels=kernels or list(bench.KERNELS), repeat=repeat, seconds=seconds,
              port=port, pipeline=pipeline)


@bench_app.command("servo")
def bench_servo(
    as_json: Annotated[bool, typer.Option("--json", help="Print one JSON object.")] = False,
    repeat: Annotated[int, typer.Option(min=1, help="Repeats of the law timings and closed-loop runs; medians.")] = 3,
    seconds: Annotated[float, typer.Option(min=2, help="Measured window of each closed-loop run [s].")] = 15.0,
    iterations: Annotated[int, typer.Option(min=10, help="Iterations timed per repeat and stack size.")] = 300,
    port: Annotated[int | None, typer.Option(help="Router port (default: a free one).")] = None,
    loop: Annotated[bool, typer.Option(help="Also measure body + servo in lockstep against body + eyes.")] = True,
) -> None:
    """Control-law cost per iteration for stacks of 1 to 4 tasks (with detection, features and Broyden updates)
    against numpy's pinv, and closed-loop servo ticks/s in lockstep against body and eyes alone."""
    from benches import servo as bench

    bench.run(as_json, iterations=iterations, repeat=repeat, seconds=seconds, port=port, loop=loop)


def main(argv: list[str] | None = None) -> int:
    from supervisor.config import ConfigError
    from supervisor.supervisor import SupervisorError

    try:
        code = app(args=argv, standalone_mode=False, prog_name="baltazar")
    except typer.Abort:
        return 130
    except (UserError, ConfigError, SupervisorError) as e:
        print(f"baltazar: error: {e}", file=sys.stderr)
        return 2
    except Exception as e:
        # Typer vendors click: its usage errors are recognised by shape, not by a private import.
        if type(e).__name__ == "NoArgsIsHelpError":  # bare `baltazar` or `baltazar bench`: show the help
            print(e.format_message(), file=sys.stderr)
            return 2
        if hasattr(e, "format_message") and hasattr(e, "exit_code"):
            print(f"baltazar: error: {e.format_message()} (see --help)", file=sys.stderr)
            return 2
        raise
    return code if isinstance(code, int) else 0


if __name__ == "__main__":
    sys.exit(main())
