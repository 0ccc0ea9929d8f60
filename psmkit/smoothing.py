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

import functools

import numpy as np
from scipy.interpolate import make_smoothing_spline
from scipy.ndimage import convolve1d
from scipy.signal import oaconvolve, savgol_coeffs, savgol_filter

from psmkit.errors import ConfigError, TooFewSamplesError

__all__ = ["derivatives", "is_uniform"]

#: Relative tolerance on the sampling interval under which a series counts as uniform.
UNIFORM_RTOL = 1e-3
#: The smoothing spline's equivalent-kernel bandwidth is ``window_s`` divided by this.
SPLINE_BANDWIDTH_DIVISOR = 6.0
#: Savitzky-Golay windows up to this many samples are convolved directly (``convolve1d``,
#: as ``savgol_filter`` does), longer ones by FFT; the end fits are cached linear maps either
#: way. The direct convolution costs T x window, and the window grows with the sampling
#: rate (0.1 s is 10,001 samples at 100 kHz: 3 x 100k samples took 30 s); the FFT costs
#: T log T and agrees to round-off (4e-13 of the peak, measured).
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
    """``savgol_filter(y, window, order, deriv, delta, axis=0, mode="interp")``, faster.

    Inside, the same convolution (``convolve1d``, by FFT beyond :data:`DIRECT_WINDOW`
    samples); at each end, the same least-squares polynomial fitted to the first
    (last) window, applied as a cached linear map instead of one ``polyfit`` per call
    (savgol_filter's edge fits were half of the time to grade a demonstration).
    Agrees with savgol_filter to round-off.
    """
    if deriv > order:
        return savgol_filter(y, window, order, deriv=deriv, delta=delta, axis=0, mode="interp")
    columns = y.reshape(y.shape[0], -1)
    coefficients = savgol_coeffs(window, order, deriv=deriv, delta=delta)
    T, half = columns.shape[0], window // 2
    if window <= DIRECT_WINDOW:
        out = convolve1d(columns, coefficients, axis=0, mode="constant")
    else:
        out = np.empty_like(columns)
        out[half : T - half] = oaconvolve(columns, coefficients[:, None], mode="valid", axes=0)
    fit, first, last = _edge_maps(window, order, deriv)
    scale = 1.0 / delta**deriv
    out[:half] = (first @ (fit @ columns[:window])) * scale
    out[T - half :] = (last @ (fit @ columns[T - window :])) * scale
    return out.reshape(y.shape)


@functools.lru_cache(maxsize=32)
def _edge_maps(window: int, order: int, deriv: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The least-squares polynomial of degree ``order`` through a window of unit-spaced
    samples (savgol_filter's interp mode), in centred, scaled positions: the map from the
    samples to its coefficients (order + 1, window), and the ``deriv``-th derivative of
    the monomials at the first and last ``window // 2`` positions (half, order + 1).
    Memory linear in the window (a window-squared map would grow with T squared at a
    fixed duration)."""
    half = window // 2
    centre = 0.5 * (window - 1)
    scale = max(centre, 1.0)
    powers = np.arange(order + 1)
    fit = np.linalg.pinv(((np.arange(window) - centre) / scale)[:, None] ** powers)
    factor = np.ones(order + 1)
    for k in range(deriv):
        factor = factor * (powers - k)
    exponents = np.maximum(powers - deriv, 0)

    def monomials(positions: np.ndarray) -> np.ndarray:
        return factor * ((positions - centre) / scale)[:, None] ** exponents / scale**deriv

    return fit, monomials(np.arange(half, dtype=float)), monomials(np.arange(window - half, window, dtype=float))
