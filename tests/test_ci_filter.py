"""The conditional integral whose condition reads a low-passed output (``filter_s``): the paper's
law at 0, the closed-form lag on a step, fewer switches under white noise."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.stats import norm

from refrig.control.conditional_integral import ConditionalIntegral
from refrig.control.integrals import GeneralizedConditionalIntegral
from refrig.control.rmpc import RMPC
from refrig.control.rmpc_variants import make_rmpc_sci
from refrig.published import PAPER_CONTROLLER

# the paper's law, as refrig.published stores it
E_TH = np.array(PAPER_CONTROLLER.e_th)
K_I = np.array(PAPER_CONTROLLER.K_I)


def _paper_law(r, y, K_I=K_I, e_th=E_TH):
    """The paper's r_MPC written out: the sum of the errors below the threshold."""
    out, s = [], np.zeros(2)
    for rk, yk in zip(r, y, strict=True):
        e = rk - yk
        s = s + np.where(np.abs(e) < e_th, e, 0.0)
        out.append(rk + K_I * s)
    return np.array(out)


@pytest.mark.parametrize("cls", [ConditionalIntegral, GeneralizedConditionalIntegral])
def test_zero_time_constant_is_the_papers_law_exactly(cls):
    rng = np.random.default_rng(0)
    r = np.repeat([[-22.45, 14.65], [-22.15, 16.15]], 100, axis=0)
    y = r + rng.standard_normal(r.shape) * E_TH  # noise as large as the thresholds
    ci = cls(K_I=K_I, e_th=E_TH, filter_s=0.0)
    got = np.array([ci.update(rk, yk) for rk, yk in zip(r, y, strict=True)])
    np.testing.assert_array_equal(got, _paper_law(r, y))


@pytest.mark.parametrize(("tau_s", "e0"), [(10.0, 0.2), (30.0, 0.2), (7.0, 0.06)])
def test_a_step_of_the_output_is_counted_for_the_closed_form_time(tau_s, e0):
    """The error jumps from 0 to e0 > e_th by a step of the output at sample k0. The filtered
    error, sampled exactly with y held over the interval ending at each sample, is
    ``e0 (1 - exp(-(k - k0 + 1) Ts / τ))``: the samples after the step are counted until
    ``(k - k0 + 1) Ts >= τ ln(e0 / (e0 - e_th))``; each counted sample adds the raw error e0."""
    Ts, k0, r = 1.0, 20, np.array([-22.45, 14.65])
    ci = ConditionalIntegral(K_I=K_I, e_th=E_TH, filter_s=tau_s, Ts_s=Ts)
    counted = []
    for k in range(200):
        y = r - (np.array([e0, 0.0]) if k >= k0 else 0.0)
        r_mpc = ci.update(r, y)
        counted.append(bool(ci.last_included[0]))
    expected = math.ceil(tau_s * math.log(e0 / (e0 - E_TH[0])) / Ts) - 1
    assert all(counted[:k0]) and sum(counted[k0:]) == expected and all(counted[k0:k0 + expected])
    assert r_mpc[0] == pytest.approx(r[0] + K_I[0] * expected * e0, rel=1e-12)


def test_a_step_of_the_reference_leaves_the_sum_at_once():
    """The reference is exact: only the output is filtered, so a reference step larger than
    e_th stops the sum at its first sample (the paper's behaviour on a reference step)."""
    ci = ConditionalIntegral(K_I=K_I, e_th=E_TH, filter_s=30.0)
    y = np.array([-22.45, 14.65])
    for _ in range(50):
        ci.update(y, y)
    ci.update(y + [0.0, 1.0], y)
    assert ci.last_included.tolist() == [True, False]


def _switches(included):
    return int(np.sum(np.diff(np.asarray(included, dtype=int), axis=0) != 0))


def test_under_white_noise_the_filtered_condition_chatters_less():
    """A settled error half the threshold under white noise of σ = e_th (the sensor level on
    Tsec_evap_out against the paper's e_th,1): the raw condition counts a sample with the
    probability P(|e_th/2 + n| < e_th) and switches every other sample or so; through τ = 10 s
    the noise's σ falls to σ sqrt((1 - a)/(1 + a)) = 0.22 σ, 2.2 of them from the threshold."""
    sigma, e_true, n = E_TH[0], E_TH[0] / 2, 4000
    rng = np.random.default_rng(11)
    r = np.array([-22.45, 14.65])
    y = r - [e_true, 0.0] - np.column_stack([rng.standard_normal(n) * sigma, np.zeros(n)])
    results = {}
    for tau in (0.0, 10.0):
        ci = ConditionalIntegral(K_I=K_I, e_th=E_TH, filter_s=tau)
        included = []
        for yk in y:
            ci.update(r, yk)
            included.append(bool(ci.last_included[0]))
        results[tau] = included
    p_raw = norm.cdf((E_TH[0] - e_true) / sigma) - norm.cdf((-E_TH[0] - e_true) / sigma)
    # 4000 samples: the count's standard error is sqrt(p (1 - p) / 4000) < 0.008; 0.03 is > 3.5
    assert np.mean(results[0.0]) == pytest.approx(p_raw, abs=0.03)
    assert np.mean(results[10.0]) > 0.95
    raw, filtered = _switches(results[0.0]), _switches(results[10.0])
    assert raw > 0.4 * n  # 2 p (1 - p) = 0.47 of the samples
    assert filtered < 0.1 * raw, (raw, filtered)


def test_the_settled_condition_reads_the_filtered_error_and_fires_under_noise():
    """rmpc-sci's settled condition (range below 0.4 e_th over 15 samples) never holds on a raw
    error with σ = e_th; on the filtered error of an offset of 3 e_th it does, and the offset is
    then summed (the raw error, about 3 e_th per sample)."""
    sigma, offset, n = E_TH[0], 3 * E_TH[0], 600
    rng = np.random.default_rng(5)
    r = np.array([-22.45, 14.65])
    y = r - [offset, 0.0] - np.column_stack([rng.standard_normal(n) * sigma, np.zeros(n)])
    settled = {}
    for tau in (0.0, 20.0):
        ci = GeneralizedConditionalIntegral(K_I=K_I, e_th=E_TH, settle_tol=0.4 * E_TH,
                                            filter_s=tau)
        flags = []
        for yk in y:
            ci.update(r, yk)
            ci.note_input([50.0, 40.0], [10.0, 30.0], [100.0, 50.0])
            flags.append(bool(ci.last_included[0]))
        settled[tau] = (np.mean(flags[100:]), ci.error_sum[0])
    assert settled[0.0][0] < 0.05
    assert settled[20.0][0] > 0.5
    # settled within the first window or two: nearly every sample summed, each about the offset
    assert settled[20.0][1] > 0.8 * n * offset


@pytest.mark.parametrize("make", [RMPC, make_rmpc_sci])
def test_the_controllers_pass_the_time_constant_and_keep_the_papers_law_by_default(make):
    from fakes import synthetic_model

    assert make(model=synthetic_model()).ci.filter_s == 0.0
    ci = make(model=synthetic_model(), ci_filter_s=8.0).ci
    assert ci.filter_s == 8.0 and ci._a == pytest.approx(math.exp(-1 / 8.0))


@pytest.mark.parametrize("value", [-1.0, float("nan"), float("inf")])
def test_bad_time_constant(value):
    with pytest.raises(ValueError, match="filter_s"):
        ConditionalIntegral(filter_s=value)
