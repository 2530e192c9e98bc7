"""The online noise estimate, and the offset-free MPC's filter that adapts to it."""

from __future__ import annotations

import numpy as np
import pytest
from fakes import synthetic_model
from test_mpc import run_loop

from refrig.control.lti import LinearModel
from refrig.control.noise_scale import NoiseScaleEstimator
from refrig.control.ofmpc import OffsetFreeMPC, augment, kalman_gain
from refrig.plant.signals import U0, Y0


def _estimates(signal: np.ndarray, window: int) -> np.ndarray:
    est = NoiseScaleEstimator(signal.shape[1], window)
    out = [est.update(row) for row in signal]
    return np.array([o for o in out if o is not None])


def test_white_noise_sigma_is_recovered_and_its_spread_is_the_documented_one():
    rng = np.random.default_rng(11)
    window, n_runs = 60, 400
    final = []
    for _ in range(n_runs):
        y = np.array([0.05, 0.1]) * rng.standard_normal((window + 2, 2))
        final.append(_estimates(y, window)[-1])
    final = np.array(final) / np.array([0.05, 0.1])
    # mean within 3 standard errors of 1 (the median estimate is nearly unbiased), the
    # relative spread 1.37/sqrt(60) = 0.177 as the module docstring states, to 15 %
    assert np.all(np.abs(final.mean(axis=0) - 1.0) < 3 * 0.18 / np.sqrt(n_runs) + 0.01)
    np.testing.assert_allclose(final.std(axis=0) * np.sqrt(window), 1.37, rtol=0.15)


def test_level_slope_and_slow_dynamics_do_not_count_as_noise():
    t = np.arange(400.0)
    ramp_and_step = np.column_stack([-20 + 0.01 * t + (t > 200) * 0.5,
                                     7 + 2 * np.exp(-t / 35.0)])
    est = _estimates(ramp_and_step, 60)
    # a ramp has no second difference; the step leaves two samples the median ignores; the
    # 35-s exponential's curvature is below 2/35² = 1.6e-3 K per sample²
    assert np.all(est[:, 0] < 1e-12)  # rounding of the ramp's samples
    assert np.all(est[:, 1] < 2.0 / 35**2)


def test_no_estimate_before_the_window_is_full_and_bad_input():
    est = NoiseScaleEstimator(2, 5)
    assert [est.update([0.0, k]) is None for k in range(6)] == [True] * 6
    assert est.update([1.0, 1.0]) is not None
    with pytest.raises(ValueError, match="window must be an integer number of samples >= 5"):
        NoiseScaleEstimator(2, 3)
    with pytest.raises(ValueError, match="y must be 2 finite numbers"):
        est.update([np.nan, 0.0])


def _noisy_loop(ctrl, sigma, seed=3, n=900):
    model = synthetic_model()
    plant = LinearModel(model.A, 1.2 * model.B, model.C, model.D, u_op=U0, y_op=Y0)
    rng = np.random.default_rng(seed)
    noise = np.asarray(sigma) * rng.standard_normal((n, 2))
    r_step = Y0 + np.array([-0.5, 0.4])
    return run_loop(ctrl, plant, n, lambda k: Y0 if k < 100 else r_step,
                    d_out_of_k=lambda k: noise[k])


def test_adaptive_filter_uses_the_gain_of_the_noise_it_measures():
    model = synthetic_model()
    sigma = (0.05, 0.1)
    noisy = OffsetFreeMPC(model=model, sigma_y=(0.01, 0.01), noise_window=60)
    _noisy_loop(noisy, sigma)
    # the σ it designs for is within a quarter octave and the estimate's spread of the truth
    assert np.all(np.abs(np.log2(noisy.sigma_hat / np.array(sigma))) < 0.25 + 0.5)
    aug = augment(model, "input", 1.0)
    expected = kalman_gain(aug, noisy.sigma_hat, noisy.sigma_x, noisy.sigma_d)
    assert any(np.allclose(g, expected, rtol=1e-12, atol=0) for g in noisy._gains.values())
    # on clean measurements it goes to the floor: the gain of the floor's σ
    clean = OffsetFreeMPC(model=model, sigma_y=(0.05, 0.1), noise_window=60,
                          sigma_y_floor=(0.01, 0.01))
    _noisy_loop(clean, (0.0, 0.0))
    np.testing.assert_allclose(clean.sigma_hat, [2 ** (np.round(4 * np.log2(0.01)) / 4)] * 2)


def test_adaptive_filter_passes_less_noise_than_a_fast_design_and_recovers_clean_speed():
    model = synthetic_model()
    sigma = (0.05, 0.1)

    def moves(ctrl, s):
        _, us, _ = _noisy_loop(ctrl, s)
        return np.abs(np.diff(us[150:], axis=0)).sum(axis=0)

    fast = moves(OffsetFreeMPC(model=model, sigma_y=(0.01, 0.01)), sigma)
    adaptive = moves(OffsetFreeMPC(model=model, sigma_y=(0.01, 0.01), noise_window=60), sigma)
    # the filter designed for the measured σ moves the inputs far less than the one designed
    # for 0.01: at least a factor 2 on both (the design σ differ by 5 and 10)
    assert np.all(adaptive < 0.5 * fast)
    # clean, the adaptive filter removes the offset as the fast design does
    ys, _, _ = _noisy_loop(OffsetFreeMPC(model=model, sigma_y=(0.05, 0.1), noise_window=60,
                                         sigma_y_floor=(0.01, 0.01)), (0.0, 0.0))
    np.testing.assert_allclose(ys[-10:].mean(axis=0), Y0 + np.array([-0.5, 0.4]), atol=1e-4)


def test_move_weight_calms_the_inputs_and_bad_options_are_refused():
    model = synthetic_model()
    sigma = (0.05, 0.1)
    _, u0, _ = _noisy_loop(OffsetFreeMPC(model=model, sigma_y=sigma), sigma)
    _, u1, _ = _noisy_loop(OffsetFreeMPC(model=model, sigma_y=sigma, W_du=(1.0, 1.0)), sigma)
    assert np.all(np.abs(np.diff(u1, axis=0)).sum(axis=0)
                  < np.abs(np.diff(u0, axis=0)).sum(axis=0))
    with pytest.raises(ValueError, match="noise_window must be 0"):
        OffsetFreeMPC(model=model, noise_window=-1)
    with pytest.raises(ValueError, match="sigma_y_floor must be 2 positive"):
        OffsetFreeMPC(model=model, sigma_y_floor=(0.0, 0.01))
