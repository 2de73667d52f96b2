"""Dilution and thresholds: from (parameters, seed) to a :class:`Network`.

All randomness of a run is drawn here, from one integer seed, through
independent child streams of ``numpy.random.SeedSequence(seed)``: stream 0
dilutes, stream 1 draws thresholds.  Changing the threshold distribution
therefore never changes which bonds are present.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field

import numpy as np

from ..errors import ParameterError
from ..lattice import build_lattice, canonical_lattice_name
from .network import BOUNDARIES, Network, bond_vectors_at_rest

DILUTIONS = ("bernoulli", "exact")
THRESHOLD_KINDS = ("constant", "uniform", "weibull")


@dataclass(frozen=True, kw_only=True)
class ThresholdSpec:
    """Rupture thresholds lambda_i (docs/model.md §1).

    ``kind="constant"``: every bond has ``value``.
    ``kind="uniform"``: lambda_i uniform on [``minimum``, ``maximum``].
    ``kind="weibull"``: lambda_i = ``scale`` * W with W Weibull-distributed of
    shape ``shape`` (P(lambda > x) = exp(-(x / scale)^shape)).
    A bond breaks when its strain (l - l0)/l0 exceeds lambda_i.
    """

    kind: str = "constant"
    value: float = 0.03
    minimum: float = 0.0
    maximum: float = 0.0
    shape: float = 0.0
    scale: float = 0.0

    def __post_init__(self):
        if self.kind not in THRESHOLD_KINDS:
            raise ParameterError("threshold", f"unknown kind {self.kind!r}; known: {THRESHOLD_KINDS}")
        if self.kind == "constant":
            if not (math.isfinite(self.value) and self.value > 0):
                raise ParameterError("threshold", f"lambda must be positive (got {self.value})")
        elif self.kind == "weibull":
            for name, v in (("shape", self.shape), ("scale", self.scale)):
                if not (math.isfinite(v) and v > 0):
                    raise ParameterError("threshold-weibull", f"{name} must be positive (got {v})")
        else:
            if not (math.isfinite(self.minimum) and self.minimum > 0):
                raise ParameterError("threshold-range", f"lambda_min must be positive (got {self.minimum})")
            if not (math.isfinite(self.maximum) and self.maximum >= self.minimum):
                raise ParameterError(
                    "threshold-range",
                    f"lambda_min must not exceed lambda_max (got {self.minimum} > {self.maximum})",
                )

    @classmethod
    def constant(cls, value: float) -> "ThresholdSpec":
        return cls(kind="constant", value=float(value))

    @classmethod
    def uniform(cls, minimum: float, maximum: float) -> "ThresholdSpec":
        return cls(kind="uniform", minimum=float(minimum), maximum=float(maximum))

    @classmethod
    def weibull(cls, shape: float, scale: float) -> "ThresholdSpec":
        return cls(kind="weibull", shape=float(shape), scale=float(scale))

    @property
    def mean(self) -> float:
        """The mean threshold <lambda> of the distribution."""
        if self.kind == "constant":
            return self.value
        if self.kind == "weibull":
            return self.scale * math.gamma(1.0 + 1.0 / self.shape)
        return 0.5 * (self.minimum + self.maximum)

    @property
    def label(self) -> str:
        """The distribution in the paper's symbols, for legends and tables."""
        if self.kind == "constant":
            return f"λ = {self.value:g}"
        if self.kind == "weibull":
            return f"λ ~ Weibull(k = {self.shape:g}, scale {self.scale:g})"
        return f"λ ∈ [{self.minimum:g}, {self.maximum:g}]"

    def draw(self, n: int, rng: np.random.Generator) -> np.ndarray:
        if self.kind == "constant":
            return np.full(n, self.value, dtype=np.float64)
        if self.kind == "weibull":
            return (self.scale * rng.weibull(self.shape, size=n)).astype(np.float64)
        return rng.uniform(self.minimum, self.maximum, size=n).astype(np.float64)

    def to_dict(self) -> dict:
        if self.kind == "constant":
            return {"kind": "constant", "value": self.value}
        if self.kind == "weibull":
            return {"kind": "weibull", "shape": self.shape, "scale": self.scale}
        return {"kind": "uniform", "minimum": self.minimum, "maximum": self.maximum}

    @classmethod
    def from_dict(cls, d: dict) -> "ThresholdSpec":
        return cls(**d)


@dataclass(frozen=True, kw_only=True)
class NetworkSpec:
    """Everything that defines a network: lattice, size, dilution, thresholds, seed.

    ``occupation`` is p, the probability that a lattice bond is present
    (``dilution="bernoulli"``, the paper's) or the kept fraction
    (``dilution="exact"``: exactly round(p * N_max) bonds are kept).
    """

    lattice: str = "triangular"
    size: int = 64
    occupation: float = 0.65
    dilution: str = "bernoulli"
    threshold: ThresholdSpec = field(default_factory=ThresholdSpec)
    boundary: str = "periodic"
    seed: int = 0

    def __post_init__(self):
        # validates the name; the run file records the canonical one ("SQ" -> "square")
        object.__setattr__(self, "lattice", canonical_lattice_name(self.lattice))
        p = self.occupation
        if not (isinstance(p, (int, float)) and math.isfinite(p) and 0.0 < p <= 1.0):
            raise ParameterError("occupation", f"p must be in (0, 1] (got {p})")
        if self.boundary not in BOUNDARIES:
            raise ParameterError("boundary", f"unknown boundary {self.boundary!r}; known: {', '.join(BOUNDARIES)}")
        if self.dilution not in DILUTIONS:
            raise ParameterError("dilution", f"unknown dilution {self.dilution!r}; known: {DILUTIONS}")
        if isinstance(self.seed, bool) or not isinstance(self.seed, (int, np.integer)) or self.seed < 0:
            raise ParameterError("seed", f"must be a non-negative integer (got {self.seed!r})")
        if not isinstance(self.threshold, ThresholdSpec):
            raise ParameterError("threshold", "must be a ThresholdSpec")

    def to_dict(self) -> dict:
        d = asdict(self)
        d["threshold"] = self.threshold.to_dict()
        return d

    @classmethod
    def from_dict(cls, d: dict) -> "NetworkSpec":
        d = dict(d)
        d["threshold"] = ThresholdSpec.from_dict(d["threshold"])
        return cls(**d)


def _streams(seed: int) -> tuple[np.random.Generator, np.random.Generator]:
    dilution_ss, threshold_ss = np.random.SeedSequence(int(seed)).spawn(2)
    return np.random.default_rng(dilution_ss), np.random.default_rng(threshold_ss)


def draw_thresholds(spec: ThresholdSpec, n: int, seed: int) -> np.ndarray:
    """The thresholds of ``n`` bonds for ``seed`` (threshold stream only)."""
    return spec.draw(n, _streams(seed)[1])


def build_network(spec: NetworkSpec) -> Network:
    """Build the diluted network defined by ``spec`` (a pure function of it).

    Rest lengths are the bond lengths of the undiluted lattice (1 up to
    rounding), computed from the positions exactly as for an imported
    network, so a network written out and read back is bit-identical.
    """
    lat = build_lattice(spec.lattice, spec.size)
    rng_dil, rng_thr = _streams(spec.seed)
    m = lat.n_bonds
    cut_axis = {"free-x": 0, "affine-walls": 1}.get(spec.boundary)
    possible = np.ones(m, dtype=bool) if cut_axis is None else lat.shifts[:, cut_axis] == 0
    n_possible = int(possible.sum())
    if spec.dilution == "bernoulli":
        # one draw per lattice bond, whatever the boundary
        keep = (rng_dil.random(m) < spec.occupation) & possible
    else:
        n_keep = int(round(spec.occupation * n_possible))
        keep = np.zeros(m, dtype=bool)
        keep[rng_dil.permutation(np.flatnonzero(possible))[:n_keep]] = True
    kept = np.flatnonzero(keep)
    bonds = np.ascontiguousarray(lat.bonds[kept])
    shifts = np.ascontiguousarray(lat.shifts[kept])
    rest = np.linalg.norm(bond_vectors_at_rest(lat.box, lat.positions, bonds, shifts), axis=1)
    threshold = spec.threshold.draw(kept.size, rng_thr)
    return Network(
        box=lat.box.copy(),
        positions=lat.positions.copy(),
        bonds=bonds,
        shifts=shifts,
        rest_length=np.ascontiguousarray(rest),
        threshold=threshold,
        lattice=lat.name,
        size=lat.size,
        z_max=lat.z_max,
        n_lattice_bonds=n_possible,
        boundary=spec.boundary,
        metadata={"lattice_bond_id": kept.astype(np.int64)},
    )
