"""Observables on synthetic records with known answers."""

import math

import numpy as np
import pytest

from netfrac.observables import (
    RunRecords,
    compute_observables,
    hidden_length,
    max_stress_drop,
    peak,
    rigidity_strain,
    work_of_extension,
)


def records(step_strain, step_stress, step_n_broken, breaks=(), step_stress_pre=None):
    breaks = list(breaks)
    return RunRecords.from_columns(
        {
            "strain": step_strain,
            "stress_pre": step_stress if step_stress_pre is None else step_stress_pre,
            "stress": step_stress,
            "n_broken": step_n_broken,
        },
        {
            "strain": [b[0] for b in breaks],
            "stress_before": [b[1] for b in breaks],
            "stress_after": [b[2] for b in breaks],
            "n_broken": [b[3] for b in breaks],
        },
    )


def test_rigidity_strain_is_first_strain_above_threshold():
    eps = [0.0, 0.01, 0.02, 0.03, 0.04]
    sig = [0.0, 5e-5, 1e-4, 2e-4, 1e-3]
    assert rigidity_strain(eps, sig) == 0.03  # strictly greater than 1e-4
    assert rigidity_strain(eps, sig, threshold=1e-5) == 0.01
    assert math.isnan(rigidity_strain(eps, [0.0] * 5))


def test_peak_catches_a_brittle_pre_break_state():
    # at eps = 0.03 the relaxed pre-break stress is the peak; the per-step
    # curve (post-avalanche) never shows it
    rec = records(
        [0.0, 0.01, 0.02, 0.03],
        [0.0, 0.01, 0.02, 0.001],
        [0, 0, 0, 3],
        breaks=[(0.03, 0.03, 0.012, 1), (0.03, 0.012, 0.004, 2), (0.03, 0.004, 0.001, 3)],
        step_stress_pre=[0.0, 0.01, 0.02, 0.03],
    )
    assert peak(rec) == (0.03, 0.03, 0)


def test_peak_counts_bonds_broken_up_to_it():
    rec = records(
        [0.0, 0.01, 0.02, 0.03],
        [0.0, 0.01, 0.018, 0.005],
        [0, 0, 1, 4],
        breaks=[(0.02, 0.02, 0.018, 1), (0.03, 0.025, 0.026, 2), (0.03, 0.026, 0.01, 3), (0.03, 0.01, 0.005, 4)],
        step_stress_pre=[0.0, 0.01, 0.02, 0.025],
    )
    # the state after the second break (0.026) is the largest relaxed stress
    assert peak(rec) == (0.026, 0.03, 2)


def test_max_stress_drop_bonfanti():
    eps = np.array([0.0, 1, 2, 3, 4, 5, 6, 7, 8]) * 0.01
    sig = np.array([0.0, 4, 6, 5, 3, 4, 7, 6.5, 0]) * 1e-3
    # falling runs: 6 -> 3 (drop 3e-3, ends at 0.04) and 7 -> 0 (7e-3, ends at 0.08)
    drop, where = max_stress_drop(eps, sig)
    assert drop == pytest.approx(7e-3) and where == pytest.approx(0.08)
    # a slope threshold of 0.2 (per unit strain) splits 7 -> 6.5 (slope -0.05) off
    drop, where = max_stress_drop(eps, sig, slope_threshold=0.2)
    assert drop == pytest.approx(6.5e-3) and where == pytest.approx(0.08)
    assert max_stress_drop([0, 1, 2], [0, 1, 2]) == (0.0, pytest.approx(math.nan, nan_ok=True))


def test_work_of_extension_is_the_trapezoid_integral():
    eps = np.linspace(0, 0.2, 21)
    sig = 3 * eps  # linear: exact under the trapezoid rule
    assert work_of_extension(eps, sig) == pytest.approx(1.5 * 0.2**2, rel=1e-12)
    eps = np.array([0.0, 0.1, 0.3])
    sig = np.array([0.0, 1.0, 0.0])
    assert work_of_extension(eps, sig) == pytest.approx(0.05 + 0.1)


def test_hidden_length():
    assert hidden_length(0.08, 0.02, 0.03) == pytest.approx(2.0)


def test_compute_observables_on_a_failed_run():
    rec = records(
        [0.0, 0.01, 0.02, 0.03, 0.04],
        [0.0, 2e-4, 0.004, 0.002, 0.0],
        [0, 0, 0, 2, 5],
        breaks=[(0.03, 0.005, 0.003, 1), (0.03, 0.003, 0.002, 2)] + [(0.04, 0.003, 0.0, k) for k in (3, 4, 5)],
        step_stress_pre=[0.0, 2e-4, 0.004, 0.005, 0.003],
    )
    obs = compute_observables(rec, n_in=100, mean_threshold=0.02, failed=True)
    assert obs["sigma_c"] == 0.005 and obs["eps_p"] == 0.03 and obs["N_p"] == 0
    assert obs["eps_R"] == 0.01
    assert obs["N_f"] == 5 and obs["n_f"] == 0.05 and obs["eps_f"] == 0.04
    assert obs["delta_sigma_max"] == pytest.approx(0.004) and obs["eps_dsmax"] == 0.04
    assert obs["delta_eps_duct"] == pytest.approx(0.01)
    assert obs["hidden_length"] == pytest.approx((0.03 - 0.01) / 0.02)
    assert obs["W_f"] == pytest.approx(work_of_extension([0, 0.01, 0.02, 0.03, 0.04], [0, 2e-4, 0.004, 0.002, 0]))
    stopped = compute_observables(rec, n_in=100, mean_threshold=0.02, failed=False)
    assert math.isnan(stopped["N_f"]) and math.isnan(stopped["eps_f"])
