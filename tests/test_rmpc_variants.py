"""The RMPC variants with the generalized conditional integral: the paper's law as their special
case in closed loop, the registry, and the settled condition removing a frozen offset."""

from __future__ import annotations

import numpy as np
from fakes import synthetic_model
from test_mpc import run_loop

from refrig.benchmark.registry import make_controller
from refrig.control.lti import LinearModel
from refrig.control.rmpc import RMPC
from refrig.control.rmpc_variants import RMPCGeneralizedCI
from refrig.plant.signals import U0, Y0


def _reference(k):
    return Y0 if k < 10 else Y0 + np.array([-0.3, 0.6])


def test_special_case_is_the_paper_in_closed_loop():
    # settle_tol = 0 and alpha = 1: the same inputs as the paper's RMPC on a mismatched plant,
    # sample by sample (the conditional integral is the only difference between the classes)
    model = synthetic_model()
    plant = LinearModel(model.A, 1.2 * model.B, model.C, model.D, u_op=U0, y_op=Y0)
    _, u_paper, _ = run_loop(RMPC(model=model), plant, 300, _reference)
    _, u_gen, _ = run_loop(RMPCGeneralizedCI(model=model, settle_tol=(0.0, 0.0), alpha=1.0),
                           plant, 300, _reference)
    np.testing.assert_allclose(u_gen, u_paper, rtol=0, atol=1e-9)


def test_registered_variants():
    sci = make_controller("rmpc-sci")
    fci = make_controller("rmpc-fci")
    assert sci.name == "rmpc-sci" and fci.name == "rmpc-fci"
    np.testing.assert_allclose(sci.ci.settle_tol, 0.4 * np.array(RMPC.e_th))
    assert sci.ci.alpha == 1.0 and sci.ci.settle_window == 15
    assert fci.ci.alpha == 0.5 and np.all(fci.ci.settle_tol == 0) and fci.ci.memory is None


def test_settled_condition_removes_an_offset_the_papers_law_keeps():
    # a plant with 40 % less gain than the model and an output disturbance: the offset the MPC
    # leaves (about 0.009) is above e_th = 0.001 and the error never crosses below e_th on its
    # way there, so the paper's law never sums it; the settled condition does
    model = synthetic_model()
    plant = LinearModel(model.A, 0.6 * model.B, model.C, model.D, u_op=U0, y_op=Y0)
    e_th = (0.001, 0.001)

    def dist(k):
        return np.array([0.5, -0.5]) if k > 20 else np.zeros(2)

    ys_p, _, _ = run_loop(RMPC(model=model, e_th=e_th), plant, 600, lambda k: Y0, dist)
    ys_s, _, _ = run_loop(RMPCGeneralizedCI(model=model, e_th=e_th, settle_tol=(0.0002, 0.0002)),
                          plant, 600, lambda k: Y0, dist)
    offset_paper = np.abs(ys_p[-10:].mean(axis=0) - Y0)
    offset_settled = np.abs(ys_s[-10:].mean(axis=0) - Y0)
    assert offset_paper.max() > 5e-3
    assert offset_settled.max() < 1e-4


def test_the_noise_design_of_rmpc_sci_differs_from_it_by_its_estimator_only():
    # rmpc-sci-kalman is rmpc-sci with the Kalman filter for its estimator: told to use the
    # Luenberger observer it runs exactly as rmpc-sci, and with its default it does not
    from refrig.benchmark.registry import controller_options
    from refrig.tuning.space import space_dimensions

    model = synthetic_model()
    plant = LinearModel(model.A, 1.2 * model.B, model.C, model.D, u_op=U0, y_op=Y0)
    kal = make_controller("rmpc-sci-kalman", model=model)
    assert kal.name == "rmpc-sci-kalman" and kal.estimator == "kalman"
    _, u_sci, _ = run_loop(make_controller("rmpc-sci", model=model), plant, 200, _reference)
    _, u_luen, _ = run_loop(make_controller("rmpc-sci-kalman", model=model,
                                            estimator="luenberger"), plant, 200, _reference)
    _, u_kal, _ = run_loop(kal, plant, 200, _reference)
    np.testing.assert_array_equal(u_luen, u_sci)
    assert np.max(np.abs(u_kal - u_sci)) > 1e-3
    # its search space: rmpc-sci's without the observer poles, with the filter's two settings
    names = {d.name for d in space_dimensions("rmpc-sci-kalman")}
    assert {"kalman_q", "ci_filter_s", "settle_window", "W_du_1"} <= names
    assert "pole_scale" not in names
    assert controller_options("rmpc-sci-kalman").defaults()["estimator"] == "kalman"
