"""Key registry: key-expression matching, lookup precedence, conflicting declarations."""

from __future__ import annotations

import pytest

import schemas.all  # noqa: F401 - declares every key
from schemas.base import Message
from schemas.demo import Count, Image, Ping, Processed
from schemas.metrics import Metric
from schemas.registry import KEYS, KeyRegistry, key_matches
from schemas.runtime import Ack, ActorStatus, HandlerFailed, Handover, Rejected
from schemas.supervisor import LifecycleEvent, RunStatus, StageTransition, SwapRequest, SwapResult


class A(Message):
    a: int = 0


class B(Message):
    b: int = 0


class C(Message):
    c: int = 0


@pytest.mark.parametrize(
    "pattern,key,expected",
    [
        # exact
        ("demo/count", "demo/count", True),
        ("demo/count", "demo/counts", False),
        ("demo/count", "demo", False),
        ("demo/count", "demo/count/x", False),
        ("demo", "demo/count", False),
        # * is exactly one chunk
        ("a/*", "a/b", True),
        ("a/*", "a/b/c", False),
        ("a/*", "a", False),
        ("*/b", "a/b", True),
        ("*/b", "b", False),
        ("*", "a", True),
        ("*", "a/b", False),
        ("metrics/*/*", "metrics/worker/handled", True),
        ("metrics/*/*", "metrics/worker", False),
        ("metrics/*/*", "metrics/worker/handled/x", False),
        ("rt/control/*/*/status", "rt/control/worker/double-1/status", True),
        ("rt/control/*/*/status", "rt/control/worker/double-1/stop", False),
        # ** is any number of chunks, zero included
        ("a/**", "a", True),
        ("a/**", "a/b", True),
        ("a/**", "a/b/c/d", True),
        ("a/**", "b/a", False),
        ("**", "a", True),
        ("**", "a/b/c", True),
        ("**/c", "c", True),
        ("**/c", "a/b/c", True),
        ("**/c", "a/b/c/d", False),
        ("a/**/c", "a/c", True),
        ("a/**/c", "a/b/c", True),
        ("a/**/c", "a/b/x/c", True),
        ("a/**/c", "a/b/x", False),
        ("a/**/c", "b/c", False),
        ("a/**/*/d", "a/x/d", True),
        ("a/**/*/d", "a/d", False),
        ("**/*", "a/b", True),
        # wildcards inside a chunk
        ("cam*", "cam", True),
        ("cam*", "camera", True),
        ("cam*", "xcam", False),
        ("*_rgb", "head_rgb", True),
        ("*_rgb", "head_depth", False),
        ("sensors/cam*/rgb", "sensors/cam0/rgb", True),
        ("sensors/cam*/rgb", "sensors/cam0/depth", False),
        ("sensors/cam*/rgb", "sensors/cam0/x/rgb", False),
        ("h*d", "head", True),
        ("h*d", "hd", True),
        ("ab*ba", "aba", False),  # prefix and suffix may not overlap
        ("ab*ba", "abba", True),
        ("ab*ba", "abxba", True),
    ],
)
def test_key_matches(pattern: str, key: str, expected: bool) -> None:
    assert key_matches(pattern, key) is expected


def test_a_key_matches_itself() -> None:
    for key in ("a", "a/b", "demo/count", "rt/alive/worker/double-1"):
        assert key_matches(key, key)


def test_exact_declaration_beats_pattern() -> None:
    reg = KeyRegistry()
    reg.declare("a/*", A)
    reg.declare("a/b", B)
    assert reg.schema_for("a/b") is B
    assert reg.schema_for("a/c") is A
    assert reg.schema_for("a") is None
    assert reg.schema_for("a/b/c") is None


def test_exact_declaration_beats_pattern_declared_later() -> None:
    reg = KeyRegistry()
    reg.declare("a/b", B)
    reg.declare("a/*", A)
    assert reg.schema_for("a/b") is B
    assert reg.schema_for("a/z") is A


def test_fewer_wildcards_win_among_patterns() -> None:
    reg = KeyRegistry()
    reg.declare("a/**", A)
    reg.declare("a/*", B)
    reg.declare("a/*/c", C)
    assert reg.schema_for("a/x") is B
    assert reg.schema_for("a/x/c") is C
    assert reg.schema_for("a/x/y") is A
    assert reg.schema_for("a") is A


def test_lookup_sees_later_declarations() -> None:
    reg = KeyRegistry()
    reg.declare("a/*", A)
    assert reg.schema_for("a/b") is A  # cached...
    reg.declare("a/b", B)
    assert reg.schema_for("a/b") is B  # ...and the cache is cleared on declare


def test_registries_are_independent() -> None:
    one, two = KeyRegistry(), KeyRegistry()
    one.declare("k", A)
    two.declare("k", B)
    assert one.schema_for("k") is A and two.schema_for("k") is B
    assert KEYS.schema_for("k") is None


def test_redeclaring_the_same_schema_is_harmless() -> None:
    reg = KeyRegistry()
    assert reg.declare("a/b", A) == "a/b"
    assert reg.declare("a/b", A) == "a/b"
    assert reg.schema_for("a/b") is A
    assert reg.keys_for(A) == ["a/b"]


def test_redeclaring_with_another_schema_raises() -> None:
    reg = KeyRegistry()
    reg.declare("a/b", A)
    with pytest.raises(ValueError, match=r"'a/b' already declared for .*\.A"):
        reg.declare("a/b", B)
    assert reg.schema_for("a/b") is A


def test_redeclaring_a_shipped_key_raises() -> None:
    with pytest.raises(ValueError, match="already declared"):
        KEYS.declare("demo/count", A)
    assert KEYS.schema_for("demo/count") is Count


def test_declare_records_names_and_keys() -> None:
    reg = KeyRegistry()
    reg.declare("x/1", A)
    reg.declare("x/2", A)
    assert reg.by_name[A.schema_name()] is A
    assert reg.keys_for(A) == ["x/1", "x/2"]
    assert reg.keys_for(B) == []


@pytest.mark.parametrize(
    "key,schema",
    [
        ("demo/count", Count),
        ("demo/processed", Processed),
        ("bench/ping", Ping),
        ("bench/pong", Ping),
        ("bench/image", Image),
        ("bench/image_ack", Count),
        ("metrics/worker/handled", Metric),
        ("rt/status/worker/double-1", ActorStatus),
        ("rt/rejected/worker", Rejected),
        ("rt/failed/worker", HandlerFailed),
        ("rt/control/worker/double-1/status", ActorStatus),
        ("rt/control/worker/double-1/handover", Handover),
        ("rt/control/worker/double-1/activate", Ack),
        ("rt/control/worker/double-1/stop", Ack),
        ("supervisor/stage", StageTransition),
        ("supervisor/events", LifecycleEvent),
        ("supervisor/swap", SwapRequest),
        ("supervisor/swap/result", SwapResult),
        ("supervisor/status", RunStatus),
        ("metrics/worker", None),
        ("rt/alive/worker/double-1", None),  # liveliness tokens carry no payload
        ("demo/count/extra", None),
    ],
)
def test_shipped_keys(key: str, schema: type[Message] | None) -> None:
    assert KEYS.schema_for(key) is schema


def test_schema_names_are_unique_and_qualified() -> None:
    for name, cls in KEYS.by_name.items():
        assert name == f"{cls.__module__}.{cls.__qualname__}"
