"""An experiment as one object: what it sets in the stage-1 config, which actor reports it, the report's model,
the thesis' numbers, the plot, the terminal lines and the curves it logs to Rerun; and the registry that finds
experiments by name, as :mod:`runtime.registry` finds actors.

A new experiment is one module in :mod:`experiments` with one subclass of :class:`Experiment` decorated with
:func:`register`; every public module of the package is imported on the first lookup. The generic runner
(:mod:`experiments.runner`) knows no experiment by name.
"""

from __future__ import annotations

import importlib
import pkgutil
from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import Any, ClassVar, Generic, TypeVar

from pydantic import BaseModel, ConfigDict, ValidationError


class Report(BaseModel):
    """Base of every report model (and its parts): frozen, no unknown key, every key the plot needs required.

    The actor publishes it as ``ExperimentReport.data_json`` on ``experiment/report/NAME``; the runner validates
    it on arrival and writes it to ``NAME.json`` with the same keys (plus :class:`RunInfo`'s)."""

    model_config = ConfigDict(frozen=True, extra="forbid")


R = TypeVar("R", bound=Report)


class RunInfo(Report):
    """The keys the runner adds to the report in ``NAME.json``."""

    experiment: str
    seed: int
    run_id: str
    recording: str


@dataclass(frozen=True)
class Series:
    """Curves for ``NAME.rrd``: ``values[path][i]`` is logged as a scalar at ``timeline = index[i]``."""

    timeline: str
    index: list[int]
    values: dict[str, list[float]]


class Experiment(ABC, Generic[R]):
    """One of the thesis' experiments. Subclasses set the class attributes and implement :meth:`plot` and
    :meth:`summary`; the rest has defaults."""

    name: ClassVar[str]  #: as in ``baltazar experiment NAME`` and ``experiment/report/NAME``
    description: ClassVar[str]  #: one line
    reporter: ClassVar[str]  #: the actor that publishes the report
    report: ClassVar[type[Report]]  #: the report's model (R)
    figsize: ClassVar[tuple[float, float]] = (7.0, 4.5)  #: inches, of NAME.png
    default_trials: ClassVar[int] = 0  #: ``--trials`` when not given (0: the experiment has no trials)
    config: ClassVar[str] = "stage1"  #: the run config (supervisor/configs/NAME.toml) it starts from
    result_key: ClassVar[str] = ""  #: variant experiments: the key whose first message ends a variant's run
    variant_timeout_s: ClassVar[float] = 600.0  #: variant experiments: the ceiling of one run
    seconds_per_trial: ClassVar[float] = 8.0  #: one-run experiments: the run's ceiling grows by this per trial
    all_stages: ClassVar[bool] = False  #: run every stage of the config with its gates (else the first, no gate)
    #: the runner sets the learner's stop to its ``--samples`` budget (False: the config's own stop rule)
    learner_budget: ClassVar[bool] = True

    def variants(self, trials: int, seed: int = 0) -> list[tuple[str, dict[str, dict[str, Any]]]]:
        """Several runs instead of one: ``(label, actor overrides)`` per run (an override may set ``impl``);
        empty for a one-run experiment (the default). ``seed``: the run's ``--seed``."""
        return []

    def combine(self, results: dict[str, Any]) -> R:
        """Variant experiments: the report from each variant's result message, by label."""
        raise TypeError(f"{self.name} has no variants: it is one run, reported by {self.reporter}")

    def overrides(self, trials: int) -> dict[str, dict[str, Any]]:
        """Actor config values, by actor, set on top of the runner's (seeds, sample budget, no trials)."""
        return {}

    def finished(self, report: R, trials: int) -> bool:
        """Whether ``report`` is the last one the run waits for (an actor may publish several)."""
        return True

    def validate(self, data: Any) -> R:
        """The published report as the model; raises :class:`ReportError` naming the wrong keys."""
        try:
            return self.report.model_validate(data)  # type: ignore[return-value]
        except ValidationError as e:
            errors = e.errors()
            where = "; ".join(f"{'.'.join(str(p) for p in err['loc']) or '(report)'}: {err['msg']}"
                              for err in errors[:3])
            more = f" (+{len(errors) - 3} more)" if len(errors) > 3 else ""
            raise ReportError(f"the {self.reporter}'s {self.name} report does not match {self.report.__name__}: "
                              f"{where}{more}") from None

    @abstractmethod
    def plot(self, fig: Any, report: R) -> None:
        """Draw the thesis-like figure on a matplotlib ``Figure`` (Agg) of size :attr:`figsize`."""

    @abstractmethod
    def summary(self, report: R) -> list[str]:
        """1-6 human lines for the terminal: our numbers against the thesis'."""

    def series(self, report: R) -> Series | None:
        """The report's curves for ``NAME.rrd`` (besides the plot, the report and the summary)."""
        return None


def fmt(value: float | None, spec: str = ".3g") -> str:
    """A number for a summary line; ``n/a`` for None or a non-finite value."""
    return "n/a" if value is None or value != value or abs(value) == float("inf") else format(value, spec)


def pct(value: float | None) -> str:
    """A fraction as a percentage with one decimal; ``n/a`` for None."""
    return "n/a" if value is None or value != value else f"{100 * value:.1f}%"


class ReportError(ValueError):
    """A published report that does not match its experiment's model."""


class UnknownExperiment(LookupError):
    pass


_EXPERIMENTS: dict[str, Experiment] = {}
_loaded = False

E = TypeVar("E", bound=type[Experiment])


def register(cls: E) -> E:
    """Class decorator: register one instance of ``cls`` under ``cls.name``."""
    if cls.name in _EXPERIMENTS and type(_EXPERIMENTS[cls.name]) is not cls:
        raise ValueError(f"experiment {cls.name!r} is already registered")
    _EXPERIMENTS[cls.name] = cls()
    return cls


def _load() -> None:
    global _loaded
    if _loaded:
        return
    _loaded = True
    package = importlib.import_module("experiments")
    for module in pkgutil.iter_modules(package.__path__):
        if not module.name.startswith("_"):
            importlib.import_module(f"experiments.{module.name}")


def names() -> list[str]:
    """The registered experiments' names, in the order of their modules' names."""
    _load()
    return list(_EXPERIMENTS)


def lookup(name: str) -> Experiment:
    _load()
    if name not in _EXPERIMENTS:
        raise UnknownExperiment(f"unknown experiment {name!r}; known: {', '.join(_EXPERIMENTS) or 'none'}")
    return _EXPERIMENTS[name]
