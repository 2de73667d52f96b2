"""The network at a recorded state of a run: initial, peak or final.

A run file keeps the network at rest, the final relaxed state and the peak
state (the relaxed state of largest stress, copied by the protocol when the
maximum improved: :meth:`netfrac.protocol.ProtocolState.note_relaxed`), so
all three are exactly the run's own.  Run files written before the peak was
kept (format version 1) have no peak state; for them the peak is rebuilt
from what the records say about it: the rest positions mapped affinely to the
box at eps_p, the first N_p broken bonds removed, relaxed once with FIRE at
the run's force tolerance.  That reconstruction is one minimization, not a
replay of the protocol, and may differ from the run's peak by a fraction of a
percent in stress; its ``exact`` attribute is False.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..network import bond_vectors_at_rest
from ..results import RunResult

STATES = ("initial", "peak", "final")


@dataclass(frozen=True)
class NetworkState:
    """One state of a run's network.

    name : "initial", "peak" or "final".
    strain : the imposed strain eps (gamma under shear).
    positions, box : node positions (N, d) and box matrix (d, d).
    intact : bool mask over the network's bonds.
    n_broken : bonds broken up to this state.
    stress : sigma of the state (the run's stress component).
    relaxed : False for a peak reconstruction that was not relaxed to the
        force tolerance (``relax=False``, or FIRE hit its iteration cap).
    exact : True when this is the run's own state (always, but for a peak
        rebuilt from an old run file).
    """

    name: str
    strain: float
    positions: np.ndarray
    box: np.ndarray
    intact: np.ndarray
    n_broken: int
    stress: float
    relaxed: bool = True
    exact: bool = True


def _loading(result: RunResult):
    from ..protocol import ProtocolOptions
    from ..protocol.loading import make_loading

    options = ProtocolOptions.from_dict(result.parameters["protocol"])
    return options, make_loading(options.loading, result.network)


def _sigma(result, positions, box, intact) -> float:
    _, loading = _loading(result)
    a, b = loading.stress_component
    return float(loading.stress_tensor(np.ascontiguousarray(positions), np.ascontiguousarray(box),
                                       np.ascontiguousarray(intact, dtype=bool))[a, b])


def network_state(result: RunResult, state: str = "final", *, relax: bool = True) -> NetworkState:
    """The network of ``result`` at ``state`` ("initial", "peak", "final").

    "initial": the network at rest, every bond intact.  "final": the last
    relaxed state of the run (after failure, for a run that failed).
    "peak": the run's own peak state; for old run files without one,
    rebuilt at (eps_p, N_p) as the module docstring says, relaxed unless
    ``relax`` is False.
    """
    net = result.network
    if state == "initial":
        return NetworkState("initial", 0.0, net.positions.copy(), net.box.copy(), np.ones(net.N_in, bool), 0, 0.0)
    if state == "final":
        intact = result.final_intact.astype(bool)
        pos, box = result.final_positions.copy(), result.final_box.copy()
        return NetworkState("final", float(result.final_strain), pos, box, intact, int((~intact).sum()),
                            _sigma(result, pos, box, intact))
    if state != "peak":
        raise ValueError(f"state must be one of {', '.join(STATES)} (got {state!r})")
    if result.peak is not None:
        pk = result.peak
        intact = pk["intact"].astype(bool)
        return NetworkState("peak", float(pk["strain"]), pk["positions"].copy(), pk["box"].copy(), intact,
                            int((~intact).sum()), float(pk["stress"]))
    eps_p = float(result.observables["eps_p"])
    n_p = int(result.observables["N_p"])
    options, loading = _loading(result)
    box = np.ascontiguousarray(loading.box(eps_p), dtype=np.float64)
    positions = np.ascontiguousarray(net.positions @ (box @ np.linalg.inv(net.box)).T)
    intact = np.ones(net.N_in, bool)
    intact[np.asarray(result.breaks["bond"][:n_p], dtype=np.int64)] = False
    if relax:
        from ..minimize import relax as fire_relax
        from ..minimize.fire import Workspace

        res = fire_relax(positions, box, net, intact, options.fire, Workspace(net, frozen_dofs=loading.frozen_dofs))
        relaxed = bool(res.converged)
    else:
        relaxed = False
    return NetworkState("peak", eps_p, positions, box, intact, n_p, _sigma(result, positions, box, intact), relaxed,
                        exact=False)


def bond_vectors(network, positions, box) -> np.ndarray:
    """r_ij = x_j + H s_ij - x_i of every bond (broken ones included) at the
    given positions and box."""
    return bond_vectors_at_rest(np.asarray(box), np.asarray(positions), network.bonds, network.shifts)


def bond_stretch(network, positions, box) -> np.ndarray:
    """Bond strain s = (l - l0) / l0 of every bond, as geometry (a broken
    bond's value is the distance of its nodes and carries no force)."""
    length = np.linalg.norm(bond_vectors(network, positions, box), axis=1)
    return (length - network.rest_length) / network.rest_length


def break_order(result: RunResult) -> np.ndarray:
    """For each bond, the position (0, 1, ...) of its break in the run, -1 if
    it never broke."""
    order = np.full(result.network.N_in, -1, dtype=np.int64)
    bonds = np.asarray(result.breaks["bond"], dtype=np.int64)
    order[bonds] = np.arange(bonds.size)
    return order
