"""Tests of the step-response identification (refrig.identification: experiments, state_space, refinement).

Most tests use a synthetic 4th-order 2x2 plant whose truth is known; one runs the identification
on the plant re-creation and checks it against the saved model and the exact linearization.
"""

from __future__ import annotations

import json
import re

import numpy as np
import pytest
from scipy.linalg import expm
from scipy.signal import cont2discrete

from refrig import identification as ide
from refrig.control.lti import LinearModel, zoh_discretize
from refrig.errors import ValidRegionError
from refrig.identification import refinement as _ref  # its private helpers
from refrig.paths import IDENTIFIED_MODEL_FILE
from refrig.plant.signals import D0, U0, Y0

# --- a synthetic plant --------------------------------------------------------------------------

#: Poles of the synthetic plant, 1/s: two time scales (50 s and 10 s, 20 s and 3.3 s).
TRUE_POLES = np.array([-0.02, -0.05, -0.1, -0.3])


def synthetic_model() -> LinearModel:
    """Stable, coupled 4th-order 2x2 continuous model (every mode reaches both outputs)."""
    T = np.array([[1.0, 0.3, -0.2, 0.1], [0.2, 1.0, 0.4, -0.3],
                  [-0.1, 0.5, 1.0, 0.2], [0.3, -0.2, 0.1, 1.0]])
    A = T @ np.diag(TRUE_POLES) @ np.linalg.inv(T)
    B = np.array([[0.002, -0.004], [0.01, 0.006], [-0.02, 0.03], [0.05, -0.04]])
    C = np.array([[1.0, -2.0, 0.5, 0.3], [-3.0, 1.0, 2.0, 4.0]])
    return LinearModel(A, B, C, np.zeros((2, 2)), U0, Y0)


class LinearPlant:
    """The PlantSimulator interface around a LinearModel, exact under ZOH, with optional noise."""

    Ts_s = 1.0

    def __init__(self, model: LinearModel, noise_std=0.0, seed=0, fail_below_y2=None):
        self.model = model
        self.Ad, self.Bd = zoh_discretize(model.A, model.B, self.Ts_s)
        self.noise_std = noise_std
        self.rng = np.random.default_rng(seed)
        self.fail_below_y2 = fail_below_y2

    def _y(self):
        y = self.model.y_op + self.model.C @ self.x
        return y + self.noise_std * self.rng.standard_normal(2)

    def reset(self, u0, d0):
        self.x = np.zeros(self.model.n_states)
        return self._y()

    def step(self, u, d):
        self.x = self.Ad @ self.x + self.Bd @ (np.asarray(u) - self.model.u_op)
        y = self._y()
        if self.fail_below_y2 is not None and y[1] < self.fail_below_y2:
            raise ValidRegionError(f"superheat lost (TSH = {y[1]:.3f} K)")
        return y


def _sorted_poles(model):
    return np.sort(model.poles().real)


def _short_experiments():
    """The default designs, shortened: 400 s is eight time constants of the slowest pole."""
    return (ide.default_identification_experiments(duration_s=400.0),
            ide.default_validation_experiments(dwell_s=200.0))


# --- identification of the synthetic plant ------------------------------------------------------


def test_noise_free_synthetic_plant_is_recovered():
    m = synthetic_model()
    res = ide.identify(LinearPlant(m), *_short_experiments(), u0=U0, d0=D0, progress=False)
    # Noise-free data of a 4th-order LTI plant: the model class contains the truth, so the
    # recovery is limited by round-off and the optimiser's tolerances (1e-10) only.
    np.testing.assert_allclose(_sorted_poles(res.model), np.sort(TRUE_POLES), rtol=1e-6)
    np.testing.assert_allclose(res.model.dc_gain(), m.dc_gain(), rtol=1e-6)
    assert np.all(np.abs(res.model.poles().imag) < 1e-8)
    for fits in res.fit_validation.values():
        assert min(fits) > 99.99
    assert np.all(res.model.D == 0.0)
    meta = res.model.meta
    assert meta["step_response_lag0_over_steady_state"] < 1e-9
    assert len(meta["identification_experiments"]) == 4
    json.dumps(meta)  # the whole meta can be saved
    # every start was tried, nfoursid among them, and the best refinement was kept
    names = [c.method for c in res.candidates]
    assert "nfoursid" in names and any(n.startswith("era") for n in names)
    assert res.refinement.cost_end == min(c.cost_end for c in res.candidates)


def test_noisy_synthetic_plant_is_recovered_to_stated_tolerances():
    m = synthetic_model()
    # Output noise of 0.01 (°C, K) against steady-state responses of 1.5-15: a realistic
    # sensor-like level. Tolerances: with about 10^4 samples the estimates' scatter is of order
    # 0.1 % for the DC gain and 1 % for the fastest pole (seen over seeds 0-3: at most 0.02 %
    # and 0.3 %); 1 % and 3 % leave margin without hiding a biased estimate.
    res = ide.identify(LinearPlant(m, noise_std=0.01, seed=0), *_short_experiments(), u0=U0,
                       d0=D0, progress=False)
    g_true = m.dc_gain()
    assert np.abs(res.model.dc_gain() - g_true).max() < 0.01 * np.abs(g_true).max()
    np.testing.assert_allclose(_sorted_poles(res.model), np.sort(TRUE_POLES), rtol=0.03)
    for name, fits in res.fit_validation.items():
        assert min(fits) > 95.0, (name, fits)


def test_step_response_estimate_is_exact_on_noise_free_data():
    m = synthetic_model()
    exps = ide.default_identification_experiments(duration_s=300.0)
    frames = ide.run_experiments(LinearPlant(m), exps, U0, D0, progress=False)
    sets = [ide.to_deviation(df, m.u_op, m.y_op) for df in frames]
    S = ide.step_response_estimate(sets)
    # independent: the unit step response of the discretized model, by direct recursion
    Ad, Bd = zoh_discretize(m.A, m.B, 1.0)
    x = np.zeros((4, 2))
    for lag in range(len(S)):
        np.testing.assert_allclose(S[lag], m.C @ x, atol=1e-10)
        x = Ad @ x + Bd


def test_identification_is_deterministic():
    m = synthetic_model()
    exps, _ = _short_experiments()
    frames = ide.run_experiments(LinearPlant(m, 0.01, seed=3), exps, U0, D0, progress=False)
    a = ide.identify_from_data(frames, [], U0, m.y_op, use_nfoursid=False).model
    b = ide.identify_from_data(frames, [], U0, m.y_op, use_nfoursid=False).model
    np.testing.assert_array_equal(a.A, b.A)
    np.testing.assert_array_equal(a.C, b.C)


# --- building blocks ----------------------------------------------------------------------------


def test_zoh_discretize_matches_scipy_and_d2c_inverts_it():
    m = synthetic_model()
    Ad, Bd = zoh_discretize(m.A, m.B, 1.0)
    Ad_ref, Bd_ref, *_ = cont2discrete((m.A, m.B, m.C, m.D), 1.0, method="zoh")
    np.testing.assert_allclose(Ad, Ad_ref, atol=1e-13)
    np.testing.assert_allclose(Bd, Bd_ref, atol=1e-13)
    A, B, how = ide.d2c_zoh(Ad, Bd, 1.0)
    assert how == "zoh-logm"
    np.testing.assert_allclose(A, m.A, atol=1e-11)
    np.testing.assert_allclose(B, m.B, atol=1e-11)


def test_d2c_falls_back_to_tustin_for_a_negative_real_discrete_pole():
    # z = -0.5 is no ZOH sample of any real continuous pole; the bilinear inverse exists
    A_c = np.diag([-6.0, -0.2])  # Tustin at Ts = 1: z = (1 - 3)/(1 + 3) = -0.5 for s = -6
    B_c = np.array([[1.0, 0.5], [0.2, 1.0]])
    Ad, Bd, *_ = cont2discrete((A_c, B_c, np.eye(2), np.zeros((2, 2))), 1.0, method="bilinear")
    assert np.min(np.linalg.eigvals(Ad).real) < 0
    A, B, how = ide.d2c_zoh(Ad, Bd, 1.0)
    assert how.startswith("tustin") and "negative real axis" in how
    np.testing.assert_allclose(A, A_c, atol=1e-12)
    np.testing.assert_allclose(B, B_c, atol=1e-12)


@pytest.mark.parametrize("a0, a1", [(1e-3, 0.07), (0.25, 1.0), (0.0049, 0.14), (2.0, 0.1),
                                    (100.0, 30.0), (1e-10, 2e-5)])
def test_closed_form_block_discretization_equals_expm(a0, a1):
    # cases: two real poles, a complex pair, a double pole (0.14^2/4 = 0.0049), a lightly
    # damped pair, fast poles, and very slow poles (the expm branch)
    A = np.array([[0.0, 1.0], [-a0, -a1]])
    B = np.array([[0.0, 0.3], [1.0, 2.0]])
    M, Bd = _ref._zoh_block(A, B, 1.0)
    aug = np.zeros((4, 4))
    aug[:2, :2], aug[:2, 2:] = A, B
    E = expm(aug)
    np.testing.assert_allclose(M, E[:2, :2], rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(Bd, E[:2, 2:], rtol=1e-9, atol=1e-14)


def test_fast_block_simulation_equals_state_recursion():
    rng = np.random.default_rng(1)
    blocks = [(np.array([[0.0, 1.0], [-0.001, -0.07]]), np.array([[0.0, 0.4], [1.0, -0.2]])),
              (np.array([[0.0, 1.0], [-0.5, -0.2]]), np.array([[0.0, 1.5], [1.0, 0.3]])),
              (np.array([[-0.3]]), np.array([[1.0, -0.7]]))]
    u = np.repeat(rng.standard_normal((30, 2)), 10, axis=0)
    X = _ref._block_states(blocks, u, 1.0)
    A = np.zeros((5, 5))
    A[:2, :2], A[2:4, 2:4], A[4:, 4:] = blocks[0][0], blocks[1][0], blocks[2][0]
    B = np.vstack([b[1] for b in blocks])
    C = rng.standard_normal((2, 5))
    y_ref = ide.simulate_zoh(LinearModel(A, B, C, np.zeros((2, 2)), [0, 0], [0, 0]), u, 1.0)
    np.testing.assert_allclose(X @ C.T, y_ref, atol=1e-10)


def test_every_parameter_vector_is_a_stable_model():
    st = _ref._Structure(block_sizes=(2, 2, 1), norm_input=(0, 1, 0), m=2)
    rng = np.random.default_rng(0)
    for _ in range(200):
        theta = rng.normal(0.0, 5.0, size=2 + 2 + 2 + 2 + 1 + 1)
        for Ak, _ in _ref._theta_to_blocks(theta, st):
            assert np.all(np.linalg.eigvals(Ak).real < 0)


def test_block_companion_round_trip_keeps_the_transfer_function():
    m = synthetic_model()
    theta, st, notes = _ref._model_to_theta(m.A, m.B, floor=1e-5, ceiling=1.0)
    assert notes == []
    blocks = _ref._theta_to_blocks(theta, st)
    u = np.zeros((400, 2))
    u[10:, 0], u[200:, 1] = 1.0, -2.0
    X = _ref._block_states(blocks, u, 1.0)
    y = ide.simulate_zoh(m, u, 1.0) - 0.0
    C, _ = _ref._output_map(X, u, y, fit_D=False)
    np.testing.assert_allclose(X @ C.T, y, atol=1e-9)


def test_unstable_starting_pole_is_mirrored_and_noted():
    A = np.diag([0.01, -0.05, -0.1, -0.3])
    B = np.ones((4, 2)) + np.arange(8).reshape(4, 2) * 0.1
    theta, st, notes = _ref._model_to_theta(A, B, floor=1e-5, ceiling=1.0)
    poles = np.concatenate([np.linalg.eigvals(Ak) for Ak, _ in _ref._theta_to_blocks(theta, st)])
    np.testing.assert_allclose(np.sort(poles.real), [-0.3, -0.1, -0.05, -0.01], rtol=1e-9)
    assert len(notes) == 1 and "0.01" in notes[0]


def test_modal_form_is_an_equivalent_realization():
    m = synthetic_model()
    A, B, C = ide.to_modal_form(m.A, m.B, m.C)
    np.testing.assert_allclose(np.diag(A), [-0.02, -0.05, -0.1, -0.3], rtol=1e-9)
    np.testing.assert_allclose(A - np.diag(np.diag(A)), 0.0, atol=1e-15)
    np.testing.assert_allclose(-C @ np.linalg.solve(A, B), m.dc_gain(), rtol=1e-9)


# --- fit metric ---------------------------------------------------------------------------------


def test_nrmse_fit_closed_form_cases():
    y = np.array([1.0, -1.0, 1.0, -1.0])     # mean 0, ||y - mean|| = 2
    assert ide.nrmse_fit(y, y) == pytest.approx(100.0)
    assert ide.nrmse_fit(y, np.zeros(4)) == pytest.approx(0.0)          # the mean: 0 %
    assert ide.nrmse_fit(y, 0.5 * y) == pytest.approx(50.0)             # error ||y||/2
    assert ide.nrmse_fit(y, -y) == pytest.approx(-100.0)                # can be negative
    two = ide.nrmse_fit(np.column_stack([y, 3 + 2 * y]), np.column_stack([0.5 * y, 3 + 2 * y]))
    np.testing.assert_allclose(two, [50.0, 100.0])
    assert np.isnan(ide.nrmse_fit(np.ones(4), np.ones(4)))             # flat output: undefined
    with pytest.raises(ValueError, match="shape"):
        ide.nrmse_fit(y, y[:3])


# --- bad input ----------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "exp, match",
    [
        (ide.StepExperiment.single("x", "Pressure_Pa", 1.0, 20.0, 300.0), r"unknown input 'Pressure_Pa'.*Av_pct"),
        (ide.StepExperiment.single("x", "Av_pct", 0.0, 20.0, 300.0), "non-zero"),
        (ide.StepExperiment.single("x", "Av_pct", float("nan"), 20.0, 300.0), "finite"),
        (ide.StepExperiment.single("x", "Av_pct", 60.0, 20.0, 300.0), r"Av_pct reaches .*\(10, 100\)"),
        (ide.StepExperiment.single("x", "N_Hz", -7.0, 20.0, 300.0), r"N_Hz reaches .*\(30, 50\)"),
        (ide.StepExperiment.single("x", "N_Hz", 1.0, 20.5, 300.0), "sample grid"),
        (ide.StepExperiment.single("x", "N_Hz", 1.0, 0.0, 300.0), "starts at steady state"),
        (ide.StepExperiment.single("x", "N_Hz", 1.0, 20.0, 300.5), "multiple"),
        (ide.StepExperiment.single("x", "N_Hz", 1.0, 20.0, 5.0), "at least 10 samples"),
        (ide.StepExperiment("x", (), 300.0), "no steps"),
    ],
)
def test_bad_experiments_are_rejected_with_the_field_named(exp, match):
    with pytest.raises(ValueError, match=match):
        ide.run_experiments(LinearPlant(synthetic_model()), [exp], U0, D0, progress=False)


def test_sample_time_mismatch_is_rejected():
    exp = ide.StepExperiment.single("x", "Av_pct", 1.0, 20.0, 300.0, Ts_s=0.5)
    with pytest.raises(ValueError, match="differs from the plant's sample time"):
        ide.run_experiments(LinearPlant(synthetic_model()), [exp], U0, D0, progress=False)


def test_valid_region_error_names_the_experiment():
    # in the synthetic plant a higher N lowers y2 by 1.5 K/Hz
    plant = LinearPlant(synthetic_model(), fail_below_y2=Y0[1] - 0.5)
    exp = ide.StepExperiment.single("big_N_up", "N_Hz", 2.0, 20.0, 300.0)
    with pytest.raises(ValidRegionError, match="superheat lost") as info:
        ide.run_experiments(plant, [exp], U0, D0, progress=False)
    assert any("big_N_up" in note for note in info.value.__notes__)


def test_identification_needs_a_step_on_every_input():
    m = synthetic_model()
    exps = [ide.StepExperiment.single("Av_only", "Av_pct", 5.0, 20.0, 300.0)]
    frames = ide.run_experiments(LinearPlant(m), exps, U0, D0, progress=False)
    with pytest.raises(ValueError, match="never change"):
        ide.identify_from_data(frames, [], U0, m.y_op)


def test_duplicate_experiment_names_are_rejected():
    e = ide.StepExperiment.single("same", "Av_pct", 5.0, 20.0, 300.0)
    with pytest.raises(ValueError, match="unique"):
        ide.identify(LinearPlant(synthetic_model()), [e], [e], u0=U0, d0=D0, progress=False)


# --- saving -------------------------------------------------------------------------------------


def test_save_and_load_round_trip(tmp_path):
    m = synthetic_model()
    exps = ide.default_identification_experiments(duration_s=300.0)
    vals = ide.default_validation_experiments(dwell_s=150.0)
    res = ide.identify(LinearPlant(m), exps, vals, u0=U0, d0=D0, progress=False,
                       use_nfoursid=False)
    path = ide.save_result(res, tmp_path / "models" / "m.json")
    loaded = ide.load_model(path)
    np.testing.assert_array_equal(loaded.A, res.model.A)
    np.testing.assert_array_equal(loaded.C, res.model.C)
    assert loaded.meta["fit_percent_validation"] == res.fit_validation
    id_exp, val_exp = ide.load_experiments(path)
    assert id_exp == exps and val_exp == vals


# --- the plant re-creation ----------------------------------------------------------------------


def test_saved_model_is_reproduced_by_identify_on_the_plant():
    """``refrig identify`` made data/generated/models/identified_4th_order.json; running the recorded
    experiments again on the plant must give the same model.

    The pipeline is deterministic; what may differ between machines is floating-point round-off
    (BLAS, the JIT-compiled plant), which the optimiser's stopping tolerance (1e-10 on the cost)
    can turn into relative changes of about 1e-5 in the parameters. Hence 1e-3 relative on DC
    gains and poles and 0.05 points on the fits: far below any change of the plant or the method
    that matters, which would move them by percent. If this fails after a change of the plant,
    re-run ``refrig identify``.
    """
    from refrig.plant.model import PlantSimulator

    saved = ide.load_model(IDENTIFIED_MODEL_FILE)
    id_exp, val_exp = ide.load_experiments(IDENTIFIED_MODEL_FILE)
    op = saved.meta["operating_point"]
    plant = PlantSimulator()
    res = ide.identify(plant, id_exp, val_exp, u0=op["u0"], d0=op["d0"], progress=False)
    model = res.model
    np.testing.assert_allclose(model.dc_gain(), saved.dc_gain(), rtol=1e-3)
    np.testing.assert_allclose(np.sort_complex(model.poles()), np.sort_complex(saved.poles()),
                               rtol=1e-3)
    for kind in ("fit_percent_identification", "fit_percent_validation"):
        for name, fits in saved.meta[kind].items():
            np.testing.assert_allclose(model.meta[kind][name], fits, atol=0.05, err_msg=name)
    np.testing.assert_allclose(model.y_op, saved.y_op, atol=1e-9)

    # Physics check, independent of the fit: the identified DC gains agree with the plant's exact
    # (automatic-differentiation) linearization. The steps of ±5 % and ±2 Hz see a slightly
    # nonlinear plant, whose up and down gains differ by a few percent and average out; 2 %
    # allows that, a wrong sign or a mis-scaled gain fails.
    g_lin = res.linearization.dc_gain()
    np.testing.assert_allclose(model.dc_gain(), g_lin, rtol=0.02)
    assert np.all(model.poles().real < 0)
    # and the validation fits reach the project's aim over all validation data
    assert min(model.meta["fit_percent_validation"]["all"]) > 90.0


@pytest.mark.parametrize(
    "argv, match",
    [
        (["identify", "--av-step", "50"], r"--av-step = 50.0 is outside the allowed range \[0.1, 20\] %"),
        (["identify", "--n-step", "nan"], r"--n-step = nan is outside"),
        (["identify", "--duration", "10"], r"--duration = 10.0 is outside .* s"),
    ],
)
def test_cli_bad_options_exit_2_before_running(argv, match, capsys, tmp_path):
    from refrig.cli.main import main

    out = tmp_path / "m.json"
    assert main([*argv, "--out", str(out), "--no-progress"]) == 2
    assert re.search(match, capsys.readouterr().err)
    assert not out.exists()


def test_cli_out_directory_is_rejected(capsys, tmp_path):
    from refrig.cli.main import main

    assert main(["identify", "--out", str(tmp_path), "--no-progress"]) == 2
    assert "is a directory" in capsys.readouterr().err


# --- tables and figures -------------------------------------------------------------------------


def _synthetic_frames(m, noise_std=0.0):
    exps = ide.default_identification_experiments(duration_s=300.0)
    return ide.run_experiments(LinearPlant(m, noise_std=noise_std), exps, U0, D0, progress=False)


def test_subspace_start_simulate_equals_the_continuous_model_it_came_from():
    m = synthetic_model()
    Ad, Bd = zoh_discretize(m.A, m.B, 1.0)
    ss = ide.SubspaceStart("test", Ad, Bd, m.C, np.zeros((2, 2)), m.A, m.B, "zoh-logm")
    u = np.zeros((300, 2))
    u[5:, 0], u[100:, 1] = 2.0, -1.0
    np.testing.assert_allclose(ss.simulate(u), ide.simulate_zoh(m, u, 1.0), atol=1e-12)
    np.testing.assert_allclose(ss.dc_gain(), m.dc_gain(), rtol=1e-10)
    # a feedthrough acts on the same sample
    ss_d = ide.SubspaceStart("d", Ad, Bd, m.C, np.eye(2), m.A, m.B, "zoh-logm")
    np.testing.assert_allclose(ss_d.simulate(u) - ss.simulate(u), u, atol=1e-12)
