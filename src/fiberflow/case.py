"""TOML case files: schema, validation and conversion to the objects the solvers take.

A case file describes one run of ``fiberflow squeeze`` (finite elements) or ``fiberflow analytic``
(closed form, when it has an ``[analytic]`` table). Every key is checked: an unknown key, a value of
the wrong type or outside its range stops with a :class:`CaseError` that names the key (as
``section.key``) and says what is allowed. Units: lengths in mm, time in s, viscosity in Pa s, as
in the paper.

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
    maxh = 3.0
    [solver]
    n_steps = 100
    [output]
    folder = "results/lubricated_iiso"
"""

from __future__ import annotations

import math
import tomllib
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

__all__ = [
    "CaseError",
    "Case",
    "load_case",
    "parse_case",
    "SCHEMA",
    "SHEAR_THINNING_LAWS",
    "build_eta",
    "initial_orientation",
    "simulate_kwargs",
    "analytic_kwargs",
    "to_jsonable",
    "schema_text",
]


class CaseError(ValueError):
    """An invalid case file; the message names the key and what is allowed."""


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


def matrix3(key: str, v: Any) -> list[list[float]]:
    """a 3 x 3 array of numbers"""
    if not isinstance(v, list) or len(v) != 3:
        raise CaseError(f"{key} must be a 3 x 3 array of numbers, got {v!r}")
    return [vector(3)(f"{key}[{i}]", row) for i, row in enumerate(v)]


# ------------------------------------------------------------------------------------- schema
@dataclass(frozen=True)
class Field:
    """One key of a section: its checker, default (``None``: optional, no default) and meaning."""

    check: Check
    default: Any
    doc: str
    required: bool = False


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

ORIENTATION_MODELS = ("folgar_tucker", "jeffery", "rsc", "iard_rpr", "mrd")
CLOSURE_NAMES = ("IBOF", "LINEAR", "QUADRATIC", "HYBRID", "ORF", "ORW", "ORW3")
ANALYTIC_STUDIES = ("lubricated", "noslip", "cgd", "appendix", "fig2")


def _known_orientation_models() -> tuple[str, ...]:
    try:
        from fiberflow.orientation import MODELS
    except ImportError:
        return ORIENTATION_MODELS
    return tuple(MODELS)


def _known_closures() -> tuple[str, ...]:
    try:
        from fiberflow.closures import CLOSURES
    except ImportError:
        return CLOSURE_NAMES
    return tuple(CLOSURES)


def _eta_check(key: str, v: Any) -> Any:
    if isinstance(v, dict):
        return _check_law(key, v)
    return number(0, lo_open=True)(key, v)


_eta_check.__doc__ = (
    "positive number (Pa s) or a table {law = power_law | cross | carreau_yasuda, ...}"
)


def _check_law(key: str, table: Mapping[str, Any]) -> dict[str, Any]:
    law = choice(*SHEAR_THINNING_LAWS)(f"{key}.law", table.get("law", None) or "")
    fields = SHEAR_THINNING_LAWS[law]
    out = {"law": law}
    out.update(
        check_table(
            key, {k: v for k, v in table.items() if k != "law"}, fields, extra_allowed=("law",)
        )
    )
    if law == "carreau_yasuda" and out["eta_inf"] >= out["eta0"]:
        raise CaseError(
            f"{key}.eta_inf = {out['eta_inf']!r} must be smaller than {key}.eta0 = {out['eta0']!r}"
        )
    return out


def _dynamic_choice(known: Callable[[], tuple[str, ...]], doc: str) -> Check:
    def check(key: str, v: Any) -> str:
        return choice(*known())(key, v)

    check.__doc__ = doc
    return check


def _params_table(key: str, v: Any) -> dict[str, float]:
    if not isinstance(v, dict):
        raise CaseError(f"{key} must be a table of numbers, got {_type_name(v)} {v!r}")
    return {k: number()(f"{key}.{k}", x) for k, x in v.items()}


_params_table.__doc__ = "table of further model parameters (numbers), checked against the model"

SCHEMA: dict[str, dict[str, Field]] = {
    "geometry": {
        "height": Field(number(0, lo_open=True), 6.0, "initial sample height, mm"),
        "diameter": Field(number(0, lo_open=True), 60.0, "initial sample diameter, mm"),
    },
    "material": {
        "model": Field(choice("newtonian", "tensorial", "iiso"), "iiso", "viscosity model"),
        "eta": Field(_eta_check, 1.0e5, "matrix viscosity, Pa s, or a shear-thinning law table"),
        "rs": Field(number(0, lo_open=True), None, "anisotropy ratio R_s = 1 + beta (default 100)"),
        "beta": Field(number(-1, lo_open=True), None, "anisotropy parameter beta = R_s - 1"),
    },
    "orientation": {
        "A": Field(matrix3, None, "initial orientation tensor in global axes (3 x 3)"),
        "principal": Field(
            vector(3, number(0, 1)),
            None,
            "principal values in material axes (sum 1); default [0.81, 0.19, 0]",
        ),
        "angle": Field(number(-360, 360), None, "rotation of the material axes about e3, degrees"),
        "model": Field(
            _dynamic_choice(_known_orientation_models, "an orientation model name"),
            "folgar_tucker",
            "orientation evolution model",
        ),
        "closure": Field(
            _dynamic_choice(_known_closures, "a closure name"), "IBOF", "closure approximation"
        ),
        "xi": Field(number(-1, 1), 1.0, "fiber shape factor"),
        "Ci": Field(number(0), 0.01, "fiber interaction coefficient"),
        "params": Field(_params_table, None, "further parameters of the orientation model"),
    },
    "process": {
        "bc": Field(choice("slip", "noslip"), "slip", "plate boundary condition"),
        "compression": Field(
            number(0, 0.95, lo_open=True), 0.5, "final compression, fraction of h0"
        ),
        "speed": Field(number(0, lo_open=True), 1.0, "top plate speed, mm/s"),
    },
    "mesh": {
        "maxh": Field(
            number(0, lo_open=True),
            None,
            "in-plane element size, mm (FE default: 6 slip, 2 no-slip)",
        ),
        "layers": Field(integer(1, 200), None, "element layers through the (half) thickness"),
        "kind": Field(choice("layered", "occ"), "layered", "mesh kind"),
        "symmetric": Field(
            boolean, None, "mesh the upper half only (default: yes when e3 is principal in A0)"
        ),
    },
    "solver": {
        "n_steps": Field(integer(1), None, "time steps (FE default: 0.5 % compression per step)"),
        "ramp": Field(
            number(0, 1, hi_open=True),
            None,
            "smooth-step ramp, fraction of the run (FE default 0.1)",
        ),
        "linear": Field(
            choice("auto", "direct", "iterative"), None, "linear solver (FE default auto)"
        ),
        "factor": Field(
            choice("auto", "pardiso", "sparsecholesky"),
            None,
            "velocity factorization of the iterative solver (FE default auto: PARDISO with mkl)",
        ),
        "nonlinear": Field(
            choice("auto", "newton", "anderson", "picard"),
            None,
            "nonlinear iteration (FE default auto)",
        ),
        "nl_tol": Field(
            number(0, lo_open=True), None, "nonlinear tolerance, relative change of D (FE default)"
        ),
        "max_nonlinear": Field(integer(1), None, "nonlinear iterations per step (FE default)"),
        "picard_steps": Field(integer(0), None, "Picard iterations before Newton (FE default)"),
    },
    "output": {
        "folder": Field(string, None, "output folder (default results/<case file stem>)"),
        "vtk_every": Field(integer(1), None, "steps between ParaView outputs (default: 20 in all)"),
    },
    "analytic": {
        "study": Field(choice(*ANALYTIC_STUDIES), None, "which closed-form study (required)"),
        "models": Field(
            lambda k, v: [
                choice("newtonian", "tensorial", "iiso")(f"{k}[{i}]", x)
                for i, x in enumerate(_as_list(k, v))
            ],
            None,
            "viscosity models to compare (default: tensorial and iiso)",
        ),
        "chi": Field(number_list(number(3)), None, "Ericsson profile exponents chi >= 3"),
        "perturbation": Field(number_list(number(0)), None, "CGD perturbations xi >= 0"),
        "n_points": Field(integer(2, 100000), None, "output points along the compression"),
    },
}

TOP_LEVEL: dict[str, Field] = {
    "title": Field(string, None, "a one-line description"),
    "description": Field(string, None, "free text"),
}


def _as_list(key: str, v: Any) -> list[Any]:
    if not isinstance(v, list) or not v:
        raise CaseError(f"{key} must be a non-empty array, got {v!r}")
    return v


def _unknown(key: str, name: str, allowed: list[str]) -> CaseError:
    where = f"{key}." if key else ""
    return CaseError(f"unknown key {where}{name!r}; allowed here: {', '.join(allowed)}")


def check_table(
    key: str,
    table: Mapping[str, Any],
    fields: Mapping[str, Field],
    extra_allowed: tuple[str, ...] = (),
) -> dict[str, Any]:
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


# ----------------------------------------------------------------------------------- the case
@dataclass(frozen=True)
class Case:
    """A validated case: ``data[section][key]``, every default filled, and its source file."""

    data: dict[str, Any]
    source: Path | None = None

    def __getitem__(self, section: str) -> dict[str, Any]:
        return self.data[section]

    @property
    def is_analytic(self) -> bool:
        """Whether the file has an ``[analytic]`` table."""
        return self.data["analytic"]["study"] is not None

    @property
    def beta(self) -> float:
        """``beta``, from ``material.beta`` or ``material.rs`` (default ``R_s = 100``)."""
        m = self.data["material"]
        if m["beta"] is not None:
            return float(m["beta"])
        return float(m["rs"] if m["rs"] is not None else 100.0) - 1.0

    @property
    def name(self) -> str:
        """The case file's stem (``case`` if parsed from a string)."""
        return self.source.stem if self.source else "case"

    def output_folder(self, override: str | Path | None = None) -> Path:
        """``--out`` if given, else ``output.folder``, else ``results/<name>`` (relative to cwd)."""
        if override is not None:
            return Path(override)
        folder = self.data["output"]["folder"]
        return Path(folder) if folder else Path("results") / self.name


def read_toml(text: str, source: Path | None, validate: Callable[[dict], Any]) -> Any:
    """Parse TOML ``text`` and apply ``validate``; every :class:`CaseError` is prefixed with the
    file name. Shared by every case-file format of fiberflow (squeeze, disk)."""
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
    except OSError as exc:
        raise CaseError(f"cannot read case file {path}: {exc.strerror or exc}") from exc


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
    for name, fields in schema.items():
        data.setdefault(name, check_table(name, {}, fields))
    return data


def parse_case(text: str, source: Path | None = None) -> Case:
    """Validate the TOML ``text`` of a case file; raise :class:`CaseError` on the first problem."""
    return Case(read_toml(text, source, _validate), source)


def load_case(path: str | Path) -> Case:
    """Read and validate a case file."""
    return parse_case(*read_text(path))


def _validate(raw: Mapping[str, Any]) -> dict[str, Any]:
    data = validate_tables(raw, SCHEMA, TOP_LEVEL)
    _cross_checks(data)
    return data


def _cross_checks(data: dict[str, Any]) -> None:
    m, o = data["material"], data["orientation"]
    if m["rs"] is not None and m["beta"] is not None:
        raise CaseError("material.rs and material.beta are both given; give one (beta = rs - 1)")
    if o["A"] is not None and (o["principal"] is not None or o["angle"] is not None):
        raise CaseError(
            "orientation.A excludes orientation.principal and orientation.angle; "
            "give either the matrix or principal values and an angle"
        )
    if o["principal"] is not None and abs(sum(o["principal"]) - 1.0) > 1e-6:
        raise CaseError(
            f"orientation.principal = {o['principal']!r} must sum to 1, "
            f"sums to {sum(o['principal']):.6g}"
        )
    try:
        initial_orientation(data)
    except ValueError as exc:
        raise CaseError(f"orientation.A is not an orientation tensor: {exc}") from None
    if o["params"]:
        _check_model_params(o["model"], o["params"])


def _check_model_params(model: str, params: Mapping[str, float]) -> None:
    import inspect

    try:
        from fiberflow.orientation import MODELS
    except ImportError:
        return
    sig = inspect.signature(MODELS[model])
    allowed = [p for p in sig.parameters if p not in ("A", "L", "closure", "xi", "Ci")]
    for k in params:
        if k not in allowed:
            raise CaseError(
                f"unknown key orientation.params.{k} for model {model!r}; "
                f"allowed: {', '.join(allowed) or '(none)'}"
            )


# ------------------------------------------------------------------------------ conversions
def initial_orientation(case: Case | Mapping[str, Any]) -> np.ndarray:
    """The initial orientation tensor ``A0`` (3, 3) in global axes, validated."""
    from fiberflow.tensors import check_orientation, rotate2, rotation_matrix

    o = (case.data if isinstance(case, Case) else case)["orientation"]
    if o["A"] is not None:
        return check_orientation(np.array(o["A"], dtype=float), tol=1e-6, name="orientation.A")
    principal = o["principal"] if o["principal"] is not None else [0.81, 0.19, 0.0]
    angle = o["angle"] if o["angle"] is not None else 45.0
    A = rotate2(np.diag(principal), rotation_matrix(np.deg2rad(angle)))
    return check_orientation(A, tol=1e-6, name="orientation.principal")


def build_eta(case: Case) -> Any:
    """``material.eta`` as a float or a :mod:`fiberflow.viscosity` shear-thinning law object."""
    eta = case["material"]["eta"]
    if not isinstance(eta, dict):
        return float(eta)
    from fiberflow import viscosity

    cls = {
        "power_law": viscosity.PowerLaw,
        "cross": viscosity.Cross,
        "carreau_yasuda": viscosity.CarreauYasuda,
    }[eta["law"]]
    params = {k: v for k, v in eta.items() if k != "law"}
    try:
        return cls(**params)
    except ValueError as exc:
        raise CaseError(f"material.eta: {exc}") from None


def schema_text() -> str:
    """A plain-text listing of every section, key, default and what is allowed (for --help)."""
    lines = []
    for section, fields in SCHEMA.items():
        lines.append(f"[{section}]")
        for name, f in fields.items():
            default = "" if f.default is None else f" (default {f.default!r})"
            lines.append(f"  {name}: {f.doc}{default}; {f.check.__doc__ or ''}".rstrip("; "))
    lines.append("material.eta as a table: law = " + " | ".join(SHEAR_THINNING_LAWS))
    for law, fields in SHEAR_THINNING_LAWS.items():
        keys = ", ".join(f"{k} ({f.doc})" for k, f in fields.items())
        lines.append(f"  {law}: {keys}")
    return "\n".join(lines)


def _symmetric_ok(A0: np.ndarray) -> bool:
    return bool(abs(A0[0, 2]) <= 1e-12 and abs(A0[1, 2]) <= 1e-12)


def simulate_kwargs(
    case: Case, out: Path, *, resume: bool = False, progress: bool = True
) -> dict[str, Any]:
    """Keyword arguments of :func:`fiberflow.fem.squeeze.simulate` for this case (``A0`` first).

    Raises :class:`CaseError` for settings the FE cannot honour (``orientation.params``,
    ``mesh.symmetric = true`` with an orientation that has ``e3`` not principal).
    """
    A0 = initial_orientation(case)
    o, m, me, so = case["orientation"], case["material"], case["mesh"], case["solver"]
    if o["params"]:
        raise CaseError(
            f"orientation.params = {o['params']!r}: the FE squeeze takes only xi and "
            "Ci; remove orientation.params (the analytic studies accept it)"
        )
    symmetric = me["symmetric"]
    if symmetric is None:
        symmetric = _symmetric_ok(A0)
    elif symmetric and not _symmetric_ok(A0):
        raise CaseError(
            "mesh.symmetric = true needs e3 principal in the orientation "
            f"(A13 = A23 = 0), got A13 = {A0[0, 2]:.3g}, A23 = {A0[1, 2]:.3g}"
        )
    kw: dict[str, Any] = {
        "A0": A0, "model": m["model"], "eta": build_eta(case), "beta": case.beta,
        "xi": o["xi"], "Ci": o["Ci"], "closure": o["closure"], "orientation_model": o["model"],
        "h0": case["geometry"]["height"], "r0": case["geometry"]["diameter"] / 2.0,
        "bc": case["process"]["bc"], "compression": case["process"]["compression"],
        "plate_speed": case["process"]["speed"], "maxh": me["maxh"], "layers": me["layers"],
        "mesh_kind": me["kind"], "symmetric": symmetric, "n_steps": so["n_steps"],
        "ramp": so["ramp"], "solver": so["linear"], "factor": so["factor"], "nl_tol": so["nl_tol"],
        "max_nonlinear": so["max_nonlinear"], "picard_steps": so["picard_steps"],
        "nonlinear": so["nonlinear"],
        "vtk_every": case["output"]["vtk_every"], "out": Path(out), "resume": resume,
        "progress": progress,
    }  # fmt: skip
    return {k: v for k, v in kw.items() if v is not None}


def analytic_kwargs(case: Case) -> dict[str, Any]:
    """Keyword arguments shared by the closed-form squeeze solvers (without ``model``, ``A0``)."""
    o = case["orientation"]
    kw = {"beta": case.beta, "eta": build_eta(case), "xi": o["xi"], "Ci": o["Ci"],
          "closure": o["closure"], "h0": case["geometry"]["height"],
          "r0": case["geometry"]["diameter"] / 2.0, "plate_speed": case["process"]["speed"],
          "orientation_model": o["model"], "orientation_params": o["params"] or None,
          "compression": case["process"]["compression"]}  # fmt: skip
    if case["analytic"]["n_points"]:
        kw["n"] = case["analytic"]["n_points"]
    return kw


def to_jsonable(case: Case) -> dict[str, Any]:
    """The validated case with defaults filled and the resolved ``A0`` and ``beta``."""
    return {**case.data, "resolved": {"A0": initial_orientation(case).tolist(), "beta": case.beta}}
