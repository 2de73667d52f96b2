"""Run files and LAMMPS data files."""

import h5py
import numpy as np
import pytest

from netfrac.errors import ParameterError, RunFileError
from netfrac.io import read_lammps_data, read_run, write_lammps_data, write_run
from netfrac.network import NetworkSpec, ThresholdSpec, build_network
from netfrac.network.spec import draw_thresholds
from netfrac.protocol import ProtocolOptions
from netfrac.simulation import simulate

SPEC = NetworkSpec(size=8, occupation=0.75, seed=4, threshold=ThresholdSpec.uniform(0.02, 0.06))


@pytest.fixture(scope="module")
def result():
    return simulate(SPEC, ProtocolOptions())


def assert_same_records(a, b):
    assert a.steps.keys() == b.steps.keys() and a.breaks.keys() == b.breaks.keys()
    for k in a.steps:
        assert np.array_equal(a.steps[k], b.steps[k]), k
    for k in a.breaks:
        assert np.array_equal(a.breaks[k], b.breaks[k]), k


def test_run_file_round_trips(tmp_path, result):
    path = write_run(tmp_path / "r.h5", result)
    back = read_run(path)
    assert_same_records(result, back)
    for name in ("box", "positions", "bonds", "shifts", "rest_length", "threshold"):
        a, b = getattr(result.network, name), getattr(back.network, name)
        assert a.dtype == b.dtype and np.array_equal(a, b), name
    assert np.array_equal(back.final_positions, result.final_positions)
    assert np.array_equal(back.final_intact, result.final_intact)
    assert back.status == result.status and back.reason == result.reason
    assert back.parameters == result.parameters and back.seed == SPEC.seed
    for k, v in result.observables.items():
        assert back.observables[k] == pytest.approx(v, nan_ok=True), k
    assert NetworkSpec.from_dict(back.parameters["network"]) == SPEC
    assert ProtocolOptions.from_dict(back.parameters["protocol"]) == ProtocolOptions()


def test_unfinished_and_corrupt_files_are_refused(tmp_path, result):
    path = write_run(tmp_path / "r.h5", result)
    with h5py.File(path, "a") as f:
        f.attrs["complete"] = False
    with pytest.raises(RunFileError, match="unfinished"):
        read_run(path)
    junk = tmp_path / "junk.h5"
    junk.write_bytes(b"\x89HDF\r\n\x1a\n" + bytes(range(256)) * 8)
    with pytest.raises(RunFileError, match="HDF5"):
        read_run(junk)
    other = tmp_path / "other.h5"
    with h5py.File(other, "w") as f:
        f.attrs["format"] = "something-else"
    with pytest.raises(RunFileError, match="not a netfrac run file"):
        read_run(other)
    with pytest.raises(RunFileError, match="no such"):
        read_run(tmp_path / "missing.h5")


def test_a_crash_while_writing_leaves_no_file(tmp_path, result, monkeypatch):
    def boom(*a, **k):
        raise RuntimeError("disk full")

    monkeypatch.setattr(h5py.Group, "create_group", boom)
    with pytest.raises(RuntimeError):
        write_run(tmp_path / "r.h5", result)
    assert list(tmp_path.iterdir()) == []


def test_lammps_data_round_trip_is_exact(tmp_path):
    net = build_network(SPEC)
    path = write_lammps_data(tmp_path / "n.data", box=net.box, positions=net.positions, bonds=net.bonds)
    back = read_lammps_data(path, threshold=net.threshold)
    for name in ("box", "positions", "bonds", "shifts", "rest_length", "threshold"):
        assert np.array_equal(getattr(back, name), getattr(net, name)), name


def test_lammps_file_from_another_program(tmp_path):
    """A hand-written LAMMPS file (atomic style, shifted origin, comments):
    a ring of three unit springs wrapping x."""
    text = """LAMMPS data file, ring of 3 nodes

3 atoms
3 bonds
1 atom types
1 bond types

-1.5 1.5 xlo xhi
-1.0 1.0 ylo yhi
-0.5 0.5 zlo zhi

Atoms # atomic

1 1 -1.0 0.0 0.0
2 1 0.0 0.0 0.0   # a comment
3 1 1.0 0.0 0.0

Bonds

1 1 1 2
2 1 2 3
3 1 3 1
"""
    path = tmp_path / "ring.data"
    path.write_text(text)
    net = read_lammps_data(path)
    assert net.dim == 2 and net.N_in == 3 and net.n_nodes == 3
    np.testing.assert_allclose(net.rest_length, 1.0)
    np.testing.assert_allclose(np.diag(net.box), [3.0, 2.0])
    # canonical order: (1,2), (1,3) through the boundary, (2,3)
    assert net.bonds.tolist() == [[0, 1], [0, 2], [1, 2]]
    assert net.shifts[:, 0].tolist() == [0, -1, 0]
    assert net.metadata["file_bond_index"].tolist() == [0, 2, 1]
    from netfrac.protocol import spans

    assert spans(net, np.ones(3, bool), axis=0) and not spans(net, np.ones(3, bool), axis=1)


@pytest.mark.parametrize(
    "text, match",
    [
        ("title\n\n2 atoms\n", "bonds"),
        ("t\n\n2 atoms\n1 bonds\n0 2 xlo xhi\n0 3 ylo yhi\n\nAtoms\n\n1 1 1 0 0 0\n2 1 1 1 0 0\n\nBonds\n\n1 1 1 2\n", "ambiguous"),
        ("title\n\n1 atoms\n0 bonds\n0 1 xlo xhi\n0 1 ylo yhi\n\nAtoms\n\n1 1 1 x 0 0\n\nBonds\n\n", "non-numeric"),
        ("title\n\n1 atoms\n1 bonds\n0 1 xlo xhi\n0 1 ylo yhi\n\nAtoms\n\n1 1 1 0 0 0\n\nBonds\n\n1 1 1 7\n", "missing atom"),
    ],
)
def test_malformed_lammps_files_name_the_network_parameter(tmp_path, text, match):
    path = tmp_path / "bad.data"
    path.write_text(text)
    with pytest.raises(ParameterError, match=match) as exc:
        read_lammps_data(path)
    assert exc.value.parameter == "network"


def test_exported_network_runs_to_the_same_records(tmp_path, result):
    net = result.network
    path = write_lammps_data(tmp_path / "n.data", box=net.box, positions=net.positions, bonds=net.bonds)
    imported = read_lammps_data(path, threshold=draw_thresholds(SPEC.threshold, net.N_in, SPEC.seed))
    again = simulate(SPEC, ProtocolOptions(), network=imported)
    assert_same_records(result, again)
