"""Per-move figures of a `program` run's replay, from its logs (the task imitator's move requests and the task
evaluator's per-move lines with the blocks' true places): grasps held per starting place, how far each placed block
lies from the place asked for, and how often a move pushed another block.

    python scripts/replay_moves.py RUN_DIR/logs -19,-27.5,-36,-44.5

The second argument: the places' world y [cm] (the scene's row, at world x 47 cm). The head base's x and y are the
world's (its axes are parallel, its origin above the robot's base), so the requested places compare directly.
"""

from __future__ import annotations

import collections
import glob
import math
import re
import sys

POSITION = re.compile(r"(\w+) \(([-\d.]+), ([-\d.]+)\)")


def _positions(text: str) -> dict[str, tuple[float, float]]:
    return {n: (float(x), float(y)) for n, x, y in POSITION.findall(text)}


def main(logs: str, places_cm: list[float]) -> None:
    imitator = open(glob.glob(f"{logs}/task_imitator.*.log")[0]).read()
    evaluator = open(glob.glob(f"{logs}/task_evaluator.*.log")[0]).read()
    asked = {(int(t), int(m)): (b, float(x), float(y)) for t, m, b, x, y in re.findall(
        r"task (\d+): move (\d+): block_(\w+) to \[([-\d.]+), ([-\d.]+), [-\d.]+\]", imitator)}
    before = {(int(t), 0): _positions(rest)
              for t, rest in re.findall(r"replay of task (\d+) starts; the blocks at (.*)", evaluator)}
    rows = []
    for t, m, _, outcome, rest in re.findall(
            r"replay of task (\d+), move (\d+) \((\w+)\): (\w+); the blocks at (.*)", evaluator):
        key = (int(t), int(m))
        after = _positions(rest)
        before[(key[0], key[1] + 1)] = after
        block, px, py = asked[key]
        start = before.get(key, {}).get(block)
        source = None if start is None else min(range(len(places_cm)), key=lambda k: abs(places_cm[k] - start[1]))
        error = math.hypot(after[block][0] - 100 * px, after[block][1] - 100 * py) if block in after else None
        pushed = [math.hypot(after[n][0] - before[key][n][0], after[n][1] - before[key][n][1])
                  for n in after if n != block and n in before.get(key, {})]
        rows.append((outcome, source, error, max(pushed) if pushed else None))
    print("moves", len(rows), dict(collections.Counter(r[0] for r in rows)))
    for k in range(len(places_cm)):
        held = [r for r in rows if r[1] == k]
        print(f"from place {k}: {sum(r[0] != 'not_grasped' for r in held)} of {len(held)} held")
    placed = sorted(r[2] for r in rows if r[0] == "placed" and r[2] is not None)
    if placed:
        print(f"placed: from the place asked for [cm]: median {placed[len(placed) // 2]:.1f}, worst "
              f"{placed[-1]:.1f}, within 5 cm {sum(e <= 5 for e in placed)} of {len(placed)}")
    pushes = [r[3] for r in rows if r[3] is not None]
    print(f"moves that pushed another block over 2 cm: {sum(p > 2 for p in pushes)} of {len(pushes)}")


if __name__ == "__main__":
    if len(sys.argv) != 3:
        sys.exit("usage: python scripts/replay_moves.py RUN_DIR/logs Y0,Y1,Y2,Y3")
    main(sys.argv[1], [float(v) for v in sys.argv[2].split(",")])
