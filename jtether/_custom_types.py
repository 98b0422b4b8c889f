"""Type aliases shared across jtether (jaxtyping shapes)."""

from jaxtyping import Array, ArrayLike, Bool, Float

Scalar = Float[Array, ""]
NodeArray = Float[Array, "nodes 3"]

__all__ = ["Array", "ArrayLike", "Bool", "Float", "Scalar", "NodeArray"]
