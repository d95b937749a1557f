"""Argument checks and message helpers shared by the graph, search and derive layers."""

from __future__ import annotations

import difflib
from typing import Any

import numpy as np

from ..errors import ArgumentTypeError, InvalidArgumentError, TopologyError
from ._edge import Edge

__all__ = [
    "check_node_name",
    "count",
    "edge_arg",
    "node_arg",
    "show",
    "snapshot",
    "suggestions",
]


def show(x: Any) -> str:
    """A short description of a value for an error message."""
    if isinstance(x, np.ndarray):
        return f"an array of shape {x.shape} and dtype {x.dtype}"
    text = repr(x)
    if len(text) > 60:
        text = text[:57] + "..."
    return f"{type(x).__name__} {text}"


def node_arg(node: Any, what: str) -> None:
    """A node argument must be hashable (a name); the GSV checks that it holds it."""
    if isinstance(node, str):
        return
    try:
        hash(node)
    except TypeError:
        raise ArgumentTypeError(
            f"{what} must be a node: a name (a string; in an implicit GSV, any hashable value "
            f"such as a grid cell tuple); got {show(node)}"
        ) from None


def count(x: Any, name: str, what: str) -> int:
    """A positive integer argument (numpy integers welcome, bools refused)."""
    if isinstance(x, bool | np.bool_) or not isinstance(x, int | np.integer):
        raise ArgumentTypeError(f"{name} must be a positive integer ({what}); got {show(x)}")
    if x < 1:
        raise InvalidArgumentError(f"{name} must be a positive integer ({what}); got {x!r}")
    return int(x)


def check_node_name(node: Any) -> None:
    if not isinstance(node, str) or not node:
        raise TopologyError(f"a node name must be a non-empty string; got {node!r}")


def snapshot(adj: Any) -> list[Any]:
    """The keys of an adjacency mapping, copied at once (``dict.copy`` is atomic, also on
    free-threaded CPython); iterating a dict another thread grows would raise."""
    if isinstance(adj, dict):
        return list(adj.copy())
    return list(adj)


#: Graphs of at most this many nodes are searched whole for did-you-mean suggestions (difflib);
#: larger ones only for names one edit away (bounded work whatever the graph's size).
_SUGGEST_ALL = 2000


_ALPHABET = "abcdefghijklmnopqrstuvwxyzABCDEFGHIJKLMNOPQRSTUVWXYZ0123456789_-./: "


def suggestions(name: str, adj: Any) -> list[str]:
    """Up to three known names close to ``name``."""
    if len(adj) <= _SUGGEST_ALL:
        try:
            known = list(adj)
        except RuntimeError:
            return []
        same_case = [k for k in known if isinstance(k, str) and k.casefold() == name.casefold()
                     and k != name]  # "earth" for SPICE's "EARTH" first
        close = difflib.get_close_matches(name, known, n=3)
        by_fold = {k.casefold(): k for k in known if isinstance(k, str)}
        folded = [by_fold[m] for m in difflib.get_close_matches(
            name.casefold(), list(by_fold), n=3)]
        out: list[str] = []
        for k in (*same_case, *close, *folded):
            if k not in out:
                out.append(k)
        return out[:3]
    if len(name) > 64:
        return []
    letters = sorted(set(_ALPHABET) | set(name))
    cands = {name.lower(), name.upper(), name.title(), name.swapcase()}
    for i in range(len(name) + 1):
        head, tail = name[:i], name[i:]
        if tail:
            cands.add(head + tail[1:])  # deletion
            if len(tail) > 1:
                cands.add(head + tail[1] + tail[0] + tail[2:])  # transposition
        for c in letters:
            cands.add(head + c + tail)  # insertion
            if tail:
                cands.add(head + c + tail[1:])  # substitution
    found = [c for c in cands if c != name and c in adj]
    return difflib.get_close_matches(name, found, n=3, cutoff=0.0)


def edge_arg(e: Any, where: str) -> None:
    if not isinstance(e, Edge):
        raise ArgumentTypeError(
            f"{where} takes edges (what add_edge returned, or from gsv.edges); got {show(e)}"
        )
