"""How the protocol picks the next strain step, and so where it locates the
onset of each avalanche (SPEC §5, steps 3-4).

Both strategies share the contract: the strain never jumps over an onset by
more than d_eps_min when a step must be refined (two or more bonds over
threshold, or the top one over by more than ``max_overshoot``).

- :class:`DecadeRefinement` is SPEC §5 literally: undo the step and divide
  d_eps by 10, down to d_eps_min; a refined step stays refined until the next
  break, so the onset is approached from below without repeating failed
  base-size tries.
- :class:`Bracketing` keeps the bracket [lo, hi] between the last accepted
  strain (no bond over) and the smallest rejected one, and tries the strain
  where the top bond's ratio, interpolated linearly between lo and hi,
  reaches 1 (aimed a quarter of d_eps_min below, and safeguarded so the
  bracket always shrinks).  It stops at the same place as the decade rule,
  a crossing less than d_eps_min above an accepted strain, in typically two
  or three tries instead of ten to twenty.
"""

from __future__ import annotations

ONSETS = ("bracket", "decade")

# Relative slack when comparing strain steps: d_eps is divided by 10 in
# floating point, so 1e-3 / 10 / 10 must still count as equal to 1e-5.
STEP_SLACK = 1e-9


class DecadeRefinement:
    def __init__(self, base: float, minimum: float):
        self.base = base
        self.minimum = minimum
        self.d_eps = base

    def next_step(self, strain: float, ratio_at) -> float:
        return self.d_eps

    def may_refine(self, d_eps: float) -> bool:
        return d_eps > self.minimum * (1.0 + STEP_SLACK)

    def rejected(self, lo: float, hi: float, bond: int, ratio: float) -> None:
        self.d_eps /= 10.0

    def accepted(self, strain: float) -> None:
        pass

    def avalanche(self) -> None:
        self.d_eps = self.base


class Bracketing:
    def __init__(self, base: float, minimum: float):
        self.base = base
        self.minimum = minimum
        self.hi = None  # smallest strain known to put a bond over threshold
        self.bond = -1  # the top bond there, and its ratio
        self.ratio = 0.0

    def next_step(self, strain: float, ratio_at) -> float:
        """Step from the accepted strain ``strain``; ``ratio_at(bond)`` gives
        a bond's ratio in the current (accepted) state."""
        if self.hi is None:
            return self.base
        lo, hi, m = strain, self.hi, self.minimum
        width = hi - lo
        if width <= 2.0 * m:
            return m
        r_lo = ratio_at(self.bond)
        if self.ratio > r_lo and r_lo < 1.0:
            estimate = lo + width * (1.0 - r_lo) / (self.ratio - r_lo)
        else:
            estimate = lo + 0.5 * width
        target = estimate - 0.25 * m
        # keep the try strictly inside the bracket so it always shrinks
        target = min(max(target, lo + m, lo + 0.02 * width), hi - 0.5 * m, lo + 0.98 * width)
        return target - lo

    def may_refine(self, d_eps: float) -> bool:
        return d_eps > self.minimum * (1.0 + STEP_SLACK)

    def rejected(self, lo: float, hi: float, bond: int, ratio: float) -> None:
        self.hi, self.bond, self.ratio = hi, bond, ratio

    def accepted(self, strain: float) -> None:
        pass

    def avalanche(self) -> None:
        self.hi = None


def make_onset(name: str, base: float, minimum: float):
    return {"bracket": Bracketing, "decade": DecadeRefinement}[name](base, minimum)
