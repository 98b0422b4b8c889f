"""Monte Carlo sweeps: reproducible sampling, distribution moments, batch modes agreeing with a loop, per-sample
failures, resuming, bad [uncertainty] input, the sharded sweep against the unsharded one, and a sweep shared by two
processes (jax.distributed).

Every sweep here uses one scene file (`SCENE`: a 1 km, 100 kg station-keeping scene, elastic dumbbell, Tsit5,
1000 s) with chunks of 4 samples, so that each batch mode compiles once for the whole module (the CLI test and the
failing-sample test reuse the 'map' executable)."""

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import jax
import numpy as np
import pytest
import scipy.stats

import jtether as jt
from helpers import LIBRATION_TOML, OMEGA
from jtether._montecarlo import resolved_batch
from jtether._prepare import prepare
from jtether.cli import main

SCENE = '\nname = "mc test"\n' + LIBRATION_TOML + """
[run]
t1 = 1000.0
n_saves = 21
model = "dumbbell:elastic"
solver = "tsit5"
rtol = 1e-7
atol = 1e-7
max_steps = 20000

[uncertainty]
"tether.EA" = { dist = "lognormal", median = 1e4, sigma = 0.1 }
"end_body.mass" = { dist = "normal", mean = 100.0, std = 5.0, low = 80.0 }
"initial.theta" = { dist = "uniform", low = 0.05, high = 0.1 }
"tether.law.alpha" = { dist = "normal", mean = 4.0, std = 0.5, low = 0.0 }
"""
N, CHUNK = 8, 4


# Runs batched differently agree to the solver's tolerance, not to round-off: vectorised and scalar code round
# differently, which can flip an accept/reject decision and change the step sequence. With rtol = atol = 1e-7 on
# positions scaled by L, θ is known to ~1e-7 rad, the strain to ~1e-7 and so the tension to EA·1e-7 = 1e-3 N, and
# the budget error (itself ~1e-8, solver noise) to ~1e-7 of |E(0)|. (Observed: θ within 1e-11, tension 2e-4 N.)
SOLVER_TOL = dict(theta=1e-7, tension=2e-3, budget=1e-7)


def assert_same_to_solver_tolerance(theta, summaries, theta_ref, summaries_ref):
    np.testing.assert_allclose(theta, theta_ref, rtol=0, atol=SOLVER_TOL["theta"])
    for name, ref in summaries_ref.items():
        atol = dict(tension_max=SOLVER_TOL["tension"], tension_min=SOLVER_TOL["tension"],
                    budget_error=SOLVER_TOL["budget"]).get(name, SOLVER_TOL["theta"])
        np.testing.assert_allclose(summaries[name], ref, rtol=0, atol=atol, err_msg=name)


def run_options(sf):
    r = sf.run
    return dict(t1=r.t1, solver=r.solver, n_saves=r.n_saves, rtol=r.rtol, atol=r.atol, max_steps=r.max_steps)


@pytest.fixture(scope="module")
def scene_file():
    return jt.parse_scene(SCENE)


@pytest.fixture(scope="module")
def sweep(scene_file, tmp_path_factory):
    """The reference sweep ('map', batch size 2), written to a directory."""
    out = tmp_path_factory.mktemp("sweep")
    result = jt.monte_carlo(scene_file, "dumbbell:elastic", None, N, 0, batch="map", batch_size=2,
                            chunk_size=CHUNK, out_dir=out, **run_options(scene_file))
    return result, out


def test_sampling_is_reproducible_from_the_key(scene_file):
    u = scene_file.uncertainty
    a, b = jt.sample(jax.random.key(3), u, 16), jt.sample(3, u, 16)
    c = jt.sample(4, u, 16)
    for path in u.parameters:
        np.testing.assert_array_equal(a[path], b[path])
        assert not np.any(np.asarray(a[path]) == np.asarray(c[path]))
    # Adding a parameter leaves the draws of the others unchanged (each path folds its own name into the key).
    more = jt.Uncertainty(dict(u.parameters, **{"tether.density": jt.Uniform(1e-4, 2e-4)}))
    d = jt.sample(3, more, 16)
    for path in u.parameters:
        np.testing.assert_array_equal(a[path], d[path])


# Moments from 40 000 draws within 5 standard errors: the standard error of a mean is s/√n, of a standard
# deviation about s/√(2n) (normal data). The draws are fixed by the key, so the test is deterministic; 5 standard
# errors would be exceeded by chance with probability ~6e-7 for another key.
M = 40_000


def _check_mean_std(x, mean, std):
    x = np.asarray(x)
    assert abs(x.mean() - mean) < 5 * std / np.sqrt(M), (x.mean(), mean)
    assert abs(x.std() - std) < 5 * std / np.sqrt(2 * M) * 2, (x.std(), std)  # ×2: non-normal kurtosis


@pytest.mark.parametrize("dist, scipy_dist", [
    (jt.Normal(2.0, 3.0), scipy.stats.norm(2.0, 3.0)),
    (jt.Uniform(-1.0, 3.0), scipy.stats.uniform(-1.0, 4.0)),
    (jt.LogNormal(2.0, 0.5), scipy.stats.lognorm(0.5, scale=2.0)),
    (jt.Normal(2.0, 3.0, low=0.0, high=5.0), scipy.stats.truncnorm(-2 / 3, 1.0, loc=2.0, scale=3.0)),
    (jt.Normal(0.0, 1.0, low=4.0), scipy.stats.truncnorm(4.0, np.inf)),  # far upper tail: the mirrored branch
])
def test_distribution_moments(dist, scipy_dist):
    x = np.asarray(dist.sample(jax.random.key(11), M))
    _check_mean_std(x, scipy_dist.mean(), scipy_dist.std())
    assert scipy.stats.kstest(x, scipy_dist.cdf).pvalue > 1e-3
    low, high, _, _ = dist.support()
    assert np.all((x >= low) & (x <= high))


def test_truncated_lognormal_stays_in_bounds():
    x = np.asarray(jt.LogNormal(1e4, 1.0, low=5e3, high=2e4).sample(jax.random.key(0), M))
    assert x.min() >= 5e3 and x.max() <= 2e4
    # ln X is a standard normal truncated to [ln ½, ln 2] (scaled by σ = 1): compare with scipy.
    ref = scipy.stats.truncnorm(np.log(0.5), np.log(2.0), loc=np.log(1e4))
    assert scipy.stats.kstest(np.log(x), ref.cdf).pvalue > 1e-3


def test_sweep_succeeds_and_writes_its_files(sweep):
    result, out = sweep
    assert result.n == N and result.n_failed == 0 and list(result.status) == ["ok"] * N
    assert sorted(p.name for p in out.iterdir()) == ["chunk_00000.npz", "chunk_00001.npz", "settings.json",
                                                     "summary.json"]
    settings = json.loads((out / "settings.json").read_text())
    assert settings["scene_toml"] == SCENE and settings["n"] == N and "[uncertainty]" in settings["uncertainty_toml"]
    assert json.loads((out / "summary.json").read_text())["n_failed"] == 0
    s = result.summaries
    assert np.all(np.abs(s["budget_error"]) < 1e-5)
    assert np.all(s["tension_min"] > 0) and np.all(s["tension_max"] > s["tension_min"])
    assert np.all(np.isnan(s["deployment_time"]))  # a fixed length
    np.testing.assert_allclose(result.theta[:, 0], result.values["initial.theta"], atol=1e-6)


@pytest.mark.parametrize("batch", ["vmap", "loop"])
def test_batch_modes_equal_map(sweep, scene_file, batch):
    reference, _ = sweep
    result = jt.monte_carlo(scene_file, "dumbbell:elastic", None, N, 0, batch=batch, batch_size=2,
                            chunk_size=CHUNK, **run_options(scene_file))
    assert list(result.status) == ["ok"] * N
    assert_same_to_solver_tolerance(result.theta, result.summaries, reference.theta, reference.summaries)


def test_a_failing_sample_is_reported_and_spoils_no_other(sweep, scene_file):
    reference, _ = sweep
    values = {p: v[:CHUNK].copy() for p, v in reference.values.items()}
    values["tether.EA"][1] = 1e9  # axial mode ~100 rad/s: Tsit5 needs more than max_steps = 20 000
    result = jt.run_samples(scene_file, "dumbbell:elastic", values, batch="map", batch_size=2,
                            **run_options(scene_file))
    assert list(result.status) == ["ok", "solver_failure", "ok", "ok"]
    assert result.reasons[0] == "" and "maximum number of solver steps" in result.reasons[1]
    assert np.all(np.isnan([v[1] for v in result.summaries.values()]))
    keep = [0, 2, 3]
    np.testing.assert_allclose(result.theta[keep], reference.theta[keep], rtol=0, atol=1e-12)
    # The percentiles are over the successful samples: the failed one's NaN neither poisons nor counts.
    assert result.percentiles()["theta_max"]["p50"] == float(np.median(result.summaries["theta_max"][keep]))


def test_resume_equals_an_uninterrupted_sweep(sweep, scene_file, tmp_path):
    reference, out = sweep
    resumed_dir = tmp_path / "resumed"
    shutil.copytree(out, resumed_dir)
    # As a sweep killed while writing its second chunk leaves it: the first chunk, and a temporary file.
    (resumed_dir / "chunk_00001.npz").unlink()
    (resumed_dir / "summary.json").unlink()
    (resumed_dir / "chunk_00001.npz.tmp").write_bytes(b"partial")
    result = jt.monte_carlo(scene_file, "dumbbell:elastic", None, N, 0, batch="map", batch_size=2,
                            chunk_size=CHUNK, out_dir=resumed_dir, **run_options(scene_file))
    assert result.stats["chunks_resumed"] == 1
    np.testing.assert_array_equal(result.theta, reference.theta)
    np.testing.assert_array_equal(result.status, reference.status)
    for name in reference.summaries:
        np.testing.assert_array_equal(result.summaries[name], reference.summaries[name])
    for path in reference.values:
        np.testing.assert_array_equal(result.values[path], reference.values[path])
    # A directory holding another sweep is refused, naming what differs.
    with pytest.raises(ValueError, match="other settings.*key"):
        jt.monte_carlo(scene_file, "dumbbell:elastic", None, N, 1, batch="map", batch_size=2, chunk_size=CHUNK,
                       out_dir=resumed_dir, **run_options(scene_file))


def test_cli_mc(sweep, tmp_path, capsys):
    reference, _ = sweep
    path = tmp_path / "scene.toml"
    path.write_text(SCENE)
    out = tmp_path / "mc"
    assert main(["mc", str(path), "--n", str(N), "--seed", "0", "--out", str(out), "--batch", "map",
                 "--batch-size", "2", "--chunk-size", str(CHUNK), "-q"]) == 0
    text = capsys.readouterr().out
    assert "failed    0 of 8" in text and "theta_max" in text
    assert (out / "histograms.png").stat().st_size > 10_000 and (out / "fan.png").stat().st_size > 10_000
    with np.load(out / "chunk_00001.npz") as chunk:
        np.testing.assert_array_equal(chunk["theta"], reference.theta[CHUNK:])


def bad(line):
    return SCENE.replace('"tether.EA" = { dist = "lognormal", median = 1e4, sigma = 0.1 }', line)


@pytest.mark.parametrize("line, message", [
    ('"tether.foo" = { dist = "normal", mean = 1.0, std = 0.1 }',
     r"unknown uncertainty path 'tether.foo': tether \(Tether\) has parameters \['length', 'density', 'EA', 'law', 'drag_diameter', 'current'\]"),
    ('"tether.law" = { dist = "normal", mean = 1.0, std = 0.1 }', "names KelvinVoigt, not a float parameter"),
    ('"tether.EA[0]" = { dist = "lognormal", median = 1e4, sigma = 0.1 }', "index must address a 1-D array"),
    ('"tether.EA" = { dist = "gamma", k = 1.0 }', r"dist must be one of \['lognormal', 'normal', 'uniform'\]"),
    ('"tether.EA" = { dist = "normal", mean = 1e4, sd = 1.0 }',
     r"unknown key 'uncertainty.tether.EA.sd' for dist 'normal'; accepted keys: \['dist', 'high', 'low', 'mean', "
     r"'std'\]"),
    ('"tether.EA" = { dist = "normal", mean = 1e4 }', "missing required key 'uncertainty.tether.EA.std'"),
    ('"tether.EA" = { dist = "normal", mean = 1e4, std = -1.0, low = 0.0 }',
     r"uncertainty.tether.EA: normal.std must lie in \(0, inf\)"),
    ('"tether.EA" = { dist = "uniform", low = 2e4, high = 1e4 }', "bounds must satisfy low < high"),
    ('"tether.EA" = { dist = "lognormal", median = -1.0, sigma = 0.1 }', r"lognormal.median must lie in \(0, inf\)"),
    ('"tether.EA" = { dist = "normal", mean = 1e4, std = 1e3 }',
     r"normal draws lie in \(-inf, inf\), but the parameter must lie in \(0, inf\)"),
    ('"tether.EA" = { dist = "normal", mean = 1e4, std = 1.0, low = 1e6 }', "hold no probability mass"),
    ('"tether.EA" = { dist = "normal", mean = true, std = 1.0 }', "mean must be a finite number"),
    ('"tether.EA" = 3.0', "must be a table such as"),
])
def test_bad_uncertainty_input(line, message):
    with pytest.raises(ValueError, match=message):
        jt.parse_scene(bad(line))


def test_bad_sweep_arguments_fail_before_compiling(scene_file, tmp_path):
    opts = run_options(scene_file)
    for kwargs, message in [(dict(batch="pmap"), "batch must be one of"), (dict(chunk_size=0), "chunk_size"),
                            (dict(batch_size=0), "batch_size"), (dict(n=0), "n must be an integer")]:
        args = dict(dict(n=N, batch="map"), **kwargs)
        with pytest.raises(ValueError, match=message):
            jt.monte_carlo(scene_file, "dumbbell:elastic", None, args.pop("n"), 0, **args, **opts)
    with pytest.raises(ValueError, match="unknown uncertainty path"):
        jt.run_samples(scene_file, "dumbbell", {"end_body.weight": [1.0]}, t1=10.0)
    path = tmp_path / "s.toml"
    path.write_text(bad('"tether.foo" = { dist = "normal", mean = 1.0, std = 0.1 }'))
    assert main(["mc", str(path), "--out", str(tmp_path / "o")]) == 2


SHARDED = """
import numpy as np, jax, jtether as jt
assert len(jax.devices()) == 2
sf = jt.parse_scene(open({path!r}).read())
r = sf.run
opts = dict(t1=r.t1, solver=r.solver, n_saves=r.n_saves, rtol=r.rtol, atol=r.atol, max_steps=r.max_steps,
            batch="map", batch_size=2, chunk_size=3)
a = jt.monte_carlo(sf, "dumbbell", None, 6, 0, **opts)
b = jt.monte_carlo(sf, "dumbbell", None, 6, 0, devices=jax.devices()[:1], **opts)
assert list(a.status) == list(b.status) == ["ok"] * 6
np.savez({out!r}, theta_a=a.theta, theta_b=b.theta, **{{"a:" + k: v for k, v in a.summaries.items()}},
         **{{"b:" + k: v for k, v in b.summaries.items()}})
"""


@pytest.mark.slow
def test_sharded_equals_unsharded(tmp_path):
    # Slow (19 s: a fresh process compiles twice; the default run is at its 10-minute budget).
    # Chunks of 3 over 2 devices: padded to 4, so the padding is exercised too. The rigid dumbbell: it compiles
    # fastest, and this test pays for two compiles in a fresh process.
    path = tmp_path / "scene.toml"
    path.write_text(SCENE)
    env = dict(os.environ, XLA_FLAGS="--xla_force_host_platform_device_count=2",
               PYTHONPATH=os.pathsep.join([str(Path(jt.__file__).parents[1]), os.environ.get("PYTHONPATH", "")]))
    out = tmp_path / "out.npz"
    proc = subprocess.run([sys.executable, "-c", SHARDED.format(path=str(path), out=str(out))], env=env,
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-3000:]
    with np.load(out) as d:
        a = {k[2:]: d[k] for k in d.files if k.startswith("a:")}
        b = {k[2:]: d[k] for k in d.files if k.startswith("b:")}
        assert_same_to_solver_tolerance(d["theta_a"], a, d["theta_b"], b)


@pytest.mark.slow
def test_two_processes_share_a_resumed_sweep(sweep, tmp_path):
    # Slow (16 s: two spawned processes compile the sweep; the default run is near its 10-minute budget).
    # `jtether mc --processes 2` as two local processes joined by JAX's distributed runtime, resuming the
    # reference sweep's directory with its second chunk deleted: process 0 owns chunk 0 (resumed, not run) and
    # process 1 chunk 1 (run again). Both return the whole sweep; process 0 writes the summary, which equals the
    # reference's, and the rerun chunk equals the reference chunk (the same executable on the same samples).
    import socket

    reference, reference_dir = sweep
    out = tmp_path / "mc"
    shutil.copytree(reference_dir, out)
    (out / "chunk_00001.npz").unlink()
    (out / "summary.json").unlink()
    path = tmp_path / "scene.toml"
    path.write_text(SCENE)
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    env = dict(os.environ, MPLBACKEND="Agg",
               PYTHONPATH=os.pathsep.join([str(Path(jt.__file__).parents[1]), os.environ.get("PYTHONPATH", "")]))
    command = [sys.executable, "-m", "jtether.cli", "mc", str(path), "--n", str(N), "--seed", "0", "--out", str(out),
               "--batch", "map", "--batch-size", "2", "--chunk-size", str(CHUNK), "-q", "--processes", "2",
               "--coordinator", f"127.0.0.1:{port}", "--process-id"]
    procs = [subprocess.Popen(command + [str(i)], env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
             for i in (0, 1)]
    try:
        outputs = [proc.communicate(timeout=300) for proc in procs]
    finally:
        for proc in procs:
            proc.kill()  # a failed or hung pair must not outlive the test (a no-op on a finished process)
    for proc, (stdout, stderr) in zip(procs, outputs):
        assert proc.returncode == 0, stdout + stderr[-3000:]
    assert "1 chunk(s) resumed" in outputs[0][0] and "failed    0 of 8" in outputs[0][0]
    assert "process   1 of 2: 1 of 2 chunks (0 resumed)" in outputs[1][0]
    with np.load(out / "chunk_00001.npz") as chunk:
        np.testing.assert_array_equal(chunk["theta"], reference.theta[CHUNK:])
    assert json.loads((out / "summary.json").read_text()) == json.loads((reference_dir / "summary.json").read_text())


@pytest.mark.slow
def test_capacity_exceeded_is_reported():
    # A uniform deployment 100 m -> 600 m with bead:3 sized for the nominal scene; a sample deploying to 1200 m
    # needs more node rows than that. Slow (a remeshing Kvaerno5 compile, ~35 s here).
    scene = jt.Scene(jt.HillFrame.from_altitude(400e3), jt.Tether(100.0, 1e-4, 1e4, jt.KelvinVoigt(1.0)),
                     jt.EndBody(100.0), initial=jt.Equilibrium(0.05), deployer=jt.UniformRate(0.1, 600.0))
    result = jt.run_samples(scene, "bead:3", {"deployer.final_length": [600.0, 1200.0, 590.0]}, t1=6000.0,
                            solver="kvaerno5", rtol=1e-6, atol=1e-6, batch="map", batch_size=1, n_saves=101)
    assert list(result.status) == ["ok", "capacity_exceeded", "ok"]
    assert "capacity of 3 node rows" in result.reasons[1]
    # Deployment ends at (L1 − L0)/rate = 5000 s and 4900 s; the first save after it (spacing 60 s).
    np.testing.assert_allclose(result.summaries["deployment_time"][[0, 2]], [5040.0, 4920.0])


def test_auto_batch_maps_implicit_solvers_and_vmaps_explicit_ones():
    # The default batch mode (docs/montecarlo.md): lax.map in groups of 4 for an implicit solver, where it beat
    # vmap in each of four runs on bead:10 under Kvaerno5 (1.14–1.28×), vmap for an explicit one (17× a loop on
    # the elastic dumbbell under Tsit5).
    scene = jt.Scene(jt.HillFrame(OMEGA), jt.Tether(1000.0, 1e-4, 1e4, jt.KelvinVoigt(4.0)), jt.EndBody(100.0))
    assert jt.monte_carlo.__kwdefaults__["batch"] == "auto"
    for solver, expected in (("kvaerno5", "map"), ("kencarp4", "map"), ("tsit5", "vmap"), ("dopri8", "vmap")):
        model = "strain:4" if solver == "kencarp4" else "bead:3"
        plan = prepare(scene, model, t1=100.0, solver=solver, sweep=True)
        assert resolved_batch("auto", plan) == expected, solver
        assert resolved_batch("loop", plan) == "loop"
