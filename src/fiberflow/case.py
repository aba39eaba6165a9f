"""The case: every parameter of a run, declared once with its default, unit, meaning and check.

A :class:`Case` is a frozen composition of :class:`Material`, :class:`Orientation`,
:class:`Geometry`, :class:`Boundaries`, :class:`Process`, :class:`Numerics`, :class:`Output` and
:class:`Analytic`, plus its ``kind``: ``"squeeze"`` (:func:`fiberflow.fem.squeeze.simulate`),
``"artifacts"`` (:func:`fiberflow.fem.artifacts.simulate_artifacts`), ``"disk"``
(:func:`fiberflow.fem.disk.simulate_disk`) or ``"analytic"`` (the closed-form squeeze flows of
:mod:`fiberflow.analytic`). Each field's declaration (:func:`param`) holds its default (with the
variants of the kinds and of case files, where they differ), unit, doc string, check, its key in
a case file (``section.key``) and its keyword in the solver functions; the TOML reader, the error
messages, the ``--help`` schema text, :meth:`Case.to_dict` (``case.json``), the keyword arguments
of the solvers (:meth:`Case.simulate_kwargs`, :meth:`Case.disk_kwargs`, ...) and
:meth:`Case.from_kwargs` are all generated from these declarations.

Case files (TOML) describe one run of ``fiberflow squeeze`` (finite elements), ``fiberflow
analytic`` (closed form, when the file has ``[analytic] study``) or ``fiberflow disk`` (the
center-gated disk: ``load_case(path, kind="disk")``). Every key is checked: an unknown key, a
value of the wrong type or outside its range stops with a :class:`CaseError` that names the key
(as ``section.key``) and says what is allowed. Units: lengths in mm, time in s, viscosity in
Pa s, as in the paper.

Example (the paper's lubricated IISO case)::

    title = "lubricated squeeze, IISO"
    [geometry]
    height = 6.0            # mm
    diameter = 60.0         # mm
    [material]
    model = "iiso"          # newtonian | tensorial | iiso
    eta = 1.0e5             # Pa s, or {law = "cross", eta0 = 1e3, lam = 0.1, n = 0.3}
    rs = 100.0              # or beta = 99.0 (not both)
    [orientation]
    principal = [0.81, 0.19, 0.0]
    angle = 45.0            # degrees about e3; or A = [[...], [...], [...]]
    model = "folgar_tucker"
    closure = "IBOF"
    xi = 1.0
    Ci = 0.01
    [process]
    bc = "slip"             # slip (lubricated) | noslip
    compression = 0.5       # fraction of the initial height
    speed = 1.0             # mm/s, top plate
    [mesh]
    maxh = 3.0              # mm; default 6 (slip) or 3 (no-slip)
    [solver]
    n_steps = 100
    [output]
    folder = "results/lubricated_iiso"

``fiberflow squeeze --help`` (:func:`schema_text`) lists every key; ``examples/*.toml`` has the
paper's cases, ``examples/disk_*.toml`` disk cases. This module does not import
:mod:`fiberflow.fem` (which builds on it).
"""

from __future__ import annotations

import dataclasses
import datetime
import inspect
import math
import tomllib
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any

import numpy as np

from fiberflow import viscosity as _viscosity
from fiberflow.closures import CLOSURES, SCHEMES
from fiberflow.orientation import MODELS

__all__ = [
    "CaseError",
    "Case",
    "Material",
    "Orientation",
    "Geometry",
    "Boundaries",
    "Process",
    "Numerics",
    "Output",
    "Analytic",
    "KINDS",
    "HOOKS",
    "api_signature",
    "param",
    "load_case",
    "parse_case",
    "file_schema",
    "SCHEMA",
    "SHEAR_THINNING_LAWS",
    "ANALYTIC_STUDIES",
    "build_eta",
    "initial_orientation",
    "simulate_kwargs",
    "analytic_kwargs",
    "split_hooks",
    "to_jsonable",
    "schema_text",
]


class CaseError(ValueError):
    """An invalid case; the message names the key and what is allowed."""


# ------------------------------------------------------------------------------ field checkers
Check = Callable[[str, Any], Any]


def _type_name(v: Any) -> str:
    return {
        bool: "boolean",
        int: "integer",
        float: "number",
        str: "string",
        list: "array",
        dict: "table",
    }.get(type(v), type(v).__name__)


def number(
    lo: float | None = None,
    hi: float | None = None,
    *,
    lo_open: bool = False,
    hi_open: bool = False,
) -> Check:
    """A finite number (TOML integer or float) in ``[lo, hi]`` (open ends if asked)."""

    def check(key: str, v: Any) -> float:
        if isinstance(v, bool) or not isinstance(v, int | float):
            raise CaseError(f"{key} must be a number, got {_type_name(v)} {v!r}")
        v = float(v)
        bad = not math.isfinite(v)
        bad |= lo is not None and (v < lo or (lo_open and v == lo))
        bad |= hi is not None and (v > hi or (hi_open and v == hi))
        if bad:
            raise CaseError(
                f"{key} = {v!r} is out of range; expected {_range_text(lo, hi, lo_open, hi_open)}"
            )
        return v

    check.__doc__ = _range_text(lo, hi, lo_open, hi_open)
    return check


def _range_text(lo: float | None, hi: float | None, lo_open: bool, hi_open: bool) -> str:
    if lo is None and hi is None:
        return "a finite number"
    if hi is None:
        return f"a number {'>' if lo_open else '>='} {lo:g}"
    if lo is None:
        return f"a number {'<' if hi_open else '<='} {hi:g}"
    return f"a number in {'(' if lo_open else '['}{lo:g}, {hi:g}{')' if hi_open else ']'}"


def integer(lo: int = 1, hi: int | None = None) -> Check:
    """An integer in ``[lo, hi]``."""

    def check(key: str, v: Any) -> int:
        if isinstance(v, bool) or not isinstance(v, int):
            raise CaseError(f"{key} must be an integer, got {_type_name(v)} {v!r}")
        if v < lo or (hi is not None and v > hi):
            allowed = f">= {lo}" if hi is None else f"in [{lo}, {hi}]"
            raise CaseError(f"{key} = {v!r} is out of range; expected an integer {allowed}")
        return v

    check.__doc__ = f"integer >= {lo}" if hi is None else f"integer in [{lo}, {hi}]"
    return check


def choice(*options: str, casefold: bool = True) -> Check:
    """One of ``options`` (case-insensitive by default); returns the canonical spelling."""

    def check(key: str, v: Any) -> str:
        if not isinstance(v, str):
            raise CaseError(
                f"{key} must be a string, one of {list(options)}; got {_type_name(v)} {v!r}"
            )
        for o in options:
            if (v.lower() == o.lower()) if casefold else v == o:
                return o
        raise CaseError(f"{key} = {v!r} is not allowed; expected one of {list(options)}")

    check.__doc__ = "one of " + ", ".join(repr(o) for o in options)
    return check


def string(key: str, v: Any) -> str:
    """a non-empty string"""
    if not isinstance(v, str) or not v.strip():
        raise CaseError(f"{key} must be a non-empty string, got {_type_name(v)} {v!r}")
    return v


def boolean(key: str, v: Any) -> bool:
    """true or false"""
    if not isinstance(v, bool):
        raise CaseError(f"{key} must be true or false, got {_type_name(v)} {v!r}")
    return v


def vector(n: int, each: Check | None = None) -> Check:
    """An array of ``n`` numbers."""
    each = each or number()

    def check(key: str, v: Any) -> list[float]:
        if not isinstance(v, list) or len(v) != n:
            raise CaseError(f"{key} must be an array of {n} numbers, got {v!r}")
        return [each(f"{key}[{i}]", x) for i, x in enumerate(v)]

    check.__doc__ = f"array of {n} numbers"
    return check


def number_list(each: Check) -> Check:
    """A non-empty array of numbers, each checked by ``each``."""

    def check(key: str, v: Any) -> list[float]:
        if not isinstance(v, list) or not v:
            raise CaseError(f"{key} must be a non-empty array of numbers, got {v!r}")
        return [each(f"{key}[{i}]", x) for i, x in enumerate(v)]

    check.__doc__ = f"array of numbers ({each.__doc__})"
    return check


def points2(key: str, v: Any) -> list[list[float]]:
    """an array of at least 3 [x, y] points"""
    if not isinstance(v, list) or len(v) < 3:
        raise CaseError(f"{key} must be an array of at least 3 [x, y] points, got {v!r}")
    return [vector(2)(f"{key}[{i}]", p) for i, p in enumerate(v)]


def _boundaries(key: str, v: Any) -> dict[str, str | list[str]]:
    """a table {top = "...", bottom = "...", free = "..."} (a name or an array of names each)"""
    if not isinstance(v, Mapping):
        raise CaseError(f"{key} must be a table {{top = ..., bottom = ..., free = ...}}, "
                        f"got {_type_name(v)} {v!r}")  # fmt: skip
    out: dict[str, str | list[str]] = {}
    for role, names in v.items():
        if role not in ("top", "bottom", "free"):
            raise _unknown(key, role, ["top", "bottom", "free"])
        if isinstance(names, list) and names:
            out[role] = [string(f"{key}.{role}[{i}]", n) for i, n in enumerate(names)]
        else:
            out[role] = string(f"{key}.{role}", names)
    return out


def matrix3(key: str, v: Any) -> list[list[float]]:
    """a 3 x 3 array of numbers"""
    if not isinstance(v, list) or len(v) != 3:
        raise CaseError(f"{key} must be a 3 x 3 array of numbers, got {v!r}")
    return [vector(3)(f"{key}[{i}]", row) for i, row in enumerate(v)]


# ---------------------------------------------------------------------------- generic tables
@dataclass(frozen=True)
class Field:
    """One key of a plain table (the shear-thinning law tables, :func:`check_table`): its
    checker, default (``None``: optional, no default) and meaning."""

    check: Check
    default: Any
    doc: str
    required: bool = False


def _unknown(key: str, name: str, allowed: list[str]) -> CaseError:
    where = f"{key}." if key else ""
    return CaseError(f"unknown key {where}{name!r}; allowed here: {', '.join(allowed)}")


def check_table(
    key: str,
    table: Mapping[str, Any],
    fields: Mapping[str, Field],
    extra_allowed: tuple[str, ...] = (),
) -> dict[str, Any]:
    """Check ``table`` against ``fields`` (named ``key.name`` in messages), filling defaults."""
    out: dict[str, Any] = {}
    for name, value in table.items():
        if name not in fields:
            raise _unknown(key, name, list(extra_allowed) + list(fields))
        out[name] = fields[name].check(f"{key}.{name}" if key else name, value)
    for name, f in fields.items():
        if name not in out:
            if f.required:
                raise CaseError(f"{key}.{name} is required ({f.doc})")
            out[name] = f.default
    return out


def validate_tables(
    raw: Mapping[str, Any],
    schema: Mapping[str, Mapping[str, Field]],
    top_level: Mapping[str, Field],
) -> dict[str, Any]:
    """Check every table of ``raw`` against ``schema`` (and loose keys against ``top_level``),
    filling defaults; unknown keys and bad values raise :class:`CaseError` naming them."""
    data: dict[str, Any] = {}
    for name, value in raw.items():
        if name in schema:
            if not isinstance(value, dict):
                raise CaseError(f"[{name}] must be a table, got {_type_name(value)} {value!r}")
            data[name] = check_table(name, value, schema[name])
        elif name in top_level:
            data[name] = top_level[name].check(name, value)
        else:
            raise _unknown("", name, list(top_level) + [f"[{s}]" for s in schema])
    for name, fields_ in schema.items():
        data.setdefault(name, check_table(name, {}, fields_))
    return data


# ------------------------------------------------------------------------------- value checks
SHEAR_THINNING_LAWS: dict[str, dict[str, Field]] = {
    "power_law": {
        "K": Field(number(0, lo_open=True), 1.0, "consistency, Pa s^n"),
        "n": Field(number(0, lo_open=True), 0.5, "power-law index"),
        "gdot_min": Field(number(0, lo_open=True), 1e-6, "rate below which eta is constant, 1/s"),
    },
    "cross": {
        "eta0": Field(number(0, lo_open=True), None, "zero-rate viscosity, Pa s", True),
        "lam": Field(number(0, lo_open=True), 1.0, "time constant, s"),
        "n": Field(number(0, 1, lo_open=True), 0.3, "power-law index in (0, 1]"),
    },
    "carreau_yasuda": {
        "eta0": Field(number(0, lo_open=True), None, "zero-rate viscosity, Pa s", True),
        "lam": Field(number(0, lo_open=True), 1.0, "time constant, s"),
        "n": Field(number(0, 1, lo_open=True), 0.3, "power-law index in (0, 1]"),
        "a": Field(number(0, lo_open=True), 2.0, "Yasuda exponent (2: Carreau)"),
        "eta_inf": Field(number(0), 0.0, "infinite-rate viscosity, Pa s, < eta0"),
    },
}

VISCOSITY_MODELS = _viscosity.MODEL_NAMES  # with the scalar surrogates, at their defaults
ORIENTATION_MODELS: tuple[str, ...] = tuple(MODELS)
CLOSURE_NAMES: tuple[str, ...] = tuple(CLOSURES)
ANALYTIC_STUDIES = ("lubricated", "noslip", "cgd", "appendix", "fig2", "surrogates")

_PLAIN = (str, int, float, bool, list, tuple, dict, datetime.date, datetime.time)


def _is_object(v: Any) -> bool:
    """A Python object given through the API (a TOML value is always one of the plain types)."""
    return not isinstance(v, _PLAIN)


def _viscosity_model(key: str, v: Any) -> Any:
    return v if _is_object(v) else choice(*VISCOSITY_MODELS)(key, v)


_viscosity_model.__doc__ = (f"one of {', '.join(repr(m) for m in VISCOSITY_MODELS)} (API: or a "
                            "model object)")


def _eta_check(key: str, v: Any) -> Any:
    if isinstance(v, dict):
        return _check_law(key, v)
    if _is_object(v):
        return v  # a fiberflow.viscosity shear-thinning law object (API)
    return number(0, lo_open=True)(key, v)


_eta_check.__doc__ = (
    "positive number (Pa s) or a table {law = power_law | cross | carreau_yasuda, ...}"
)


def _check_law(key: str, table: Mapping[str, Any]) -> dict[str, Any]:
    law = choice(*SHEAR_THINNING_LAWS)(f"{key}.law", table.get("law", None) or "")
    rest = {k: v for k, v in table.items() if k != "law"}
    out = {"law": law, **check_table(key, rest, SHEAR_THINNING_LAWS[law], ("law",))}
    if law == "carreau_yasuda" and out["eta_inf"] >= out["eta0"]:
        raise CaseError(
            f"{key}.eta_inf = {out['eta_inf']!r} must be smaller than {key}.eta0 = {out['eta0']!r}"
        )
    return out


def _params_table(key: str, v: Any) -> dict[str, float]:
    if not isinstance(v, dict):
        raise CaseError(f"{key} must be a table of numbers, got {_type_name(v)} {v!r}")
    return {k: number()(f"{key}.{k}", x) for k, x in v.items()}


_params_table.__doc__ = "table of further model parameters (numbers), checked against the model"


def _model_list(key: str, v: Any) -> list[str]:
    if not isinstance(v, list) or not v:
        raise CaseError(f"{key} must be a non-empty array, got {v!r}")
    return [choice(*VISCOSITY_MODELS)(f"{key}[{i}]", x) for i, x in enumerate(v)]


_model_list.__doc__ = "array of 'newtonian', 'tensorial', 'iiso'"


def _folder(key: str, v: Any) -> str:
    return string(key, str(v) if isinstance(v, Path) else v)


_folder.__doc__ = "a folder (string)"


def _matrix(v: Any) -> Any:
    """``A0`` given as an array (API) becomes nested lists for :func:`matrix3`."""
    return np.asarray(v, dtype=float).tolist() if isinstance(v, np.ndarray) else v


# ------------------------------------------------------------------------------ declarations
#: The kinds of run and the function each one's keyword arguments are for.
KINDS: dict[str, str] = {
    "squeeze": "fiberflow.fem.squeeze.simulate",
    "artifacts": "fiberflow.fem.artifacts.simulate_artifacts",
    "disk": "fiberflow.fem.disk.simulate_disk",
    "analytic": "fiberflow.analytic (lubricated.squeeze, ericsson.squeeze_noslip)",
}
#: Parameters of the solver functions that are Python hooks, not case data: passed beside the
#: case (:func:`split_hooks`).
HOOKS: dict[str, tuple[str, ...]] = {
    "squeeze": ("orientation_step", "mesh", "fe_factory", "D_init", "charge",
                "orientation_field", "mold"),
    "artifacts": ("options",),
    "disk": (),
    "analytic": (),
}
#: Case-file formats: ``case`` (``fiberflow squeeze`` / ``fiberflow analytic``) and ``disk``.
FILE_KINDS = {"case": ("squeeze", "analytic"), "disk": ("disk",)}
FILE_SECTIONS = ("geometry", "material", "orientation", "process", "mesh", "solver", "output",
                 "analytic", "mold")  # fmt: skip
TOP_LEVEL: dict[str, Field] = {
    "title": Field(string, None, "a one-line description"),
    "description": Field(string, None, "free text"),
}

ALL = ("squeeze", "artifacts", "disk", "analytic")
#: The largest length a case may give (mm): 10 m, beyond any press.
MAX_LENGTH = 1.0e4
FE = ("squeeze", "artifacts", "disk")
CYLINDER = ("squeeze", "artifacts")
CLOSED = ("squeeze", "artifacts", "analytic")


@dataclass(frozen=True)
class Param:
    """What a case field declares beside its default: see :func:`param`."""

    doc: str
    check: Check
    kinds: tuple[str, ...]
    toml: str | None = None
    kwarg: str | None = None
    unit: str = ""
    defaults: Mapping[str, Any] = dataclasses.field(default_factory=dict)
    checks: Mapping[str, Check] = dataclasses.field(default_factory=dict)
    files: tuple[str, ...] = ()
    auto: str = ""
    passed: bool = True
    to_kw: Callable[[Any, Case], Any] | None = None
    from_kw: Callable[[Any], Any] | None = None
    omit_none: bool = False

    def default_for(self, kind: str, origin: str, base: Any) -> Any:
        """The default for ``kind``; ``origin="file"`` looks first for a case-file variant."""
        keys = ([f"{kind} file"] if origin == "file" else []) + [kind]
        keys += ["file"] if origin == "file" else []
        return next((self.defaults[k] for k in keys if k in self.defaults), base)

    def check_for(self, kind: str) -> Check:
        """The check of this field for ``kind``."""
        return self.checks.get(kind, self.check)


def param(
    default: Any,
    doc: str,
    check: Check,
    kinds: tuple[str, ...],
    *,
    toml: str | None = None,
    kwarg: str | None = None,
    unit: str = "",
    defaults: Mapping[str, Any] | None = None,
    checks: Mapping[str, Check] | None = None,
    files: tuple[str, ...] | None = None,
    auto: str = "",
    passed: bool = True,
    to_kw: Callable[[Any, Case], Any] | None = None,
    from_kw: Callable[[Any], Any] | None = None,
    omit_none: bool = False,
) -> Any:
    """Declare a case field: ``default`` (for the kind ``squeeze`` through the API), ``doc``,
    ``check`` (a checker of :mod:`fiberflow.case`: ``check(key, value)`` returns the canonical
    value or raises :class:`CaseError`), the ``kinds`` whose solver takes it.

    toml: its ``section.key`` in case files (``None``: not in files); files: which file formats
        (``case``, ``disk``) have it, by default those of ``kinds``.
    kwarg: its keyword in the solver functions (default: the field name); passed: whether the
        solver takes it (``False``: case data only, e.g. ``[analytic] study``).
    defaults: variants of the default by ``kind``, ``"file"`` (in case files) or ``"<kind> file"``.
    checks: variants of the check by kind. auto: what ``None`` means, for the docs.
    to_kw / from_kw: conversions to the solver keyword (given the case) and from it.
    omit_none: leave the keyword out when the value is ``None``.
    """
    if files is None:
        files = tuple(f for f, ks in FILE_KINDS.items() if set(ks) & set(kinds)) if toml else ()
    p = Param(doc, check, kinds, toml, kwarg, unit, dict(defaults or {}), dict(checks or {}),
              files, auto, passed, to_kw, from_kw, omit_none)  # fmt: skip
    return field(default=default, metadata={"param": p})


def _A0(v: Any, case: Case) -> np.ndarray:
    return case.A0


def _beta(v: Any, case: Case) -> float:
    return case.beta


def _eta(v: Any, case: Case) -> Any:
    return build_eta(case)


def _radius(v: float, case: Case) -> float:
    return v / 2.0


def _symmetric(v: Any, case: Case) -> bool:
    return case.symmetric


def _gate_speed(v: Any, case: Case) -> float | None:
    if v is None and case.process.flow_rate is None:
        return GATE_SPEED
    return v


def _out(v: Any, case: Case) -> Path | None:
    return None if v is None else Path(v)


def _params_kw(v: Any, case: Case) -> Any:
    return v or None


def _layers(key: str, v: Any) -> list[dict[str, Any]]:
    """a non-empty array of layer tables {z = [z0, z1], principal = [...], angle = ...} or
    {z = [z0, z1], A = [[...], [...], [...]]} (z in mm from the bottom plate)"""
    if not isinstance(v, list) or not v:
        raise CaseError(f"{key} must be a non-empty array of layer tables, got {v!r}")
    out = []
    for i, layer in enumerate(v):
        k = f"{key}[{i}]"
        if not isinstance(layer, Mapping):
            raise CaseError(f"{k} must be a table {{z = [z0, z1], principal = [...], angle = ...}}"
                            f" or {{z = [z0, z1], A = ...}}, got {layer!r}")  # fmt: skip
        unknown = sorted(set(layer) - {"z", "principal", "angle", "A"})
        if unknown or "z" not in layer or ("A" in layer) == ("principal" in layer):
            raise CaseError(f"{k} needs z and either A or principal (with angle), got keys "
                            f"{sorted(layer)}")  # fmt: skip
        z = vector(2, number(0))(f"{k}.z", layer["z"])
        if not z[1] > z[0]:
            raise CaseError(f"{k}.z = {z} must be [z0, z1] with z1 > z0")
        entry: dict[str, Any] = {"z": z}
        if "A" in layer:
            entry["A"] = matrix3(f"{k}.A", layer["A"])
        else:
            entry["principal"] = vector(3, number(0, 1))(f"{k}.principal", layer["principal"])
            entry["angle"] = number(-360, 360)(f"{k}.angle", layer.get("angle", 0.0))
        out.append(entry)
    return out


def _layers_from_kw(v: Any) -> Any:
    """API layers ``(z0, z1, A)`` (``A`` an array) as the case file's tables."""
    if not isinstance(v, list | tuple):
        return v
    return [{"z": [layer[0], layer[1]], "A": np.asarray(layer[2], dtype=float).tolist()}
            if isinstance(layer, tuple | list) and len(layer) == 3 else layer
            for layer in v]  # fmt: skip


def _layers_kw(v: Any, case: Case) -> Any:
    """``[(z0, z1, A)]`` with each ``A`` in global axes, checked as ``orientation.A``."""
    if v is None:
        return None
    from fiberflow.tensors import check_orientation, rotate2, rotation_matrix

    out = []
    for i, layer in enumerate(v):
        if "A" in layer:
            A = np.array(layer["A"], dtype=float)
        else:
            A = rotate2(np.diag(layer["principal"]),
                        rotation_matrix(np.deg2rad(layer["angle"])))  # fmt: skip
        A = check_orientation(A, name=f"orientation.layers[{i}]")
        out.append((layer["z"][0], layer["z"][1], A))
    return out


def _file_kw(v: Any, case: Case) -> Any:
    """The path, relative to the case file's folder when the case came from a file."""
    if v is None or case.source is None or Path(v).is_absolute():
        return v
    return str(Path(case.source).parent / v)


def _none_is_frozen(v: Any) -> Any:
    return "none" if v is None else v


PRINCIPAL = {"*": (0.81, 0.19, 0.0), "disk": (1.0, 0.0, 0.0)}  # paper Sec. 4.2 / Fig. 7
ANGLE = {"*": 45.0, "disk": 0.0}  # degrees
RS = 100.0  # R_s = 1 + beta, the paper's value
GATE_SPEED = 1.0  # mm/s


@dataclass(frozen=True)
class Material:
    """The suspension: viscosity model, matrix viscosity and fiber anisotropy."""

    model: Any = param(
        "tensorial", "viscosity model", _viscosity_model, FE, toml="material.model",
        defaults={"artifacts": "iiso", "file": "iiso", "disk": "tensorial"},
        files=("case", "disk"))  # fmt: skip
    eta: Any = param(
        _viscosity.DEFAULT_ETA, "matrix viscosity, or a shear-thinning law table", _eta_check, ALL,
        toml="material.eta", unit="Pa s", to_kw=_eta)  # fmt: skip
    rs: float | None = param(
        None, "anisotropy ratio R_s = 1 + beta", number(0, lo_open=True), (),
        toml="material.rs", files=("case", "disk"),
        auto=f"{RS:g} unless beta is given")  # fmt: skip
    beta: float | None = param(
        None, "anisotropy parameter beta = R_s - 1", number(-1, lo_open=True), ALL,
        toml="material.beta", auto=f"rs - 1; {RS - 1:g} when neither is given",
        to_kw=_beta)  # fmt: skip
    iiso_length: float | None = param(
        None, "regularization length: the viscosity is evaluated from the element rates averaged "
        "over this length (fiberflow.fem.smoothing; Picard/Anderson only)",
        number(0, MAX_LENGTH, lo_open=True), ("squeeze",), toml="material.iiso_length",
        unit="mm", auto="off (the local law)")  # fmt: skip


@dataclass(frozen=True)
class Orientation:
    """The fibers: initial orientation ``A0`` and its evolution model."""

    A: Any = param(
        None, "initial orientation tensor in global axes (3 x 3)", matrix3, FE,
        toml="orientation.A", kwarg="A0", files=("case", "disk"), to_kw=_A0, from_kw=_matrix,
        auto="from principal and angle")  # fmt: skip
    principal: Any = param(
        None, "principal values in material axes (sum 1)", vector(3, number(0, 1)), (),
        toml="orientation.principal", files=("case", "disk"),
        auto=f"{list(PRINCIPAL['*'])} (disk: {list(PRINCIPAL['disk'])})")  # fmt: skip
    angle: float | None = param(
        None, "rotation of the material axes about e3", number(-360, 360), (),
        toml="orientation.angle", unit="degrees", files=("case", "disk"),
        auto=f"{ANGLE['*']:g} (disk: {ANGLE['disk']:g})")  # fmt: skip
    orientation_model: str = param(
        "folgar_tucker", "orientation evolution model ('none': frozen)",
        choice("none", *ORIENTATION_MODELS), ALL, toml="orientation.model",
        defaults={"disk file": "none"}, checks={"analytic": choice(*ORIENTATION_MODELS)},
        from_kw=_none_is_frozen)  # fmt: skip
    closure: str = param("IBOF", "closure approximation (FE also 'FEC', 'ODF': orientation "
                         "schemes)", choice(*CLOSURE_NAMES, *SCHEMES), ALL,
                         toml="orientation.closure",
                         checks=dict.fromkeys(("analytic", "artifacts"),
                                              choice(*CLOSURE_NAMES)))  # fmt: skip
    xi: float = param(1.0, "fiber shape factor", number(-1, 1), ALL, toml="orientation.xi")
    Ci: float = param(0.01, "fiber interaction coefficient", number(0), ALL,
                      toml="orientation.Ci")  # fmt: skip
    orientation_layers: Any = param(
        None, "layered initial orientation through the thickness (tiling [0, height])", _layers,
        CYLINDER, toml="orientation.layers", to_kw=_layers_kw, from_kw=_layers_from_kw,
        unit="mm")  # fmt: skip
    orientation_file: str | None = param(
        None, "initial orientation per point: CSV (x, y, z, A11, A22, A33, A23, A13, A12) or "
        "NPZ (points, A) or VTU (cell data), interpolated to the elements", string, CYLINDER,
        toml="orientation.file", to_kw=_file_kw)  # fmt: skip
    orientation_field_name: str = param(
        "A", "the cell (or point) data array of a VTU orientation file (9 or 6 components)",
        string, CYLINDER, toml="orientation.field")  # fmt: skip
    params: Any = param(
        None, "further parameters of the orientation model (analytic studies only)",
        _params_table, ("analytic",), toml="orientation.params", kwarg="orientation_params",
        files=("case",), to_kw=_params_kw)  # fmt: skip


@dataclass(frozen=True)
class Geometry:
    """The charge (cylinder) or the disk cavity."""

    height: float = param(6.0, "initial sample height", number(0, MAX_LENGTH, lo_open=True), CLOSED,
                          toml="geometry.height", kwarg="h0", unit="mm")  # fmt: skip
    diameter: float = param(
        60.0, "initial sample diameter", number(0, MAX_LENGTH, lo_open=True), CLOSED,
        toml="geometry.diameter", kwarg="r0", unit="mm", to_kw=_radius,
        from_kw=lambda r: 2.0 * r if isinstance(r, int | float) else r)  # fmt: skip
    shape: str = param("cylinder", "plan-view shape of the charge",
                       choice("cylinder", "ellipse", "rectangle", "polygon", "step", "mesh"),
                       ("squeeze",), toml="geometry.shape")  # fmt: skip
    diameters: Any = param(None, "ellipse diameters [major (along x), minor]",
                           vector(2, number(0, lo_open=True)), ("squeeze",),
                           toml="geometry.diameters", unit="mm")  # fmt: skip
    length: float | None = param(None, "rectangle length along x", number(0, lo_open=True),
                                 ("squeeze",), toml="geometry.length", unit="mm")  # fmt: skip
    width: float | None = param(None, "rectangle width along y", number(0, lo_open=True),
                                ("squeeze",), toml="geometry.width", unit="mm")  # fmt: skip
    points: Any = param(None, "polygon vertices [[x, y], ...]", points2, ("squeeze",),
                        toml="geometry.points", unit="mm")  # fmt: skip
    file: str | None = param(None, "the charge's STEP file (shape = 'step') or tetrahedral mesh "
                             "(shape = 'mesh': gmsh .msh, netgen .vol)", string, ("squeeze",),
                             toml="geometry.file", kwarg="charge_file", to_kw=_file_kw)  # fmt: skip
    boundaries: Any = param(None, "the file's region names of the top plate, the bottom plate "
                            "and the free surface", _boundaries, ("squeeze",),
                            toml="geometry.boundaries", kwarg="charge_boundaries")  # fmt: skip
    mold_shape: str | None = param(None, "plan-view shape of the mold cavity (side walls)",
                                   choice("rectangle", "circle", "polygon"), ("squeeze",),
                                   toml="mold.shape", auto="no mold")  # fmt: skip
    mold_length: float | None = param(None, "cavity length along x (rectangle)",
                                      number(0, MAX_LENGTH, lo_open=True), ("squeeze",),
                                      toml="mold.length", unit="mm")  # fmt: skip
    mold_width: float | None = param(None, "cavity width along y (rectangle)",
                                     number(0, MAX_LENGTH, lo_open=True), ("squeeze",),
                                     toml="mold.width", unit="mm")  # fmt: skip
    mold_diameter: float | None = param(None, "cavity diameter (circle)",
                                        number(0, MAX_LENGTH, lo_open=True), ("squeeze",),
                                        toml="mold.diameter", unit="mm")  # fmt: skip
    mold_points: Any = param(None, "convex cavity outline [[x, y], ...] (polygon)", points2,
                             ("squeeze",), toml="mold.points", unit="mm")  # fmt: skip
    mold_fill_tol: float = param(1e-3, "the run stops when the filled fraction of the cavity "
                                 "reaches 1 - fill_tol",
                                 number(0, 1, lo_open=True, hi_open=True), ("squeeze",),
                                 toml="mold.fill_tol")  # fmt: skip
    r_gate: float = param(4.0, "initial gate radius", number(0, lo_open=True), ("disk",),
                          toml="geometry.gate_radius", unit="mm")  # fmt: skip
    r_front: float = param(12.0, "initial flow-front radius", number(0, lo_open=True),
                           ("disk",), toml="geometry.front_radius", unit="mm")  # fmt: skip
    gap: float = param(2.0, "gap height between the plates", number(0, lo_open=True),
                       ("disk",), toml="geometry.gap", unit="mm")  # fmt: skip
    dim: int | None = param(
        None, "2 (plane strain, slip walls only) or 3", integer(2, 3), ("disk",),
        toml="mesh.dim", auto="2 for slip, 3 for no-slip walls")  # fmt: skip


@dataclass(frozen=True)
class Boundaries:
    """The plates (walls) and their friction."""

    bc: str = param("slip", "plate boundary condition (slip: lubricated; friction: Navier)",
                    choice("slip", "noslip", "friction"), CYLINDER,
                    toml="process.bc")  # fmt: skip
    walls: str = param("slip", "wall boundary condition (slip: plane strain)",
                       choice("slip", "noslip"), ("disk",), toml="process.walls")  # fmt: skip
    plate_friction: float = param(
        0.0, "Navier friction coefficient k of the plates (bc = friction): traction -k u_t",
        number(0), CYLINDER, toml="process.friction", unit="Pa s/mm")  # fmt: skip
    plate_friction_bottom: float | None = param(
        None, "Navier friction coefficient of the bottom plate, if it differs", number(0),
        CYLINDER, toml="process.friction_bottom", unit="Pa s/mm",
        auto="the top plate's")  # fmt: skip
    plate_contact: bool = param(
        False, "free-surface vertices that reach a no-slip plate stick to it (bc = noslip; "
        "without it the free surface rolling over next to the rim passes through the plate)",
        boolean, ("squeeze",), toml="process.plate_contact")  # fmt: skip
    friction: float = param(1e-6, "tangential penalty of the slip plates that removes their "
                            "rigid in-plane modes, in units of eta / height", number(0),
                            CYLINDER, toml="solver.slip_regularization")  # fmt: skip


@dataclass(frozen=True)
class Process:
    """The motion: plate compression or disk injection."""

    compression: float = param(
        0.5, "final compression, fraction of h0", number(0, 0.95, lo_open=True), CLOSED,
        toml="process.compression", defaults={"artifacts": 0.1})  # fmt: skip
    plate_speed: float = param(1.0, "top plate speed", number(0, lo_open=True), CLOSED,
                               toml="process.speed", unit="mm/s")  # fmt: skip
    ramp: float = param(
        0.1, "smooth-step start of the plate, fraction of the run", number(0, 1, hi_open=True),
        CYLINDER, toml="solver.ramp", defaults={"artifacts": 0.0})  # fmt: skip
    gate_speed: float | None = param(
        None, "radial gate speed (mean over the gap)", number(0, lo_open=True), ("disk",),
        toml="process.gate_speed", unit="mm/s", to_kw=_gate_speed,
        auto=f"{GATE_SPEED:g} unless flow_rate is given")  # fmt: skip
    flow_rate: float | None = param(None, "inflow rate (instead of gate_speed)",
                                    number(0, lo_open=True), ("disk",),
                                    toml="process.flow_rate", unit="mm^3/s")  # fmt: skip
    gate_travel: float = param(3.0, "total radial gate travel", number(0, lo_open=True),
                               ("disk",), toml="process.gate_travel", unit="mm")  # fmt: skip


@dataclass(frozen=True)
class Numerics:
    """Mesh, time steps, linear and nonlinear solver, distortion limits."""

    maxh: float | None = param(
        None, "in-plane element size", number(0, lo_open=True), FE, toml="mesh.maxh", unit="mm",
        auto="squeeze 6 (slip) or 3 (no-slip); artifacts 10 or 6; disk: netgen's choice",
    )  # fmt: skip
    rim_maxh: float | None = param(
        None, "element size on the cylinder's rim, graded to maxh inside (the no-slip plate-edge "
        "corner is singular)", number(0, lo_open=True), ("squeeze",), toml="mesh.rim_maxh",
        unit="mm", auto="maxh (no grading)")  # fmt: skip
    layers: int | None = param(
        None, "element layers through the (half) thickness (disk: prism layers, even; occ: "
        "tetrahedra that thick, without: isotropic)",
        integer(1, 200), FE, toml="mesh.layers", defaults={"disk": 4},
        auto="4 through the full thickness")  # fmt: skip
    mesh_kind: str = param(
        "layered", "mesh kind", choice("layered", "occ"), FE, toml="mesh.kind",
        defaults={"disk": "polar"}, checks={"disk": choice("polar", "netgen")})  # fmt: skip
    symmetric: bool | None = param(
        True, "mesh the upper half only", boolean, CYLINDER, toml="mesh.symmetric",
        defaults={"file": None}, to_kw=_symmetric,
        auto="yes when e3 is principal in A0")  # fmt: skip
    n_phi: int = param(32, "sectors of the polar mesh (multiple of 8)", integer(8), ("disk",),
                       toml="mesh.n_phi")  # fmt: skip
    n_r: int | None = param(None, "rings of the polar mesh", integer(1), ("disk",),
                            toml="mesh.n_r", auto="square cells")  # fmt: skip
    volume_tol: float = param(
        1e-2, "largest relative volume drift before the run stops as inaccurate (exit 4)",
        number(0, 1, lo_open=True), FE, toml="solver.volume_tol",
        auto="quick paper runs drift 1e-6 (no-slip) to 1e-3 (slip, 2 % per step)")  # fmt: skip
    step_tol: float = param(
        0.02, "largest local error of a time step in the node positions, relative to the charge "
        "height (disk: the initial front radius); a step above it is rejected and at least "
        "halved, down to the output interval / 2^16 (then exit 4)", number(0, 1, lo_open=True),
        FE, toml="solver.step_tol")  # fmt: skip
    n_steps: int | None = param(
        None, "time steps", integer(1, 100_000), FE, toml="solver.n_steps", defaults={"disk": 12},
        auto="squeeze 0.5 % (slip) or 1 % (no-slip) compression per step; artifacts 1 %",
    )  # fmt: skip
    integrator: str = param("ab2", "time stepper (ab2: second order; euler: forward Euler)",
                            choice("ab2", "euler"), ("squeeze",),
                            toml="solver.integrator")  # fmt: skip
    solver: str = param("auto", "linear solver", choice("auto", "direct", "iterative"),
                        CYLINDER, toml="solver.linear",
                        defaults={"artifacts": "direct"})  # fmt: skip
    factor: str = param(
        "auto", "velocity factorization of the iterative solver (auto: PARDISO with mkl)",
        choice("auto", "pardiso", "sparsecholesky"), ("squeeze",),
        toml="solver.factor")  # fmt: skip
    direct: str = param(
        "auto", "factorization of the direct solver (auto: PARDISO with mkl, else UMFPACK)",
        choice("auto", "pardiso", "umfpack"), ("squeeze",), toml="solver.direct")  # fmt: skip
    preconditioner: str = param(
        "factor", "velocity preconditioner of the iterative solver (factor: the block factored "
        "whole, on rank 0 under MPI; schwarz: MPI, two-level additive Schwarz, no gather; "
        "twolevel: serial, only the P1 part factored, for meshes whose factor does not fit)",
        choice("factor", "schwarz", "twolevel"), ("squeeze",),
        toml="solver.preconditioner")  # fmt: skip
    linear_tol: float = param(1e-10, "relative tolerance of the iterative linear solver",
                              number(0, lo_open=True), CYLINDER,
                              toml="solver.linear_tol")  # fmt: skip
    graddiv: float = param(100.0, "grad-div weight, in units of eta", number(0), FE,
                           toml="solver.graddiv")  # fmt: skip
    nonlinear: str = param("auto", "nonlinear iteration",
                           choice("auto", "newton", "anderson", "picard", "lagged"), ("squeeze",),
                           toml="solver.nonlinear")  # fmt: skip
    nonlinear_method: str = param("anderson", "consistent iteration of the artifact runs",
                                  choice("anderson", "picard-newton"), ("artifacts",))  # fmt: skip
    nl_tol: float | None = param(
        None, "nonlinear tolerance, relative change of D", number(0, lo_open=True), FE,
        toml="solver.nl_tol", defaults={"artifacts": 1e-7, "disk": 1e-7},
        auto="1e-6 (slip) or 1e-4 (no-slip)")  # fmt: skip
    max_nonlinear: int = param(30, "nonlinear solves per step", integer(1), FE,
                               toml="solver.max_nonlinear", defaults={"artifacts": 40})  # fmt: skip
    picard_steps: int = param(2, "Picard solves before Newton", integer(0), FE,
                              toml="solver.picard_steps")  # fmt: skip
    coupling: str = param(
        "implicit", "IISO viscosity: iterated (implicit) or lagged one step (explicit)",
        choice("implicit", "explicit"), ("disk",), toml="process.coupling")  # fmt: skip
    min_jacobian: float = param(0.05, "smallest admissible det(dx/dX)", number(0, lo_open=True),
                                FE, toml="solver.min_jacobian")  # fmt: skip
    max_stretch: float = param(12.0, "largest admissible cell stretch",
                               number(1, lo_open=True), ("disk",),
                               toml="solver.max_stretch")  # fmt: skip


@dataclass(frozen=True)
class Output:
    """Where and what a run writes."""

    folder: str | None = param(
        None, "output folder", _folder, FE, toml="output.folder", kwarg="out", to_kw=_out,
        files=("case", "disk"), auto="results/<case file stem>")  # fmt: skip
    vtk: bool = param(True, "write the ParaView (.pvd/.vtu) series", boolean, ("disk",),
                      toml="output.vtk")  # fmt: skip
    vtk_every: int | None = param(None, "steps between ParaView outputs", integer(1),
                                  ("squeeze", "disk"), toml="output.vtk_every",
                                  auto="20 outputs in all (disk: n_steps // 12)")  # fmt: skip
    progress: bool = param(True, "show a progress bar", boolean, FE,
                           defaults={"artifacts": False, "disk": False})  # fmt: skip
    resume: bool = param(False, "continue from the output folder's checkpoint", boolean,
                         ("squeeze",))  # fmt: skip
    overwrite: bool = param(False, "replace an earlier run with other parameters in the output "
                            "folder", boolean, FE)  # fmt: skip
    force: bool = param(False, "run even when the mesh's estimated memory exceeds what the "
                        "machine has", boolean, CYLINDER)  # fmt: skip


@dataclass(frozen=True)
class Analytic:
    """The closed-form study of an ``[analytic]`` case file."""

    study: str | None = param(None, "which closed-form study (required)",
                              choice(*ANALYTIC_STUDIES), ("analytic",), toml="analytic.study",
                              passed=False)  # fmt: skip
    models: Any = param(("tensorial", "iiso"), "viscosity models to compare", _model_list,
                        ("analytic",), toml="analytic.models", passed=False)  # fmt: skip
    chi: Any = param((3.0,), "Ericsson profile exponents chi >= 3 (study noslip)",
                     number_list(number(3)), ("analytic",), toml="analytic.chi",
                     passed=False)  # fmt: skip
    perturbation: Any = param((0.0, 0.3, 2.0, 3.0), "CGD perturbations xi >= 0 (study cgd)",
                              number_list(number(0)), ("analytic",),
                              toml="analytic.perturbation", passed=False)  # fmt: skip
    n_points: int | None = param(None, "output points along the compression",
                                 integer(2, 100000), ("analytic",), toml="analytic.n_points",
                                 kwarg="n", omit_none=True)  # fmt: skip


SECTIONS: tuple[tuple[str, type], ...] = (
    ("material", Material), ("orientation", Orientation), ("geometry", Geometry),
    ("boundaries", Boundaries), ("process", Process), ("numerics", Numerics),
    ("output", Output), ("analytic", Analytic),
)  # fmt: skip


def _declared() -> dict[str, tuple[str, dataclasses.Field, Param]]:
    """Every case field: name -> (section attribute, dataclass field, declaration)."""
    return {f.name: (sec, f, f.metadata["param"]) for sec, cls in SECTIONS for f in fields(cls)}


PARAMS = _declared()


# ----------------------------------------------------------------------------------- the case
@dataclass(frozen=True)
class Case:
    """A validated run: ``kind`` (see :data:`KINDS`), title and the sections; build it with
    :meth:`from_kwargs`, :func:`parse_case` / :func:`load_case` or :meth:`replace` (they fill the
    defaults of the kind and check every value); ``case[section]`` is the case-file view."""

    kind: str = "squeeze"
    title: str | None = None
    description: str | None = None
    material: Material = field(default_factory=Material)
    orientation: Orientation = field(default_factory=Orientation)
    geometry: Geometry = field(default_factory=Geometry)
    boundaries: Boundaries = field(default_factory=Boundaries)
    process: Process = field(default_factory=Process)
    numerics: Numerics = field(default_factory=Numerics)
    output: Output = field(default_factory=Output)
    analytic: Analytic = field(default_factory=Analytic)
    source: Path | None = field(default=None, compare=False)
    origin: str = field(default="api", compare=False)
    """``"file"`` or ``"api"``: whether messages name case-file keys or keyword arguments."""

    # -------------------------------------------------------------------- construction
    @classmethod
    def from_kwargs(cls, kind: str, **kwargs: Any) -> Case:
        """The case of a call ``simulate(**kwargs)`` (``kind="squeeze"``), ``simulate_artifacts``
        (``"artifacts"``), ``simulate_disk`` (``"disk"``) or an analytic run (``"analytic"``,
        keywords of :meth:`analytic_kwargs` plus ``study``, ``models``, ``chi``,
        ``perturbation``). Omitted or ``None`` keywords take the kind's default.

        Raises ``TypeError`` for a keyword the function does not take (or a hook, see
        :data:`HOOKS`) and :class:`CaseError` for a bad value.
        """
        return _build(_check_kind(kind), _from_keywords(kind, kwargs), "api")

    @classmethod
    def default(cls, kind: str = "squeeze") -> Case:
        """The case of ``kind`` with every default."""
        return cls.from_kwargs(kind)

    def replace(self, **changes: Any) -> Case:
        """A validated copy with ``changes`` (keyword names of :meth:`from_kwargs`)."""
        values = {name: _thaw(getattr(getattr(self, sec), name)) for name, (sec, _, _) in
                  PARAMS.items()}  # fmt: skip
        values.update(_from_keywords(self.kind, changes))
        return _build(self.kind, values, self.origin, self.title, self.description, self.source)

    # ---------------------------------------------------------------------- resolved values
    @property
    def A0(self) -> np.ndarray:
        """The initial orientation tensor (3, 3) in global axes."""
        from fiberflow.tensors import check_orientation, rotate2, rotation_matrix

        o = self.orientation
        if o.A is not None:
            return check_orientation(np.array(o.A, dtype=float), tol=1e-8, name=self._loc("A"))
        principal = o.principal if o.principal is not None else _by_kind(PRINCIPAL, self.kind)
        angle = o.angle if o.angle is not None else _by_kind(ANGLE, self.kind)
        A = rotate2(np.diag(principal), rotation_matrix(np.deg2rad(angle)))
        return check_orientation(A, tol=1e-8, name=self._loc("principal"))

    @property
    def beta(self) -> float:
        """``beta``, from ``material.beta`` or ``material.rs`` (default ``R_s = 100``)."""
        m = self.material
        if m.beta is not None:
            return float(m.beta)
        return float(m.rs if m.rs is not None else RS) - 1.0

    @property
    def symmetric(self) -> bool:
        """Whether the squeeze meshes the upper half (``numerics.symmetric``, or its auto)."""
        s = self.numerics.symmetric
        if s is None and self.kind in CYLINDER and (
                self.geometry.shape in ("step", "mesh")
                or self.orientation.orientation_layers is not None
                or self.orientation.orientation_file is not None):
            return False  # a field through the thickness: the full height is meshed
        return _e3_principal(self.A0) if s is None else bool(s)

    @property
    def is_analytic(self) -> bool:
        """Whether this is a closed-form case (a case file with ``[analytic] study``)."""
        return self.kind == "analytic"

    @property
    def name(self) -> str:
        """The case file's stem (``case`` if not read from a file)."""
        return self.source.stem if self.source else "case"

    def output_folder(self, override: str | Path | None = None) -> Path:
        """``--out`` if given, else ``output.folder``, else ``results/<name>`` (relative to cwd)."""
        if override is not None:
            return Path(override)
        folder = self.output.folder
        return Path(folder) if folder else Path("results") / self.name

    # ---------------------------------------------------------------------- keyword arguments
    def kwargs(self, target: str | None = None) -> dict[str, Any]:
        """The keyword arguments of ``target``'s function (default: this case's kind)."""
        target = _check_kind(target or self.kind)
        out: dict[str, Any] = {}
        for name, (sec, _, p) in PARAMS.items():
            if target not in p.kinds or not p.passed:
                continue
            v = getattr(getattr(self, sec), name)
            v = p.to_kw(v, self) if p.to_kw else _thaw(v)
            if not (v is None and p.omit_none):
                out[p.kwarg or name] = v
        return out

    def simulate_kwargs(self) -> dict[str, Any]:
        """Keyword arguments of :func:`fiberflow.fem.squeeze.simulate` (``A0``, ``model`` too).

        Raises :class:`CaseError` for ``orientation.params`` (the FE takes only xi and Ci)."""
        self._no_params("FE squeeze")
        return self.kwargs("squeeze")

    def artifacts_kwargs(self) -> dict[str, Any]:
        """Keyword arguments of :func:`fiberflow.fem.artifacts.simulate_artifacts`."""
        self._no_params("FE squeeze")
        return self.kwargs("artifacts")

    def disk_kwargs(self) -> dict[str, Any]:
        """Keyword arguments of :func:`fiberflow.fem.disk.simulate_disk`."""
        return self.kwargs("disk")

    def analytic_kwargs(self) -> dict[str, Any]:
        """Keyword arguments shared by the closed-form squeeze solvers (without ``model``,
        ``A0``): :func:`fiberflow.analytic.lubricated.squeeze`,
        :func:`fiberflow.analytic.ericsson.squeeze_noslip`."""
        return self.kwargs("analytic")

    def _no_params(self, what: str) -> None:
        if self.orientation.params:
            raise CaseError(
                f"{self._loc('params')} = {self.orientation.params!r}: the {what} takes only xi "
                f"and Ci; remove {self._loc('params')} (the analytic studies accept it)"
            )

    # --------------------------------------------------------------------------- views
    def __getitem__(self, section: str) -> dict[str, Any]:
        """The case-file view of one section: ``{key: value}`` (e.g. ``case["process"]``)."""
        layout = file_layout(self.file_format)
        if section not in layout:
            raise KeyError(f"no section {section!r} in a {self.file_format} case file; "
                           f"sections: {', '.join(layout)}")  # fmt: skip
        return {key: self._value(name) for key, name in layout[section].items()}

    @property
    def file_format(self) -> str:
        """``"disk"`` for disk cases, else ``"case"``: the case-file format of this kind."""
        return "disk" if self.kind == "disk" else "case"

    @property
    def data(self) -> dict[str, Any]:
        """The case-file view: ``{section: {key: value}}`` plus ``title``, ``description``."""
        out: dict[str, Any] = {"title": self.title, "description": self.description}
        out.update({s: self[s] for s in file_layout(self.file_format)})
        return out

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready metadata (``case.json``): kind, title, every field of the kind by section,
        and the resolved ``A0`` and ``beta``."""
        out: dict[str, Any] = {"kind": self.kind, "title": self.title,
                               "description": self.description}  # fmt: skip
        for sec, cls in SECTIONS:
            part = {f.name: _jsonable(getattr(getattr(self, sec), f.name)) for f in fields(cls)
                    if self._has(f.metadata["param"])}  # fmt: skip
            if part:
                out[sec] = part
        out["resolved"] = {"A0": self.A0.tolist(), "beta": self.beta}
        return out

    def _has(self, p: Param) -> bool:
        return self.kind in p.kinds or self.file_format in p.files

    def _value(self, name: str) -> Any:
        return getattr(getattr(self, PARAMS[name][0]), name)

    def _loc(self, name: str) -> str:
        """How messages name field ``name``: its case-file key or its keyword."""
        return _loc(name, self.origin)


# ------------------------------------------------------------------------------- building
def _check_kind(kind: str) -> str:
    if kind not in KINDS:
        raise ValueError(f"kind = {kind!r} is not allowed; expected one of {list(KINDS)}")
    return kind


def _by_kind(table: Mapping[str, Any], kind: str) -> Any:
    return table.get(kind, table["*"])


def _loc(name: str, origin: str) -> str:
    p = PARAMS[name][2]
    if origin == "file" and p.toml:
        return p.toml
    return p.kwarg or name


def _keywords(kind: str) -> dict[str, str]:
    """keyword -> field name, for the fields ``kind``'s function takes."""
    return {(p.kwarg or n) if p.passed else n: n for n, (_, _, p) in PARAMS.items()
            if kind in p.kinds}  # fmt: skip


def _from_keywords(kind: str, kwargs: Mapping[str, Any]) -> dict[str, Any]:
    names = _keywords(kind)
    values: dict[str, Any] = {}
    for key, v in kwargs.items():
        if key in HOOKS[kind]:
            raise TypeError(f"{key!r} is a hook of {KINDS[kind]}, not case data: pass it to the "
                            "function beside the case (fiberflow.case.split_hooks)")  # fmt: skip
        if key not in names:
            raise TypeError(f"{KINDS[kind]}() got an unexpected keyword argument {key!r}")
        p = PARAMS[names[key]][2]
        values[names[key]] = p.from_kw(v) if p.from_kw else v
    return values


def _build(kind: str, values: Mapping[str, Any], origin: str, title: str | None = None,
           description: str | None = None, source: Path | None = None) -> Case:  # fmt: skip
    """Check ``values`` (field name -> raw value; ``None``: the default) into a :class:`Case`."""
    sections = {}
    for sec, cls in SECTIONS:
        kw = {}
        for f in fields(cls):
            p, v = f.metadata["param"], values.get(f.name)
            if v is None:
                kw[f.name] = p.default_for(kind, origin, f.default)
            else:
                kw[f.name] = _freeze(p.check_for(kind)(_loc(f.name, origin), v))
        sections[sec] = cls(**kw)
    case = Case(kind, title, description, **sections, source=source, origin=origin)
    _cross_checks(case)
    return case


def _freeze(v: Any) -> Any:
    return tuple(_freeze(x) for x in v) if isinstance(v, list) else v


def _thaw(v: Any) -> Any:
    return [_thaw(x) for x in v] if isinstance(v, tuple) else v


def _jsonable(v: Any) -> Any:
    v = _thaw(v)
    if v is None or isinstance(v, str | int | float | bool | list | dict):
        return v
    return repr(v)


def _e3_principal(A0: np.ndarray) -> bool:
    return bool(abs(A0[0, 2]) <= 1e-12 and abs(A0[1, 2]) <= 1e-12)


def _cross_checks(case: Case) -> None:
    """The checks that involve several fields."""
    n, m, o = case._loc, case.material, case.orientation
    if m.rs is not None and m.beta is not None:
        raise CaseError(f"{n('rs')} and {n('beta')} are both given; give one (beta = rs - 1)")
    if o.A is not None and (o.principal is not None or o.angle is not None):
        raise CaseError(
            f"{n('A')} excludes {n('principal')} and {n('angle')}; "
            "give either the matrix or principal values and an angle"
        )
    if o.principal is not None and abs(sum(o.principal) - 1.0) > 1e-6:
        raise CaseError(f"{n('principal')} = {list(o.principal)!r} must sum to 1, "
                        f"sums to {sum(o.principal):.6g}")  # fmt: skip
    try:
        A0 = case.A0
    except ValueError as exc:
        raise CaseError(f"{n('A')} is not an orientation tensor: {exc}") from None
    if o.params:
        _check_model_params(o.orientation_model, o.params)
    if case.kind in CYLINDER and case.numerics.symmetric and not _e3_principal(A0):
        raise CaseError(
            f"{n('symmetric')} = true needs e3 principal in the orientation "
            f"(A13 = A23 = 0), got A13 = {A0[0, 2]:.3g}, A23 = {A0[1, 2]:.3g}"
        )
    if case.kind == "disk":
        _disk_checks(case, n)
    if case.kind == "analytic" and case.analytic.study is None:
        raise CaseError(f"{n('study')} is required (which closed-form study)")


def _disk_checks(case: Case, n: Callable[[str], str]) -> None:
    g, p, nu = case.geometry, case.process, case.numerics
    if g.r_front <= g.r_gate:
        raise CaseError(f"{n('r_front')} = {g.r_front!r} must exceed "
                        f"{n('r_gate')} = {g.r_gate!r}")  # fmt: skip
    if case.origin == "file" and p.gate_speed is not None and p.flow_rate is not None:
        raise CaseError(f"{n('gate_speed')} and {n('flow_rate')} are both given; give one")
    if case.boundaries.walls == "noslip" and g.dim == 2:
        raise CaseError(f"{n('dim')} = 2 needs {n('walls')} = 'slip' (plane strain); "
                        "no-slip walls need dim = 3")  # fmt: skip
    if nu.mesh_kind == "polar" and nu.n_phi % 8:
        raise CaseError(f"{n('n_phi')} = {nu.n_phi!r} must be a multiple of 8")
    if nu.layers is not None and nu.layers % 2:
        raise CaseError(f"{n('layers')} = {nu.layers!r} must be even")


def _check_model_params(model: str, params: Mapping[str, float]) -> None:
    import inspect

    if model not in MODELS:
        raise CaseError(f"orientation.params needs an orientation model, got {model!r}")
    sig = inspect.signature(MODELS[model])
    allowed = [p for p in sig.parameters if p not in ("A", "L", "closure", "xi", "Ci")]
    for k in params:
        if k not in allowed:
            raise CaseError(
                f"unknown key orientation.params.{k} for model {model!r}; "
                f"allowed: {', '.join(allowed) or '(none)'}"
            )


def api_signature(kind: str) -> inspect.Signature:
    """The signature of the solver function of ``kind`` (``simulate``, ``simulate_artifacts``,
    ``simulate_disk``), generated from the declarations: ``A0`` (required except for the disk)
    and ``model`` positional, every other keyword with its default, then the hooks."""
    kw = Case.default(kind).kwargs()
    P = inspect.Parameter
    a0 = {"default": None} if kind == "disk" else {}
    params = [P("A0", P.POSITIONAL_OR_KEYWORD, **a0),
              P("model", P.POSITIONAL_OR_KEYWORD, default=kw.pop("model"))]  # fmt: skip
    kw.pop("A0", None)
    params += [P(k, P.KEYWORD_ONLY, default=v) for k, v in kw.items()]
    params += [P(h, P.KEYWORD_ONLY, default=None) for h in HOOKS[kind]]
    return inspect.Signature(params)


def split_hooks(kind: str, kwargs: Mapping[str, Any]) -> tuple[dict[str, Any], dict[str, Any]]:
    """``(case keywords, hooks)`` of a solver call's keyword arguments (see :data:`HOOKS`)."""
    hooks = {k: v for k, v in kwargs.items() if k in HOOKS[_check_kind(kind)]}
    return {k: v for k, v in kwargs.items() if k not in hooks}, hooks


# ------------------------------------------------------------------------------ case files
def file_layout(fmt: str = "case") -> dict[str, dict[str, str]]:
    """``{section: {key: field name}}`` of a case-file format (``case`` or ``disk``)."""
    out: dict[str, dict[str, str]] = {s: {} for s in FILE_SECTIONS}
    for name, (_, _, p) in PARAMS.items():
        if fmt in p.files:
            section, key = p.toml.split(".")
            out[section][key] = name
    return {s: keys for s, keys in out.items() if keys}


def _file_kind(fmt: str) -> str:
    return FILE_KINDS[fmt][0]


def file_schema(fmt: str = "case") -> dict[str, dict[str, Field]]:
    """``{section: {key: Field}}`` of a case-file format, generated from the declarations."""
    kind = _file_kind(fmt)
    out = {}
    for section, keys in file_layout(fmt).items():
        out[section] = {}
        for key, name in keys.items():
            _, f, p = PARAMS[name]
            default = p.default_for(kind, "file", f.default)
            out[section][key] = Field(p.check_for(kind), default, _doc(p, default), name == "study")
    return out


def _doc(p: Param, default: Any) -> str:
    unit = f", {p.unit}" if p.unit else ""
    auto = f" (default {p.auto})" if p.auto and default is None else ""
    return f"{p.doc}{unit}{auto}"


def _from_file(raw: Mapping[str, Any], fmt: str, source: Path | None) -> Case:
    layout = file_layout(fmt)
    values: dict[str, Any] = {}
    top: dict[str, Any] = {}
    for name, value in raw.items():
        if name in layout:
            if not isinstance(value, dict):
                raise CaseError(f"[{name}] must be a table, got {_type_name(value)} {value!r}")
            for key, v in value.items():
                if key not in layout[name]:
                    raise _unknown(name, key, list(layout[name]))
                values[layout[name][key]] = v
        elif name in TOP_LEVEL:
            top[name] = TOP_LEVEL[name].check(name, value)
        else:
            raise _unknown("", name, list(TOP_LEVEL) + [f"[{s}]" for s in layout])
    kind = "disk" if fmt == "disk" else ("squeeze" if values.get("study") is None else "analytic")
    return _build(kind, values, "file", top.get("title"), top.get("description"), source)


def read_toml(text: str, source: Path | None, validate: Callable[[dict], Any]) -> Any:
    """Parse TOML ``text`` and apply ``validate``; every :class:`CaseError` is prefixed with the
    file name."""
    where = f"{source}: " if source else ""
    try:
        raw = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise CaseError(f"{where}not valid TOML: {exc}") from exc
    try:
        return validate(raw)
    except CaseError as exc:
        raise CaseError(f"{where}{exc}") from None


def read_text(path: str | Path) -> tuple[str, Path]:
    """The text of a case file, or a :class:`CaseError` saying why it cannot be read."""
    path = Path(path)
    try:
        return path.read_text(encoding="utf-8"), path
    except UnicodeDecodeError as exc:
        raise CaseError(f"case file {path} is not UTF-8 text (byte {exc.start}); save it as "
                        "UTF-8") from None  # fmt: skip
    except OSError as exc:
        raise CaseError(f"cannot read case file {path}: {exc.strerror or exc}") from exc


def parse_case(text: str, source: Path | None = None, *, kind: str | None = None) -> Case:
    """Validate the TOML ``text`` of a case file; raise :class:`CaseError` on the first problem.

    ``kind="disk"`` reads a disk case file; otherwise the file is a squeeze case, or an analytic
    one when it has ``[analytic] study``."""
    fmt = "disk" if kind == "disk" else "case"
    return read_toml(text, source, lambda raw: _from_file(raw, fmt, source))


def load_case(path: str | Path, *, kind: str | None = None) -> Case:
    """Read and validate a case file (see :func:`parse_case`)."""
    text, path = read_text(path)
    return parse_case(text, path, kind=kind)


def schema_text(fmt: str = "case") -> str:
    """Every section and key of a case-file format (``case`` or ``disk``) with its default and
    what is allowed (for ``--help``)."""
    lines = []
    for section, keys in file_schema(fmt).items():
        lines.append(f"[{section}]")
        for key, f in keys.items():
            default = "" if f.default is None else f" (default {_thaw(f.default)!r})"
            lines.append(f"  {key}: {f.doc}{default}; {f.check.__doc__ or ''}".rstrip("; "))
    lines.append("material.eta as a table: law = " + " | ".join(SHEAR_THINNING_LAWS))
    for law, fields_ in SHEAR_THINNING_LAWS.items():
        keys = ", ".join(f"{k} ({f.doc})" for k, f in fields_.items())
        lines.append(f"  {law}: {keys}")
    return "\n".join(lines)


SCHEMA: dict[str, dict[str, Field]] = file_schema("case")


# ------------------------------------------------------------------------------ conversions
def initial_orientation(case: Case | Mapping[str, Any]) -> np.ndarray:
    """The initial orientation tensor ``A0`` (3, 3) in global axes (:attr:`Case.A0`); ``case``
    may also be a case-file view ``{section: {key: value}}`` (:attr:`Case.data`)."""
    if not isinstance(case, Case):
        raw = {s: {k: _thaw(v) for k, v in t.items() if v is not None}
               for s, t in case.items() if isinstance(t, Mapping)}  # fmt: skip
        case = _from_file(raw, "case", None)
    return case.A0


def build_eta(case: Case) -> Any:
    """``material.eta`` as a float or a :mod:`fiberflow.viscosity` shear-thinning law object."""
    eta = case.material.eta
    if _is_object(eta):
        return eta
    if not isinstance(eta, dict):
        return float(eta)
    from fiberflow import viscosity

    cls = {
        "power_law": viscosity.PowerLaw,
        "cross": viscosity.Cross,
        "carreau_yasuda": viscosity.CarreauYasuda,
    }[eta["law"]]
    try:
        return cls(**{k: v for k, v in eta.items() if k != "law"})
    except ValueError as exc:
        raise CaseError(f"{case._loc('eta')}: {exc}") from None


def simulate_kwargs(
    case: Case, out: Path, *, resume: bool = False, progress: bool = True
) -> dict[str, Any]:
    """Keyword arguments of :func:`fiberflow.fem.squeeze.simulate` for this case, writing to
    ``out`` (:meth:`Case.simulate_kwargs` of the case with these output settings)."""
    return case.replace(out=out, resume=resume, progress=progress).simulate_kwargs()


def analytic_kwargs(case: Case) -> dict[str, Any]:
    """Keyword arguments of the closed-form squeeze solvers (:meth:`Case.analytic_kwargs`)."""
    return case.analytic_kwargs()


def to_jsonable(case: Case) -> dict[str, Any]:
    """The case as JSON-ready metadata (:meth:`Case.to_dict`)."""
    return case.to_dict()
