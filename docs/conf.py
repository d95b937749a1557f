"""Sphinx configuration of gsv's documentation site (``make docs``).

The pages stay Markdown (MyST-Parser); the API reference (api.md) is autodoc of the public
facade, run from eval-rst blocks. ``make docs`` builds with warnings as errors.
"""

from __future__ import annotations

import builtins
import sys
from pathlib import Path

from docutils import nodes
from sphinx import addnodes
from sphinx.transforms.post_transforms import SphinxPostTransform

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "src"))  # the source tree (the editable install has it too)
sys.path.insert(0, str(ROOT / "docs" / "_ext"))  # this site's own Sphinx extensions

project = "gsv: Graph State Variables"
author = "gsv contributors"
copyright = "gsv contributors"
release = version = "0.1.0"

extensions = [
    "myst_parser",
    "sphinx.ext.autodoc",
    "sphinx.ext.viewcode",
    "benchtables",  # docs/_ext/benchtables.py: the benchmark tables from the results files
    "pictures",  # docs/_ext/pictures.py: the pictures, drawn from the worked models
]

source_suffix = {".md": "markdown"}
root_doc = "index"
exclude_patterns = ["_build", "Thumbs.db", ".DS_Store"]

# MyST: [x](other.md) links resolve to the pages; headings get anchors so #section links work
myst_enable_extensions = ["colon_fence", "deflist"]
myst_heading_anchors = 3

# autodoc: members in source order, signatures as written (the annotations are strings under
# `from __future__ import annotations`; their names are shown, not resolved)
autodoc_member_order = "bysource"
autodoc_typehints = "signature"
autodoc_preserve_defaults = True
autodoc_default_options = {"members": True, "undoc-members": True, "show-inheritance": True}

# Cross-references are checked (nitpicky): a :class:/:meth:/:func: role in a docstring that names
# nothing documented fails the build. What is ignored, and why:
nitpicky = True
nitpick_ignore_regex = [
    # third-party and standard-library types in signatures and bases (no intersphinx: the build
    # needs no network)
    (r"py:.*", r"(numpy|scipy|collections\.abc|abc|os|typing|pathlib)(\..*)?"),
    # type variables of generic classes (R: the relationship type, V: a value)
    (r"py:.*", r"gsv(\.\w+)*\.(R|V|Value)"),
    # internal classes a public one derives from or a signature names (private modules, or
    # private names, whose public equivalent does not exist; see _public_name below)
    (r"py:.*", r"gsv(\.\w+)*\._\w+(\.\w+)*"),
    # the same internal names as signatures print them (``from __future__ import annotations``:
    # the annotation's text, unqualified): array aliases (FloatArray: a float64 ndarray) and
    # classes of internal layers (the relationship types' cores, search and budget records)
    (r"py:class", r"(Float|Bool|Int)Array|V|\w+Core|Role|Extrapolation|SearchStats|Candidate"
                  r"|Linearizable|BudgetTerm|gsv\.graph\.SpanningForest"),
    # instance attributes a class's docstring describes itself (``self.path = ...`` in
    # ``__init__``: autodoc sees no class attribute to document)
    (r"py:attr", r"[a-z_]+"),
]


def _public_name(app, env, node, contnode):
    """Resolve a reference to an internal path (``gsv.timelines._state_variable.StateVariable``,
    ``gsv.errors.InvalidArgumentError``, a bare ``Deployment`` in ``gsv.deploy``) to the
    public object of that name when the API reference documents one."""
    if node.get("refdomain") != "py":
        return None
    target = node["reftarget"].lstrip("~.")
    name = target.rsplit(".", 1)[-1]
    domain = env.get_domain("py")
    objects = domain.objects
    candidates = [f"gsv.{name}", f"gsv.deploy.{name}", f"gsv.io.{name}"]
    cls = node.get("py:class")
    if cls and "." not in target:  # an attribute or method of the class the docstring is on
        mod = node.get("py:module")
        candidates.insert(0, f"{mod}.{cls}.{target}" if mod else f"{cls}.{target}")
    for full in candidates:
        if full in objects:
            return domain.resolve_xref(env, node["refdoc"], app.builder, node["reftype"],
                                       full, node, contnode)
    return None


class _BuiltinsAsText(SphinxPostTransform):
    """Signatures' references to built-ins (``type[R]``, ``int``) as plain text: nothing here
    documents them, and Sphinx's fuzzy search would otherwise link ``type`` to whichever
    documented attribute is named ``type`` (and warn that it found several)."""

    default_priority = 5  # before the references are resolved (10)

    def run(self, **kwargs):
        for node in self.document.findall(addnodes.pending_xref):
            if (node.get("refdomain") == "py" and node.get("reftype") in ("class", "obj")
                    and node["reftarget"] in _BUILTINS):
                node.replace_self(node.children or [nodes.Text(node["reftarget"])])


_BUILTINS = frozenset(n for n in dir(builtins)
                      if not n.startswith("_") and isinstance(getattr(builtins, n), type))


def setup(app):
    app.connect("missing-reference", _public_name)
    app.add_post_transform(_BuiltinsAsText)

html_theme = "furo"
html_title = "gsv"
