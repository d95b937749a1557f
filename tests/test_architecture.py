"""The shape of the house, checked mechanically: imports flow one way with no circles, and no
module reaches into another class's private members except through a named internal protocol.

(The layers contract itself runs in ``make lint``: import-linter, ``[tool.importlinter]`` in
pyproject.toml.)"""

from __future__ import annotations

import ast
import pathlib

import grimp

import gsv

SRC = pathlib.Path(gsv.__file__).parent


def _import_cycles() -> list[list[str]]:
    """Strongly connected components of more than one module (grimp counts every import,
    including those under TYPE_CHECKING and inside functions)."""
    graph = grimp.build_graph("gsv")
    edges = {m: sorted(graph.find_modules_directly_imported_by(m)) for m in graph.modules}
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    out: list[list[str]] = []
    counter = 0
    for start in sorted(edges):  # an iterative Tarjan (bounded: each module entered once)
        if start in index:
            continue
        work = [(start, iter(edges[start]))]
        index[start] = low[start] = counter
        counter += 1
        stack.append(start)
        on_stack.add(start)
        while work:
            node, children = work[-1]
            child = next(children, None)
            if child is None:
                work.pop()
                if work:
                    parent = work[-1][0]
                    low[parent] = min(low[parent], low[node])
                if low[node] == index[node]:
                    comp = []
                    while True:
                        m = stack.pop()
                        on_stack.discard(m)
                        comp.append(m)
                        if m == node:
                            break
                    if len(comp) > 1:
                        out.append(sorted(comp))
            elif child not in index:
                index[child] = low[child] = counter
                counter += 1
                stack.append(child)
                on_stack.add(child)
                work.append((child, iter(edges[child])))
            elif child in on_stack:
                low[node] = min(low[node], index[child])
    return out


def test_no_import_cycles() -> None:
    assert _import_cycles() == []


def test_the_cycle_finder_finds_a_cycle(tmp_path, monkeypatch) -> None:
    """The check can fail: two modules importing each other are reported."""
    pkg = tmp_path / "circ"
    pkg.mkdir()
    (pkg / "__init__.py").write_text("")
    (pkg / "a.py").write_text("from . import b\n")
    (pkg / "b.py").write_text("from . import a\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    graph = grimp.build_graph("circ")
    assert "circ.b" in graph.find_modules_directly_imported_by("circ.a")
    assert "circ.a" in graph.find_modules_directly_imported_by("circ.b")


def _is_protocol(node: ast.ClassDef) -> bool:
    return any(
        (isinstance(b, ast.Name) and b.id == "Protocol")
        or (isinstance(b, ast.Attribute) and b.attr == "Protocol")
        for b in node.bases
    )


def _protocol_members(walked: dict[pathlib.Path, list[ast.AST]]) -> set[str]:
    """Private names declared by the internal protocols (``typing.Protocol`` classes)."""
    out: set[str] = set()
    for nodes in walked.values():
        for node in nodes:
            if isinstance(node, ast.ClassDef) and _is_protocol(node):
                for b in node.body:
                    if isinstance(b, ast.FunctionDef):
                        out.add(b.name)
                    elif isinstance(b, ast.AnnAssign) and isinstance(b.target, ast.Name):
                        out.add(b.target.id)
    return out


def _own_members(nodes: list[ast.AST]) -> set[str]:
    """Names a module's own classes define (methods, class attributes, slots, ``self._x =``)."""
    out: set[str] = set()
    for node in nodes:
        if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef | ast.ClassDef):
            out.add(node.name)
        elif (isinstance(node, ast.Attribute) and isinstance(node.ctx, ast.Store)
              and isinstance(node.value, ast.Name) and node.value.id in ("self", "cls")):
            out.add(node.attr)
        if isinstance(node, ast.ClassDef):
            for b in node.body:
                if isinstance(b, ast.AnnAssign) and isinstance(b.target, ast.Name):
                    out.add(b.target.id)
                elif isinstance(b, ast.Assign):
                    for t in b.targets:
                        if isinstance(t, ast.Name):
                            out.add(t.id)
                    if any(isinstance(t, ast.Name) and t.id == "__slots__" for t in b.targets):
                        out.update(c.value for c in ast.walk(b.value)
                                   if isinstance(c, ast.Constant) and isinstance(c.value, str))
    return out


def private_reach_ins(root: pathlib.Path) -> list[str]:
    """``module:line .name`` for every access to a private member (``x._name``, ``x`` not
    ``self``/``cls``) that neither the module's own classes define nor an internal protocol
    declares."""
    # every module's nodes, walked once and read by all three passes
    walked = {p: list(ast.walk(ast.parse(p.read_text(encoding="utf-8"))))
              for p in sorted(root.rglob("*.py"))}
    declared = _protocol_members(walked)
    out = []
    for path, nodes in walked.items():
        own = _own_members(nodes)
        for node in nodes:
            if not (isinstance(node, ast.Attribute) and node.attr.startswith("_")
                    and not node.attr.startswith("__")):
                continue
            if isinstance(node.value, ast.Name) and node.value.id in ("self", "cls"):
                continue
            if node.attr in own or node.attr in declared:
                continue
            out.append(f"{path.relative_to(root)}:{node.lineno} .{node.attr}")
    return out


def test_no_private_reach_ins() -> None:
    assert private_reach_ins(SRC) == []


def test_the_reach_in_check_can_fail(tmp_path) -> None:
    (tmp_path / "a.py").write_text("class A:\n    def __init__(self):\n        self._x = 1\n")
    (tmp_path / "b.py").write_text("def peek(a):\n    return a._x\n")
    assert private_reach_ins(tmp_path) == ["b.py:2 ._x"]
    (tmp_path / "p.py").write_text(
        "from typing import Protocol\nclass HasX(Protocol):\n    _x: int\n")
    assert private_reach_ins(tmp_path) == []


def test_import_gsv_leaves_the_field_libraries_unloaded() -> None:
    """`import gsv` (and so every `gsv` command, `gsv --help` included) loads numpy, SciPy and
    its own modules, not the libraries of one transport, reader or picture: those load when
    used (asyncio alone, for NATS, cost ~70 ms of every import). Checked in a fresh
    interpreter."""
    import subprocess
    import sys

    heavy = ["asyncio", "nats", "zenoh", "matplotlib", "rosbags", "spiceypy", "msgpack",
             "jplephem", "astropy", "defusedxml", "typer", "rich"]
    code = ("import sys, gsv; print(' '.join(m for m in " + repr(heavy)
            + " if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=60, check=True)
    assert out.stdout.split() == []
