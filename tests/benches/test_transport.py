"""``baltazar bench transport`` end to end, small: real router, echo actor, driver and raw socket pair.

No speed is asserted; only that every figure is there, positive and finite, and nothing was lost.
"""

from __future__ import annotations

import json
import math

import pytest

from benches import transport as bench_transport


def test_percentile_is_nearest_rank():
    values = [float(v) for v in range(1, 101)]
    assert bench_transport._percentile(values, 50) == 50.0
    assert bench_transport._percentile(values, 99) == 99.0
    assert bench_transport._percentile([7.0], 99) == 7.0


@pytest.mark.integration
@pytest.mark.timeout(60)
def test_bench_reports_every_figure(capsys):
    result = bench_transport.run(True, n_ping=50, n_images=50)
    printed = json.loads(capsys.readouterr().out.strip())  # exactly one JSON object on stdout
    assert printed == result
    for key in (*bench_transport.KEYS_OUT, "raw_latency_p99_us", "latency_ratio", "image_rate_ratio"):
        assert isinstance(result[key], float), key
        assert math.isfinite(result[key]) and result[key] > 0, (key, result[key])
    assert result["latency_p99_us"] >= result["latency_p50_us"]
    assert result["image_acks"] == 50 and result["images_lost"] == 0
    assert result["raw_image_acks"] == 50
    assert result["ping_bytes"] > 0 and result["image_bytes"] == 320 * 240 * 3
    assert result["shared_memory_link"] in (True, False)
