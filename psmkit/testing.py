"""Contract tests for psmkit plugins (work in progress)."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

__all__ = ["raise_motion"]


def raise_motion(
    high: float = 2.0,
    *,
    low: float = 0.2,
    others: Sequence[float] = (0.1, 0.2, 0.5),
    rest: int = 40,
    rise: int = 100,
    hold: int = 30,
    lower: bool = False,
    tail: int = 30,
    noise: float = 0.0,
    seed: int = 0,
) -> np.ndarray:
    """Joint angles [rad] of an arm raise in the arm convention (:data:`psmkit.kinematics.ARM_JOINTS`).

    ``shoulder_abduction`` rests at ``low`` for ``rest`` samples, rises to
    ``high`` along a cosine ramp of ``rise`` samples and holds for ``hold``;
    with ``lower`` it comes down the same ramp and rests ``tail`` more
    samples (a whole repetition, as a motion-capture file holds it). The
    other three joints stay at ``others``. ``noise`` [rad] adds Gaussian
    sensor noise (seeded). The example inputs of the built-in datasets
    (:meth:`psmkit.DatasetSource.example`) are made from it.

    Returns
    -------
    array, shape (T, 4)
    """
    ramp = 0.5 * (1 - np.cos(np.linspace(0.0, np.pi, rise)))
    pieces = [np.zeros(rest), ramp, np.ones(hold)]
    if lower:
        pieces += [ramp[::-1], np.zeros(tail)]
    elevation = low + (high - low) * np.concatenate(pieces)
    q = np.column_stack([elevation, *(np.full(elevation.size, float(v)) for v in others)])
    if noise:
        q = q + np.random.default_rng(seed).normal(scale=noise, size=q.shape)
    return q
