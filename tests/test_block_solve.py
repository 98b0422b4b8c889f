"""The structured linear solve of the implicit solvers' stage Newton (jtether/_block_solve.py) and the node layouts
the chain models declare for it.

Checked:
- the solve and its transpose equal a dense solve of the same block-tridiagonal-with-border matrix: one block,
  13 blocks of 2 with border rows at both ends, 40 blocks of 6 with a border row inside (round-off: 1e-12 relative on
  matrices of condition ~10);
- each chain model's `jacobian_layout` covers the sparsity of its vector field's Jacobian (every entry outside
  the declared blocks and border is exactly zero) on the scene kinds that couple beyond neighbours: a damped
  line (the dissipation accumulator); a free platform, a feedback force on the end body and a conducting tether
  (the current reads both ends); a reel with a current (the length states read the end body and the exit
  tension); and the structured solve
  of the stage matrix I − h·a·J built from that Jacobian equals the dense one;
- a Kvaerno5 run with the structured solve equals one with the dense LU to the step-size controller's tolerance
  (the two Newton iterations converge to the same roots; only round-off and the iteration count differ);
- Newmark's layout (the model's without its position leaves: its unknowns are the rates of (p, *rest)) covers
  the sparsity of its Newton matrix ∂/∂k [F_rest(q(k), rest(k))], q affine in the drift of k and rest in k, and a
  Newmark run with the structured solve equals one with the dense LU;
- the strain models' `stiff_layout` covers their stiff part's Jacobian (zero rows outside ε and ε̇, neighbours only
  within), on a perturbed damped 3-D line and on a padded deploying chain, and the implicit–explicit stage solve
  (`StiffBlockTridiagonal`) and its transpose equal the dense solve of I − c·∂g/∂y there (c·|∂g/∂y| up to 10³, a
  stiff stage: 1e-10 relative).
"""

import equinox as eqx
import jax
import jax.numpy as jnp
import lineax as lx
import numpy as np
import pytest

import jtether as jt
from helpers import OMEGA
from jtether._block_solve import BlockLayout, BorderedBlockTridiagonal, StiffBlockTridiagonal, StiffLayout
from jtether._choice import NEWMARK_STRUCTURED_MIN_BLOCKS, STRUCTURED_MIN_BLOCKS, linear_solver_for, newmark_for

from jtether._chord_esdirk import ChordKvaerno5


def _flat(tree):
    return jnp.concatenate([jnp.ravel(leaf) for leaf in jax.tree_util.tree_leaves(tree)])


def _unflat(flat, like):
    leaves, treedef = jax.tree_util.tree_flatten(like)
    parts = jnp.split(jnp.asarray(flat), np.cumsum([leaf.size for leaf in leaves])[:-1])
    return jax.tree_util.tree_unflatten(treedef, [p.reshape(leaf.shape) for p, leaf in zip(parts, leaves)])


def _operator(matrix, like):
    """`matrix` as a lineax operator on pytrees shaped like `like` (flattened in leaf order, as lineax does)."""
    return lx.FunctionLinearOperator(lambda tree: _unflat(jnp.asarray(matrix) @ _flat(tree), like),
                                     jax.eval_shape(lambda: like))


@eqx.filter_jit
def _structured_solves(solver, matrix, rhs):
    """(A⁻¹ rhs, A⁻ᵀ rhs) by a structured solver, compiled: run op by op, its unrolled levels take seconds."""
    state = solver.init(_operator(matrix, rhs), {})
    solution, result, _ = solver.compute(state, rhs, {})
    solution_t, _, _ = solver.compute(solver.transpose(state, {})[0], rhs, {})
    return solution, solution_t, result


def _allowed(layout, like):
    """The mask of entries the layout lets be nonzero."""
    blocks, border = layout.indices(like)
    size = int(_flat(like).size)
    allowed = np.zeros((size, size), bool)
    allowed[border, :] = allowed[:, border] = True
    for i in range(blocks.shape[0]):
        for k in (i - 1, i, i + 1):
            if 0 <= k < blocks.shape[0]:
                allowed[np.ix_(blocks[i], blocks[k])] = True
    return allowed


@pytest.mark.parametrize("rows, width, extra, border_rows", [(1, 6, 0, ()), (13, 2, 2, (0, 12)), (40, 6, 4, (5,))])
def test_solve_and_transpose_match_dense(rows, width, extra, border_rows):
    like = (jnp.zeros((rows, width // 2)), jnp.zeros((rows, width // 2)), jnp.zeros(extra))
    layout = BlockLayout((0, 1), border_rows)
    rng = np.random.default_rng(rows)
    allowed = _allowed(layout, like)
    matrix = np.where(allowed, rng.normal(size=allowed.shape), 0.0) + 10.0 * np.eye(allowed.shape[0])
    rhs = _unflat(rng.normal(size=allowed.shape[0]), like)
    solution, solution_t, result = _structured_solves(BorderedBlockTridiagonal(layout), jnp.asarray(matrix), rhs)
    assert result == lx.RESULTS.successful
    np.testing.assert_allclose(_flat(solution), np.linalg.solve(matrix, _flat(rhs)), rtol=1e-12, atol=1e-13)
    np.testing.assert_allclose(_flat(solution_t), np.linalg.solve(matrix.T, _flat(rhs)), rtol=1e-12, atol=1e-13)


def _scenes():
    hill = jt.HillFrame(OMEGA)
    base = dict(field=hill, end_body=jt.EndBody(20.0), initial=jt.Equilibrium(theta=0.2, theta_rate=1e-4))
    damped = jt.Tether(2000.0, 5e-3, 1e5, jt.KelvinVoigt(0.05))
    thrust = jt.Saturated(jt.LinearFeedback(1e-4, 0.02), 0.05)
    return {
        "damped": (jt.Scene(tether=damped, **base), jt.Bead(STRUCTURED_MIN_BLOCKS)),
        "free platform, feedback force, current": (
            jt.Scene(tether=jt.Tether(2000.0, 5e-3, 1e5, current=1.0), magnetic_field=jt.MagneticDipole(),
                     platform=jt.Platform(False, 500.0), **{**base, "end_body": jt.EndBody(20.0, thrust)}),
            jt.Bead(9)),
        "reel, current": (jt.Scene(tether=jt.Tether(2000.0, 5e-3, 1e5, jt.KelvinVoigt(0.05), current=1.0),
                                   magnetic_field=jt.MagneticDipole(),
                                   deployer=jt.Reel(0.02, 0.1, 5000.0, jt.TensionLaw(4.0, 2.0, 1000.0), min_length=5.0),
                                   **base), 9),
    }


@pytest.mark.parametrize("name", list(_scenes()))
def test_layout_covers_the_jacobian(name):
    scene, model = _scenes()[name]
    if isinstance(model, int):
        model = jt.DeployingBead.for_scene(scene, model)
        y0, n0 = model.initial_state(scene)
        args = (scene, n0)
    else:
        y0, args = model.initial_state(scene), scene
    layout = model.jacobian_layout(scene)
    # Off the initial state (a straight line at equilibrium), so that no coupling vanishes by symmetry.
    rng = np.random.default_rng(1)
    y = _unflat(_flat(y0) * (1.0 + 1e-3 * rng.normal(size=_flat(y0).size)), y0)
    jacobian = np.asarray(jax.jit(jax.jacfwd(lambda flat: _flat(model.vector_field(10.0, _unflat(flat, y0), args))))(
        _flat(y)))
    allowed = _allowed(layout, y0)
    assert np.all(jacobian[~allowed] == 0.0), np.argwhere((jacobian != 0.0) & ~allowed)[:5]
    assert np.count_nonzero(jacobian[allowed]) > 0
    stage = np.eye(jacobian.shape[0]) - 0.3 * jacobian
    rhs = _unflat(rng.normal(size=stage.shape[0]), y0)
    solution, _, _ = _structured_solves(BorderedBlockTridiagonal(layout), jnp.asarray(stage), rhs)
    np.testing.assert_allclose(_flat(solution), np.linalg.solve(stage, _flat(rhs)), rtol=1e-10, atol=1e-12)


def test_layout_refuses_rows_it_does_not_have():
    like = (jnp.zeros((4, 3)), jnp.zeros((4, 3)))
    with pytest.raises(ValueError, match=r"border_rows must be node rows in \[0, 4\)"):
        BlockLayout((0, 1), (4,)).indices(like)
    with pytest.raises(ValueError, match="node leaves must share"):
        BlockLayout((), ()).indices(like)
    with pytest.raises(ValueError, match="rows_per_block must be an integer ≥ 1"):
        BlockLayout((0, 1), (), rows_per_block=0)
    with pytest.raises(ValueError, match="do not split into blocks of rows_per_block = 3"):
        BlockLayout((0, 1), (), rows_per_block=3).indices(like)


def test_linear_solver_choice():
    scene = _scenes()["damped"][0]
    assert isinstance(linear_solver_for(scene, jt.Bead(STRUCTURED_MIN_BLOCKS)), BorderedBlockTridiagonal)
    assert linear_solver_for(scene, jt.Bead(STRUCTURED_MIN_BLOCKS - 1)) is None  # dense LU
    assert linear_solver_for(scene, jt.Ritz(4)) is None  # no layout: dense
    chain, elements = NEWMARK_STRUCTURED_MIN_BLOCKS[1], NEWMARK_STRUCTURED_MIN_BLOCKS[2]
    structured = newmark_for(scene, jt.Bead(chain)).root_finder.linear_solver
    assert isinstance(structured, BorderedBlockTridiagonal) and structured.layout.node_leaves == (0,)
    hermite = newmark_for(scene, jt.Hermite(elements))
    assert isinstance(hermite.root_finder.linear_solver, BorderedBlockTridiagonal)
    assert hermite.rates_residual is not None and hermite.root_finder.linear_solver.layout.rows_per_block == 2
    for model in (jt.Bead(chain - 1), jt.Hermite(elements - 1), jt.Ritz(4)):
        solver = newmark_for(scene, model)
        assert not isinstance(solver.root_finder.linear_solver, BorderedBlockTridiagonal)
        assert solver.rates_residual is None  # the vector field itself


def _newmark_scenes():
    """The chain scenes above that Newmark runs, and Hermite elements (in the mass form) on a damped deployment, a
    free platform with a feedback force and a current, and a reel with a current (ℓ, ℓ̇ states)."""
    cases = {name: case for name, case in _scenes().items() if not isinstance(case[1], int)}
    hill = jt.HillFrame(OMEGA)
    base = dict(field=hill, end_body=jt.EndBody(20.0), initial=jt.Equilibrium(theta=0.2, theta_rate=1e-4))
    damped = jt.Tether(2000.0, 5e-3, 1e5, jt.KelvinVoigt(0.05))
    conducting = jt.Tether(2000.0, 5e-3, 1e5, jt.KelvinVoigt(0.05), current=1.0)
    thrust = jt.Saturated(jt.LinearFeedback(1e-4, 0.02), 0.05)
    cases["hermite, deploying"] = (jt.Scene(tether=damped, deployer=jt.Exponential(3e-4, 8000.0), **base),
                                   jt.Hermite(5))
    cases["hermite, free platform, feedback force, current"] = (
        jt.Scene(tether=conducting, magnetic_field=jt.MagneticDipole(), platform=jt.Platform(False, 500.0),
                 **{**base, "end_body": jt.EndBody(20.0, thrust)}), jt.Hermite(4))
    cases["hermite, reel, current"] = (
        jt.Scene(tether=conducting, magnetic_field=jt.MagneticDipole(),
                 deployer=jt.Reel(0.02, 0.1, 5000.0, jt.TensionLaw(4.0, 2.0, 1000.0), min_length=5.0), **base),
        jt.Hermite(4))
    return cases


# Two of the Hermite cases `-m slow` (their compiles, ~9 s each); the reel with a current, which has every kind of
# border (the length states, the end body's row through the current, the accumulators), stays in the default run.
@pytest.mark.parametrize("name", [pytest.param(name, marks=pytest.mark.slow)
                                  if name in ("hermite, deploying", "hermite, free platform, feedback force, current")
                                  else name for name in _newmark_scenes()])
def test_newmark_layout_covers_its_newton_matrix(name):
    # Newmark's unknown k is the step's increment of the rest (p, *accumulators); the positions follow it through
    # the drift: q = q0 + c·drift(k). Its Newton matrix is ∂/∂k of the model's rates residual E(t, y(k), g0 + k)
    # (for a chain g − F_rest, up to the identity; for Hermite elements the mass form M g − F).
    scene, model = _newmark_scenes()[name]
    y0 = model.initial_state(scene)
    rng = np.random.default_rng(2)
    y = _unflat(_flat(y0) * (1.0 + 1e-3 * rng.normal(size=_flat(y0).size)) + 1e-4 * rng.normal(size=_flat(y0).size),
                y0)
    q, rest = y[0], y[1:]
    rates0 = model.vector_field(10.0, y, scene)[1:]

    def residual(flat):
        k = _unflat(flat, rest)
        moved = (jax.tree_util.tree_map(lambda a, b: a + 0.7 * b, q, model.drift(k, scene)),
                 *jax.tree_util.tree_map(jnp.add, rest, k))
        return _flat(model.rates_residual(10.0, moved, jax.tree_util.tree_map(jnp.add, rates0, k), scene))

    layout = newmark_for(scene, model, min_blocks=1).root_finder.linear_solver.layout
    jacobian = np.asarray(jax.jit(jax.jacfwd(residual))(jnp.zeros(_flat(rest).size)))
    allowed = _allowed(layout, rest)
    assert np.all(jacobian[~allowed] == 0.0), np.argwhere((jacobian != 0.0) & ~allowed)[:5]
    assert np.count_nonzero(jacobian[allowed]) > 0
    rhs = _unflat(rng.normal(size=jacobian.shape[0]), rest)
    solution, _, _ = _structured_solves(BorderedBlockTridiagonal(layout), jnp.asarray(jacobian), rhs)
    np.testing.assert_allclose(_flat(solution), np.linalg.solve(jacobian, _flat(rhs)), rtol=1e-10, atol=1e-12)


@pytest.mark.slow
def test_kvaerno5_structured_equals_dense():
    # Slow (20 s; the default run is at its 10-minute budget): the solve itself is checked against dense above.
    scene, model = _scenes()["damped"]
    run = dict(t1=300.0, n_saves=2, rtol=1e-9, atol=1e-9)
    structured = jt.simulate(scene, model, solver=ChordKvaerno5(linear_solver_for(scene, model)), **run)
    dense = jt.simulate(scene, model, solver=ChordKvaerno5(), **run)
    # Both runs meet rtol 1e-9 locally; their end bodies differ by the global error of either, ≪ 1e-6 of L.
    difference = float(np.max(np.abs(np.asarray(structured.positions[-1] - dense.positions[-1]))))
    assert difference < 1e-6 * 2000.0, difference


@pytest.mark.slow
@pytest.mark.parametrize("name", ["damped", "hermite, deploying"])
def test_newmark_structured_equals_dense(name):
    # Slow (the compiles): as the Kvaerno5 test above, for Newmark's Newton steps: a chain (the vector field's
    # rows), and Hermite elements paying out 2 km → 8 km (the mass form's rows against the dense M⁻¹F).
    scene, model = _newmark_scenes()[name]
    model = (jt.Bead(NEWMARK_STRUCTURED_MIN_BLOCKS[1]) if name == "damped"
             else jt.Hermite(NEWMARK_STRUCTURED_MIN_BLOCKS[2]))
    run = dict(t1=300.0, n_saves=2, rtol=1e-9, atol=1e-9)
    structured = jt.simulate(scene, model, solver=newmark_for(scene, model), **run)
    dense = jt.simulate(scene, model, solver=newmark_for(scene, model, min_blocks=10**9), **run)
    # Newmark's global error is rtol^(2/3)-sized (docs/hermite.md §5): 1e-6 of the length bounds both runs'.
    difference = float(np.max(np.abs(np.asarray(structured.positions[-1] - dense.positions[-1]))))
    assert difference < 1e-6 * float(dense.length[-1]), difference
    assert abs(structured.stats["num_steps"] - dense.stats["num_steps"]) <= 0.02 * dense.stats["num_steps"]


def _strain_cases():
    damped = jt.Scene(jt.HillFrame(OMEGA), jt.Tether(2000.0, 5e-3, 1e5, jt.KelvinVoigt(0.05)), jt.EndBody(20.0),
                      initial=jt.Equilibrium(theta=0.2, phi=0.1, theta_rate=1e-4))
    deploying = jt.Scene(jt.HillFrame(OMEGA), jt.Tether(100.0, 1e-4, 1e4, jt.KelvinVoigt(1.0)), jt.EndBody(100.0),
                         initial=jt.Equilibrium(0.05), deployer=jt.SmoothProfile(1e4, 300.0, (2.0, 2.0)))
    return {"strain, damped 3-D": (damped, jt.Strain(6)),
            "deploying strain, padded": (deploying, jt.DeployingStrain.for_scene(deploying, 3, capacity=8))}


@pytest.mark.parametrize("name", list(_strain_cases()))
def test_stiff_layout_covers_the_stiff_part_and_solves_its_stage(name):
    scene, model = _strain_cases()[name]
    if model.remeshes(scene):
        y0, n0 = model.initial_state(scene)
        args = (scene, n0)
        assert n0 + 1 < model.capacity_cells + 1  # padding rows present
    else:
        y0, args = model.initial_state(scene), scene
    layout = model.stiff_layout(scene)
    rng = np.random.default_rng(2)
    y = _unflat(_flat(y0) + 1e-3 * rng.normal(size=_flat(y0).size) * (1.0 + np.abs(_flat(y0))), y0)
    jacobian = np.asarray(jax.jit(jax.jacfwd(lambda flat: _flat(model.stiff_part(10.0, _unflat(flat, y0), args))))(
        _flat(y)))
    stiff = layout.indices(y0)
    allowed = np.zeros(jacobian.shape, bool)
    for i in range(stiff.shape[0]):
        allowed[stiff[i], :] = True  # a stiff row may read any variable (B reads the tangents)
        for k in range(stiff.shape[0]):
            if abs(i - k) > 1:
                allowed[np.ix_(stiff[i], stiff[k])] = False
    assert np.all(jacobian[~allowed] == 0.0), np.argwhere((jacobian != 0.0) & ~allowed)[:5]
    stage = np.eye(jacobian.shape[0]) - 1e3 / np.max(np.abs(jacobian)) * jacobian
    rhs = _unflat(rng.normal(size=stage.shape[0]), y0)
    solution, solution_t, result = _structured_solves(StiffBlockTridiagonal(layout), jnp.asarray(stage), rhs)
    assert result == lx.RESULTS.successful
    for got, matrix in ((solution, stage), (solution_t, stage.T)):
        exact = np.linalg.solve(matrix, _flat(rhs))
        np.testing.assert_allclose(_flat(got), exact, rtol=1e-10, atol=1e-10 * np.max(np.abs(exact)))


def test_stiff_layout_refuses_columns_it_does_not_have():
    like = (jnp.zeros((4, 3)), jnp.zeros((4, 3)))
    with pytest.raises(ValueError, match="distinct indices into a node's 6 variables"):
        StiffLayout(BlockLayout((0, 1)), (2, 6)).indices(like)
    with pytest.raises(ValueError, match="no border"):
        StiffLayout(BlockLayout((0, 1), (0,)), (2,)).indices(like)
