"""The Luenberger observer: gain, discretizations, error decay at the designed rates."""

from __future__ import annotations

import json
import warnings

import numpy as np
import pytest
from fakes import synthetic_model
from scipy.integrate import solve_ivp

from refrig.control.lti import LinearModel
from refrig.control.observer import (
    DISCRETIZATIONS,
    LuenbergerObserver,
    observer_gain,
    zoh_discretize,
)
from refrig.published import PAPER_CONTROLLER

POLES = np.array(PAPER_CONTROLLER.observer_poles)


def test_gain_places_the_eigenvalues():
    m = synthetic_model()
    G = observer_gain(m.A, m.C, POLES)
    Ao = m.A - G @ m.C
    np.testing.assert_allclose(np.sort(np.linalg.eigvals(Ao).real), np.sort(POLES), atol=1e-8)
    np.testing.assert_allclose(np.linalg.eigvals(Ao).imag, 0.0, atol=1e-8)
    # an independent check that does not use an eigen-solver: the characteristic polynomial
    # of A - G C, from Faddeev-LeVerrier, equals prod (s - p_i) = s^4 + 10 s^3 + 35 s^2 + 50 s + 24
    n = Ao.shape[0]
    coeffs, Mk = [1.0], np.eye(n)
    for k in range(1, n + 1):
        AM = Ao @ Mk
        c = -np.trace(AM) / k
        coeffs.append(c)
        Mk = AM + c * np.eye(n)
    np.testing.assert_allclose(coeffs, [1, 10, 35, 50, 24], rtol=1e-9)


@pytest.mark.parametrize("form", DISCRETIZATIONS)
def test_sample_map_has_the_designed_eigenvalues(form):
    obs = LuenbergerObserver(synthetic_model(), POLES, Ts_s=1.0, discretization=form)
    ev = np.sort(np.linalg.eigvals(obs.error_matrix()).real)
    np.testing.assert_allclose(ev, np.sort(np.exp(POLES)), rtol=1e-9, atol=1e-12)


def _continuous_observer_rhs(m, G, u, y_of_t):
    Ao = m.A - G @ m.C
    Bu = m.B - G @ m.D

    def rhs(t, xh):
        return Ao @ xh + Bu @ (u - m.u_op) + G @ (y_of_t(t) - m.y_op)

    return rhs


@pytest.mark.parametrize("form", ["zoh", "foh"])
def test_discretization_matches_numerical_integration(form):
    """One period of the exact update against scipy's ODE solver on the continuous observer."""
    m = synthetic_model(D=np.array([[0.01, 0.0], [0.0, -0.02]]))
    obs = LuenbergerObserver(m, POLES, Ts_s=1.0, discretization=form)
    rng = np.random.default_rng(0)
    xh0 = rng.normal(size=4)
    y0, y1 = m.y_op + rng.normal(size=2), m.y_op + rng.normal(size=2)
    u = m.u_op + rng.normal(size=2) * 5
    obs.reset(x_hat0=xh0)
    obs.update(y0)
    obs.hold(u)
    got = obs.update(y1)

    def y_of_t(t):
        return y0 if form == "zoh" else y0 + (y1 - y0) * t

    sol = solve_ivp(_continuous_observer_rhs(m, obs.G, u, y_of_t), (0.0, 1.0), xh0,
                    rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(got, sol.y[:, -1], rtol=1e-9, atol=1e-11)


def test_zoh_discretize_against_integration():
    m = synthetic_model()
    Ad, Bd = zoh_discretize(m.A, m.B, 2.0)
    u = np.array([1.0, -2.0])
    x0 = np.array([0.5, -0.1, 0.3, 0.2])
    sol = solve_ivp(lambda t, x: m.A @ x + m.B @ u, (0, 2.0), x0, rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(Ad @ x0 + Bd @ u, sol.y[:, -1], rtol=1e-10, atol=1e-12)


def _simulate_model(m, u_seq, x0):
    """Exact ZOH simulation: outputs y(t_k) and states x(t_k), k = 0 .. len(u_seq)."""
    Ad, Bd = zoh_discretize(m.A, m.B, 1.0)
    xs, x = [x0], x0
    for u in u_seq:
        x = Ad @ x + Bd @ (u - m.u_op)
        xs.append(x)
    xs = np.array(xs)
    us = np.vstack([u_seq, u_seq[-1:]])
    ys = m.y_op + xs @ m.C.T + (us - m.u_op) @ m.D.T
    return xs, ys


@pytest.mark.parametrize("form", DISCRETIZATIONS)
def test_error_decays_at_the_designed_rates_on_the_model_at_rest(form):
    """With the model at a steady state, the estimation error is exactly Phi^k e0.

    Its slowest mode then decays like exp(-t): the ratio of successive error norms tends to
    exp(-1) once the faster modes (exp(-2 t) and faster) have died out.
    """
    m = synthetic_model(D=np.array([[0.01, 0.0], [0.0, -0.02]]))
    obs = LuenbergerObserver(m, POLES, Ts_s=1.0, discretization=form)
    u = m.u_op + np.array([3.0, -1.5])
    x_ss = obs.steady_state(u)
    np.testing.assert_allclose(m.A @ x_ss + m.B @ (u - m.u_op), 0.0, atol=1e-14)
    K = 25
    xs, ys = _simulate_model(m, np.tile(u, (K, 1)), x_ss)
    e0 = np.array([1.0, -2.0, 0.5, 3.0])
    obs.reset(x_hat0=x_ss - e0)
    errors = []
    for k in range(K + 1):
        errors.append(xs[k] - obs.update(ys[k]))
        obs.hold(u)
    errors = np.array(errors)
    Phi = obs.error_matrix()
    expected = np.array([np.linalg.matrix_power(Phi, k) @ e0 for k in range(K + 1)])
    # A - G C is far from normal (the error grows to about 20 times e0 before it decays), so
    # rounding is judged against the largest error of the run
    np.testing.assert_allclose(errors, expected, rtol=1e-9, atol=1e-10 * np.abs(expected).max())
    norms = np.linalg.norm(errors, axis=1)
    np.testing.assert_allclose(norms[16] / norms[15], np.exp(-1.0), rtol=1e-3)


def test_predictor_error_is_exact_for_any_input():
    m = synthetic_model()
    obs = LuenbergerObserver(m, POLES, Ts_s=1.0, discretization="predictor")
    rng = np.random.default_rng(1)
    u_seq = m.u_op + rng.normal(size=(30, 2)) * 10
    xs, ys = _simulate_model(m, u_seq, rng.normal(size=4))
    e0 = np.array([2.0, 1.0, -1.0, 0.5])
    obs.reset(x_hat0=xs[0] - e0)
    Phi = obs.error_matrix()
    for k in range(len(u_seq)):
        err = xs[k] - obs.update(ys[k])
        np.testing.assert_allclose(err, np.linalg.matrix_power(Phi, k) @ e0, atol=1e-10)
        obs.hold(u_seq[k])


def test_foh_error_is_small_and_zoh_lags_for_moving_inputs():
    """Driven by slowly varying inputs from a correct start, the 'foh' estimate stays close.

    'foh' errs only through the curvature of y within a period, so its error stays below the
    change of the state over one period; 'zoh' reads y one sample late and its error (amplified
    in the directions the outputs see weakly) is many times larger. Measured: 0.071 ('foh')
    against 15 ('zoh'), with a largest one-period change of the state of 0.34.
    """
    m = synthetic_model()
    t = np.arange(200.0)
    u_seq = m.u_op + np.column_stack(
        [10 * np.sin(2 * np.pi * t / 80), 3 * np.cos(2 * np.pi * t / 50)]
    )
    xs, ys = _simulate_model(m, u_seq, np.zeros(4))
    worst = {}
    for form in ("zoh", "foh"):
        obs = LuenbergerObserver(m, POLES, Ts_s=1.0, discretization=form)
        obs.reset(x_hat0=np.zeros(4))
        errs = []
        for k in range(len(u_seq)):
            errs.append(np.abs(xs[k] - obs.update(ys[k])).max())
            obs.hold(u_seq[k])
        worst[form] = max(errs)
    assert worst["foh"] < np.abs(np.diff(xs, axis=0)).max()
    assert worst["zoh"] > 10 * worst["foh"]


def test_bounded_error_on_a_mismatched_plant():
    """On a plant unlike the model (other gains and time constants), the error stays bounded.

    The stand-in plant for "on the plant it stays bounded" until the plant re-creation and its
    identified model exist: 30 % larger input gains, 20 % slower poles, a step disturbance.
    """
    m = synthetic_model()
    plant = LinearModel(m.A * 0.8, m.B * 1.3, m.C, m.D, m.u_op, m.y_op)
    rng = np.random.default_rng(2)
    u_seq = m.u_op + np.repeat(rng.uniform(-10, 10, size=(20, 2)), 50, axis=0)
    _, ys = _simulate_model(plant, u_seq, np.zeros(4))
    ys = ys + np.where(np.arange(len(ys))[:, None] >= 300, [0.5, -1.0], 0.0)
    obs = LuenbergerObserver(m, POLES, Ts_s=1.0)
    obs.reset(x_hat0=np.zeros(4))
    y_err = []
    for k in range(len(u_seq)):
        obs.update(ys[k])
        y_err.append(np.abs(obs.output_estimate(u_seq[k]) - ys[k]).max())
        obs.hold(u_seq[k])
    # the output the estimate predicts follows the measurement to within a fraction of the
    # output's own range, all along the run (no drift, no divergence)
    assert max(y_err) < 0.1 * np.abs(ys - m.y_op).max()
    assert np.all(np.isfinite(obs.x_hat))


def test_first_update_returns_the_initial_estimate_and_order_is_checked():
    m = synthetic_model()
    obs = LuenbergerObserver(m, POLES)
    obs.reset(u0=m.u_op + [1.0, 0.0])
    x0 = obs.x_hat.copy()
    np.testing.assert_array_equal(obs.update(m.y_op), x0)
    with pytest.raises(RuntimeError, match="hold"):
        obs.update(m.y_op)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"poles": (-1.0, -2.0, -3.0)}, "4 are needed"),
        ({"poles": (-1.0, -2.0, -3.0, 0.5)}, "negative real parts"),
        ({"Ts_s": 0.0}, "Ts_s"),
        ({"discretization": "tustin"}, "discretization"),
    ],
)
def test_bad_parameters(kwargs, match):
    with pytest.raises(ValueError, match=match):
        LuenbergerObserver(synthetic_model(), **kwargs)


def test_unobservable_model_is_reported():
    m = synthetic_model()
    C = np.zeros((2, 4))
    C[0, 0] = 1.0
    C[1, 0] = 2.0  # the other three states are invisible
    bad = LinearModel(m.A, m.B, C, m.D, m.u_op, m.y_op)
    with pytest.raises(ValueError, match="cannot be placed"):
        LuenbergerObserver(bad)


def _balanced_truncation(A, B, C, order):
    """Square-root balanced truncation of a stable (A, B, C) to ``order`` states."""
    import scipy.linalg as sla

    Wc = sla.solve_continuous_lyapunov(A, -B @ B.T)
    Wo = sla.solve_continuous_lyapunov(A.T, -C.T @ C)
    Lc = sla.cholesky((Wc + Wc.T) / 2, lower=True)
    Lo = sla.cholesky((Wo + Wo.T) / 2, lower=True)
    U, s, Vt = sla.svd(Lo.T @ Lc)
    S = np.diag(s[:order] ** -0.5)
    T, Ti = Lc @ Vt[:order].T @ S, S @ U[:, :order].T @ Lo.T
    return Ti @ A @ T, Ti @ B, C @ T


def test_bounded_error_on_the_plant():
    """On the plant re-creation, the observer of a 4th-order model stays bounded.

    The model is a stand-in for the identified one (which identification writes later): the
    plant's linearization at the operating point, balanced-truncated to 4 states. The plant
    gets input steps of +-3 % and +-1 Hz every 60 s for 300 s, then the condenser-inlet step
    of the scenario (30 -> 33 °C), which the model does not know, and 400 s of constant
    inputs. The observer is not offset-free (a model error leaves a constant bias in the
    output it predicts; the conditional integral is what removes offsets), so the checks are
    of boundedness: the estimate neither diverges nor drifts, and the output bias settles to a
    constant smaller than the plant's own output excursion.
    """
    from refrig.plant.model import PlantSimulator, default_plant
    from refrig.plant.signals import D0, U0

    plant = default_plant()
    sim = PlantSimulator(plant)
    y0 = sim.reset(U0, D0)
    lin = plant.linearize(plant.steady_state(U0, D0))
    A, B, C = _balanced_truncation(lin.A_r, lin.B_ur, lin.C_r, 4)
    model = LinearModel(A, B, C, np.zeros((2, 2)), u_op=U0, y_op=y0)
    obs = LuenbergerObserver(model, POLES, Ts_s=1.0)
    obs.reset(u0=U0)
    steps = np.array([[3.0, 0.0], [0.0, 1.0], [-3.0, 0.0], [0.0, -1.0], [3.0, 1.0]])
    y, ys, y_err, x_norm = y0, [], [], []
    for k in range(700):
        u = U0 + steps[min(k // 60, len(steps) - 1)]
        d = D0 + (np.array([0.0, 0.0, 3.0, 0.0]) if k >= 300 else 0.0)
        obs.update(y)
        y_err.append(obs.output_estimate(u) - y)
        x_norm.append(np.linalg.norm(obs.x_hat))
        ys.append(y)
        obs.hold(u)
        y = sim.step(u, d)
    y_err, ys = np.array(y_err), np.array(ys)
    excursion = np.abs(ys - y0).max(axis=0)
    assert np.all(excursion > 0.1)  # the plant did move
    assert np.all(np.isfinite(x_norm))
    assert max(x_norm[-100:]) <= 1.5 * max(x_norm[:300])
    bias = y_err[-1]
    assert np.all(np.abs(y_err[-50:] - bias).max(axis=0) < 0.01 * excursion)  # settled
    assert np.all(np.abs(bias) < excursion)


# --- the on-disk store of observer gains ------------------------------------------------------


def test_gain_is_stored_and_read_back_exactly(tmp_path, monkeypatch):
    import scipy.signal

    from refrig.control import observer as obs
    from refrig.errors import CacheWarning

    monkeypatch.setenv("REFRIG_CACHE", str(tmp_path))
    A, C = synthetic_model().A, synthetic_model().C
    poles = (-1.5, -2.5, -3.5, -4.5)  # any stable set: the store is what is tested
    G = obs.observer_gain(A, C, poles)
    files = list((tmp_path / "observer-gains").glob("*.json"))
    assert len(files) == 1

    def fail(*args, **kwargs):
        raise AssertionError("the stored gain must be used")

    with monkeypatch.context() as m:
        m.setattr(scipy.signal, "place_poles", fail)
        np.testing.assert_array_equal(obs.observer_gain(A, C, poles), G)
    # another pole set is another entry
    obs.observer_gain(A, C, (-1.0, -2.0, -3.0, -5.0))
    assert len(list((tmp_path / "observer-gains").glob("*.json"))) == 2
    # a damaged entry: one warning, computed again, the same numbers, the file healed
    entry = json.loads(files[0].read_text())
    entry["gain_hex"][0][0] = (2.0 * G[0, 0] + 1.0).hex()  # one altered coefficient
    files[0].write_text(json.dumps(entry))
    with pytest.warns(CacheWarning) as record:
        np.testing.assert_array_equal(obs.observer_gain(A, C, poles), G)
    assert len(record) == 1 and "\n" not in str(record[0].message)
    files[0].write_bytes(b"\xff\x00")
    with pytest.warns(CacheWarning):
        np.testing.assert_array_equal(obs.observer_gain(A, C, poles), G)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        np.testing.assert_array_equal(obs.observer_gain(A, C, poles), G)


def test_a_new_process_with_the_stored_gain_does_not_import_scipy_signal(tmp_path):
    import os
    import subprocess
    import sys
    from pathlib import Path

    code = ("import sys\nfrom refrig.control.rmpc import RMPC\nRMPC()\n"
            "print('scipy.signal' in sys.modules)")
    env = {**os.environ, "REFRIG_CACHE": str(tmp_path),
           "PYTHONPATH": str(Path(__file__).resolve().parent.parent)}
    runs = [subprocess.run([sys.executable, "-c", code], env=env, capture_output=True,
                           text=True, timeout=120, check=True).stdout.split()[-1]
            for _ in range(2)]
    assert runs == ["True", "False"]  # the first computes the gain, the second reads it
