"""Tests for skills.lwr (Lopes 2006, section 2.3.2): exactness, fitting, eq. 2.14 derivative, kernels, state."""

import json

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from skills import lwr
from skills.lwr import LWR


def _fit(model: LWR, X, Y) -> LWR:
    return model.fit(np.asarray(X), np.asarray(Y))


@pytest.mark.parametrize("width", [10.0, 0.3])  # one kernel / many kernels
def test_exact_on_linear_data(width):
    rng = np.random.default_rng(0)
    A, b = rng.normal(size=(2, 3)), rng.normal(size=2)
    X = rng.uniform(-1, 1, (600, 3))
    X = np.vstack([X, X[::-1]])  # a second pass: kernels created late in the first pass see all the data
    m = _fit(LWR(3, 2, width=width, threshold=1.0), X, X @ A.T + b)
    assert (m.n_kernels == 1) == (width == 10.0)
    Xt = rng.uniform(-1, 1, (200, 3))
    np.testing.assert_allclose(m.predict(Xt), Xt @ A.T + b, atol=1e-6)
    np.testing.assert_allclose(m.jacobian(Xt[0]), A, atol=1e-6)


def test_fits_sin_1d():
    rng = np.random.default_rng(1)
    X = rng.uniform(-np.pi, np.pi, (2000, 1))
    m = _fit(LWR(1, 1, width=0.3, threshold=1.0), X, np.sin(X))
    Xt = np.linspace(-3.0, 3.0, 300)[:, None]
    rms = np.sqrt(np.mean((m.predict(Xt) - np.sin(Xt)) ** 2))
    assert rms < 0.02, rms


def _f2(X):
    return np.stack([np.sin(2 * X[:, 0]) * np.cos(X[:, 1]), X[:, 0] * X[:, 1] ** 2], axis=1)


def test_fits_smooth_2d():
    rng = np.random.default_rng(2)
    X = rng.uniform(-1, 1, (3000, 2))
    m = _fit(LWR(2, 2, width=0.2, threshold=1.0), X, _f2(X))
    Xt = rng.uniform(-0.9, 0.9, (500, 2))
    rms = np.sqrt(np.mean((m.predict(Xt) - _f2(Xt)) ** 2))
    assert rms < 0.05, rms


def _central_fd(state, x, h=1e-5):
    cols = []
    for i in range(x.size):
        e = np.zeros_like(x)
        e[i] = h
        cols.append((lwr.predict(state, x + e) - lwr.predict(state, x - e)) / (2 * h))
    return np.stack(cols, axis=1)


def test_jacobian_matches_finite_differences():
    rng = np.random.default_rng(3)
    X = rng.uniform(-1, 1, (1500, 2))
    m = _fit(LWR(2, 2, width=0.25, threshold=0.8), X, _f2(X))
    assert m.n_kernels > 5
    pts = rng.uniform(-1.2, 1.2, (20, 2))
    for x in pts:
        np.testing.assert_allclose(m.jacobian(x), _central_fd(m.state, x), rtol=1e-4, atol=1e-7)
    batch = m.jacobian(pts)
    assert batch.shape == (20, 2, 2)
    np.testing.assert_allclose(batch[3], m.jacobian(pts[3]))


def test_new_kernel_only_beyond_threshold():
    width, thr = 0.5, 1.5  # creation distance = thr * width = 0.75 in x units
    s = lwr.init(1, 1, width=width, threshold=thr)
    s = lwr.update(s, [0.0], [0.0])
    assert s.n_kernels == 1
    for x in [0.7, -0.74, 0.3]:
        s = lwr.update(s, [x], [x])
        assert s.n_kernels == 1
    s = lwr.update(s, [0.76], [0.0])
    assert s.n_kernels == 2
    np.testing.assert_allclose(s.centres[:, 0], [0.0, 0.76])
    s = lwr.update(s, [1.5], [0.0])  # 0.74 from 0.76: no new kernel
    assert s.n_kernels == 2


def test_max_kernels_cap():
    s = lwr.init(1, 1, width=0.1, threshold=1.0, max_kernels=3)
    for x in np.linspace(0, 10, 50):
        s = lwr.update(s, [x], [x])
    assert s.n_kernels == 3


def test_forgetting_follows_changed_target():
    rng = np.random.default_rng(4)
    m = LWR(1, 1, width=0.4, threshold=1.0, forgetting=0.99)
    X1 = rng.uniform(-2, 2, (1500, 1))
    _fit(m, X1, np.sin(X1))
    X2 = rng.uniform(-2, 2, (1500, 1))
    _fit(m, X2, np.cos(X2) + 0.5)
    Xt = np.linspace(-1.8, 1.8, 100)[:, None]
    err_new = np.sqrt(np.mean((m.predict(Xt) - (np.cos(Xt) + 0.5)) ** 2))
    err_old = np.sqrt(np.mean((m.predict(Xt) - np.sin(Xt)) ** 2))
    assert err_new < 0.03 < 0.3 < err_old, (err_new, err_old)


def test_state_round_trips_through_json_exactly():
    rng = np.random.default_rng(5)
    X = rng.uniform(-1, 1, (200, 2))
    m = _fit(LWR(2, 2, width=np.array([0.3, 0.5]), threshold=1.0, forgetting=0.995), X, _f2(X))
    d = json.loads(json.dumps(m.to_dict()))
    s2 = lwr.from_dict(d)
    for name in ("centres", "R", "Q", "B", "W"):
        np.testing.assert_array_equal(getattr(s2, name), getattr(m.state, name))
    for name in ("forgetting", "threshold", "ridge", "max_kernels", "n_samples"):
        assert getattr(s2, name) == getattr(m.state, name)
    x = np.array([0.1, -0.2])
    np.testing.assert_array_equal(LWR.from_dict(d).predict(x), m.predict(x))
    empty = lwr.from_dict(json.loads(json.dumps(lwr.init(3, 2, width=1.0, threshold=1.0).to_dict())))
    assert empty.n_kernels == 0 and empty.n_in == 3 and empty.n_out == 2
    np.testing.assert_array_equal(lwr.predict(empty, np.zeros(3)), np.zeros(2))


def test_far_query_is_finite():
    s = lwr.init(1, 1, width=0.1, threshold=1.0)
    for x in np.linspace(0, 1, 50):
        s = lwr.update(s, [x], [2 * x])
    y = lwr.predict(s, [100.0])
    assert np.all(np.isfinite(y)) and np.all(np.isfinite(lwr.jacobian(s, [100.0])))


@settings(max_examples=25, deadline=None)
@given(
    seed=st.integers(0, 2**31 - 1),
    n_in=st.integers(1, 3),
    n_out=st.integers(1, 3),
    width=st.floats(0.3, 3.0),
)
def test_jacobian_of_random_linear_maps(seed, n_in, n_out, width):
    rng = np.random.default_rng(seed)
    A, b = rng.normal(size=(n_out, n_in)), rng.normal(size=n_out)
    X = rng.uniform(-1, 1, (60 * n_in + 40, n_in))
    s = lwr.init(n_in, n_out, width=width, threshold=1.0)
    # Two passes: a kernel created late in the first pass has seen too few samples to be exact.
    for x in np.vstack([X, X]):
        s = lwr.update(s, x, A @ x + b)
    x = rng.uniform(-0.8, 0.8, n_in)
    J = lwr.jacobian(s, x)
    assert J.shape == (n_out, n_in)
    np.testing.assert_allclose(J, A, atol=1e-5)
    np.testing.assert_allclose(J, _central_fd(s, x), rtol=1e-4, atol=1e-6)
