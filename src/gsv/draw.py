"""Pictures: frame graphs (``gsv draw``, like tf2's ``view_frames``), arbitration over time
(``gsv plot``), uncertainty budgets as bar charts (``gsv budget -o``) and a model's layers of
GSVs. DOT text always; SVG and PNG through matplotlib (the ``pictures`` extra; no system
package), or, for frame graphs, through Graphviz's ``dot`` when it is installed.

- :func:`picture` / :func:`model_picture`, :func:`to_dot`, :func:`write`: a frame graph. Nodes
  are grouped by the GSV that holds their edges (a node shared by several GSVs is a link of the
  composite and drawn as such), GSVs by deployment; each edge is labelled by its source (the
  state variable's name, or "constant") and its GSV; a derivation's path can be highlighted.
- :func:`arbitration`, :func:`over_time`: the σ of each derivation of one relationship over a
  span of times and the one the default utility chooses at each time.
- :func:`budget_chart`: a :class:`~gsv.Budget` as one horizontal bar per term, its share of
  the derived variance.
- :func:`layers`: a model's basis GSVs, the proxy GSVs mirroring them in other deployments,
  and the composites linking them, one column per deployment.
"""

from __future__ import annotations

import shutil
import subprocess
from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from .api import GSV
from .derive import Budget, format_value
from .errors import ArgumentTypeError, GSVError, InvalidArgumentError
from .model import Built, Model
from .relations import Transform

__all__ = ["Arbitration", "Picture", "arbitration", "budget_chart", "layers", "model_picture",
           "over_time", "picture", "to_dot", "write"]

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


def model_picture(m: Model, built: Built, composite: str | None, *,
                  highlight: Any = None) -> Picture:
    """The :class:`Picture` of composite (or GSV) ``composite`` of model ``m`` (``built`` from
    it by :meth:`~gsv.model.Model.build`): its basis GSVs, each in its deployment, titled
    "model name: composite"; None: every GSV of the model. ``highlight`` as for
    :func:`picture`."""
    composites = m.table("composites")
    gsvs = m.table("gsvs")
    if composite is None:
        members, title = list(gsvs), f"{m.name}: all GSVs"
    elif composite in composites:
        members, title = m.composite_members(composite), f"{m.name}: {composite}"
    elif composite in gsvs:
        members, title = [composite], f"{m.name}: {composite}"
    else:
        raise InvalidArgumentError(
            f"model {m.name!r} has no composite or GSV {composite!r}; composites: "
            f"{', '.join(sorted(composites)) or 'none'}; GSVs: {', '.join(sorted(gsvs)) or 'none'}")
    missing = [g for g in members if g not in built.gsvs]
    if missing:
        raise InvalidArgumentError(f"{composite or 'the model'!r} needs GSVs {missing} that "
                                   "`built` does not hold (build the model in one process: "
                                   "m.build())")
    deployments = {g: str(gsvs[g]["deployment"]) for g in members if g in gsvs}
    return picture([built.gsvs[g] for g in members], title=title,
                   deployments=deployments, highlight=highlight)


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
    ``sigma`` is the σ of (the axis reads "quantity σ (unit)"). PNG or SVG by ``path``'s
    suffix (:func:`arbitration` gives the data)."""
    path = _image_path(path, "gsv plot")
    plt = _pyplot()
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


def _image_path(path: str | Path, what: str) -> Path:
    """``path`` as a Path ending in .png or .svg (InvalidArgumentError otherwise)."""
    path = Path(path)
    if path.suffix.lower() not in (".png", ".svg"):
        raise InvalidArgumentError(f"{what} writes .png or .svg; got {path.name!r}")
    return path


def _pyplot() -> Any:
    """matplotlib's pyplot on the Agg backend (no display needed)."""
    try:
        import matplotlib

        matplotlib.use("Agg", force=False)
        import matplotlib.pyplot as plt
    except ImportError as exc:  # pragma: no cover - the pictures extra installs it
        raise ImportError("gsv's pictures need matplotlib: pip install "
                          "'graph-state-variables[pictures]'") from exc
    return plt


@dataclass(frozen=True)
class Arbitration:
    """What :func:`arbitration` found for one relationship over a span of times: per
    derivation (``labels``, "D → C → B → A → E"), the σ of the derived value at each time
    (``sigma``, shape ``(derivations, times)``, NaN where it has no data): a Transform's
    position σ in metres, else the σ of the value's first tangent coordinate in the type's
    units (``quantity`` and ``unit``, as its budget prints them: "gain" in "dB" for a Gain);
    a Transform's attitude σ in degrees (``attitude``, or None for other types); and the
    index of the derivation the relationship type's default utility chooses at each time
    (``chosen``, -1 where none has data)."""

    frm: str
    to: str
    times: np.ndarray[Any, np.dtype[np.float64]]
    labels: list[str]
    sigma: np.ndarray[Any, np.dtype[np.float64]]
    attitude: np.ndarray[Any, np.dtype[np.float64]] | None
    chosen: np.ndarray[Any, np.dtype[np.intp]]
    quantity: str = "position"
    unit: str = "m"

    @property
    def switches(self) -> int:
        """How often the chosen derivation changes between consecutive times at which one is
        chosen (times without data, ``chosen == -1``, are no switch)."""
        answered = self.chosen[self.chosen >= 0]
        return int(np.count_nonzero(np.diff(answered)))

    @property
    def unanswered(self) -> int:
        """How many of the times no derivation has data at."""
        return int(np.count_nonzero(self.chosen < 0))


def arbitration(g: GSV[Any], frm: str, to: str, times: Any, *, n: int = 5) -> Arbitration:
    """The ``n`` best derivations of ``frm`` → ``to`` (ranked at the middle of ``times``, a
    1-D array of seconds), each evaluated at every time, and the one chosen at each time by
    the type's default utility: the data of ``gsv plot`` (:func:`over_time` draws it). Errors
    of the query (an unknown node, no path, no data at the middle time) are raised as they
    are; a derivation without data at some times has NaN σ there and is not chosen there."""
    tt = np.asarray(times, dtype=np.float64)
    if tt.ndim != 1 or tt.size == 0 or not np.all(np.isfinite(tt)):
        raise InvalidArgumentError(f"arbitration needs a 1-D, non-empty array of finite times; "
                                   f"got shape {tt.shape}")
    if not isinstance(n, int) or isinstance(n, bool) or n < 1:
        raise InvalidArgumentError(f"n (how many derivations) must be an integer >= 1; "
                                   f"got {n!r}")
    ds = g.derivations(frm, to, t=float(tt[len(tt) // 2]), n=n)
    rt = g.relation_type
    quantity, unit, scale = "position", "m", 1.0
    if rt is not Transform:
        # the type's units are a fixed scaling of its tangent coordinates (dB per neper for a
        # Gain, 1 for the others): read it from the σ the type reports for a unit variance
        eye = np.eye(rt.core.dof)
        quantity, scale, unit = rt.core.uncertainty_terms(ds[0].value.params, eye)[0]
    labels: list[str] = []
    sig, att, util = [], [], []
    for d in ds:
        labels.append(" → ".join(map(str, d.path)))
        # each derivation where all its edges have data (as per-time arbitration does); NaN
        # and not chosen elsewhere
        avail = np.ones(tt.shape, dtype=bool)
        for h in d.hops:
            avail &= np.asarray(h.edge.covers(tt), dtype=bool)
        s, a, u = (np.full(tt.shape, np.nan) for _ in range(3))
        if avail.any():
            try:
                v = d.evaluate(tt[avail])
                cov = np.asarray(v.covariance)
                u[avail] = np.asarray(rt.core.default_utility(v), dtype=np.float64)
                if isinstance(v, Transform):  # the position's σ, not ρ's (left perturbation)
                    s[avail] = np.sqrt(np.trace(v.position_covariance(), axis1=-2, axis2=-1))
                    a[avail] = np.degrees(np.sqrt(np.trace(cov[..., 3:, 3:], axis1=-2,
                                                           axis2=-1)))
                else:
                    s[avail] = scale * np.sqrt(cov[..., 0, 0])
            except GSVError:  # unknown values inside its data: nothing to show
                s[:] = a[:] = u[:] = np.nan
        sig.append(s)
        att.append(a)
        util.append(np.where(np.isnan(u), -np.inf, u))
    uu = np.array(util)
    chosen = np.where(np.isfinite(uu).any(axis=0), np.argmax(uu, axis=0), -1).astype(np.intp)
    return Arbitration(frm, to, tt, labels, np.array(sig, dtype=np.float64),
                       np.array(att, dtype=np.float64) if rt is Transform else None,
                       chosen, quantity, unit)


def budget_chart(budget: Budget, path: str | Path, *, title: str | None = None) -> Path:
    """An uncertainty budget (:func:`gsv.budget`) as a horizontal bar chart (``gsv budget
    -o``): one bar per term, largest on top, its length the term's share of the derived
    uncertainty in percent (``term.fraction``: the mean of its shares of the variance of each
    quantity the type reports); edges' bars solid, dependencies' hatched (a dependency can
    remove variance: its bar then points left). The title names the derivation and its σ in
    the type's units. PNG or SVG by ``path``'s suffix; returns the path."""
    if not isinstance(budget, Budget):
        raise ArgumentTypeError(f"budget_chart draws a gsv.Budget (gsv.budget(derivation)); "
                                f"got {type(budget).__name__}")
    path = _image_path(path, "budget_chart")
    plt = _pyplot()
    d = budget.derivation
    if title is None:
        title = f"uncertainty budget of {' → '.join(map(str, d.path))}"
    cls = d.gsv.relation_type
    params = budget.value_params if budget.value_params is not None else d.value.params
    subtitle = f"σ: {format_value(cls, params, budget.covariance)}"
    terms = budget.terms
    labels = [t.label if t.kind == "edge" else f"{t.label} (dependency)" for t in terms]
    shares = [100.0 * float(t.fraction) for t in terms]
    with plt.rc_context({"svg.fonttype": "none"}):  # text stays text in the SVG
        longest = max((len(x) for x in labels), default=0)
        fig, ax = plt.subplots(figsize=(max(8.0, 5.0 + 0.07 * longest),
                                        1.3 + 0.42 * max(len(terms), 1)))
        try:
            low, high = min([0.0, *shares]), max([100.0, *shares])
            pad = 0.02 * (high - low)
            ys = np.arange(len(terms))[::-1]
            for y, share, term in zip(ys, shares, terms, strict=True):
                edge = term.kind == "edge"
                ax.barh(y, share, height=0.6, color=_COLORS[0] if edge else "white",
                        edgecolor=_COLORS[0] if edge else _COLORS[3],
                        hatch=None if edge else "//")
                ax.text(share + (pad if share >= 0 else -pad), y, f"{share:.1f}%",
                        va="center", ha="left" if share >= 0 else "right", fontsize=8)
            if not terms:
                ax.text(0.5, 0.5, "exactly known: no term adds uncertainty", ha="center",
                        va="center", transform=ax.transAxes)
            ax.set_yticks(ys)
            ax.set_yticklabels(labels, fontsize=8)
            ax.set_xlim(low - (6 * pad if low < 0 else 0.0), high + 6 * pad)
            ax.axvline(0.0, color="black", lw=0.8)
            ax.set_xlabel("share of the derived uncertainty, % (the mean of its shares of each "
                          "quantity's variance)")
            ax.set_title(f"{title}\n{subtitle}", fontsize=10)
            fig.tight_layout()
            fig.savefig(path, dpi=110)
        finally:
            plt.close(fig)
    return path


def layers(m: Model, path: str | Path, *, title: str | None = None) -> Path:
    """The three layers of model ``m`` as a diagram, one column per deployment: its basis
    GSVs (and sources) at the bottom, where they are estimated; above them the proxy GSVs
    that mirror another deployment's basis GSV (dashed arrows from the original); on top the
    composites, with an arrow from each member and the nodes linking the members. PNG or SVG
    by ``path``'s suffix; returns the path."""
    path = _image_path(path, "layers")
    gsvs, comps, sources = m.table("gsvs"), m.table("composites"), m.table("sources")
    deps = list(m.deployments) or [""]
    for spec in gsvs.values():
        if str(spec.get("deployment", "")) not in deps:
            deps.append(str(spec.get("deployment", "")))
    if not gsvs and not sources:
        raise InvalidArgumentError(f"model {m.name!r} declares no GSVs: no layers to draw")
    # (row, deployment) -> boxes: (key, text); key names the box for the arrows
    rows: dict[tuple[int, str], list[tuple[tuple[str, str, str], str]]] = {}

    def nodes_of(name: str) -> set[str]:
        return {x for e in gsvs.get(name, {}).get("edges", []) for x in (e["from"], e["to"])}

    for name, spec in gsvs.items():
        n_edges = len(spec.get("edges", []))
        home = str(spec.get("deployment", ""))
        rows.setdefault((0, home), []).append(
            (("basis", home, name),
             f"{name}\n{spec['type']}, {n_edges} edge{'s' if n_edges != 1 else ''}"))
    arrows: list[tuple[tuple[str, str, str], tuple[str, str, str], bool]] = []
    for d in deps:
        used = {x for c, spec in comps.items() if spec.get("deployment") == d
                for x in m.composite_members(c)}
        for name in sorted(used & set(sources)):
            rows.setdefault((0, d), []).append((("basis", d, name), f"{name}\nsource"))
        proxied = m.proxies_needed(d)
        for name, origin in proxied.items():
            rows.setdefault((1, d), []).append((("proxy", d, name),
                                                f"{name} (proxy)\nmirrored from {origin}"))
            arrows.append((("basis", origin, name), ("proxy", d, name), True))
        for c, spec in comps.items():
            if spec.get("deployment") != d:
                continue
            members = m.composite_members(c)
            shared = sorted({x for g in members for x in nodes_of(g)
                             if sum(x in nodes_of(h) for h in members) > 1})
            links = ", ".join(shared) if len(shared) <= 6 else \
                ", ".join(shared[:6]) + f" (+{len(shared) - 6})"
            rows.setdefault((2, d), []).append(
                (("composite", d, c), f"{c}\nlinks: {links or 'none'}"))
            for member in members:
                below = ("proxy", d, member) if member in proxied else ("basis", d, member)
                arrows.append((below, ("composite", d, c), False))
    width = {d: max([1, *(len(rows.get((r, d), [])) for r in range(3))]) for d in deps}
    pos: dict[tuple[str, str, str], tuple[float, float]] = {}
    x0 = 0.0
    spans: dict[str, tuple[float, float]] = {}
    for d in deps:
        for r in range(3):
            boxes = rows.get((r, d), [])
            for i, (key, _) in enumerate(boxes):
                pos[key] = (x0 + (i + 0.5) * width[d] / len(boxes), float(r))
        spans[d] = (x0, x0 + width[d])
        x0 += width[d] + 0.3
    plt = _pyplot()
    from matplotlib.patches import FancyArrowPatch

    row_names = ["basis GSVs\n(estimated here)", "proxy GSVs\n(mirrored)",
                 "composite GSVs\n(linked by shared nodes)"]
    style = {"basis": _COLORS[0], "proxy": _COLORS[1], "composite": _COLORS[2]}
    with plt.rc_context({"svg.fonttype": "none"}):
        fig, ax = plt.subplots(figsize=(max(6.0, 2.4 * x0 + 1.5), 5.2))
        try:
            for tail, head, mirrored in arrows:
                ax.add_patch(FancyArrowPatch(
                    pos[tail], pos[head], arrowstyle="-|>", mutation_scale=14, shrinkA=24,
                    shrinkB=24, color=style["proxy"] if mirrored else "grey",
                    linestyle="--" if mirrored else "-", linewidth=1.4,
                    connectionstyle="arc3,rad=0.15" if mirrored else "arc3,rad=0.0"))
            for boxes in rows.values():
                for key, text in boxes:
                    x, y = pos[key]
                    ax.text(x, y, text, ha="center", va="center", fontsize=8,
                            bbox={"boxstyle": "round", "fc": "white", "ec": style[key[0]],
                                  "lw": 1.5})
            for d, (left, right) in spans.items():
                ax.add_patch(plt.Rectangle((left, -0.55), right - left, 3.1, fill=False,
                                           linestyle=":", edgecolor="black", lw=0.8))
                ax.text((left + right) / 2, 2.62, f"deployment {d}" if d else "no deployment",
                        ha="center", va="bottom", fontsize=9, fontweight="bold")
            for r, text in enumerate(row_names):
                ax.text(-0.15, r, text, ha="right", va="center", fontsize=8,
                        color=list(style.values())[r])
            ax.set_xlim(-1.6, x0)
            ax.set_ylim(-0.7, 2.95)
            ax.set_axis_off()
            ax.set_title(title or f"{m.name}: basis, proxy and composite GSVs")
            fig.savefig(path, dpi=110, bbox_inches="tight")
        finally:
            plt.close(fig)
    return path
