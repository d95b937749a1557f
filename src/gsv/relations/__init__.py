"""Relationship types: the algebra (values, composition, inversion, uncertainty), and the
quantities (points, vectors, tensors) that transforms act on. No graph, no time."""

from ._base import Relationship
from ._core import RelationshipCore, ValueFields
from ._gain import Gain, GainCore
from ._laws import check_type
from ._link import Link, LinkCore
from ._offset import Offset, OffsetCore
from ._quantities import (
    Point,
    Quantity,
    Tensor,
    Twist,
    Vector,
    Wrench,
    check_quantity,
    express,
)
from ._scalar import AdditiveScalarCore
from ._transform import Transform, TransformCore
from ._traversability import Traversability, TraversabilityCore

__all__ = [
    "AdditiveScalarCore",
    "Gain",
    "GainCore",
    "Link",
    "LinkCore",
    "Offset",
    "OffsetCore",
    "Point",
    "Quantity",
    "Relationship",
    "RelationshipCore",
    "Tensor",
    "Transform",
    "TransformCore",
    "Traversability",
    "TraversabilityCore",
    "Twist",
    "ValueFields",
    "Vector",
    "Wrench",
    "check_quantity",
    "check_type",
    "express",
]
