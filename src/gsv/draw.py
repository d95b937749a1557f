"""Pictures of frame graphs (``gsv draw``, like tf2's ``view_frames``): DOT text always, SVG and
PNG through matplotlib (the ``pictures`` extra; no system package), or through Graphviz's
``dot`` when it is installed.

Nodes are grouped by the GSV that holds their edges (a node shared by several GSVs is a link of
the composite and drawn as such), GSVs by deployment; each edge is labelled by its source (the
state variable's name, or "constant") and its GSV; a derivation's path can be highlighted.
"""

from __future__ import annotations

import shutil
import subprocess
from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

__all__ = ["Picture", "over_time", "picture", "to_dot", "write"]

_COLORS = ["#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b", "#e377c2",
           "#7f7f7f", "#bcbd22", "#17becf"]


@dataclass
class Picture:
    """What is drawn: nodes (with the GSVs holding them), edges (from, to, label, GSV), the
    GSVs' deployments, and the highlighted hops."""

    title: str
    nodes: dict[str, list[str]]
    edges: list[tuple[str, str, str, str]]
    deployments: dict[str, str]
    highlight: set[tuple[str, str]]


def picture(graphs: Sequence[Any], *, title: str = "frames",
            deployments: dict[str, str] | None = None, highlight: Any = None) -> Picture:
    """A :class:`Picture` of basis GSVs ``graphs`` (a composite's members), ``deployments``
    mapping GSV names to deployment names, ``highlight`` a :class:`~gsv.Derivation` whose
    hops are drawn bold."""
    nodes: dict[str, list[str]] = {}
    edges = []
    for g in graphs:
        for n in g.nodes:
            nodes.setdefault(n, [])
            if g.name not in nodes[n]:
                nodes[n].append(g.name)
        for e in g.edges:
            src = e.source
            label = getattr(src, "name", None) if not hasattr(src, "params") else "constant"
            edges.append((e.frm, e.to, str(e.name or label or type(src).__name__), g.name))
    hl: set[tuple[str, str]] = set()
    if highlight is not None:
        for h in highlight.hops:
            hl.add((h.edge.frm, h.edge.to))
    return Picture(title, nodes, edges, dict(deployments or {}), hl)


def _quote(s: str) -> str:
    return '"' + s.replace("\\", "\\\\").replace('"', '\\"').replace("\n", "\\n") + '"'


def to_dot(p: Picture) -> str:
    """The picture as Graphviz DOT (every name quoted safely), a cluster per GSV and
    deployment."""
    out = [f"digraph {_quote(p.title)} {{", "  rankdir=LR;", "  node [shape=box];"]
    by_gsv: dict[str, list[str]] = {}
    for n, gs in p.nodes.items():
        if len(gs) == 1:
            by_gsv.setdefault(gs[0], []).append(n)
    by_dep: dict[str, list[str]] = {}
    for g in {g for gs in p.nodes.values() for g in gs}:
        by_dep.setdefault(p.deployments.get(g, ""), []).append(g)
    k = 0
    for dep, gsvs in sorted(by_dep.items()):
        if dep:
            out.append(f"  subgraph {_quote('cluster_dep_' + dep)} {{")
            out.append(f"    label={_quote('deployment ' + dep)}; style=dashed;")
        for g in sorted(gsvs):
            k += 1
            out.append(f"    subgraph {_quote('cluster_' + g)} {{ label={_quote(g)};")
            for n in sorted(by_gsv.get(g, [])):
                out.append(f"      {_quote(n)};")
            out.append("    }")
        if dep:
            out.append("  }")
    for n, gs in sorted(p.nodes.items()):
        if len(gs) > 1:
            out.append(f"  {_quote(n)} [style=bold, xlabel={_quote('link: ' + ', '.join(gs))}];")
    for frm, to, label, g in p.edges:
        bold = ", color=red, penwidth=2.5" if (frm, to) in p.highlight else ""
        out.append(f"  {_quote(frm)} -> {_quote(to)} [label={_quote(label + ' [' + g + ']')}"
                   f"{bold}];")
    out.append("}")
    return "\n".join(out) + "\n"


def _layout(p: Picture) -> dict[str, tuple[float, float]]:
    """Layered positions: per connected component, breadth-first levels from its node of
    highest degree (columns), nodes of a level spread down; components side by side."""
    adj: dict[str, set[str]] = {n: set() for n in p.nodes}
    for frm, to, _, _ in p.edges:
        adj[frm].add(to)
        adj[to].add(frm)
    pos: dict[str, tuple[float, float]] = {}
    x0 = 0.0
    for start in sorted(adj, key=lambda n: (-len(adj[n]), n)):
        if start in pos:
            continue
        level = {start: 0}
        queue = deque([start])
        while queue:
            u = queue.popleft()
            for v in sorted(adj[u]):
                if v not in level:
                    level[v] = level[u] + 1
                    queue.append(v)
        cols: dict[int, list[str]] = {}
        for n, lv in level.items():
            cols.setdefault(lv, []).append(n)
        for lv, ns in cols.items():
            for i, n in enumerate(sorted(ns)):
                pos[n] = (x0 + lv, -(i - (len(ns) - 1) / 2))
        x0 += max(cols) + 1.5
    return pos


def write(p: Picture, path: str | Path, *, engine: str = "auto") -> Path:
    """Write the picture to ``path``: ``.dot`` (DOT text), ``.svg`` or ``.png`` (Graphviz's
    ``dot`` when ``engine`` is ``"dot"``, or ``"auto"`` and it is installed; else matplotlib).
    Returns the path."""
    path = Path(path)
    suffix = path.suffix.lower()
    dot = to_dot(p)
    if suffix == ".dot":
        path.write_text(dot, encoding="utf-8")
        return path
    if suffix not in (".svg", ".png"):
        raise ValueError(f"gsv draw writes .dot, .svg or .png; got {path.name!r}")
    if engine not in ("auto", "dot", "matplotlib"):
        raise ValueError(f"engine is auto, dot or matplotlib; got {engine!r}")
    exe = shutil.which("dot") if engine in ("auto", "dot") else None
    if engine == "dot" and exe is None:
        raise FileNotFoundError("Graphviz's dot is not installed (engine='dot')")
    if exe is not None:
        subprocess.run([exe, f"-T{suffix[1:]}", "-o", str(path)], input=dot.encode(),
                       check=True, timeout=60)
        return path
    _matplotlib(p, path)
    return path


def _matplotlib(p: Picture, path: Path) -> None:
    try:
        import matplotlib

        matplotlib.use("Agg", force=False)
        import matplotlib.pyplot as plt
        from matplotlib.lines import Line2D
        from matplotlib.patches import FancyArrowPatch
    except ImportError as exc:  # pragma: no cover - the pictures extra installs it
        raise ImportError("gsv draw needs matplotlib for SVG and PNG without Graphviz: "
                          "pip install 'graph-state-variables[pictures]'") from exc
    pos = _layout(p)
    gsvs = sorted({g for gs in p.nodes.values() for g in gs})
    color = {g: _COLORS[i % len(_COLORS)] for i, g in enumerate(gsvs)}
    xs = [x for x, _ in pos.values()] or [0.0]
    ys = [y for _, y in pos.values()] or [0.0]
    w = max(6.0, 2.2 * (max(xs) - min(xs) + 1))
    h = max(4.0, 1.4 * (max(ys) - min(ys) + 1))
    with plt.rc_context({"svg.fonttype": "none"}):  # text stays text in the SVG
        fig, ax = plt.subplots(figsize=(w, h))
        try:
            for frm, to, label, g in p.edges:
                (x1, y1), (x2, y2) = pos[frm], pos[to]
                hl = (frm, to) in p.highlight
                ax.add_patch(FancyArrowPatch((x1, y1), (x2, y2), arrowstyle="-|>",
                                             mutation_scale=14, shrinkA=22, shrinkB=22,
                                             color="red" if hl else color[g],
                                             linewidth=2.5 if hl else 1.2,
                                             connectionstyle="arc3,rad=0.08"))
                ax.text((x1 + x2) / 2, (y1 + y2) / 2 + 0.08, f"{label} [{g}]", fontsize=7,
                        ha="center", color=color[g])
            for n, (x, y) in pos.items():
                gs = p.nodes[n]
                ax.text(x, y, n, ha="center", va="center", fontsize=9,
                        bbox={"boxstyle": "round", "fc": "white",
                              "ec": "black" if len(gs) > 1 else color[gs[0]] if gs else "grey",
                              "lw": 2.0 if len(gs) > 1 else 1.0})
            handles = [Line2D([], [], color=color[g], label=f"{g}" + (
                f" ({p.deployments[g]})" if g in p.deployments else "")) for g in gsvs]
            if handles:
                ax.legend(handles=handles, loc="upper left", fontsize=8, frameon=False)
            ax.set_xlim(min(xs) - 1, max(xs) + 1)
            ax.set_ylim(min(ys) - 1, max(ys) + 1)
            ax.set_axis_off()
            ax.set_title(p.title)
            fig.savefig(path, dpi=110, bbox_inches="tight")
        finally:
            plt.close(fig)


def over_time(times: Any, labels: Sequence[str], sigma: Any, chosen: Any, path: str | Path, *,
              title: str, unit: str = "m", attitude: Any = None,
              quantity: str = "position") -> Path:
    """A plot of arbitration over time (``gsv plot``): the σ of every derivation (``sigma``:
    one row per derivation, NaN where it has no data; ``attitude`` likewise in degrees, or
    None), the chosen one's drawn bold, and which derivation was chosen at each time
    (``chosen``: indices into ``labels``, -1 for none); ``quantity`` and ``unit`` name what
    ``sigma`` is the σ of. PNG or SVG by ``path``'s suffix."""
    import numpy as np

    try:
        import matplotlib

        matplotlib.use("Agg", force=False)
        import matplotlib.pyplot as plt
    except ImportError as exc:  # pragma: no cover - the pictures extra installs it
        raise ImportError("gsv plot needs matplotlib: pip install "
                          "'graph-state-variables[pictures]'") from exc
    path = Path(path)
    if path.suffix.lower() not in (".png", ".svg"):
        raise ValueError(f"gsv plot writes .png or .svg; got {path.name!r}")
    tt = np.asarray(times, dtype=float)
    sig = np.asarray(sigma, dtype=float)
    ch = np.asarray(chosen)
    rows = 3 if attitude is not None else 2
    with plt.rc_context({"svg.fonttype": "none"}):
        fig, axes = plt.subplots(rows, 1, figsize=(10, 2.6 * rows), sharex=True)
        try:
            ax = axes[0]
            for k, lab in enumerate(labels):
                ax.plot(tt, sig[k], lw=1.0, alpha=0.6, label=lab)
            best = np.where(ch >= 0, sig[np.clip(ch, 0, None), np.arange(len(tt))], np.nan)
            ax.plot(tt, best, "k-", lw=2.5, label="chosen")
            if np.any(np.isfinite(sig) & (sig > 0)):
                ax.set_yscale("log")
            else:  # every derivation exactly known: nothing to put on a log axis
                ax.text(0.5, 0.5, "exactly known (σ = 0)", transform=ax.transAxes,
                        ha="center", va="center")
            ax.set_ylabel(f"{quantity} σ ({unit})" if unit else f"{quantity} σ")
            ax.legend(fontsize=7, loc="best")
            if attitude is not None:
                att = np.asarray(attitude, dtype=float)
                for k, lab in enumerate(labels):
                    axes[1].plot(tt, att[k], lw=1.0, alpha=0.6, label=lab)
                axes[1].set_ylabel("attitude σ (°)")
            ax = axes[-1]
            ax.step(tt, ch, where="post", color="k")
            ax.set_yticks(range(len(labels)))
            ax.set_yticklabels(labels, fontsize=7)
            ax.set_ylim(-0.5, len(labels) - 0.5)
            ax.set_xlabel("t (s)")
            ax.set_title("derivation chosen", fontsize=9)
            fig.suptitle(title)
            fig.tight_layout()
            fig.savefig(path, dpi=100)
        finally:
            plt.close(fig)
    return path
