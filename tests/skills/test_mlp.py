"""skills.mlp: the one-hidden-layer perceptron of the thesis' maps, and its weight decay."""

import numpy as np

from skills.mlp import MLP


def _data(n: int = 60, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    x = rng.uniform(-1, 1, (n, 6))
    return x, np.sin(2 * x[:, 0]) + 0.5 * x[:, 1] + 0.05 * rng.standard_normal(n)


def test_fits_a_smooth_function() -> None:
    x, y = _data(200)
    m = MLP(6, 8).fit(x, y, max_iter=1500, seed=1)
    xt, yt = _data(200, seed=9)
    assert np.sqrt(np.mean((m.predict(xt)[:, 0] - yt) ** 2)) < 0.15


def test_weight_decay_shrinks_the_weights_and_keeps_the_fit_deterministic() -> None:
    x, y = _data()
    free = MLP(6, 20).fit(x, y, max_iter=800, seed=2)
    decayed = MLP(6, 20).fit(x, y, max_iter=800, seed=2, decay=0.1)
    norm = lambda m: float(np.sum(m.w1**2) + np.sum(m.w2**2))  # noqa: E731
    assert norm(decayed) < 0.5 * norm(free)
    again = MLP(6, 20).fit(x, y, max_iter=800, seed=2, decay=0.1)
    assert np.array_equal(again.w1, decayed.w1)


def test_weight_decay_generalises_better_on_few_noisy_samples() -> None:
    """20 hidden units on 30 noisy samples overfit; decay brings the held-out error down."""
    x, y = _data(30, seed=3)
    xt, yt = _data(300, seed=4)
    err = {d: np.sqrt(np.mean((MLP(6, 20).fit(x, y, max_iter=2000, seed=5, decay=d).predict(xt)[:, 0] - yt) ** 2))
           for d in (0.0, 0.05)}
    assert err[0.05] < err[0.0]
