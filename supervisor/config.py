"""Run configuration: actors, restart policy and the developmental stages, from a TOML file.

Example (``supervisor/configs/demo.toml``)::

    [actors.worker]
    impl = "double"
    [[stages]]
    name = "warm-up"
    actors = ["counter", "worker"]
    advance = [{ metric = "metrics/worker/handled", op = ">=", threshold = 40 }]
"""

from __future__ import annotations

import tomllib
from pathlib import Path
from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

from runtime import registry

CONFIG_DIR = Path(__file__).parent / "configs"


class ConfigError(ValueError):
    """A bad config, explained in one line."""


class _Strict(BaseModel):
    model_config = ConfigDict(frozen=True, extra="forbid")


class ActorSpec(_Strict):
    impl: str | None = None
    config: dict[str, Any] = Field(default_factory=dict)


class Condition(_Strict):
    """``metric`` is a metric key such as ``metrics/worker/handled``; its latest value is compared."""

    metric: str
    op: Literal[">=", ">", "<=", "<"] = ">="
    threshold: float


class StageActor(_Strict):
    """How one actor runs from one stage on, over its ``[actors]`` entry (``[stages.configure.NAME]``).

    The fields hold from this stage on (:meth:`SupervisorConfig.actor_config`). Entering a stage, a running actor
    whose config changes there (or that is ``fresh``) is restarted with it: from its checkpoint, so that what it
    learned goes on, unless ``fresh``: then it starts anew (a new scene for the body; maps learned over another
    range), its checkpoint kept beside as ``NAME.before-STAGE.ckpt``."""

    config: dict[str, Any] = Field(default_factory=dict, description="fields over the actor's run-wide config")
    fresh: bool = Field(False, description="start without the checkpoint (kept aside), not resume from it")


class StageSpec(_Strict):
    name: str
    actors: list[str]
    participants: list[str] = Field(default_factory=list, description="actors the lockstep clock waits for")
    advance: list[Condition] = Field(default_factory=list, description="all must hold to advance")
    done_when: list[Condition] = Field(default_factory=list,
                                       description="the stage's protocol is over when all of these hold (e.g. its "
                                                   "trials are done): if its gate has not passed by then, the run "
                                                   "ends, saying which conditions failed")
    configure: dict[str, StageActor] = Field(default_factory=dict,
                                             description="per actor of this stage: fields over its config from "
                                                         "this stage on, or a fresh start (StageActor)")


class RestartPolicy(_Strict):
    max_failures: int = Field(3, ge=1, description="give up after this many crashes within window_s")
    window_s: float = Field(60.0, gt=0)
    backoff_initial_s: float = Field(0.5, ge=0)
    backoff_max_s: float = Field(8.0, ge=0)


class RunSpec(_Strict):
    duration_s: float = Field(0.0, ge=0, description="0 runs until Ctrl-C")
    port: int = Field(7447, ge=1, le=65535)
    out_dir: Path = Path("recordings")
    record: bool = True
    grpc_port: int = Field(9876, ge=1, le=65535, description="gRPC port of `run --serve` for a live viewer")
    stop_at_stage: str | None = Field(None, description="end the run when this stage is entered")
    stop_on: list[Condition] = Field(default_factory=list,
                                     description="end the run when all of these hold (e.g. a protocol is done)")
    linger_s: float = Field(2.0, ge=0, description="after stop_at_stage: time left for the last messages")
    recorder: dict[str, Any] = Field(default_factory=dict,
                                     description="recorder options, e.g. { eye_every = 2, exclude = ['bench/**'] }")


class SupervisorConfig(_Strict):
    run: RunSpec = RunSpec()
    restart: RestartPolicy = RestartPolicy()
    actors: dict[str, ActorSpec]
    stages: list[StageSpec] = Field(min_length=1)

    @model_validator(mode="after")
    def _consistent(self) -> SupervisorConfig:
        names = [s.name for s in self.stages]
        if len(set(names)) != len(names):
            raise ValueError(f"stage names repeat: {names}")
        if self.run.stop_at_stage is not None and self.run.stop_at_stage not in names:
            raise ValueError(f"run.stop_at_stage {self.run.stop_at_stage!r} is not a stage: {names}")
        for stage in self.stages:
            for actor in stage.actors:
                if actor not in self.actors:
                    raise ValueError(f"stage {stage.name!r} runs actor {actor!r}, which [actors] does not declare")
            for actor in stage.participants:
                if actor not in stage.actors:
                    raise ValueError(f"stage {stage.name!r} waits for participant {actor!r}, which it does not run")
            for actor in stage.configure:
                if actor not in stage.actors:
                    raise ValueError(f"stage {stage.name!r} configures actor {actor!r}, which it does not run")
        return self

    def actor_config(self, name: str, stage: StageSpec) -> dict[str, Any]:
        """Actor ``name``'s config in ``stage``: its ``[actors]`` config with the fields of every stage's
        ``configure`` up to this one over it, in order (what a stage changes holds from then on: the robot taken to
        another room stays there)."""
        config = dict(self.actors[name].config) if name in self.actors else {}
        for s in self.stages:
            if name in s.configure:
                config.update(s.configure[name].config)
            if s.name == stage.name:
                break
        return config


def _first_error(e: ValidationError, prefix: str = "") -> str:
    """pydantic's first complaint as ``where: what`` on one line."""
    err = e.errors()[0]
    where = (prefix + ".".join(str(p) for p in err["loc"])).rstrip(".")  # a model-level error has no loc
    return f"{where}: {err['msg']}" if where else err["msg"]


def parse_config(data: dict[str, Any], source: str = "config") -> SupervisorConfig:
    try:
        config = SupervisorConfig.model_validate(data)
    except ValidationError as e:
        raise ConfigError(f"{source}: {_first_error(e)}") from None
    try:
        # run_id, out_dir and serve come from the run itself; the rest is checked against the recorder.
        registry.lookup("recorder").Config.model_validate({"run_id": "check", **config.run.recorder})
    except ValidationError as e:
        raise ConfigError(f"{source}: {_first_error(e, 'run.recorder.')}") from None
    for name, spec in config.actors.items():
        try:
            cls = registry.lookup(name, spec.impl)
            cls.Config.model_validate(spec.config)
        except registry.UnknownActor as e:
            raise ConfigError(f"{source}: {e}") from None
        except ValidationError as e:
            raise ConfigError(f"{source}: {_first_error(e, f'actors.{name}.config.')}") from None
    for stage in config.stages:
        for name in stage.configure:
            try:
                registry.lookup(name, config.actors[name].impl).Config.model_validate(
                    config.actor_config(name, stage))
            except ValidationError as e:
                raise ConfigError(f"{source}: {_first_error(e, f'stages.{stage.name}.configure.{name}.config.')}"
                                  ) from None
    return config


def stage_index(config: SupervisorConfig, name: str, what: str = "stage") -> int:
    """Where stage ``name`` is in ``config.stages``; a :class:`ConfigError` naming ``what`` (say, the command-line
    option that gave the name) and every stage when the config has no such stage."""
    names = [s.name for s in config.stages]
    if name not in names:
        raise ConfigError(f"{what} {name!r} is not a stage of this config; its stages: {', '.join(names)}")
    return names.index(name)


def with_run(config: SupervisorConfig, **updates: Any) -> SupervisorConfig:
    """``config`` with some ``[run]`` fields replaced (the command line's overrides, e.g. ``stop_at_stage``),
    checked again by the model as a loaded config is (a ``stop_at_stage`` must be a stage): a bad value is a
    :class:`ConfigError` in one line."""
    try:
        return SupervisorConfig.model_validate({**config.model_dump(), "run": {**config.run.model_dump(), **updates}})
    except ValidationError as e:
        raise ConfigError(f"config: {_first_error(e)}") from None


def load_config(path: Path) -> SupervisorConfig:
    """Read a TOML config; a name without a folder is looked up among the shipped configs."""
    if not path.exists() and path.parent == Path(".") and (CONFIG_DIR / f"{path.stem}.toml").exists():
        path = CONFIG_DIR / f"{path.stem}.toml"
    try:
        data = tomllib.loads(path.read_text())
    except FileNotFoundError:
        raise ConfigError(f"config file {path} does not exist") from None
    except tomllib.TOMLDecodeError as e:
        raise ConfigError(f"{path}: not valid TOML: {e}") from None
    return parse_config(data, str(path))
