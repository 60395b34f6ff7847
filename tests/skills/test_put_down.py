"""skills.put_down: the put-down's miss from the next map, and the aim that makes up for it."""

from __future__ import annotations

import pytest

from skills.put_down import aim, put_miss, task_frame


def test_the_miss_is_where_the_block_was_seen_less_the_place_in_the_table_plane() -> None:
    assert put_miss((0.50, -0.30, 0.10), (0.47, -0.28, 0.12), 0.06) == pytest.approx((0.03, -0.02))


def test_a_block_seen_far_from_its_place_was_pushed_and_is_no_miss() -> None:
    assert put_miss((0.60, -0.30, 0.1), (0.47, -0.28, 0.1), 0.06) is None
    assert put_miss((float("nan"), -0.30, 0.1), (0.47, -0.28, 0.1), 0.06) is None


def test_the_aim_is_the_place_less_the_median_miss_and_the_place_without_one() -> None:
    assert aim((0.47, -0.36, 0.1), []) == (0.47, -0.36, 0.1)
    # one miss far off the others does not move the median
    misses = [(0.03, -0.02), (0.025, -0.015), (0.028, -0.018), (-0.05, 0.04)]
    x, y, z = aim((0.47, -0.36, 0.1), misses)
    assert x == pytest.approx(0.47 - 0.0265) and y == pytest.approx(-0.36 + 0.0165) and z == 0.1


def test_a_near_space_point_is_turned_into_the_places_frame() -> None:
    # the map's head base has y right and z down (Table A.1); the places', y left and z up
    assert task_frame((0.477, 0.362, 0.522)) == (0.477, -0.362, -0.522)
