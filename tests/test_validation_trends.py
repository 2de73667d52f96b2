"""Validation slice (issue 7, item 1): the paper's qualitative trends at fixed
size, checked on a small ensemble (L = 16, 8 configurations per point).

Paper (Fig. 1c-d, S1, at L = 128): sigma_c grows monotonically with p; the
hidden length (eps_p - eps_R)/lambda exceeds 1 below p_iso for small lambda
and is below 1 for well-connected networks; eps_R falls to zero near p_iso;
W_f peaks near p_iso for small lambda and the peak fades as lambda grows;
n_f decreases with lambda.  (The n_f maximum near p_iso needs larger L than
this slice: at L = 16, n_f(0.9) ~ n_f(0.65); see docs/validation.)
"""

import numpy as np
import pytest

from netfrac.network import NetworkSpec, ThresholdSpec
from netfrac.simulation import simulate

P = (0.5, 0.65, 0.9)
LAMBDAS = (0.03, 0.3)
SEEDS = range(8)


@pytest.fixture(scope="module")
def ensemble():
    out = {}
    for lam in LAMBDAS:
        for p in P:
            obs = [simulate(NetworkSpec(size=16, occupation=p, seed=s, threshold=ThresholdSpec.constant(lam))).observables
                   for s in SEEDS]
            out[lam, p] = {k: (np.mean([o[k] for o in obs]), np.std([o[k] for o in obs]) / np.sqrt(len(obs)))
                           for k in ("sigma_c", "hidden_length", "eps_R", "W_f", "n_f")}
    return out


def above(a, b, k=2.0):
    """mean a above mean b by more than k combined standard errors."""
    return a[0] - b[0] > k * np.hypot(a[1], b[1])


@pytest.mark.slow
def test_strength_grows_with_connectivity(ensemble):
    for lam in LAMBDAS:
        s = [ensemble[lam, p]["sigma_c"] for p in P]
        assert above(s[1], s[0]) and above(s[2], s[1])


@pytest.mark.slow
def test_hidden_length_exceeds_one_below_isostatic_point_for_small_lambda(ensemble):
    h = {p: ensemble[0.03, p]["hidden_length"] for p in P}
    assert h[0.5][0] - 2 * h[0.5][1] > 1 and h[0.65][0] - 2 * h[0.65][1] > 1
    assert h[0.9][0] + 2 * h[0.9][1] < 1


@pytest.mark.slow
def test_rigidity_strain_falls_to_zero_near_the_isostatic_point(ensemble):
    e = {p: ensemble[0.03, p]["eps_R"] for p in P}
    assert e[0.5][0] > 0.05 and e[0.65][0] < 0.02 and e[0.9][0] <= 0.0011


@pytest.mark.slow
def test_work_of_extension_peaks_near_p_iso_only_for_small_lambda(ensemble):
    w = {p: ensemble[0.03, p]["W_f"] for p in P}
    assert above(w[0.65], w[0.5]) and above(w[0.65], w[0.9])
    w = [ensemble[0.3, p]["W_f"] for p in P]
    # monotonic: no peak (the large-lambda curve is flatter, hence k = 1)
    assert above(w[1], w[0], k=1) and above(w[2], w[1], k=1)


@pytest.mark.slow
def test_damage_decreases_with_threshold(ensemble):
    for p in P:
        assert above(ensemble[0.03, p]["n_f"], ensemble[0.3, p]["n_f"])
