"""Smoothing differentiators against analytic derivatives."""

from __future__ import annotations

import numpy as np
import pytest

import psmkit
from psmkit.smoothing import derivatives, is_uniform

OMEGA = 2 * np.pi  # a 1 Hz sine: velocity amplitude 6.28 rad/s, acceleration 39.5 rad/s^2
NOISE = 1e-3  # rad


def sine(t):
    return np.sin(OMEGA * t), OMEGA * np.cos(OMEGA * t), -(OMEGA**2) * np.sin(OMEGA * t)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_uniform_300hz_noisy_sine(seed):
    rng = np.random.default_rng(seed)
    t = np.arange(0.0, 2.0, 1 / 300)
    assert is_uniform(t)
    y, v, a = sine(t)
    smooth, velocity, acceleration = derivatives(t, y + NOISE * rng.standard_normal(t.size), window_s=0.1)
    inner = slice(15, -15)  # half a window from each end
    assert np.max(np.abs(smooth - y)) < 2e-3
    assert np.max(np.abs(velocity - v)[inner]) < 0.08  # 1.3 % of the velocity amplitude
    assert np.max(np.abs(velocity - v)) < 0.15
    assert np.max(np.abs(acceleration - a)[inner]) < 2.5
    raw = np.gradient(y + NOISE * rng.standard_normal(t.size), t)
    assert np.sqrt(np.mean((velocity - v) ** 2)) < 0.25 * np.sqrt(np.mean((raw - v) ** 2))


# Seeds 0, 37 and 49 are samplings on which a GCV-chosen spline penalty flattened the sine.
@pytest.mark.parametrize("seed", [0, 1, 37, 49])
def test_non_uniform_noisy_sine_uses_a_smoothing_spline(seed):
    rng = np.random.default_rng(seed)
    t = np.sort(rng.uniform(0.0, 2.0, 600))
    assert not is_uniform(t)
    y, v, a = sine(t)
    y_noisy = np.sin(OMEGA * t) + NOISE * np.random.default_rng(seed + 100).standard_normal(t.size)
    _, velocity, acceleration = derivatives(t, y_noisy, window_s=0.1)
    inner = (t > 0.05) & (t < 1.95)
    assert np.max(np.abs(velocity - v)[inner]) < 0.08
    assert np.sqrt(np.mean((velocity - v) ** 2)) < 0.03
    assert np.max(np.abs(acceleration - a)[inner]) < 4.0


def test_non_uniform_window_sets_the_smoothing():
    rng = np.random.default_rng(3)
    t = np.sort(rng.uniform(0.0, 2.0, 600))
    y = np.sin(OMEGA * t) + 0.01 * rng.standard_normal(t.size)
    v = OMEGA * np.cos(OMEGA * t)
    rough = derivatives(t, y, window_s=0.05)[1]
    smooth = derivatives(t, y, window_s=0.2)[1]
    # on 10 mrad noise the longer window removes most of the velocity noise (RMS 0.26 -> 0.06 rad/s)
    assert np.sqrt(np.mean((smooth - v) ** 2)) < np.sqrt(np.mean((rough - v) ** 2)) / 3


def test_cubic_is_differentiated_exactly_and_columns_keep_their_shape():
    t = np.linspace(0.0, 1.0, 101)
    y = np.column_stack([t**3, 2 * t - 1])
    smooth, velocity, acceleration = derivatives(t, y, window_s=0.1, polyorder=3)
    assert smooth.shape == velocity.shape == acceleration.shape == (101, 2)
    np.testing.assert_allclose(velocity[:, 0], 3 * t**2, atol=1e-9)
    np.testing.assert_allclose(acceleration[:, 0], 6 * t, atol=1e-7)
    np.testing.assert_allclose(velocity[:, 1], 2.0, atol=1e-9)


def test_window_longer_than_the_series_is_shortened():
    t = np.linspace(0.0, 0.1, 12)
    _, velocity, _ = derivatives(t, 3 * t, window_s=10.0)
    np.testing.assert_allclose(velocity, 3.0, atol=1e-9)


def test_is_uniform_tolerates_rounding_only():
    t = np.arange(100) / 100.0
    assert is_uniform(t + 1e-9 * np.sin(np.arange(100)))
    assert not is_uniform(np.r_[t[:50], t[50:] + 0.002])


def test_errors():
    t = np.linspace(0, 1, 20)
    with pytest.raises(psmkit.ConfigError, match=r"smoothing window must be positive, got 0 s"):
        derivatives(t, t, window_s=0)
    with pytest.raises(psmkit.TooFewSamplesError, match="4 samples cannot be smoothed with a polynomial of order 3; need at least 5"):
        derivatives(t[:4], t[:4])
