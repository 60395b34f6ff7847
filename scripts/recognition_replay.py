"""Re-score a finished run's grasp recognition from its recogniser checkpoint (issue 11): what a change to the map,
the likelihood or the frame rule does to Table 3.2 and to the development run's gate, without watching again.

Not part of the product: an analysis of what a run kept. The checkpoint holds the mirror game's crops with the
robot's motors and every kept crop of the demonstrations (``RecogniserState``). This script

1. refits the mirror map with the current ``RecogniserConfig`` (``--keep-map``: the run's own map);
2. keeps only the crops the current rule keeps that depend on the crop alone: ``frames = "held"`` needs a hand the
   map reads as closed (``--closed-min-rad``; the rule's lifted/hidden half needs the frames, which were not kept);
3. table mode (``--table``): the ``table-3.2`` report's columns (:func:`actors.recogniser.table_3_2`);
   else the development run's test: the recogniser fitted on the training demonstrations, each test demonstration
   classified, scored against the teacher's schedule (``--train-per-view``, ``--test-per-view``, ``--mirror-per-view``
   as in the run's config).

Usage::

    .venv/bin/python scripts/recognition_replay.py RUN/checkpoints/recogniser.ckpt --table
    .venv/bin/python scripts/recognition_replay.py RUN/checkpoints/recogniser.ckpt [--no-map-noise]

Ground truth (the teacher's labels of test demonstrations) is used for scoring only.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("checkpoint", type=Path)
    p.add_argument("--table", action="store_true", help="table-3.2's columns (a table-mode run)")
    p.add_argument("--keep-map", action="store_true", help="the run's own mirror map (no refit)")
    p.add_argument("--closed-min-rad", type=float, default=None, help="frames 'held': the closed-hand threshold")
    p.add_argument("--no-map-noise", action="store_true", help="motor features taken as exact")
    p.add_argument("--train-per-view", type=int, default=4)
    p.add_argument("--test-per-view", type=int, default=2)
    p.add_argument("--mirror-per-view", type=int, default=2)
    a = p.parse_args()

    from actors.recogniser import FrameRule, HandMapSource, Recogniser, RecogniserConfig, RecogniserState
    from actors.teacher import TeacherConfig, schedule
    from runtime import checkpoint
    from schemas.recognition import DemoPhase

    tree = checkpoint.load(a.checkpoint)
    st = RecogniserState.from_tree(tree["state"] if "state" in tree else tree)
    over: dict = {"hand_map": HandMapSource.MIRROR, "frames": FrameRule.HELD, "map_noise": not a.no_map_noise}
    if a.table:
        over |= {"table": True, "k_max": 6}  # as the table-3.2 experiment runs it
    if a.closed_min_rad is not None:
        over["closed_min_rad"] = a.closed_min_rad
    actor = Recogniser(RecogniserConfig(**over))
    actor.state = st
    if not a.keep_map:
        st.mirror_fit_pending, st.mirror_fitted_on = len(st.mirror_crops), 0
        actor._finish_mirror_fit()
    keep = np.array([actor._reads_closed(v.astype(np.float64)) for v in st.crops], dtype=bool)
    st.crops, st.crop_seq = st.crops[keep], st.crop_seq[keep]
    print(f"map RMSE on held-out reaches [rad]: { {m: round(v, 3) for m, v in st.vmm_rmse_rad.items()} }; "
          f"crops kept {int(keep.sum())} of {len(keep)}")
    if a.table:
        r = actor.table_report()
        for name, col in r["experiments"].items():
            print(f"  Exp. {name} ({col['features']}): test {col['test_rate']:.3f} of {col['test_sequences']}, "
                  f"modes {col['modes']}")
        print("  full set:", {k: round(v["test_rate"], 3) for k, v in r["full_set"].items() if k != "features"})
        return
    lessons = schedule(TeacherConfig(train_views=[2], test_views=[1, 2, 3, 4], train_per_view=a.train_per_view,
                                     test_per_view=a.test_per_view, mirror_per_view=a.mirror_per_view))
    if not actor._fit():
        raise SystemExit("no training demonstration to fit on")
    assert actor._rec is not None
    right = []
    for s in st.sequences:
        if s.phase != DemoPhase.TEST:
            continue
        crops = st.crops[st.crop_seq == s.sequence]
        got = actor._rec.classify(actor._features(crops), s.object) if len(crops) else None
        right.append(got == lessons[s.sequence].spec.grasp)
    print(f"  recognised {sum(right)} of {len(right)} ({np.mean(right):.3f})")


if __name__ == "__main__":
    main()
