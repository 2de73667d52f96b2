"""Compiled FIRE loop: the whole relaxation runs inside one kernel call.

Private; see :func:`netfrac.minimize.fire.relax` for the definitions.  Each
iteration makes two passes over memory: the force pass over bonds, and one
fused pass over nodes that does the FIRE mixing and the semi-implicit Euler
step; the reductions FIRE needs (P = F.v, |v|^2, |F|^2, max |F_i|^2) are
taken in a node pass before it.
"""

from __future__ import annotations

import numpy as np

from .._numba import kernel
from ..mechanics._kernels import add_forces, energy

CONVERGED = 0
MAX_ITERATIONS = 1
NOT_FINITE = 2

FIRE_1 = 1
FIRE_2 = 2


@kernel
def fire_relax(
    positions, box, bonds, shifts, rest_length, inv_rest, intact,
    frozen, velocities, forces,
    f_tol, use_max, variant, dt0, dt_max, dt_min, n_min, f_inc, f_dec, alpha_start, f_alpha, max_iter,
):
    """FIRE with unit masses and semi-implicit Euler steps.

    ``variant`` 1: FIRE (Bitzek et al. 2006): mix v <- (1 - a) v + a |v| F/|F|,
    then v += dt F, x += dt v; on P = F.v <= 0: v = 0, dt *= f_dec, a = a_start.
    ``variant`` 2: FIRE 2.0 (Guenole et al. 2020) as LAMMPS implements it:
    v += dt F first and the mixing after it (with |v| from before the
    update); on P <= 0: a half step back x -= dt v / 2, v = 0, and (after
    the first ``n_min`` steps) dt = max(dt f_dec, dt_min), a = a_start.

    Converged when the RMS force per node sqrt(sum |F_i|^2 / N) is below
    ``f_tol`` and, if ``use_max``, also the largest node force max |F_i|.
    The flat coordinates listed in ``frozen`` feel no force and never move.
    ``positions`` are updated in place; ``velocities`` and ``forces`` are
    work arrays.  Returns (status, iterations, energy, rms_force, max_force).
    """
    n, d = positions.shape
    three = d == 3
    # flat views: the update pass is elementwise and vectorizes
    x = positions.reshape(n * d)
    v = velocities.reshape(n * d)
    f = forces.reshape(n * d)
    v[:] = 0.0
    f[:] = 0.0
    dt = dt0
    alpha = alpha_start
    n_pos = 0
    tol2 = f_tol * f_tol
    add_forces(positions, box, bonds, shifts, inv_rest, intact, forces)
    for k in range(frozen.shape[0]):
        f[frozen[k]] = 0.0
    it = 0
    status = MAX_ITERATIONS
    f2 = 0.0
    fmax2 = 0.0
    while True:
        # reductions: power P = F.v, |v|^2, |F|^2, largest |F_i|^2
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
        if not np.isfinite(f2):
            status = NOT_FINITE
            break
        if f2 <= tol2 * n and (fmax2 <= tol2 or not use_max):
            status = CONVERGED
            break
        if it >= max_iter:
            status = MAX_ITERATIONS
            break
        back = 0.0  # coefficient of the half step back (FIRE 2.0)
        if p > 0.0:
            n_pos += 1
            if n_pos > n_min:
                dt = min(dt * f_inc, dt_max)
                alpha *= f_alpha
            if variant == FIRE_1:
                # v <- (1 - a) v + a |v| F/|F|; then v += dt F
                keep = 1.0 - alpha
                gain = alpha * np.sqrt(v2 / f2) + dt
            else:
                # v <- (1 - a)(v + dt F) + a |v| F/|F|, |v| taken before the
                # velocity update, as LAMMPS's min_style fire does (measured:
                # 534 iterations against 743 with |v + dt F| at L = 256)
                keep = 1.0 - alpha
                gain = (1.0 - alpha) * dt + alpha * np.sqrt(v2 / f2)
        else:
            n_pos = 0
            if variant == FIRE_1:
                dt *= f_dec
                alpha = alpha_start
            else:
                if it >= n_min:
                    dt = max(dt * f_dec, dt_min)
                    alpha = alpha_start
                back = 0.5 * dt
            # v <- 0, then v += dt F (the mixing leaves dt F unchanged)
            keep = 0.0
            gain = dt
        # one fused pass: (half step back), mixing, semi-implicit Euler step,
        # and zeroing the forces for the next force pass
        for q in range(n * d):
            vq = v[q]
            xq = x[q] - back * vq
            vq = keep * vq + gain * f[q]
            v[q] = vq
            x[q] = xq + dt * vq
            f[q] = 0.0
        add_forces(positions, box, bonds, shifts, inv_rest, intact, forces)
        for k in range(frozen.shape[0]):
            f[frozen[k]] = 0.0
        it += 1
    e = energy(positions, box, bonds, shifts, rest_length, intact)
    return status, it, e, np.sqrt(f2 / max(n, 1)), np.sqrt(fmax2)
