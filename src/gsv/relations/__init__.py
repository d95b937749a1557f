"""Relationship types: the algebra (values, composition, inversion, uncertainty)."""

from ._base import Relationship
from ._link import Link
from ._offset import Offset
from ._transform import Transform

__all__ = ["Link", "Offset", "Relationship", "Transform"]
