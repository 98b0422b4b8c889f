"""The engine's design as statements that can fail: no import cycle, models read through their interface (no
class checks outside `jtether/_models/`), one registry for specs, messages and help, one meaning of `capacity`,
and the model-side facts the interface reports (the tension at the ends of a continuum model, the lumping the
default-model rule reads)."""

import ast
from pathlib import Path

import jax.numpy as jnp
import numpy as np
import pytest

import jtether as jt
from helpers import OMEGA

PACKAGE = Path(jt.__file__).parent


def _modules():
    return {p: ast.parse(p.read_text()) for p in PACKAGE.rglob("*.py")}


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(PACKAGE.parent).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _imports(path: Path, tree: ast.Module) -> set[str]:
    """The jtether modules `path` imports, at module level or deferred inside functions."""
    package = _module_name(path) if path.name == "__init__.py" else _module_name(path).rpartition(".")[0]
    found = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and node.level:
            base = package.split(".")
            base = base[: len(base) - (node.level - 1)] if node.level > 1 else base
            target = ".".join(base + ([node.module] if node.module else []))
            names = [f"{target}.{alias.name}" for alias in node.names]
            found |= {n for n in names if (PACKAGE.parent / n.replace(".", "/")).with_suffix(".py").exists()
                      or (PACKAGE.parent / n.replace(".", "/") / "__init__.py").exists()} or {target}
        elif isinstance(node, ast.ImportFrom) and (node.module or "").startswith("jtether"):
            found.add(node.module)
    return found - {_module_name(path)}


def test_no_import_cycle_in_the_package():
    # Arrows point one way: a cycle (even through an import deferred into a function) means two modules that
    # cannot be understood, tested or replaced apart. The package's __init__ files only re-export, so they are
    # left out of the graph (a submodule importing its own package's __init__ would otherwise look circular).
    graph = {_module_name(p): {m for m in _imports(p, t) if not (PACKAGE.parent / m.replace(".", "/")).is_dir()}
             for p, t in _modules().items() if p.name != "__init__.py"}
    state, cycles = {}, []

    def visit(node, stack):
        state[node] = "open"
        for nxt in sorted(graph.get(node, ())):
            if state.get(nxt) == "open":
                cycles.append(stack[stack.index(nxt):] + [nxt])
            elif nxt not in state:
                visit(nxt, stack + [nxt])
        state[node] = "done"

    for node in sorted(graph):
        if node not in state:
            visit(node, [node])
    assert not cycles, cycles
    assert "jtether._simulate" in graph["jtether._montecarlo"] or "jtether._prepare" in graph["jtether._montecarlo"]


def _model_class_names():
    names = set()
    for name in dir(jt):
        obj = getattr(jt, name)
        if isinstance(obj, type) and issubclass(obj, jt.AbstractTetherModel) and obj is not jt.AbstractTetherModel:
            names.add(name)
    return names


def test_no_concrete_model_class_is_checked_outside_the_models():
    # Everything downstream of the models asks them what they can do (capabilities on the interface); an
    # isinstance check on a concrete model class outside jtether/_models/ would mean a new model must edit it.
    concrete = _model_class_names()
    assert {"Bead", "DeployingBead", "Ritz", "Hybrid", "RigidDumbbell", "ElasticDumbbell"} <= concrete
    offenders = []
    for path, tree in _modules().items():
        if "_models" in path.parts:
            continue
        for node in ast.walk(tree):
            if isinstance(node, ast.Call) and getattr(node.func, "id", None) in ("isinstance", "issubclass"):
                checked = {n.id for n in ast.walk(node.args[1]) if isinstance(n, ast.Name)}
                checked |= {n.attr for n in ast.walk(node.args[1]) if isinstance(n, ast.Attribute)}
                if checked & concrete:
                    offenders.append(f"{path.name}:{node.lineno}")
    assert not offenders, offenders


SPECS = {"bead:3": "bead", "ritz:2": "ritz", "dumbbell": "dumbbell", "dumbbell:elastic": "dumbbell"}


def test_the_registry_is_the_one_list_of_models():
    usages = [u for entry in jt.registered_models() for u in entry.usages]
    assert {"bead:N", "ritz:m", "hybrid:m,N", "dumbbell", "dumbbell:elastic"} <= set(usages)
    with pytest.raises(ValueError) as err:
        jt.model_from_spec("nonsense:3")
    for usage in usages:  # the message lists every registered family
        assert repr(usage) in str(err.value)
    from jtether.cli import _model_help

    help_text = _model_help("run.model")
    assert all(repr(u) in help_text for u in usages)
    for spec, prefix in SPECS.items():
        model = jt.model_from_spec(spec)
        assert model.spec == spec and model.spec.partition(":")[0] == prefix
    for bad, match in (("bead:0", "bead:N"), ("bead:x", "bead:N"), ("ritz:", "ritz:m"), ("hybrid:2", "hybrid:m,N"),
                       ("dumbbell:soft", "dumbbell")):
        with pytest.raises(ValueError, match=match):
            jt.model_from_spec(bad)


def _orbit_scene(length=1000.0, deployer=None, law=None):
    kw = {} if deployer is None else dict(deployer=deployer)
    return jt.Scene(jt.HillFrame(OMEGA), jt.Tether(length, 1e-3, 1e4, law or jt.Hooke()), jt.EndBody(20.0),
                    initial=jt.Equilibrium(0.1), **kw)


@pytest.mark.parametrize("spec, deploying", [("bead:3", False), ("bead:3", True), ("dumbbell", False),
                                             ("dumbbell:elastic", True), ("ritz:2", False), ("hybrid:2,4", True)])
def test_capacity_means_the_node_view_segments(spec, deploying):
    # Every model's `observe` returns capacity + 1 node rows (platform included) and capacity segment tensions.
    scene = _orbit_scene(deployer=jt.UniformRate(0.5, 1500.0) if deploying else None)
    model = jt.model_from_spec(spec, scene).sized_for(scene)
    y0 = model.initial_state(scene)
    args = scene
    if model.remeshes(scene):
        y0, n0 = y0
        args = (scene, jnp.asarray(n0))
    nodes = model.observe(0.0, y0, args)
    assert nodes.positions.shape == (model.capacity + 1, 3)
    assert nodes.tensions.shape == (model.capacity,)


def test_ritz_reports_its_own_tension_at_the_ends():
    # A 20 km line at rest along the local vertical: the continuum's static Hooke solution (docs/references.md)
    # is z(s) = A sin ks from the platform, k² = 3ω²ρ/EA, with T(L) = 3ω²M z(L) at the end body, so
    # A = EA/(EA k cos kL − 3ω²M sin kL), T(0) = EA(Ak − 1) and T(L) = 3ω²M A sin kL. ritz:6 represents sin ks
    # to (kL)^7/7! ≈ 1e-9 relative; its end tensions must match to 1e-7. The old report, the mean tension of
    # the first of 20 display segments, was 1e-4 low at the platform.
    L, rho, EA, M = 20_000.0, 5e-4, 2e4, 50.0
    scene = jt.Scene(jt.HillFrame(OMEGA), jt.Tether(L, rho, EA), jt.EndBody(M), initial=jt.Equilibrium())
    k = np.sqrt(3 * OMEGA**2 * rho / EA)
    A = EA / (EA * k * np.cos(k * L) - 3 * OMEGA**2 * M * np.sin(k * L))
    exact_platform, exact_end = EA * (A * k - 1), 3 * OMEGA**2 * M * A * np.sin(k * L)
    model = jt.Ritz(6)
    platform, end = (float(x) for x in model.end_tensions(0.0, model.initial_state(scene), scene))
    assert abs(platform / exact_platform - 1) < 1e-7, (platform, exact_platform)
    assert abs(end / exact_end - 1) < 1e-7, (end, exact_end)
    traj = jt.simulate(scene, model, t1=1.0, n_saves=2, solver="tsit5")
    assert abs(float(traj.tension_platform[0]) / exact_platform - 1) < 1e-7
    assert abs(float(traj.tension_end_body[0]) / exact_end - 1) < 1e-7


def test_the_massless_deploying_link_is_scored_as_the_elastic_dumbbell():
    # DeployingBead(massless=True) is the elastic dumbbell under a changing length: the default-model rule has no
    # fit for it there (its variable-length fit is for beads), so it must refuse rather than score it as bead:1.
    scene = _orbit_scene(deployer=jt.UniformRate(0.5, 1500.0))
    link = jt.DeployingBead.elastic_dumbbell(scene)
    assert link.lumping == jt.Lumping("elastic")
    with pytest.raises(ValueError, match="dumbbell:elastic under a changing length"):
        jt.model_error_estimate(scene, link, 100.0)
    assert jt.model_error_estimate(scene, "bead:4", 100.0) > 0


def test_tether_law_defaults_to_hooke_as_in_scene_files():
    assert isinstance(jt.Tether(100.0, 0.01, 1e4).law, jt.Hooke)
    text = "[field]\nkind = 'hill'\naltitude = 400e3\n[tether]\nlength = 100.0\ndensity = 0.01\nEA = 1e4\n" \
           "[end_body]\nmass = 10.0\n"
    assert jt.parse_scene(text).scene.tether.law == jt.Tether(100.0, 0.01, 1e4).law


def test_simulate_and_monte_carlo_share_their_defaults():
    import inspect

    from jtether import _defaults

    sim = inspect.signature(jt.simulate).parameters
    runs = inspect.signature(jt.run_samples).parameters
    # rtol and atol default to None: the engine resolves them (to RTOL and ATOL, or model='auto''s tolerance rule).
    for name, value in (("n_saves", _defaults.N_SAVES), ("rtol", None), ("atol", None),
                        ("max_steps", _defaults.MAX_STEPS), ("accuracy", _defaults.ACCURACY)):
        assert sim[name].default == runs[name].default == value, name
    run = jt.RunSettings()
    assert (run.n_saves, run.rtol, run.atol, run.max_steps, run.accuracy) == (
        _defaults.N_SAVES, None, None, _defaults.MAX_STEPS, _defaults.ACCURACY)
    from jtether._prepare import prepare

    settings = prepare(_orbit_scene(), "bead:3", t1=10.0).settings
    assert (settings["rtol"], settings["atol"]) == (_defaults.RTOL, _defaults.ATOL)


def test_bad_integer_settings_are_refused_alike():
    scene = _orbit_scene()
    for kwargs, match in ((dict(max_steps=True), "max_steps must be an integer"),
                          (dict(n_saves=True), "n_saves must be an integer"),
                          (dict(capacity=5), "capacity sizes the padded rows")):
        with pytest.raises(ValueError, match=match):
            jt.simulate(scene, "bead:3", t1=10.0, **kwargs)
        with pytest.raises(ValueError, match=match):
            jt.run_samples(scene, "bead:3", {"end_body.mass": np.array([20.0])}, t1=10.0, **kwargs)


def test_a_capacity_failure_names_the_node_rows():
    # The message is built from the model's own `max_active` (a remeshing model's row count), read through the
    # interface; a fixed-length model has no rows to run out of.
    from jtether._solve import failure_reason

    scene = jt.Scene(jt.HillFrame(OMEGA), jt.Tether(100.0, 1e-4, 1e4, jt.KelvinVoigt(1.0)), jt.EndBody(100.0),
                     deployer=jt.UniformRate(0.1, 600.0))
    model = jt.DeployingBead.for_scene(scene, 3)
    reason = failure_reason(jt.RESULTS.capacity_exceeded, scene, model, None)
    assert f"capacity of {model.max_active} node rows" in reason
    fixed = jt.Scene(scene.field, scene.tether, scene.end_body)
    assert "capacity of" not in failure_reason(jt.RESULTS.capacity_exceeded, fixed, jt.Bead(3), None)
