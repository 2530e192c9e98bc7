"""The tables and figures of an identification (refrig.report.identification_figures), on a
synthetic model whose fits are known in closed form."""

from __future__ import annotations

import numpy as np
import pytest
from test_identification import _synthetic_frames, synthetic_model

from refrig import identification as ide
from refrig.control.lti import LinearModel
from refrig.identification import state_space as _ss  # its private helpers
from refrig.report import identification_figures as figs


def test_fit_table_rows_columns_and_values():
    m = synthetic_model()
    frames = _synthetic_frames(m)
    # a model with half the gain: an error of half of every response, a known fit per output
    half = LinearModel(m.A, 0.5 * m.B, m.C, m.D, m.u_op, m.y_op)
    tab = figs.fit_table({"truth": m, "half": half}, {"id": frames, "again": frames[:2]},
                        m.u_op, m.y_op)
    assert list(tab.index) == [("id", "Av_up"), ("id", "Av_down"), ("id", "N_up"),
                               ("id", "N_down"), ("id", "all"), ("again", "Av_up"),
                               ("again", "Av_down"), ("again", "all")]
    assert list(tab.columns) == [("truth", "Tsec_evap_out"), ("truth", "TSH"),
                                 ("half", "Tsec_evap_out"), ("half", "TSH")]
    np.testing.assert_allclose(tab["truth"].to_numpy(), 100.0, atol=1e-9)
    # independently: the same fits from nrmse_fit on the deviations
    _, y = ide.to_deviation(frames[2], m.u_op, m.y_op)
    np.testing.assert_allclose(tab.loc[("id", "N_up"), "half"].to_numpy(),
                               ide.nrmse_fit(y, 0.5 * y), atol=1e-9)
    # the "all" row is the model's meta definition (experiments concatenated)
    assert _ss._fits(half, frames, 1.0)["all"] == pytest.approx(
        tab.loc[("id", "all"), "half"].tolist(), abs=1e-12)


def test_fit_table_rejects_bad_input():
    m = synthetic_model()
    frames = _synthetic_frames(m)
    with pytest.raises(ValueError, match="no models"):
        figs.fit_table({}, {"id": frames}, m.u_op, m.y_op)
    with pytest.raises(ValueError, match="'id' has no experiments"):
        figs.fit_table({"m": m}, {"id": []}, m.u_op, m.y_op)
    twice = [frames[0], frames[0]]
    with pytest.raises(ValueError, match="unique"):
        figs.fit_table({"m": m}, {"id": twice}, m.u_op, m.y_op)
    with pytest.raises(TypeError, match="LinearModel or a SubspaceStart"):
        figs.fit_table({"m": "not a model"}, {"id": frames}, m.u_op, m.y_op)


def test_pole_table_closed_form():
    tab = figs.pole_table(np.array([-0.02, -0.3 + 0.4j, -0.3 - 0.4j]))
    np.testing.assert_allclose(tab["time constant (s)"], [50.0, 1 / 0.3, 1 / 0.3])
    np.testing.assert_allclose(tab["damping"], [1.0, 0.6, 0.6])   # |p| = 0.5
    np.testing.assert_allclose(tab["imag (1/s)"], [0.0, 0.4, -0.4])
    with pytest.raises(ValueError, match="left half-plane"):
        figs.pole_table(np.array([-0.1, 0.0]))


def test_plot_fits_titles_carry_the_fits():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    m = synthetic_model()
    frames = _synthetic_frames(m)
    half = LinearModel(m.A, 0.5 * m.B, m.C, m.D, m.u_op, m.y_op)
    fig = figs.plot_fits(frames[:2], {"truth": m, "half": half}, m.u_op, m.y_op)
    axes = fig.axes
    assert len(axes) == 4
    _, y = ide.to_deviation(frames[1], m.u_op, m.y_op)
    expected = ide.nrmse_fit(y[:, 1], 0.5 * y[:, 1])
    assert axes[3].get_title() == f"Av_down: TSH, fit truth 100.0 %, half {expected:.1f} %"
    # plant data plus one line per model
    assert len(axes[0].get_lines()) == 3
    plt.close(fig)
    with pytest.raises(ValueError, match="no experiments"):
        figs.plot_fits([], {"truth": m}, m.u_op, m.y_op)


def test_plot_model_responses_ends_at_the_dc_gains():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    m = synthetic_model()
    # slowest pole 0.02 1/s: after 1000 s (20 time constants) the step is at its final value
    fig = figs.plot_model_responses({"truth": m}, t_end_s=1000.0)
    axes = np.array(fig.axes).reshape(4, 2)
    G = m.dc_gain()
    for i in range(2):
        for j in range(2):
            step_line = axes[2 * i + j, 0].get_lines()[0]
            assert step_line.get_ydata()[-1] == pytest.approx(G[i, j], rel=1e-6)
            gain_line = axes[2 * i + j, 1].get_lines()[0]
            # at the lowest frequency (1e-4 rad/s, 200 times below the slowest pole) |G| ~ |G(0)|
            assert gain_line.get_ydata()[0] == pytest.approx(abs(G[i, j]), rel=1e-3)
    plt.close(fig)
    with pytest.raises(ValueError, match="t_end_s"):
        figs.plot_model_responses({"truth": m}, t_end_s=-1.0)
