"""The campaign spec (TOML) and its expansion into runs.

Example::

    [campaign]
    name = "fig1"
    seed = 2024                 # campaign seed
    output = "fig1-runs"        # folder, relative to the spec file

    [grid]
    lattice = ["triangular"]
    size = [16, 32, 64]
    configurations = [200, 100, 50]   # per size (or one number for all)
    occupation = [0.6, 0.65, 0.7]
    threshold = [0.03, 0.1]           # constant thresholds ...
    threshold_range = [[0.05, 0.15]]  # ... and/or uniform ranges
    threshold_weibull = [[3.0, 0.1]]  # ... and/or Weibull [shape, scale]
    f_rms = [1e-5]
    boundary = ["periodic"]
    loading = ["uniaxial"]
    dilution = "bernoulli"

    [protocol]                  # any ProtocolOptions field but loading and fire
    strain_step = 1e-3

    [fire]                      # any FireOptions field but f_rms
    dt_max = 0.4

    [checkpoint]
    every_breaks = 50
    every_minutes = 5

Seeds.  A run's seed derives from the campaign seed and the parameters that
define its network, (lattice, L, p, dilution, configuration index), through
``numpy.random.SeedSequence`` (:func:`run_seed`): adding sizes,
configurations or grid values later never changes an existing run's seed,
and runs that differ only in thresholds, F_RMS, protocol or boundary share
their networks (paired comparisons: a free-x network is the periodic one
with its x-crossing bonds cut).  The lattice enters by its canonical name,
so "TR" and "triangular" are one seed.

Ids.  A run's id (:func:`run_id`) is a hash of :data:`ID_SCHEMA` and every
field of its network spec and protocol options (FIRE's included), defaults
and all, under canonical names: a changed default gives new ids instead of
new physics behind old ones.  A netfrac that changes what an id covers
bumps :data:`ID_SCHEMA`; ``netfrac campaign migrate`` renames an existing
campaign folder's files to the current ids (:mod:`netfrac.campaign.migrate`).
Options added after schema 2 (``strain_minimizer``, ``backend``, ``newton_solver``) enter the
hash only when they differ from their default
(:meth:`netfrac.protocol.ProtocolOptions.to_dict` leaves them out there), so
adding them kept every id; the rule that comes with it: such a default may
never change without a new :data:`ID_SCHEMA`.
"""

from __future__ import annotations

import hashlib
import json
import tomllib
from dataclasses import dataclass, fields
from pathlib import Path

import numpy as np

from ..errors import ParameterError
from ..lattice import canonical_lattice_name, get_unit_cell
from ..minimize import FireOptions
from ..network import NetworkSpec, ThresholdSpec
from ..protocol import ProtocolOptions


class CampaignSpecError(ValueError):
    """A campaign spec is invalid; ``key`` names the offending entry."""

    def __init__(self, key: str, message: str):
        self.key = key
        super().__init__(f"{key}: {message}")


_SECTIONS = {
    "campaign": {"name", "seed", "output"},
    "grid": {"lattice", "size", "configurations", "occupation", "threshold", "threshold_range", "threshold_weibull",
             "f_rms", "boundary", "loading", "dilution"},
    "protocol": {f.name for f in fields(ProtocolOptions)} - {"fire", "loading"},
    "fire": {f.name for f in fields(FireOptions)} - {"f_rms"},
    "checkpoint": {"every_breaks", "every_minutes"},
}


def _did_you_mean(word: str, known) -> str:
    """"; did you mean 'x'?" for the known name nearest to ``word``
    (:func:`difflib.get_close_matches`), or "" when none is near."""
    import difflib

    near = difflib.get_close_matches(word, sorted(known), n=1)
    return f"; did you mean {near[0]!r}?" if near else ""


def _unknown_key_hint(section: str, key: str) -> str:
    """What follows "unknown key" for ``[section] key``: where the key
    belongs if another section has it, else the nearest key of the section,
    else the section's keys."""
    if key in _SECTIONS:
        return f"; [{key}] is a section of its own"
    home = [s for s, keys in _SECTIONS.items() if key in keys]
    if home:
        return f"; it is a [{home[0]}] key"
    return _did_you_mean(key, _SECTIONS[section]) or f"; known: {', '.join(sorted(_SECTIONS[section]))}"


@dataclass(frozen=True)
class RunTask:
    """One run of a campaign."""

    id: str
    spec: NetworkSpec
    options: ProtocolOptions
    configuration: int

    @property
    def size(self) -> int:
        return self.spec.size


@dataclass(frozen=True)
class CampaignSpec:
    name: str
    seed: int
    output: Path
    lattices: tuple
    sizes: tuple
    configurations: tuple
    occupations: tuple
    thresholds: tuple
    f_rms: tuple
    boundaries: tuple
    loadings: tuple
    dilution: str
    protocol: dict
    fire: dict
    checkpoint_every_breaks: int | None
    checkpoint_every_minutes: float | None
    source_text: str = ""


def _list(grid, key, kind, default=None):
    if key not in grid:
        if default is None:
            raise CampaignSpecError(f"grid.{key}", "missing")
        return default
    v = grid[key]
    if not isinstance(v, list):
        v = [v]
    if not v:
        raise CampaignSpecError(f"grid.{key}", "empty: the grid needs at least one value")
    for x in v:
        ok = isinstance(x, kind) and not isinstance(x, bool) if kind is not bool else isinstance(x, bool)
        if kind is float and isinstance(x, int) and not isinstance(x, bool):
            ok = True
        if not ok:
            raise CampaignSpecError(f"grid.{key}", f"expected {kind.__name__} values (got {x!r})")
    out = tuple(float(x) if kind is float else x for x in v)
    if key == "lattice":
        try:
            out = tuple(canonical_lattice_name(x) for x in out)
        except ParameterError as exc:
            raise CampaignSpecError("grid.lattice", str(exc)) from None
    seen = set()
    for x in out:
        if x in seen:
            # two tasks with one id would run at once on the same files
            raise CampaignSpecError(f"grid.{key}", f"value {x!r} is given twice")
        seen.add(x)
    return out


def parse_spec(text: str, base: Path = Path(".")) -> CampaignSpec:
    """Parse and validate a campaign spec (TOML text)."""
    try:
        doc = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise CampaignSpecError("toml", str(exc)) from None
    for section, body in doc.items():
        if section not in _SECTIONS:
            raise CampaignSpecError(section, "unknown section" + (
                _did_you_mean(section, _SECTIONS) or f"; known: {', '.join(sorted(_SECTIONS))}"))
        if not isinstance(body, dict):
            raise CampaignSpecError(section, "must be a table")
        for key in body:
            if key not in _SECTIONS[section]:
                raise CampaignSpecError(f"{section}.{key}", f"unknown key{_unknown_key_hint(section, key)}")
    camp = doc.get("campaign", {})
    grid = doc.get("grid")
    if not grid:
        raise CampaignSpecError("grid", "missing or empty")
    seed = camp.get("seed", 0)
    if not isinstance(seed, int) or isinstance(seed, bool) or seed < 0:
        raise CampaignSpecError("campaign.seed", f"must be a non-negative integer (got {seed!r})")
    name = camp.get("name", "campaign")
    if not isinstance(name, str):
        raise CampaignSpecError("campaign.name", "must be a string")
    output = camp.get("output", name)
    if not isinstance(output, str) or not output:
        raise CampaignSpecError("campaign.output", "must be a folder name")

    sizes = _list(grid, "size", int)
    conf = grid.get("configurations")
    if conf is None:
        raise CampaignSpecError("grid.configurations", "missing")
    conf = tuple(conf) if isinstance(conf, list) else (conf,) * len(sizes)
    if len(conf) != len(sizes):
        raise CampaignSpecError("grid.configurations", f"needs one count per size ({len(sizes)}), got {len(conf)}")
    for c in conf:
        if not isinstance(c, int) or isinstance(c, bool) or c < 1:
            raise CampaignSpecError("grid.configurations", f"counts must be positive integers (got {c!r})")
    if len(set(sizes)) != len(sizes):
        raise CampaignSpecError("grid.size", "sizes must be distinct")

    thresholds = []
    if "threshold" in grid:
        thresholds += [("threshold", ThresholdSpec.constant, (v,)) for v in _list(grid, "threshold", float)]
    for key, make, what in (("threshold_range", ThresholdSpec.uniform, "[min, max]"),
                            ("threshold_weibull", ThresholdSpec.weibull, "[shape, scale]")):
        if key not in grid:
            continue
        pairs = grid[key]
        if not isinstance(pairs, list) or not pairs:
            raise CampaignSpecError(f"grid.{key}", f"must be a non-empty list of {what} pairs")
        for pair in pairs:
            if not (isinstance(pair, list) and len(pair) == 2
                    and all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in pair)):
                raise CampaignSpecError(f"grid.{key}", f"each entry must be {what} (got {pair!r})")
            thresholds.append((key, make, tuple(float(x) for x in pair)))
    if not thresholds:
        thresholds = [("threshold", ThresholdSpec.constant, (0.03,))]
    thr_specs = []
    for key, make, args in thresholds:
        try:
            thr_specs.append(make(*args))
        except ParameterError as exc:
            raise CampaignSpecError(f"grid.{key}", str(exc)) from None

    if len(set(thr_specs)) != len(thr_specs):
        raise CampaignSpecError("grid.threshold", "a threshold distribution is given twice")
    dilution = grid.get("dilution", "bernoulli")
    if not isinstance(dilution, str):
        raise CampaignSpecError("grid.dilution", "must be a string")
    protocol = dict(doc.get("protocol", {}))
    fire = dict(doc.get("fire", {}))
    ck = doc.get("checkpoint", {})
    every_breaks = ck.get("every_breaks", 50)
    every_minutes = ck.get("every_minutes", 5.0)
    if not isinstance(every_breaks, int) or every_breaks < 0:
        raise CampaignSpecError("checkpoint.every_breaks", "must be a non-negative integer")
    if not isinstance(every_minutes, (int, float)) or every_minutes < 0:
        raise CampaignSpecError("checkpoint.every_minutes", "must be >= 0")
    spec = CampaignSpec(
        name=name,
        seed=seed,
        output=(base / output),
        lattices=_list(grid, "lattice", str, ("triangular",)),
        sizes=sizes,
        configurations=conf,
        occupations=_list(grid, "occupation", float),
        thresholds=tuple(thr_specs),
        f_rms=_list(grid, "f_rms", float, (1e-5,)),
        boundaries=_list(grid, "boundary", str, ("periodic",)),
        loadings=_list(grid, "loading", str, ("uniaxial",)),
        dilution=dilution,
        protocol=protocol,
        fire=fire,
        checkpoint_every_breaks=every_breaks or None,
        checkpoint_every_minutes=float(every_minutes) or None,
        source_text=text,
    )
    plan(spec)  # validates every value through the API's own dataclasses
    return spec


def load_spec(path) -> CampaignSpec:
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as exc:
        raise CampaignSpecError("spec", f"cannot read {path} ({exc.__class__.__name__})") from None
    return parse_spec(text, base=path.parent)


#: Version of what a run id hashes (see the module docstring).  1: the
#: non-default fields only (netfrac before the schema existed); 2: every
#: field, with this version.
ID_SCHEMA = 2


def run_seed(campaign_seed: int, lattice: str, size: int, occupation: float, dilution: str,
             configuration: int) -> int:
    """The seed of one configuration: a pure function of the campaign seed and
    the parameters that define the network (see the module docstring)."""
    # the fifth slot once held the boundary; fixed, so that seeds made before
    # the boundary left the key are unchanged (they were all periodic)
    key = json.dumps([canonical_lattice_name(lattice), int(size), float(occupation).hex(), dilution, "periodic",
                      int(configuration)])
    words = np.frombuffer(hashlib.sha256(key.encode()).digest()[:16], dtype=np.uint32)
    state = np.random.SeedSequence([int(campaign_seed), *map(int, words)]).generate_state(2, np.uint32)
    return int(state[0]) << 31 | int(state[1]) >> 1


def run_id(spec: NetworkSpec, options: ProtocolOptions) -> str:
    """Hash of the canonical parameters of a run (16 hex digits): every field
    of ``spec`` and ``options`` and :data:`ID_SCHEMA`."""
    canonical = json.dumps({"schema": ID_SCHEMA, "network": spec.to_dict(), "protocol": options.to_dict()},
                           sort_keys=True)
    return hashlib.sha256(canonical.encode()).hexdigest()[:16]


def protocol_id(options: ProtocolOptions) -> str:
    """Hash of every protocol and FIRE option but the loading and F_RMS
    (12 hex digits).  Ensembles are grouped by it and by the loading and
    F_RMS columns, so runs made under different options are never pooled,
    while a sweep of F_RMS still reads as one series."""
    return protocol_id_of(options.to_dict())


def protocol_id_of(options: dict) -> str:
    """:func:`protocol_id` of options given as the dict a run file stores."""
    rest = {k: v for k, v in options.items() if k not in ("loading", "fire")}
    rest["fire"] = {k: v for k, v in options["fire"].items() if k != "f_rms"}
    canonical = json.dumps({"schema": ID_SCHEMA, "protocol": rest}, sort_keys=True)
    return hashlib.sha256(canonical.encode()).hexdigest()[:12]


def _non_default(obj) -> dict:
    out = {}
    for f in fields(obj):
        v = getattr(obj, f.name)
        if f.name == "fire":
            sub = _non_default(v)
            if sub:
                out["fire"] = sub
            continue
        if f.name == "threshold":
            out["threshold"] = v.to_dict()
            continue
        if v != f.default or f.name in ("lattice", "size", "occupation", "seed"):
            out[f.name] = v
    return out


def run_id_v1(spec: NetworkSpec, options: ProtocolOptions) -> str:
    """The id of schema 1 (non-default fields only), for migrating old
    campaign folders; never used for new runs."""
    canonical = json.dumps({"network": _non_default(spec), "protocol": _non_default(options)}, sort_keys=True)
    return hashlib.sha256(canonical.encode()).hexdigest()[:16]


def plan(spec: CampaignSpec) -> list[RunTask]:
    """Every run of the campaign, largest L first."""
    tasks = []
    for lattice in spec.lattices:
        for size, n_conf in zip(spec.sizes, spec.configurations):
            for p in spec.occupations:
                for boundary in spec.boundaries:
                    for c in range(n_conf):
                        seed = run_seed(spec.seed, lattice, size, p, spec.dilution, c)
                        for thr in spec.thresholds:
                            for f_rms in spec.f_rms:
                                for loading in spec.loadings:
                                    tasks.append(_task(spec, lattice, size, p, boundary, thr, f_rms, loading, seed, c))
    tasks.sort(key=lambda t: -t.size)
    ids = [t.id for t in tasks]
    if len(set(ids)) != len(ids):  # a safety net behind the duplicate checks of parse_spec
        raise CampaignSpecError("grid", "two runs of the grid have the same parameters")
    return tasks


def _task(spec, lattice, size, p, boundary, thr, f_rms, loading, seed, c) -> RunTask:
    try:
        net = NetworkSpec(lattice=lattice, size=size, occupation=p, dilution=spec.dilution,
                          threshold=thr, boundary=boundary, seed=seed)
        msg = get_unit_cell(net.lattice).size_rule(size)
        if msg:
            raise ParameterError("size", f"L {msg} for {net.lattice}")
    except ParameterError as exc:
        raise CampaignSpecError(f"grid.{_GRID_KEY.get(exc.parameter, exc.parameter)}", str(exc)) from None
    try:
        fire = FireOptions(**{**spec.fire, "f_rms": f_rms})
        options = ProtocolOptions(**spec.protocol, loading=loading, fire=fire)
    except ParameterError as exc:
        section = "fire" if exc.parameter.replace("-", "_") in _SECTIONS["fire"] else "protocol"
        if exc.parameter in ("f-rms", "loading"):
            section = "grid"
        raise CampaignSpecError(f"{section}.{exc.parameter.replace('-', '_')}", str(exc)) from None
    except TypeError as exc:
        raise CampaignSpecError("protocol", str(exc)) from None
    return RunTask(id=run_id(net, options), spec=net, options=options, configuration=c)


_GRID_KEY = {"occupation": "occupation", "size": "size", "lattice": "lattice", "boundary": "boundary",
             "dilution": "dilution"}
