"""A one-hidden-layer perceptron trained by iRPROP-: the small networks of the thesis' maps (sections 2.1, 2.2).

opencv-python-headless 5.x ships without the ``ml`` module, so ``cv2.ml.ANN_MLP`` is not available; this is the
same network (tanh hidden layer, the symmetric sigmoid) with a linear output and resilient back-propagation.
numpy only; weights and scalings serialise to JSON-compatible dicts.
"""

from __future__ import annotations

from typing import Any

import numpy as np


class MLP:
    """One-hidden-layer perceptron ``y = W2 tanh(W1 x + b1) + b2`` with own scaling, trained by iRPROP-.

    ``x``: ``(N, n_in)``, ``y``: ``(N,)`` or ``(N, n_out)``. Stand-in for ``cv2.ml.ANN_MLP`` (see module doc)."""

    def __init__(self, n_in: int, hidden: int = 5, n_out: int = 1) -> None:
        self.n_in, self.hidden, self.n_out = int(n_in), int(hidden), int(n_out)
        self.w1 = np.zeros((self.hidden, self.n_in))
        self.b1 = np.zeros(self.hidden)
        self.w2 = np.zeros((self.n_out, self.hidden))
        self.b2 = np.zeros(self.n_out)
        self.x_mean, self.x_std = np.zeros(self.n_in), np.ones(self.n_in)
        self.y_mean, self.y_std = np.zeros(self.n_out), np.ones(self.n_out)

    def _params(self) -> list[np.ndarray]:
        return [self.w1, self.b1, self.w2, self.b2]

    def fit(self, x: np.ndarray, y: np.ndarray, *, max_iter: int = 3000, tol: float = 1e-10, seed: int = 0,
            restarts: int = 1, decay: float = 0.0) -> MLP:
        """Train on ``x (N, n_in)``, ``y (N, n_out)``; stops after ``max_iter`` epochs or when the scaled MSE
        improves by less than ``tol`` over 100 epochs. With ``restarts`` > 1, that many initialisations
        (seeds ``seed``, ``seed + 1``, ...) are trained and the lowest training error kept. ``decay``: weight
        decay, the loss ``MSE + decay * (|W1|^2 + |W2|^2) / 2`` on the scaled data (biases free), against
        overfitting a map to a few views. Deterministic."""
        if restarts > 1:
            fits = [MLP(self.n_in, self.hidden, self.n_out).fit(x, y, max_iter=max_iter, tol=tol, seed=seed + i,
                                                                decay=decay)
                    for i in range(restarts)]
            best = min(fits, key=lambda m: float(np.mean((m.predict(x) - np.asarray(y, float).reshape(len(x), -1))
                                                         ** 2)))
            self.__dict__.update(best.__dict__)
            return self
        x = np.asarray(x, float)
        y = np.asarray(y, float).reshape(len(x), self.n_out)
        self.x_mean, self.x_std = x.mean(0), x.std(0) + 1e-12
        self.y_mean, self.y_std = y.mean(0), y.std(0) + 1e-12
        xs, ys = (x - self.x_mean) / self.x_std, (y - self.y_mean) / self.y_std
        rng = np.random.default_rng(seed)
        lim1 = 1.0 / np.sqrt(self.n_in)
        self.w1 = rng.uniform(-lim1, lim1, (self.hidden, self.n_in))
        self.b1 = rng.uniform(-lim1, lim1, self.hidden)
        lim2 = 1.0 / np.sqrt(self.hidden)
        self.w2 = rng.uniform(-lim2, lim2, (self.n_out, self.hidden))
        self.b2 = np.zeros(self.n_out)
        params = self._params()
        steps = [np.full_like(p, 0.1) for p in params]
        last = [np.zeros_like(p) for p in params]
        n = len(xs)
        history: list[float] = []
        for it in range(max_iter):
            h = np.tanh(xs @ self.w1.T + self.b1)
            err = h @ self.w2.T + self.b2 - ys  # (N, n_out)
            history.append(float(np.mean(err**2)))
            d_out = 2.0 * err / (n * self.n_out)
            g_w2 = d_out.T @ h
            g_b2 = d_out.sum(0)
            d_h = (d_out @ self.w2) * (1.0 - h**2)
            g_w1 = d_h.T @ xs
            g_b1 = d_h.sum(0)
            if decay:
                g_w1 = g_w1 + decay * self.w1
                g_w2 = g_w2 + decay * self.w2
            for p, g, st, lg in zip(params, (g_w1, g_b1, g_w2, g_b2), steps, last, strict=True):
                sign = g * lg
                st[sign > 0] = np.minimum(st[sign > 0] * 1.2, 50.0)
                st[sign < 0] = np.maximum(st[sign < 0] * 0.5, 1e-6)
                g = np.where(sign < 0, 0.0, g)
                p -= np.sign(g) * st
                lg[...] = g
            if it >= 100 and history[-101] - history[-1] < tol:
                break
        return self

    def predict(self, x: np.ndarray) -> np.ndarray:
        """``x (N, n_in)`` -> ``(N, n_out)`` in the target's units."""
        xs = (np.asarray(x, float) - self.x_mean) / self.x_std
        out = np.tanh(xs @ self.w1.T + self.b1) @ self.w2.T + self.b2
        return out * self.y_std + self.y_mean

    def to_dict(self) -> dict[str, Any]:
        """JSON-compatible dict of sizes, weights and scaling."""
        d: dict[str, Any] = {"n_in": self.n_in, "hidden": self.hidden, "n_out": self.n_out}
        for k in ("w1", "b1", "w2", "b2", "x_mean", "x_std", "y_mean", "y_std"):
            d[k] = getattr(self, k).tolist()
        return d

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> MLP:
        m = cls(d["n_in"], d["hidden"], d["n_out"])
        for k in ("w1", "b1", "w2", "b2", "x_mean", "x_std", "y_mean", "y_std"):
            setattr(m, k, np.asarray(d[k], float))
        return m
