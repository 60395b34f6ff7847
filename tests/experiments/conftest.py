"""Helpers for the experiments' tests: the stored results of docs/results as reports, and a PNG check."""

from __future__ import annotations

import json
import struct
from pathlib import Path

from experiments.base import Report, lookup
from experiments.outputs import split_run

RESULTS = Path(__file__).resolve().parents[2] / "docs" / "results"
PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


def stored(name: str) -> Report:
    """The report of docs/results/NAME.json (``hand-map``: the one inside table-2.1's), validated."""
    if name == "hand-map":
        return lookup(name).validate(json.loads((RESULTS / "table-2.1.json").read_text())["hand_map"])
    report, _ = split_run(json.loads((RESULTS / f"{name}.json").read_text()))
    return lookup(name).validate(report)


def assert_png(path: Path) -> None:
    data = path.read_bytes()
    assert data[:8] == PNG_SIGNATURE and data[12:16] == b"IHDR"
    width, height = struct.unpack(">II", data[16:24])
    assert width >= 200 and height >= 150
    assert len(data) > 2000
