"""``netfrac`` command line.  Heavy modules are imported inside the commands,
so ``netfrac --help`` is instant.  Bad input exits with status 2 and one line
naming the parameter."""

from __future__ import annotations

import json
import math
import os
import sys
from pathlib import Path

import click


class _Exit2(click.ClickException):
    exit_code = 2

    def show(self, file=None):
        click.echo(f"error: {self.message}", err=True)


def _fail(exc: Exception):
    from ..errors import ParameterError

    if isinstance(exc, ParameterError):
        raise _Exit2(f"--{exc}") from None
    raise _Exit2(str(exc)) from None


@click.group(context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(package_name="netfrac")
def main():
    """Athermal quasi-static fracture of disordered elastic spring networks."""


class _FloatOrAuto(click.ParamType):
    """A number, or "auto" (resolved by the API: :func:`netfrac.minimize.fire.fire_options_for`)."""

    name = "float|auto"

    def convert(self, value, param, ctx):
        if isinstance(value, str) and value.strip().lower() == "auto":
            return "auto"
        try:
            return float(value)
        except (TypeError, ValueError):
            self.fail(f"must be a number or 'auto' (got {value!r})", param, ctx)


#: Option types that differ from the field's own type.
_FIELD_TYPES = {"dt_max": _FloatOrAuto()}

#: Older option names that still work: more names for a field's own option
#: (" /--NAME": a name that turns a flag off).
_FIELD_ALIASES = {"refine": [" /--fixed-step"], "variant": ["--fire-variant"]}


def _option_fields():
    """(field, type) of every ProtocolOptions and FireOptions field that
    becomes an option (``fire``, the nested FireOptions, is expanded)."""
    import dataclasses
    import typing

    from ..minimize import FireOptions
    from ..protocol import ProtocolOptions

    out = []
    for cls in (ProtocolOptions, FireOptions):
        hints = typing.get_type_hints(cls)
        for f in dataclasses.fields(cls):
            kind = hints[f.name]
            if dataclasses.is_dataclass(kind):
                continue
            args = [a for a in typing.get_args(kind) if a is not type(None)]
            out.append((f, args[0] if args else kind))
    return out


def _field_option(f, kind) -> click.Option:
    """The option of one ProtocolOptions / FireOptions field: --NAME (the
    field's name with dashes), its help text and choices from the field's
    metadata, its default the field's default."""
    dashed = f.name.replace("_", "-")
    meta = f.metadata
    help_text = meta.get("help", "")
    default = f.default
    if kind is bool:
        return click.Option([f.name, f"--{dashed}/--no-{dashed}", *_FIELD_ALIASES.get(f.name, [])],
                            default=default, show_default=True, help=help_text)
    if "choices" in meta:
        choices = tuple(meta["choices"])
        back = {str(c): c for c in choices}
        return click.Option([f.name, f"--{dashed}", *_FIELD_ALIASES.get(f.name, [])],
                            type=click.Choice(list(back)), default=None if default is None else str(default),
                            show_default=True, help=help_text,
                            callback=lambda ctx, param, v: None if v is None else back[v])
    click_type = _FIELD_TYPES.get(f.name, {int: click.INT, float: click.FLOAT}.get(kind, click.STRING))
    return click.Option([f.name, f"--{dashed}", *_FIELD_ALIASES.get(f.name, [])], type=click_type,
                        default=default, show_default=default is not None, help=help_text)


def _network_options() -> list:
    from ..lattice.unitcell import LATTICE_ALIASES, LATTICES
    from ..network.network import BOUNDARIES
    from ..network.spec import DILUTIONS

    lattices = [*LATTICES, *(a.upper() for a in LATTICE_ALIASES)]
    option = click.Option
    return [
        option(["lattice", "--lattice"], type=click.Choice(lattices, case_sensitive=False), default="triangular",
               show_default=True, help="Lattice, by name or alias, any case (netfrac lattices lists them)."),
        option(["size", "-L", "--size"], type=int, default=64, show_default=True,
               help="Linear size L (nodes per row)."),
        option(["occupation", "-p", "--occupation"], type=float, default=0.65, show_default=True,
               help="Bond occupation probability p."),
        option(["dilution", "--dilution"], type=click.Choice(DILUTIONS), default="bernoulli", show_default=True,
               help="bernoulli: each lattice bond kept with probability p (the paper's); exact: exactly "
                    "round(p N_max) bonds kept."),
        option(["threshold", "--threshold"], type=float, default=None,
               help="Rupture threshold lambda for all bonds [default: 0.03]."),
        option(["threshold_range", "--threshold-range"], type=float, nargs=2, default=None, metavar="MIN MAX",
               help="Thresholds uniform on [MIN, MAX]."),
        option(["threshold_weibull", "--threshold-weibull"], type=float, nargs=2, default=None,
               metavar="SHAPE SCALE", help="Weibull thresholds of this shape and scale."),
        option(["boundary", "--boundary"], type=click.Choice(BOUNDARIES), default="periodic", show_default=True,
               help="periodic (box x fixed), free-x (no bond crosses x), constant-area (L_x = L_x0 / (1 + eps)), "
                    "affine-walls (y not periodic; the bottom and top rows move affinely)."),
        option(["seed", "--seed"], type=int, default=0, show_default=True,
               help="Seed of the dilution and the thresholds: a run is a pure function of its parameters and "
                    "this."),
        option(["network_file", "--network"], type=click.Path(dir_okay=False), default=None,
               help="Take the network from a LAMMPS data file (periodic; no lattice, L or p)."),
    ]


def _run_options() -> list:
    """The options of ``netfrac run`` that need netfrac's modules: the
    network's, then one per ProtocolOptions and FireOptions field (generated,
    so that the CLI, the API and the campaign keys cannot diverge), and the
    older names that still work."""
    opts = _network_options()
    for f, kind in _option_fields():
        opts.append(_field_option(f, kind))
        if f.name == "max_force_criterion":
            opts.append(click.Option(
                ["force_criterion", "--force-criterion"], type=click.Choice(["both", "rms"]), default=None,
                help="Older form of --max-force-criterion (both) / --no-max-force-criterion (rms)."))
    return opts


class _RunCommand(click.Command):
    """``netfrac run``.  Its options that need netfrac's modules
    (:func:`_run_options`) are made the first time ``params`` is read, so
    that ``netfrac --help`` imports none of them.  Bad input, a value click
    rejects included, is one line naming the option, exit status 2."""

    def __init__(self, *args, **kw):
        self._made = None
        super().__init__(*args, **kw)

    @property
    def params(self):
        if self._made is None:
            self._made = [*_run_options(), *self._declared]
        return self._made

    @params.setter
    def params(self, value):
        self._declared, self._made = list(value), None

    def make_context(self, info_name, args, parent=None, **extra):
        try:
            return super().make_context(info_name, args, parent=parent, **extra)
        except click.BadParameter as exc:
            opts = exc.param.opts if exc.param is not None else []
            name = next((o for o in opts if o.startswith("--")), exc.param_hint or "run")
            raise _Exit2(f"{name}: {exc.message}") from None
        except click.UsageError as exc:
            raise _Exit2(f"{exc.format_message()} (netfrac run --help lists the options)") from None


@main.command(cls=_RunCommand, short_help="Run one simulation to failure.")
@click.option("-o", "--output", type=click.Path(dir_okay=False), default="run.h5", show_default=True,
              help="The run file (HDF5); the pictures go next to it (run_stress_strain.png and run_network.png "
                   "for run.h5).")
@click.option("--checkpoint-every-breaks", type=int, default=50, show_default=True,
              help="Checkpoint (OUTPUT.ckpt) after this many more breaks; 0: never by count.")
@click.option("--checkpoint-every-minutes", type=float, default=5.0, show_default=True,
              help="Checkpoint after this many minutes; 0: never by time.")
@click.option("--resume", "resume_file", type=click.Path(dir_okay=False), default=None,
              help="Continue the run whose output (or .ckpt) file this is; other run options are ignored.")
@click.option("--force", is_flag=True,
              help="Start over even if OUTPUT has a checkpoint of an unfinished run (deletes the checkpoint).")
@click.option("--no-plot", is_flag=True, help="Do not write the pictures.")
@click.option("-q", "--quiet", is_flag=True, help="No progress display.")
def run(**kw):
    """Run one simulation to failure and write its run file and pictures.

    Every ProtocolOptions and FireOptions field is an option of the same
    name (--NAME, dashes for underscores); an option not given keeps
    the field's default.  Ctrl-C (SIGINT) or SIGTERM stops the run at its
    next safe point with a checkpoint, exit status 130 or 143; `netfrac run
    --resume OUTPUT` continues it.  A second Ctrl-C aborts at once.  A size
    whose estimated memory exceeds the machine's available memory is
    refused."""
    from click.core import ParameterSource

    from ..errors import ParameterError, RunFileError

    ctx = click.get_current_context()
    given = {name for name in kw if ctx.get_parameter_source(name) is not ParameterSource.DEFAULT}
    stop = _StopOnSignal()
    try:
        with stop:
            _run(kw, given, stop=stop)
    except (ParameterError, RunFileError) as exc:
        _fail(exc)
    except KeyboardInterrupt:  # a second signal, or one before the handlers were in place
        raise _Stopped(_aborted_message(stop.output, stop.finished), stop.exit_code) from None


class _Stopped(click.ClickException):
    """A run stopped by a signal: one line on stderr, exit status 128 + signal."""

    def __init__(self, message: str, exit_code: int):
        super().__init__(message)
        self.exit_code = exit_code

    def show(self, file=None):
        click.echo(self.message, err=True)


class _StopOnSignal:
    """The ``should_stop`` of a CLI run: the first SIGINT or SIGTERM asks the
    run to stop at its next safe point (where it writes a checkpoint); a
    second one raises KeyboardInterrupt at once.  The handlers are installed
    for the ``with`` block (in the main thread only: Python allows no
    other) and the previous ones put back after it."""

    def __init__(self):
        self.signum = None  # the first signal
        self.aborted_by = None  # the second
        self.output = None  # the run file, once known (for the messages)
        self.finished = False  # the run file is written
        self.newline = False  # a progress bar may hold the line
        self._previous = {}

    def __enter__(self):
        import signal
        import threading

        if threading.current_thread() is threading.main_thread():
            for s in (signal.SIGINT, signal.SIGTERM):
                self._previous[s] = signal.signal(s, self._handle)
        return self

    def __exit__(self, *exc):
        import signal

        for s, handler in self._previous.items():
            signal.signal(s, handler)
        self._previous.clear()
        return False

    def _handle(self, signum, frame):
        if self.signum is not None:
            self.aborted_by = signum
            raise KeyboardInterrupt
        self.signum = signum
        self._say("stopping at the next safe point to write a checkpoint (interrupt again to abort at once)")

    def _say(self, msg):
        # straight to the file descriptor: a signal handler may run in the
        # middle of a buffered write to stderr (the progress bar's), where
        # another write through the buffer would raise "reentrant call"
        text = ("\n" if self.newline else "") + msg + "\n"
        try:
            os.write(sys.stderr.fileno(), text.encode())
        except (AttributeError, OSError, ValueError):  # no file descriptor (a test runner's stream)
            click.echo(msg, err=True)

    def __call__(self) -> bool:
        return self.signum is not None

    @property
    def exit_code(self) -> int:
        import signal

        return 128 + int(self.aborted_by or self.signum or signal.SIGINT)


def _resume_command(out) -> str:
    import shlex

    return f"netfrac run --resume {shlex.quote(str(out))}"


def _interrupted(stop, out, written) -> _Stopped:
    """The exception for a run stopped at a safe point (RunInterrupted)."""
    if written is None:
        msg = "interrupted: no checkpoint written (checkpointing is off)"
    else:
        msg = f"interrupted: checkpoint written to {written}; continue with: {_resume_command(out)}"
    return _Stopped(msg, stop.exit_code)


def _aborted_message(out, finished) -> str:
    from ..io import checkpoint_path

    if out is not None and finished:
        return f"aborted: the run had finished; wrote {out}"
    if out is not None and checkpoint_path(out).is_file():
        return (f"aborted: the checkpoint {checkpoint_path(out)} of an earlier safe point is kept; "
                f"continue with: {_resume_command(out)}")
    return "aborted: no checkpoint written; nothing to resume"


def _option_values(kw: dict, given: set) -> tuple[dict, dict]:
    """The ProtocolOptions and FireOptions values given on the command line,
    by field name (a field not given keeps the dataclass's default); the
    older --force-criterion sets max_force_criterion."""
    from ..errors import ParameterError

    protocol, fire = {}, {}
    fire_names = _fire_field_names()
    for f, _ in _option_fields():
        if f.name in given:
            (fire if f.name in fire_names else protocol)[f.name] = kw[f.name]
    if "force_criterion" in given:
        value = kw["force_criterion"] == "both"
        if fire.get("max_force_criterion", value) != value:
            raise ParameterError("force-criterion", "contradicts --max-force-criterion / --no-max-force-criterion")
        fire["max_force_criterion"] = value
    return protocol, fire


def _fire_field_names() -> set:
    import dataclasses

    from ..minimize import FireOptions

    return {f.name for f in dataclasses.fields(FireOptions)}


#: The compiled kernels every run calls (module, function): the first run
#: compiles them (seconds), later ones load them from Numba's disk cache.
_RUN_KERNELS = (
    ("netfrac.mechanics._kernels", "add_forces"),
    ("netfrac.mechanics._kernels", "energy"),
    ("netfrac.mechanics._kernels", "virial_sum"),
    ("netfrac.mechanics._kernels", "max_ratio"),
    ("netfrac.minimize._fire", "fire_relax"),
    ("netfrac.protocol._connectivity", "wraps"),
    ("netfrac.protocol._connectivity", "rejoined"),
)

#: None: look for the kernels' cache index files where Numba keeps them; a
#: folder: look there instead (by file name; the tests point it at an empty one).
_KERNEL_CACHE_DIR = None


def _kernels_cached() -> bool | None:
    """Whether Numba's disk cache holds every kernel of :data:`_RUN_KERNELS`
    (an index file that matches the kernel's source); None if that cannot be
    told (caching off, or a Numba whose cache internals differ).  Cheap: one
    small file read per kernel, no compilation."""
    import importlib

    try:
        for module, name in _RUN_KERNELS:
            cache_file = getattr(importlib.import_module(module), name)._cache._cache_file
            if _KERNEL_CACHE_DIR is not None:
                if not (Path(_KERNEL_CACHE_DIR) / Path(cache_file._index_path).name).is_file():
                    return False
            elif not cache_file._load_index():
                return False
    except Exception:  # noqa: BLE001 - only a hint is at stake
        return None
    return True


def _say_if_compiling(quiet: bool) -> None:
    if not quiet and _kernels_cached() is False:
        click.echo("compiling kernels (once; cached afterwards)...", err=True)


def _run(kw: dict, given: set, stop=None):
    """``netfrac run`` with its option values ``kw`` (``given``: the names
    given on the command line)."""
    from ..errors import ParameterError, RunInterrupted
    from ..io import read_lammps_data
    from ..minimize.fire import fire_options_for
    from ..network import NetworkSpec, ThresholdSpec
    from ..network.spec import draw_thresholds
    from ..protocol import ProtocolOptions
    from ..io import checkpoint_path
    from ..io.checkpoint import checkpoint_files
    from ..simulation import Checkpointing, resume, simulate

    quiet, no_plot, output = kw["quiet"], kw["no_plot"], kw["output"]
    threshold, threshold_range, threshold_weibull = kw["threshold"], kw["threshold_range"], kw["threshold_weibull"]
    checkpoint_every_breaks, checkpoint_every_minutes = kw["checkpoint_every_breaks"], kw["checkpoint_every_minutes"]
    network_file, seed = kw["network_file"], kw["seed"]
    stop = _StopOnSignal() if stop is None else stop
    stop.newline = not quiet

    def not_started():
        if stop():
            raise _Stopped("interrupted before the run started; nothing written", stop.exit_code)

    if checkpoint_every_breaks < 0 or checkpoint_every_minutes < 0:
        raise ParameterError("checkpoint-every-breaks", "checkpoint intervals must be >= 0")

    def checkpointing(out):
        return Checkpointing(
            path=checkpoint_path(out),
            every_breaks=checkpoint_every_breaks or None,
            every_seconds=checkpoint_every_minutes * 60 or None,
        )

    if kw["resume_file"] is not None:
        from ..errors import RunFileError

        src = Path(kw["resume_file"])
        ckpt = src if src.suffix == ".ckpt" else checkpoint_path(src)
        out = ckpt.with_suffix("") if src.suffix == ".ckpt" else src
        if not ckpt.is_file():
            raise RunFileError(f"{ckpt}: no checkpoint to resume from")
        stop.output = out
        not_started()
        _say_if_compiling(quiet)
        observers = [] if quiet else [_progress_observer()]
        try:
            result = resume(ckpt, observers=observers, checkpoint=checkpointing(out), should_stop=stop)
        except RunInterrupted as exc:
            raise _interrupted(stop, out, exc.checkpoint) from None
        finally:
            for obs in observers:
                obs.close()
        _finish(result, out, no_plot, stop)
        return

    if sum(x is not None for x in (threshold, threshold_range, threshold_weibull)) > 1:
        raise ParameterError("threshold", "give one of --threshold, --threshold-range, --threshold-weibull")
    if threshold_range:
        thr = ThresholdSpec.uniform(*threshold_range)
    elif threshold_weibull:
        thr = ThresholdSpec.weibull(*threshold_weibull)
    else:
        thr = ThresholdSpec.constant(0.03 if threshold is None else threshold)
    out = Path(output)
    if not out.parent.exists():
        raise ParameterError("output", f"folder {out.parent} does not exist")
    if checkpoint_path(out).is_file() and not kw["force"]:
        raise ParameterError(
            "output", f"{out} has a checkpoint of an unfinished run ({checkpoint_path(out)}); continue it with: "
                      f"{_resume_command(out)}, or pass --force to start over (deletes the checkpoint)")
    protocol_kw, fire_kw = _option_values(kw, given)

    def make_options(network=None):  # the one place the run's options are built
        return ProtocolOptions(**protocol_kw, fire=fire_options_for(network, **fire_kw))

    # bad values are refused before the network is built, unless --dt-max auto needs the network
    options = None if fire_kw.get("dt_max") == "auto" else make_options()
    if network_file is not None:
        import hashlib

        network = read_lammps_data(network_file, threshold=lambda n: draw_thresholds(thr, n, seed))
        source = {"kind": "lammps-data", "file": Path(network_file).name,
                  "sha256": hashlib.sha256(Path(network_file).read_bytes()).hexdigest(),
                  "threshold": thr.to_dict(), "threshold_seed": int(seed)}
        spec = None  # the network is the file's: no lattice, L or p of the CLI's
        if kw["boundary"] != "periodic":
            raise ParameterError("boundary", "an imported network is used as it is (periodic)")
    else:
        spec = NetworkSpec(lattice=kw["lattice"], size=kw["size"], occupation=kw["occupation"],
                           dilution=kw["dilution"], threshold=thr, boundary=kw["boundary"], seed=seed)
        from ..network import build_network
        from ..network.memory import check_run_memory

        # refuses an L whose network and run would not fit in the available memory
        check_run_memory(spec.lattice, spec.size, spec.occupation, active_region=kw["active_radius"] > 0,
                         pictures=not no_plot)
        network = build_network(spec)  # validates L before the run starts
        source = {"kind": "generated"}
    if options is None:  # --dt-max auto: derived from the network (fire_options_for)
        options = make_options(network)

    not_started()
    if kw["force"]:  # start over: an old checkpoint must not be mistaken for this run's
        for p in checkpoint_files(out):
            p.unlink(missing_ok=True)
    stop.output = out
    _say_if_compiling(quiet)
    observers = [] if quiet else [_progress_observer()]
    try:
        result = simulate(spec or NetworkSpec(), options, network=network, source=source, observers=observers,
                          checkpoint=checkpointing(out), should_stop=stop)
    except RunInterrupted as exc:
        raise _interrupted(stop, out, exc.checkpoint) from None
    finally:
        for obs in observers:
            obs.close()
    _finish(result, out, no_plot, stop)


def _finish(result, out, no_plot, stop=None):
    from ..io import write_run
    from ..io.checkpoint import checkpoint_files

    write_run(out, result)
    for p in checkpoint_files(out):  # the run file supersedes the checkpoint and its network file
        p.unlink(missing_ok=True)
    if stop is not None:
        stop.finished = True
    click.echo(f"wrote {out}")
    if stop is not None and stop():  # a signal after the run's last safe point: the run is written, stop here
        raise _Stopped(f"interrupted: the run had finished; wrote {out} (pictures not drawn: netfrac plot {out})",
                       stop.exit_code)
    if not no_plot:
        from ..analysis.plots import save_run_pictures

        for p in save_run_pictures(result, out.with_suffix("")):
            click.echo(f"wrote {p}")
    _print_summary(result)


class _progress_observer:
    """One status line on stderr, redrawn at most every 0.5 s: strain,
    stress, bonds broken so far, relaxations per second and the time
    elapsed.  There is no total: a run ends when the network fails, which
    is not known in advance."""

    def __init__(self):
        import time

        from tqdm import tqdm

        self._time = time.perf_counter
        self._interval = tqdm.format_interval
        self.t0 = self._time()
        self.first = None  # relaxations at the first record (a resumed run starts at its checkpoint's)
        self.bar = tqdm(file=sys.stderr, mininterval=0.5, bar_format="{desc}")
        self.last = 0

    def __call__(self, record, state):
        from ..protocol import EndRecord

        if isinstance(record, EndRecord):
            return
        if self.first is None:
            self.first = self.last = state.relaxations
        elapsed = self._time() - self.t0
        rate = (state.relaxations - self.first) / elapsed if elapsed > 0 else 0.0
        stress = getattr(record, "stress", getattr(record, "stress_after", float("nan")))
        self.bar.set_description_str(
            f"strain {state.strain:.5f}  stress {stress:.3g}  breaks {state.n_broken}  "
            f"{rate:.3g} relaxations/s  {self._interval(elapsed)} elapsed", refresh=False)
        self.bar.update(state.relaxations - self.last)
        self.last = state.relaxations

    def close(self):
        self.bar.close()


def _jsonable(v):
    if isinstance(v, float) and not math.isfinite(v):
        return None
    return v


def _summary_dict(result) -> dict:
    from ..observables import OBSERVABLE_NAMES

    d = {k: _jsonable(result.observables.get(k)) for k in OBSERVABLE_NAMES}
    d["parameters"] = result.parameters
    d["status"] = {"status": result.status, "reason": result.reason}
    d["seed"] = result.seed
    d["netfrac_version"] = result.version
    d["stress_convention"] = {"stored": "paper", "description": _conventions().describe("paper"),
                              "virial_factor": result.network.dim}
    d["timing"] = {k: _jsonable(v) for k, v in result.timing.items()}
    return d


def _print_summary(result):
    """The status and every observable: name, symbol, value, meaning
    (:data:`netfrac.observables.observables.OBSERVABLE_INFO`)."""
    from ..observables.observables import OBSERVABLE_INFO, OBSERVABLE_NAMES

    click.echo(f"status: {result.status} ({result.reason})")
    if result.parameters.get("protocol", {}).get("loading") == "shear":
        click.echo("  (a shear run: its strains are gamma and its stresses tau = sigma_xy)")
    for k in OBSERVABLE_NAMES:
        symbol, meaning = OBSERVABLE_INFO[k]
        v = result.observables.get(k)
        value = f"{v:.6g}" if isinstance(v, float) else f"{v}"
        click.echo(f"  {k:16s} {symbol:14s} {value:>11s}  {meaning}")
    t = result.timing
    if t:
        click.echo(f"  {'wall time':16s} {t.get('wall_seconds', float('nan')):.3g} s, "
                   f"{t.get('relaxations')} relaxations, {t.get('iterations')} FIRE iterations")


def _load(path):
    from ..errors import RunFileError
    from ..io import read_run

    try:
        return read_run(path)
    except RunFileError as exc:
        _fail(exc)


@main.command(short_help="Print a run's parameters, status and observables.")
@click.argument("run_file", type=click.Path(dir_okay=False))
@click.option("--json", "as_json", is_flag=True, help="One JSON object: observables, parameters, status.")
@click.option("--curve", is_flag=True, help="The per-step curve as CSV.")
@click.option("--events", is_flag=True, help="The per-break records as CSV.")
def show(run_file, as_json, curve, events):
    """Print a run's parameters, status and observables."""
    result = _load(run_file)
    if curve and events:
        raise _Exit2("--curve, --events: give one (each prints its own CSV table)")
    if curve or events:
        # stress_pre (before the avalanche) is in the curve, so that its maximum is sigma_c
        cols = (["strain", "stress_pre", "stress", "energy", "n_broken"], result.steps) if curve else (
            ["strain", "bond", "ratio", "stress_before", "stress_after", "iterations", "n_broken"], result.breaks)
        names, data = cols
        click.echo(f"# stresses in the {_conventions().describe('paper')}")
        click.echo(",".join(names))
        for row in zip(*(data[n] for n in names)):
            click.echo(",".join(repr(v.item()) for v in row))
        return
    if as_json:
        click.echo(json.dumps(_summary_dict(result), sort_keys=False))
        return
    p = result.parameters
    click.echo(f"run file: {run_file} (netfrac {result.version})")
    click.echo(f"network:  {json.dumps(p['network'])}")
    click.echo(f"source:   {json.dumps(p['source'])}")
    click.echo(f"protocol: {json.dumps(p['protocol'])}")
    click.echo(f"stress:   {_conventions().describe('paper')}; the virial convention is {result.network.dim} times this")
    _print_summary(result)


def _conventions():
    from ..mechanics import conventions

    return conventions


@main.command(short_help="Write a network state as LAMMPS data or GSD.")
@click.argument("run_file", type=click.Path(dir_okay=False))
@click.option("--format", "fmt", type=click.Choice(["lammps-data", "gsd"]), default="lammps-data", show_default=True,
              help="lammps-data: LAMMPS data file (atom_style bond, bond_style harmonic; its header lists the "
                   "input that loads it); gsd: HOOMD GSD for OVITO and freud.")
@click.option("--state", type=click.Choice(["initial", "final", "peak"]), default="initial", show_default=True,
              help="peak: the relaxed state of largest stress, exactly as the run had it.")
@click.option("--precision", type=click.Choice(["single", "double"]), default="single", show_default=True,
              help="GSD position precision.")
@click.option("-o", "--output", type=click.Path(dir_okay=False), default=None,
              help="[default: RUN_STATE.data or RUN_STATE.gsd]")
def export(run_file, fmt, state, precision, output):
    """Write a network state for LAMMPS or OVITO.

    lammps-data: a LAMMPS data file (atom_style bond) of the intact bonds with
    their rest lengths: Bond Coeffs for bond_style harmonic (K = 1/(2 r0), one
    bond type per distinct rest length), and in its header the input lines
    that load it.  LAMMPS's pe is netfrac's energy; its virial pressure is
    minus the stress in the virial convention, -d times the stored (paper's)
    stress.

    gsd: a HOOMD GSD frame for OVITO and freud: every bond, typed intact or
    broken, with per-bond strain, ratio, tension, break order and image.
    OVITO draws each bond at the minimum image of the wrapped positions,
    while netfrac follows the image it tracks (they differ only for a bond
    longer than half the box); particles/image lets OVITO's "Unwrap
    trajectories" give netfrac's positions."""
    from ..analysis.states import break_order, network_state

    result = _load(run_file)
    net = result.network
    st = network_state(result, state)
    suffix = ".gsd" if fmt == "gsd" else ".data"
    out = Path(output) if output else Path(run_file).with_name(f"{Path(run_file).stem}_{state}{suffix}")
    if not out.parent.exists():
        raise _Exit2(f"--output: folder {out.parent} does not exist")
    if fmt == "gsd":
        from ..io.gsd import write_gsd

        write_gsd(out, net, [st], precision=precision, bond_data={"break_order": break_order(result)})
    else:
        from ..io import write_lammps_data

        write_lammps_data(out, box=st.box, positions=st.positions, bonds=net.bonds[st.intact],
                          rest_length=net.rest_length[st.intact], shifts=net.shifts[st.intact],
                          title=f"netfrac {state} state of {Path(run_file).name} (strain {st.strain:.6g})")
    click.echo(f"wrote {out}")


@main.command(short_help="Draw a run's curve, network and damage map.")
@click.argument("run_file", type=click.Path(dir_okay=False))
@click.option("-o", "--output", type=click.Path(dir_okay=False), default=None, help="Stem of the picture files [default: RUN].")
@click.option("--state", type=click.Choice(["initial", "final", "peak"]), default="final", show_default=True,
              help="State of the network picture.")
@click.option("--format", "formats", type=click.Choice(["png", "pdf", "svg"]), multiple=True,
              help="Picture format (repeatable) [default: png].")
@click.option("--movie", is_flag=True, help="Also write RUN_movie.gif: the crack growing through the run "
              "(one frame per avalanche, drawn on the peak positions).")
@click.option("--frames", type=click.IntRange(min=2), default=100, show_default=True,
              help="Largest number of movie frames.")
@click.option("--fps", type=click.FloatRange(min=0, min_open=True), default=4.0, show_default=True,
              help="Movie frames per second.")
def plot(run_file, output, state, formats, movie, frames, fps):
    """Write the stress-strain curve, the network (colour and width by
    stretch over threshold, one scale for every state of the run), the
    post-mortem map of broken bonds (coloured by break order) and, with
    --movie, an animated GIF of the crack."""
    from ..analysis.plots import save_movie, save_run_pictures

    result = _load(run_file)
    stem = Path(output) if output else Path(run_file).with_suffix("")
    for p in save_run_pictures(result, stem, formats=formats or ("png",), state=state, postmortem=True):
        click.echo(f"wrote {p}")
    if movie:
        p = save_movie(result, stem.with_name(f"{stem.name}_movie.gif"), frames=frames, fps=fps)
        click.echo(f"wrote {p}")


@main.command(short_help="List the lattices: d, z_max, p_iso, sizes.")
@click.option("-L", "--size", type=int, default=64, show_default=True, help="Linear size L at which to count nodes and bonds.")
def lattices(size):
    """List the registered lattices: dimension, z_max, p_iso and the size at L."""
    from ..lattice.unitcell import LATTICE_ALIASES, LATTICES

    aliases = {}
    for alias, canonical in LATTICE_ALIASES.items():
        aliases.setdefault(canonical, []).append(alias.upper())
    # node and bond counts come from the unit cell: building an FCC lattice at
    # L = 64 (12 million bonds) just to count it would take seconds
    click.echo(f"{'lattice':12s} {'aliases':18s} {'d':>2s} {'z_max':>5s} {'p_iso':>7s} {'nodes':>12s} {'bonds':>12s}")
    for name, factory in LATTICES.items():
        uc = factory()
        head = f"{name:12s} {','.join(aliases.get(name, [])) or '-':18s} {uc.dim:2d} {uc.z_max:5d} {uc.p_iso:7.4f}"
        reason = uc.size_rule(size)
        if reason:
            click.echo(f"{head} invalid size: L {reason}")
        else:
            click.echo(f"{head} {uc.n_nodes(size):12d} {uc.n_bonds(size):12d}")


@main.group(short_help="Grids of runs: run, status, collect, migrate.")
def campaign():
    """Grids of runs: run (resumable), status, collect into Parquet."""


def _load_campaign(path):
    from ..campaign import CampaignSpecError, load_spec

    try:
        return load_spec(path)
    except CampaignSpecError as exc:
        raise _Exit2(str(exc)) from None


def _campaign_dir_spec(directory):
    d = Path(directory)
    if (d / "campaign.toml").is_file():
        spec = _load_campaign(d / "campaign.toml")
        # the folder given wins over the spec's relative output
        from dataclasses import replace

        return replace(spec, output=d)
    raise _Exit2(f"{d}: not a campaign folder (no campaign.toml)")


@campaign.command("run")
@click.argument("spec_file", type=click.Path(dir_okay=False))
@click.option("-j", "--workers", type=int, default=None, help="Local processes [default: all cores; 0: in this process].")
@click.option("--scheduler", default=None, metavar="ADDRESS", help="Submit to this Dask distributed scheduler.")
@click.option("--retry-failed", is_flag=True, help="Run the failed runs again.")
@click.option("-q", "--quiet", is_flag=True)
def campaign_run(spec_file, workers, scheduler, retry_failed, quiet):
    """Run every unfinished run of SPEC_FILE (TOML); safe to interrupt and restart.

    SIGINT (Ctrl-C) or SIGTERM stops it within seconds: no new run starts,
    runs in progress write a checkpoint, the exit status is 130 or 143, and
    the same command continues.  Several of these commands on one folder
    share its runs.  The exit status is 1 when runs failed."""
    import signal

    from ..campaign.runner import StopRequest, continue_command, run_campaign, stop_on_signals

    stop = StopRequest()
    with stop_on_signals(stop):  # from here on a signal stops the campaign cleanly
        spec = _load_campaign(spec_file)
        if workers is not None and workers < 0:
            raise _Exit2("--workers: must be >= 0")
        st = run_campaign(spec, workers=workers, scheduler=scheduler, retry_failed=retry_failed,
                          progress=not quiet, stop=stop)
    click.echo(f"{spec.output}: {st['done']} done, {st['failed']} failed, {st['remaining']} remaining of {st['total']}")
    ctx = click.get_current_context()
    if st.stopped:
        name = signal.Signals(st.signal).name if st.signal else "a stop request"
        s = st.session
        cut = f", {s['cut']} cut at their last checkpoint" if s["cut"] else ""
        again = continue_command(spec_file, workers=workers, scheduler=scheduler, retry_failed=retry_failed,
                                 quiet=quiet)
        click.echo(f"interrupted by {name}: {s['interrupted']} runs in progress stopped at a checkpoint{cut}; "
                   f"continue with:\n  {again}", err=True)
        ctx.exit(128 + st.signal if st.signal else 1)
    if st.failed_runs:
        n, now = len(st.failed_runs), st.session["failed"]
        click.echo(f"{n} run{'s' if n != 1 else ''} failed ({now} in this call): "
                   f"`netfrac campaign status {spec.output}` lists them, --retry-failed runs them again", err=True)
        ctx.exit(1)


@campaign.command("status", short_help="Runs done, failed, remaining; files to check.")
@click.argument("directory", type=click.Path(file_okay=False))
@click.option("--quick", is_flag=True, help="Check run files' attributes and layout only, not their arrays.")
def campaign_status_cmd(directory, quick):
    """Summarize a campaign folder: runs done, failed, remaining, and the
    files that need a look: corrupt run files, checkpoints and failure
    records, stale claims, orphaned files (not in the plan).  Stray
    temporaries of dead writers are deleted."""
    from ..campaign import campaign_status
    from ..campaign.workspace import clean_campaign_temporaries, read_failure

    spec = _campaign_dir_spec(directory)
    st = campaign_status(spec, verify="attributes" if quick else "data")
    d = Path(directory)

    def rel(p):
        try:
            return str(Path(p).relative_to(d))
        except ValueError:
            return str(p)

    click.echo(f"campaign {spec.name} in {directory}")
    for k in ("total", "done", "failed", "remaining", "checkpointed"):
        click.echo(f"  {k:13s} {st[k]}")
    for f in sorted((d / "failures").glob("*.json")):
        if f.name.startswith(".") or f in st["corrupt"]:
            continue
        try:
            rec = read_failure(f)
        except ValueError:
            continue
        first = (rec["message"].splitlines() or [""])[0][:120]
        click.echo(f"  failed {rec['id']} (attempts {rec.get('attempts', '?')}): {first}")
    for p, why in st["corrupt"].items():
        click.echo(f"  corrupt       {why}")
    for p, why in st["stale_claims"].items():
        click.echo(f"  stale claim   {rel(p)}: {why}")
    for p in st["orphaned"]:
        click.echo(f"  orphaned      {rel(p)} (its id is not in the plan)")
    for p in st["set_aside"]:
        click.echo(f"  set aside     {rel(p)} (an unusable checkpoint the runner moved aside)")
    for p in st["superseded"]:
        click.echo(f"  superseded    {rel(p)} (a checkpoint of a run that has its run file)")
    for p in st["unknown"]:
        click.echo(f"  unknown       {rel(p)}")
    for p in clean_campaign_temporaries(d):
        click.echo(f"  removed       {rel(p)} (temporary of a writer that died)")


@campaign.command("collect", short_help="Write the Parquet table, one row per run.")
@click.argument("directory", type=click.Path(file_okay=False))
@click.option("-o", "--output", type=click.Path(dir_okay=False), default=None, help="[default: DIRECTORY/runs.parquet]")
def campaign_collect(directory, output):
    """Write one Parquet table: one row per run (parameters, seed, status, observables, wall time)."""
    from ..campaign.table import collect_table

    if not (Path(directory) / "runs").is_dir():
        raise _Exit2(f"{directory}: not a campaign folder (no runs/)")
    got = collect_table(directory, output)
    for p in got.removed:
        click.echo(f"removed {p} (temporary of a writer that died)")
    for p, why in got.skipped.items():
        click.echo(f"skipped {why}")
    click.echo(f"wrote {got.path} ({got.rows} rows, {len(got.skipped)} files skipped)")


@campaign.command("migrate", short_help="Rename runs to the current run ids.")
@click.argument("directory", type=click.Path(file_okay=False))
@click.option("--dry-run", is_flag=True, help="Say what would be renamed; change nothing.")
def campaign_migrate(directory, dry_run):
    """Rename a campaign folder's runs to the current run ids (after a netfrac
    whose id scheme changed); the folder's campaign.toml says what each run is."""
    from ..campaign.migrate import migrate

    spec = _campaign_dir_spec(directory)
    out = migrate(spec, dry_run=dry_run)
    verb = "would rename" if dry_run else "renamed"
    click.echo(f"{directory}: {verb} {out['renamed']} runs, {out['current']} already current, "
               f"{out['table_rows']} table rows re-labelled, {out['unknown']} files not in the spec left as they are")


@main.command(short_help="Write a campaign's figures, fits and index.html.")
@click.argument("directory", type=click.Path(file_okay=False))
@click.option("-o", "--output", type=click.Path(file_okay=False), default=None, help="[default: DIRECTORY/report]")
@click.option("--format", "formats", type=click.Choice(["png", "pdf", "svg"]), multiple=True,
              help="Figure format (repeatable; the first is shown in index.html) [default: png and pdf].")
@click.option("--bootstrap", "n_bootstrap", type=int, default=200, show_default=True,
              help="Bootstrap replicates for the d_f and L* intervals (0: none).")
@click.option("--seed", type=int, default=0, show_default=True, help="Seed of the bootstrap.")
@click.option("--no-run-pictures", is_flag=True, help="Skip the pictures that read run files (faster).")
@click.option("--stress-convention", type=click.Choice(["paper", "virial"]), default="paper", show_default=True,
              help="paper: (1/dV) sum f r, as stored; virial: (1/V) sum f r, d times larger (LAMMPS).")
def report(directory, output, formats, n_bootstrap, seed, no_run_pictures, stress_convention):
    """Write every figure a campaign's data supports, with the fits, and an index.html."""
    from ..analysis.report import write_report

    d = Path(directory)
    if not (d / "runs").is_dir() and not (d / "runs.parquet").is_file():
        raise _Exit2(f"{directory}: not a campaign folder (no runs/ and no runs.parquet)")
    if n_bootstrap < 0:
        raise _Exit2("--bootstrap: must be >= 0")
    rep = write_report(directory, output=output, formats=formats or ("png", "pdf"), n_bootstrap=n_bootstrap,
                       seed=seed, run_pictures=not no_run_pictures, stress_convention=stress_convention)
    click.echo(f"{len(rep.figures)} figures in {rep.directory}")
    for title, reason in rep.skipped.items():
        click.echo(f"  not drawn: {title}: {reason}")
    click.echo(f"wrote {rep.index}")


# the listing of `netfrac campaign --help` (set here, away from the command's own definition)
campaign_run.short_help = "Run a campaign's unfinished runs (resumable)."


if __name__ == "__main__":  # pragma: no cover
    main()
