"""Conditional integrals beyond the paper's: a settled-error condition and a fractional order.

The paper's conditional integral (:class:`refrig.control.conditional_integral.ConditionalIntegral`)
adds the error ``e(i) = r_d(i+1) - y(i)`` of output ``j`` to its sum only while
``|e_j(i)| < e_th,j``. After a disturbance that leaves the linear MPC with an offset larger than
``e_th``, nothing is summed any more and the offset stays. :class:`GeneralizedConditionalIntegral`
keeps the paper's law as a special case and changes it in two independent ways:

**When a sample counts** (``settle_window``, ``settle_tol``, ``settle_margin``). The paper
counts a sample of output ``j`` while ``|e_j| < e_th,j``. Here the threshold follows a settled
error: when, over the last ``settle_window`` samples (this one included), the error of output
``j`` has moved by less than ``settle_tol,j`` (its range, max minus min), no input was at a
bound, and the error is not below ``e_th,j``, the threshold of output ``j`` is raised to
``settle_margin`` times the largest error magnitude of that window. A settled error is a
steady-state offset, which is what an integral is for, whatever its size; the transient errors
the paper wants to leave out are the ones that still move. From then on the samples count as
long as their magnitude stays below the raised threshold, so the sum keeps working while the
offset shrinks (the error moves then, but downwards). The threshold falls back to ``e_th,j``
when the error is below ``e_th,j`` again (the paper's regime), when it exceeds the raised
threshold (a new event: a transient the sum must leave out), or when an input reaches a bound
(anti-windup: while an input is saturated, for instance N at 50 Hz in an episode where the
references cannot be held, the error may well be constant, but summing it would only wind the
sum up). ``settle_tol = 0`` never holds (the range is ``>= 0`` and the test is strict): the
threshold stays ``e_th`` and the law is the paper's exactly.

**How the counted samples are accumulated** (``alpha``, ``memory``). The sum becomes the
Grünwald-Letnikov fractional integral of order ``alpha`` in (0, 1] of the counted errors
``ẽ(i)`` (``e(i)`` when counted, 0 otherwise), in units of samples::

    S_alpha(k) = Σ_{m=0}^{min(k, L-1)} w_m ẽ(k - m),   w_0 = 1,  w_m = w_{m-1} (m - 1 + alpha) / m,

the paper's future work. ``w_m = (-1)^m binom(-alpha, m) = Γ(m + alpha) / (Γ(alpha) m!)``; for
``alpha = 1`` every weight is exactly 1 and ``S_1`` is the paper's plain sum. The memory
``L`` is the number of past samples kept (``None``: all of them, the exact Grünwald-Letnikov sum
from the start of the run; its cost grows by one multiply-add per sample, microseconds over a
1400-s run). The reference then is ``r_MPC(k+1) = r_d(k+1) + K_I S_alpha(k)``, as in the paper.

With a time step ``h`` the same weights give ``I^alpha f(t_k) ≈ h^alpha Σ w_m f(t_k - m h)``
(:func:`gl_integral`), first-order accurate in ``h``; the tests compare it with the closed forms
``t^alpha / Γ(alpha + 1)`` (a unit step) and ``t^(alpha + 1) / Γ(alpha + 2)`` (a unit ramp).
"""

from __future__ import annotations

import numpy as np

from refrig.control.conditional_integral import ConditionalIntegral
from refrig.published import PAPER_CONTROLLER


def gl_weights(alpha: float, n: int) -> np.ndarray:
    """The first ``n`` Grünwald-Letnikov weights of the fractional integral of order ``alpha``.

    Parameters
    ----------
    alpha : float
        Order, ``0 < alpha <= 1`` (1: all weights equal 1, the plain sum).
    n : int
        Number of weights, ``>= 1``.

    Returns
    -------
    ndarray
        ``w_0 .. w_{n-1}`` with ``w_0 = 1`` and ``w_m = w_{m-1} (m - 1 + alpha) / m``.
    """
    alpha = _check_alpha(alpha)
    if not (isinstance(n, (int, np.integer)) and n >= 1):
        raise ValueError(f"n must be an integer >= 1, got {n!r}")
    m = np.arange(1, n)
    return np.concatenate([[1.0], np.cumprod((m - 1 + alpha) / m)])


def gl_integral(f, alpha: float, h: float) -> np.ndarray:
    """Grünwald-Letnikov fractional integral of order ``alpha`` of samples ``f(t_k = k h)``.

    Parameters
    ----------
    f : array_like
        Samples ``f(0), f(h), f(2h), ...`` (1-D).
    alpha : float
        Order, ``0 < alpha <= 1``.
    h : float
        Sampling step, ``> 0``.

    Returns
    -------
    ndarray
        ``h^alpha Σ_{m=0}^{k} w_m f((k - m) h)`` for every ``k`` (same length as ``f``).
    """
    f = np.asarray(f, dtype=float).ravel()
    if not (np.isfinite(h) and h > 0):
        raise ValueError(f"h must be a positive step, got {h!r}")
    if f.size == 0:
        return f.copy()
    w = gl_weights(alpha, f.size)
    return h ** alpha * np.convolve(f, w)[: f.size]


def _check_alpha(alpha) -> float:
    alpha = float(alpha)
    if not (0.0 < alpha <= 1.0):
        raise ValueError(f"alpha must be in (0, 1], got {alpha!r}")
    return alpha


class GeneralizedConditionalIntegral(ConditionalIntegral):
    """Conditional integral with a settled-error condition and a fractional order.

    A :class:`refrig.control.conditional_integral.ConditionalIntegral` (``update``, ``reset``,
    ``error_sum``, ``last_included``) with :meth:`note_input` which the controller
    calls with the input it applied (for the anti-windup clause of the settled condition).

    Parameters
    ----------
    K_I : array_like
        Diagonal integral gain, one entry per output (default: the paper's).
    e_th : array_like
        Thresholds of the paper's condition, ``>= 0`` (default: the paper's, °C and K).
    settle_window : int
        Number of samples (this one included) over which the error must have settled, ``>= 2``.
    settle_tol : array_like
        Largest range (max - min) of the error over the window for it to count as settled,
        ``>= 0`` per output, in the output's unit; 0 switches the settled condition off.
    settle_margin : float
        The raised threshold is this factor (> 1) times the settled error's largest magnitude.
    alpha : float
        Order of the Grünwald-Letnikov integral, in (0, 1]; 1 is the plain sum.
    memory : int or None
        Number of past samples in the Grünwald-Letnikov sum (``>= 1``); None keeps all.
    filter_s, Ts_s : float
        The low-pass of the condition's error (s; 0, the raw error) and the sampling period, as
        in :class:`~refrig.control.conditional_integral.ConditionalIntegral`: every part of the
        condition (the threshold, the settled window, the releases) reads the filtered error,
        the sum the raw one.

    Attributes
    ----------
    error_sum : ndarray
        ``S_alpha(k)`` after the last update.
    last_included : ndarray of bool
        Which outputs the last update counted.
    last_settled : ndarray of bool
        Which outputs the last update counted above ``e_th`` (under a raised threshold).
    threshold : ndarray
        The thresholds in force (``e_th`` unless raised after a settled error).
    """

    def __init__(self, K_I=PAPER_CONTROLLER.K_I, e_th=PAPER_CONTROLLER.e_th,
                 settle_window: int = 15,
                 settle_tol=0.0, settle_margin: float = 1.5, alpha: float = 1.0,
                 memory: int | None = None, filter_s: float = 0.0, Ts_s: float = 1.0):
        # checks K_I, e_th, filter_s and Ts_s
        super().__init__(K_I=K_I, e_th=e_th, filter_s=filter_s, Ts_s=Ts_s)
        settle_tol = np.broadcast_to(np.asarray(settle_tol, dtype=float).ravel(),
                                     self.K_I.shape)
        if np.any(~np.isfinite(settle_tol)) or np.any(settle_tol < 0):
            raise ValueError(f"settle_tol must be finite and >= 0, got {settle_tol}")
        if not (np.isfinite(settle_margin) and settle_margin > 1):
            raise ValueError(f"settle_margin must be a finite number > 1, got {settle_margin!r}")
        if not (isinstance(settle_window, (int, np.integer)) and settle_window >= 2):
            raise ValueError(f"settle_window must be an integer >= 2 samples, got "
                             f"{settle_window!r}")
        if memory is not None and not (isinstance(memory, (int, np.integer)) and memory >= 1):
            raise ValueError(f"memory must be None or an integer >= 1 samples, got {memory!r}")
        self.settle_window = int(settle_window)
        self.settle_tol = settle_tol.copy()
        self.settle_margin = float(settle_margin)
        self.alpha = _check_alpha(alpha)
        self.memory = None if memory is None else int(memory)
        self.reset()

    def reset(self) -> None:
        """Empty the sum, the histories and the condition's filter."""
        super().reset()
        p = self.K_I.size
        self.error_sum = np.zeros(p)
        self.last_included = np.zeros(p, dtype=bool)
        self.last_settled = np.zeros(p, dtype=bool)
        self.threshold = self.e_th.copy()
        self._window: list[np.ndarray] = []      # condition's errors, last settle_window
        self._saturated: list[bool] = []          # input at a bound, per sample noted
        self._buffer = np.zeros((256, p))         # ẽ(i), oldest first
        self._n_counted = 0
        self._weights = gl_weights(self.alpha, 256)

    def note_input(self, u, u_min, u_max, rtol: float = 1e-9) -> None:
        """Record whether the input applied after the last update is at (or beyond) a bound."""
        u, lo, hi = (np.asarray(v, dtype=float).ravel() for v in (u, u_min, u_max))
        tol = rtol * np.maximum(1.0, np.abs(hi - lo))
        self._saturated.append(bool(np.any(u <= lo + tol) or np.any(u >= hi - tol)))
        del self._saturated[:-self.settle_window]

    def _settled(self) -> np.ndarray:
        W = self.settle_window
        if len(self._window) < W or np.all(self.settle_tol == 0):
            return np.zeros(self.n_outputs, dtype=bool)
        E = np.array(self._window[-W:])
        # the inputs that acted on these W errors: those applied after the previous W - 1
        # updates (the newest error was measured under the input of the update before it)
        sat = self._saturated[-(W - 1):] if W > 1 else []
        if len(sat) < W - 1 or any(sat):
            return np.zeros(self.n_outputs, dtype=bool)
        return (E.max(axis=0) - E.min(axis=0)) < self.settle_tol

    def _input_saturated(self) -> bool:
        return bool(self._saturated and self._saturated[-1])

    def update(self, r_d_next, y) -> np.ndarray:
        """Count the current sample (if below the threshold in force) and return ``r_MPC(k+1)``,
        that is ``r_d(k+1) + K_I S_alpha(k)`` (arguments as the paper's ``update``: the desired
        reference ``r_d(k+1)`` and the measured output ``y(k)``)."""
        r, e, e_c = self._errors(r_d_next, y)
        self._window.append(e_c)
        del self._window[:-self.settle_window]
        mag = np.abs(e_c)
        raised = self.threshold > self.e_th
        # fall back to e_th: back in the paper's regime, a new transient, or an input at a bound
        release = raised & ((mag < self.e_th) | (mag >= self.threshold)
                            | self._input_saturated())
        self.threshold = np.where(release, self.e_th, self.threshold)
        settled = self._settled() & (mag >= self.threshold)
        if settled.any():
            window_max = np.abs(np.array(self._window)).max(axis=0)
            self.threshold = np.where(settled, self.settle_margin * window_max, self.threshold)
        self.last_included = mag < self.threshold
        self.last_settled = self.last_included & (mag >= self.e_th)
        e_counted = np.where(self.last_included, e, 0.0)
        # the Grünwald-Letnikov sum, also for alpha = 1 (weights exactly 1: the paper's sum)
        k = self._n_counted
        if k == self._buffer.shape[0]:
            self._buffer = np.vstack([self._buffer, np.zeros_like(self._buffer)])
            self._weights = gl_weights(self.alpha, self._buffer.shape[0])
        self._buffer[k] = e_counted
        self._n_counted = k + 1
        first = 0 if self.memory is None else max(0, k + 1 - self.memory)
        # newest first: w_0 ẽ(k) + w_1 ẽ(k-1) + ... + w_(k-first) ẽ(first)
        recent = self._buffer[first:k + 1][::-1]
        self.error_sum = self._weights[:recent.shape[0]] @ recent
        return r + self.K_I * self.error_sum
