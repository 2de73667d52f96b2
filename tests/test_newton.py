"""Newton relaxation (netfrac.minimize.newton) and ProtocolOptions.strain_minimizer (issue 16).

Acceptance: the exact Hessian (central differences of the reference forces);
Newton meets FIRE's criterion, checked with the NumPy references, and finds
FIRE's minimum on rigid networks (periodic, tilted 2D and 3D boxes, and with
the frozen wall coordinates of affine-walls); on a network at p = 0.65 it
converges without the FIRE fallback; break by break at F_RMS = 1e-10 the
protocol with ``strain_minimizer="newton"`` gives the same records as with
"fire".  Each test names the one-line bug it was seen to catch.
"""

import math

import numpy as np
import pytest
import scipy.sparse as sp

from netfrac.errors import ParameterError
from netfrac.mechanics import reference
from netfrac.minimize import FireOptions, newton
from netfrac.minimize.fire import Workspace, relax as fire_relax
from netfrac.network import NetworkSpec, ThresholdSpec, build_network
from netfrac.protocol import ProtocolOptions
from netfrac.protocol.quasistatic import quasistatic
from netfrac.protocol.records import BreakRecord, EndRecord, StepRecord


def _strained(net, seed, amplitude, tilt=True, stretch=1.05):
    d = net.dim
    m = np.eye(d)
    m[1, 1] = stretch
    if tilt:
        m[np.triu_indices(d, 1)] = [0.13, -0.08, 0.05][: d * (d - 1) // 2]
    rng = np.random.default_rng(seed)
    pos = np.ascontiguousarray(net.positions @ m.T + amplitude * rng.standard_normal(net.positions.shape))
    return pos, np.ascontiguousarray(m @ net.box)


def _system(name):
    """(network, positions, box, frozen flat coordinates)."""
    if name == "triangular":
        net = build_network(NetworkSpec(size=10, occupation=0.9, seed=1))
        pos, box = _strained(net, 1, 0.02)
        frozen = np.zeros(0, np.int64)
    elif name == "fcc":
        net = build_network(NetworkSpec(lattice="fcc", size=2, occupation=0.9, seed=2))
        pos, box = _strained(net, 2, 0.02)
        frozen = np.zeros(0, np.int64)
    elif name == "walls":
        net = build_network(NetworkSpec(size=12, occupation=0.9, seed=3, boundary="affine-walls"))
        pos, box = _strained(net, 3, 0.02, tilt=False)
        bottom, top = net.walls
        frozen = np.sort(np.concatenate([bottom, top])) * net.dim + 1
    else:
        raise KeyError(name)
    return net, pos, box, np.ascontiguousarray(frozen, np.int64)


def _measured(pos, box, net, intact, frozen):
    f = reference.forces(pos, box, net, intact)
    f.reshape(-1)[frozen] = 0.0
    norms = np.sqrt(np.sum(f * f, axis=1))
    return reference.energy(pos, box, net, intact), math.sqrt(np.mean(norms**2)), float(norms.max())


@pytest.mark.parametrize("name", ["triangular", "fcc"])
def test_hessian_is_the_derivative_of_the_forces(name):
    """The assembled Hessian equals -dF/dx by central differences of the
    reference forces, in a stretched, tilted box with noise (tension and
    compression both present), 2D and 3D.

    Catches: the geometric term dropped (``geometric`` default False in
    ``bond_blocks``): error ~1e-2 against < 1e-6.
    """
    net, pos, box, _ = _system(name)
    intact = np.ones(net.N_in, bool)
    intact[::7] = False
    h = newton.hessian(pos, box, net, intact).toarray()
    assert np.allclose(h, h.T, atol=1e-14)
    eps = 1e-6
    num = np.empty_like(h)
    for k in range(pos.size):
        dx = np.zeros(pos.size)
        dx[k] = eps
        fp = reference.forces(pos + dx.reshape(pos.shape), box, net, intact)
        fm = reference.forces(pos - dx.reshape(pos.shape), box, net, intact)
        num[:, k] = -(fp - fm).ravel() / (2 * eps)
    assert np.abs(h - num).max() < 1e-6


@pytest.mark.parametrize("name", ["triangular", "fcc", "walls"])
@pytest.mark.parametrize("solver", newton.NEWTON_SOLVERS)
def test_newton_meets_the_criterion_at_fires_minimum(name, solver):
    """Newton at F_RMS = 1e-10 on a rigid network: the criterion holds in the
    reference forces (frozen coordinates excluded), frozen coordinates do not
    move (bit for bit), the energy does not increase, the result's numbers
    belong to the final state, convergence is quadratic (a handful of steps,
    no FIRE fallback), and positions and energy agree with FIRE's at the same
    tolerance to ~1e-8 (up to a rigid translation where nothing pins it).

    Catches: the frozen coordinates kept in the linear system (the walls
    move); the forces on frozen coordinates counted in the criterion (Newton
    stalls, FIRE fallback); the geometric term dropped from the Hessian
    (linear convergence: the step cap is reached and FIRE takes over).
    Not caught: the Levenberg-Marquardt shift not scaled with the force
    (mu = lam; lam alone shrinks fast enough on these rigid networks).
    """
    net, pos0, box, frozen = _system(name)
    intact = np.ones(net.N_in, bool)
    opts = FireOptions(f_rms=1e-10, max_iter=10_000_000)
    e0 = reference.energy(pos0, box, net, intact)
    pos = pos0.copy()
    ws = newton.NewtonWorkspace(net, frozen, solver=solver)
    res = newton.relax(pos, box, net, intact, opts, ws)
    e, rms, fmax = _measured(pos, box, net, intact, frozen)
    assert res.converged and res.status == 0 and res.message == "converged"
    assert ws.stats.fire_fallbacks == 0 and res.iterations <= 12
    assert ws.stats.factorizations + ws.stats.failed_factorizations == res.iterations
    assert rms <= 1e-10 and fmax <= 1e-10
    assert res.energy == pytest.approx(e, rel=1e-10, abs=1e-14) and res.energy <= e0
    assert res.rms_force == pytest.approx(rms, rel=1e-6, abs=1e-14)
    assert res.max_force == pytest.approx(fmax, rel=1e-6, abs=1e-14)
    assert np.array_equal(pos.reshape(-1)[frozen], pos0.reshape(-1)[frozen])

    ref = pos0.copy()
    fres = fire_relax(ref, box, net, intact, opts, Workspace(net, frozen))
    assert fres.converged
    diff = pos - ref
    if name != "walls":
        diff -= diff.mean(axis=0)  # periodic: a rigid translation costs nothing
    else:
        diff[:, 0] -= diff[:, 0].mean()  # walls pin y only
    assert np.abs(diff).max() < 1e-8
    assert res.energy == pytest.approx(fres.energy, rel=1e-12, abs=1e-15)


def test_newton_converges_on_a_network_below_rigidity():
    """p = 0.65 (below the rigidity threshold): rigid only through tension,
    with dangling parts, rattlers and isolated nodes; from a stretched, noisy
    start Newton reaches F_RMS = 1e-8 on its own (no FIRE fallback).

    Catches: no shift on the zero modes (mu = 0: every factorization is
    singular and FIRE has to take over).
    """
    net = build_network(NetworkSpec(size=16, occupation=0.65, seed=4))
    pos, box = _strained(net, 4, 0.005, tilt=False, stretch=1.03)
    intact = np.ones(net.N_in, bool)
    ws = newton.NewtonWorkspace(net)
    res = newton.relax(pos, box, net, intact, FireOptions(f_rms=1e-8), ws)
    _, rms, fmax = _measured(pos, box, net, intact, np.zeros(0, np.int64))
    assert res.converged and rms <= 1e-8 and fmax <= 1e-8
    assert ws.stats.fire_fallbacks == 0


def _records(net, minimizer, **kw):
    opts = ProtocolOptions(strain_minimizer=minimizer, fire=FireOptions(f_rms=1e-10, max_iter=10_000_000), **kw)
    return list(quasistatic(net, opts))


@pytest.mark.parametrize("minimizer", ["newton", "polish"])
@pytest.mark.parametrize("size, occupation, boundary, max_breaks",
                         [(10, 0.8, "periodic", None), (12, 0.75, "affine-walls", 40)])
def test_protocol_with_newton_breaks_the_same_bonds_as_fire(size, occupation, boundary, max_breaks, minimizer):
    """Break by break at F_RMS = 1e-10, strain steps relaxed by Newton give
    the same run as FIRE: the same bonds in the same order at the same
    strains, stresses to 1e-8, the same end; and the strain steps did run
    through Newton (a few steps each against hundreds of FIRE iterations).

    Catches: ``relax_strain`` falling through to FIRE (the iteration counts
    are FIRE's); Newton relaxing to the default F_RMS instead of the run's
    (``FireOptions()`` for ``fire``: another break sequence or stresses off
    by more than 1e-8).  ``polish`` (FIRE to 1e-5, Newton on): the same, with
    fewer iterations than FIRE alone; it catches the polish stage skipped
    (FIRE's 1e-5 state: stresses off by more than 1e-8).

    The walls run is cut at 40 breaks: its 52nd break, in the nearly broken,
    soft network (sigma ~ 9e-4), comes 1e-4 later in strain under Newton
    (same bond; the onset bracket sees ratios that differ at the tolerance
    level there); the periodic run is compared to its end.
    """
    net = build_network(NetworkSpec(size=size, occupation=occupation, seed=5, boundary=boundary,
                                    threshold=ThresholdSpec.uniform(0.02, 0.04)))
    fire = _records(net, "fire", max_breaks=max_breaks)
    newt = _records(net, minimizer, max_breaks=max_breaks)
    assert isinstance(fire[-1], EndRecord) and fire[-1] == newt[-1]
    fb = [r for r in fire if isinstance(r, BreakRecord)]
    nb = [r for r in newt if isinstance(r, BreakRecord)]
    assert len(fb) > 30
    assert [r.bond for r in nb] == [r.bond for r in fb]
    assert [r.strain for r in nb] == pytest.approx([r.strain for r in fb], abs=1e-8)
    assert [r.stress_after for r in nb] == pytest.approx([r.stress_after for r in fb], abs=1e-8)
    fs = [r for r in fire if isinstance(r, StepRecord)][1:]
    ns = [r for r in newt if isinstance(r, StepRecord)][1:]
    assert len(ns) == len(fs)
    assert [r.stress for r in ns] == pytest.approx([r.stress for r in fs], abs=1e-8)
    assert [r.strain for r in ns] == pytest.approx([r.strain for r in fs], abs=1e-8)
    fire_its = sum(r.iterations for r in fs)
    newton_its = sum(r.iterations for r in ns)
    assert newton_its * (20 if minimizer == "newton" else 1.5) < fire_its


def test_strain_minimizer_option():
    """The option: validated, stored, and absent from the stored options
    (so from run ids) at its default.

    Catches: the default written into ``to_dict`` (every run id changes).
    """
    assert "strain_minimizer" not in ProtocolOptions().to_dict()
    o = ProtocolOptions(strain_minimizer="newton")
    assert ProtocolOptions.from_dict(o.to_dict()) == o
    assert ProtocolOptions.from_dict(ProtocolOptions().to_dict()) == ProtocolOptions()
    with pytest.raises(ParameterError, match="strain-minimizer"):
        ProtocolOptions(strain_minimizer="lbfgs")
    assert "newton_solver" not in ProtocolOptions(strain_minimizer="newton").to_dict()
    o = ProtocolOptions(strain_minimizer="polish", newton_solver="superlu")
    assert o.to_dict()["newton_solver"] == "superlu" and ProtocolOptions.from_dict(o.to_dict()) == o
    with pytest.raises(ParameterError, match="newton-solver"):
        ProtocolOptions(newton_solver="umfpack")


def test_cholmod_missing_is_one_clear_error(monkeypatch):
    """Without cvxopt, asking for CHOLMOD is a ParameterError naming
    ``newton-solver`` and the install command, raised when the options are
    made (not a traceback mid-run); FIRE-only options do not need it.

    Catches: the availability check dropped (an ImportError from inside the
    first strain step of a run).
    """
    from netfrac.minimize import _sparse

    monkeypatch.setattr(_sparse, "cholmod_available", lambda: False)
    with pytest.raises(ParameterError, match=r"newton-solver.*netfrac\[newton\]"):
        ProtocolOptions(strain_minimizer="newton")
    ProtocolOptions()  # fire: cvxopt not needed
    ProtocolOptions(strain_minimizer="newton", newton_solver="superlu")


@pytest.mark.parametrize("solver", newton.NEWTON_SOLVERS)
@pytest.mark.parametrize("name", ["triangular", "fcc", "walls"])
def test_factorization_solves_the_shifted_hessian(name, solver):
    """The solver over the fixed all-bond pattern solves (H + mu I) x = b for
    the Hessian assembled independently (COO of the intact bonds, SciPy's
    ``spsolve``), with broken bonds and frozen coordinates; the pattern is
    analysed once and refactorized after more bonds break.

    Catches: the upper-triangle entries added to the lower pattern (the
    off-diagonal blocks doubled); the shift left off the diagonal; a
    broken bond's stale values kept in the pattern.
    """
    from scipy.sparse.linalg import spsolve

    net, pos, box, frozen = _system(name)
    intact = np.ones(net.N_in, bool)
    intact[::5] = False
    ws = newton.NewtonWorkspace(net, frozen, solver=solver)
    keep = np.ones(pos.size, bool)
    keep[frozen] = False
    b = np.random.default_rng(0).standard_normal(int(keep.sum()))
    mu = 0.05  # makes the (indefinite) Hessian of this strained, noisy state positive definite
    for breaks in (0, 3):
        intact[np.flatnonzero(intact)[:breaks]] = False
        h = newton.hessian(pos, box, net, intact)[keep][:, keep]
        ref = spsolve((h + mu * sp.identity(h.shape[0], format="csc")).tocsc(), b)
        sel = np.flatnonzero(intact)
        ws.solver.factor(ws.pattern.values(newton._block_entries(pos, box, net, sel, ws, True), sel, mu))
        x = ws.solver.solve(b)
        assert np.abs(x - ref).max() < 1e-10 * max(1.0, np.abs(ref).max())


def test_cholesky_refuses_an_indefinite_matrix():
    """A shift too small for the negative curvature of a compressed network
    is refused by CHOLMOD's Cholesky (FactorizationFailed), and Newton raises
    the shift instead of stepping uphill: it still converges, and counts the
    refusals.

    Catches: the refusal caught and ignored (the solve of a failed factor:
    non-finite or uphill steps, FIRE fallback).
    """
    from netfrac.minimize._sparse import FactorizationFailed

    # a diluted network compressed by 3 %: the geometric term of its compressed
    # bonds gives the Hessian negative eigenvalues (about -0.03)
    net = build_network(NetworkSpec(size=8, occupation=0.8, seed=1))
    rng = np.random.default_rng(7)
    pos = np.ascontiguousarray(0.97 * net.positions + 0.01 * rng.standard_normal(net.positions.shape))
    box = np.ascontiguousarray(0.97 * net.box)
    intact = np.ones(net.N_in, bool)
    ws = newton.NewtonWorkspace(net)
    sel = np.flatnonzero(intact)
    with pytest.raises(FactorizationFailed):
        ws.solver.factor(ws.pattern.values(newton._block_entries(pos, box, net, sel, ws, True), sel, 1e-12))
    res = newton.relax(pos, box, net, intact, FireOptions(f_rms=1e-10), ws)
    assert res.converged and ws.stats.failed_factorizations >= 1 and ws.stats.fire_fallbacks == 0


def test_polish_takes_few_newton_steps_after_fire():
    """``polish`` at F_RMS = 1e-10 on a rigid network: FIRE to 1e-5, then
    Newton converges quadratically (at most 4 factorizations, no fallback)
    to the criterion, at FIRE's own 1e-10 minimum; a criterion looser than
    1e-5 is FIRE alone (no factorization).

    Catches: the Newton stage run to the loose tolerance (the criterion
    fails); the stages swapped (Newton from the strained start: more than
    4 factorizations).
    """
    net, pos0, box, frozen = _system("triangular")
    intact = np.ones(net.N_in, bool)
    opts = FireOptions(f_rms=1e-10, max_iter=10_000_000)
    pos = pos0.copy()
    ws = newton.NewtonWorkspace(net, frozen)
    res = newton.fire_then_newton(pos, box, net, intact, opts, ws)
    _, rms, fmax = _measured(pos, box, net, intact, frozen)
    assert res.converged and rms <= 1e-10 and fmax <= 1e-10
    assert 1 <= ws.stats.factorizations <= 4 and ws.stats.fire_fallbacks == 0
    ref = pos0.copy()
    fire_relax(ref, box, net, intact, opts, Workspace(net, frozen))
    d = pos - ref
    assert np.abs(d - d.mean(axis=0)).max() < 1e-8
    loose = pos0.copy()
    before = ws.stats.factorizations
    assert newton.fire_then_newton(loose, box, net, intact, FireOptions(f_rms=1e-4), ws).converged
    assert ws.stats.factorizations == before


def test_a_relaxation_is_a_pure_function_of_its_start():
    """Relaxing the same start twice with one workspace, after other
    relaxations, gives bit-identical positions and counts: no
    state carried from one relaxation to the next (a resumed run, with a
    fresh workspace, must be the run it would have been).

    Catches: the Levenberg-Marquardt shift remembered across relaxations
    (the second relaxation starts from another shift: other iterates).
    """
    net = build_network(NetworkSpec(size=12, occupation=0.8, seed=2))
    start, box = _strained(net, 3, 0.01, tilt=False, stretch=1.02)
    intact = np.ones(net.N_in, bool)
    opts = FireOptions(f_rms=1e-9)
    ws = newton.NewtonWorkspace(net)
    other, obox = _strained(net, 9, 0.03, tilt=False, stretch=0.98)
    newton.relax(other, obox, net, intact, opts, ws)
    first = start.copy()
    r1 = newton.relax(first, box, net, intact, opts, ws)
    again = start.copy()  # right after a relaxation that ended on a small shift
    r2 = newton.relax(again, box, net, intact, opts, ws)
    fresh = start.copy()
    r3 = newton.relax(fresh, box, net, intact, opts, newton.NewtonWorkspace(net))
    assert r1.converged and r1 == r2 == r3
    assert np.array_equal(first, again) and np.array_equal(first, fresh)
