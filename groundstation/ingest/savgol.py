"""Savitzky-Golay smoothing and differentiation in numpy.

The value (or a derivative) at each sample of the least-squares polynomial of
degree ``order`` fitted to the ``window`` samples centred on it; within half a
window of either end, the polynomial fitted to the first (last) window,
evaluated at the sample. That is ``scipy.signal.savgol_filter`` with
``mode="interp"``, and the tests hold it to scipy's numbers. It is here
because importing ``scipy.signal`` takes 2-3 s, most of a cold ``gcs learn``.
"""

from __future__ import annotations

import math

import numpy as np


def _derivative_rows(offsets: np.ndarray, order: int, deriv: int, delta: float) -> np.ndarray:
    """Matrix mapping polynomial coefficients (increasing powers) to the ``deriv``-th derivative at ``offsets``."""
    rows = np.zeros((offsets.shape[0], order + 1))
    for p in range(deriv, order + 1):
        rows[:, p] = math.perm(p, deriv) * offsets.astype(float) ** (p - deriv)
    return rows / delta**deriv


def savgol(x: np.ndarray, window: int, order: int, deriv: int = 0, delta: float = 1.0) -> np.ndarray:
    """Smooth (``deriv=0``) or differentiate ``x`` along axis 0; ``window`` odd, ``order < window <= len(x)``."""
    x = np.asarray(x, dtype=np.float64)
    n = x.shape[0]
    if window % 2 != 1 or not order < window <= n:
        raise ValueError(f"need an odd window with order < window <= {n}, got window {window}, order {order}")
    half = window // 2
    offsets = np.arange(-half, half + 1)
    fit = np.linalg.pinv(np.vander(offsets, order + 1, increasing=True))  # samples -> coefficients
    centre = _derivative_rows(np.zeros(1, dtype=int), order, deriv, delta) @ fit  # (1, window)
    windows = np.lib.stride_tricks.sliding_window_view(x, window, axis=0)  # (n - window + 1, ..., window)
    out = np.empty_like(x)
    out[half : n - half] = windows @ centre[0]
    edge = _derivative_rows(offsets[:half], order, deriv, delta) @ fit  # first half-window, from the first fit
    out[:half] = np.tensordot(edge, x[:window], axes=(1, 0))
    tail = _derivative_rows(offsets[half + 1 :], order, deriv, delta) @ fit
    out[n - half :] = np.tensordot(tail, x[n - window :], axes=(1, 0))
    return out
