"""Active-region relaxation after a break (netfrac.minimize.active)."""

import numpy as np
import pytest
import scipy.sparse as sp
from scipy.sparse.csgraph import shortest_path

from netfrac.errors import ParameterError
from netfrac.mechanics import energy_forces, max_ratio
from netfrac.minimize import FireOptions, relax
from netfrac.minimize.active import ActiveRegion, ActiveRegionOptions
from netfrac.minimize.fire import Workspace, polish
from netfrac.network import NetworkSpec, ThresholdSpec
from netfrac.protocol import ProtocolOptions
from netfrac.simulation import simulate


def hops_from(net, intact, sources):
    """Hop distance along intact bonds from a set of nodes (SciPy, independent of the kernel)."""
    b = net.bonds[intact]
    a = sp.coo_matrix((np.ones(len(b)), (b[:, 0], b[:, 1])), shape=(net.n_nodes, net.n_nodes))
    return shortest_path(a, unweighted=True, directed=False, indices=sources).min(axis=0)


def strained_after_break(net, eps=0.02):
    pos = net.positions.copy()
    box = net.box.copy()
    pos[:, 1] *= 1 + eps
    box[1, 1] *= 1 + eps
    intact = np.ones(net.N_in, bool)
    relax(pos, box, net, intact, FireOptions(), Workspace(net))
    bond, _, _ = max_ratio(pos, box, net, intact)
    intact[bond] = False
    return pos, box, intact, bond


def test_region_of_an_undiluted_triangular_lattice_is_a_hexagon(make_network):
    # nodes within R hops of one node of the triangular lattice: 3R^2 + 3R + 1
    net = make_network(size=24)
    intact = np.ones(net.N_in, bool)
    for radius in (1, 3, 7):
        ar = ActiveRegion(net, ActiveRegionOptions(radius=radius), Workspace(net))
        n = ar._grow(np.array([5]), 0, intact)
        assert n == 3 * radius * radius + 3 * radius + 1
        assert ar.in_region.sum() == n and (ar.hop == -1).all()


def test_region_and_its_bonds_match_graph_distances(make_network):
    net = make_network(size=16, occupation=0.7, seed=4)
    intact = np.ones(net.N_in, bool)
    intact[np.random.default_rng(1).choice(net.N_in, 40, replace=False)] = False
    ar = ActiveRegion(net, ActiveRegionOptions(radius=4), Workspace(net))
    seeds = np.array([10, 100])
    n = ar._grow(seeds, 0, intact)
    dist = hops_from(net, intact, seeds)
    expected = np.flatnonzero(dist <= 4)
    assert sorted(ar.members[:n]) == list(expected)
    from netfrac.minimize import _active

    n_nodes, n_bonds = _active.region_problem(ar.members, n, ar.adj_start, ar.adj_node, ar.adj_bond, intact,
                                              ar.in_region, ar.local, ar.nodes, ar.bond_ids)
    inside = np.zeros(net.n_nodes, bool)
    inside[expected] = True
    touching = intact & (inside[net.bonds[:, 0]] | inside[net.bonds[:, 1]])
    assert sorted(ar.bond_ids[:n_bonds]) == list(np.flatnonzero(touching))  # each bond once
    halo = set(net.bonds[touching].ravel()) - set(expected)
    assert set(ar.nodes[n:n_nodes]) == halo


def test_adjacency_lists_every_bond_from_both_ends(make_network):
    net = make_network(size=8, occupation=0.8, seed=2)
    start, neighbour, bond = net.adjacency
    for u in (0, 7, 33):
        got = sorted(zip(neighbour[start[u]:start[u + 1]], bond[start[u]:start[u + 1]]))
        want = sorted([(j, b) for b, (i, j) in enumerate(net.bonds) if i == u]
                      + [(i, b) for b, (i, j) in enumerate(net.bonds) if j == u])
        assert got == want


@pytest.fixture(scope="module")
def broken_state():
    from netfrac.network import build_network

    net = build_network(NetworkSpec(size=48, occupation=0.8, seed=1, threshold=ThresholdSpec.constant(0.03)))
    return net, *strained_after_break(net, 0.005)


@pytest.mark.parametrize("radius", [6, 2])
def test_accepted_state_meets_the_documented_criterion(broken_state, radius):
    net, pos0, box, intact, bond = broken_state
    fire = FireOptions()
    opts = ActiveRegionOptions(radius=radius, far_force=10.0, max_fraction=0.9)
    ar = ActiveRegion(net, opts, Workspace(net))
    pos = pos0.copy()
    res = ar.relax(pos, box, intact, bond, fire)
    assert res.converged and ar.stats.global_fallbacks == 0
    _, f = energy_forces(pos, box, net, intact)
    fn = np.linalg.norm(f, axis=1)
    assert np.sqrt((fn ** 2).mean()) <= fire.f_rms
    assert fn.max() <= opts.far_force * fire.f_rms
    assert res.rms_force == pytest.approx(np.sqrt((fn ** 2).mean()))
    # only region nodes moved, and they are within the grown region's hops
    moved = np.flatnonzero((pos != pos0).any(axis=1))
    dist = hops_from(net, intact, net.bonds[bond])
    assert moved.size > 0 and moved.size <= ar.stats.region_nodes
    # each growth round adds radius hops around nodes that fail the check;
    # those are at most one hop outside the region (outside nodes do not
    # move, so only a region neighbour changes an outside node's force)
    assert dist[moved].max() <= opts.radius + ar.stats.grown * (opts.radius + 1)
    # regions only grow, so every moved node is in the last region relaxed,
    # whose nodes met FIRE's criterion with their exact (whole-network) forces
    assert fn[moved].max() <= fire.f_rms * (1 + 1e-9)
    if radius == 2:  # the small region must have grown for this case to test growth
        assert ar.stats.grown > 0


def test_region_error_against_the_exact_state_is_that_of_global_fire(broken_state):
    # the bond-strain error of the accepted state against a state polished
    # to max |F| = 1e-10 is of the order of global FIRE's own at F_RMS = 1e-5
    from netfrac.mechanics import bond_strains

    net, pos0, box, intact, bond = broken_state
    fire = FireOptions()
    exact = pos0.copy()
    polish(exact, box, net, intact)
    s_exact = bond_strains(exact, box, net, intact)[intact]
    pos_g = pos0.copy()
    relax(pos_g, box, net, intact, fire, Workspace(net))
    ar = ActiveRegion(net, ActiveRegionOptions(radius=6, max_fraction=0.9), Workspace(net))
    pos_a = pos0.copy()
    ar.relax(pos_a, box, intact, bond, fire)
    err_g = np.abs(bond_strains(pos_g, box, net, intact)[intact] - s_exact).max()
    err_a = np.abs(bond_strains(pos_a, box, net, intact)[intact] - s_exact).max()
    unrelaxed = np.abs(bond_strains(pos0, box, net, intact)[intact] - s_exact).max()
    assert ar.stats.global_fallbacks == 0
    assert err_a < 0.2 * unrelaxed
    assert err_a < 10 * err_g


def test_strict_bound_grows_the_region_then_falls_back_to_global(broken_state):
    net, pos0, box, intact, bond = broken_state
    fire = FireOptions()
    ar = ActiveRegion(net, ActiveRegionOptions(radius=3, far_force=1.0, max_fraction=0.3), Workspace(net))
    pos = pos0.copy()
    res = ar.relax(pos, box, intact, bond, fire)
    assert ar.stats.grown >= 1 and ar.stats.global_fallbacks == 1
    assert res.converged and res.max_force <= fire.f_rms


def test_a_region_over_the_fraction_is_exactly_a_global_relaxation(broken_state):
    net, pos0, box, intact, bond = broken_state
    fire = FireOptions()
    ar = ActiveRegion(net, ActiveRegionOptions(radius=40, max_fraction=0.01), Workspace(net))
    pos_a = pos0.copy()
    res_a = ar.relax(pos_a, box, intact, bond, fire)
    pos_g = pos0.copy()
    res_g = relax(pos_g, box, net, intact, fire, Workspace(net))
    assert np.array_equal(pos_a, pos_g) and res_a.iterations == res_g.iterations
    assert ar.stats.global_fallbacks == 1


@pytest.mark.parametrize("kw,parameter", [({"active_radius": -1}, "active-radius"),
                                          ({"active_radius": 2.5}, "active-radius"),
                                          ({"active_radius": 4, "active_far_force": 0.5}, "active-far-force"),
                                          ({"active_radius": 4, "active_max_fraction": 0.0}, "active-max-fraction"),
                                          ({"active_far_force": float("nan")}, "active-far-force")])
def test_bad_active_options_name_the_parameter(kw, parameter):
    with pytest.raises(ParameterError) as e:
        ProtocolOptions(**kw)
    assert e.value.parameter == parameter


def test_run_with_active_region_resumes_identically(tmp_path):
    from netfrac.io import checkpoint_path
    from netfrac.protocol import BreakRecord
    from netfrac.simulation import Checkpointing, resume

    spec = NetworkSpec(size=24, occupation=0.7, seed=5, threshold=ThresholdSpec.uniform(0.02, 0.05))
    options = ProtocolOptions(active_radius=3)
    twin = simulate(spec, options)
    assert twin.status == "completed"
    n = len(twin.breaks["bond"])
    ckpt = checkpoint_path(tmp_path / "run.h5")

    class Killed(Exception):
        pass

    def killer(record, state):
        if isinstance(record, BreakRecord) and record.n_broken == n // 2:
            raise Killed

    with pytest.raises(Killed):
        simulate(spec, options, observers=[killer], checkpoint=Checkpointing(path=ckpt, every_breaks=1, every_seconds=None))
    resumed = resume(ckpt)
    for k in twin.breaks:
        assert np.array_equal(resumed.breaks[k], twin.breaks[k]), k
    assert np.array_equal(resumed.final_positions, twin.final_positions)


def test_a_region_that_cannot_grow_falls_back_instead_of_looping():
    """Catches: growing the region around failing nodes that are all inside
    it already (possible with the RMS-only criterion, whose converged region
    may keep a node above the far-force bound) and relaxing the same region
    again for ever; such a round must fall back to a global relaxation."""
    import signal

    from netfrac.mechanics import reference
    from netfrac.minimize import FireOptions, relax
    from netfrac.minimize import active as A
    from netfrac.minimize.fire import Workspace
    from netfrac.network import NetworkSpec, build_network

    net = build_network(NetworkSpec(size=24, occupation=0.85, seed=3, boundary="affine-walls"))
    bottom, top = net.walls
    frozen = np.concatenate([bottom, top]) * 2 + 1
    pos, box = net.positions.copy(), net.box.copy()
    pos[:, 1] *= 1.03
    box[1, 1] *= 1.03
    intact = np.ones(net.N_in, bool)
    relax(pos, box, net, intact, FireOptions(f_rms=1e-9), Workspace(net, frozen))
    touch = np.flatnonzero(np.isin(net.bonds, bottom).any(axis=1))
    b = int(touch[np.argmax(reference.bond_strains(pos, box, net, intact)[touch])])
    intact[b] = False
    ar = A.ActiveRegion(net, A.ActiveRegionOptions(radius=3, max_fraction=1.0), Workspace(net, frozen))

    def hang(signum, frame):
        raise TimeoutError("the active region kept relaxing the same region")

    old = signal.signal(signal.SIGALRM, hang)
    signal.alarm(60)
    try:
        res = ar.relax(pos, box, intact, b, FireOptions(max_force_criterion=False))
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, old)
    assert res.converged and ar.stats.global_fallbacks == 1
