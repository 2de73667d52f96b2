"""Axis labels in the paper's symbols (matplotlib mathtext), one home for
every figure.  Stresses and works are in reduced units (spring constant
mu = rest length l0 = 1); strains, damage and lengths in units of the
lattice spacing are dimensionless."""

from __future__ import annotations

#: Symbol of each observable of the campaign table.
SYMBOLS = {
    "sigma_c": r"$\sigma_\mathrm{c}$",
    "eps_p": r"$\epsilon_\mathrm{p}$",
    "N_p": r"$N_\mathrm{p}$",
    "eps_R": r"$\epsilon_\mathrm{R}$",
    "delta_sigma_max": r"$\Delta\sigma_\mathrm{max}$",
    "eps_dsmax": r"$\epsilon_{\Delta\sigma_\mathrm{max}}$",
    "delta_eps_duct": r"$\Delta\epsilon_\mathrm{duct}$",
    "N_in": r"$N_\mathrm{in}$",
    "N_f": r"$N_\mathrm{f}$",
    "n_f": r"$n_\mathrm{f}$",
    "eps_f": r"$\epsilon_\mathrm{f}$",
    "W_f": r"$W_\mathrm{f}$",
    "hidden_length": r"$(\epsilon_\mathrm{p}-\epsilon_\mathrm{R})/\langle\lambda\rangle$",
    "d_f": r"$d_\mathrm{f}$",
    "L": r"$L$",
    "p": r"$p$",
    "lambda": r"$\lambda$",
    "f_rms": r"$F_\mathrm{RMS}$",
}

#: What each observable is, for axis labels (with units where it has them).
NAMES = {
    "sigma_c": "network strength {} (reduced units)",
    "eps_p": "strain at peak {}",
    "N_p": "bonds broken at peak {}",
    "eps_R": "rigidity strain {}",
    "delta_sigma_max": "maximum stress drop {} (reduced units)",
    "eps_dsmax": "strain of the largest drop {}",
    "delta_eps_duct": "ductile interval {}",
    "N_in": "intact springs at rest {}",
    "N_f": "bonds broken at failure {}",
    "n_f": "damage {}",
    "eps_f": "failure strain {}",
    "W_f": "work of extension {} (reduced units)",
    "hidden_length": "hidden length {}",
    "d_f": "damage fractal dimension {}",
    "L": "system size {}",
    "p": "bond occupation {}",
    "lambda": "threshold {}",
    "f_rms": "force tolerance {}",
}


#: How each stress convention is named on an axis (:mod:`netfrac.mechanics.conventions`).
CONVENTION_NOTE = {"paper": r"$(1/dV)\sum f r$", "virial": r"virial $(1/V)\sum f r$"}


def axis_label(name: str, stress_convention: str = "paper") -> str:
    """The axis label of observable or parameter ``name``, e.g.
    ``"network strength $\\sigma_\\mathrm{c}$ (reduced units, ...)"``; a
    stress observable names its convention."""
    from ..observables import STRESS_OBSERVABLES

    symbol = SYMBOLS.get(name, name)
    text = NAMES.get(name, "{}").format(symbol)
    if name in STRESS_OBSERVABLES:
        text = text.replace("(reduced units)", f"(reduced units, {CONVENTION_NOTE[stress_convention]})")
    return text


STRAIN = r"strain $\epsilon$"
SHEAR_STRAIN = r"shear strain $\gamma$"
STRESS = r"stress $\sigma$ (reduced units, $(1/dV)\sum f r$)"
SHEAR_STRESS = r"shear stress $\sigma_{xy}$ (reduced units, $(1/dV)\sum f r$)"
AVALANCHE_SIZE = r"avalanche size $s$ (bonds)"
AVALANCHE_DENSITY = r"$P(s)$"
