"""How the protocol picks the next strain step, and so where it locates the
onset of each avalanche (docs/model.md §5, steps 3-4).

Both strategies share the contract: the strain never jumps over an onset by
more than d_eps_min when a step must be refined (two or more bonds over
threshold, or the top one over by more than ``max_overshoot``).

- :class:`DecadeRefinement` is docs/model.md §5 literally: undo the step and divide
  d_eps by 10, never below d_eps_min (the last division is clamped to
  d_eps_min when base / d_eps_min is not a power of 10); a refined step stays
  refined until the next break, so the onset is approached from below
  without repeating failed base-size tries.
- :class:`Bracketing` keeps the bracket [lo, hi] between the last accepted
  strain (no bond over) and the smallest rejected one, and tries the strain
  where the top bond's ratio, interpolated linearly between lo and hi,
  reaches 1 (aimed a quarter of d_eps_min below, and safeguarded so the
  bracket always shrinks).  It stops at the same place as the decade rule,
  a crossing less than d_eps_min above an accepted strain, in typically two
  or three tries instead of ten to twenty.  A bracket the accepted strain
  has reached or passed without a break (the rejected try's crossing did not
  recur on the way up, e.g. a relaxation that ended in a slightly different
  minimum) is stale: it is dropped and the step returns to the base, since
  nothing is known to cross ahead any more; the next crossing is bracketed
  afresh, so the onset is still located to within d_eps_min.
"""

from __future__ import annotations

ONSETS = ("bracket", "decade")

# Relative slack when comparing strain steps: d_eps is divided by 10 in
# floating point, so 1e-3 / 10 / 10 must still count as equal to 1e-5.
STEP_SLACK = 1e-9


class _Onset:
    """Common part: ``state`` is a plain dict (JSON-able) holding all the
    locator remembers, so that a checkpoint can store it."""

    def __init__(self, base: float, minimum: float):
        self.base = base
        self.minimum = minimum
        self.state = self.initial_state()

    def may_refine(self, d_eps: float) -> bool:
        return d_eps > self.minimum * (1.0 + STEP_SLACK)


class DecadeRefinement(_Onset):
    def initial_state(self) -> dict:
        return {"d_eps": self.base}

    def next_step(self, strain: float, ratio_at) -> float:
        return self.state["d_eps"]

    def rejected(self, lo: float, hi: float, bond: int, ratio: float) -> None:
        self.state["d_eps"] = max(self.state["d_eps"] / 10.0, self.minimum)

    def avalanche(self) -> None:
        self.state["d_eps"] = self.base


class Bracketing(_Onset):
    def initial_state(self) -> dict:
        # hi: smallest strain known to put a bond over threshold (None: none
        # known since the last avalanche); bond, ratio: the top bond there
        return {"hi": None, "bond": -1, "ratio": 0.0}

    def next_step(self, strain: float, ratio_at) -> float:
        """Step from the accepted strain ``strain``; ``ratio_at(bond)`` gives
        a bond's ratio in the current (accepted) state."""
        st = self.state
        if st["hi"] is not None and strain >= st["hi"]:
            # stale: the strain reached the rejected try's strain without a
            # break, so the bracket no longer holds an onset; without this the
            # step would stay at d_eps_min (width <= 0) until the next break
            st.update(self.initial_state())
        if st["hi"] is None:
            return self.base
        lo, hi, m = strain, st["hi"], self.minimum
        width = hi - lo
        if width <= 2.0 * m:
            return m
        r_lo = ratio_at(st["bond"])
        if st["ratio"] > r_lo and r_lo < 1.0:
            estimate = lo + width * (1.0 - r_lo) / (st["ratio"] - r_lo)
        else:
            estimate = lo + 0.5 * width
        target = estimate - 0.25 * m
        # keep the try strictly inside the bracket so it always shrinks
        target = min(max(target, lo + m, lo + 0.02 * width), hi - 0.5 * m, lo + 0.98 * width)
        return target - lo

    def rejected(self, lo: float, hi: float, bond: int, ratio: float) -> None:
        self.state.update(hi=float(hi), bond=int(bond), ratio=float(ratio))

    def avalanche(self) -> None:
        self.state["hi"] = None


def make_onset(name: str, base: float, minimum: float):
    return {"bracket": Bracketing, "decade": DecadeRefinement}[name](base, minimum)
