"""Text frame kernels (FK): frame names and ids, fixed offset (TK) frames, CK frames.

A frame is declared by ``FRAME_<name> = <id>`` and ``FRAME_<id>_NAME``, ``_CLASS``
(3: CK frame, its attitude from a C-kernel of instrument ``_CLASS_ID``; 4: TK frame, a fixed
offset), ``_CENTER`` (a body id, or a body name as ``bodn2c`` reads it: the kernel's
``NAIF_BODY_NAME`` / ``NAIF_BODY_CODE`` pairs, then the built-in table). A TK frame's
offset from ``TKFRAME_<id>_RELATIVE`` (a frame name) is ``TKFRAME_<id>_SPEC``:

- ``'MATRIX'``: ``TKFRAME_<id>_MATRIX``, nine numbers in column order;
- ``'ANGLES'``: ``_ANGLES`` (three), ``_AXES`` (three of 1, 2, 3), ``_UNITS`` (``'DEGREES'``,
  ``'RADIANS'``, ``'ARCSECONDS'``, ``'ARCMINUTES'``, ``'HOURANGLE'``, ``'MINUTEANGLE'``,
  ``'SECONDANGLE'``): the matrix ``[a1]_x1 [a2]_x2 [a3]_x3``, ``[a]_i`` SPICE's ``rotate``
  (the frame rotated by ``a`` about axis ``i``);
- ``'QUATERNION'``: ``_Q``, a SPICE quaternion (cos, sin-scaled axis): its ``q2m`` matrix.

Each gives the matrix that takes a vector's components in the TK frame to the relative
frame, ``pxform(tk, relative)`` (checked against CSPICE for all three), which is exactly
gsv's rotation of the edge ``relative -> tk`` (``pxform(relative, tk)`` transposed). The
``TKFRAME_`` variables may name the frame by id or by name, as SPICE allows.

Frame names are compared as SPICE compares them, upper case and stripped: the nodes are
``FRAME_<id>_NAME`` and ``TKFRAME_<id>_RELATIVE`` so normalised (``'j2000'`` is ``J2000``).
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy.spatial.transform import Rotation

from .._arrays import FloatArray
from ..api import BasisGSV
from ..errors import ArgumentTypeError, InvalidArgumentError
from ..relations import Transform
from ._format import FormatError
from ._naif import FRAMES, frame_id, inertial_to_j2000, naif_id
from ._textkernel import TextKernel, read_text_kernel

__all__ = ["FrameInfo", "frame_key", "frame_table", "read_fk", "tk_rotation"]

_UNITS = {
    "RADIANS": 1.0, "DEGREES": np.pi / 180.0, "ARCMINUTES": np.pi / 180.0 / 60.0,
    "ARCSECONDS": np.pi / 180.0 / 3600.0, "HOURANGLE": np.pi / 12.0,
    "MINUTEANGLE": np.pi / 12.0 / 60.0, "SECONDANGLE": np.pi / 12.0 / 3600.0,
}


@dataclass(frozen=True)
class FrameInfo:
    """A frame an FK declares: ``id``, ``name``, ``frame_class`` (2 PCK, 3 CK, 4 TK, 5
    dynamic), ``class_id`` (for a CK frame: the CK instrument id), ``center``."""

    id: int
    name: str
    frame_class: int
    class_id: int
    center: int


def _int(kernel: TextKernel, name: str) -> int:
    v = kernel.numbers(name, 1)[0]
    if v != int(v):
        raise kernel.error(name, f"{v!r}; expected a whole number")
    return int(v)


def frame_table(kernel: TextKernel) -> dict[int, FrameInfo]:
    """Every frame the kernel declares (``FRAME_<id>_NAME`` and friends), by id."""
    out: dict[int, FrameInfo] = {}
    for var in list(kernel.values):
        if not (var.startswith("FRAME_") and var.endswith("_NAME")):
            continue
        mid = var[len("FRAME_") : -len("_NAME")]
        try:
            fid = int(mid)
        except ValueError:
            continue
        names = kernel.strings(var)
        if not names or len(names) != 1 or not names[0].strip():
            raise kernel.error(var, "expected one frame name in quotes")
        raw = names[0].strip()
        name = frame_key(raw)
        for part in ("CLASS", "CLASS_ID", "CENTER"):
            if f"FRAME_{fid}_{part}" not in kernel:
                raise FormatError(
                    f"frame {name} ({fid}): missing variable FRAME_{fid}_{part}",
                    path=kernel.lines[var][0], line=kernel.lines[var][1],
                )
        for key in dict.fromkeys((f"FRAME_{raw}", f"FRAME_{name}")):
            declared = kernel.get(key)
            if declared is not None and declared != [float(fid)]:
                raise kernel.error(key, f"{declared!r}; FRAME_{fid}_NAME says {fid}")
        out[fid] = FrameInfo(fid, name, _int(kernel, f"FRAME_{fid}_CLASS"),
                             _int(kernel, f"FRAME_{fid}_CLASS_ID"), _center(kernel, fid))
    return out


def _body_names(kernel: TextKernel) -> dict[str, int]:
    """The kernel's own body names (``NAIF_BODY_NAME`` / ``NAIF_BODY_CODE``, as ``boddef``),
    keyed as ``bodn2c`` compares names; a later pair wins."""
    names = kernel.strings("NAIF_BODY_NAME") if "NAIF_BODY_NAME" in kernel else None
    if not names:
        return {}
    codes = kernel.numbers("NAIF_BODY_CODE", len(names), anchor="NAIF_BODY_NAME")
    return {" ".join(n.upper().split()): int(c) for n, c in zip(names, codes, strict=True)}


def _center(kernel: TextKernel, fid: int) -> int:
    """``FRAME_<id>_CENTER``: a NAIF body id, or a body name (SPICE allows both), looked up in
    the kernel's ``NAIF_BODY_NAME`` table, then in the built-in one (``bodn2c``)."""
    var = f"FRAME_{fid}_CENTER"
    if isinstance(kernel.get(var)[0], float):
        return _int(kernel, var)
    names = kernel.strings(var)
    if not names or len(names) != 1 or not names[0].strip():
        raise kernel.error(var, f"{names!r}; expected one body id or one body name in quotes")
    own = _body_names(kernel).get(" ".join(names[0].upper().split()))
    if own is not None:
        return own
    try:
        return naif_id(names[0])
    except InvalidArgumentError as exc:
        hint = str(exc).split("unknown body name ", 1)[-1]
        raise kernel.error(var, f"unknown body name {hint}; give the body's NAIF id, or "
                           "declare the name with NAIF_BODY_NAME / NAIF_BODY_CODE") from None


def frame_key(name: str) -> str:
    """A frame name as SPICE compares frame names (``namfrm``): upper case, stripped. Every
    frame node gsv makes from a kernel is named so (``'j2000'`` is the node ``J2000``)."""
    return name.strip().upper()


def _tk_var(kernel: TextKernel, info: FrameInfo, part: str) -> str:
    for key in (f"TKFRAME_{info.id}_{part}", f"TKFRAME_{info.name}_{part}"):
        if key in kernel:
            return key
    by_name = f"TKFRAME_{info.name}_{part}"  # the name spelled in another case
    for key in kernel.values:
        if key.upper() == by_name:
            return key
    return f"TKFRAME_{info.id}_{part}"


def tk_rotation(kernel: TextKernel, info: FrameInfo) -> tuple[str, FloatArray]:
    """The relative frame's name and the matrix taking TK-frame components to it."""
    rel_var = _tk_var(kernel, info, "RELATIVE")
    rel = kernel.strings(rel_var)
    anchor = f"FRAME_{info.id}_NAME"
    if not rel or len(rel) != 1:
        raise kernel.missing(rel_var, f" (TK frame {info.name}: the frame its offset is "
                             "relative to, one name in quotes)", anchor)
    spec_var = _tk_var(kernel, info, "SPEC")
    spec = kernel.strings(spec_var)
    if not spec:
        raise kernel.missing(spec_var, f" (TK frame {info.name}: 'MATRIX', 'ANGLES' or "
                             "'QUATERNION')", anchor)
    kind = spec[0].strip().upper()
    if kind == "MATRIX":
        var = _tk_var(kernel, info, "MATRIX")
        m = np.array(kernel.numbers(var, 9, anchor=anchor)).reshape(3, 3).T  # column order
        if not np.allclose(m @ m.T, np.eye(3), atol=1e-9) or np.linalg.det(m) <= 0:
            raise kernel.error(var, "not a rotation matrix (expected orthonormal, det +1)")
        # re-orthonormalize the nine printed digits' round-off away
        rot: FloatArray = Rotation.from_matrix(m).as_matrix()
    elif kind == "ANGLES":
        var = _tk_var(kernel, info, "ANGLES")
        angles = np.array(kernel.numbers(var, 3, anchor=anchor))
        axes_var = _tk_var(kernel, info, "AXES")
        axes = kernel.numbers(axes_var, 3, anchor=anchor)
        if any(a not in (1.0, 2.0, 3.0) for a in axes):
            raise kernel.error(axes_var, f"{axes!r}; expected three of 1, 2, 3 (x, y, z)")
        units_var = _tk_var(kernel, info, "UNITS")
        units = kernel.strings(units_var)
        if not units or units[0].strip().upper() not in _UNITS:
            raise kernel.error(units_var if units else var,
                               f"units {units!r}; expected one of {', '.join(_UNITS)}")
        a = angles * _UNITS[units[0].strip().upper()]
        rot = np.eye(3)
        for ang, ax in zip(a, axes, strict=True):  # [a1]_x1 [a2]_x2 [a3]_x3
            rot = rot @ _frame_rotation(ang, int(ax))
    elif kind == "QUATERNION":
        var = _tk_var(kernel, info, "Q")
        q = np.array(kernel.numbers(var, 4, anchor=anchor))
        if not abs(np.linalg.norm(q) - 1.0) < 1e-6:
            norm = float(np.linalg.norm(q))
            raise kernel.error(var, f"norm {norm!r}; expected a unit quaternion")
        rot = Rotation.from_quat([q[1], q[2], q[3], q[0]]).as_matrix()
    else:
        raise kernel.error(spec_var, f"{spec[0]!r}; supported: 'MATRIX', 'ANGLES', 'QUATERNION'")
    return frame_key(rel[0]), rot


def _frame_rotation(angle: float, axis: int) -> FloatArray:
    """SPICE's ``rotate``: the matrix of a frame rotated by ``angle`` about ``axis``."""
    c, s = np.cos(angle), np.sin(angle)
    i, j = {1: (1, 2), 2: (2, 0), 3: (0, 1)}[axis]
    m = np.eye(3)
    m[i, i] = m[j, j] = c
    m[i, j] = s
    m[j, i] = -s
    return m


def frame_names(kernel: TextKernel | None) -> dict[int, str]:
    """Frame id -> name: SPICE's built-in frames and the kernel's."""
    out = dict(FRAMES)
    if kernel is not None:
        out.update({i: f.name for i, f in frame_table(kernel).items()})
    return out


def read_fk(paths: Any, *, into: BasisGSV[Transform] | None = None,
            name: str | None = None) -> BasisGSV[Transform]:
    """The fixed offset (TK) frames of one or more text frame kernels: one constant edge
    ``relative -> frame`` per TK frame, whose rotation is ``pxform(frame, relative)`` (the
    transpose of ``pxform(relative, frame)``), zero translation. Nodes are frame names.
    ``into``: a Transform GSV to add the edges to (default: a new one, named ``name``).
    A TK frame relative to a built-in inertial frame other than J2000 (ECLIPJ2000, B1950,
    GALACTIC, ...) also gets that frame's constant edge ``J2000 -> frame`` (rotation
    ``pxform(frame, "J2000")``), once, so that it joins J2000."""
    if into is not None and (not isinstance(into, BasisGSV) or into.relation_type is not Transform):
        raise ArgumentTypeError(f"read_fk: into must be a Transform BasisGSV; got {into!r}")
    kernel = paths if isinstance(paths, TextKernel) else read_text_kernel(paths)
    edges = fk_edges(kernel)
    first = paths if isinstance(paths, str | os.PathLike) else "fk"
    g = into if into is not None else BasisGSV(
        name if name is not None else os.path.basename(os.fspath(first)), Transform)
    for rel, frame, value in edges:
        g.add_edge(rel, frame, value, name=f"TK {rel} -> {frame}")
    add_inertial_edges(g, [rel for rel, _, _ in edges])
    return g


def inertial_edges(frames: Any) -> list[tuple[str, str, Transform]]:
    """(``"J2000"``, frame, constant Transform) for each built-in inertial frame other than
    J2000 among the frame names ``frames`` (ECLIPJ2000, B1950, GALACTIC, ...): its rotation
    is ``pxform(frame, "J2000")``, the fixed matrix read_spk rotates such segments with."""
    out = []
    for name in dict.fromkeys(frames):
        fid = frame_id(name)
        rot = None if fid is None or fid == 1 else inertial_to_j2000(fid)
        if rot is not None:
            out.append(("J2000", name, Transform.from_components(
                [0.0, 0.0, 0.0], Rotation.from_matrix(rot))))
    return out


def add_inertial_edges(g: BasisGSV[Transform], frames: Any) -> None:
    """Add :func:`inertial_edges` of ``frames`` to ``g``, each unless ``g`` has it already (a
    graph read into twice)."""
    have = {(e.frm, e.to, e.name) for e in g.edges}
    for rel, frame, value in inertial_edges(frames):
        label = f"built-in {rel} -> {frame}"
        if (rel, frame, label) not in have:
            g.add_edge(rel, frame, value, name=label)


def fk_edges(kernel: TextKernel) -> list[tuple[str, str, Transform]]:
    """(relative, frame, constant Transform) for every TK frame of the kernel."""
    out = []
    for info in frame_table(kernel).values():
        if info.frame_class != 4:
            continue
        rel, rot = tk_rotation(kernel, info)
        out.append((rel, info.name,
                    Transform.from_components([0.0, 0.0, 0.0], Rotation.from_matrix(rot))))
    return out
