"""The protocols of Table 3.2 (Lopes 2006, section 3.2.4): train the Bayesian recogniser on some demonstrations,
test it on others, in visual or in motor feature space.

A :class:`DemoSequence` is what the robot kept of one demonstration: the scale-normalised crops of the
demonstrator's hand at the object (``crops`` (T, P), P = 16 x 16 pixels, :func:`skills.skin.hand_crop`), the
teacher's label, the object (the robot's id for it) and the view (the demonstrator's place). Features:

* **visual** (:func:`visual_features`): PCA of the crops (OpenCV, :class:`skills.hand_map.HandPCA`) fitted on the
  training sequences' crops, ``components`` coefficients (the thesis: 5);
* **motor** (:func:`motor_features`): the robot's hand motors [rad] read off each crop by the visuo-motor map
  learned by self-observation (:class:`skills.hand_map.HandMap`, section 2.2): mirror neurons.

:func:`run_protocol` fits :class:`skills.grasp_bayes.GraspRecogniser` to the training frames and classifies each
sequence, training and test, by the MAP of its fused frames (eq. 3.1 with the naive temporal fusion over the
sequence's last ``window`` frames); it returns the rates and the number of mixture modes per grasp. A sequence with
no crop counts as misclassified (no guessing).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np

from skills.affordances import GRASPS
from skills.grasp_bayes import GraspRecogniser
from skills.hand_map import HandMap, HandPCA

FeatureFn = Callable[[Sequence[np.ndarray]], Callable[[np.ndarray], np.ndarray]]
"""Given the training sequences' crops, returns the map from crops (T, P) to features (T, D)."""


@dataclass(frozen=True, eq=False)
class DemoSequence:
    crops: np.ndarray  #: (T, P) float, the normalised hand crops at the object
    grasp: str  #: the teacher's label (precision | power)
    object: str  #: the robot's id of the object (its colour)
    view: int  #: the demonstrator's place (index of sim.demonstrator.grasp_demos.AZIMUTHS)


@dataclass(frozen=True)
class ProtocolResult:
    train_rate: float
    test_rate: float
    train_sequences: int
    test_sequences: int
    modes: dict[str, int]  #: mixture kernels per grasp (pooled over the objects of the training set)
    test_decisions: list[str | None]  #: the MAP grasp per test sequence (None: no crop)
    recogniser: GraspRecogniser | None = field(default=None, compare=False, repr=False)  #: the fitted recogniser


def visual_features(components: int) -> FeatureFn:
    """PCA of the training crops to ``components`` coefficients (section 3.2.3's "visual features")."""

    def make(train: Sequence[np.ndarray]) -> Callable[[np.ndarray], np.ndarray]:
        pca = HandPCA.fit(np.concatenate(train).astype(np.float64), components)
        return lambda crops: pca.project(np.asarray(crops, dtype=np.float64))

    return make


def motor_features(vmm: HandMap) -> FeatureFn:
    """The visuo-motor map's hand motors per crop (the map is the robot's own: nothing is fitted to the demos)."""

    def make(train: Sequence[np.ndarray]) -> Callable[[np.ndarray], np.ndarray]:
        return lambda crops: np.atleast_2d(vmm.predict(np.asarray(crops, dtype=np.float64)))

    return make


def run_protocol(
    train: Sequence[DemoSequence],
    test: Sequence[DemoSequence],
    features: FeatureFn,
    *,
    prior: Mapping[str, Mapping[str, float]] | None = None,
    use_prior: bool = True,
    window: int = 60,
    k_max: int = 8,
    seed: int = 0,
    epsilon: float = 0.0,
    fit_frames: int | None = 150,
    feature_noise: Sequence[float] | None = None,
) -> ProtocolResult:
    """Fit on ``train``'s frames, classify every sequence of ``train`` and ``test``.

    ``prior``: ``p(G | O)`` by object (the robot's affordances); None: the training set's relative frequencies.
    The prior enters the fused posterior once (``prior_per_frame=False``), so a mildly unequal prior (the box's
    0.41 / 0.59) cannot outvote ``window`` frames of evidence; ``epsilon`` is its floor (0: a grasp never seen on
    an object is never recognised on it, the thesis' relative frequencies). ``feature_noise``: the features'
    measurement error variances (:class:`skills.grasp_bayes.GraspRecogniser`; motor features: the map's held-out
    RMSE squared).
    """
    used = [s for s in train if len(s.crops)]
    if not used:
        raise ValueError("no training sequence has a hand crop")
    f = features([s.crops for s in used])
    F = np.concatenate([f(s.crops) for s in used])
    grasps = [s.grasp for s in used for _ in range(len(s.crops))]
    objects = [s.object for s in used for _ in range(len(s.crops))]
    if fit_frames is not None:
        keep = spread_per_pair(grasps, objects, fit_frames)
        F, grasps, objects = F[keep], [grasps[i] for i in keep], [objects[i] for i in keep]
    rec = GraspRecogniser(table=prior, use_prior=use_prior, window=window, prior_per_frame=False, seed=seed,
                          epsilon=epsilon, gmm_params={"k_max": k_max}, feature_noise=feature_noise)
    rec.fit(F, grasps, objects)

    def decide(s: DemoSequence) -> str | None:
        return rec.classify(f(s.crops), s.object) if len(s.crops) else None

    train_dec = [decide(s) for s in train]
    test_dec = [decide(s) for s in test]

    def rate(seqs: Sequence[DemoSequence], dec: Sequence[str | None]) -> float:
        return float(np.mean([d == s.grasp for s, d in zip(seqs, dec, strict=True)])) if seqs else float("nan")

    modes = {g: rec.modes(None, g) for g in GRASPS if g in set(grasps)}
    return ProtocolResult(train_rate=rate(train, train_dec), test_rate=rate(test, test_dec), train_sequences=len(train),
                          test_sequences=len(test), modes=modes, test_decisions=test_dec, recogniser=rec)


def spread_per_pair(grasps: Sequence[str], objects: Sequence[str], cap: int) -> np.ndarray:
    """Indices of at most ``cap`` frames per (grasp, object) pair, evenly spread over each pair's frames (in their
    order), pairs in sorted order: what the mixtures are fitted on (the adaptive EM's cost grows with the frames, and
    the frames of one demonstration are much alike)."""
    pair = np.array([f"{g}/{o}" for g, o in zip(grasps, objects, strict=True)], dtype=object)
    if not len(pair):
        return np.zeros(0, dtype=int)
    picks = []
    for p in sorted(set(pair)):
        rows = np.flatnonzero(pair == p)
        picks.append(rows[np.linspace(0, len(rows) - 1, min(cap, len(rows))).astype(int)])
    return np.concatenate(picks)


def split_by_view(seqs: Sequence[DemoSequence], views: Sequence[int], n_train: int, seed: int = 0
                  ) -> tuple[list[DemoSequence], list[DemoSequence]]:
    """Of the sequences at ``views``, ``n_train`` for training (as many of each grasp as possible, seeded), the rest
    for testing."""
    rng = np.random.default_rng(seed)
    pool = [s for s in seqs if s.view in views]
    by_grasp = {g: [s for s in pool if s.grasp == g] for g in GRASPS}
    order = {g: [by_grasp[g][int(i)] for i in rng.permutation(len(by_grasp[g]))] for g in GRASPS}
    train: list[DemoSequence] = []
    k = 0
    while len(train) < n_train and any(order.values()):
        g = GRASPS[k % len(GRASPS)]
        if order[g]:
            train.append(order[g].pop(0))
        k += 1
    chosen = {id(s) for s in train}
    return train, [s for s in pool if id(s) not in chosen]
