"""Compiled FIRE loop: the whole relaxation runs inside one kernel call.

Private; see :func:`netfrac.minimize.fire.relax` for the definition.
Status codes returned by the kernel (the wrapper turns them into messages):
"""

from __future__ import annotations

import numpy as np

from .._numba import kernel
from ..mechanics._kernels import energy_forces

CONVERGED = 0
MAX_ITERATIONS = 1
NOT_FINITE = 2


@kernel
def _force_norms(forces):
    """(sum_i |F_i|^2, max_i |F_i|^2)."""
    n, d = forces.shape
    s = 0.0
    mx = 0.0
    for a in range(n):
        fa = 0.0
        for k in range(d):
            fa += forces[a, k] * forces[a, k]
        s += fa
        if fa > mx:
            mx = fa
    return s, mx


@kernel
def fire_relax(
    positions, box, bonds, shifts, rest_length, intact,
    velocities, forces,
    f_tol, dt0, dt_max, n_min, f_inc, f_dec, alpha_start, f_alpha, max_iter,
):
    """FIRE (Bitzek et al. 2006) with unit masses and semi-implicit Euler steps.

    Converged when both the RMS force per node sqrt(sum |F_i|^2 / N) and the
    largest node force max |F_i| are below ``f_tol``.  ``positions`` are
    updated in place; ``velocities`` and ``forces`` are work arrays.
    Returns (status, iterations, energy, rms_force, max_force).
    """
    n, d = positions.shape
    three = d == 3
    # flat views: the update pass is elementwise and vectorizes
    x = positions.reshape(n * d)
    v = velocities.reshape(n * d)
    f = forces.reshape(n * d)
    v[:] = 0.0
    dt = dt0
    alpha = alpha_start
    n_pos = 0
    tol2 = f_tol * f_tol
    e = energy_forces(positions, box, bonds, shifts, rest_length, intact, forces)
    it = 0
    status = MAX_ITERATIONS
    f2 = 0.0
    fmax2 = 0.0
    while True:
        # one pass over nodes: power P = F.v, |v|^2, |F|^2, largest |F_i|^2
        p = 0.0
        v2 = 0.0
        f2 = 0.0
        fmax2 = 0.0
        for a in range(n):
            q = a * d
            fa = f[q] * f[q] + f[q + 1] * f[q + 1]
            p += f[q] * v[q] + f[q + 1] * v[q + 1]
            v2 += v[q] * v[q] + v[q + 1] * v[q + 1]
            if three:
                fa += f[q + 2] * f[q + 2]
                p += f[q + 2] * v[q + 2]
                v2 += v[q + 2] * v[q + 2]
            f2 += fa
            if fa > fmax2:
                fmax2 = fa
        if not (np.isfinite(f2) and np.isfinite(e)):
            status = NOT_FINITE
            break
        if f2 <= tol2 * n and fmax2 <= tol2:
            status = CONVERGED
            break
        if it >= max_iter:
            status = MAX_ITERATIONS
            break
        if p > 0.0:
            # FIRE mixing v <- (1 - alpha) v + alpha |v| F / |F|
            keep = 1.0 - alpha
            mix = alpha * np.sqrt(v2 / f2)
            n_pos += 1
            if n_pos > n_min:
                dt = min(dt * f_inc, dt_max)
                alpha *= f_alpha
        else:
            keep = 0.0
            mix = 0.0
            n_pos = 0
            dt *= f_dec
            alpha = alpha_start
        # fused mixing + semi-implicit Euler step (unit masses), one pass
        for q in range(n * d):
            vq = keep * v[q] + (mix + dt) * f[q]
            v[q] = vq
            x[q] += dt * vq
        e = energy_forces(positions, box, bonds, shifts, rest_length, intact, forces)
        it += 1
    return status, it, e, np.sqrt(f2 / max(n, 1)), np.sqrt(fmax2)
