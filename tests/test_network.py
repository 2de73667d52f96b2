import numpy as np
import pytest

from netfrac.errors import ParameterError
from netfrac.network import NetworkSpec, ThresholdSpec, build_network


def test_bernoulli_dilution_fraction():
    net = build_network(NetworkSpec(size=64, occupation=0.65, seed=3))
    m = net.n_lattice_bonds
    # binomial: 5 standard deviations
    assert abs(net.N_in - 0.65 * m) < 5 * np.sqrt(m * 0.65 * 0.35)


def test_exact_dilution_count():
    for p in (0.3, 0.65, 0.999):
        net = build_network(NetworkSpec(size=16, occupation=p, dilution="exact", seed=1))
        assert net.N_in == round(p * net.n_lattice_bonds)


def test_full_occupation_keeps_everything():
    net = build_network(NetworkSpec(size=8, occupation=1.0))
    assert net.N_in == net.n_lattice_bonds == 3 * 64


def test_same_seed_same_network_other_seed_differs():
    a = build_network(NetworkSpec(size=16, occupation=0.6, seed=5))
    b = build_network(NetworkSpec(size=16, occupation=0.6, seed=5))
    c = build_network(NetworkSpec(size=16, occupation=0.6, seed=6))
    assert np.array_equal(a.bonds, b.bonds) and np.array_equal(a.threshold, b.threshold)
    assert a.N_in != c.N_in or not np.array_equal(a.bonds, c.bonds)


def test_thresholds_uniform_and_independent_of_dilution_stream():
    spec_u = NetworkSpec(size=32, occupation=0.7, seed=2, threshold=ThresholdSpec.uniform(0.05, 0.15))
    spec_c = NetworkSpec(size=32, occupation=0.7, seed=2, threshold=ThresholdSpec.constant(0.1))
    u, c = build_network(spec_u), build_network(spec_c)
    # the threshold distribution does not change which bonds are present
    assert np.array_equal(u.bonds, c.bonds)
    assert u.threshold.min() >= 0.05 and u.threshold.max() <= 0.15
    # a uniform sample of ~2000: mean within 5 standard errors
    se = 0.1 / np.sqrt(12 * u.N_in)
    assert abs(u.threshold.mean() - 0.1) < 5 * se
    assert np.all(c.threshold == 0.1)


@pytest.mark.parametrize(
    "kw, name",
    [
        (dict(occupation=0.0), "occupation"),
        (dict(occupation=1.2), "occupation"),
        (dict(occupation=float("nan")), "occupation"),
        (dict(seed=-1), "seed"),
        (dict(dilution="random"), "dilution"),
    ],
)
def test_bad_network_parameters(kw, name):
    with pytest.raises(ParameterError, match=name):
        NetworkSpec(**kw)


@pytest.mark.parametrize(
    "make, name",
    [
        (lambda: ThresholdSpec.constant(0.0), "threshold"),
        (lambda: ThresholdSpec.constant(-0.1), "threshold"),
        (lambda: ThresholdSpec.uniform(0.2, 0.1), "threshold-range"),
        (lambda: ThresholdSpec.uniform(0.0, 0.1), "threshold-range"),
    ],
)
def test_bad_thresholds(make, name):
    with pytest.raises(ParameterError, match=name):
        make()


def test_spec_round_trips_through_dict():
    spec = NetworkSpec(size=16, occupation=0.5, seed=9, threshold=ThresholdSpec.uniform(0.01, 0.02))
    assert NetworkSpec.from_dict(spec.to_dict()) == spec
