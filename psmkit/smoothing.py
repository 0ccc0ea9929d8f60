"""Smoothing differentiators for sampled signals.

Velocities and accelerations of demonstrations come from a smoothing
differentiator, never from raw finite differences of noisy data. Uniformly
sampled series use a Savitzky-Golay filter (``scipy.signal.savgol_filter``);
non-uniform ones a penalised cubic smoothing spline
(``scipy.interpolate.make_smoothing_spline``) whose penalty follows from the
same window: ``lam = rate * (window_s / 6)**4`` with ``rate`` the mean
sampling rate [Hz], an equivalent-kernel bandwidth of ``window_s / 6``, about
the smoothing of the Savitzky-Golay filter. (Choosing the penalty by GCV, the
scipy default, is unreliable here: on some irregular samplings GCV picks an
enormous penalty and flattens the signal; a 1 Hz sine's velocity came out
100 % wrong on 3 of 60 random samplings of 600 points.)
"""

from __future__ import annotations

import numpy as np
from scipy.interpolate import make_smoothing_spline
from scipy.signal import savgol_filter

from psmkit.errors import ConfigError, TooFewSamplesError

__all__ = ["derivatives", "is_uniform"]

#: Relative tolerance on the sampling interval under which a series counts as uniform.
UNIFORM_RTOL = 1e-3
#: The smoothing spline's equivalent-kernel bandwidth is ``window_s`` divided by this.
SPLINE_BANDWIDTH_DIVISOR = 6.0


def is_uniform(t: np.ndarray) -> bool:
    """Whether time stamps ``t`` (shape (T,), s) are evenly spaced."""
    dt = np.diff(t)
    return bool(dt.size) and float(np.ptp(dt)) <= UNIFORM_RTOL * float(np.mean(dt))


def derivatives(
    t: np.ndarray,
    y: np.ndarray,
    window_s: float = 0.1,
    polyorder: int = 3,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Smoothed value, first and second time derivative of a sampled signal.

    Parameters
    ----------
    t : array, shape (T,)
        Strictly increasing time stamps [s].
    y : array, shape (T,) or (T, n)
        Samples, one row per time stamp.
    window_s : float
        Smoothing window [s] of the Savitzky-Golay filter (rounded to an odd
        sample count, at least ``polyorder + 2``); for non-uniform time
        stamps it sets the smoothing spline's penalty (see the module docstring).
    polyorder : int
        Polynomial order of the Savitzky-Golay filter.

    Returns
    -------
    y_smooth, dy, ddy : arrays, each of the shape of ``y``
        Smoothed signal, its first [unit/s] and second [unit/s^2] derivative.
    """
    t = np.asarray(t, dtype=float)
    y = np.asarray(y, dtype=float)
    if window_s <= 0:
        raise ConfigError(f"smoothing window must be positive, got {window_s} s")
    n_samples = t.shape[0]
    if n_samples < polyorder + 2:
        raise TooFewSamplesError(
            f"{n_samples} samples cannot be smoothed with a polynomial of order {polyorder}; "
            f"need at least {polyorder + 2}"
        )
    if is_uniform(t):
        dt = float(np.mean(np.diff(t)))
        window = int(round(window_s / dt)) | 1
        window = max(window, (polyorder + 2) | 1)
        if window > n_samples:
            window = n_samples if n_samples % 2 else n_samples - 1
        order = min(polyorder, window - 1)
        smooth = savgol_filter(y, window, order, deriv=0, axis=0, mode="interp")
        first = savgol_filter(y, window, order, deriv=1, delta=dt, axis=0, mode="interp")
        second = savgol_filter(y, window, order, deriv=2, delta=dt, axis=0, mode="interp")
        return smooth, first, second
    columns = y.reshape(n_samples, -1)
    rate = (n_samples - 1) / float(t[-1] - t[0])
    penalty = rate * (window_s / SPLINE_BANDWIDTH_DIVISOR) ** 4
    outputs = [np.empty_like(columns) for _ in range(3)]
    for j in range(columns.shape[1]):
        spline = make_smoothing_spline(t, columns[:, j], lam=penalty)
        for k in range(3):
            outputs[k][:, j] = spline(t, nu=k)
    return tuple(out.reshape(y.shape) for out in outputs)  # type: ignore[return-value]
