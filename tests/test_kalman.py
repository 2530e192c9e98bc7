"""The steady-state Kalman filter of the RMPC: its gain against independent computations, its
error covariance against a Monte-Carlo simulation, stability and the limits in q."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from fakes import synthetic_model

from refrig.control.kalman import (
    KALMAN_FORMS,
    NOISE_SHAPES,
    SteadyStateKalmanFilter,
    kalman_form,
)
from refrig.control.lti import LinearModel
from refrig.control.observer import LuenbergerObserver
from refrig.control.rmpc import RMPC, nominal_closed_loop
from refrig.plant.sensors import SENSOR_SIGMA
from refrig.plant.signals import U_MAX, U_MIN

SCALE = U_MAX - U_MIN
QS = (1e-7, 1e-5, 1e-3, 1e-1, 10.0)


def _riccati_by_iteration(Ad, C, Q, R, steps=20000):
    """The predicted covariance of the time-varying Kalman filter started at P = Q, iterated
    until it stops changing: the Riccati difference equation, no DARE solver involved."""
    P = Q.copy()
    for _ in range(steps):
        S = C @ P @ C.T + R
        P_new = Ad @ (P - P @ C.T @ np.linalg.solve(S, C @ P)) @ Ad.T + Q
        if np.max(np.abs(P_new - P)) <= 1e-15 * np.max(np.abs(P_new)):
            return P_new
        P = P_new
    return P


@pytest.mark.parametrize("shape", NOISE_SHAPES)
@pytest.mark.parametrize("q", QS)
def test_gain_equals_python_controls_dlqe_and_the_riccati_iteration(q, shape):
    control = pytest.importorskip("control")
    m = synthetic_model()
    kf = SteadyStateKalmanFilter(m, q=q, shape=shape)
    # w of variance q through G_w, written as G_w sqrt(q) with unit QN (python-control's
    # symmetry check of G QN G' is exact and fails on the rounding of q G G' for a large q)
    G = kf.G_w * np.sqrt(q)
    L, P, _ = control.dlqe(kf.Ad, G, m.C, np.eye(G.shape[1]), kf.R)
    # the same Riccati equation through two codes (python-control without slycot calls SciPy's
    # solver too, so this checks the noise model, the shapes and the gain formulas): agreement
    # to rounding of a well-conditioned 4x4 problem
    np.testing.assert_allclose(kf.L, L, rtol=1e-8, atol=1e-12 * np.abs(L).max())
    np.testing.assert_allclose(kf.P, P, rtol=1e-8, atol=1e-12 * np.abs(P).max())
    np.testing.assert_allclose(kf.Ad @ kf.M, kf.L, rtol=1e-10, atol=1e-14)
    # independent of any DARE solver: the Riccati difference equation's fixed point; it
    # converges at the rate of the filter's slowest error mode, to rounding
    P_it = _riccati_by_iteration(kf.Ad, m.C, G @ G.T, kf.R)
    np.testing.assert_allclose(kf.P, P_it, rtol=1e-6, atol=1e-9 * np.abs(P_it).max())


def test_the_noise_covariances_are_the_sensor_classes_and_the_documented_shapes():
    m = synthetic_model()
    kf = SteadyStateKalmanFilter(m, q=1e-4, shape="input")
    np.testing.assert_array_equal(kf.R, np.diag(np.square(SENSOR_SIGMA)))
    np.testing.assert_allclose(kf.Q, 1e-4 * kf.Bd @ np.diag(SCALE ** 2) @ kf.Bd.T, rtol=1e-14)
    # input-shaped: rank = number of inputs, its range the columns of Bd
    assert np.linalg.matrix_rank(kf.Q) == m.n_inputs
    modal = SteadyStateKalmanFilter(m, q=1e-4)
    assert modal.shape == "modal"
    # one column per mode (the synthetic model's are real), each an eigenvector of A moving
    # the outputs by a unit vector
    G = modal.G_w
    np.testing.assert_allclose(np.linalg.norm(m.C @ G, axis=0), 1.0, rtol=1e-12)
    for g in G.T:
        Ag = m.A @ g
        lam = (g @ Ag) / (g @ g)
        np.testing.assert_allclose(Ag, lam * g, atol=1e-12 * np.abs(Ag).max())
    # ... and the shape does not depend on the realization: in coordinates z = T x the
    # covariance is T Q T' and the gain T M, so the filter is the same
    T = np.array([[2.0, 0.3, 0, 0], [0, 1.0, 0, -0.5], [0.1, 0, 3.0, 0], [0, 0, 0.2, 0.7]])
    Ti = np.linalg.inv(T)
    mt = LinearModel(T @ m.A @ Ti, T @ m.B, m.C @ Ti, m.D, m.u_op, m.y_op)
    kt = SteadyStateKalmanFilter(mt, q=1e-4)
    np.testing.assert_allclose(kt.Q, T @ modal.Q @ T.T, rtol=1e-9, atol=1e-14)
    np.testing.assert_allclose(kt.M, T @ modal.M, rtol=1e-8, atol=1e-12)


def test_the_declared_shapes_are_the_filters():
    from refrig.control.options import RMPC_OPTIONS

    assert RMPC_OPTIONS["kalman_shape"].choices == NOISE_SHAPES
    assert RMPC_OPTIONS["kalman_shape"].default == NOISE_SHAPES[0]


def test_a_mode_the_outputs_do_not_see_is_refused():
    m = synthetic_model()
    C = m.C.copy()
    C[:, 3] = 0.0  # the last state (a mode of its own with A's structure) is then unseen
    A = m.A.copy()
    A[3, :3] = 0.0
    with pytest.raises(ValueError, match="does not reach the outputs"):
        SteadyStateKalmanFilter(LinearModel(A, m.B, C, m.D, m.u_op, m.y_op), q=1e-3)


def _monte_carlo_errors(kf, n_chains=400, n_steps=1000, burn_in=300, seed=7):
    """x - x̂ of the filter on its own model driven by its own noise, every chain from the true
    state known (error 0), the samples after ``burn_in`` of every chain."""
    rng = np.random.default_rng(seed)
    m = kf.model
    n = m.n_states
    x = np.zeros((n_chains, n))
    kf_states = np.zeros((n_chains, n))
    G = kf.G_w
    sigma = np.asarray(kf.sigma_y)
    errors = []
    y_prev = None
    for k in range(n_steps):
        y = x @ m.C.T + rng.standard_normal((n_chains, 2)) * sigma
        # the filter's stepping for every chain at once (u = 0): the update of LinearEstimator
        if k > 0:
            kf_states = kf_states @ kf.Phi.T + y_prev @ kf.Gamma_y0.T + y @ kf.Gamma_y1.T
        if k >= burn_in:
            errors.append(x - kf_states)
        y_prev = y
        w = rng.standard_normal((n_chains, G.shape[1])) * np.sqrt(kf.q)
        x = x @ kf.Ad.T + w @ G.T
    return np.concatenate(errors)


@pytest.mark.parametrize(("form", "shape", "q"), [("current", "modal", 1e-4),
                                                  ("predictor", "modal", 1e-4),
                                                  ("current", "input", 1e-3)])
def test_error_covariance_matches_a_monte_carlo_simulation(form, shape, q):
    m = synthetic_model()
    kf = SteadyStateKalmanFilter(m, q=q, form=form, shape=shape)
    # the vectorized stepping above is the filter's own: check it on one chain first
    one = SteadyStateKalmanFilter(m, q=q, form=form, shape=shape)
    one.reset()
    y0, y1 = np.array([0.1, -0.2]), np.array([0.3, 0.05])
    one.update(m.y_op + y0)
    one.hold(m.u_op)
    np.testing.assert_allclose(one.update(m.y_op + y1), kf.Gamma_y0 @ y0 + kf.Gamma_y1 @ y1)
    e = _monte_carlo_errors(kf)
    cov_mc = np.cov(e.T)
    predicted = kf.error_covariance()
    # 400 independent chains x 700 samples; the error decorrelates within ~60 samples (the
    # filter's slowest mode, |λ| = 0.985), so about 400 x 700 / 60 = 4700 independent samples:
    # the relative standard error of a variance is sqrt(2 / 4700) = 2 %, and 8 % is 4 of them
    np.testing.assert_allclose(np.diag(cov_mc), np.diag(predicted), rtol=0.08)
    corr = lambda c: c / np.sqrt(np.outer(np.diag(c), np.diag(c)))
    np.testing.assert_allclose(corr(cov_mc), corr(predicted), atol=0.05)


def test_the_kalman_gain_is_the_best_of_its_kind_on_the_monte_carlo_runs():
    """The filter minimizes the error covariance: with its gain halved or doubled (the same
    stepping otherwise) the error covariance, from the Lyapunov equation of
    ``e(k) = (I - M C) (A_d e(k-1) + w) - M v`` and from the Monte-Carlo runs, is larger."""
    import scipy.linalg as sla

    m = synthetic_model()
    kf = SteadyStateKalmanFilter(m, q=1e-3)
    best = np.trace(kf.error_covariance())
    for factor in (0.5, 2.0):
        other = SteadyStateKalmanFilter(m, q=1e-3)
        M = factor * kf.M
        IMC = np.eye(4) - M @ m.C
        other.Phi, other.Gamma_y1 = IMC @ kf.Ad, M
        P_other = sla.solve_discrete_lyapunov(other.Phi, IMC @ kf.Q @ IMC.T + M @ kf.R @ M.T)
        assert np.trace(P_other) > 1.02 * best, (factor, np.trace(P_other), best)
        mc = np.cov(_monte_carlo_errors(other).T)
        # the tolerance of the Monte-Carlo test above
        np.testing.assert_allclose(np.diag(mc), np.diag(P_other), rtol=0.08)


@pytest.mark.parametrize("shape", NOISE_SHAPES)
@pytest.mark.parametrize("form", KALMAN_FORMS)
@pytest.mark.parametrize("q", QS)
def test_the_filter_is_stable(form, q, shape):
    kf = SteadyStateKalmanFilter(synthetic_model(), q=q, form=form, shape=shape)
    assert np.max(np.abs(np.linalg.eigvals(kf.Phi))) < 1


@pytest.mark.parametrize("shape", NOISE_SHAPES)
def test_the_gain_grows_with_q_from_zero_to_the_measurement(shape):
    """q -> 0: no correction (the gain tends to 0, as q); q -> inf: the current estimate
    reproduces the measurement (C M -> I); in between the covariance P and the eigenvalues of
    C M grow with q (Riccati monotonicity; C M = X (X + R)^-1, X = C P C')."""
    m = synthetic_model()
    qs = np.logspace(-12, 8, 21)
    filters = [SteadyStateKalmanFilter(m, q=q, shape=shape) for q in qs]
    norms = [np.linalg.norm(f.M) for f in filters]
    assert norms[0] < 1e-4 * norms[10]
    # for a small q the gain is proportional to q (P is, to first order)
    assert norms[1] / norms[0] == pytest.approx(10.0, rel=1e-3)
    np.testing.assert_allclose(m.C @ filters[-1].M, np.eye(2), atol=1e-4)
    eig = np.array([np.sort(np.linalg.eigvals(m.C @ f.M).real) for f in filters])
    assert np.all(np.diff(eig, axis=0) >= -1e-12) and np.all((eig >= 0) & (eig < 1))
    for lo, hi in itertools.pairwise(filters):
        assert np.min(np.linalg.eigvalsh(hi.P - lo.P)) >= -1e-12 * np.abs(hi.P).max()


def test_forms_follow_the_observer_discretization():
    assert kalman_form("foh") == "current" and kalman_form("predictor") == "predictor"
    with pytest.raises(ValueError, match="observer_discretization = 'zoh'"):
        kalman_form("zoh")


@pytest.mark.parametrize(("kwargs", "match"), [
    ({"q": 0.0}, "q = 0.0"),
    ({"q": float("nan")}, "q = nan"),
    ({"q": 1e-3, "sigma_y": (0.05, 0.0)}, "sigma_y"),
    ({"q": 1e-3, "sigma_y": (0.05,)}, "sigma_y"),
    ({"q": 1e-3, "form": "smoother"}, "form must be one of"),
    ({"q": 1e-3, "input_scale": (90.0, -1.0)}, "input_scale"),
    ({"q": 1e-3, "Ts_s": 0.0}, "Ts_s"),
])
def test_bad_parameters(kwargs, match):
    with pytest.raises(ValueError, match=match):
        SteadyStateKalmanFilter(synthetic_model(), **kwargs)


def test_rmpc_uses_the_filter_in_the_form_of_its_discretization():
    m = synthetic_model()
    assert type(RMPC(model=m).observer) is LuenbergerObserver
    cur = RMPC(model=m, estimator="kalman", kalman_q=1e-3)
    assert isinstance(cur.observer, SteadyStateKalmanFilter) and cur.observer.form == "current"
    pred = RMPC(model=m, estimator="kalman", observer_discretization="predictor")
    assert pred.observer.form == "predictor"
    # the nominal loop with the filter in place of the observer is stable
    for ctl in (cur, pred):
        assert np.max(np.abs(np.linalg.eigvals(nominal_closed_loop(ctl)))) < 1
    with pytest.raises(ValueError, match="'zoh'"):
        RMPC(model=m, estimator="kalman", observer_discretization="zoh")
    with pytest.raises(ValueError, match="estimator must be one of"):
        RMPC(model=m, estimator="ekf")


def test_on_its_model_the_filter_passes_less_noise_to_the_estimate_than_the_observer():
    """The reason for the filter: on the model at rest under the sensor noise, the estimate's
    output (what the MPC acts on) moves far less than the paper's observer's."""
    m = synthetic_model()
    rng = np.random.default_rng(3)
    noise = rng.standard_normal((2000, 2)) * np.asarray(SENSOR_SIGMA)
    spread = {}
    for name, est in (("luenberger", LuenbergerObserver(m)),
                      ("kalman", SteadyStateKalmanFilter(m, q=1e-4))):
        est.reset()
        out = []
        for n in noise:
            est.update(m.y_op + n)
            est.hold(m.u_op)
            out.append(m.C @ est.x_hat)
        spread[name] = np.std(np.array(out[200:]), axis=0)
    assert np.all(spread["kalman"] < 0.5 * spread["luenberger"]), spread


NEW_OPTIONS = ("estimator", "kalman_q", "kalman_sigma", "ci_filter_s")


def test_the_new_options_are_declared_off_by_default_and_outside_the_named_spaces():
    from refrig.control.options import RMPC_FCI_OPTIONS, RMPC_OPTIONS, RMPC_SCI_OPTIONS
    from refrig.tuning.space import NAMED_SPACES

    for options in (RMPC_OPTIONS, RMPC_SCI_OPTIONS, RMPC_FCI_OPTIONS):
        d = options.defaults()
        assert d["estimator"] == "luenberger" and d["ci_filter_s"] == 0.0
        assert d["kalman_sigma"] == SENSOR_SIGMA
    # the rmpc family's named spaces stay those of its stored searches (ofmpc-adaptive-ci's
    # integral space searches its own ci_filter_s)
    rmpc_spaces = [names for controller, names in NAMED_SPACES.values()
                   if controller in ("rmpc", "rmpc-sci")]
    assert len(rmpc_spaces) == 3
    for names in rmpc_spaces:
        assert not set(NEW_OPTIONS) & set(names)
    # the search ranges the noise-aware tuning will use lie inside the allowed ranges
    for name in ("kalman_q", "ci_filter_s"):
        o = RMPC_OPTIONS[name]
        for bound in (o.search.low, o.search.high):
            assert o.check(bound, name) == bound


def test_a_params_file_sets_them_and_a_bad_value_is_named(tmp_path):
    from refrig.control.options import RMPC_OPTIONS
    from refrig.control.parameters import read_params

    good = tmp_path / "k.toml"
    good.write_text('controller = "rmpc"\n[params]\nestimator = "kalman"\nkalman_q = 1e-3\n'
                    'kalman_sigma = [0.2, 0.4]\nci_filter_s = 10.0\n')
    params = read_params(good, "rmpc", RMPC_OPTIONS)
    assert params == {"estimator": "kalman", "kalman_q": 1e-3, "kalman_sigma": (0.2, 0.4),
                      "ci_filter_s": 10.0}
    ctl = RMPC(model=synthetic_model(), **params)
    np.testing.assert_allclose(np.sqrt(np.diag(ctl.observer.R)), [0.2, 0.4])
    bad = tmp_path / "bad.toml"
    bad.write_text('controller = "rmpc"\n[params]\nkalman_q = 0.0\n')
    with pytest.raises(ValueError, match="kalman_q"):
        read_params(bad, "rmpc", RMPC_OPTIONS)


def _transmission_zeros(Ad, Bd, C):
    """Finite zeros of the square system (Ad, Bd, C, 0): the generalized eigenvalues of the
    Rosenbrock pencil, an independent computation."""
    import scipy.linalg as sla

    n, m = Bd.shape
    pencil = np.block([[Ad, Bd], [C, np.zeros((C.shape[0], m))]])
    E = np.zeros_like(pencil)
    E[:n, :n] = np.eye(n)
    z = sla.eigvals(pencil, E)
    return z[np.isfinite(z) & (np.abs(z) < 1e6)]


def test_the_input_shaped_filter_tends_to_the_zeros_and_the_modal_one_moves_the_slow_mode():
    """As q grows, the input-shaped filter's poles (current form) go to 0 (one per output) and to
    the transmission zeros of (A_d, B_d, C), mirrored into the unit circle when outside it
    (the cheap-estimation limit). On the identified model one zero is at 0.974: the input shape
    leaves that 38-s mode as slow as the model for every q, the modal shape does not."""
    from refrig.control import load_default_model

    for m in (synthetic_model(), load_default_model()):
        kf = SteadyStateKalmanFilter(m, q=1e6, shape="input")
        z = _transmission_zeros(kf.Ad, kf.Bd, m.C)
        z = np.where(np.abs(z) > 1, 1 / np.conj(z), z)
        poles = np.linalg.eigvals(kf.Phi)
        slow = np.sort(np.abs(poles))[-len(z):]
        np.testing.assert_allclose(slow, np.sort(np.abs(z)), rtol=1e-6)
        assert np.all(np.sort(np.abs(poles))[:-len(z)] < 1e-6)
    m = load_default_model()
    kf = SteadyStateKalmanFilter(m, q=1.0, shape="input")
    z = np.abs(_transmission_zeros(kf.Ad, kf.Bd, m.C))
    # the slow end: the model's slowest pole (q -> 0) and the zero inside the circle (q -> inf)
    slowest = min(np.max(np.abs(np.linalg.eigvals(kf.Ad))), np.max(z[z < 1]))
    assert slowest > 0.97
    for q in (1e-4, 1e-3, 1e-2, 1.0):
        rho_input = np.abs(np.linalg.eigvals(SteadyStateKalmanFilter(m, q=q, shape="input").Phi))
        rho_modal = np.abs(np.linalg.eigvals(SteadyStateKalmanFilter(m, q=q).Phi))
        # nearly as slow as the model: a time constant above 33 s (1 / -ln 0.97) for every q
        assert rho_input.max() > 0.97
        if q >= 1e-3:  # the modal filter's slowest mode: a time constant below 4.5 s
            assert rho_modal.max() < 0.8


# --- the adaptive filter --------------------------------------------------------------------

def _adaptive(model, window=20, floor=(1e-3, 1e-3), q=1e-3):
    from refrig.control.kalman import AdaptiveKalmanFilter

    return AdaptiveKalmanFilter(model, q=q, sigma_y_floor=floor, window=window)


def _feed(est, ys, u):
    out = []
    for y in ys:
        out.append(est.update(y).copy())
        est.hold(u)
    return np.array(out)


def test_adaptive_filter_is_the_design_filter_until_its_window_is_full():
    model = synthetic_model()
    rng = np.random.default_rng(3)
    ys = model.y_op + rng.normal(0.0, 0.05, size=(21, 2))  # 21 samples: 19 second differences
    fixed = SteadyStateKalmanFilter(model, q=1e-3)
    fixed.reset(u0=model.u_op)
    ada = _adaptive(model, window=20)
    ada.reset(u0=model.u_op)
    np.testing.assert_array_equal(_feed(ada, ys, model.u_op), _feed(fixed, ys, model.u_op))
    assert ada.sigma_hat is None and ada.active is ada.design


def test_adaptive_filter_takes_the_floor_without_noise_and_the_noise_with_it():
    model = synthetic_model()
    ada = _adaptive(model, window=60, floor=(1e-3, 1e-3))
    ada.reset(u0=model.u_op)
    _feed(ada, [model.y_op] * 80, model.u_op)
    # no noise measured: the filter of the floor, rounded to a quarter octave (2^-10 = 0.00098)
    np.testing.assert_allclose(ada.sigma_hat, [2.0 ** -10] * 2)
    floor_kf = SteadyStateKalmanFilter(model, q=1e-3, sigma_y=ada.sigma_hat)
    np.testing.assert_allclose(ada.Phi, floor_kf.Phi, rtol=1e-12, atol=1e-14)
    # white noise of the sensor classes: its σ, within the estimate's spread (18 % for 60 second
    # differences, tests/test_noise_scale.py) and the quarter-octave rounding (9 %)
    ada = _adaptive(model, window=2000)
    ada.reset(u0=model.u_op)
    rng = np.random.default_rng(5)
    ys = model.y_op + rng.normal(0.0, 1.0, size=(2100, 2)) * np.asarray(SENSOR_SIGMA)
    _feed(ada, ys, model.u_op)
    np.testing.assert_allclose(ada.sigma_hat, SENSOR_SIGMA, rtol=0.15)
    # the switch keeps one filter per rounded σ, each the steady-state filter of that σ
    assert all(np.allclose(kf.R, np.diag(kf.sigma_y ** 2)) for kf in ada._filters.values())
    # after a reset it starts from the design again
    ada.reset(u0=model.u_op)
    assert ada.sigma_hat is None and ada.active is ada.design


@pytest.mark.parametrize("kw, match", [
    ({"sigma_y_floor": (0.0, 0.01)}, "sigma_y_floor"),
    ({"sigma_y_floor": (0.01,)}, "sigma_y_floor"),
    ({"window": 3}, "window must be an integer number of samples >= 5"),
    ({"q": -1.0}, "q = -1.0"),
])
def test_adaptive_filter_bad_settings(kw, match):
    from refrig.control.kalman import AdaptiveKalmanFilter

    args = {"q": 1e-3, "sigma_y_floor": (0.01, 0.01), "window": 60, **kw}
    with pytest.raises(ValueError, match=match):
        AdaptiveKalmanFilter(synthetic_model(), **args)


def test_rmpc_uses_the_adaptive_filter_when_told_to():
    from refrig.benchmark.registry import controller_options, make_controller
    from refrig.control.kalman import AdaptiveKalmanFilter
    from refrig.tuning.space import space_dimensions

    model = synthetic_model()
    assert isinstance(RMPC(model=model, estimator="kalman").observer, SteadyStateKalmanFilter)
    ada = RMPC(model=model, estimator="kalman", kalman_noise_window=30,
               kalman_sigma_floor=(0.002, 0.003))
    assert isinstance(ada.observer, AdaptiveKalmanFilter)
    np.testing.assert_array_equal(ada.observer.sigma_y_floor, [0.002, 0.003])
    # the window is an estimator's setting: the Luenberger observer ignores it
    assert isinstance(RMPC(model=model, kalman_noise_window=30).observer, LuenbergerObserver)
    reg = make_controller("rmpc-sci-adaptive", model=model)
    assert reg.name == "rmpc-sci-adaptive" and isinstance(reg.observer, AdaptiveKalmanFilter)
    assert controller_options("rmpc-sci-adaptive").defaults()["kalman_noise_window"] == 60
    names = {d.name for d in space_dimensions("rmpc-sci-adaptive")}
    assert names == {d.name for d in space_dimensions("rmpc-sci-kalman")} | {"floor_scale"}
    for window in (3, 2.5, -1):
        with pytest.raises(ValueError, match="kalman_noise_window must be 0 .the fixed filter. "
                                             "or a number of samples >= 5"):
            RMPC(model=model, estimator="kalman", kalman_noise_window=window)


def test_adaptive_rmpc_measures_the_sensor_noise_on_the_plant():
    # closed loop on the plant: the filter in use at the end is the one of the sensor classes'
    # σ under that noise (the plant's own curvature does not bias the estimate), and of the
    # floor without noise
    from pathlib import Path

    from refrig.benchmark.registry import make_controller
    from refrig.benchmark.runner import run_closed_loop
    from refrig.benchmark.scenario import load_scenario

    scenario = load_scenario(str(Path(__file__).parent / "data" / "short_two_events.toml"))
    noisy = make_controller("rmpc-sci-adaptive", kalman_sigma_floor=(1e-3, 1e-3))
    run_closed_loop(noisy, scenario, noise_std=SENSOR_SIGMA, seed=7)
    # the 60-sample estimate's spread (18 %) and the quarter-octave rounding (9 %)
    np.testing.assert_allclose(noisy.observer.sigma_hat, SENSOR_SIGMA, rtol=0.3)
    clean = make_controller("rmpc-sci-adaptive", kalman_sigma_floor=(1e-3, 1e-3))
    run_closed_loop(clean, scenario)
    np.testing.assert_allclose(clean.observer.sigma_hat, [2.0 ** -10] * 2)
    assert noisy.n_failures == clean.n_failures == 0
