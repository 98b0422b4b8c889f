"""The linear solve of the implicit (Kvaerno) stage Newton for chain models in O(N): a block-tridiagonal matrix
with a dense border, assembled from a coloured Jacobian and solved by block elimination.

A chain's node couples only to its neighbours (the links), so the Jacobian of its vector field, ordered node by
node, is block tridiagonal with blocks of the node's variables (position and velocity: 6). A few states couple to
everything: the accumulated energies (rows that read every node), the deployed length and its rate (columns every
node reads), an end body and platform whose forces read each other. These form the border:

    [A  B] [x]   [f]
    [C  D] [z] = [g],   A block tridiagonal (n blocks of b × b), B n·b × m, C m × n·b, D m × m.

Assembly costs 3b Jacobian-vector products (the node columns in three colours: columns of nodes three apart
share a product, because no row reads both) and m of each kind for the border (its columns by JVPs, its rows by
VJPs, since a coloured product sums the border rows over all nodes of a colour): 3b + 2m evaluations of the
linearised vector field, each O(N), where the dense Jacobian takes n·b + m. The solve eliminates the border by its
Schur complement S = D − C A⁻¹B and runs block Thomas elimination (forward, then back substitution) on A: O(n b³
+ n b m + m³). A dense LU is O((n b)³): a Kvaerno5 step at bead:100 (601 states) cost 28× one at bead:20 with
it, 3.5× with this solve (docs/benchmark.md, "Implicit steps in O(N)").

Elimination without pivoting (the border's Schur complement alone is solved with partial pivoting) is stable for
the stage matrices I − h·a·∂f/∂y of chains: eliminating the positions leaves I + h·a·C + (h·a)²·K on the
velocities, with C and K the damping and stiffness matrices, positive semi-definite, so every pivot is at least
1 up to the small Coriolis and tidal terms.

A `BlockLayout` says which state leaves are node arrays (leading axis: the node) and which nodes join the border;
the model declares it (`AbstractTetherModel.jacobian_layout`), and a test checks the declaration against the dense
Jacobian of every scene kind."""

from typing import Any

import equinox as eqx
import jax
import jax.numpy as jnp
import jax.scipy.linalg as jsl
import lineax as lx
import numpy as np
from jaxtyping import Array, Float, PyTree


class BlockLayout(eqx.Module):
    """Where the nodes are in a state pytree.

    - `node_leaves`: indices (in `jax.tree_util.tree_leaves` order) of the leaves whose leading axis is the node,
      all with the same number of rows; a node's block is its row of each, in this order.
    - `border_rows`: node rows that couple beyond their neighbours (e.g. an end body whose force reads the
      platform); they join the border with every leaf not in `node_leaves`.
    - `rows_per_block`: how many consecutive rows (after the border rows are taken out) make one node's block,
      for a model whose node carries several rows (Hermite elements: a position and a slope); default 1.
    """

    node_leaves: tuple[int, ...] = eqx.field(static=True)
    border_rows: tuple[int, ...] = eqx.field(static=True, default=())
    rows_per_block: int = eqx.field(static=True, default=1)

    def __check_init__(self):
        if not isinstance(self.rows_per_block, int) or isinstance(self.rows_per_block, bool) or self.rows_per_block < 1:
            raise ValueError(f"rows_per_block must be an integer ≥ 1 (rows a node block holds); got "
                             f"{self.rows_per_block!r}")

    def indices(self, structure: PyTree) -> tuple[np.ndarray, np.ndarray]:
        """(blocks, border): the flat indices (leaves concatenated in order, as lineax ravels them) of the node
        blocks, shape (n, b), and of the border, shape (m,)."""
        leaves = jax.tree_util.tree_leaves(structure)
        sizes = [int(np.prod(leaf.shape)) for leaf in leaves]
        offsets = np.concatenate([[0], np.cumsum(sizes)])
        rows = {leaves[i].shape[0] for i in self.node_leaves}
        if not self.node_leaves or len(rows) != 1:
            raise ValueError(f"node leaves must share their number of rows; got {sorted(rows)}")
        (n_rows,) = rows
        if any(not 0 <= r < n_rows for r in self.border_rows):
            raise ValueError(f"border_rows must be node rows in [0, {n_rows}); got {self.border_rows}")
        per_leaf = []
        for i in self.node_leaves:
            width = sizes[i] // n_rows
            per_leaf.append(offsets[i] + np.arange(n_rows)[:, None] * width + np.arange(width)[None, :])
        all_blocks = np.concatenate(per_leaf, axis=1)
        kept = [r for r in range(n_rows) if r not in set(self.border_rows)]
        if len(kept) % self.rows_per_block:
            raise ValueError(f"the {len(kept)} rows outside the border do not split into blocks of "
                             f"rows_per_block = {self.rows_per_block}")
        blocks = all_blocks[kept].reshape(len(kept) // self.rows_per_block, -1)
        border = np.setdiff1d(np.arange(offsets[-1]), blocks.ravel())
        return blocks, border


class _Factors(eqx.Module):
    # The matrix's blocks (kept so that the transpose can be factored) and its block-Thomas factors.
    lower: Float[Array, "n b b"]  # lower[i] = A[i, i − 1] (lower[0] unused, zero)
    diag: Float[Array, "n b b"]
    upper: Float[Array, "n b b"]  # upper[i] = A[i, i + 1] (upper[n − 1] unused, zero)
    border_cols: Float[Array, "n b m"]  # B
    border_rows: Float[Array, "m n b"]  # C
    corner: Float[Array, "m m"]  # D
    pivot_inverse: Float[Array, "n b b"]  # Ŝ_i⁻¹, Ŝ_i = A_ii − A_i,i−1 W_{i−1}
    back: Float[Array, "n b b"]  # W_i = Ŝ_i⁻¹ A_i,i+1
    border_solution: Float[Array, "n b m"]  # A⁻¹B
    schur_lu: tuple[Array, Array]  # LU of D − C A⁻¹B


def _inverse(block: Float[Array, "b b"]) -> Float[Array, "b b"]:
    """The inverse of a small block by Gauss–Jordan elimination without pivoting: b fused row operations, where
    `jnp.linalg.inv` is a LAPACK call of its own inside the sweep (measured 2.5× slower). The stage matrices'
    pivots are about 1 or more (module docstring); a zero pivot gives a non-finite solve, which fails the Newton
    iteration and so the step, never a silent result."""
    b = block.shape[-1]
    augmented = jnp.concatenate([block, jnp.eye(b)], axis=-1)
    rows = np.arange(b)[:, None]
    for j in range(b):
        # Row j becomes itself over its pivot, every other row i loses a_ij times that.
        factor = augmented[:, j : j + 1] - (rows == j)
        augmented = augmented - factor * (augmented[j : j + 1] / augmented[j, j])
    return augmented[:, b:]


def _factor(lower, diag, upper, border_cols, border_rows, corner) -> _Factors:
    def forward(previous_back, blocks):
        low, dia, up = blocks
        pivot_inverse = _inverse(dia - low @ previous_back)
        back = pivot_inverse @ up
        return back, (pivot_inverse, back)

    _, (pivot_inverse, back) = jax.lax.scan(forward, jnp.zeros_like(diag[0]), (lower, diag, upper))
    factors = _Factors(lower, diag, upper, border_cols, border_rows, corner, pivot_inverse, back,
                       jnp.zeros_like(border_cols), (jnp.zeros_like(corner), jnp.zeros(corner.shape[0], int)))
    if corner.shape[0] == 0:
        return factors
    border_solution = _thomas(factors, border_cols)
    schur = corner - jnp.einsum("rib,ibk->rk", border_rows, border_solution)
    return eqx.tree_at(lambda f: (f.border_solution, f.schur_lu), factors,
                       (border_solution, jsl.lu_factor(schur)))


def _thomas(factors: _Factors, rhs: Float[Array, "n b *k"]) -> Float[Array, "n b *k"]:
    """A⁻¹ rhs by the stored block-Thomas factors."""
    def forward(previous, blocks):
        low, pivot_inverse, r = blocks
        y = pivot_inverse @ (r - low @ previous)
        return y, y

    _, ys = jax.lax.scan(forward, jnp.zeros_like(rhs[0]), (factors.lower, factors.pivot_inverse, rhs))

    def backward(following, blocks):
        back, y = blocks
        x = y - back @ following
        return x, x

    _, xs = jax.lax.scan(backward, jnp.zeros_like(rhs[0]), (factors.back, ys), reverse=True)
    return xs


def _solve(factors: _Factors, f: Float[Array, "n b"], g: Float[Array, " m"]):
    y = _thomas(factors, f)
    if g.shape[0] == 0:
        return y, g
    z = jsl.lu_solve(factors.schur_lu, g - jnp.einsum("rib,ib->r", factors.border_rows, y))
    return y - factors.border_solution @ z, z


class BorderedBlockTridiagonal(lx.AbstractLinearSolver):
    """A lineax solver for square operators whose matrix, in the node order of `layout`, is block tridiagonal
    with a dense border (module docstring). The operator is read only through matrix-vector products (`mv`, and
    its transpose for the border rows), so it suits the `FunctionLinearOperator` of a Newton step. Entries
    outside the declared structure are not read: the layout must cover the operator's sparsity."""

    layout: BlockLayout

    def init(self, operator: lx.AbstractLinearOperator, options: dict[str, Any]):
        del options
        if operator.in_size() != operator.out_size():
            raise ValueError("BorderedBlockTridiagonal needs a square operator")
        blocks, border = self.layout.indices(operator.in_structure())
        n, b = blocks.shape
        m = border.shape[0]
        size = operator.in_size()
        flat_in = _Ravel(operator.in_structure())
        flat_out = _Ravel(operator.out_structure())

        def mv(x):
            return flat_out.ravel(operator.mv(flat_in.unravel(x)))

        # Node columns in three colours: seed (c, j) is column j of every node i ≡ c (mod 3).
        seeds = np.zeros((3, b, size))
        for i in range(n):
            seeds[i % 3, np.arange(b), blocks[i]] = 1.0
        products = jax.vmap(mv)(jnp.asarray(seeds.reshape(3 * b, size))).reshape(3, b, size)
        at_nodes = products[:, :, blocks]  # (colour, column j, node i, row)
        colour = np.arange(n) % 3
        node = np.arange(n)
        diag = jnp.swapaxes(at_nodes[colour, :, node, :], 1, 2)
        lower = jnp.swapaxes(at_nodes[np.roll(colour, 1), :, node, :], 1, 2).at[0].set(0.0)
        upper = jnp.swapaxes(at_nodes[np.roll(colour, -1), :, node, :], 1, 2).at[n - 1].set(0.0)
        if m:
            unit = jnp.asarray(np.eye(size)[border])
            columns = jax.vmap(mv)(unit)  # columns[k] = J[:, border[k]]
            transpose = operator.transpose()
            flat_t_in, flat_t_out = _Ravel(transpose.in_structure()), _Ravel(transpose.out_structure())
            rows = jax.vmap(lambda x: flat_t_out.ravel(transpose.mv(flat_t_in.unravel(x))))(unit)
            border_cols = jnp.transpose(columns[:, blocks], (1, 2, 0))
            border_rows = rows[:, blocks]
            corner = columns[:, border].T
        else:
            border_cols, border_rows, corner = jnp.zeros((n, b, 0)), jnp.zeros((0, n, b)), jnp.zeros((0, 0))
        return _factor(lower, diag, upper, border_cols, border_rows, corner), flat_in, flat_out

    def compute(self, state, vector, options):
        del options
        factors, flat_in, flat_out = state
        blocks, border = self.layout.indices(flat_out.structure)
        v = flat_out.ravel(vector)
        x, z = _solve(factors, v[blocks], v[border])
        solution = jnp.zeros_like(v).at[blocks].set(x).at[border].set(z)
        return flat_in.unravel(solution), lx.RESULTS.successful, {}

    def transpose(self, state, options):
        factors, flat_in, flat_out = state
        f = factors
        swap = lambda a: jnp.swapaxes(a, -1, -2)  # noqa: E731
        # (Aᵀ)_i,i−1 = (A_i−1,i)ᵀ and (Aᵀ)_i,i+1 = (A_i+1,i)ᵀ; the border's rows and columns trade places.
        lower = jnp.concatenate([jnp.zeros_like(f.upper[:1]), swap(f.upper[:-1])])
        upper = jnp.concatenate([swap(f.lower[1:]), jnp.zeros_like(f.lower[:1])])
        transposed = _factor(lower, swap(f.diag), upper, jnp.transpose(f.border_rows, (1, 2, 0)),
                             jnp.transpose(f.border_cols, (2, 0, 1)), f.corner.T)
        return (transposed, flat_out, flat_in), options

    def conj(self, state, options):
        return state, options  # real operators only

    def assume_full_rank(self):
        return True


class _Ravel(eqx.Module):
    # A pytree structure and its flattening in leaf order (lineax's own order).
    structure: PyTree = eqx.field(static=True)

    def ravel(self, tree):
        return jnp.concatenate([jnp.reshape(leaf, -1) for leaf in jax.tree_util.tree_leaves(tree)])

    def unravel(self, flat):
        leaves, treedef = jax.tree_util.tree_flatten(self.structure)
        sizes = np.cumsum([int(np.prod(leaf.shape)) for leaf in leaves[:-1]])
        parts = jnp.split(flat, sizes)
        return jax.tree_util.tree_unflatten(treedef, [p.reshape(leaf.shape) for p, leaf in zip(parts, leaves)])


class StiffLayout(eqx.Module):
    """Where an implicit–explicit model's stiff part acts (`AbstractTetherModel.stiff_layout`): the `columns` of
    each node block of `nodes` (indices into a node's variables, its row of each node leaf in order). The stiff
    part's rows outside these columns are zero, and within them a node reads its neighbours and itself only."""

    nodes: BlockLayout
    columns: tuple[int, ...] = eqx.field(static=True)

    def indices(self, structure: PyTree) -> np.ndarray:
        """The flat indices of the stiff variables, shape (n, b): node i's b = len(columns) variables."""
        if self.nodes.border_rows:
            raise ValueError("a stiff layout's nodes have no border: the variables outside its columns are the rest")
        blocks, _ = self.nodes.indices(structure)
        if any(not 0 <= c < blocks.shape[1] for c in self.columns) or len(set(self.columns)) != len(self.columns):
            raise ValueError(f"columns must be distinct indices into a node's {blocks.shape[1]} variables; "
                             f"got {self.columns}")
        return blocks[:, list(self.columns)]


class _StiffState(eqx.Module):
    factors: _Factors
    operator: lx.AbstractLinearOperator
    flat: _Ravel
    transposed: bool = eqx.field(static=True)


class StiffBlockTridiagonal(lx.AbstractLinearSolver):
    """A lineax solver for the Newton steps of an implicit–explicit stage, I − c·∂g/∂y with g the stiff part of
    a `StiffLayout`: exact, in O(n b³) with b the few stiff variables a node has (the strain model: ε and ε̇).

    g's rows outside the stiff variables s are zero, so the matrix's rows there are the identity's, and in the
    order (s, rest) it is block upper triangular,

        [A  B] [x_s]   [f_s]
        [0  I] [x_r] = [f_r]:   x_r = f_r,  x_s = A⁻¹(f_s − B f_r),

    A block tridiagonal in b × b node blocks. Assembly takes 3b products (A's columns in three colours, as
    `BorderedBlockTridiagonal`), the solve one more (B f_r, a product with f_r alone), where the bordered solve
    of the whole node blocks takes 3·(all node variables) + 2·(border) and inverts their full blocks: on
    strain:10, 8 variables a node and 3 border states, 103 µs against 9 µs for one assembly and solve
    (docs/strain.md §7). The node pivots are those of I + c·C + c²·K on the axial modes, at least 1 as in
    `BorderedBlockTridiagonal`."""

    layout: StiffLayout

    def init(self, operator: lx.AbstractLinearOperator, options: dict[str, Any]):
        del options
        if operator.in_size() != operator.out_size():
            raise ValueError("StiffBlockTridiagonal needs a square operator")
        flat = _Ravel(operator.in_structure())
        blocks = self.layout.indices(operator.in_structure())
        n, b = blocks.shape
        seeds = np.zeros((3, b, operator.in_size()))
        for i in range(n):
            seeds[i % 3, np.arange(b), blocks[i]] = 1.0
        products = jax.vmap(lambda x: flat.ravel(operator.mv(flat.unravel(x))))(
            jnp.asarray(seeds.reshape(3 * b, -1))).reshape(3, b, -1)
        at_nodes = products[:, :, blocks]  # (colour, column j, node i, row)
        colour, node = np.arange(n) % 3, np.arange(n)
        diag = jnp.swapaxes(at_nodes[colour, :, node, :], 1, 2)
        lower = jnp.swapaxes(at_nodes[np.roll(colour, 1), :, node, :], 1, 2).at[0].set(0.0)
        upper = jnp.swapaxes(at_nodes[np.roll(colour, -1), :, node, :], 1, 2).at[n - 1].set(0.0)
        no_border = jnp.zeros((n, b, 0)), jnp.zeros((0, n, b)), jnp.zeros((0, 0))
        return _StiffState(_factor(lower, diag, upper, *no_border), operator, flat, False)

    def compute(self, state: _StiffState, vector, options):
        del options
        blocks = self.layout.indices(state.flat.structure)
        v = state.flat.ravel(vector)
        rest = v.at[blocks].set(0.0)
        if not state.transposed:
            coupled = state.flat.ravel(state.operator.mv(state.flat.unravel(rest)))[blocks]
            solution = rest.at[blocks].set(_thomas(state.factors, v[blocks] - coupled))
        else:
            # Transposed, [[Aᵀ, 0], [Bᵀ, I]]: x_s = A⁻ᵀ f_s, then x_r = f_r − Bᵀ x_s.
            stiff = _thomas(state.factors, v[blocks])
            placed = jnp.zeros_like(v).at[blocks].set(stiff)
            coupled = state.flat.ravel(state.operator.transpose().mv(state.flat.unravel(placed)))
            solution = (rest - coupled.at[blocks].set(0.0)).at[blocks].set(stiff)
        return state.flat.unravel(solution), lx.RESULTS.successful, {}

    def transpose(self, state: _StiffState, options):
        f = state.factors
        swap = lambda a: jnp.swapaxes(a, -1, -2)  # noqa: E731
        lower = jnp.concatenate([jnp.zeros_like(f.upper[:1]), swap(f.upper[:-1])])
        upper = jnp.concatenate([swap(f.lower[1:]), jnp.zeros_like(f.lower[:1])])
        factors = _factor(lower, swap(f.diag), upper, f.border_cols, f.border_rows, f.corner)
        return _StiffState(factors, state.operator, state.flat, not state.transposed), options

    def conj(self, state, options):
        return state, options  # real operators only

    def assume_full_rank(self):
        return True
