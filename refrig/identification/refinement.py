"""Output-error refinement of a continuous-time state-space model (stage 3 of the identification).

From a start ``(A, B)``, the model in a stable block-companion parametrization is simulated
exactly under zero-order-hold inputs from ``x = 0`` for every identification experiment, and the
weighted simulation error is minimised with :func:`scipy.optimize.least_squares` (``C`` solved
linearly, variable projection). :func:`to_modal_form` gives the result a real modal realization.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
import scipy.linalg as sla
from scipy.optimize import least_squares
from scipy.signal import lfilter

from refrig.control.lti import zoh_discretize

__all__ = ["RefinementReport", "output_weights", "refine_output_error", "to_modal_form"]


# --------------------------------------------------------------------------------------------
# Stable block-companion parametrization
# --------------------------------------------------------------------------------------------
#
# A is block diagonal with 2x2 blocks in companion form [[0, 1], [-a0, -a1]]. A second-order block
# is stable if and only if a0 > 0 and a1 > 0 (Routh-Hurwitz), so a0 = exp(θ0), a1 = exp(θ1) makes
# every parameter vector a stable model; a block can hold two real poles or a complex pair and can
# move between the two. (An odd order adds one 1x1 block, pole -exp(θ).) The realization is made
# unique by fixing, per block, the column of B of one input ("the normalising input") to (0, 1)
# (or 1 for a 1x1 block): the similarity transforms that keep a companion block are the
# polynomials αI + βM in it, two per block, and this removes exactly them. The other columns of B
# are free. C (and D if asked for) enter the outputs linearly: for given (A, B) they are solved by
# linear least squares (variable projection, Golub and Pereyra 1973), so the search runs over
# (A, B) only, 8 numbers for a fourth-order 2x2 model.

#: Bounds on the log-parameters, so that a wild trial step cannot overflow ``exp``; they allow
#: poles from about 1e-9 to 1e8 1/s, far outside anything the data can support.
_LOG_BOUNDS = (-40.0, 40.0)


@dataclass(frozen=True)
class _Structure:
    block_sizes: tuple[int, ...]
    norm_input: tuple[int, ...]   # per block, the input whose B column is fixed
    m: int


def _real_modes(A: np.ndarray) -> list[tuple[complex, list[np.ndarray]]]:
    """Eigenvalues of ``A`` with real invariant-subspace bases, slowest first.

    A real eigenvalue gives one column (its eigenvector); a pair ``σ ± jω`` gives the two columns
    ``[Re v, Im v]`` of the eigenvector of ``σ + jω``, in which ``A`` acts as ``[[σ, ω], [-ω, σ]]``.
    """
    ev, V = np.linalg.eig(A)
    tol = 1e-9 * max(1.0, float(np.max(np.abs(ev))))
    pos = [i for i in range(len(ev)) if ev[i].imag > tol]
    neg = [i for i in range(len(ev)) if ev[i].imag < -tol]
    if len(pos) != len(neg):
        raise ValueError("A has complex eigenvalues without conjugates; it is not real")
    modes = [(complex(ev[i]), [V[:, i].real, V[:, i].imag]) for i in pos]
    modes += [(complex(ev[i].real), [V[:, i].real]) for i in range(len(ev))
              if abs(ev[i].imag) <= tol]
    modes.sort(key=lambda mode: -mode[0].real)
    T = np.column_stack([c for _, cols in modes for c in cols])
    if np.linalg.cond(T) > 1e10:
        raise ValueError("A is (nearly) defective (repeated poles without a full set of "
                         "eigenvectors); it cannot be brought to modal form")
    return modes


def _admissible(lam: complex, floor: float, ceiling: float) -> complex:
    """A starting pole moved into the region the refinement can work in.

    Unstable or marginal poles (``Re >= -floor``) are mirrored into the left half plane (at least
    ``floor`` inside). Poles faster than ``ceiling`` (``|λ| > ceiling``) are replaced by the real
    pole ``-ceiling``: at the sample time such a mode dies within a sample, so its parameters
    have almost no effect on the simulated outputs and a gradient search cannot bring it back;
    on noisy step data they are what a subspace start fits to the noise.
    """
    if abs(lam) > ceiling:
        return complex(-ceiling, 0.0)
    return lam if lam.real < -floor else complex(-max(abs(lam.real), floor), lam.imag)


def _model_to_theta(A: np.ndarray, B: np.ndarray, floor: float, ceiling: float
                    ) -> tuple[np.ndarray, _Structure, list[str]]:
    """Parameters of the block-companion form equivalent to ``(A, B)`` (poles made admissible).

    Complex pairs make one block each; the real poles, slowest first, are paired in turn (an odd
    one left makes a 1x1 block). ``C`` is not needed: it is re-solved from the data.
    """
    m = B.shape[1]
    modes = _real_modes(A)
    cplx = [md for md in modes if len(md[1]) == 2]
    reals = [md for md in modes if len(md[1]) == 1]
    groups = [([lam, lam.conjugate()], cols) for lam, cols in cplx]
    for i in range(0, len(reals) - 1, 2):
        groups.append(([reals[i][0], reals[i + 1][0]], reals[i][1] + reals[i + 1][1]))
    if len(reals) % 2:
        groups.append(([reals[-1][0]], reals[-1][1]))
    T = np.column_stack([c for _, cols in groups for c in cols])
    Ti = np.linalg.inv(T)
    Ab, Bb = Ti @ A @ T, Ti @ B
    notes = []
    theta, sizes, norm_in = [], [], []
    i0 = 0
    for poles, _ in groups:
        s = len(poles)
        Ak, Bk = Ab[i0:i0 + s, i0:i0 + s], Bb[i0:i0 + s]
        lam = [_admissible(z, floor, ceiling) for z in poles]
        for z, zs in zip(poles, lam):
            if z != zs:
                notes.append(f"starting pole {z:.4g} 1/s moved to {zs:.4g} 1/s (stable, and "
                             "no faster than the sampling resolves)")
        if s == 1:
            j = int(np.argmax(np.abs(Bk[0])))
            theta += [math.log(-lam[0].real)]
            theta += list(np.delete(Bk[0] / Bk[0, j], j))
        else:
            # The input whose column makes (Ak, b) best controllable is fixed to (0, 1): the
            # change of coordinates Tk takes (Ak, b) to the companion form with b = (0, 1).
            scores = []
            for j in range(m):
                sv = np.linalg.svd(np.column_stack([Bk[:, j], Ak @ Bk[:, j]]), compute_uv=False)
                scores.append(sv[-1] / max(sv[0], 1e-300))
            j = int(np.argmax(scores))
            if scores[j] < 1e-10:
                raise ValueError("a mode pair of the starting model is not excited by any input")
            Q = np.column_stack([Bk[:, j], Ak @ Bk[:, j]])
            Qz = np.array([[0.0, 1.0], [1.0, np.trace(Ak)]])  # [b, M b] in companion form
            Bz = np.linalg.solve(Q @ np.linalg.inv(Qz), Bk)
            a1 = float(-(lam[0] + lam[1]).real)
            a0 = float((lam[0] * lam[1]).real)
            theta += [math.log(a0), math.log(a1)]
            theta += list(np.delete(Bz, j, axis=1).ravel())
        sizes.append(s)
        norm_in.append(j)
        i0 += s
    return np.array(theta), _Structure(tuple(sizes), tuple(norm_in), m), notes


def _theta_to_blocks(theta: np.ndarray, st: _Structure) -> list[tuple[np.ndarray, np.ndarray]]:
    """Per block ``(A_k, B_k)`` from the parameter vector."""
    blocks = []
    i = 0
    m = st.m
    lo, hi = _LOG_BOUNDS
    for s, j in zip(st.block_sizes, st.norm_input):
        if s == 1:
            Ak = np.array([[-math.exp(min(max(theta[i], lo), hi))]])
            i += 1
            Bk = np.insert(theta[i:i + m - 1], j, 1.0).reshape(1, m)
            i += m - 1
        else:
            a0 = math.exp(min(max(theta[i], lo), hi))
            a1 = math.exp(min(max(theta[i + 1], lo), hi))
            i += 2
            Ak = np.array([[0.0, 1.0], [-a0, -a1]])
            free = theta[i:i + 2 * (m - 1)].reshape(2, m - 1)
            i += 2 * (m - 1)
            Bk = np.insert(free, j, np.array([0.0, 1.0]), axis=1)
        blocks.append((Ak, Bk))
    return blocks


def _zoh_block(Ak: np.ndarray, Bk: np.ndarray, Ts: float) -> tuple[np.ndarray, np.ndarray]:
    """Closed-form ZOH discretization of a 1x1 block or a 2x2 companion block.

    For ``A = [[0, 1], [-a0, -a1]]``, with ``s = -a1/2`` and ``q = s^2 - a0``,
    ``e^{A t} = e^{s t} (c(t) I + g(t) (A - s I))`` where ``c = cosh(√q t)``, ``g = sinh(√q t)/√q``
    (``cos``/``sin`` for ``q < 0``, a series near the double pole ``q = 0``), and
    ``∫_0^T e^{A τ} dτ = A^{-1} (e^{A T} - I)`` (``a0 > 0``). Equal to ``expm`` of the augmented
    matrix to round-off, and much cheaper for these tiny matrices (the refinement discretises
    thousands of times).
    """
    if Ak.shape[0] == 1:
        lam = Ak[0, 0]
        x = lam * Ts
        gamma = Ts * (np.expm1(x) / x if x != 0.0 else 1.0)
        return np.array([[math.exp(x)]]), gamma * Bk
    a0, a1 = -Ak[1, 0], -Ak[1, 1]
    if a0 * Ts * Ts < 1e-6:
        # A^{-1} (e^{AT} - I) loses about eps / (a0 T^2) to cancellation; use expm there
        return zoh_discretize(Ak, Bk, Ts)
    s = -0.5 * a1
    q = s * s - a0
    t = Ts
    z = q * t * t
    if abs(z) < 1e-4:
        es = math.exp(s * t)
        ec = es * (1.0 + z / 2 + z * z / 24 + z ** 3 / 720)
        eg = es * t * (1.0 + z / 6 + z * z / 120 + z ** 3 / 5040)
    elif q > 0:
        d = math.sqrt(q)
        e1, e2 = math.exp((s + d) * t), math.exp((s - d) * t)
        ec, eg = 0.5 * (e1 + e2), (e1 - e2) / (2.0 * d)
    else:
        d = math.sqrt(-q)
        es = math.exp(s * t)
        ec, eg = es * math.cos(d * t), es * math.sin(d * t) / d
    M = ec * np.eye(2) + eg * (Ak - s * np.eye(2))
    Ainv = np.array([[-a1 / a0, -1.0 / a0], [1.0, 0.0]])
    return M, Ainv @ (M - np.eye(2)) @ Bk


def _block_states(blocks, u_dev: np.ndarray, Ts: float) -> np.ndarray:
    """Exact ZOH state trajectories ``x_k`` (from ``x_0 = 0``) of a block-diagonal ``(A, B)``.

    Each block discretises to ``(M, Bd)`` of order 1 or 2; state ``i`` of a 2x2 block responds to
    input ``j`` through ``e_i^T (zI - M)^-1 b_j``, with ``(zI - M)^-1 = (zI + M - tr(M) I) /
    det(zI - M)``. Low-order polynomials stay well conditioned even with poles close to 1, and
    ``scipy.signal.lfilter`` runs in C, which keeps the many simulations of the search cheap.

    Parameters
    ----------
    blocks : list of (A_k, B_k)
    u_dev : ndarray (K, ..., m)
        Inputs, time along the first axis; further axes (e.g. experiments) are filtered together.
    Ts : float

    Returns
    -------
    ndarray (K, ..., n)
    """
    m = u_dev.shape[-1]
    cols = []
    for Ak, Bk in blocks:
        M, Bd = _zoh_block(Ak, Bk, Ts)
        if M.shape[0] == 1:
            den = np.array([1.0, -M[0, 0]])
            cols.append(sum(lfilter([0.0, Bd[0, j]], den, u_dev[..., j], axis=0)
                            for j in range(m)))
        else:
            tr = M[0, 0] + M[1, 1]
            den = np.array([1.0, -tr, M[0, 0] * M[1, 1] - M[0, 1] * M[1, 0]])
            NB = (M - tr * np.eye(2)) @ Bd
            for i in range(2):
                cols.append(sum(lfilter([0.0, Bd[i, j], NB[i, j]], den, u_dev[..., j], axis=0)
                                for j in range(m)))
    return np.stack(cols, axis=-1)


def _output_map(X: np.ndarray, U: np.ndarray, Y: np.ndarray, fit_D: bool
                ) -> tuple[np.ndarray, np.ndarray]:
    """Least-squares ``C`` (and ``D``) in ``Y ≈ X C^T + U D^T``.

    Each output is its own least-squares problem, so the output weights do not change the solution.
    """
    R = np.hstack([X, U]) if fit_D else X
    theta, *_ = np.linalg.lstsq(R, Y, rcond=None)
    n = X.shape[1]
    C = theta[:n].T
    D = theta[n:].T if fit_D else np.zeros((Y.shape[1], U.shape[1]))
    return C, D


# --------------------------------------------------------------------------------------------
# Output-error refinement
# --------------------------------------------------------------------------------------------


@dataclass
class RefinementReport:
    """What the least-squares search did (costs: half the sum of squared weighted errors)."""

    cost_start: float
    cost_end: float
    n_evaluations: int
    status: int
    message: str
    notes: list[str] = field(default_factory=list)


def output_weights(datasets: Sequence[tuple[np.ndarray, np.ndarray]]) -> np.ndarray:
    """Per-output weights ``1 / std`` of the output deviations over all given experiments."""
    y = np.vstack([d[1] for d in datasets])
    s = y.std(axis=0)
    if np.any(s <= 0):
        raise ValueError(f"an output does not move in the identification data (std = {s}); "
                         "the steps are too small or the outputs are not connected to the inputs")
    return 1.0 / s


def refine_output_error(A: np.ndarray, B: np.ndarray,
                        datasets: Sequence[tuple[np.ndarray, np.ndarray]], Ts: float = 1.0,
                        fit_D: bool = False, pole_floor: float = 1e-5,
                        pole_ceiling: float | None = None, max_nfev: int = 200,
                        tol: float = 1e-10) -> tuple[tuple[np.ndarray, ...], RefinementReport]:
    """Minimise the weighted simulation error of a continuous model over all experiments.

    Parameters
    ----------
    A, B : ndarray
        Starting continuous ``(A, B)`` (deviation variables); ``C`` and ``D`` are solved from the
        data for every trial ``(A, B)``, so they need no start.
    datasets : sequence of (u_dev, y_dev)
        Identification experiments; each is simulated from ``x = 0`` (they start at steady state).
        Each output's error is weighted by :func:`output_weights`.
    Ts : float
        Sample time, s.
    fit_D : bool
        Estimate a direct feedthrough ``D`` (default: ``D = 0``, see the module's notes).
    pole_floor : float
        Starting poles with real part above ``-pole_floor`` (1/s) are mirrored or moved to
        ``-pole_floor`` so that the search starts from a stable model.
    pole_ceiling : float, optional
        Starting poles faster than this (1/s) are replaced by ``-pole_ceiling`` (see
        ``_admissible``); default ``1 / Ts``.
    max_nfev : int
        ``max_nfev`` of ``least_squares``. From a start near the best minimum the search converges
        in a few tens; a start that needs far more is wandering towards a worse local minimum,
        and another start will do better.
    tol : float
        ``ftol``, ``xtol`` and ``gtol`` of :func:`scipy.optimize.least_squares` (Levenberg-Marquardt).

    Returns
    -------
    (A, B, C, D) : tuple of ndarray
        The refined model (block-companion realization).
    RefinementReport
    """
    w = output_weights(datasets)
    theta0, st, notes = _model_to_theta(np.asarray(A, float), np.asarray(B, float), pole_floor,
                                        1.0 / Ts if pole_ceiling is None else pole_ceiling)
    U = np.vstack([u for u, _ in datasets])
    Y = np.vstack([y for _, y in datasets])
    # All experiments are filtered in one call per path: padded with zeros at their ends (which
    # cannot act on earlier samples) into a (K_max, n_experiments, m) array, the padding dropped.
    lengths = [len(u) for u, _ in datasets]
    U_pad = np.zeros((max(lengths), len(datasets), U.shape[1]))
    for e, (u, _) in enumerate(datasets):
        U_pad[:len(u), e] = u
    valid = np.arange(max(lengths))[None, :] < np.array(lengths)[:, None]  # (experiment, k)

    def states(theta):
        blocks = _theta_to_blocks(theta, st)
        return blocks, _block_states(blocks, U_pad, Ts).transpose(1, 0, 2)[valid]

    def residuals(theta):
        _, X = states(theta)
        C, D = _output_map(X, U, Y, fit_D)
        return ((X @ C.T + U @ D.T - Y) * w).ravel()

    r0 = residuals(theta0)
    # Levenberg-Marquardt (MINPACK): unconstrained, small, and here many times faster per
    # iteration than the trust-region reflective method.
    sol = least_squares(residuals, theta0, method="lm", x_scale="jac", max_nfev=max_nfev,
                        xtol=tol, ftol=tol, gtol=tol)
    blocks, X = states(sol.x)
    C, D = _output_map(X, U, Y, fit_D)
    A = sla.block_diag(*[b[0] for b in blocks])
    B = np.vstack([b[1] for b in blocks])
    report = RefinementReport(cost_start=0.5 * float(r0 @ r0), cost_end=float(sol.cost),
                              n_evaluations=int(sol.nfev), status=int(sol.status),
                              message=str(sol.message), notes=notes)
    return (A, B, C, D), report


def to_modal_form(A: np.ndarray, B: np.ndarray, C: np.ndarray) -> tuple[np.ndarray, ...]:
    """A real modal realization: diagonal for real poles, ``[[σ, ω], [-ω, σ]]`` for pairs.

    Slowest mode first; each mode's rows of ``B`` scaled to unit RMS norm so that the states have
    comparable sizes (a scalar per mode keeps its block unchanged). Raises ``ValueError`` if ``A``
    is (nearly) defective.
    """
    modes = _real_modes(A)
    T = np.column_stack([c for _, cols in modes for c in cols])
    sizes = [len(cols) for _, cols in modes]
    Ti = np.linalg.inv(T)
    Am, Bm, Cm = Ti @ A @ T, Ti @ B, C @ T
    S = np.ones(A.shape[0])
    i0 = 0
    for s in sizes:
        nb = np.linalg.norm(Bm[i0:i0 + s])
        if nb > 0:
            S[i0:i0 + s] = nb / math.sqrt(s)
        i0 += s
    Bm = Bm / S[:, None]
    Cm = Cm * S[None, :]
    # exact zeros outside the blocks (only round-off is there)
    mask = sla.block_diag(*[np.ones((s, s)) for s in sizes]).astype(bool)
    return np.where(mask, Am, 0.0), Bm, Cm

