"""Avalanches: the breaks at one strain step, from hand-made and real records."""

import numpy as np
import pytest

from netfrac.analysis.avalanches import avalanches, run_avalanches, size_distribution
from netfrac.network import NetworkSpec, ThresholdSpec
from netfrac.protocol import ProtocolOptions
from netfrac.simulation import simulate


def test_avalanche_sizes_from_a_hand_made_record():
    # three breaks at 0.010, one at 0.020, two at 0.035, one at 0.041
    strain = [0.010, 0.010, 0.010, 0.020, 0.035, 0.035, 0.041]
    sizes, at = avalanches(strain)
    assert sizes.tolist() == [3, 1, 2, 1]
    assert at.tolist() == [0.010, 0.020, 0.035, 0.041]
    empty, at0 = avalanches([])
    assert empty.size == 0 and at0.size == 0


def test_size_distribution_on_log_bins_is_normalized_over_integers():
    sizes = [1, 1, 1, 2, 3, 5, 8, 13, 40, 100, 1000]
    d = size_distribution(sizes, bins_per_decade=5)
    assert d.counts.sum() == len(sizes) and d.n == len(sizes) and d.largest == 1000
    width = np.diff(d.edges)
    # P(s) summed over the integers of every bin is one
    assert np.sum(d.density * width) == pytest.approx(1.0)
    # the first bins hold one integer each: P(1) = 3 / 11, P(2) = 1 / 11
    assert d.edges[:3].tolist() == [1, 2, 3] and d.density[0] == pytest.approx(3 / 11)
    assert d.density[1] == pytest.approx(1 / 11)
    # logarithmic bins: the widths grow with s
    assert np.all(np.diff(width[2:]) >= 0) and width[-1] > 100
    assert np.all((d.centers >= d.edges[:-1]) & (d.centers < d.edges[1:]))
    with pytest.raises(ValueError):
        size_distribution([0, 1])


@pytest.fixture(scope="module")
def run():
    spec = NetworkSpec(size=12, occupation=0.8, seed=3, threshold=ThresholdSpec.constant(0.05))
    return simulate(spec, ProtocolOptions())


def test_avalanches_of_a_run_match_its_step_records(run):
    sizes = run_avalanches(run)
    assert sizes.sum() == run.breaks["strain"].size == run.observables["N_f"]
    # each avalanche is one step record whose cumulative break count jumped
    jumps = np.diff(run.steps["n_broken"])
    assert sorted(jumps[jumps > 0].tolist()) == sorted(sizes.tolist())
    precursors = run_avalanches(run, include_failure=False)
    assert precursors.tolist() == sizes[:-1].tolist()
