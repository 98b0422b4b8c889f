"""The command line (`jtether.cli.main`, in-process so that compiled solves are shared): bad options and output
paths refused before anything is compiled, naming the user's path and leaving nothing behind; options used when
given; the run summary's energy budget, slack and step count; Ctrl-C; Monte Carlo's exit status, JSON and
resume. Two tiny runs compile (an elastic dumbbell, 11 saves; a 2-sample sweep that fails at max_steps); every
other test solves nothing, and a fixture fails it if it tries."""

import json
import os
import re
import stat
import subprocess
import sys
import types

import numpy as np
import pytest

import jtether as jt
from helpers import LIBRATION_TOML
from jtether import _run_report, cli
from jtether.cli import main

SCENE = '\nname = "cli test"\n' + LIBRATION_TOML + """
[run]
t1 = 200.0
n_saves = 11
model = "dumbbell"
solver = "tsit5"
rtol = 1e-6
atol = 1e-6
max_steps = 20000
"""
UNCERTAINTY = """
[uncertainty]
"end_body.mass" = { dist = "uniform", low = 90.0, high = 110.0 }
"""


@pytest.fixture
def scene_path(tmp_path):
    path = tmp_path / "scene.toml"
    path.write_text(SCENE)
    return path


@pytest.fixture
def no_solve(monkeypatch):
    """Fail the test if anything is compiled or solved."""
    def refuse(*args, **kwargs):
        raise AssertionError("a check that belongs before the compile let the run start")

    import jtether._montecarlo
    import jtether._simulate

    monkeypatch.setattr(jtether._simulate, "compiled_call", refuse)
    monkeypatch.setattr(jtether._montecarlo, "compiled_call", refuse)


def _error(capsys):
    err = capsys.readouterr().err
    assert err.count("\n") == 1, err  # one line
    return err


@pytest.mark.parametrize("extra, message", [
    (["-o", "/proc/out.npz"], "-o /proc/out.npz: cannot write in '/proc'"),
    (["-o", "."], "-o '.': is a directory"),
    (["-o", "out.txt"], "-o out.txt: the result file must end in one of .npz"),
    (["-o", "nodir/out.npz"], "-o nodir/out.npz: the directory 'nodir' does not exist"),
    (["--plot", "nodir/p.png"], "--plot nodir/p.png: the directory 'nodir' does not exist"),
    (["--plot", "fig.xyz"], "--plot fig.xyz: the figure must end in one of"),
    (["-o", "a.npz", "--plot", "a.npz"], "--plot a.npz: the figure must end in one of"),
    (["--animate", "motion.avi"], "--animate motion.avi: an animation must end in one of .gif, .mp4"),
    (["--animate", "nodir/motion.gif"], "--animate nodir/motion.gif: the directory 'nodir' does not exist"),
    (["--model", "bead:0"], "bead:N"),
    (["--solver", "euler"], "unknown solver 'euler'"),
    (["--model", "bead:2", "--accuracy", "1e-3"], "--accuracy chooses the model of --model auto"),
    (["--compile-cache", "/proc/cache"], "--compile-cache /proc/cache: cannot write a compilation cache there"),
])
def test_bad_outputs_and_engine_checks_fail_before_the_compile(extra, message, scene_path, tmp_path, monkeypatch,
                                                              capsys, no_solve):
    # Each is refused with exit status 2 and one line naming the user's path, and nothing is written.
    monkeypatch.chdir(tmp_path)
    before = sorted(os.listdir(tmp_path))
    assert main(["run", str(scene_path), *extra]) == 2
    assert message in _error(capsys)
    assert sorted(os.listdir(tmp_path)) == before


@pytest.mark.parametrize("option, value, accepted", [
    ("--rtol", "0", "(0, 1]"), ("--atol", "0", "(0, 1]"), ("--rtol", "nan", "(0, 1]"), ("--atol", "2", "(0, 1]"),
    ("--accuracy", "0", "(0, 1]"), ("--t1", "0", "(0, inf)"), ("--t1", "-5", "(0, inf)"),
    ("--n-saves", "0", "≥ 2"), ("--n-saves", "1", "≥ 2"), ("--max-steps", "0", "≥ 1"), ("--max-steps", "1.5", "≥ 1"),
])
def test_out_of_range_options_are_refused_with_the_range(option, value, accepted, scene_path, capsys, no_solve):
    # Zero is a value given, not a missing one: it is refused, not replaced by the scene file's value.
    with pytest.raises(SystemExit) as exit_:
        main(["run", str(scene_path), option, value])
    assert exit_.value.code == 2
    err = capsys.readouterr().err
    assert option in err and accepted in err and value in err


def test_given_options_reach_the_engine(scene_path, monkeypatch, tmp_path, no_solve):
    # Every option given is passed on as given, each one overriding its [run] key.
    seen = {}

    def prepare(scene, model, **options):
        seen.update(options, model=model)
        raise ValueError("stop here")

    import jtether._prepare

    monkeypatch.setattr(jtether._prepare, "prepare", prepare)
    assert main(["run", str(scene_path), "-o", str(tmp_path / "r.npz"), "--rtol", "1e-5", "--atol", "1e-4",
                 "--n-saves", "7", "--max-steps", "33", "--t1", "50", "--solver", "dopri5",
                 "--model", "auto", "--accuracy", "1e-3"]) == 2
    assert seen == dict(model="auto", t1=50.0, accuracy=1e-3, n_saves=7, solver="dopri5", rtol=1e-5, atol=1e-4,
                        max_steps=33)


def test_the_least_accepted_values_are_accepted(scene_path, monkeypatch, tmp_path, no_solve):
    # The bounds the messages give ("an integer ≥ 2", "≥ 1") are in the accepted range.
    seen = {}

    def prepare(scene, model, **options):
        seen.update(options)
        raise ValueError("stop here")

    import jtether._prepare

    monkeypatch.setattr(jtether._prepare, "prepare", prepare)
    assert main(["run", str(scene_path), "-o", str(tmp_path / "r.npz"), "--n-saves", "2", "--max-steps", "1",
                 "--model", "auto", "--accuracy", "1", "--rtol", "1"]) == 2
    assert (seen["n_saves"], seen["max_steps"], seen["accuracy"], seen["rtol"]) == (2, 1, 1.0, 1.0)
    assert main(["mc", str(scene_path), "--out", str(tmp_path / "mc"), "--n", "1", "--chunk-size", "1",
                 "--batch-size", "1", "--processes", "1"]) == 2  # no [uncertainty]: refused after parsing


@pytest.mark.parametrize("extra, message", [
    (["--processes", "2"], "needs --process-id (0 to 1) and --coordinator HOST:PORT"),
    (["--processes", "2", "--process-id", "2", "--coordinator", "localhost:1234"], "--process-id must lie in [0, 1]"),
    (["--processes", "2", "--process-id", "0", "--coordinator", "localhost"], "--coordinator must be HOST:PORT"),
    (["--process-id", "1"], "--process-id must lie in [0, 0] with --processes 1"),
])
def test_distributed_options_are_checked_first(extra, message, scene_path, tmp_path, capsys, no_solve):
    assert main(["mc", str(scene_path), "--out", str(tmp_path / "mc"), *extra]) == 2
    assert message in capsys.readouterr().err


def test_scene_file_errors_name_the_file(tmp_path, capsys, no_solve):
    # A non-UTF-8 file, a missing file and a bad key each name the file.
    bad = tmp_path / "latin1.toml"
    bad.write_bytes(b"# \x82 caf\xe9\n")
    assert main(["run", str(bad), "-o", str(tmp_path / "r.npz")]) == 2
    err = _error(capsys)
    assert str(bad) in err and "not UTF-8" in err and "0x82" in err
    assert main(["run", str(tmp_path / "missing.toml"), "-o", str(tmp_path / "r.npz")]) == 2
    assert "missing.toml: cannot read" in _error(capsys)
    wrong = tmp_path / "wrong.toml"
    wrong.write_text(SCENE.replace("mass = 100.0", "weight = 100.0"))
    assert main(["run", str(wrong), "-o", str(tmp_path / "r.npz")]) == 2
    err = _error(capsys)
    assert str(wrong) in err and "end_body.weight" in err


def test_mc_output_directory_checked_first(scene_path, tmp_path, capsys, no_solve):
    # An existing file, or a directory holding other files, is refused by name before the sweep starts.
    (scene_path.parent / "s.toml").write_text(SCENE + UNCERTAINTY)
    assert main(["mc", str(scene_path.parent / "s.toml"), "--out", str(scene_path)]) == 2
    assert f"--out {scene_path}: exists and is not a directory" in _error(capsys)
    assert main(["mc", str(scene_path.parent / "s.toml"), "--out", str(tmp_path)]) == 2
    assert "holds other files and no settings.json" in _error(capsys)
    assert main(["mc", str(scene_path), "--out", str(tmp_path / "new")]) == 2
    assert "no [uncertainty] section" in _error(capsys)
    assert not (tmp_path / "new").exists()


def test_ctrl_c_is_one_line_and_exit_130(scene_path, tmp_path, monkeypatch, capsys):
    # An interrupted run exits 130 with one line; an interrupted sweep says that rerunning it resumes.
    import jtether._montecarlo
    import jtether._simulate

    def interrupt(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(jtether._simulate, "simulate", interrupt)
    assert main(["run", str(scene_path), "-o", str(tmp_path / "r.npz"), "-q"]) == 130
    assert _error(capsys) == "jtether: interrupted\n"
    assert not (tmp_path / "r.npz").exists()
    mc_scene = tmp_path / "mc.toml"
    mc_scene.write_text(SCENE + UNCERTAINTY)
    monkeypatch.setattr(jtether._montecarlo, "monte_carlo", interrupt)
    assert main(["mc", str(mc_scene), "--out", str(tmp_path / "mc"), "-q"]) == 130
    assert "the same command resumes the sweep" in _error(capsys)


def test_version_help_and_warning_format(capsys):
    # --version names the package's version; every run option has help; a warning is one line, no source.
    with pytest.raises(SystemExit):
        main(["--version"])
    assert capsys.readouterr().out.strip() == f"jtether {jt.__version__}"
    with pytest.raises(SystemExit):
        main(["run", "--help"])
    text = " ".join(capsys.readouterr().out.split())
    for phrase in ("--rtol RTOL relative tolerance", "--atol ATOL absolute tolerance", "--max-steps MAX_STEPS step "
                   "cap", "'dumbbell:elastic'"):
        assert phrase in text
    assert cli._warning_line(UserWarning("w"), UserWarning, "/x.py", 3) == "jtether: warning: w\n"


def test_help_and_version_import_no_jax():
    # `jtether --help`, `--version` and `plot --help` answer in a tenth of a second: the package's names are
    # imported on first use, so the parser needs no JAX (`run --help` reads the model registry, which does).
    probe = ("import sys\nfrom jtether.cli import main\nfor argv in (['--help'], ['--version'], ['plot', '--help']):"
             "\n    try:\n        main(argv)\n    except SystemExit:\n        pass\nassert 'jax' not in sys.modules, "
             "sorted(m for m in sys.modules if m.startswith('jax'))")
    done = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr


@pytest.mark.parametrize("jax_first", [True, False])
def test_float64_whether_jax_is_imported_before_or_after(jax_first):
    # The package turns on float64 by the environment variable when JAX is not yet imported, by its configuration
    # when it is; either way the first array is float64.
    imports = "import jax; import jtether" if jax_first else "import jtether; import jax"
    probe = f"{imports}\nimport jax.numpy as jnp\nassert jnp.ones(1).dtype == jnp.float64\nassert jtether.Scene"
    clean = {k: v for k, v in os.environ.items() if k != "JAX_ENABLE_X64"}  # this process's import set it
    done = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, env=clean)
    assert done.returncode == 0, done.stderr


def _fake_run(t, distance, length, tensions, **extra):
    """A straight line along z of `length` (per time) with its end body at `distance`, two segments."""
    n = len(t)
    pos = np.zeros((n, 3, 3))
    pos[:, 0, 2] = distance
    pos[:, 1, 2] = np.asarray(distance) / 2
    arrays = dict(t=np.asarray(t, float), positions=pos, velocities=np.zeros_like(pos),
                  active=np.ones((n, 3), bool), tensions=np.asarray(tensions, float),
                  length=np.broadcast_to(np.asarray(length, float), (n,)), tether_mass=np.full(n, 1.0),
                  energy=np.zeros(n), dissipated=np.zeros(n), deployer_work=np.zeros(n), force_work=np.zeros(n),
                  remesh_energy=np.zeros(n))
    arrays.update(extra)
    arrays["budget"] = (arrays["energy"] + arrays["dissipated"] - arrays["deployer_work"] - arrays["force_work"]
                        - arrays["remesh_energy"])
    return types.SimpleNamespace(**arrays)


def test_slack_spells_and_excess():
    # As S2: paid out faster than the end body moves away, from the second save to the fourth.
    t = [0.0, 5.0, 3000.0, 4000.0, 6000.0]
    length = [100.0, 110.0, 5050.0, 7000.0, 10000.0]
    distance = [100.1, 105.0, 2284.0, 6900.0, 10010.0]
    tensions = np.ones((5, 2))
    tensions[2] = [0.0, 1.0]
    s = _run_report.slack(_fake_run(t, distance, length, tensions))
    assert s["geometric_spells"] == [(5.0, 4000.0)]
    assert s["worst_time"] == 3000.0 and s["worst_excess"] == pytest.approx(2766.0)
    assert s["no_tension_spells"] == [(3000.0, 3000.0)] and s["most_segments"] == 1 and s["segments"] == 2
    taut = _run_report.slack(_fake_run(t[:2], [100.1, 100.2], 100.0, np.ones((2, 2))))
    assert taut["geometric_spells"] == [] and taut["no_tension_spells"] == []


def test_energy_scale_cannot_vanish():
    # As S4a: E(0) ≈ 6e-25 J (released level with its pivot, at rest); the budget is measured against (M + m)·g·L.
    scene = jt.Scene(jt.UniformGravity(9.80665), jt.Tether(100.0, 0.1, 1e5, jt.Hooke()), jt.EndBody(10.0))
    run = _fake_run([0.0, 1.0], [100.0, 100.0], 100.0, np.ones((2, 2)), energy=np.array([6e-25, 1e-3]),
                    tether_mass=np.full(2, 10.0))
    b = _run_report.energy_budget(run, scene)
    assert b["scale_name"] == "(M + m)·g·L" and b["scale"] == pytest.approx(20 * 9.80665 * 100)
    assert b["change"] == pytest.approx(1e-3) and b["relative_change"] == pytest.approx(1e-3 / b["scale"])


def test_rk4_counts_its_substeps():
    # A fixed-step solver makes one diffrax step a save interval: its steps are intervals × substeps.
    stats = dict(num_steps=50, num_accepted_steps=50, num_rejected_steps=0)
    assert _run_report.solver_steps(stats, dict(solver="SubsteppedRK4", substeps=16))[:3] == (800, 800, 0)
    assert _run_report.solver_steps(stats, dict(solver="Tsit5"))[:3] == (50, 50, 0)


def test_run_writes_beside_its_output_and_redraws(scene_path, tmp_path, monkeypatch, capsys):
    # One tiny run: the figure goes beside -o (not into the cwd), files get the umask's permissions, the summary
    # has the budget against its scale and the slack line, and `jtether plot` redraws the saved run.
    monkeypatch.chdir(tmp_path)
    out = tmp_path / "sub" / "r.npz"
    out.parent.mkdir()
    old = os.umask(0o022)
    try:
        assert main(["run", str(scene_path), "-o", str(out), "-q"]) == 0
    finally:
        os.umask(old)
    text = capsys.readouterr().out
    assert not (tmp_path / "run.png").exists() and (out.parent / "r.png").stat().st_size > 10_000
    assert stat.S_IMODE(out.stat().st_mode) == 0o644
    assert "of the energy scale" in text and "(M + m)·3n²L²" in text and "slack     none" in text
    assert "steps     " in text and f"wrote     {out}, {out.parent / 'r.png'}" in text
    with np.load(out) as data:
        assert data["t"].shape == (11,)
    assert main(["plot", str(out), "-o", str(tmp_path / "again.svg"), "-q"]) == 0
    assert (tmp_path / "again.svg").stat().st_size > 10_000


def test_mc_failing_samples_exit_1_with_valid_json_and_resume_after_a_comment(tmp_path, capsys):
    # A sweep whose samples all fail (max_steps 2) exits 1 with a summary line; summary.json is valid JSON with
    # null for the percentiles; the run options reach settings.json; a comment added to the scene still resumes.
    path = tmp_path / "mc.toml"
    path.write_text(SCENE + UNCERTAINTY)
    args = ["mc", str(path), "--n", "2", "--chunk-size", "2", "--out", str(tmp_path / "mc"), "-q", "--max-steps",
            "2", "--n-saves", "5", "--rtol", "1e-5", "--atol", "1e-5"]
    assert main(args) == 1
    captured = capsys.readouterr()
    assert "jtether: 2 of 2 samples failed (solver_failure 2)" in captured.err
    summary_text = (tmp_path / "mc" / "summary.json").read_text()
    assert "NaN" not in summary_text
    summary = json.loads(summary_text)
    assert summary["n_failed"] == 2 and summary["percentiles"]["theta_max"]["p50"] is None
    settings = json.loads((tmp_path / "mc" / "settings.json").read_text())
    assert (settings["max_steps"], settings["n_saves"], settings["rtol"], settings["atol"]) == (2, 5, 1e-5, 1e-5)
    path.write_text("# a comment\n" + SCENE + UNCERTAINTY)
    assert main(args) == 1
    assert "1 chunk(s) resumed" in capsys.readouterr().out
    path.write_text(SCENE.replace("alpha = 4.0", "alpha = 3.0") + UNCERTAINTY)
    assert main(args) == 2
    assert "other settings (scene)" in _error(capsys)


@pytest.mark.xdist_group("cli_compile_cache")
def test_a_second_process_loads_the_runs_programs_from_the_compilation_cache(scene_path, tmp_path):
    # The cache is on by default, in $XDG_CACHE_HOME/jtether/xla: a first run stores its compiled programs (the
    # solve included: it is built without host callbacks, which XLA cannot store), and a second process running
    # the same scene loads every one of them instead of compiling it.
    env = {k: v for k, v in os.environ.items() if k not in ("JAX_COMPILATION_CACHE_DIR", cli.CACHE_VARIABLE,
                                                               "EQX_ON_ERROR")}
    env["XDG_CACHE_HOME"] = str(tmp_path / "home_cache")

    def cache_line(extra_env):
        done = subprocess.run([sys.executable, "-m", "jtether.cli", "run", str(scene_path), "-o",
                               str(tmp_path / "r.npz"), "--plot", ""], capture_output=True, text=True,
                              env=env | extra_env)
        assert done.returncode == 0, done.stderr
        line = next(line for line in done.stdout.splitlines() if line.startswith("cache"))
        loaded, requested = re.fullmatch(r"cache     (\d+) of (\d+) compiled programs loaded from .*, \d+ compiled",
                                         line).group(1, 2)
        return int(loaded), int(requested), line

    loaded, requested, line = cache_line({})
    assert loaded < requested and str(tmp_path / "home_cache" / "jtether" / "xla") in line
    assert any((tmp_path / "home_cache" / "jtether" / "xla").iterdir())
    # The same directory named by the variable: everything loaded.
    loaded, requested_again, _ = cache_line({cli.CACHE_VARIABLE: str(tmp_path / "home_cache" / "jtether" / "xla")})
    assert loaded == requested_again == requested


def test_the_compile_cache_directory_follows_option_variable_jax_default(tmp_path, monkeypatch):
    # Precedence: --compile-cache, $JTETHER_COMPILE_CACHE, $JAX_COMPILATION_CACHE_DIR, then the XDG default; 'off'
    # from the option or the variable turns it off; a default that cannot be created means no cache, a named one
    # that cannot be written is an error naming where it came from.
    for name in (cli.CACHE_VARIABLE, "JAX_COMPILATION_CACHE_DIR"):
        monkeypatch.delenv(name, raising=False)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    assert cli.compile_cache_directory(None) == tmp_path / "xdg" / "jtether" / "xla"
    monkeypatch.setenv("JAX_COMPILATION_CACHE_DIR", str(tmp_path / "jax"))
    assert cli.compile_cache_directory(None) == tmp_path / "jax"
    monkeypatch.setenv(cli.CACHE_VARIABLE, str(tmp_path / "ours"))
    assert cli.compile_cache_directory(None) == tmp_path / "ours"
    assert cli.compile_cache_directory(str(tmp_path / "option")) == tmp_path / "option"
    assert cli.compile_cache_directory("off") is None
    monkeypatch.setenv(cli.CACHE_VARIABLE, "off")
    assert cli.compile_cache_directory(None) is None
    monkeypatch.setenv(cli.CACHE_VARIABLE, "/proc/cache")
    with pytest.raises(cli.UsageError, match=f"{cli.CACHE_VARIABLE}=/proc/cache: cannot write a compilation cache"):
        cli.compile_cache_directory(None)
    for name in (cli.CACHE_VARIABLE, "JAX_COMPILATION_CACHE_DIR"):
        monkeypatch.delenv(name)
    monkeypatch.setenv("XDG_CACHE_HOME", "/proc")
    assert cli.compile_cache_directory(None) is None


def test_without_a_terminal_a_line_says_the_command_is_alive(monkeypatch, capsys):
    # Under a log file (not a terminal) the heartbeat prints the elapsed time and the detail it is given.
    import time

    monkeypatch.setattr(cli, "HEARTBEAT_SECONDS", 0.05)
    with cli._Heartbeat(types.SimpleNamespace(quiet=False), "monte carlo", lambda: "1 of 2 chunks done"):
        time.sleep(0.3)
    assert "jtether: monte carlo: 0 s elapsed, 1 of 2 chunks done\n" in capsys.readouterr().err
    with cli._Heartbeat(types.SimpleNamespace(quiet=True), "quiet"):
        time.sleep(0.15)
    assert capsys.readouterr().err == ""


def test_the_summary_says_what_forces_act_and_their_work():
    import equinox as eqx

    push = jt.Saturated(jt.SumOfForces((jt.ConstantForce([3.0, 4.0, 0.0]), jt.LinearFeedback(0.0, 1.0))), 2.0)
    scene = jt.Scene(jt.HillFrame(1e-3), jt.Tether(10.0, 0.1, 1e3), jt.EndBody(1.0, push, drag_area=0.5),
                     jt.Platform(False, 5.0, jt.ScheduledForce([0.0, 10.0], [[0.0, 0.0, 0.0], [0.0, 0.0, 2.0]])),
                     initial=jt.StraightLine(np.array([0.0, 0.0, 1.0])),
                     atmosphere=jt.ExponentialAtmosphere(1e-11, 5e4))
    run = types.SimpleNamespace(force_work=np.array([0.0, -1.25]))
    assert cli._forces_line(run, scene) == (
        "forces    end body: constant 5 N + linear feedback on its chord limited to 2 N, drag C_dA = 0.5 m²; "
        "platform: scheduled over 0–10 s, at most 2 N; their work -1.25 J")
    plain = eqx.tree_at(lambda s: (s.end_body, s.platform), scene, (jt.EndBody(1.0), jt.Platform(False, 5.0)))
    assert cli._forces_line(run, plain) is None
    conducting = eqx.tree_at(lambda s: (s.tether, s.magnetic_field), plain,
                             (jt.Tether(10.0, 0.1, 1e3, drag_diameter=0.02, current=1.5), jt.MagneticDipole()),
                             is_leaf=lambda x: x is None)
    assert cli._forces_line(run, conducting) == (
        "forces    tether: drag C_d·d = 0.02 m, current 1.5 A; their work -1.25 J")
    eccentric = eqx.tree_at(lambda s: s.field, plain, jt.HillFrame(1e-3, eccentricity=0.05))
    assert cli._forces_line(run, eccentric) == "forces    frame: eccentric orbit, e = 0.05; their work -1.25 J"
