"""An online estimate of the measurement noise's σ, for estimators that adapt their gain to it.

A Kalman filter designed for the sensors' datasheet noise (:data:`refrig.plant.sensors.SENSOR_SIGMA`)
is slow where the noise is smaller than designed: it then averages measurements that needed no
averaging, and a disturbance or a model error is removed later than a faster filter would remove
it. A filter designed for a noise-free measurement passes the whole noise to the inputs when there
is noise. The noise a bench really has is between, and it can be read off the measurements
themselves: that is what this module does (an innovation-free form of the adaptive estimation of
the measurement covariance, Mehra 1970).

**The statistic.** The second difference of a measured output,

    Δ²y(k) = y(k) - 2 y(k-1) + y(k-2),

removes its level and its slope. For a white measurement noise of σ it has the variance
``(1 + 4 + 1) σ² = 6 σ²``; the plant's own output, sampled at 1 s with time constants of tens of
seconds, contributes its curvature only, which is small except in the few samples after a step.
The estimate is a robust scale of the last ``window`` second differences,

    σ̂ = 1.4826 median(abs(Δ²y)) / √6,

the median absolute value (around zero: Δ²y has no mean) scaled to a Gaussian's σ
(1.4826 = 1 / Φ⁻¹(3/4)). The median ignores the few large values a step leaves, where a standard
deviation would be pulled up by them. Until ``window`` second differences exist the estimate is
None (the caller keeps its design value).

With a window of n second differences the estimate's relative standard error is about
``1.17 / √n`` for independent samples (the median's efficiency); neighbouring second
differences share samples (their correlation is -2/3 at lag 1 and 1/6 at lag 2), which widens it
to about ``1.37 / √n``: 18 % for the 60-s window the study uses (``tests/test_noise_scale.py``
measures it).
"""

from __future__ import annotations

from collections import deque

import numpy as np

__all__ = ["MAD_TO_SIGMA", "NoiseScaleEstimator", "design_sigma"]

#: Factor from the median absolute deviation of a Gaussian to its σ, 1 / Φ⁻¹(3/4).
MAD_TO_SIGMA = 1.482602218505602


class NoiseScaleEstimator:
    """Running robust estimate of the white measurement noise σ of each output.

    Parameters
    ----------
    n_outputs : int
        Number of outputs.
    window : int
        Number of second differences the estimate uses (samples; ≥ 5).

    Examples
    --------
    >>> import numpy as np
    >>> est = NoiseScaleEstimator(1, window=2000)
    >>> rng = np.random.default_rng(0)
    >>> for k in range(2002):
    ...     sigma = est.update([0.01 * k + 0.05 * rng.standard_normal()])
    >>> round(float(sigma[0]), 2)  # the ramp does not count, the noise does
    0.05
    """

    def __init__(self, n_outputs: int, window: int):
        if not (isinstance(n_outputs, (int, np.integer)) and n_outputs >= 1):
            raise ValueError(f"n_outputs must be an integer >= 1, got {n_outputs!r}")
        if not (isinstance(window, (int, np.integer)) and window >= 5):
            raise ValueError(f"window must be an integer number of samples >= 5, got {window!r}")
        self.n_outputs = int(n_outputs)
        self.window = int(window)
        self.reset()

    def reset(self) -> None:
        """Forget every measurement."""
        self._y = deque(maxlen=3)
        self._d2 = deque(maxlen=self.window)

    def update(self, y) -> np.ndarray | None:
        """Add the measurement of a sample; return σ̂ per output (output units), or None while
        fewer than ``window`` second differences exist.

        Raises
        ------
        ValueError
            If ``y`` does not have ``n_outputs`` finite entries.
        """
        y = np.asarray(y, dtype=float).ravel()
        if y.shape != (self.n_outputs,) or not np.all(np.isfinite(y)):
            raise ValueError(f"y must be {self.n_outputs} finite numbers, got {y}")
        self._y.append(y)
        if len(self._y) == 3:
            self._d2.append(self._y[2] - 2.0 * self._y[1] + self._y[0])
        return self.sigma

    @property
    def sigma(self) -> np.ndarray | None:
        """The current σ̂ per output, or None before the window is full."""
        if len(self._d2) < self.window:
            return None
        return MAD_TO_SIGMA * np.median(np.abs(np.array(self._d2)), axis=0) / np.sqrt(6.0)


def design_sigma(sigma, floor) -> tuple[tuple[int, ...], np.ndarray]:
    """The σ an adaptive filter is designed for, from the measured σ̂: at least ``floor``, rounded
    to a quarter octave (a factor of 2^(1/4)), so that a run uses a handful of designs, each
    solved once and kept.

    Returns
    -------
    key : tuple of int
        The exponents ``k`` of the design, ``σ = 2^(k/4)`` per output: the key of its filter.
    sigma : ndarray
        The design σ per output (output units).

    Examples
    --------
    >>> design_sigma([0.05, 0.0], floor=[1e-3, 1e-3])
    ((-17, -40), array([0.05255603, 0.00097656]))
    """
    floored = np.maximum(np.asarray(sigma, dtype=float), np.asarray(floor, dtype=float))
    key = tuple(int(v) for v in np.round(4.0 * np.log2(floored)))
    return key, 2.0 ** (np.array(key) / 4.0)
