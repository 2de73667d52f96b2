"""FIRE energy minimization (docs/model.md §4) and the one relaxation result type."""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np

from .._checks import check_state
from ..errors import ParameterError
from . import _fire

_MESSAGES = {
    _fire.CONVERGED: "converged",
    _fire.MAX_ITERATIONS: "iteration cap reached before the force tolerance",
    _fire.NOT_FINITE: "forces became non-finite",
}


@dataclass(frozen=True, kw_only=True)
class FireOptions:
    """Options of the FIRE minimizer (Bitzek et al., PRL 97, 170201, 2006).

    ``f_rms`` is the force tolerance F_RMS: a state is relaxed when both the
    RMS force per node and the largest force on any node are below it (the
    paper's criterion; the maximum criterion implies the RMS one).
    ``max_force_criterion=False`` drops the maximum criterion (RMS only, as
    LAMMPS-style force-norm tolerances do; for comparisons, not the default).
    ``variant`` 1 is FIRE (Bitzek et al. 2006), 2 is FIRE 2.0 (Guenole et
    al., Comput. Mater. Sci. 175, 109584, 2020: mixing after the velocity
    update, a half step back on P <= 0, no time-step decrease in the first
    ``n_min`` steps, dt >= ``dt_min``).
    The FIRE constants are the standard ones (N_min 5, f_inc 1.1, f_dec 0.5,
    alpha_start 0.1, f_alpha 0.99) with dt_max = 10 dt0.  The time step must
    stay below the symplectic stability limit 2 / sqrt(lambda_max) of the
    Hessian: for unit springs and masses lambda_max is about 6 (limit about
    0.82), and dt_max near 1 costs about ten times more iterations near the
    isostatic point; the default dt_max = 0.4 is a measured sweet spot
    (see benchmarks/).  :func:`stable_dt_max` derives dt_max from the
    network's largest Hessian eigenvalue; ``netfrac run --dt-max auto`` uses it.
    """

    f_rms: float = 1e-5
    max_force_criterion: bool = True
    variant: int = 1
    dt0: float = 0.04
    dt_max: float = 0.4
    n_min: int = 5
    f_inc: float = 1.1
    f_dec: float = 0.5
    alpha_start: float = 0.1
    f_alpha: float = 0.99
    max_iter: int = 200_000
    dt_min: float = 0.0

    def __post_init__(self):
        positive = {"f_rms": self.f_rms, "dt0": self.dt0, "dt_max": self.dt_max}
        for name, v in positive.items():
            if not (math.isfinite(v) and v > 0):
                raise ParameterError(name.replace("_", "-"), f"must be positive (got {v})")
        if self.dt0 > self.dt_max:
            raise ParameterError("dt0", f"must not exceed dt_max (got {self.dt0} > {self.dt_max})")
        if not (self.f_inc > 1 and 0 < self.f_dec < 1 and 0 < self.alpha_start < 1 and 0 < self.f_alpha <= 1):
            raise ParameterError("fire", "need f_inc > 1, 0 < f_dec < 1, 0 < alpha_start < 1, 0 < f_alpha <= 1")
        if self.variant not in (1, 2):
            raise ParameterError("fire-variant", f"must be 1 or 2 (got {self.variant})")
        if not self.max_iter >= 1:
            raise ParameterError("max-iter", f"must be positive (got {self.max_iter})")
        if not self.n_min >= 0:
            raise ParameterError("n-min", f"must be non-negative (got {self.n_min})")
        if not (math.isfinite(self.dt_min) and self.dt_min >= 0):
            raise ParameterError("dt-min", f"must be non-negative and finite (got {self.dt_min})")

    def to_dict(self) -> dict:
        return asdict(self)


@dataclass(frozen=True)
class RelaxResult:
    """Outcome of one relaxation (the same type for every minimizer)."""

    converged: bool
    status: int
    message: str
    iterations: int
    energy: float
    rms_force: float
    max_force: float


def largest_hessian_eigenvalue(positions, box, network, intact, *, iterations: int = 40, seed: int = 0) -> float:
    """Estimate of the largest eigenvalue of the Hessian of H at ``positions``
    by power iteration, with Hessian-vector products from central differences
    of the forces (unit masses: the squared highest vibration frequency).

    For unit springs it is about 6 (p = 1: 6.0, p = 0.65: 5.65), so the
    semi-implicit Euler step is stable below 2 / sqrt(6) ~ 0.82.
    """
    from ..mechanics.springs import _energy_forces

    check_state(positions, box, network, intact)
    rng = np.random.default_rng(seed)
    v = rng.standard_normal(positions.shape)
    v /= np.linalg.norm(v)
    h = 1e-6
    f_plus = np.empty_like(positions)
    f_minus = np.empty_like(positions)
    lam = 0.0
    for _ in range(iterations):
        _energy_forces(positions + h * v, box, network, intact, f_plus)
        _energy_forces(positions - h * v, box, network, intact, f_minus)
        hv = -(f_plus - f_minus) / (2 * h)
        lam = float(np.vdot(v, hv))
        norm = np.linalg.norm(hv)
        if norm == 0:
            return 0.0
        v = hv / norm
    return lam


def stable_dt_max(positions, box, network, intact, *, safety: float = 0.5) -> float:
    """dt_max = ``safety`` x 2 / sqrt(lambda_max): half the symplectic
    stability limit (0.41 for unit springs; measured iteration counts are
    flat between 0.3 and 0.5 and grow tenfold near 0.8 to 1)."""
    lam = largest_hessian_eigenvalue(positions, box, network, intact, iterations=100)
    return safety * 2.0 / np.sqrt(max(lam, 1e-12))


class Workspace:
    """Work arrays of one network, reused across relaxations (no allocation
    per relaxation): velocities, forces, the inverse rest lengths 1/l0 the
    force kernel multiplies by, and the coordinates held fixed (walls).

    A workspace belongs to the one :class:`~netfrac.network.Network` object it
    was built for: :func:`relax` refuses it for any other network (its
    frozen coordinates would otherwise be silently dropped or misapplied).
    """

    def __init__(self, network, frozen_dofs=None):
        self.network = network
        #: flat coordinate indices (node * d + axis) the minimizer keeps fixed
        self.frozen_dofs = np.zeros(0, np.int64) if frozen_dofs is None else np.ascontiguousarray(frozen_dofs, np.int64)
        n_dofs = network.n_nodes * network.dim
        if self.frozen_dofs.ndim != 1 or (
            self.frozen_dofs.size and not (0 <= self.frozen_dofs.min() and self.frozen_dofs.max() < n_dofs)
        ):
            raise ValueError(
                f"frozen_dofs: expected flat coordinate indices in [0, {n_dofs}) (node * d + axis), "
                f"got {self.frozen_dofs.size} entries of shape {self.frozen_dofs.shape}"
            )
        self.velocities = np.zeros((network.n_nodes, network.dim))
        self.forces = np.zeros((network.n_nodes, network.dim))
        self.inv_rest = 1.0 / network.rest_length


def relax(positions, box, network, intact, options: FireOptions = FireOptions(), workspace: Workspace | None = None) -> RelaxResult:
    """Minimize the energy with FIRE; ``positions`` are updated in place.

    Each call starts from rest (zero velocities, dt = dt0, alpha = alpha_start).
    ``workspace`` (optional; it carries the frozen coordinates) must have been
    built for this very ``network`` object; ValueError otherwise, as for
    arrays of the wrong shape, dtype or layout.
    """
    check_state(positions, box, network, intact)
    if workspace is None:
        workspace = Workspace(network)
    elif workspace.network is not network:
        raise ValueError(
            "workspace: built for another Network object; build Workspace(network, frozen_dofs) "
            "for the network being relaxed (its frozen coordinates would be lost)"
        )
    o = options
    status, it, e, rms, fmax = _fire.fire_relax(
        positions, box, network.bonds, network.shifts, network.rest_length, workspace.inv_rest, intact,
        workspace.frozen_dofs, workspace.velocities, workspace.forces,
        float(o.f_rms), bool(o.max_force_criterion), int(o.variant), float(o.dt0), float(o.dt_max),
        float(o.dt_min), int(o.n_min), float(o.f_inc),
        float(o.f_dec), float(o.alpha_start), float(o.f_alpha), int(o.max_iter),
    )
    return RelaxResult(
        converged=status == _fire.CONVERGED,
        status=int(status),
        message=_MESSAGES[int(status)],
        iterations=int(it),
        energy=float(e),
        rms_force=float(rms),
        max_force=float(fmax),
    )


def polish(positions, box, network, intact, *, f_tol: float = 1e-10, frozen_dofs=None) -> RelaxResult:
    """Relax ``positions`` (in place) until the largest node force is below
    ``f_tol`` (default 1e-10): the reference "exactly relaxed" state against
    which the bond-strain error of an F_RMS = 1e-5 state is measured.

    FIRE, not Newton: damped Newton steps with a sparse LU solve (analytic
    spring Hessian, Levenberg shift 1e-12 to 1e-8) stalled near
    max |F| = 3e-9 at p = 0.65 (soft, tension-stabilised directions), while
    FIRE reaches 1e-10 in about 4.5 times the iterations of a 1e-5
    relaxation (L = 64: 5485 against 1216, 0.6 s).
    """
    return relax(positions, box, network, intact, FireOptions(f_rms=f_tol, max_iter=50_000_000),
                 Workspace(network, frozen_dofs))
