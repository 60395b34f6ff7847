"""Run config: the shipped demo loads; every mistake is a ConfigError in one line that names the field."""

from __future__ import annotations

from pathlib import Path

import pytest

from supervisor.config import CONFIG_DIR, ConfigError, SupervisorConfig, load_config, parse_config

TWO = 'name = "two"\nactors = ["counter"]'
GOOD = """
[run]
duration_s = 5
port = 7500

[actors.counter]
config = { period_s = 0.01 }

[actors.worker]
impl = "square"

[[stages]]
name = "one"
actors = ["counter", "worker"]
advance = [{ metric = "metrics/worker/handled", op = ">", threshold = 3 }]

[[stages]]
name = "two"
actors = ["counter"]
"""


def write(tmp_path: Path, text: str, name: str = "run.toml") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


def config_error(path: Path, *words: str) -> str:
    with pytest.raises(ConfigError) as info:
        load_config(path)
    message = str(info.value)
    assert "\n" not in message, message
    for word in words:
        assert word in message, f"{word!r} not in {message!r}"
    return message


def test_shipped_demo_loads() -> None:
    cfg = load_config(CONFIG_DIR / "demo.toml")
    assert isinstance(cfg, SupervisorConfig)
    assert [s.name for s in cfg.stages] == ["warm-up", "practice", "mastery"]
    assert set(cfg.actors) == {"counter", "worker"}
    assert cfg.actors["worker"].impl == "double"
    assert cfg.stages[0].advance[0].metric == "metrics/worker/handled"
    assert cfg.stages[-1].advance == []
    assert cfg.run.port == 7447


def test_bare_name_picks_a_shipped_config(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(tmp_path)
    assert load_config(Path("demo")) == load_config(CONFIG_DIR / "demo.toml")


def test_every_shipped_config_loads() -> None:
    paths = sorted(CONFIG_DIR.glob("*.toml"))
    assert paths
    for path in paths:
        load_config(path)


def test_good_config(tmp_path: Path) -> None:
    cfg = load_config(write(tmp_path, GOOD))
    assert cfg.run.duration_s == 5 and cfg.run.port == 7500
    assert cfg.actors["counter"].impl is None and cfg.actors["counter"].config == {"period_s": 0.01}
    assert cfg.stages[0].advance[0].op == ">" and cfg.stages[0].advance[0].threshold == 3.0
    assert cfg.restart.max_failures == 3  # defaults fill what the file leaves out


def test_config_is_frozen(tmp_path: Path) -> None:
    cfg = load_config(write(tmp_path, GOOD))
    with pytest.raises(ValueError):
        cfg.run = cfg.run  # type: ignore[misc]


def test_missing_file(tmp_path: Path) -> None:
    config_error(tmp_path / "nope.toml", "nope.toml", "does not exist")


def test_missing_bare_name(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(tmp_path)
    config_error(Path("no-such-config"), "no-such-config", "does not exist")


@pytest.mark.parametrize("text", ["[run\nport = 1", "port = = 3", "[actors.worker]\nimpl = double", 'x = "unclosed'])
def test_bad_toml(tmp_path: Path, text: str) -> None:
    config_error(write(tmp_path, text), "run.toml", "not valid TOML")


def test_unknown_actor_in_a_stage(tmp_path: Path) -> None:
    text = GOOD.replace('actors = ["counter"]', 'actors = ["counter", "ghost"]')
    config_error(write(tmp_path, text), "'two'", "'ghost'", "[actors]")


def test_unknown_actor_in_actors(tmp_path: Path) -> None:
    config_error(write(tmp_path, GOOD + "\n[actors.ghost]\n"), "unknown actor 'ghost'")


def test_unknown_impl(tmp_path: Path) -> None:
    config_error(write(tmp_path, GOOD.replace('impl = "square"', 'impl = "cube"')), "'worker'", "'cube'", "double")


@pytest.mark.parametrize(
    "config,field",
    [
        ("{ period_s = -1 }", "actors.counter.config.period_s"),
        ('{ period_s = "fast" }', "actors.counter.config.period_s"),
        ("{ bogus = 1 }", "actors.counter.config.bogus"),
    ],
)
def test_bad_actor_config_field(tmp_path: Path, config: str, field: str) -> None:
    config_error(write(tmp_path, GOOD.replace("{ period_s = 0.01 }", config)), "run.toml", field)


@pytest.mark.parametrize(
    "old,new,field",
    [
        ("port = 7500", 'port = "x"', "run.port"),
        ("port = 7500", "port = 0", "run.port"),
        ("port = 7500", "port = 70000", "run.port"),
        ("duration_s = 5", "duration_s = -1", "run.duration_s"),
        ("duration_s = 5", 'duration_s = "long"', "run.duration_s"),
        ('op = ">"', 'op = "=="', "stages.0.advance.0.op"),
        ("threshold = 3", 'threshold = "high"', "stages.0.advance.0.threshold"),
        ('actors = ["counter"]', 'actors = "counter"', "stages.1.actors"),
        ('impl = "square"', "impl = 3", "actors.worker.impl"),
        ("[run]", "[run]\nspeed = 2", "run.speed"),
        ("[run]", "[runn]\nx = 1\n[run]", "runn"),
    ],
)
def test_wrong_type_or_value(tmp_path: Path, old: str, new: str, field: str) -> None:
    assert old in GOOD
    config_error(write(tmp_path, GOOD.replace(old, new, 1)), "run.toml", field)


def test_duplicate_stage_names(tmp_path: Path) -> None:
    config_error(write(tmp_path, GOOD.replace('name = "two"', 'name = "one"')), "stage names repeat", "'one'")


def test_no_stages(tmp_path: Path) -> None:
    text = GOOD[: GOOD.index("[[stages]]")]
    config_error(write(tmp_path, text), "stages")


def test_no_actors(tmp_path: Path) -> None:
    config_error(write(tmp_path, '[[stages]]\nname = "s"\nactors = []\n'), "actors", "required")


def test_restart_policy_limits(tmp_path: Path) -> None:
    config_error(write(tmp_path, GOOD + "\n[restart]\nmax_failures = 0\n"), "restart.max_failures")


def test_parse_config_names_its_source() -> None:
    with pytest.raises(ConfigError, match=r"^inline: stages"):
        parse_config({"actors": {}, "stages": []}, "inline")


def test_participants_must_be_actors_of_their_stage(tmp_path: Path) -> None:
    ok = GOOD.replace('actors = ["counter"]', 'actors = ["counter"]\nparticipants = ["counter"]')
    assert load_config(write(tmp_path, ok)).stages[1].participants == ["counter"]
    bad = GOOD.replace('actors = ["counter"]', 'actors = ["counter"]\nparticipants = ["worker"]')
    config_error(write(tmp_path, bad), "'two'", "participant 'worker'")


def test_recorder_options_are_checked_against_the_recorder(tmp_path: Path) -> None:
    ok = GOOD.replace("port = 7500", "port = 7500\nrecorder = { eye_every = 2 }")
    assert load_config(write(tmp_path, ok)).run.recorder == {"eye_every": 2}
    bad = GOOD.replace("port = 7500", "port = 7500\nrecorder = { eye_evry = 2 }")
    config_error(write(tmp_path, bad), "run.recorder.eye_evry")


def test_stop_at_stage_must_be_a_stage(tmp_path: Path) -> None:
    text = GOOD.replace("[run]", '[run]\nstop_at_stage = "three"')
    config_error(write(tmp_path, text), "stop_at_stage", "'three'")


def test_stop_on_conditions_parse(tmp_path: Path) -> None:
    text = GOOD.replace("[run]", '[run]\nstop_on = [{ metric = "metrics/reacher/done", threshold = 1 }]')
    cfg = load_config(write(tmp_path, text))
    assert cfg.run.stop_on[0].metric == "metrics/reacher/done" and cfg.run.stop_on[0].op == ">="


def test_stage1_is_the_default_run_and_gates_on_the_thesis_thresholds() -> None:
    cfg = load_config(CONFIG_DIR / "stage1.toml")
    gate = {c.metric: c.threshold for c in cfg.stages[0].advance}
    assert gate == {"metrics/learner/smm_within_0_05": 0.9, "metrics/reacher/reach_in_view": 0.99,
                    "metrics/evaluator/reach_within_8cm": 0.99, "metrics/evaluator/reach_trials": 100}
    learner = cfg.actors["learner"].config
    assert learner["stop"] == "learned" and learner["max_samples"] == 2000  # performance-driven, not a budget
    assert set(cfg.stages[0].participants) == {"eyes", "babbler", "learner", "reacher"}
    assert [c.metric for c in cfg.stages[0].done_when] == ["metrics/reacher/done"]  # reaches done, gate shut: end


def test_the_default_run_goes_on_into_stage2_and_stage3_and_ends_after_the_gestures() -> None:
    cfg = load_config(CONFIG_DIR / "stage1.toml")
    assert [s.name for s in cfg.stages] == ["stage-1", "stage-2", "stage-2-recognition", "stage-3",
                                            "stage-3-imitation"]
    assert cfg.run.stop_at_stage is None
    assert [(c.metric, c.threshold) for c in cfg.run.stop_on] == [("metrics/gesture_teacher/done", 1)]
    three, imitation = cfg.stages[3], cfg.stages[4]
    # another room: the gestures scene from stage 3 on, the arm maps learned anew over the gestures' box
    assert cfg.actor_config("body", three)["scene"] == cfg.actor_config("body", imitation)["scene"] == "gestures"
    assert cfg.actor_config("body", cfg.stages[2])["scene"] == "grasp"
    assert cfg.actor_config("learner", imitation)["body_maps"] is True
    assert "body_maps" not in cfg.actor_config("learner", cfg.stages[0])
    assert {n for n, a in three.configure.items() if a.fresh} == {"eyes", "babbler", "learner"}
    assert not imitation.configure and {"gesture_teacher", "imitator"} <= set(imitation.actors)
    assert {c.metric: (c.op, c.threshold) for c in three.advance} == {
        f"metrics/learner/full_arm_mse_arm_{j}": ("<=", 3.6) for j in range(1, 5)}  # Table 2.1's threshold
    assert [c.metric for c in three.done_when] == ["metrics/learner/full_arm_mse_arm_4"]
    two = cfg.stages[1]
    assert {c.metric: (c.op, c.threshold) for c in two.advance} == {
        "metrics/evaluator/grasp_success": (">=", 0.9), "metrics/evaluator/near_space_error_max": ("<=", 0.03),
        "metrics/affordances/tries_min": (">=", 10)}
    assert [c.metric for c in two.done_when] == ["metrics/grasper/done"]
    assert {"near_space", "grasper", "affordances", "learner"} <= set(two.actors)
    assert cfg.actors["grasper"].config["trials"] >= 60  # 10 tries per object and grasp type at least
    resumed = load_config(CONFIG_DIR / "stage2.toml")
    assert resumed.stages[0].advance == two.advance and resumed.stages[0].done_when == two.done_when
    watch = cfg.stages[2]
    assert {c.metric: (c.op, c.threshold) for c in watch.advance} == {
        "metrics/teacher/recognition_rate": (">=", 0.95), "metrics/teacher/tested": (">=", 32)}
    assert {"teacher", "recogniser"} <= set(watch.participants) and "affordances" in watch.actors
    assert cfg.actors["recogniser"].config["features"] == "motor"
    assert resumed.stages[1].advance == watch.advance


def test_done_when_conditions_parse(tmp_path: Path) -> None:
    text = GOOD.replace('actors = ["counter", "worker"]', 'actors = ["counter", "worker"]\ndone_when = '
                                                          '[{ metric = "metrics/w/done", threshold = 1 }]', 1)
    assert text != GOOD
    cfg = load_config(write(tmp_path, text))
    assert cfg.stages[0].done_when[0].metric == "metrics/w/done" and cfg.stages[1].done_when == []


def test_a_stage1_actor_config_error_is_one_line_without_a_dangling_dot(tmp_path: Path) -> None:
    text = (CONFIG_DIR / "stage1.toml").read_text().replace("config = { seed = 0 }",
                                                            "config = { seed = 0, box_lower = [1.0] }", 1)
    message = config_error(write(tmp_path, text), "actors.babbler.config:", "box_lower")
    assert "config.:" not in message


THREE = GOOD + """
[[stages]]
name = "three"
actors = ["counter", "worker"]
"""


def test_a_stage_configures_an_actor_from_then_on(tmp_path: Path) -> None:
    text = THREE.replace(TWO, TWO + '\nconfigure = { counter = { config = { period_s = 0.5 }, fresh = true } }')
    cfg = load_config(write(tmp_path, text))
    one, two, three = cfg.stages
    assert cfg.actor_config("counter", one) == {"period_s": 0.01}
    assert cfg.actor_config("counter", two) == cfg.actor_config("counter", three) == {"period_s": 0.5}
    assert two.configure["counter"].fresh and not three.configure
    assert cfg.actor_config("worker", three) == {}


def test_a_stage_may_configure_only_its_own_actors(tmp_path: Path) -> None:
    text = GOOD.replace(TWO, TWO + "\nconfigure = { worker = { config = {} } }")
    config_error(write(tmp_path, text), "stage 'two'", "configures actor 'worker'", "does not run")


def test_a_bad_field_in_a_stages_config_names_the_stage(tmp_path: Path) -> None:
    text = GOOD.replace(TWO, TWO + "\nconfigure = { counter = { config = { period_s = -1 } } }")
    config_error(write(tmp_path, text), "stages.two.configure.counter.config.period_s")
