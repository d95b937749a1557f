"""Model files: a system's relative states, their estimators, deployments and graphs, in TOML.

The paper's method (section 6) as a file a systems engineer writes: which relative states the
mission needs (state variables, of which relationship type, estimated by which estimator in
which deployment), which are constants, how they group into basis GSVs (per estimator and
deployment) and composites (per deployment; members from other deployments become proxy
GSVs there). ``load_model(path)`` reads and checks it, reporting **every** problem with
``file:line:column``; ``Model.build()`` makes the GSVs (all in one process, or one
deployment's, wired to a :class:`~gsv.Deployment`); ``Model.to_toml()`` writes it back.
docs/model-files.md describes every key.
"""

from __future__ import annotations

import difflib
import functools
import importlib
import importlib.util
import math
import tomllib
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from scipy.spatial.transform import Rotation

from ..api import BasisGSV, CompositeGSV
from ..deploy import Deployment
from ..errors import GSVError
from ..relations import Gain, Link, Offset, Relationship, Transform, Traversability
from ..timelines import DerivedStateVariable, StateVariable
from ._positions import Positions

__all__ = ["Built", "Model", "ModelError", "Problem", "load_model"]

FORMAT = 1
_BUILTIN: dict[str, type[Relationship]] = {
    c.__name__: c for c in (Transform, Offset, Gain, Link, Traversability)}
_UNITS = {"m": 1.0, "km": 1e3, "mm": 1e-3, "cm": 1e-2}
_ANGLES = {"rad": 1.0, "deg": math.pi / 180.0, "arcmin": math.pi / 10_800.0,
           "arcsec": math.pi / 648_000.0, "mrad": 1e-3, "urad": 1e-6}

_TOP = {"gsv_model", "name", "description", "deployments", "types", "state_variables",
        "constants", "sources", "gsvs", "composites", "policies"}
_POLICY = {"utility", "accept", "avoid", "prefer", "description"}
#: the built-in utilities a policy may name (higher is better)
UTILITIES = ("most certain", "highest rate", "lowest cost", "fewest hops")
_SOURCE = {"reader", "path", "paths", "description"}
# the keys a source of each reader takes beside _SOURCE (the gsv.io readers' options)
_READER_KEYS: dict[str, set[str]] = {
    "spk": set(), "oem": set(), "aem": set(), "urdf": set(), "fk": set(),
    "ck": {"sclk", "fk", "centers"},
    "rosbag": {"topics", "static_topics", "poses", "epoch_ns"},
}
_READERS = tuple(_READER_KEYS)
_MANY_FILES = ("spk", "ck", "fk")  # readers that take several files, in load order
_DEPLOYMENT = {"description", "listen", "connect", "store"}
_SV = {"type", "deployment", "estimator", "role", "interpolation", "window", "extrapolation",
       "on_duplicate", "description", "samples", "function", "inputs"}
_CONST_T = {"type", "translation", "unit", "rotation", "sigma", "covariance", "description"}
#: a Transform sample may also state its rate (what cubic Hermite interpolation needs)
_SAMPLE_T = _CONST_T | {"velocity", "angular_velocity"}
_CONST_S = {"type", "value", "variance", "sigma", "description", "db", "sigma_db", "symmetric"}
_ROT = {"quaternion", "rpy", "sequence", "axis_angle", "matrix", "unit"}
_SIGMA_T = {"translation", "rotation", "position", "attitude", "unit", "rotation_unit"}
_GSV = {"type", "deployment", "estimator", "edges", "dependencies", "description"}
_EDGE = {"from", "to", "state_variable", "constant", "name"}
_DEP = {"edges", "cross_covariance"}
_COMPOSITE = {"deployment", "members", "description"}


class ModelError(GSVError, ValueError):
    """A model file that cannot be used: every problem found, each with file:line:column."""

    def __init__(self, problems: list[Problem]) -> None:
        self.problems = problems
        head = f"{len(problems)} problem{'s' * (len(problems) != 1)} in the model"
        super().__init__(head + ":\n" + "\n".join(str(p) for p in problems))


@dataclass(frozen=True)
class Problem:
    """One problem: where (file, line, column, key path) and what was expected."""

    file: str
    line: int
    column: int
    path: str
    message: str

    def __str__(self) -> str:
        return f"{self.file}:{self.line}:{self.column}: {self.message}"


@dataclass
class Built:
    """What :meth:`Model.build` made: state variables, constants, basis GSVs (and proxy GSVs
    of other deployments' when built for one deployment), composites."""

    state_variables: dict[str, StateVariable[Any]]
    constants: dict[str, Relationship]
    gsvs: dict[str, Any]
    composites: dict[str, CompositeGSV[Any]]


@dataclass
class Model:
    """A checked model file (see the module docstring)."""

    path: str
    data: dict[str, Any]
    types: dict[str, type[Relationship]] = field(default_factory=dict)
    constants: dict[str, Relationship] = field(default_factory=dict)
    #: estimates given in the file, per state variable: (times, values)
    samples: dict[str, tuple[list[float], list[Relationship]]] = field(default_factory=dict)
    #: the functions of derived state variables, by name
    functions: dict[str, Any] = field(default_factory=dict)
    #: named arbitration policies: keyword arguments of ``derivations`` / ``relationship``
    policies: dict[str, dict[str, Any]] = field(default_factory=dict)
    #: where each key is in the file (problems found when building name their line)
    positions: Positions | None = field(default=None, repr=False, compare=False)

    def policy(self, name: str | None, built: Built | None = None) -> dict[str, Any]:
        """The keyword arguments of policy ``name`` for ``derivations(...)`` (None: none).
        With ``built`` (what :meth:`build` made), the names in ``avoid`` and ``prefer`` that
        are GSVs of it (and no node's) become those GSVs; otherwise they are node names."""
        if name is None:
            return {}
        if name not in self.policies:
            raise ModelError([self._problem(("policies",), f"no policy {name!r}; the model "
                                            f"has {sorted(self.policies) or 'none'}")])
        out = dict(self.policies[name])
        if built is not None:
            graphs = {**built.gsvs, **built.composites}
            nodes = {n for g in graphs.values() for n in g.nodes}
            for key in ("avoid", "prefer"):
                if key in out:
                    out[key] = tuple(graphs[x] if x in graphs and x not in nodes else x
                                     for x in out[key])
        return out

    # -------------------------------------------------------------------- views
    @property
    def name(self) -> str:
        return str(self.data.get("name", Path(self.path).stem))

    @property
    def deployments(self) -> list[str]:
        return list(self.data.get("deployments", {}))

    def table(self, key: str) -> dict[str, dict[str, Any]]:
        out: dict[str, dict[str, Any]] = self.data.get(key, {})
        return out

    def composite_members(self, name: str) -> list[str]:
        """The basis GSVs under composite ``name`` (through nested composites)."""
        out: list[str] = []
        for m in self.table("composites")[name].get("members", []):
            if m in self.table("composites"):
                out += [x for x in self.composite_members(m) if x not in out]
            elif m not in out:
                out.append(m)
        return out

    def proxies_needed(self, deployment: str) -> dict[str, str]:
        """GSVs estimated elsewhere that ``deployment``'s composites hold: name -> their
        deployment (each becomes a proxy GSV there)."""
        out: dict[str, str] = {}
        for name, c in self.table("composites").items():
            if c.get("deployment") != deployment:
                continue
            for m in self.composite_members(name):
                if m in self.table("sources"):
                    continue  # each deployment reads a source itself
                d = self.table("gsvs")[m].get("deployment")
                if d != deployment:
                    out[m] = str(d)
        return out

    # -------------------------------------------------------------------- building
    def build(self, deployment: str | None = None, *, with_deployment: Deployment | None = None,
              progress: Callable[[str, int, int], Any] | None = None) -> Built:
        """The graphs: every deployment's in one process (``deployment=None``), or those of
        ``deployment`` only, its composites holding proxy GSVs of other deployments' GSVs
        (made by ``with_deployment``, which also publishes this deployment's GSVs that other
        deployments hold). ``progress(source, done, total)`` follows the reading of each
        source's files. A source whose file cannot be read raises :class:`ModelError` naming
        the source's line and the reader's reason."""
        if deployment is not None and deployment not in self.table("deployments"):
            raise ModelError([self._problem(("deployments",), f"no deployment {deployment!r}; "
                                            f"the model has {self.deployments}")])
        here = None if deployment is None else {deployment}
        svs: dict[str, StateVariable[Any]] = {}
        for name, sv in self.table("state_variables").items():
            if (here is None or sv["deployment"] in here) and sv.get("role") != "derived":
                svs[name] = StateVariable(
                    name, self.types[sv["type"]], interpolation=sv.get("interpolation"),
                    window=sv.get("window"), extrapolation=sv.get("extrapolation", "raise"),
                    on_duplicate=sv.get("on_duplicate", "error"))
                restarting = (with_deployment is not None and name in
                              with_deployment.store.state_variables()
                              and with_deployment.store.committed_seq(name) > 0)
                if name in self.samples and not restarting:  # else its store has its history
                    times, values = self.samples[name]
                    cls = self.types[sv["type"]]
                    svs[name].update_many(np.asarray(times), cls.stack(values))
        derived = {n: sv for n, sv in self.table("state_variables").items()
                   if sv.get("role") == "derived" and (here is None or sv["deployment"] in here)}

        def make_derived(n: str) -> Any:
            if n not in svs:
                sv = derived[n]
                ins = [make_derived(x) if x in derived else svs[x] for x in sv["inputs"]]
                svs[n] = DerivedStateVariable(n, self.types[sv["type"]], ins, self.functions[n])
            return svs[n]

        for n in derived:
            make_derived(n)
        gsvs: dict[str, Any] = {}
        for name, g in self.table("gsvs").items():
            if here is not None and g["deployment"] not in here:
                continue
            graph = BasisGSV(name, self.types[g["type"]])
            edges = {}
            for k, e in enumerate(g.get("edges", [])):
                src = (svs[e["state_variable"]] if "state_variable" in e
                       else self.constants[e["constant"]])
                edge = graph.add_edge(e["from"], e["to"], src,  # a constant names its edge
                                      name=e.get("name", e.get("constant")))
                edges[e.get("name", str(k))] = edge
            deps = {(edges[d["edges"][0]], edges[d["edges"][1]]):
                    np.asarray(d["cross_covariance"], dtype=np.float64)
                    for d in g.get("dependencies", [])}
            if deps:
                graph.set_dependencies(deps)
            gsvs[name] = graph
        needed = {m for name, c in self.table("composites").items()
                  if here is None or c.get("deployment") in here
                  for m in self.composite_members(name)}
        failed = []
        for name, spec in self.table("sources").items():
            if here is None or name in needed:
                step = None if progress is None else functools.partial(progress, name)
                try:
                    gsvs[name] = read_source(spec, self.path, name, progress=step)
                except (OSError, GSVError) as exc:
                    failed.append(self._problem(("sources", name, "reader"),
                                                f"source {name!r} cannot be read: {exc}"))
        if failed:
            raise ModelError(failed)
        if deployment is not None and with_deployment is not None:
            for name, sv_obj in svs.items():  # the deployment holds their only writers
                if name not in derived:
                    with_deployment.basis(sv_obj,
                                          self.table("state_variables")[name]["estimator"])
        if deployment is not None:
            for m, source in self.proxies_needed(deployment).items():
                if with_deployment is None:
                    raise ModelError([self._problem(
                        ("composites",), f"deployment {deployment!r} holds GSV {m!r} of "
                        f"deployment {source!r}: building it needs a gsv.Deployment to mirror "
                        "it (build(..., with_deployment=dep))")])
                gsvs[m] = with_deployment.proxy_graph(source, m,
                                                      self.types[self.table("gsvs")[m]["type"]])
            if with_deployment is not None:
                for other in self.deployments:
                    if other == deployment:
                        continue
                    for m, source in self.proxies_needed(other).items():
                        if source == deployment:
                            with_deployment.publish_graph(gsvs[m])
        composites: dict[str, CompositeGSV[Any]] = {}

        def make(name: str) -> CompositeGSV[Any]:
            if name not in composites:
                parts = [make(m) if m in self.table("composites") else gsvs[m]
                         for m in self.table("composites")[name].get("members", [])]
                composites[name] = CompositeGSV(name, parts)
            return composites[name]

        for name, c in self.table("composites").items():
            if here is None or c.get("deployment") in here:
                make(name)
        consts = dict(self.constants)
        return Built(svs, consts, gsvs, composites)

    # -------------------------------------------------------------------- writing
    def to_toml(self) -> str:
        """The model as TOML (loading it again gives the same model)."""
        return dumps(self.data)

    def write(self, path: str | Path) -> None:
        Path(path).write_text(self.to_toml(), encoding="utf-8")

    def _problem(self, path: tuple[object, ...], message: str) -> Problem:
        line, col = (1, 1) if self.positions is None else self.positions.where(path)
        return Problem(self.path, line, col, ".".join(map(str, path)), message)


# ======================================================================== policies
def _builtin_utility(name: str) -> Any:
    """A built-in utility by name (higher is better), for a derivation ``d``."""
    if name == "most certain":
        from ..derive import most_certain

        return most_certain
    if name == "fewest hops":
        return lambda d: -float(len(d.hops))
    if name == "highest rate":
        return lambda d: float(np.mean(np.asarray(d.value.params)[..., 0]))
    return lambda d: -float(np.mean(np.asarray(d.value.params)[..., 0]))  # lowest cost


# ======================================================================== sources
def resolve(path: str, model_file: str) -> Path | None:
    """A source's file: relative to the model file, or ``pkg://package/inside/it`` (a file
    an installed package ships, e.g. ``pkg://skyfield_data/data/de421.bsp``)."""
    if path.startswith("pkg://"):
        package, _, inside = path[len("pkg://"):].partition("/")
        try:
            spec = importlib.util.find_spec(package)
        except (ImportError, ValueError):
            return None
        if spec is None or not spec.submodule_search_locations:
            return None
        return Path(next(iter(spec.submodule_search_locations))) / inside
    p = Path(path)
    return p if p.is_absolute() else Path(model_file).resolve().parent / p


def _files(value: Any, model_file: str) -> list[Path | None]:
    return [resolve(f, model_file) for f in ([value] if isinstance(value, str) else value)]


def read_source(src: dict[str, Any], model_file: str, name: str, *,
                progress: Callable[[int, int], Any] | None = None) -> Any:
    """The GSV a source's reader makes (gsv.io); ``progress(done, total)`` as the readers
    take it."""
    from .. import io as gio

    files = _files(src.get("paths", src.get("path")), model_file)
    reader = src["reader"]
    if reader == "spk":
        return gio.read_spk(files, name=name, progress=progress)
    if reader == "ck":
        fk = src.get("fk")
        return gio.read_ck(files, sclk=_files(src["sclk"], model_file),
                           fk=None if fk is None else _files(fk, model_file), name=name,
                           centers=bool(src.get("centers", False)), progress=progress)
    if reader == "fk":
        return gio.read_fk(files, name=name)
    if reader == "rosbag":
        options: dict[str, Any] = {k: src[k] for k in ("topics", "static_topics", "poses",
                                                        "epoch_ns") if k in src}
        return gio.read_rosbag(files[0], name=name, progress=progress, **options)
    if reader == "oem":
        return gio.read_oem(files[0], progress=progress)
    if reader == "aem":
        return gio.read_aem(files[0], progress=progress)
    return gio.read_urdf(files[0]).gsv


def _only_numbers(v: Any) -> bool:
    """``v`` is a number or (nested) lists of numbers, as TOML writes them: no strings,
    booleans or tables."""
    if isinstance(v, list):
        return all(_only_numbers(x) for x in v)
    return isinstance(v, int | float) and not isinstance(v, bool)


def _is_numbers(x: Any, three: bool) -> bool:
    """A number, or (``three``) a list of three numbers (booleans are not numbers)."""
    def num(v: Any) -> bool:
        return isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v)

    return num(x) or (three and isinstance(x, list) and len(x) == 3 and all(map(num, x)))


# ======================================================================== loading
def load_model(path: str | Path) -> Model:
    """Read and check the model file at ``path``; :class:`~gsv.model.ModelError` lists every
    problem."""
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except OSError as exc:
        raise ModelError([Problem(str(p), 1, 1, "", f"cannot read the model: {exc}")]) from None
    except UnicodeDecodeError as exc:
        line = p.read_bytes()[: exc.start].count(b"\n") + 1
        raise ModelError([Problem(str(p), line, 1, "", "not UTF-8 text (a model file is TOML, "
                                  f"UTF-8): byte {exc.start} ({exc.reason})")]) from None
    return loads(text, str(p))


def loads(text: str, filename: str = "<model>") -> Model:
    """:func:`load_model` of a text."""
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        line, col = _toml_position(str(exc))
        raise ModelError([Problem(filename, line, col, "", f"not valid TOML: {exc}")]) from None
    checker = _Checker(filename, data, Positions(text))
    model = checker.run()
    if checker.problems:
        raise ModelError(checker.problems)
    return model


def _did_you_mean(name: str, known: list[str], otherwise: str = "") -> str:
    """``"; did you mean 'x'?"`` for the closest of ``known``, else ``otherwise``."""
    near = difflib.get_close_matches(name, known, n=1)
    return f"; did you mean '{near[0]}'?" if near else otherwise


def _toml_position(message: str) -> tuple[int, int]:
    import re

    m = re.search(r"line (\d+), column (\d+)", message)
    return (int(m.group(1)), int(m.group(2))) if m else (1, 1)


class _Checker:
    def __init__(self, filename: str, data: dict[str, Any], pos: Positions) -> None:
        self.file = filename
        self.data = data
        self.pos = pos
        self.problems: list[Problem] = []
        self.types: dict[str, type[Relationship]] = dict(_BUILTIN)
        self.constants: dict[str, Relationship] = {}
        self.samples: dict[str, tuple[list[float], list[Relationship]]] = {}
        self.functions: dict[str, Any] = {}
        self.policies: dict[str, dict[str, Any]] = {}

    def add(self, path: tuple[object, ...], message: str) -> None:
        line, col = self.pos.where(path)
        self.problems.append(Problem(self.file, line, col, ".".join(map(str, path)), message))

    def keys(self, path: tuple[object, ...], table: Any, allowed: set[str]) -> bool:
        if not isinstance(table, dict):
            self.add(path, f"'{'.'.join(map(str, path))}' must be a table")
            return False
        for k in table:
            if k not in allowed:
                hint = _did_you_mean(k, sorted(allowed),
                                     f"; expected one of {', '.join(sorted(allowed))}")
                self.add((*path, k), f"unknown key '{k}'{hint}")
        return True

    def need(self, path: tuple[object, ...], table: dict[str, Any], key: str,
             kind: type | tuple[type, ...], what: str) -> Any:
        if key not in table:
            self.add(path, f"'{'.'.join(map(str, path))}' needs '{key}' ({what})")
            return None
        v = table[key]
        if not isinstance(v, kind) or (isinstance(v, bool) and kind is not bool):
            self.add((*path, key), f"'{key}' must be {what}; got {v!r}")
            return None
        return v

    # -------------------------------------------------------------------- the passes
    def run(self) -> Model:
        d = self.data
        self.keys((), d, _TOP)
        version = d.get("gsv_model")
        if version != FORMAT:
            self.add(("gsv_model",) if "gsv_model" in d else (),
                     f"'gsv_model = {FORMAT}' (the format version) is required"
                     + (f"; got {version!r}" if version is not None else ""))
        deployments = d.get("deployments", {})
        if self.keys(("deployments",), deployments, set(deployments) if isinstance(
                deployments, dict) else set()):
            for name, t in deployments.items():
                if not self.keys(("deployments", name), t, _DEPLOYMENT):
                    continue
                for key in ("listen", "connect"):
                    v = t.get(key, [])
                    if not isinstance(v, list) or not all(isinstance(x, str) for x in v):
                        self.add(("deployments", name, key), f"'{key}' is a list of Zenoh "
                                 "endpoints such as 'tcp/127.0.0.1:7447'")
                if "store" in t and not isinstance(t["store"], str):
                    self.add(("deployments", name, "store"), "'store' is the path of the "
                             "deployment's SQLite store (relative to the model file)")
        self._types(d.get("types", {}))
        svs = d.get("state_variables", {})
        if self.keys(("state_variables",), svs, set(svs) if isinstance(svs, dict) else set()):
            for name, sv in svs.items():
                self._state_variable(name, sv, deployments)
        consts = d.get("constants", {})
        if self.keys(("constants",), consts, set(consts) if isinstance(consts, dict) else set()):
            for name, c in consts.items():
                self._constant(name, c)
        sources = d.get("sources", {})
        if self.keys(("sources",), sources, set(sources) if isinstance(sources, dict) else set()):
            for name, src in sources.items():
                self._source(name, src)
        gsvs = d.get("gsvs", {})
        if self.keys(("gsvs",), gsvs, set(gsvs) if isinstance(gsvs, dict) else set()):
            estimators: dict[str, tuple[str, str]] = {}
            for name, g in gsvs.items():
                self._gsv(name, g, deployments, svs, consts, estimators)
        comps = d.get("composites", {})
        if self.keys(("composites",), comps, set(comps) if isinstance(comps, dict) else set()):
            for name, c in comps.items():
                self._composite(name, c, deployments, gsvs, comps)
        # a composite's members and the CLI's --graph name GSVs, sources and composites alike
        seen: dict[str, str] = {}
        for table in ("gsvs", "sources", "composites"):
            names = d.get(table, {})
            for name in names if isinstance(names, dict) else ():
                if name in seen:
                    self.add((table, name), f"{name!r} names a {seen[name]} already; GSVs, "
                             "sources and composites share one name space (members and "
                             "--graph name them)")
                else:
                    seen[name] = table[:-1] if table != "gsvs" else "GSV"
        policies = d.get("policies", {})
        if self.keys(("policies",), policies, set(policies) if isinstance(policies, dict)
                     else set()):
            for name, pol in policies.items():
                self._policy(name, pol)
        return Model(self.file, d, self.types, self.constants, self.samples, self.functions,
                     self.policies, self.pos)

    def _source(self, name: str, src: Any) -> None:
        """``[sources.NAME]``: a ``gsv.io`` reader, its file(s) and that reader's options."""
        path = ("sources", name)
        if not isinstance(src, dict):
            self.keys(path, src, _SOURCE)
            return
        reader = src.get("reader")
        known = isinstance(reader, str) and reader in _READER_KEYS
        allowed = _SOURCE | (_READER_KEYS[str(reader)] if known else set().union(
            *_READER_KEYS.values()))
        for k in src:
            if k not in allowed:
                others = [r for r, keys in _READER_KEYS.items() if k in keys]
                if others:  # a key of another reader: say whose
                    self.add((*path, k), f"'{k}' is an option of {' and '.join(others)} "
                             f"sources, not of a {reader} source")
                    continue
                hint = _did_you_mean(k, sorted(allowed),
                                     f"; expected one of {', '.join(sorted(allowed))}")
                self.add((*path, k), f"unknown key '{k}'{hint}")
        if not known:
            self.add((*path, "reader") if "reader" in src else path,
                     f"source {name!r} needs 'reader', one of {', '.join(_READERS)}; got "
                     f"{reader!r}")
        if "path" in src and "paths" in src:
            self.add(path, "give 'path' or 'paths', not both")
            return
        key = "paths" if "paths" in src else "path"
        if not self._source_files(path, key, src.get(key), single=key == "path",
                                  directories=reader == "rosbag"):
            self.add(path, f"source {name!r} needs 'path' (a file) or 'paths' (a list)")
            return
        if reader not in _MANY_FILES and key == "paths" and len(src["paths"]) != 1:
            self.add((*path, "paths"), f"a {reader} source reads one file")
        if reader == "ck":
            if "sclk" not in src:
                self.add(path, f"ck source {name!r} needs 'sclk': the SCLK kernel(s) of the "
                         "spacecraft clocks its C-kernels count in")
            elif not self._source_files(path, "sclk", src["sclk"]):
                self.add((*path, "sclk"), "'sclk' is a file or a list of files")
            if "fk" in src and not self._source_files(path, "fk", src["fk"]):
                self.add((*path, "fk"), "'fk' is a file or a list of files")
            if not isinstance(src.get("centers", False), bool):
                self.add((*path, "centers"), f"'centers' is true or false; got "
                         f"{src['centers']!r}")
        if reader == "rosbag":
            self._bag_options(path, src)

    def _source_files(self, path: tuple[object, ...], key: str, value: Any, *,
                      single: bool = False, directories: bool = False) -> bool:
        """Check that ``value`` (one file, or a list unless ``single``) names files that
        exist; False when it is not a file name or a list of them."""
        if isinstance(value, str):
            value, at = [value], [(*path, key)]
        elif (not single and isinstance(value, list) and value
              and all(isinstance(f, str) for f in value)):
            at = [(*path, key, k) for k in range(len(value))]
        else:
            return False
        for f, where in zip(value, at, strict=True):
            resolved = resolve(f, self.file)
            if resolved is None or not (resolved.is_file()
                                        or (directories and resolved.is_dir())):
                self.add(where, f"source {path[-1]!r}: no file {f!r}"
                         + (f" (looked at {resolved})" if resolved is not None else ""))
        return True

    def _bag_options(self, path: tuple[object, ...], src: dict[str, Any]) -> None:
        """A rosbag source's ``topics`` and ``static_topics`` (lists of topic names),
        ``poses`` (a table ``{topic = "child frame"}``, or a list of Odometry topics) and
        ``epoch_ns`` (an integer)."""
        for key in ("topics", "static_topics"):
            v = src.get(key)
            if v is not None and not (isinstance(v, list)
                                      and all(isinstance(x, str) for x in v)):
                self.add((*path, key), f"'{key}' is a list of topic names; got {v!r}")
        poses = src.get("poses")
        if poses is not None and not (
                (isinstance(poses, dict) and all(isinstance(x, str) for x in poses.values()))
                or (isinstance(poses, list) and all(isinstance(x, str) for x in poses))):
            self.add((*path, "poses"), "'poses' is a table {topic = \"child frame\"} "
                     "(PoseWithCovarianceStamped) or a list of Odometry topics")
        ep = src.get("epoch_ns")
        if ep is not None and (not isinstance(ep, int) or isinstance(ep, bool)):
            self.add((*path, "epoch_ns"), f"'epoch_ns' is an integer; got {ep!r}")

    def _policy(self, name: str, pol: Any) -> None:
        """``[policies.NAME]``: how a query arbitrates: ``utility`` (a built-in name or
        ``module:name``), ``accept`` (``module:name``), ``avoid`` and ``prefer`` (node or GSV
        names)."""
        path = ("policies", name)
        if not self.keys(path, pol, _POLICY):
            return
        out: dict[str, Any] = {}
        u = pol.get("utility")
        if u is not None:
            if u in UTILITIES:
                out["utility"] = _builtin_utility(str(u))
            elif isinstance(u, str) and ":" in u:
                fn = self._import(u, (*path, "utility"))
                if fn is not None:
                    out["utility"] = fn
            else:
                self.add((*path, "utility"), f"'utility' is one of {', '.join(UTILITIES)} or "
                         f"an import path 'module:name'; got {u!r}")
        a = pol.get("accept")
        if a is not None:
            fn = self._import(a, (*path, "accept")) if isinstance(a, str) and ":" in a else None
            if fn is None and not (isinstance(a, str) and ":" in a):
                self.add((*path, "accept"), f"'accept' is an import path 'module:name'; got "
                         f"{a!r}")
            elif fn is not None:
                out["accept"] = fn
        for key in ("avoid", "prefer"):
            v = pol.get(key)
            if v is None:
                continue
            if not isinstance(v, list) or not all(isinstance(x, str) for x in v):
                self.add((*path, key), f"'{key}' is a list of node or GSV names")
                continue
            out[key] = tuple(v)
        self.policies[name] = out

    def _types(self, types: Any) -> None:
        if not isinstance(types, dict):
            self.add(("types",), "'types' must be a table of name = \"module:Class\"")
            return
        for name, ref in types.items():
            path = ("types", name)
            if not isinstance(ref, str) or ":" not in ref:
                self.add(path, f"type {name!r} is given by an import path 'module:Class'; got "
                         f"{ref!r}")
                continue
            cls = self._import(ref, path)
            if cls is None:
                continue
            if not (isinstance(cls, type) and issubclass(cls, Relationship)):
                self.add(path, f"type {name!r}: {ref!r} is not a gsv.Relationship subclass")
                continue
            self.types[name] = cls

    def _type(self, path: tuple[object, ...], table: dict[str, Any]) -> str | None:
        t = self.need(path, table, "type", str, "a relationship type's name")
        if t is not None and t not in self.types:
            self.add((*path, "type"), f"unknown relationship type {t!r}" + _did_you_mean(
                t, sorted(self.types),
                f"; known: {', '.join(sorted(self.types))} (add yours under [types])"))
            return None
        return t  # type: ignore[no-any-return]

    def _deployment(self, path: tuple[object, ...], table: dict[str, Any],
                    deployments: dict[str, Any]) -> str | None:
        dep = self.need(path, table, "deployment", str, "the name of a deployment")
        if dep is not None and dep not in deployments:
            self.add((*path, "deployment"), f"unknown deployment {dep!r}" + _did_you_mean(
                dep, list(deployments), f"; declare it under [deployments.{dep}]"))
            return None
        return dep  # type: ignore[no-any-return]

    def _state_variable(self, name: str, sv: Any, deployments: dict[str, Any]) -> None:
        path = ("state_variables", name)
        if not self.keys(path, sv, _SV):
            return
        self._type(path, sv)
        self._deployment(path, sv, deployments)
        role = sv.get("role", "basis")
        if role == "derived":
            self._derived(name, path, sv)
            return
        self.need(path, sv, "estimator", str, "the name of the estimator that writes it")
        if role != "basis":
            self.add((*path, "role"), f"role {role!r}: a model's state variables are 'basis' "
                     "(estimated in their deployment) or 'derived' (computed by a function of "
                     "others); proxies follow from the composites that hold their GSVs "
                     "elsewhere")
        for key, options in (("interpolation", ("linear", "hold", "hermite")),
                             ("extrapolation", ("raise", "hold")),
                             ("on_duplicate", ("error", "replace"))):
            if key in sv and sv[key] not in options:
                self.add((*path, key), f"'{key}' is one of {', '.join(options)}; got "
                         f"{sv[key]!r}")
        w = sv.get("window")
        if w is not None and (isinstance(w, bool) or not isinstance(w, int | float) or w <= 0):
            self.add((*path, "window"), f"'window' is seconds > 0; got {w!r}")
        samples = sv.get("samples")
        if samples is not None:
            self._samples(name, path, sv, samples)

    def _derived(self, name: str, path: tuple[object, ...], sv: dict[str, Any]) -> None:
        """``role = "derived"``: ``function = "module:name"`` (called as ``function(t,
        *input_values)``, vectorized over times) of ``inputs`` (state variables of the same
        deployment)."""
        for key in ("samples", "interpolation", "window", "estimator"):
            if key in sv:
                self.add((*path, key), f"a derived state variable has no '{key}' (it is "
                         "computed from its inputs)")
        inputs = sv.get("inputs")
        svs = self.data.get("state_variables", {})
        if not isinstance(inputs, list) or not inputs or not all(
                isinstance(x, str) for x in inputs):
            self.add((*path, "inputs") if "inputs" in sv else path,
                     "a derived state variable needs 'inputs', a list of state variable names")
        else:
            for x in inputs:
                other = svs.get(x)
                if not isinstance(other, dict):
                    self.add((*path, "inputs"),
                             f"no state variable {x!r}" + _did_you_mean(x, list(svs)))
                elif other.get("deployment") != sv.get("deployment"):
                    self.add((*path, "inputs"), f"input {x!r} is estimated in deployment "
                             f"{other.get('deployment')!r}, not {sv.get('deployment')!r}")
            seen, stack = {name}, list(inputs)
            while stack:  # a cycle among derived state variables
                x = stack.pop()
                if x == name:
                    self.add((*path, "inputs"), f"state variable {name!r} is derived from "
                             "itself (through its inputs)")
                    break
                other = svs.get(x)
                if isinstance(other, dict) and other.get("role") == "derived" and x not in seen:
                    seen.add(x)
                    stack += [y for y in other.get("inputs", []) if isinstance(y, str)]
        ref = sv.get("function")
        if not isinstance(ref, str) or ":" not in ref:
            self.add((*path, "function") if "function" in sv else path,
                     "a derived state variable needs 'function', an import path "
                     "'module:name' (the model's folder is on the import path)")
            return
        fn = self._import(ref, (*path, "function"))
        if fn is not None and not callable(fn):
            self.add((*path, "function"), f"{ref!r} is not callable")
        elif fn is not None:
            self.functions[name] = fn

    def _import(self, ref: str, path: tuple[object, ...]) -> Any:
        """``module:name`` imported with the model file's folder on ``sys.path``."""
        import sys

        mod, _, attr = ref.rpartition(":")
        folder = str(Path(self.file).resolve().parent)
        if mod.endswith(".py"):  # a file, relative to the model's folder
            return self._import_file(Path(folder) / mod, attr, ref, path)
        added = folder not in sys.path
        if added:
            sys.path.insert(0, folder)
        try:
            return getattr(importlib.import_module(mod), attr)
        except (ImportError, AttributeError) as exc:
            self.add(path, f"cannot import {ref!r} ({type(exc).__name__}: {exc})")
            return None
        finally:
            if added:
                sys.path.remove(folder)

    def _import_file(self, file: Path, attr: str, ref: str, path: tuple[object, ...]) -> Any:
        import sys

        key = f"gsv_model_{abs(hash(str(file.resolve())))}"
        module = sys.modules.get(key)
        if module is None:
            spec = importlib.util.spec_from_file_location(key, file)
            if spec is None or spec.loader is None or not file.is_file():
                self.add(path, f"cannot import {ref!r}: no Python file {str(file)!r}")
                return None
            module = importlib.util.module_from_spec(spec)
            sys.modules[key] = module  # before running it (dataclasses look it up there)
            try:
                spec.loader.exec_module(module)
            except Exception as exc:
                del sys.modules[key]
                self.add(path, f"cannot import {ref!r} ({type(exc).__name__}: {exc})")
                return None
        if not hasattr(module, attr):
            self.add(path, f"cannot import {ref!r}: {file.name} has no {attr!r}")
            return None
        return getattr(module, attr)

    def _samples(self, name: str, path: tuple[object, ...], sv: dict[str, Any],
                 samples: Any) -> None:
        """Estimates given in the file: ``samples = [{ t = ..., <the keys of a constant> }]``
        with times increasing (kept in ``self.samples``)."""
        t_name = sv.get("type")
        if not isinstance(samples, list) or not samples:
            self.add((*path, "samples"), "'samples' is a non-empty array of { t = seconds, "
                     "...the value's keys as for a constant }")
            return
        if t_name not in self.types:
            return
        cls = self.types[t_name]
        times: list[float] = []
        values: list[Relationship] = []
        for k, item in enumerate(samples):
            sp = (*path, "samples", k)
            if not isinstance(item, dict):
                self.add(sp, "a sample is an inline table { t = seconds, ... }")
                return
            t = item.get("t")
            if isinstance(t, bool) or not isinstance(t, int | float) or not math.isfinite(t):
                self.add(sp, f"a sample needs 't' (seconds); got {t!r}")
                return
            if times and not t > times[-1]:
                self.add(sp, f"sample times must increase; {t!r} follows {times[-1]!r}")
                return
            body = {key: v for key, v in item.items() if key != "t"}
            body["type"] = t_name
            value = self._value(sp, body, cls, f"sample {k} of {name!r}", sample=True)
            if value is None:
                return
            if sv.get("interpolation") == "hermite" and not value._has_rate:
                self.add(sp, "this state variable interpolates with cubic Hermite, which needs "
                         "each sample's rate: give 'velocity' (and 'angular_velocity') of a "
                         "Transform sample, or choose another interpolation"
                         if cls is Transform else "this state variable interpolates with "
                         "cubic Hermite, which needs each sample's rate; a sample of "
                         f"{t_name} in a model has none: choose another interpolation")
                return
            times.append(float(t))
            values.append(value)
        self.samples[name] = (times, values)

    def _constant(self, name: str, c: Any) -> None:
        path = ("constants", name)
        if not isinstance(c, dict):
            self.add(path, f"constant {name!r} must be a table")
            return
        t = self._type(path, c)
        if t is None:
            self.keys(path, c, _CONST_T | _CONST_S)
            return
        value = self._value(path, c, self.types[t], f"constant {name!r}")
        if value is not None:
            self.constants[name] = value

    def _value(self, path: tuple[object, ...], c: dict[str, Any], cls: type[Relationship],
               what: str, sample: bool = False) -> Relationship | None:
        """A value of type ``cls`` from a constant's or a sample's table (its keys checked);
        None, with the problem added, when it is not one."""
        try:
            if cls is Transform:
                self.keys(path, c, _SAMPLE_T if sample else _CONST_T)
                return self._transform(path, c)
            self.keys(path, c, _CONST_S)
            return self._scalar(path, c, cls)
        except GSVError as exc:
            self.add(path, f"{what}: {exc}")
            return None

    def _numbers(self, path: tuple[object, ...], v: Any, shape: tuple[int, ...],
                 what: str) -> np.ndarray | None:
        a = None
        if _only_numbers(v):  # TOML numbers (not "0.5" nor true, which numpy would read)
            try:
                a = np.asarray(v, dtype=np.float64)
            except (TypeError, ValueError):
                a = None
        if a is None or a.shape != shape or not np.all(np.isfinite(a)):
            self.add(path, f"{what} must be {shape[0] if len(shape) == 1 else shape} finite "
                     f"numbers; got {v!r}")
            return None
        return a

    def _transform(self, path: tuple[object, ...], c: dict[str, Any]) -> Transform | None:
        unit = c.get("unit", "m")
        if unit not in _UNITS:
            self.add((*path, "unit"), f"'unit' is one of {', '.join(_UNITS)}; got {unit!r}")
            return None
        tr = self._numbers((*path, "translation"), c.get("translation", [0, 0, 0]), (3,),
                           "'translation'")
        rot = Rotation.identity()
        if "rotation" in c:
            r = self._rotation((*path, "rotation"), c["rotation"])
            if r is None:
                return None
            rot = r
        cov = None
        if "covariance" in c and "sigma" in c:
            self.add(path, "give 'sigma' or 'covariance', not both")
            return None
        if "covariance" in c:
            cov = self._numbers((*path, "covariance"), c["covariance"], (6, 6), "'covariance'")
            if cov is None:
                return None
        elif "sigma" in c:
            s = c["sigma"]
            if not self.keys((*path, "sigma"), s, _SIGMA_T):
                return None
            su = _UNITS.get(s.get("unit", "m"))
            au = _ANGLES.get(s.get("rotation_unit", "rad"))
            if su is None or au is None:
                self.add((*path, "sigma"), f"'unit' is one of {', '.join(_UNITS)}; "
                         f"'rotation_unit' one of {', '.join(_ANGLES)}")
                return None
            pose = "position" in s or "attitude" in s
            if pose and ("translation" in s or "rotation" in s):
                self.add((*path, "sigma"), "give 'position' and 'attitude' (the errors of the "
                         "frame's position and attitude) or 'translation' and 'rotation' (a "
                         "diagonal over the tangent vector (rho, phi)), not both")
                return None
            keys = ("position", "attitude") if pose else ("translation", "rotation")
            sig = []
            for key in keys:
                x = s.get(key, 0.0)
                a = (np.asarray(x, dtype=np.float64) if _is_numbers(x, pose) else None)
                if a is None or not np.all(a >= 0):
                    self.add((*path, "sigma", key), f"'{key}' is a number >= 0"
                             + (" or three (one per axis)" if pose else "") + f"; got {x!r}")
                    return None
                sig.append(np.broadcast_to(a, (3,)))
            if tr is None:
                return None
            if pose:
                rates = self._rates(path, c, _UNITS[unit])
                if rates is None:
                    return None
                return Transform.from_components(tr * _UNITS[unit], rot, None, *rates,
                                                 position_std=sig[0] * su,
                                                 attitude_std=sig[1] * au)
            cov = np.diag(np.concatenate([sig[0] * su, sig[1] * au]) ** 2)
        if tr is None:
            return None
        rates = self._rates(path, c, _UNITS[unit])
        if rates is None:
            return None
        return Transform.from_components(tr * _UNITS[unit], rot, cov, *rates)

    def _rates(self, path: tuple[object, ...], c: dict[str, Any],
               scale: float) -> tuple[Any, Any] | None:
        """A sample's ``velocity`` (3 numbers in its ``unit`` per second) and
        ``angular_velocity`` (3 numbers, rad/s, about the parent's axes): (None, None) when
        it gives neither (no rate); None, with the problem added, when one is bad."""
        if "velocity" not in c and "angular_velocity" not in c:
            return None, None
        v = self._numbers((*path, "velocity"), c.get("velocity", [0, 0, 0]), (3,),
                          "'velocity'")
        w = self._numbers((*path, "angular_velocity"), c.get("angular_velocity", [0, 0, 0]),
                          (3,), "'angular_velocity'")
        if v is None or w is None:
            return None
        return v * scale, w

    def _rotation(self, path: tuple[object, ...], r: Any) -> Rotation | None:
        if not self.keys(path, r, _ROT):
            return None
        forms = [k for k in ("quaternion", "rpy", "axis_angle", "matrix") if k in r]
        if len(forms) != 1:
            self.add(path, "a rotation gives exactly one of quaternion (x, y, z, w), rpy "
                     "(with 'sequence', default 'xyz'), axis_angle (x, y, z, angle) or matrix")
            return None
        unit = _ANGLES.get(r.get("unit", "rad"))
        if unit is None:
            self.add((*path, "unit"), f"'unit' is one of {', '.join(_ANGLES)}; got "
                     f"{r.get('unit')!r}")
            return None
        form = forms[0]
        if form == "quaternion":
            q = self._numbers((*path, form), r[form], (4,), "'quaternion'")
            if q is None:
                return None
            if abs(np.linalg.norm(q) - 1.0) > 1e-6:
                self.add((*path, form), f"'quaternion' (x, y, z, w) must have norm 1; it has "
                         f"{np.linalg.norm(q):.9g}")
                return None
            return Rotation.from_quat(q)
        if form == "rpy":
            a = self._numbers((*path, form), r[form], (3,), "'rpy'")
            seq = r.get("sequence", "xyz")
            if a is None:
                return None
            try:
                return Rotation.from_euler(seq, a * unit)
            except ValueError as exc:
                self.add((*path, "sequence"), f"'sequence' {seq!r}: {exc}")
                return None
        if form == "axis_angle":
            a = self._numbers((*path, form), r[form], (4,), "'axis_angle'")
            if a is None:
                return None
            n = np.linalg.norm(a[:3])
            if n == 0:
                self.add((*path, form), "'axis_angle' needs a non-zero axis")
                return None
            return Rotation.from_rotvec(a[:3] / n * a[3] * unit)
        m = self._numbers((*path, form), r[form], (3, 3), "'matrix'")
        if m is None:
            return None
        err = float(np.max(np.abs(m.T @ m - np.eye(3))))
        det = float(np.linalg.det(m))
        if err > 1e-6 or det < 0:
            why = (f"|R^T R - I| = {err:.3g}" if err > 1e-6 else
                   f"its determinant is {det:.6g}: a reflection")
            self.add((*path, form), f"'matrix' must be a rotation (orthonormal, det +1); {why}")
            return None
        return Rotation.from_matrix(m)

    def _scalar(self, path: tuple[object, ...], c: dict[str, Any],
                cls: type[Relationship]) -> Relationship | None:
        for key, only in (("db", Gain), ("sigma_db", Gain), ("symmetric", Link)):
            if key in c and cls is not only:
                self.add((*path, key), f"'{key}' is for {only.__name__} values")
                return None
        if cls is Gain:  # a ratio ('value') or decibels ('db'); its error in dB
            return self._gain_db(path, c)
        if cls is Link and "symmetric" in c and not isinstance(c["symmetric"], bool):
            self.add((*path, "symmetric"), "'symmetric' is true or false")
            return None
        v = self.need(path, c, "value", (int, float), "a number")
        if "variance" in c and "sigma" in c:
            self.add(path, "give 'sigma' or 'variance', not both")
            return None
        var = c.get("variance")
        if "sigma" in c:
            s = c["sigma"]
            if isinstance(s, bool) or not isinstance(s, int | float) or s < 0:
                self.add((*path, "sigma"), f"'sigma' is a number >= 0; got {s!r}")
                return None
            var = float(s) ** 2
        if var is not None and (isinstance(var, bool) or not isinstance(var, int | float)
                                or var < 0):
            self.add((*path, "variance"), f"'variance' is a number >= 0; got {var!r}")
            return None
        if v is None:
            return None
        if cls is Link:
            return Link(float(v), variance=0.0 if var is None else float(var),
                        symmetric=bool(c.get("symmetric", False)))
        out: Relationship = cls(float(v), variance=0.0 if var is None else float(var))  # type: ignore[call-arg]
        return out

    def _gain_db(self, path: tuple[object, ...], c: dict[str, Any]) -> Relationship | None:
        """A Gain in decibels: ``db`` (10 log10 of the power ratio) and ``sigma_db``."""
        if "value" in c and "db" in c:
            self.add(path, "give 'value' (a ratio) or 'db', not both")
            return None
        for k in ("variance", "sigma"):
            if k in c:
                self.add((*path, k), f"a Gain's uncertainty is log-normal: give 'sigma_db' "
                         f"(its standard deviation in dB), not '{k}'")
                return None
        if "db" not in c:  # a ratio with its error in dB: value and sigma_db
            v = c.get("value")
            if isinstance(v, bool) or not isinstance(v, int | float) or not v > 0 or \
                    not math.isfinite(v):
                self.add((*path, "value"), "a Gain takes 'value' (a power ratio > 0) or 'db' "
                         f"(decibels); got value {v!r}")
                return None
            db: Any = 10.0 * math.log10(float(v))
            ratio: float | None = float(v)
        else:
            db, ratio = c.get("db"), None
        if isinstance(db, bool) or not isinstance(db, int | float) or not math.isfinite(db):
            self.add((*path, "db"), f"'db' is a number of decibels; got {db!r}")
            return None
        s = c.get("sigma_db", 0.0)
        if isinstance(s, bool) or not isinstance(s, int | float) or s < 0:
            self.add((*path, "sigma_db"), f"'sigma_db' is a number >= 0; got {s!r}")
            return None
        return Gain(10.0 ** (float(db) / 10.0) if ratio is None else ratio, db_std=float(s))

    def _gsv(self, name: str, g: Any, deployments: dict[str, Any], svs: dict[str, Any],
             consts: dict[str, Any], estimators: dict[str, tuple[str, str]]) -> None:
        path = ("gsvs", name)
        if not self.keys(path, g, _GSV):
            return
        t = self._type(path, g)
        dep = self._deployment(path, g, deployments)
        est = g.get("estimator")
        edges = g.get("edges", [])
        if not isinstance(edges, list):
            self.add((*path, "edges"), "'edges' is an array of {from, to, state_variable | "
                     "constant} tables")
            return
        names: dict[str, int] = {}
        for k, e in enumerate(edges):
            ep = (*path, "edges", k)
            if not self.keys(ep, e, _EDGE):
                continue
            frm = self.need(ep, e, "from", str, "a node name")
            to = self.need(ep, e, "to", str, "a node name")
            if frm is not None and frm == to:
                self.add(ep, f"edge {frm!r} -> {to!r}: a node's relationship to itself is the "
                         "identity")
            if "name" in e:
                if str(e["name"]) in names:
                    self.add((*ep, "name"), f"edge name {e['name']!r} is used twice in GSV "
                             f"{name!r} (edge {names[str(e['name'])]} and edge {k}); "
                             "dependencies name edges by it")
                names[str(e["name"])] = k
            has_sv, has_c = "state_variable" in e, "constant" in e
            if has_sv == has_c:
                self.add(ep, "an edge holds exactly one of 'state_variable' or 'constant'")
                continue
            if has_sv:
                sv_name = e["state_variable"]
                if not isinstance(sv_name, str):
                    self.add((*ep, "state_variable"), "'state_variable' names a "
                             "[state_variables] table (a string); got "
                             f"{type(sv_name).__name__} {sv_name!r:.60}")
                    continue
                sv = svs.get(sv_name) if isinstance(svs, dict) else None
                if not isinstance(sv, dict):
                    self.add((*ep, "state_variable"), f"no state variable {sv_name!r}"
                             + _did_you_mean(str(sv_name), list(svs)))
                    continue
                if (dep is not None and sv.get("deployment") in deployments
                        and sv.get("deployment") != dep):
                    self.add((*ep, "state_variable"),
                             f"state variable {sv_name!r} is estimated in deployment "
                             f"{sv.get('deployment')!r} but GSV {name!r} of deployment {dep!r} "
                             "lists it as basis")
                if t is not None and sv.get("type") not in (None, t):
                    self.add((*ep, "state_variable"), f"state variable {sv_name!r} holds "
                             f"{sv.get('type')}; GSV {name!r} holds {t}")
                if est is not None and sv.get("estimator") not in (None, est):
                    self.add((*ep, "state_variable"), f"state variable {sv_name!r} is "
                             f"estimated by {sv.get('estimator')!r}; GSV {name!r} groups the "
                             f"estimates of {est!r}")
                owner = estimators.get(sv_name)
                if owner is not None and owner[0] != name and owner[1] != str(est):
                    self.add((*ep, "state_variable"), f"state variable {sv_name!r} would have "
                             f"two estimators: GSV {owner[0]!r} ({owner[1]!r}) and GSV {name!r} "
                             f"({est!r})")
                estimators.setdefault(sv_name, (name, str(est)))
            else:
                c_name = e["constant"]
                if not isinstance(c_name, str):
                    self.add((*ep, "constant"), "'constant' names a [constants] table (a "
                             f"string, e.g. constant = \"amplifier\"); got "
                             f"{type(c_name).__name__} {c_name!r:.60}")
                    continue
                c = consts.get(c_name) if isinstance(consts, dict) else None
                if not isinstance(c, dict):
                    self.add((*ep, "constant"), f"no constant {c_name!r}"
                             + _did_you_mean(str(c_name), list(consts)))
                    continue
                if t is not None and c.get("type") not in (None, t):
                    self.add((*ep, "constant"), f"constant {c_name!r} holds {c.get('type')}; "
                             f"GSV {name!r} holds {t}")
        for k, dd in enumerate(g.get("dependencies", [])):
            dp = (*path, "dependencies", k)
            if not self.keys(dp, dd, _DEP):
                continue
            pair = dd.get("edges")
            if not (isinstance(pair, list) and len(pair) == 2 and all(
                    isinstance(x, str) and x in names for x in pair)):
                self.add(dp, f"'edges' names two of this GSV's named edges; got {pair!r} "
                         f"(named: {sorted(names)})")
            if t is not None and "cross_covariance" in dd:
                dof = self.types[t].dof
                self._numbers((*dp, "cross_covariance"), dd["cross_covariance"], (dof, dof),
                              "'cross_covariance'")

    def _composite(self, name: str, c: Any, deployments: dict[str, Any], gsvs: dict[str, Any],
                   comps: dict[str, Any]) -> None:
        path = ("composites", name)
        if not self.keys(path, c, _COMPOSITE):
            return
        self._deployment(path, c, deployments)
        members = self.need(path, c, "members", list, "a list of GSV or composite names")
        if not members:
            if members is not None:
                self.add((*path, "members"), "a composite needs at least one member")
            return
        kinds: dict[str, list[str]] = {}
        for m in members:
            if m == name:
                self.add((*path, "members"), f"composite {name!r} lists itself")
                continue
            if isinstance(gsvs, dict) and m in gsvs and isinstance(gsvs[m], dict):
                kinds.setdefault(str(gsvs[m].get("type")), []).append(m)
            elif isinstance(comps, dict) and m in comps:
                continue
            elif m in self.data.get("sources", {}):
                kinds.setdefault("Transform", []).append(m)
            else:
                self.add((*path, "members"), f"no GSV, source or composite {m!r}"
                         + _did_you_mean(str(m), [*gsvs, *comps, *self.data.get("sources", {})]))
        if len(kinds) > 1:
            self.add((*path, "members"), "a composite holds one relationship type; its members "
                     "hold " + ", ".join(f"{k} ({', '.join(v)})" for k, v in kinds.items()))


# ======================================================================== writing TOML
def dumps(data: dict[str, Any]) -> str:
    """``data`` (what a model file holds) as TOML: scalars and arrays first, then tables."""
    lines: list[str] = []
    _table(lines, (), data)
    return "\n".join(lines).strip() + "\n"


def _key(k: str) -> str:
    import re

    return k if re.fullmatch(r"[A-Za-z0-9_-]+", k) else _string(k)


def _string(s: str) -> str:
    return '"' + s.replace("\\", "\\\\").replace('"', '\\"').replace("\n", "\\n") + '"'


def _value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        return repr(v) if math.isfinite(v) else ("nan" if v != v else ("inf" if v > 0 else "-inf"))
    if isinstance(v, str):
        return _string(v)
    if isinstance(v, list):
        return "[" + ", ".join(_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{" + ", ".join(f"{_key(k)} = {_value(x)}" for k, x in v.items()) + "}"
    raise TypeError(f"cannot write {type(v).__name__} to TOML")


def _table(lines: list[str], path: tuple[str, ...], t: dict[str, Any]) -> None:
    plain = {k: v for k, v in t.items() if not isinstance(v, dict)}
    tables = {k: v for k, v in t.items() if isinstance(v, dict)}
    if path and (plain or not tables):
        lines.append("")
        lines.append("[" + ".".join(_key(p) for p in path) + "]")
    for k, v in plain.items():
        lines.append(f"{_key(k)} = {_value(v)}")
    for k, v in tables.items():
        _table(lines, (*path, k), v)
