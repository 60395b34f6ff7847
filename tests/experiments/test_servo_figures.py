"""Section 2.4.4's experiments on synthetic servo episodes: what they measure (perturbation, recovery, condition
numbers), their variants over the servo config, and their plots."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from experiments.base import lookup
from experiments.outputs import write_outputs
from experiments.runner import experiment_config
from experiments.servo_episodes import perturbations
from schemas.servo import Outcome, ServoEpisode, ServoLaw
from supervisor.config import load_config
from tests.experiments.conftest import assert_png


def episode(impl: str = "broyden", tasks: tuple[str, ...] = ("centering", "orientation"), *,
            starts: tuple[int, ...] = (0, 40), bump: float = 6.0, n: int = 100,
            law: ServoLaw = ServoLaw.SEQUENCING, outcome: Outcome = Outcome.CONVERGED) -> ServoEpisode:
    """Centering decays from 50 px; when each later task joins it bumps up by ``bump`` px and decays again."""
    it = np.arange(n)
    e1 = 50.0 * np.exp(-it / 8.0)
    for s in starts[1:]:
        e1 = e1 + np.where(it >= s, bump * (it - s) / 3.0 * np.exp(-(it - s) / 3.0) * np.e, 0.0)
    rows = [[float(e1[i])] + [0.1 * np.exp(-max(0, i - s) / 10.0) for s in starts[1:]] for i in it]
    return ServoEpisode(impl=impl, law=law, tasks=list(tasks), outcome=outcome, explore_motions=250, iterations=n,
                        task_start=list(starts), errors=rows, centering_px=[[r[0], 0.0] for r in rows],
                        condition_active=[10.0] * n, condition_all=list(np.linspace(10, 100, n)),
                        condition_all_equilibrated=list(np.linspace(2, 5, n)))


def test_the_perturbation_is_the_peak_after_a_task_joins_and_the_recovery_counts_from_its_start() -> None:
    (p,) = perturbations(episode(bump=6.0))
    assert p.task == "orientation" and p.start == 40
    assert p.max_px == pytest.approx(6.0, abs=0.5)  # the bump peaks 3 iterations after the start
    assert 3 < p.recovery_iterations < 15  # back under 2 px after the peak
    (small,) = perturbations(episode(bump=1.0))
    assert small.recovery_iterations == 0  # never left the 2 px band


def test_a_perturbation_that_never_recovers_has_no_recovery() -> None:
    ep = episode(bump=6.0)
    rows = [r if i < 40 else [5.0, r[1]] for i, r in enumerate(ep.errors)]
    (p,) = perturbations(ep.model_copy(update={"errors": rows}))
    assert p.max_px == 5.0 and p.recovery_iterations is None


def test_one_perturbation_per_added_task_with_mean_and_max() -> None:
    ep = episode(tasks=("centering", "zoom", "orientation", "perspective"), starts=(0, 30, 60, 90), n=120)
    ps = perturbations(ep)
    assert [p.task for p in ps] == ["zoom", "orientation", "perspective"]
    assert all(p.mean_px < p.max_px for p in ps)


@pytest.mark.parametrize("name", ["fig-2.11", "fig-2.13", "fig-2.14"])
def test_each_servo_experiment_runs_the_servo_config_once_per_variant(name: str, tmp_path: Path) -> None:
    exp = lookup(name)
    base = load_config(Path(exp.config))
    variants = exp.variants(0)
    assert len(variants) >= 2
    for _label, overrides in variants:
        cfg = experiment_config(base, exp, seed=3, samples=0, trials=None, out=tmp_path, extra=overrides)
        servo = cfg.actors["servo"]
        assert servo.impl == overrides["servo"]["impl"]
        assert servo.config["seed"] == 3 and cfg.actors["body"].config["seed"] == 3
        assert set(servo.config) - {"seed"} == set(overrides["servo"]) - {"impl"}
        assert "impl" not in servo.config and servo.config["tasks"] == overrides["servo"]["tasks"]


def test_fig_2_11_reports_each_estimator(tmp_path: Path) -> None:
    exp = lookup("fig-2.11")
    results = {label: episode(impl=o["servo"]["impl"], bump=3.0 + i) for i, (label, o) in enumerate(exp.variants(0))}
    report = exp.combine(results)
    assert set(report.estimators) == {"broyden", "correlation", "direct-inverse", "offline", "analytic"}
    assert report.estimators["broyden"].perturbation_px == pytest.approx(3.0, abs=0.5)
    assert report.estimators["analytic"].perturbation_px == pytest.approx(7.0, abs=0.5)
    assert all(r.converged for r in report.estimators.values())
    json_path, png, rrd = write_outputs(exp, report, tmp_path)
    assert_png(png)
    assert rrd.stat().st_size > 1000
    assert '"perturbation_px"' in json_path.read_text() and '"recovery_iterations"' in json_path.read_text()


def test_fig_2_13_reports_per_added_task(tmp_path: Path) -> None:
    exp = lookup("fig-2.13")
    tasks = ("centering", "zoom", "orientation", "perspective")
    results = {"analytic": episode("analytic", tasks, starts=(0, 30, 60, 90), n=120, bump=8.0),
               "correlation": episode("correlation", tasks, starts=(0, 30, 60, 90), n=120, bump=2.0,
                                      outcome=Outcome.UNREACHABLE)}
    report = exp.combine(results)
    a, c = report.estimators["analytic"], report.estimators["correlation"]
    assert len(a.perturbation_mean_px) == len(a.perturbation_max_px) == 3
    assert max(a.perturbation_max_px) > max(c.perturbation_max_px)
    assert a.converged and not c.converged
    assert_png(write_outputs(exp, report, tmp_path)[1])


def test_fig_2_14_reports_condition_numbers_per_law(tmp_path: Path) -> None:
    exp = lookup("fig-2.14")
    tasks = ("centering", "zoom", "orientation", "perspective")
    results = {law: episode("broyden", tasks, starts=(0, 0, 0, 0), law=ServoLaw(law), n=50 + 10 * i)
               for i, law in enumerate(("sequencing", "all_at_once", "full_task"))}
    report = exp.combine(results)
    assert len(report.condition_number.sequencing) == 50 and len(report.condition_number.full_task) == 70
    assert report.laws["full_task"].condition_max == pytest.approx(100.0)
    assert report.laws["full_task"].equilibrated_max == pytest.approx(5.0)
    assert len(report.condition_number_equilibrated.all_at_once) == 60
    assert_png(write_outputs(exp, report, tmp_path)[1])


@pytest.mark.parametrize("name", ["fig-2.11", "fig-2.13", "fig-2.14"])
def test_the_stored_results_have_the_issue_s_keys(name: str) -> None:
    import json

    from tests.experiments.conftest import RESULTS, stored

    report = stored(name)  # validates docs/results/NAME.json against the experiment's model
    data = json.loads((RESULTS / f"{name}.json").read_text())
    if name == "fig-2.14":
        assert set(data["condition_number"]) == {"sequencing", "all_at_once", "full_task"}
        assert all(len(v) > 10 for v in data["condition_number"].values())
    else:
        keys = {"fig-2.11": {"perturbation_px", "recovery_iterations", "converged"},
                "fig-2.13": {"perturbation_mean_px", "perturbation_max_px", "converged"}}[name]
        assert all(keys <= set(r) for r in data["estimators"].values())
    assert report is not None
    assert (RESULTS / f"{name}.png").stat().st_size > 2000
