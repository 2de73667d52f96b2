"""Every lattice x boundary x loading runs to failure and writes a valid run file."""

import numpy as np
import pytest

from netfrac.io import read_run, write_run
from netfrac.lattice import LATTICES, get_unit_cell
from netfrac.network import BOUNDARIES, NetworkSpec
from netfrac.protocol import ProtocolOptions
from netfrac.simulation import simulate

SMALL = {"kagome": 8, "fcc": 2, "diamond3d": 2, "cubic": 3}


def small_size(name):
    return SMALL.get(name, 8)


CASES = [(lat, b, "uniaxial") for lat in sorted(LATTICES) for b in BOUNDARIES] + [
    (lat, "periodic", "shear") for lat in sorted(LATTICES)
]


@pytest.mark.parametrize("lattice, boundary, loading", CASES)
def test_run_to_failure(tmp_path, lattice, boundary, loading):
    uc = get_unit_cell(lattice)
    spec = NetworkSpec(lattice=lattice, size=small_size(lattice), occupation=0.9, seed=1, boundary=boundary)
    res = simulate(spec, ProtocolOptions(loading=loading, max_strain=5.0))
    obs = res.observables
    assert res.network.dim == uc.dim
    assert obs["sigma_c"] > 0 and len(res.breaks["bond"]) >= 1
    if res.status == "stopped":
        # a lattice sheared into a mechanism (e.g. D2, whose remaining bond
        # family still wraps y but rotates freely) may carry no load long
        # before it is cut in two: then it must really carry none
        assert "maximum strain" in res.reason and abs(res.steps["stress"][-1]) < 1e-4
    else:
        assert res.status == "completed", res.reason
        assert obs["N_f"] >= 1 and obs["eps_f"] >= obs["eps_p"] and 0 < obs["n_f"] <= 1
    back = read_run(write_run(tmp_path / "r.h5", res))
    assert back.network.lattice == lattice and back.network.boundary == boundary
    assert back.parameters["protocol"]["loading"] == loading
    for k in res.steps:
        assert np.array_equal(back.steps[k], res.steps[k])
    # every break record is a bond over its threshold, broken once
    assert np.all(back.breaks["ratio"] > 1.0)
    assert len(set(back.breaks["bond"].tolist())) == len(back.breaks["bond"])
    assert np.count_nonzero(~back.final_intact) == len(back.breaks["bond"])
