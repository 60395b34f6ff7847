"""Every registered actor takes per-tick inputs (sensors, per-image features, the learner's progress) through its
tick frame, never as loose event handlers: that is what makes lockstep runs deterministic."""

from __future__ import annotations

import schemas.all  # noqa: F401 - declares every key
from runtime import registry
from schemas.registry import KEYS, key_matches


def _per_tick_keys() -> list[str]:
    return [k for k, schema in KEYS.by_key.items() if getattr(schema, "per_tick", False)]


def test_the_sensor_keys_are_declared_per_tick():
    keys = _per_tick_keys()
    for k in ("body/joints", "body/motors", "body/eyes/left", "body/eyes/right", "body/touch", "truth/poses",
              "eyes/features", "learner/progress"):
        assert any(key_matches(p, k) for p in keys), k


def test_no_actor_subscribes_to_a_per_tick_input_outside_its_frame():
    per_tick = _per_tick_keys()
    offenders = []
    for name, impls in registry.catalogue().items():
        for impl in impls:
            cls = registry.lookup(name, impl)
            if cls.observer:
                continue
            for pattern in cls.inputs:
                hits = [k for k in per_tick if key_matches(pattern, k) or key_matches(k, pattern)]
                if hits:
                    offenders.append(f"{name}/{impl}: event input {pattern} covers per-tick {hits}")
    assert not offenders, "per-tick inputs must be frame ports:\n" + "\n".join(offenders)


def test_lockstep_actors_declare_frames_on_declared_keys():
    checked = 0
    for name, impls in registry.catalogue().items():
        for impl in impls:
            cls = registry.lookup(name, impl)
            if cls.Frame is None:
                continue
            for p in cls.Frame.ports.values():
                assert KEYS.schema_for(p.key.replace("*", "x")) is not None, f"{name}/{impl}: {p.key}"
                checked += 1
    assert checked >= 10  # body, eyes, babbler, learner, reacher, evaluator have frames
