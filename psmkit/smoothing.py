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
from scipy.signal import oaconvolve, savgol_coeffs, savgol_filter

from psmkit.errors import ConfigError, TooFewSamplesError

__all__ = ["derivatives", "is_uniform"]

#: Relative tolerance on the sampling interval under which a series counts as uniform.
UNIFORM_RTOL = 1e-3
#: The smoothing spline's equivalent-kernel bandwidth is ``window_s`` divided by this.
SPLINE_BANDWIDTH_DIVISOR = 6.0
#: Savitzky-Golay windows up to this many samples are filtered directly (``savgol_filter``);
#: longer ones by FFT convolution. The direct filter costs T x window, and the window
#: grows with the sampling rate (0.1 s is 10,001 samples at 100 kHz: 3 x 100k samples
#: took 30 s); the FFT costs T log T and agrees to round-off (4e-13 of the peak, measured).
DIRECT_WINDOW = 255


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
        return tuple(_savgol(y, window, order, deriv, dt) for deriv in range(3))  # type: ignore[return-value]
    columns = y.reshape(n_samples, -1)
    rate = (n_samples - 1) / float(t[-1] - t[0])
    penalty = rate * (window_s / SPLINE_BANDWIDTH_DIVISOR) ** 4
    outputs = [np.empty_like(columns) for _ in range(3)]
    for j in range(columns.shape[1]):
        spline = make_smoothing_spline(t, columns[:, j], lam=penalty)
        for k in range(3):
            outputs[k][:, j] = spline(t, nu=k)
    return tuple(out.reshape(y.shape) for out in outputs)  # type: ignore[return-value]


def _savgol(y: np.ndarray, window: int, order: int, deriv: int, delta: float) -> np.ndarray:
    """``savgol_filter(y, window, order, deriv, delta, axis=0, mode="interp")``, by FFT beyond
    :data:`DIRECT_WINDOW` samples: the same convolution inside, the same polynomial fit to
    the first and last window at the ends."""
    if window <= DIRECT_WINDOW or deriv > order:
        return savgol_filter(y, window, order, deriv=deriv, delta=delta, axis=0, mode="interp")
    columns = y.reshape(y.shape[0], -1)
    coefficients = savgol_coeffs(window, order, deriv=deriv, delta=delta)
    out = np.empty_like(columns)
    half = window // 2
    out[half : columns.shape[0] - half] = oaconvolve(columns, coefficients[:, None], mode="valid", axes=0)
    positions = np.arange(window, dtype=float)
    for start, stop, first in ((0, half, 0), (columns.shape[0] - half, columns.shape[0], columns.shape[0] - window)):
        fit = np.polyfit(positions, columns[first : first + window], order)  # (order + 1, m), highest first
        for _ in range(deriv):
            fit = fit[:-1] * np.arange(fit.shape[0] - 1, 0, -1)[:, None]
        out[start:stop] = np.polyval(fit, np.arange(start - first, stop - first, dtype=float)[:, None]) / delta**deriv
    return out.reshape(y.shape)
