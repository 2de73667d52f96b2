"""Minimizer contract: every minimizer behind ``relax`` must pass these."""

import numpy as np
import pytest

from netfrac.errors import ParameterError
from netfrac.mechanics import reference
from netfrac.minimize import FireOptions, relax

MINIMIZERS = [FireOptions(), FireOptions(dt0=0.03, dt_max=0.3)]


def _perturbed(make_network, seed=0, p=0.8, amplitude=0.2):
    net = make_network(size=12, occupation=p, seed=seed)
    rng = np.random.default_rng(seed)
    pos = np.ascontiguousarray(net.positions + amplitude * rng.standard_normal(net.positions.shape))
    box = net.box.copy()
    box[1, 1] *= 1.05
    return net, pos, box, np.ones(net.N_in, bool)


@pytest.mark.parametrize("options", MINIMIZERS)
@pytest.mark.parametrize("f_rms", [1e-5, 1e-8])
def test_converges_to_requested_tolerance(make_network, options, f_rms):
    net, pos, box, intact = _perturbed(make_network)
    e0 = reference.energy(pos, box, net, intact)
    opts = FireOptions(**{**options.to_dict(), "f_rms": f_rms})
    res = relax(pos, box, net, intact, opts)
    assert res.converged and res.status == 0 and res.iterations > 0
    f = reference.forces(pos, box, net, intact)
    norms = np.linalg.norm(f, axis=1)
    # both criteria hold, measured independently of the minimizer
    assert norms.max() < f_rms
    assert np.sqrt(np.mean(norms**2)) < f_rms
    assert res.max_force == pytest.approx(norms.max(), rel=1e-6)
    assert res.energy == pytest.approx(reference.energy(pos, box, net, intact), rel=1e-10)
    assert res.energy < e0


def test_reports_non_convergence_when_the_cap_is_tiny(make_network):
    net, pos, box, intact = _perturbed(make_network)
    res = relax(pos, box, net, intact, FireOptions(max_iter=3))
    assert not res.converged
    assert res.iterations == 3
    assert res.max_force > 1e-5
    assert "cap" in res.message


def test_relaxed_state_needs_no_iterations(make_network):
    net = make_network(size=8, occupation=1.0)
    pos = net.positions.copy()
    res = relax(pos, net.box.copy(), net, np.ones(net.N_in, bool))
    assert res.converged and res.iterations == 0 and res.energy == pytest.approx(0.0, abs=1e-25)


@pytest.mark.parametrize(
    "kw, name",
    [(dict(f_rms=0.0), "f-rms"), (dict(dt_max=-1.0), "dt-max"), (dict(dt0=0.5, dt_max=0.4), "dt0"), (dict(max_iter=0), "max-iter")],
)
def test_bad_options(kw, name):
    with pytest.raises(ParameterError, match=name):
        FireOptions(**kw)


def test_largest_hessian_eigenvalue_of_unit_springs(make_network):
    """Triangular lattice, unit springs and masses: lambda_max = 6 at p = 1
    (the zone-boundary mode; 2 z_max cos^2 terms sum to 6), less when diluted."""
    from netfrac.minimize.fire import largest_hessian_eigenvalue, stable_dt_max

    net = make_network(size=8, occupation=1.0)
    intact = np.ones(net.N_in, bool)
    lam = largest_hessian_eigenvalue(net.positions, net.box, net, intact, iterations=200)
    assert lam == pytest.approx(6.0, rel=2e-3)
    assert stable_dt_max(net.positions, net.box, net, intact) == pytest.approx(0.5 * 2 / np.sqrt(6), rel=1e-2)
    diluted = make_network(size=16, occupation=0.65, seed=1)
    lam_d = largest_hessian_eigenvalue(diluted.positions, diluted.box, diluted, np.ones(diluted.N_in, bool), iterations=200)
    assert 4.5 < lam_d < 6.0
