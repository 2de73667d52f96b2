"""The protocol's avalanche rule against an independent reference.

The reference below is the fixed-step protocol (SPEC §5 with refinement off)
written out with NumPy and SciPy only: no netfrac kernel, minimizer or
connectivity code.  Energy H = sum (l - l0)^2 / (2 l0) over the intact bonds,
bond vectors r_ij = x_j + H s_ij - x_i; each relaxation is a trust-region
Newton minimization (``scipy.optimize.minimize(method="trust-ncg")``, analytic
gradient and Hessian) to max |F| below 1e-11.  Strain moves in fixed steps:
the box's y column is scaled to (1 + eps) and the nodes follow affinely
(the "affine" predictor); then bonds break one at a time, the largest
r = ((l - l0) / l0) / lambda first (ties to the lowest index), re-relaxing
and recomputing every ratio after each break, until none is over 1.  The run
ends at the break after which no cluster of intact bonds wraps y.

Unlike the hand-built chain fixtures of ``test_protocol.py``, the networks
here are coupled: a break moves load onto other bonds (and off others), so an
avalanche can grow into bonds that were below threshold when it started.
Each comparison also checks that it is well posed: no ratio the rule looked
at came within ``MARGIN`` of 1 or of the runner-up, so tolerance-level
differences between the two minimizers cannot decide a break.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pytest
from scipy.optimize import minimize
from scipy.sparse import coo_matrix, identity
from scipy.sparse.linalg import spsolve

from netfrac.minimize import FireOptions
from netfrac.network import Network, NetworkSpec, ThresholdSpec, build_network, canonical_bond_order
from netfrac.protocol import BreakRecord, EndRecord, ProtocolOptions, quasistatic

#: the reference's force tolerance (max |F| on any coordinate)
F_TOL = 1e-11
#: smallest distance of a decisive ratio from 1 (or from the runner-up) for a
#: comparison to count as well posed
MARGIN = 1e-6
Y = 1  # the loading axis


# ----------------------------------------------------------------------------
# reference protocol (NumPy / SciPy only)


class Springs:
    """Energy, gradient and Hessian of the intact springs at fixed box."""

    def __init__(self, net: Network):
        self.i = net.bonds[:, 0].astype(np.int64)
        self.j = net.bonds[:, 1].astype(np.int64)
        self.s = net.shifts.astype(np.float64)
        self.l0 = net.rest_length.copy()
        self.lam = net.threshold.copy()
        self.n, self.d = net.positions.shape

    def vectors(self, x, box):
        return x[self.j] + self.s @ box.T - x[self.i]

    def ratios(self, x, box, intact):
        l = np.linalg.norm(self.vectors(x, box), axis=1)
        r = (l - self.l0) / self.l0 / self.lam
        return np.where(intact, r, -np.inf)

    def energy(self, flat, box, intact):
        x = flat.reshape(self.n, self.d)
        l = np.linalg.norm(self.vectors(x, box)[intact], axis=1)
        l0 = self.l0[intact]
        return 0.5 * np.sum((l - l0) ** 2 / l0)

    def gradient(self, flat, box, intact):
        x = flat.reshape(self.n, self.d)
        r = self.vectors(x, box)[intact]
        l = np.linalg.norm(r, axis=1)
        l0 = self.l0[intact]
        g = ((l - l0) / (l0 * l))[:, None] * r  # dH/dr_ij
        grad = np.zeros((self.n, self.d))
        np.add.at(grad, self.j[intact], g)
        np.subtract.at(grad, self.i[intact], g)
        return grad.ravel()

    def hessian(self, flat, box, intact):
        """Sparse: a bond (i, j) adds its d x d stiffness K to the (i, i) and
        (j, j) blocks and -K to (i, j) and (j, i)."""
        x = flat.reshape(self.n, self.d)
        r = self.vectors(x, box)[intact]
        l = np.linalg.norm(r, axis=1)
        l0 = self.l0[intact]
        u = r / l[:, None]
        uu = u[:, :, None] * u[:, None, :]
        eye = np.eye(self.d)[None]
        k = (uu + ((l - l0) / l)[:, None, None] * (eye - uu)) / l0[:, None, None]
        d = self.d
        comp = np.arange(d)
        rows, cols, vals = [], [], []
        i, j = self.i[intact], self.j[intact]
        for a, b, sign in ((i, i, 1), (j, j, 1), (i, j, -1), (j, i, -1)):
            rows.append(np.broadcast_to((a * d)[:, None, None] + comp[None, :, None], k.shape))
            cols.append(np.broadcast_to((b * d)[:, None, None] + comp[None, None, :], k.shape))
            vals.append(sign * k)
        size = self.n * d
        ijv = [np.concatenate(v).ravel() for v in (vals, rows, cols)]
        return coo_matrix((ijv[0], (ijv[1], ijv[2])), shape=(size, size)).tocsc()  # duplicates add up

    def dense_hessian(self, flat, box, intact):
        return self.hessian(flat, box, intact).toarray()

    def relax(self, x, box, intact):
        """SciPy's trust-region Newton-CG down to |F| ~ 1e-6, then plain
        Newton steps to below ``F_TOL``: the trust region's acceptance test
        compares energies, and these stop resolving the force's last decades
        (the changes fall below rounding), while Newton's step uses the force
        alone.  Each step solves (K + mu I) dx = -g with mu = max |g|, a
        Levenberg shift that keeps the floppy directions (rattlers,
        danglers: K singular there, g zero up to rounding) put and leaves
        the convergence quadratic (linear, halving |g| per step, along the
        quartic directions of an unstressed cluster: hence many steps)."""
        args = (box, intact)
        res = minimize(self.energy, x.ravel(), args=args, jac=self.gradient, hess=self.dense_hessian,
                       method="trust-ncg", options={"gtol": 1e-6, "maxiter": 1000})
        assert res.success, res.message
        flat = res.x
        eye = identity(flat.size, format="csc")
        for _ in range(60):
            grad = self.gradient(flat, *args)
            mu = np.abs(grad).max()
            if mu < 0.1 * F_TOL:
                break
            flat = flat - spsolve(self.hessian(flat, *args) + mu * eye, grad)
        fmax = np.abs(self.gradient(flat, *args)).max()
        assert fmax < F_TOL, f"reference relaxation stalled at max |F| = {fmax:.3g}"
        return flat.reshape(self.n, self.d)


def wraps_y(net: Network, intact) -> bool:
    """Some cluster of intact bonds wraps y: a graph search gives every node
    its periodic image relative to its cluster's root; a bond closing a
    cycle whose image shifts do not add up to zero along y wraps it."""
    n = net.n_nodes
    adj = [[] for _ in range(n)]
    for b in np.flatnonzero(intact):
        i, j = net.bonds[b]
        s = net.shifts[b].astype(np.int64)
        adj[i].append((j, s))
        adj[j].append((i, -s))
    image = [None] * n
    for root in range(n):
        if image[root] is not None:
            continue
        image[root] = np.zeros(net.dim, np.int64)
        queue = [root]
        while queue:
            u = queue.pop()
            for v, s in adj[u]:
                w = image[u] + s  # v's image seen from the root
                if image[v] is None:
                    image[v] = w
                    queue.append(v)
                elif w[Y] != image[v][Y]:
                    return True
    return False


@dataclass(frozen=True)
class Break:
    strain: float
    bond: int
    ratio: float
    #: the bond was over threshold already when its avalanche began
    over_at_start: bool


@dataclass
class Run:
    breaks: list
    #: smallest distance of any ratio looked at from 1, or of the top ratio
    #: from the runner-up while one is over (see the module docstring)
    margin: float = np.inf
    #: bonds over threshold when an avalanche began that it left intact
    #: (earlier breaks of the avalanche took their load off)
    relieved: int = 0

    @property
    def transferred(self) -> int:
        """Breaks of bonds that were below threshold when their avalanche began."""
        return sum(not b.over_at_start for b in self.breaks)


def reference_run(net: Network, strain_step: float, max_steps: int = 10_000) -> Run:
    """The fixed-step protocol's breaks on ``net``, up to the one that ends the run."""
    springs = Springs(net)
    box0 = net.box.copy()
    box = box0.copy()
    intact = np.ones(net.N_in, bool)
    x = springs.relax(net.positions.copy(), box, intact)
    strain = 0.0
    run = Run([])

    def look(r):
        live = r[intact]
        run.margin = min(run.margin, np.abs(live - 1.0).min())
        if live.max() > 1.0 and live.size > 1:
            top2 = np.sort(live)[-2:]
            run.margin = min(run.margin, top2[1] - top2[0])

    assert wraps_y(net, intact)
    for _ in range(max_steps):
        strain = strain + strain_step
        new_box = box0.copy()
        new_box[:, Y] *= 1.0 + strain
        x = x @ (new_box @ np.linalg.inv(box)).T  # affine map of the relaxed state
        box = new_box
        x = springs.relax(x, box, intact)
        r = springs.ratios(x, box, intact)
        look(r)
        over_at_start = r > 1.0
        while r.max() > 1.0:
            b = int(np.argmax(r))  # first maximum: lowest index on ties
            run.breaks.append(Break(strain, b, float(r[b]), bool(over_at_start[b])))
            intact[b] = False
            x = springs.relax(x, box, intact)
            if not wraps_y(net, intact):
                return run
            r = springs.ratios(x, box, intact)
            look(r)
        run.relieved += int(np.count_nonzero(over_at_start & intact))
    raise AssertionError("reference did not fail within max_steps")


# ----------------------------------------------------------------------------
# comparison


def netfrac_run(net: Network, strain_step: float):
    opts = ProtocolOptions(refine=False, predictor="affine", strain_step=strain_step,
                           fire=FireOptions(f_rms=1e-10))
    breaks, end = [], None
    for rec in quasistatic(net, opts):
        if isinstance(rec, BreakRecord):
            breaks.append(rec)
        elif isinstance(rec, EndRecord):
            end = rec
    return breaks, end


def assert_same_breaks(net: Network, strain_step: float) -> Run:
    """netfrac's fixed-step run breaks the reference's bonds, in its order, at
    its strains, and ends (the network split) after the same break."""
    ref = reference_run(net, strain_step)
    assert ref.margin > MARGIN, f"ill-posed fixture: a decisive ratio within {ref.margin:.2g} of a tie"
    got, end = netfrac_run(net, strain_step)
    ref_seq = [(b.bond, b.strain) for b in ref.breaks]
    got_seq = [(rec.bond, rec.strain) for rec in got]
    for k, (a, b) in enumerate(zip(ref_seq, got_seq)):
        assert a[0] == b[0] and abs(a[1] - b[1]) < 1e-12, (
            f"break {k}: the reference breaks bond {a[0]} at strain {a[1]:.6g}, netfrac bond {b[0]} at {b[1]:.6g}"
        )
    assert len(got_seq) == len(ref_seq), f"netfrac broke {len(got_seq)} bonds, the reference {len(ref_seq)}"
    assert end is not None and end.status == "completed", end
    assert [rec.n_broken for rec in got] == list(range(1, len(got) + 1))
    np.testing.assert_allclose([rec.ratio for rec in got], [b.ratio for b in ref.breaks], rtol=1e-6)
    return ref


# ----------------------------------------------------------------------------
# the reference itself


def test_reference_gradient_and_hessian_are_the_energy_derivatives():
    net = build_network(NetworkSpec(lattice="triangular", size=4, occupation=0.8, seed=3,
                                    threshold=ThresholdSpec.uniform(0.05, 0.15)))
    springs = Springs(net)
    rng = np.random.default_rng(0)
    box = net.box.copy()
    box[:, Y] *= 1.04
    flat = (net.positions @ np.diag([1.0, 1.04]) + rng.normal(0, 0.02, net.positions.shape)).ravel()
    intact = rng.random(net.N_in) < 0.8
    args = (box, intact)
    h = 1e-6
    unit = np.eye(flat.size)
    num_grad = [(springs.energy(flat + h * e, *args) - springs.energy(flat - h * e, *args)) / (2 * h) for e in unit]
    num_hess = [(springs.gradient(flat + h * e, *args) - springs.gradient(flat - h * e, *args)) / (2 * h) for e in unit]
    grad = springs.gradient(flat, *args)
    hess = springs.dense_hessian(flat, *args)
    assert np.abs(grad).max() > 1e-2
    np.testing.assert_allclose(num_grad, grad, rtol=0, atol=1e-8)
    np.testing.assert_allclose(num_hess, hess, rtol=0, atol=1e-7)
    np.testing.assert_allclose(hess, hess.T, rtol=0, atol=1e-14)
    # and a relaxation ends with every force below F_TOL
    x = springs.relax(flat.reshape(net.positions.shape), *args)
    assert np.abs(springs.gradient(x.ravel(), *args)).max() < F_TOL
    assert springs.energy(x.ravel(), *args) < springs.energy(flat, *args)


# ----------------------------------------------------------------------------
# netfrac against the reference


@pytest.mark.parametrize("size, occupation, seed", [(6, 0.9, 0), (8, 0.8, 2), (10, 0.75, 1)])
def test_diluted_networks_break_like_the_reference(size, occupation, seed):
    """Random diluted triangular networks with thresholds uniform on
    [0.05, 0.15] (ties unlikely), fixed strain steps of 5e-3: the same breaks
    in the same order at the same strains, and the same last break.

    Catches: the avalanche loop of protocol/quasistatic.py taking the next
    bond from ratios of before the re-relaxation (a list sorted once, or the
    state before the last break) instead of recomputing
    ``best, r_max, n_over = max_ratio(...)`` after it.
    """
    net = build_network(NetworkSpec(lattice="triangular", size=size, occupation=occupation, seed=seed,
                                    threshold=ThresholdSpec.uniform(0.05, 0.15)))
    ref = assert_same_breaks(net, 5e-3)
    # the fixture exercises the rule: some breaks were caused by earlier ones
    # of the same avalanche
    assert ref.transferred >= 2


def test_undiluted_patch_breaks_like_the_reference():
    """An undiluted L = 6 triangular patch with narrow thresholds (uniform on
    [0.05, 0.07]), strain steps of 2e-3: every break loads its neighbours, so
    most breaks happen inside avalanches started by another bond.

    Catches: the avalanche loop of protocol/quasistatic.py taking the next
    bond from ratios of before the re-relaxation (a list sorted once, or the
    state before the last break) instead of recomputing
    ``best, r_max, n_over = max_ratio(...)`` after it.
    """
    net = build_network(NetworkSpec(lattice="triangular", size=6, occupation=1.0, seed=0,
                                    threshold=ThresholdSpec.uniform(0.05, 0.07)))
    ref = assert_same_breaks(net, 2e-3)
    assert ref.transferred >= 5


def ladder_network(n_rows: int, rail_thresholds, *, cross_threshold=0.5) -> Network:
    """Two rails (chains along y wrapping the periodic box) at x = 0 and 1,
    tied by rungs (0, k)-(1, k) and diagonals (0, k)-(1, k + 1): a rigid
    triangulated strip.  When a rail bond breaks, its load goes through the
    rungs and diagonals into the other rail, whose bonds near the break
    stretch more.  Node (c, k) is c * n_rows + k; ``rail_thresholds`` are
    given per rail bond in the order (rail 0, k = 0..n-1), (rail 1, ...), the
    bond (c, k)-(c, k + 1); rungs then diagonals get ``cross_threshold``
    (a scalar or one per bond).
    ``metadata["input_bond_index"]`` maps canonical ids back to creation order
    (rails first, then rungs, then diagonals)."""
    positions, bonds, shifts = [], [], []
    for c in range(2):
        for k in range(n_rows):
            positions.append((float(c), float(k)))
    node = lambda c, k: c * n_rows + (k % n_rows)  # noqa: E731
    wrap = lambda k: (0, 1 if k == n_rows - 1 else 0)  # noqa: E731
    for c in range(2):
        for k in range(n_rows):
            bonds.append((node(c, k), node(c, k + 1)))
            shifts.append(wrap(k))
    for k in range(n_rows):
        bonds.append((node(0, k), node(1, k)))
        shifts.append((0, 0))
    for k in range(n_rows):
        bonds.append((node(0, k), node(1, k + 1)))
        shifts.append(wrap(k))
    thresholds = np.concatenate([np.asarray(rail_thresholds, float), np.broadcast_to(cross_threshold, (2 * n_rows,))])
    rest = np.concatenate([np.ones(3 * n_rows), np.full(n_rows, np.sqrt(2.0))])
    order, bonds, shifts = canonical_bond_order(np.array(bonds), np.array(shifts))
    return Network(
        box=np.diag([10.0, float(n_rows)]),
        positions=np.array(positions, dtype=np.float64),
        bonds=bonds,
        shifts=shifts,
        rest_length=np.ascontiguousarray(rest[order]),
        threshold=np.ascontiguousarray(thresholds[order]),
        lattice="ladder",
        n_lattice_bonds=len(bonds),
        metadata={"input_bond_index": order},
    )


def test_coupled_ladder_breaks_like_the_reference():
    """A hand-built strip of two rails coupled by rungs and diagonals: a break
    in one rail moves load onto the other (unlike the independent chains of
    test_protocol.py), so avalanches run into bonds that were below
    threshold when they began.

    Catches: the avalanche loop of protocol/quasistatic.py taking the next
    bond from ratios of before the re-relaxation (a list sorted once, or the
    state before the last break) instead of recomputing
    ``best, r_max, n_over = max_ratio(...)`` after it.
    """
    n = 6
    rng = np.random.default_rng(3)
    rails = rng.uniform(0.05, 0.08, 2 * n)
    net = ladder_network(n, rails, cross_threshold=rng.uniform(0.1, 0.2, 2 * n))
    ref = assert_same_breaks(net, 2e-3)
    # the first avalanche: a rail-0 bond breaks and its load breaks a rail-1
    # bond that was below threshold; over the run, bonds over threshold when
    # an avalanche began were relieved by its earlier breaks
    first = [b for b in ref.breaks if b.strain == ref.breaks[0].strain]
    assert [b.over_at_start for b in first] == [True, False]
    assert ref.relieved >= 2
    assert net.metadata["input_bond_index"][ref.breaks[-1].bond] >= 2 * n  # a rung or diagonal ends it
