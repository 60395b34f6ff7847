"""Metric messages: the measured performance that drives the developmental stage machine."""

from __future__ import annotations

from pydantic import Field

from schemas.base import Message
from schemas.registry import KEYS


class Metric(Message):
    """One measurement. Published on ``metrics/<actor>/<name>``; ``value`` in the metric's own unit."""

    name: str
    value: float = Field(allow_inf_nan=False)
    unit: str = ""


METRIC_KEY = KEYS.declare("metrics/*/*", Metric)


def metric_key(actor: str, name: str) -> str:
    return f"metrics/{actor}/{name}"
