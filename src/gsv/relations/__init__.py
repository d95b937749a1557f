"""Relationship types: the algebra (values, composition, inversion, uncertainty)."""

from ._base import Relationship
from ._gain import Gain
from ._link import Link
from ._offset import Offset
from ._transform import Transform
from ._traversability import Traversability

__all__ = ["Gain", "Link", "Offset", "Relationship", "Transform", "Traversability"]
