"""The two stress conventions, and how to go from one to the other.

netfrac computes and stores stress in the paper's convention,

    sigma_ab = (1 / (d V)) sum_bonds f_ij,a r_ij,b,

the virial sum divided by the dimension d (the paper: "sigma = (1/dV) sum
f_y r_y").  LAMMPS and every molecular-dynamics code report the virial
pressure tensor (1 / V) sum f_a r_b, which is d times larger (twice in 2D,
three times in 3D) for every component, uniaxial and shear alike.  The two
differ by that exact factor only, so the stored paper-convention values and
the dimension are enough to give both; every output that shows a stress
names its convention.
"""

from __future__ import annotations

from ..errors import ParameterError

#: The stored convention is the first one.
STRESS_CONVENTIONS = ("paper", "virial")

_DESCRIPTIONS = {
    "paper": "paper's convention, (1/dV) sum f r (virial divided by d)",
    "virial": "virial convention, (1/V) sum f r (LAMMPS, MD codes)",
}


def check_convention(convention: str) -> str:
    if convention not in STRESS_CONVENTIONS:
        raise ParameterError("stress-convention",
                             f"must be one of {', '.join(STRESS_CONVENTIONS)} (got {convention!r})")
    return convention


def stress_factor(convention: str, dim: int) -> float:
    """Multiply a stored (paper-convention) stress by this to get ``convention``."""
    check_convention(convention)
    return float(dim) if convention == "virial" else 1.0


def describe(convention: str) -> str:
    """One line naming the convention, for file headers and outputs."""
    return _DESCRIPTIONS[check_convention(convention)]
