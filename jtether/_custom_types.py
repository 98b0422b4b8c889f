"""Type aliases shared across jtether (jaxtyping shapes)."""

from jaxtyping import Array, ArrayLike, Bool, Float

Scalar = Float[Array, ""]
ScalarLike = float | Float[ArrayLike, ""]
Vector3 = Float[Array, "3"]
NodeArray = Float[Array, "nodes 3"]
SegmentArray = Float[Array, " segments"]

__all__ = ["Array", "ArrayLike", "Bool", "Float", "Scalar", "ScalarLike", "Vector3", "NodeArray", "SegmentArray"]
