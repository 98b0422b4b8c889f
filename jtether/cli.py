"""The `jtether` command line: `run` (one scene), `mc` (a Monte Carlo sweep) and `plot` (redraw a saved run).

Everything a command can check is checked before anything is compiled: the options' ranges, the scene, the model
and solver (through the engine's `prepare`), and every output path and figure format. The heavy modules (JAX, the
engine, matplotlib) are imported inside the commands, after the arguments are parsed."""

import argparse
import math
import os
import sys
import tempfile
import threading
import time
import warnings
from pathlib import Path

EXIT_INPUT = 2  # a bad option, scene or output path: nothing was run
EXIT_FAILED = 1  # the run (or some Monte Carlo samples) failed
EXIT_INTERRUPTED = 130  # Ctrl-C, as a shell reports SIGINT

# Without a terminal (a log file, a batch job) a line every this many seconds says the run is alive; on a terminal
# the line is rewritten every TERMINAL_BEAT_SECONDS.
HEARTBEAT_SECONDS = 30.0
TERMINAL_BEAT_SECONDS = 1.0

# Names the directory of JAX's persistent compilation cache, or 'off'.
CACHE_VARIABLE = "JTETHER_COMPILE_CACHE"


class UsageError(ValueError):
    """A bad command line: reported in one line, exit status 2, before anything runs."""


def _version() -> str:
    try:
        from importlib.metadata import version

        return version("jtether")
    except Exception:  # an uninstalled checkout
        return "unknown"


def _model_help(overrides: str) -> str:
    """--model's help, from the model registry."""
    from ._models import registered_models

    families = "; ".join(f"{' or '.join(repr(u) for u in entry.usages)}: {entry.summary}"
                         for entry in registered_models())
    return (f"'auto' (the cheapest model whose estimated model error meets --accuracy: docs/benchmark.md, 'The "
            f"default model'); {families} (overrides {overrides})")


class _Lazy:
    """A help text computed only when help is printed (argparse formats it with %), so parsing needs no registry."""

    def __init__(self, make):
        self.make = make

    def __str__(self):
        return self.make()


# ---------------------------------------------------------------------------------------------------------------
# Option values: each refused with its accepted range before anything runs.


def _number(option: str, low: float, high: float | None = None, low_open: bool = True, integer: bool = False):
    """An argparse type: a real in (low, high] (`low_open`) or [low, high], or an integer ≥ low."""
    interval = (f"{'(' if low_open else '['}{low:g}, {'inf)' if high is None else f'{high:g}]'}" if not integer
                else f"an integer ≥ {low:g}")

    def parse(text: str):
        try:
            value = int(text) if integer else float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"must be {'an integer' if integer else 'a number'} "
                                             f"{'≥ ' + format(low, 'g') if integer else 'in ' + interval}; got {text!r}")
        bad = (not math.isfinite(value) or (value <= low if low_open and not integer else value < low)
               or (high is not None and value > high))
        if bad:
            raise argparse.ArgumentTypeError(f"must be {interval if integer else 'in ' + interval}; got {text}")
        return value

    parse.__name__ = option  # argparse names the type in its message
    return parse


def _given(value, default):
    """The option's value when it was given (0 included), else the scene file's."""
    return value if value is not None else default


# ---------------------------------------------------------------------------------------------------------------
# Output paths: checked before the run, so that a bad one costs nothing and leaves nothing behind.


def _figure_formats() -> set[str]:
    from matplotlib.backend_bases import FigureCanvasBase

    return set(FigureCanvasBase.get_supported_filetypes())


def _writable_directory(option: str, path: str, directory: Path) -> None:
    if not directory.is_dir():
        raise UsageError(f"{option} {path}: the directory {str(directory)!r} does not exist")
    try:
        fd, probe = tempfile.mkstemp(dir=directory, prefix=".jtether-probe-")
    except OSError as e:
        raise UsageError(f"{option} {path}: cannot write in {str(directory)!r} ({e.strerror})") from None
    os.close(fd)
    os.unlink(probe)


def check_output_file(option: str, path: str, suffixes: set[str] | None = None, kind: str = "") -> Path:
    """Raise `UsageError` naming `option` and `path` unless a file can be written there (its directory exists and
    is writable, it is not a directory) and, with `suffixes`, its extension is one of them."""
    p = Path(path)
    if not str(path) or str(path).endswith(os.sep) or p.is_dir():
        raise UsageError(f"{option} {path!r}: is a directory; give a file name")
    if p.exists() and not p.is_file():
        raise UsageError(f"{option} {path}: exists and is not a regular file")
    if suffixes is not None and p.suffix.lower().lstrip(".") not in suffixes:
        raise UsageError(f"{option} {path}: {kind or 'the file'} must end in one of "
                         f"{', '.join('.' + s for s in sorted(suffixes))}")
    _writable_directory(option, path, p.parent)
    if p.exists() and not os.access(p, os.W_OK):
        raise UsageError(f"{option} {path}: exists and is not writable")
    return p


def check_animation(option: str, path: str | None) -> Path | None:
    if path is None:
        return None
    p = check_output_file(option, path)
    from .plotting import animation_writer_missing

    if reason := animation_writer_missing(p):
        raise UsageError(f"{option} {path}: {reason}")
    return p


def check_output_directory(option: str, path: str, marker: str) -> Path:
    """Raise `UsageError` unless `path` is a directory that can be written, or one that can be created; an existing
    directory must be empty or hold `marker` (the file that says it is ours)."""
    p = Path(path)
    if p.exists() and not p.is_dir():
        raise UsageError(f"{option} {path}: exists and is not a directory; give a new or an existing output "
                         "directory")
    if p.is_dir():
        if any(p.iterdir()) and not (p / marker).exists():
            raise UsageError(f"{option} {path}: the directory holds other files and no {marker}; give a new or "
                             "empty directory (or one of an earlier sweep, to resume it)")
        _writable_directory(option, path, p)
    else:
        _writable_directory(option, path, p.parent)
    return p


def _public(path: Path) -> None:
    """Give a written file the permissions the umask allows (a temporary file is created private, 0600)."""
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(path, 0o666 & ~umask)


# ---------------------------------------------------------------------------------------------------------------
# The compilation cache: compiled programs kept on disk, so that the next process running the same program loads it.


def compile_cache_directory(option: str | None) -> Path | None:
    """The directory of this command's compilation cache, or None where it is off: `--compile-cache` (`option`),
    else $JTETHER_COMPILE_CACHE, else the cache JAX was given (JAX_COMPILATION_CACHE_DIR), else
    $XDG_CACHE_HOME/jtether/xla (~/.cache/jtether/xla). 'off' turns it off. A directory named by the option or
    the variable must be creatable and writable (`UsageError`); the default one only may be (else no cache)."""
    named = [(f"--compile-cache {option}", option), (f"{CACHE_VARIABLE}={os.environ.get(CACHE_VARIABLE)}",
                                                     os.environ.get(CACHE_VARIABLE)),
             ("JAX_COMPILATION_CACHE_DIR", os.environ.get("JAX_COMPILATION_CACHE_DIR"))]
    source, value = next(((s, v) for s, v in named if v is not None), (None, None))
    if value == "off":
        return None
    if value is None:
        base = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache")
        path = base / "jtether" / "xla"
    else:
        path = Path(value).expanduser()
    try:
        path.mkdir(parents=True, exist_ok=True)
        fd, probe = tempfile.mkstemp(dir=path, prefix=".jtether-probe-")
        os.close(fd)
        os.unlink(probe)
    except OSError as e:
        if source is None:
            return None  # a home without a writable cache directory: run without
        raise UsageError(f"{source}: cannot write a compilation cache there ({e.strerror}); give a writable "
                         "directory, or 'off'") from None
    return path


def start_compile_cache(path: Path | None) -> None:
    """Turn JAX's persistent compilation cache on in `path` (off for None), before anything compiles.

    XLA stores no program that calls back into Python, so with the cache on the compiled runs are built without
    callbacks: equinox's runtime checks answer NaN (the run then fails, saying its state is not finite) instead
    of raising through a callback (`EQX_ON_ERROR=nan`, unless the environment sets it), and the solve's progress
    bar is left out unless asked for (`--progress-bar`). The checks inside a run are of inputs this command has
    checked before the compile; the one that can fail at run time, an initial statics solve, then gives a NaN
    initial state, and the run ends at its first step saying so."""
    settings = {"jax_enable_compilation_cache": path is not None}
    if path is not None:
        settings.update(jax_compilation_cache_dir=str(path), jax_persistent_cache_min_compile_time_secs=0.0)
        if "equinox" not in sys.modules:
            os.environ.setdefault("EQX_ON_ERROR", "nan")
    if "jax" in sys.modules:
        import jax

        for name, value in settings.items():
            jax.config.update(name, value)
    else:
        for name, value in settings.items():
            os.environ[name.upper()] = str(value).lower() if isinstance(value, bool) else str(value)


# This process's compile requests that went to the persistent cache, and those it answered (one JAX listener).
_CACHE_EVENTS: dict[str, int] | None = None


def _cache_events() -> dict[str, int]:
    global _CACHE_EVENTS
    if _CACHE_EVENTS is None:
        import jax.monitoring

        counts = _CACHE_EVENTS = {"requests": 0, "hits": 0}
        names = {"/jax/compilation_cache/compile_requests_use_cache": "requests",
                 "/jax/compilation_cache/cache_hits": "hits"}

        def listen(event: str, **_):
            if event in names:
                counts[names[event]] += 1

        jax.monitoring.register_event_listener(listen)
    return _CACHE_EVENTS


class CacheCounter:
    """Counts the compiles from its creation on that JAX's persistent cache answered, and those it did not."""

    def __init__(self):
        self.start = dict(_cache_events())

    def line(self, path: Path | None) -> str:
        if path is None:
            return "cache     off (every program compiled)"
        requests, hits = (_cache_events()[k] - self.start[k] for k in ("requests", "hits"))
        return f"cache     {hits} of {requests} compiled programs loaded from {_home(path)}, {requests - hits} compiled"


def _home(path: Path) -> str:
    """`path` with the home directory as ~."""
    try:
        return "~/" + str(path.resolve().relative_to(Path.home().resolve()))
    except ValueError:
        return str(path)


# ---------------------------------------------------------------------------------------------------------------
# Feedback while a run compiles and runs.


def _say(args, message: str) -> None:
    if not getattr(args, "quiet", False):
        print(f"jtether: {message}", file=sys.stderr, flush=True)


class _Heartbeat:
    """A line saying that the command is still at work: without a terminal one every `HEARTBEAT_SECONDS`; on a
    terminal one rewritten in place every `TERMINAL_BEAT_SECONDS` and cleared at the end (not beside a progress
    bar, `bar`)."""

    def __init__(self, args, what: str, detail=None, bar: bool = False):
        self.terminal = sys.stderr.isatty()
        self.enabled = not getattr(args, "quiet", False) and not (self.terminal and bar)
        self.what, self.detail, self.stop = what, detail, threading.Event()

    def __enter__(self):
        if self.enabled:
            start = time.perf_counter()
            interval, end = (TERMINAL_BEAT_SECONDS, "\r") if self.terminal else (HEARTBEAT_SECONDS, "\n")

            def beat():
                while not self.stop.wait(interval):
                    detail = f", {self.detail()}" if self.detail else ""
                    print(f"jtether: {self.what}: {time.perf_counter() - start:.0f} s elapsed{detail}",
                          file=sys.stderr, end=end, flush=True)

            self.thread = threading.Thread(target=beat, daemon=True)
            self.thread.start()
        return self

    def __exit__(self, *exc):
        self.stop.set()
        if self.enabled:
            self.thread.join()
            if self.terminal:
                print("\r\033[K", file=sys.stderr, end="", flush=True)  # clear the line for what follows
        return False


def _solver_note(requested, settings) -> str:
    """' (auto)' when the rule chose the solver, and rk4's substeps a save interval."""
    notes = ["auto"] if requested in (None, "auto") else []
    if "fallback" in settings:
        notes.append("after rk4: its error estimate exceeded its limit")
    if "substeps" in settings:
        method = "leapfrog" if "leapfrog" in settings["solver"].lower() else "RK4"
        notes.append(f"{settings['substeps']} {method} substeps a save interval")
    return f" ({'; '.join(notes)})" if notes else ""


def _model_note(settings) -> str:
    if settings.get("model_rule") != "auto":
        return ""
    if settings.get("model_error_estimate") is None:
        return f" (auto, for accuracy {settings['accuracy']:g}: no error estimate covers this scene)"
    return (f" (auto: estimated model error {settings['model_error_estimate']:.1g} for accuracy "
            f"{settings['accuracy']:g})")


def _length(x: float) -> str:
    return f"{x / 1e3:.4g} km" if abs(x) >= 2e3 else f"{x:.4g} m"


def _duration(x: float) -> str:
    return f"{x / 3600:.3g} h" if abs(x) >= 7200 else f"{x:.4g} s"


def _spells_text(spells) -> str:
    first, last = spells[0][0], spells[-1][1]
    if first == last:
        return f"at t = {first:.4g} s"
    longest = max(b - a for a, b in spells)
    many = f" in {len(spells)} spells, the longest {_duration(longest)}" if len(spells) > 1 else ""
    return f"t = {first:.4g} s to {last:.4g} s{many}"


def _force_text(force) -> str:
    """A body force in a few words, for the summary."""
    import numpy as np

    from ._forces import ConstantForce, LinearFeedback, Saturated, ScheduledForce, SumOfForces

    if isinstance(force, Saturated):
        return f"{_force_text(force.force)} limited to {float(force.limit):.3g} N"
    if isinstance(force, SumOfForces):
        return " + ".join(_force_text(f) for f in force.forces)
    if isinstance(force, ConstantForce):
        return f"constant {float(np.linalg.norm(np.asarray(force.force))):.3g} N"
    if isinstance(force, ScheduledForce):
        peak = float(np.max(np.linalg.norm(np.asarray(force.forces), axis=-1)))
        return f"scheduled over {float(force.times[0]):g}–{float(force.times[-1]):g} s, at most {peak:.3g} N"
    if isinstance(force, LinearFeedback):
        return f"linear feedback on its {force.of}"
    return type(force).__name__


def _current_text(current) -> str:
    from ._tether_loads import ConstantCurrent, ScheduledCurrent

    if isinstance(current, ConstantCurrent):
        return f"{float(current.current):.3g} A"
    if isinstance(current, ScheduledCurrent):
        peak = float(max(abs(float(c)) for c in current.currents))
        return f"scheduled over {float(current.times[0]):g}–{float(current.times[-1]):g} s, at most {peak:.3g} A"
    return type(current).__name__


def _forces_line(traj, scene) -> str | None:
    """What acts on the bodies and along the tether besides the tension and the field, and the work it did; None
    for nothing."""
    import numpy as np

    parts = []
    for name, body in (("end body", scene.end_body), ("platform", scene.platform)):
        acting = [_force_text(body.force)] if body.force is not None else []
        if scene.atmosphere is not None and body.drag_area is not None:
            acting.append(f"drag C_dA = {float(body.drag_area):.3g} m²")
        if acting:
            parts.append(f"{name}: " + ", ".join(acting))
    tether, along = scene.tether, []
    if scene.atmosphere is not None and tether.drag_diameter is not None:
        along.append(f"drag C_d·d = {float(tether.drag_diameter):.3g} m")
    if tether.current is not None:
        along.append(f"current {_current_text(tether.current)}")
    if along:
        parts.append("tether: " + ", ".join(along))
    if scene.field.time_dependent:
        field, orbit = scene.field, []
        if field.eccentricity is not None:
            orbit.append(f"eccentric orbit, e = {float(field.eccentricity):.3g}")
        if field.j2:
            orbit.append(f"J2 at i = {np.degrees(float(field.inclination)):.4g}°")
        parts.append("frame: " + ", ".join(orbit))
    if not parts:
        return None
    return f"forces    {'; '.join(parts)}; their work {float(np.asarray(traj.force_work)[-1]):+.4g} J"


def summary_lines(traj, scene_file, requested_solver=None) -> list[str]:
    """The text summary of a run (also used by `jtether plot`)."""
    import numpy as np

    from ._run_report import SLACK_FRACTION, energy_budget, slack, solver_steps

    scene = scene_file.scene
    s, st = traj.settings, traj.stats
    lines = [f"model     {s['model']}{_model_note(s)}, solver {s['solver']}{_solver_note(requested_solver, s)}, "
             f"rtol {s['rtol']:g}, atol {s['atol']:g}{' (auto: the solver’s share of the accuracy)' if s.get('tolerance_rule') else ''}"]
    if st:
        steps, accepted, rejected, note = solver_steps(st, s)
        lines.append(f"steps     {steps} {note or ''}".rstrip() + f" ({accepted} accepted, {rejected} rejected)")
        lines.append(f"time      run {st['run_seconds']:.3f} s, compile {st['compile_seconds']:.2f} s, simulated "
                     f"{_duration(s['t1'])}")
    theta, phi = np.degrees(np.asarray(traj.theta)), np.degrees(np.asarray(traj.phi))
    ground = type(scene.field).__name__ == "UniformGravity"
    angle = "swing    " if ground else "libration"
    lines.append(f"{angle} final θ = {theta[-1]:+.4f} deg, φ = {phi[-1]:+.4f} deg; max |θ| = "
                 f"{np.max(np.abs(theta)):.4f} deg" + (" (from the vertical)" if ground else " (from the local "
                                                                                                  "vertical)"))
    lines.append(f"tension   peak at platform {float(np.max(np.asarray(traj.tension_platform))):.6g} N, peak in "
                 f"tether {float(np.max(np.asarray(traj.tensions))):.6g} N")
    if not scene.platform.fixed:
        distance = np.linalg.norm(np.asarray(traj.platform_position), axis=-1)
        lines.append(f"platform  free: at most {np.max(distance):.6g} m from the frame's origin, "
                     f"{distance[-1]:.6g} m at the end")
    forces_line = _forces_line(traj, scene)
    if forces_line:
        lines.append(forces_line)
    b = energy_budget(traj, scene)
    forces = " − external forces' work" if np.any(np.asarray(traj.force_work) != 0) else ""
    lines.append(f"energy    budget E + dissipated − deployer work{forces} − remesh energy changed by "
                 f"{b['change']:+.3g} J "
                 f"(at most {b['worst']:.3g} J): {b['relative_change']:+.2e} of the energy scale "
                 f"{b['scale']:.4g} J ({b['scale_name']})")
    sl = slack(traj)
    if not sl["geometric_spells"] and not sl["no_tension_spells"]:
        lines.append("slack     none at the saved times (every segment in tension, the end body within "
                     f"{SLACK_FRACTION:.0%} of the deployed length)")
    if sl["no_tension_spells"]:
        n = int(np.sum(sl["no_tension"]))
        lines.append(f"slack     segments at zero or negative tension at {n} of {len(sl['no_tension'])} saves, "
                     f"{_spells_text(sl['no_tension_spells'])} (at most {sl['most_segments']} of {sl['segments']} "
                     "at once)")
    if sl["geometric_spells"]:
        n = int(np.sum(sl["geometric"]))
        lines.append(f"{'' if sl['no_tension_spells'] else 'slack':10s}more line out than the end body's distance "
                     f"(slack or bowed) at {n} of {len(sl['geometric'])} saves, "
                     f"{_spells_text(sl['geometric_spells'])}; most {_length(sl['worst_excess'])} beyond it at "
                     f"t = {sl['worst_time']:.4g} s ({_length(sl['worst_length'])} deployed, end body "
                     f"{_length(sl['worst_distance'])} from the platform)")
    return lines


# ---------------------------------------------------------------------------------------------------------------
# The commands.


def _scene(path):
    """The scene file at `path` (None: the embedded default scene), its errors naming the file."""
    from ._scene_file import parse_scene

    if path is None:
        from importlib.resources import files

        return parse_scene(files("jtether").joinpath("default_scene.toml").read_text())
    try:
        data = Path(path).read_bytes()
    except OSError as e:
        raise UsageError(f"{path}: cannot read the scene file ({e.strerror})") from None
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as e:
        raise UsageError(f"{path}: the scene file is not UTF-8 text (byte {data[e.start]:#04x} at offset "
                         f"{e.start})") from None
    try:
        return parse_scene(text)
    except ValueError as e:
        raise UsageError(f"{path}: {e}") from None


def _end_time(option_t1, run):
    t1 = _given(option_t1, run.t1)
    if t1 is None:
        raise UsageError("no end time: give --t1 or set run.t1 / run.orbits in the scene file")
    return t1


def _check_accuracy(args, model) -> None:
    if args.accuracy is not None and model != "auto":
        raise UsageError(f"--accuracy chooses the model of --model auto; this run's model is {model!r}")


def _run(args) -> int:
    cache = compile_cache_directory(args.compile_cache)
    start_compile_cache(cache)
    output = check_output_file("-o", args.output, {"npz"}, "the result file")
    plot = None
    if args.plot != "":
        plot = str(Path(args.output).with_suffix(".png")) if args.plot is None else args.plot
        plot = check_output_file("--plot", plot, _figure_formats(), "the figure")
        if plot.resolve() == output.resolve():
            raise UsageError(f"--plot {args.plot} and -o {args.output} name the same file")
    animation = check_animation("--animate", args.animate)
    scene_file = _scene(args.scene)
    run = scene_file.run
    model = _given(args.model, run.model)
    _check_accuracy(args, model)
    options = dict(t1=_end_time(args.t1, run), accuracy=_given(args.accuracy, run.accuracy),
                   n_saves=_given(args.n_saves, run.n_saves), solver=_given(args.solver, run.solver),
                   rtol=_given(args.rtol, run.rtol), atol=_given(args.atol, run.atol),
                   max_steps=_given(args.max_steps, run.max_steps))
    from ._prepare import prepare
    from ._simulate import simulate

    # Every check of the engine, before the compile; and the model and solver it will compile, to say so.
    settings = prepare(scene_file.scene, model, **options).settings
    _say(args, f"compiling {settings['model']} with {settings['solver']}{_solver_note(options['solver'], settings)}"
               f" for {settings['n_saves']} saves to t = {_duration(settings['t1'])} …")
    counter = CacheCounter()
    bar = args.progress_bar and not args.quiet
    with _Heartbeat(args, "simulating", bar=bar):
        traj = simulate(scene_file, model, progress=bar, **options)
    traj.save(output)
    _public(output)
    wrote = [str(output)]
    lines = [f"scene     {scene_file.name or args.scene or 'default scene'}"]
    lines += summary_lines(traj, scene_file, options["solver"])
    lines.append(counter.line(cache))
    if plot is not None:
        from .plotting import plot_run

        plot_run(traj, plot, title=scene_file.name, scene=scene_file.scene)
        wrote.append(str(plot))
    if animation is not None:
        from .plotting import animate_run

        _say(args, f"drawing {animation} …")
        animate_run(traj, animation, title=scene_file.name, scene=scene_file.scene)
        wrote.append(str(animation))
    lines.append(f"wrote     {', '.join(wrote)}")
    print("\n".join(lines))
    return 0


def _plot(args) -> int:
    source = Path(args.run)
    if not source.is_file():
        raise UsageError(f"{args.run}: no such run file")
    out = args.output or str(source.with_suffix(".png"))
    out_path = check_output_file("-o", out, _figure_formats(), "the figure")
    animation = check_animation("--animate", args.animate)
    from ._scene_file import parse_scene
    from ._trajectory import Trajectory
    from .plotting import plot_run

    try:
        traj = Trajectory.load(source)
    except (OSError, ValueError, KeyError) as e:
        raise UsageError(f"{args.run}: not a jtether run file ({e})") from None
    scene_file = parse_scene(traj.scene_toml)
    plot_run(traj, out_path, title=scene_file.name, scene=scene_file.scene)
    wrote = [str(out_path)]
    if animation is not None:
        from .plotting import animate_run

        animate_run(traj, animation, title=scene_file.name, scene=scene_file.scene)
        wrote.append(str(animation))
    if not args.quiet:
        print("\n".join([f"scene     {scene_file.name or args.run}"] + summary_lines(traj, scene_file)
                        + [f"wrote     {', '.join(wrote)}"]))
    return 0


def _distributed(args) -> None:
    """Join a sweep over `--processes` processes through JAX's distributed runtime, before anything touches a
    device: process 0 hosts the coordination service at `--coordinator`."""
    if args.processes == 1:
        if args.process_id not in (None, 0):
            raise UsageError(f"--process-id must lie in [0, 0] with --processes 1; got {args.process_id}")
        return  # one process: nothing to join (a launcher may still pass --process-id 0 and --coordinator)
    if args.process_id is None or args.coordinator is None:
        raise UsageError(f"--processes {args.processes} needs --process-id (0 to {args.processes - 1}) and "
                         "--coordinator HOST:PORT (where process 0 listens)")
    if args.process_id >= args.processes:
        raise UsageError(f"--process-id must lie in [0, {args.processes - 1}]; got {args.process_id}")
    host, _, port = args.coordinator.rpartition(":")
    if not host or not port.isdigit():
        raise UsageError(f"--coordinator must be HOST:PORT; got {args.coordinator!r}")
    import jax

    jax.distributed.initialize(coordinator_address=args.coordinator, num_processes=args.processes,
                               process_id=args.process_id)


def _mc(args) -> int:
    cache = compile_cache_directory(args.compile_cache)
    start_compile_cache(cache)
    _distributed(args)
    out = check_output_directory("--out", args.out, "settings.json")
    scene_file = _scene(args.scene)
    if scene_file.uncertainty is None:
        raise UsageError(f"{args.scene} has no [uncertainty] section (see docs/montecarlo.md)")
    run = scene_file.run
    model = _given(args.model, run.model)
    _check_accuracy(args, model)
    t1 = _end_time(args.t1, run)
    options = dict(n_saves=_given(args.n_saves, run.n_saves), rtol=_given(args.rtol, run.rtol),
                   atol=_given(args.atol, run.atol), max_steps=_given(args.max_steps, run.max_steps),
                   accuracy=_given(args.accuracy, run.accuracy))
    import numpy as np

    from ._montecarlo import monte_carlo, resolved_batch
    from ._prepare import prepare
    from .plotting import plot_fan, plot_histograms, plot_scatter

    solver = _given(args.solver, run.solver)
    # Every check of the engine, before the compile (monte_carlo repeats it), and what it will compile.
    plan = prepare(scene_file.scene, model, t1=t1, solver=solver, sweep=True, **options)
    settings = plan.settings
    _say(args, f"compiling {settings['model']} with {settings['solver']} for {args.n} samples in chunks of "
               f"{args.chunk_size} ({resolved_batch(args.batch, plan)}), {settings['n_saves']} saves to t = "
               f"{_duration(settings['t1'])} …")
    n_chunks = -(-args.n // args.chunk_size)
    counter = CacheCounter()
    with _Heartbeat(args, "monte carlo", lambda: f"{len(list(out.glob('chunk_*.npz')))} of {n_chunks} chunks done",
                    bar=True):
        try:
            result = monte_carlo(
                scene_file, model, None, args.n, args.seed, t1=t1, solver=solver, batch=args.batch,
                batch_size=args.batch_size, chunk_size=args.chunk_size, out_dir=out,
                progress=not args.quiet and sys.stderr.isatty(), **options)  # over chunks, not in the run
        except KeyboardInterrupt:
            done = len(list(out.glob("chunk_*.npz")))
            raise KeyboardInterrupt(f"{done} chunk(s) kept in {out}; the same command resumes the sweep") from None
    s, st = result.settings, result.stats
    if args.process_id:  # process 0 writes the summary and figures and prints the report
        print(f"process   {args.process_id} of {args.processes}: {n_chunks - st['chunks_of_others']} of {n_chunks} "
              f"chunks ({st['chunks_resumed']} resumed), {result.n_failed} of {result.n} samples failed in the "
              "sweep; process 0 writes the report")
        return EXIT_FAILED if result.n_failed else 0
    plot_histograms(result, out / "histograms.png", title=scene_file.name)
    plot_fan(result, out / "fan.png", title=scene_file.name)
    if int(result.ok.sum()):
        plot_scatter(result, "tension_max", out / "scatter.png", title=scene_file.name)
    lines = [
        f"scene     {scene_file.name or args.scene}",
        f"sweep     {result.n} samples of {', '.join(result.values)} (seed {args.seed})",
        f"model     {s['model']}, solver {s['solver']}, rtol {s['rtol']:g}, atol {s['atol']:g}, batch {s['batch']}"
        + (f" (batch size {s['batch_size']})" if s["batch"] == "map" else "")
        + f", {st['chunks_resumed']} chunk(s) resumed"
        + (f" (process 0 of {args.processes}: its share; the others' in their reports)" if args.processes > 1 else ""),
        f"time      run {st['run_seconds']:.2f} s, compile {st['compile_seconds']:.1f} s",
        f"failed    {result.n_failed} of {result.n}",
        counter.line(cache),
    ]
    units = dict(theta_final="deg", phi_final="deg", theta_max="deg", tension_max="N", tension_min="N",
                 deployment_time="s", budget_error="of the energy scale")
    from ._montecarlo import SUMMARIES

    percentiles = result.percentiles()
    for name in sorted(percentiles, key=lambda k: list(SUMMARIES).index(k) if k in SUMMARIES else len(SUMMARIES)):
        p = percentiles[name]
        if all(np.isnan(v) for v in p.values()):
            continue  # e.g. no deployment time for a fixed length
        unit, f = units[name], np.degrees if units[name] == "deg" else (lambda x: x)
        lines.append(f"  {name:16s} 5% {f(p['p5']):+.5g}  50% {f(p['p50']):+.5g}  95% {f(p['p95']):+.5g} {unit}")
    report = result.report()
    for failure in report["failures"][:10]:
        lines.append(f"  sample {failure['index']}: {failure['status']}: {failure['reason']}")
    if len(report["failures"]) > 10:
        lines.append(f"  … and {len(report['failures']) - 10} more in {out / 'summary.json'}")
    lines.append(f"wrote     {out}/ (settings.json, chunk_*.npz, summary.json, histograms.png, fan.png, scatter.png)")
    print("\n".join(lines))
    if result.n_failed:
        counts = ", ".join(f"{k} {v}" for k, v in report["status_counts"].items() if k != "ok" and v)
        print(f"jtether: {result.n_failed} of {result.n} samples failed ({counts}); see {out / 'summary.json'}",
              file=sys.stderr)
        return EXIT_FAILED
    return 0


# ---------------------------------------------------------------------------------------------------------------


def _run_options(p, what: str) -> None:
    p.add_argument("--rtol", type=_number("--rtol", 0.0, 1.0),
                   help=f"relative tolerance of the step-size controller, in (0, 1] ({what} run.rtol; default 1e-8, "
                        "or, where model, solver and rtol are all automatic and the model is hermite:n, rtol = atol "
                        "= the solver's share of --accuracy: jt.default_rtol)")
    p.add_argument("--atol", type=_number("--atol", 0.0, 1.0),
                   help=f"absolute tolerance in (0, 1], on the scaled state: positions in tether lengths, velocities "
                        f"in tether lengths per slow time unit ({what} run.atol; default 1e-8)")
    p.add_argument("--t1", type=_number("--t1", 0.0), help=f"end time [s], > 0 ({what} run.t1 / run.orbits)")
    p.add_argument("--n-saves", type=_number("--n-saves", 2, integer=True),
                   help=f"number of saved times from 0 to t1, ≥ 2 ({what} run.n_saves; default 401)")
    p.add_argument("--max-steps", type=_number("--max-steps", 1, integer=True),
                   help=f"step cap of a solve, ≥ 1 (for a changing length, of each solve between saves and remeshes; "
                        f"{what} run.max_steps; default 1000000)")
    p.add_argument("--accuracy", type=_number("--accuracy", 0.0, 1.0),
                   help=f"relative end-body error in (0, 1] that --model auto chooses the model for ({what} "
                        "run.accuracy; default 1e-6)")
    p.add_argument("--compile-cache", metavar="DIR|off",
                   help=f"keep compiled programs in DIR, so that the next run of the same scene structure loads "
                        f"them instead of compiling; 'off' for none (default ${CACHE_VARIABLE}, else "
                        "$JAX_COMPILATION_CACHE_DIR, else ~/.cache/jtether/xla)")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="jtether", description="Simulate tethered space systems.")
    parser.add_argument("--version", action="version", version=f"jtether {_version()}")
    sub = parser.add_subparsers(dest="command", required=True)

    run = sub.add_parser("run", help="simulate a scene file (default: the embedded station-keeping scene)")
    run.add_argument("scene", nargs="?", help="TOML scene file (see docs/scenes.md)")
    run.add_argument("-o", "--output", default="run.npz", help="result file (.npz), default run.npz")
    run.add_argument("--plot", help="figure (.png, .pdf, .svg, …), default: the result file's name with .png; '' "
                                    "for none")
    action = run.add_argument("--model", help="%(models)s")
    action.models = _Lazy(lambda: _model_help("run.model"))
    run.add_argument("--solver", help="'auto' (rk4, Tsit5 or Kvaerno5 from the scene: docs/benchmark.md, 'The "
                     "automatic choice'), 'rk4' (fixed step at the stability limit), 'leapfrog' (likewise, "
                     "second order, one force evaluation a step), 'newmark' (seed §2.5's implicit Newmark, adaptive), "
                     "'tsit5', 'dopri5', 'dopri8', "
                     "'kvaerno3', 'kvaerno5', 'kencarp3', 'kencarp4', 'kencarp5' (implicit-explicit, for 'strain:N') "
                     "(overrides run.solver)")
    _run_options(run, "overrides")
    run.add_argument("--animate", metavar="OUT.gif|OUT.mp4", help="also draw the tether's shape over time, in "
                                                                  "the x–z plane and out of it (.mp4 needs ffmpeg)")
    run.add_argument("--progress-bar", action="store_true",
                     help="a progress bar over the simulated time (its callback keeps the run's program out of the "
                          "compilation cache); without it, a line with the time elapsed")
    run.add_argument("-q", "--quiet", action="store_true", help="no progress output (on a terminal, a line with "
                                                                "the time elapsed; without one, a line every 30 s)")

    mc = sub.add_parser("mc", help="Monte Carlo sweep of a scene file with an [uncertainty] section")
    mc.add_argument("scene", help="TOML scene file with an [uncertainty] section (see docs/montecarlo.md)")
    mc.add_argument("--n", type=_number("--n", 1, integer=True), default=64, help="number of samples, default 64")
    mc.add_argument("--seed", type=int, default=0, help="PRNG seed, default 0")
    mc.add_argument("--out", default="mc", help="output directory, new or empty (resumed if it holds the same "
                                                "sweep), default mc")
    from . import _defaults

    mc.add_argument("--batch", choices=_defaults.BATCH_MODES, default=_defaults.BATCH,
                    help=f"default {_defaults.BATCH}: map for an implicit solver, vmap otherwise")
    mc.add_argument("--batch-size", type=_number("--batch-size", 1, integer=True), default=_defaults.BATCH_SIZE,
                    help=f"samples a lax.map group for --batch map, default {_defaults.BATCH_SIZE}")
    mc.add_argument("--chunk-size", type=_number("--chunk-size", 1, integer=True), default=64,
                    help="samples a chunk (one compiled call, one file), default 64")
    action = mc.add_argument("--model", help="%(models)s")
    action.models = _Lazy(lambda: _model_help("run.model"))
    mc.add_argument("--solver", help="an adaptive solver ('auto', 'tsit5', 'dopri5', 'dopri8', 'kvaerno3', "
                                     "'kvaerno5', 'kencarp3', 'kencarp4', 'kencarp5'; overrides run.solver)")
    _run_options(mc, "overrides")
    mc.add_argument("--processes", type=_number("--processes", 1, integer=True), default=1,
                    help="processes sharing the sweep (jax.distributed): start the same command once per process, "
                         "each with its --process-id and the same --coordinator and --out; default 1")
    mc.add_argument("--process-id", type=_number("--process-id", 0, integer=True),
                    help="this process's index, 0 to --processes − 1 (process 0 reports the sweep)")
    mc.add_argument("--coordinator", metavar="HOST:PORT", help="where process 0 hosts JAX's coordination service")
    mc.add_argument("-q", "--quiet", action="store_true", help="no progress output")

    plot = sub.add_parser("plot", help="redraw the figure of a saved run (a .npz of jtether run)")
    plot.add_argument("run", help="the run's .npz file")
    plot.add_argument("-o", "--output", help="figure (.png, .pdf, .svg, …), default: the run's name with .png")
    plot.add_argument("--animate", metavar="OUT.gif|OUT.mp4", help="also draw the tether's shape over time")
    plot.add_argument("-q", "--quiet", action="store_true", help="no summary")
    return parser


def _warning_line(message, category, filename, lineno, line=None) -> str:
    return f"jtether: warning: {message}\n"


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    formatwarning, warnings.formatwarning = warnings.formatwarning, _warning_line
    try:
        command = {"run": _run, "mc": _mc, "plot": _plot}[args.command]
        return command(args)
    except KeyboardInterrupt as e:
        print(f"jtether: interrupted{': ' + str(e) if str(e) else ''}", file=sys.stderr)
        return EXIT_INTERRUPTED
    except UsageError as e:
        print(f"jtether: error: {e}", file=sys.stderr)
        return EXIT_INPUT
    except Exception as e:
        from ._results import SimulationError

        if isinstance(e, SimulationError):
            print(f"jtether: the run failed: {e}", file=sys.stderr)
            return EXIT_FAILED
        if isinstance(e, (ValueError, OSError)):
            print(f"jtether: error: {e}", file=sys.stderr)
            return EXIT_INPUT
        raise
    finally:
        warnings.formatwarning = formatwarning


if __name__ == "__main__":
    sys.exit(main())
