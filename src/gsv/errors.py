"""The gsv exception hierarchy.

Every error gsv raises on purpose derives from :class:`GSVError`, and also from the built-in
exception a Python programmer would expect, so ``except KeyError`` keeps working::

    GSVError
    ├── UnknownNodeError            (KeyError)     a node name the graph does not hold
    ├── UnknownEdgeError            (KeyError)     an edge the graph does not hold
    ├── NoPathError                 (LookupError)  no derivation joins two nodes
    │   └── NoAcceptableDerivationError            paths exist, but ``accept`` rejected them all
    ├── InvalidArgumentError        (ValueError)   an argument outside its domain (n=0, method='x')
    │   └── IndexOutOfRangeError    (IndexError)   an index outside a batch
    ├── ArgumentTypeError           (TypeError)    an argument of the wrong kind (a list as a node)
    ├── CallbackError               (ValueError)   user code (accept, utility, search, a user
    │                                              type's hooks) returned something unusable
    ├── SearchBudgetError           (LookupError)  a search stopped at its budget before it could
    │                                              say whether a path exists
    ├── InvalidRelationshipError    (ValueError)   a value of the wrong relationship type
    │   └── InvalidValueError                      a value that breaks its type's invariants
    │       ├── NonFiniteError                     NaN or inf in an input
    │       ├── ShapeError                         wrong array shape
    │       │   └── BatchShapeError                batch shapes that do not broadcast
    │       ├── NotOnManifoldError                 non-unit quaternion, non-orthonormal matrix
    │       └── CovarianceError                    covariance not symmetric or not PSD
    ├── TopologyError               (ValueError)   self-edge, bad node name, composite cycle
    ├── UnsupportedOperationError   (AttributeError)  a method this kind of GSV has not: add_edge
    │                                              on a composite (its constituents hold the
    │                                              edges) or on an implicit GSV (its provider)
    ├── TimeRequiredError           (ValueError)   ``t=None`` on a path with time-varying edges
    ├── WriteAccessError            (PermissionError)  a write by a non-owner, to a proxy or derived
    ├── InvalidTimeError            (ValueError)   NaN time, samples out of order, wrong value
    └── TimelineRangeError          (ValueError)   a time outside a timeline's coverage
        ├── TimelineBackwardError                  before the first sample
        └── TimelineForwardError                   after the last sample

Messages say what was expected, what was given, and what exists. Some errors also carry the
facts as attributes, for programs that handle them: :class:`UnknownNodeError` has ``node`` and
``suggestions``; :class:`TimelineRangeError` has ``timeline``, ``coverage`` and ``times``;
:class:`SearchBudgetError` has ``explored`` and ``budget``.

A call that raises any of these changed nothing.
"""

from __future__ import annotations

__all__ = [
    "ArgumentTypeError",
    "BatchShapeError",
    "CallbackError",
    "CovarianceError",
    "GSVError",
    "IndexOutOfRangeError",
    "InvalidArgumentError",
    "InvalidRelationshipError",
    "InvalidTimeError",
    "InvalidValueError",
    "NoAcceptableDerivationError",
    "NoPathError",
    "NonFiniteError",
    "NotOnManifoldError",
    "SearchBudgetError",
    "ShapeError",
    "TimeRequiredError",
    "TimelineBackwardError",
    "TimelineForwardError",
    "TimelineRangeError",
    "TopologyError",
    "UnknownEdgeError",
    "UnknownNodeError",
    "UnsupportedOperationError",
    "WriteAccessError",
]


class GSVError(Exception):
    """Base class of every error gsv raises on purpose."""

    def __str__(self) -> str:
        # KeyError's __str__ quotes its argument; keep messages readable for every subclass.
        return str(self.args[0]) if self.args else ""


class UnknownNodeError(GSVError, KeyError):
    """A node name that the graph does not hold.

    ``node`` is the name given; ``suggestions`` the closest known names (possibly empty)."""

    def __init__(
        self, message: str, *, node: object = None, suggestions: tuple[str, ...] = ()
    ) -> None:
        super().__init__(message)
        self.node = node
        self.suggestions = tuple(suggestions)


class UnknownEdgeError(GSVError, KeyError):
    """An edge that the graph does not hold (already removed, or from another graph)."""


class NoPathError(GSVError, LookupError):
    """No derivation joins the two nodes."""


class NoAcceptableDerivationError(NoPathError):
    """Derivations exist, but the pass/fail criterion rejected every one that was tried."""


class InvalidArgumentError(GSVError, ValueError):
    """An argument outside its domain: ``n=0``, ``max_paths=0``, ``method='bogus'``, an empty
    list where one item at least is needed."""


class IndexOutOfRangeError(InvalidArgumentError, IndexError):
    """An index outside a batch (also an IndexError, so iteration over a batch stops)."""


class ArgumentTypeError(GSVError, TypeError):
    """An argument of the wrong kind: a list where a node name belongs, a string for a number."""


class CallbackError(GSVError, ValueError):
    """User code returned something gsv cannot use: ``accept`` returning NaN, ``utility``
    returning None, a ``search=`` path that does not join the query's nodes, a user type's
    ``compose_params`` returning the wrong shape."""


class SearchBudgetError(GSVError, LookupError):
    """A search stopped at its budget before it could tell whether a path exists.

    ``explored`` is how many partial paths it expanded; ``budget`` the limit it reached."""

    def __init__(self, message: str, *, explored: int = 0, budget: int = 0) -> None:
        super().__init__(message)
        self.explored = explored
        self.budget = budget


class InvalidRelationshipError(GSVError, ValueError):
    """A relationship value of the wrong type for a GSV, or otherwise unusable."""


class InvalidValueError(InvalidRelationshipError):
    """A value that breaks the invariants of its relationship type."""


class NonFiniteError(InvalidValueError):
    """NaN or inf where a finite number is required."""


class ShapeError(InvalidValueError):
    """An array of the wrong shape."""


class BatchShapeError(ShapeError):
    """Batch shapes that cannot be broadcast together."""


class NotOnManifoldError(InvalidValueError):
    """A rotation that is not one: a non-unit quaternion or a non-orthonormal matrix."""


class CovarianceError(InvalidValueError):
    """A covariance that is not symmetric, or not positive semi-definite."""


class TopologyError(GSVError, ValueError):
    """A change the graph's structure forbids: a self-edge, a bad node name, a composite cycle."""


class UnsupportedOperationError(GSVError, AttributeError):
    """A method this kind of GSV does not have, such as ``add_edge`` on a composite (its
    constituents hold the edges) or on an implicit GSV (its provider gives them); the message
    says where the change belongs. ``hasattr`` is False for it, as for any missing attribute."""


class TimeRequiredError(GSVError, ValueError):
    """``t=None`` was given for a query whose path has time-varying edges."""


class WriteAccessError(GSVError, PermissionError):
    """A write that the state variable's role forbids: by a non-owner, or to a proxy or derived
    state variable."""


class InvalidTimeError(GSVError, ValueError):
    """A time that cannot be used: NaN or inf, or a sample older than the latest one."""


class TimelineRangeError(GSVError, ValueError):
    """A query time outside a timeline's coverage.

    ``timeline`` is the timeline's name, ``coverage`` its ``(start, end)`` and ``times`` the
    query times that fell outside (a read-only array), when known."""

    def __init__(
        self,
        message: str,
        *,
        timeline: str | None = None,
        coverage: tuple[float, float] | None = None,
        times: object = None,
    ) -> None:
        super().__init__(message)
        self.timeline = timeline
        self.coverage = coverage
        self.times = times


class TimelineBackwardError(TimelineRangeError):
    """A query time before a timeline's first sample."""


class TimelineForwardError(TimelineRangeError):
    """A query time after a timeline's last sample, or a timeline with no samples yet (its
    data has not arrived: as after the last sample, waiting may answer)."""
