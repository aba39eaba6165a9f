"""Case files: every example validates; unknown keys, bad values and wrong types are refused with
a message that names the key and what is allowed."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from fiberflow.case import (
    CaseError,
    build_eta,
    initial_orientation,
    load_case,
    parse_case,
    simulate_kwargs,
)

#: The squeeze and analytic examples (``examples/disk_*.toml`` belong to ``fiberflow disk``).
EXAMPLES = sorted(
    p
    for p in (Path(__file__).parent.parent / "examples").glob("*.toml")
    if p.read_text().startswith(("# fiberflow squeeze", "# fiberflow analytic"))
)


def error_of(text: str) -> str:
    with pytest.raises(CaseError) as info:
        parse_case(text)
    return str(info.value)


@pytest.mark.parametrize("path", EXAMPLES, ids=lambda p: p.name)
def test_examples_are_valid(path: Path) -> None:
    case = load_case(path)
    assert case.name == path.stem
    np.testing.assert_allclose(np.trace(initial_orientation(case)), 1.0)


def test_there_are_four_fe_and_two_analytic_examples() -> None:
    cases = [load_case(p) for p in EXAMPLES]
    assert sum(not c.is_analytic for c in cases) >= 4
    assert sum(c.is_analytic for c in cases) >= 2


def test_defaults_are_the_papers_case() -> None:
    case = parse_case("")
    A0 = initial_orientation(case)
    c, s = np.cos(np.pi / 4), np.sin(np.pi / 4)
    R = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])
    np.testing.assert_allclose(A0, R @ np.diag([0.81, 0.19, 0.0]) @ R.T, atol=1e-14)
    assert case.beta == 99.0
    assert case["process"]["bc"] == "slip"


def test_unknown_top_level_key() -> None:
    msg = error_of("titel = 'x'\n")
    assert "'titel'" in msg and "[geometry]" in msg and "title" in msg


def test_unknown_key_in_section_names_section_and_allowed_keys() -> None:
    msg = error_of("[material]\netaa = 3.0\n")
    assert "material.etaa" in msg.replace("material.'etaa'", "material.etaa")
    assert "eta" in msg and "rs" in msg and "beta" in msg


@pytest.mark.parametrize(
    ("text", "key", "allowed"),
    [
        ("[process]\ncompression = 1.5\n", "process.compression", "(0, 0.95]"),
        ("[geometry]\nheight = -6.0\n", "geometry.height", "in (0, 10000]"),
        ("[process]\nbc = 'sticky'\n", "process.bc", "'noslip'"),
        ("[material]\nmodel = 'iso'\n", "material.model", "'iiso'"),
        ("[orientation]\nclosure = 'IBOFF'\n", "orientation.closure", "IBOF"),
        ("[solver]\nn_steps = 0\n", "solver.n_steps", "in [1, 100000]"),
        ("[orientation]\nxi = 2.0\n", "orientation.xi", "[-1, 1]"),
    ],
)
def test_bad_value_names_key_and_range(text: str, key: str, allowed: str) -> None:
    msg = error_of(text)
    assert key in msg and allowed in msg


@pytest.mark.parametrize(
    ("text", "key", "expected"),
    [
        ("[geometry]\nheight = 'six'\n", "geometry.height", "must be a number"),
        ("[geometry]\nheight = true\n", "geometry.height", "must be a number"),
        ("[solver]\nn_steps = 10.5\n", "solver.n_steps", "must be an integer"),
        ("[process]\nbc = 1\n", "process.bc", "must be a string"),
        ("[mesh]\nsymmetric = 'yes'\n", "mesh.symmetric", "true or false"),
        ("[orientation]\nprincipal = [0.5, 0.5]\n", "orientation.principal", "array of 3"),
        ("geometry = 3\n", "[geometry]", "must be a table"),
    ],
)
def test_wrong_type(text: str, key: str, expected: str) -> None:
    msg = error_of(text)
    assert key in msg and expected in msg


def test_invalid_toml_syntax() -> None:
    assert "not valid TOML" in error_of("[geometry\nheight = 6\n")


def test_rs_and_beta_exclude_each_other() -> None:
    assert "material.rs and material.beta" in error_of("[material]\nrs = 100.0\nbeta = 99.0\n")


def test_matrix_and_principal_exclude_each_other() -> None:
    text = "[orientation]\nA = [[1,0,0],[0,0,0],[0,0,0]]\nprincipal = [1.0, 0.0, 0.0]\n"
    assert "orientation.A excludes" in error_of(text)


def test_matrix_must_be_an_orientation_tensor() -> None:
    msg = error_of("[orientation]\nA = [[1,0,0],[0,1,0],[0,0,0]]\n")
    assert "orientation.A" in msg and "trace" in msg


def test_principal_values_must_sum_to_one() -> None:
    assert "sum to 1" in error_of("[orientation]\nprincipal = [0.5, 0.2, 0.0]\n")


def test_shear_thinning_laws() -> None:
    case = parse_case("[material]\neta = {law = 'cross', eta0 = 1e4, lam = 0.5, n = 0.3}\n")
    eta = build_eta(case)
    assert type(eta).__name__ == "Cross" and eta.eta0 == 1e4
    case = parse_case("[material.eta]\nlaw = 'power_law'\nK = 2e4\nn = 0.4\n")
    assert type(build_eta(case)).__name__ == "PowerLaw"
    case = parse_case("[material.eta]\nlaw = 'carreau_yasuda'\neta0 = 1e4\neta_inf = 10.0\n")
    assert type(build_eta(case)).__name__ == "CarreauYasuda"


@pytest.mark.parametrize(
    ("text", "expected"),
    [
        ("[material.eta]\nlaw = 'bingham'\n", "material.eta.law = 'bingham' is not allowed"),
        ("[material.eta]\nlaw = 'cross'\n", "material.eta.eta0 is required"),
        ("[material.eta]\nlaw = 'cross'\neta0 = 1.0\nk = 2.0\n", "unknown key material.eta.'k'"),
        ("[material.eta]\nlaw = 'cross'\neta0 = 1.0\nn = 1.5\n", "material.eta.n = 1.5"),
        ("[material.eta]\nlaw = 'carreau_yasuda'\neta0 = 1.0\neta_inf = 2.0\n", "eta_inf"),
    ],
)
def test_shear_thinning_errors(text: str, expected: str) -> None:
    assert expected in error_of(text)


def test_simulate_kwargs_map_the_case() -> None:
    case = parse_case("[process]\nbc = 'noslip'\ncompression = 0.1\n[mesh]\nmaxh = 4.0\n")
    kw = simulate_kwargs(case, Path("out"))
    assert kw["bc"] == "noslip" and kw["compression"] == 0.1 and kw["maxh"] == 4.0
    assert kw["r0"] == 30.0 and kw["h0"] == 6.0 and kw["beta"] == 99.0 and kw["symmetric"]


def test_simulate_kwargs_refuse_what_the_fe_cannot_do() -> None:
    tilted = "[orientation]\nA = [[0.5, 0, 0.2], [0, 0.3, 0], [0.2, 0, 0.2]]\n"
    assert simulate_kwargs(parse_case(tilted), Path("o"))["symmetric"] is False
    with pytest.raises(CaseError, match="mesh.symmetric"):
        simulate_kwargs(parse_case(tilted + "[mesh]\nsymmetric = true\n"), Path("o"))


@settings(max_examples=40, deadline=None)
@given(st.floats(allow_nan=True, allow_infinity=True, width=64))
def test_compression_range_property(c: float) -> None:
    text = f"[process]\ncompression = {c!r}\n"
    if 0.0 < c <= 0.95:
        assert parse_case(text)["process"]["compression"] == c
    else:
        assert "process.compression" in error_of(text)


# ------------------------------------------------------------------------------ the typed case
import dataclasses  # noqa: E402
import inspect  # noqa: E402
import json  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402

from fiberflow.case import (  # noqa: E402
    HOOKS,
    KINDS,
    PARAMS,
    Case,
    file_layout,
    schema_text,
    split_hooks,
)

FE_KINDS = ("squeeze", "artifacts", "disk")


@pytest.mark.parametrize("origin", ["api", "file"])
@pytest.mark.parametrize("kind", list(KINDS))
def test_every_default_passes_its_own_check(kind: str, origin: str) -> None:
    """Each declared default (for each kind, through the API and in files) is accepted by the
    field's check and comes back unchanged (``None``: "not given", never checked)."""
    for name, (_, f, p) in PARAMS.items():
        default = p.default_for(kind, origin, f.default)
        if default is None:
            continue
        value = list(default) if isinstance(default, tuple) else default
        checked = p.check_for(kind)(name, value)
        assert checked == value, (kind, origin, name)


def test_every_field_is_documented_and_reachable() -> None:
    for name, (_, _, p) in PARAMS.items():
        assert p.doc and p.check.__doc__, name
        assert p.kinds or p.toml, f"{name} is neither a keyword nor a case-file key"
        assert set(p.kinds) <= set(KINDS), name


def test_case_file_keys_are_unique_and_listed_in_the_help() -> None:
    for fmt in ("case", "disk"):
        layout = file_layout(fmt)
        text = schema_text(fmt)
        keys = [f"{s}.{k}" for s, ks in layout.items() for k in ks]
        assert len(keys) == len(set(keys))
        for section, ks in layout.items():
            assert f"[{section}]" in text
            for k in ks:
                assert f"  {k}: " in text, (fmt, section, k)


def test_no_slip_default_maxh_is_documented_as_3() -> None:
    """The squeeze's no-slip default mesh is 3 mm (fem/squeeze.py), not 2 as the doc once said."""
    assert "6 (slip) or 3 (no-slip)" in schema_text()


def test_case_does_not_import_the_fem() -> None:
    code = ("import sys, fiberflow.case; "
            "sys.exit(any(m.startswith('fiberflow.fem') for m in sys.modules))")  # fmt: skip
    assert subprocess.run([sys.executable, "-c", code], check=False).returncode == 0


@pytest.mark.parametrize("kind", FE_KINDS)
def test_from_kwargs_refuses_an_unknown_keyword(kind: str) -> None:
    with pytest.raises(TypeError, match="unexpected keyword argument 'maxhh'"):
        Case.from_kwargs(kind, maxhh=3.0)


def test_from_kwargs_refuses_keywords_of_other_kinds() -> None:
    with pytest.raises(TypeError, match="'gap'"):
        Case.from_kwargs("squeeze", gap=2.0)
    with pytest.raises(TypeError, match="'bc'"):
        Case.from_kwargs("disk", bc="slip")
    with pytest.raises(TypeError, match="'resume'"):
        Case.from_kwargs("artifacts", resume=True)


def test_hooks_are_not_case_data() -> None:
    with pytest.raises(TypeError, match="hook"):
        Case.from_kwargs("squeeze", mesh=object())
    kw, hooks = split_hooks("squeeze", {"maxh": 3.0, "D_init": np.zeros(3)})
    assert list(kw) == ["maxh"] and list(hooks) == ["D_init"]


@pytest.mark.parametrize(
    ("kind", "kwargs", "expected"),
    [
        ("squeeze", {"compression": 1.5}, "compression = 1.5 is out of range; expected a number "
                                          "in (0, 0.95]"),
        ("squeeze", {"bc": "sticky"}, "bc = 'sticky' is not allowed; expected one of ['slip', "
                                      "'noslip', 'friction']"),
        ("squeeze", {"n_steps": 2.5}, "n_steps must be an integer"),
        ("squeeze", {"r0": -1.0}, "r0 = -2.0 is out of range"),
        ("artifacts", {"nonlinear_method": "newton"}, "nonlinear_method = 'newton'"),
        ("disk", {"walls": "glue"}, "walls = 'glue' is not allowed"),
        ("disk", {"mesh_kind": "layered"}, "'polar', 'netgen'"),
        ("disk", {"n_phi": 20}, "n_phi = 20 must be a multiple of 8"),
        ("disk", {"r_gate": 5.0, "r_front": 4.0}, "r_front = 4.0 must exceed r_gate = 5.0"),
        ("disk", {"walls": "noslip", "dim": 2}, "no-slip walls need dim = 3"),
        ("squeeze", {"A0": np.eye(3)}, "A0 is not an orientation tensor"),
        ("squeeze", {"A0": [[0.5, 0, 0.2], [0, 0.3, 0], [0.2, 0, 0.2]]}, "symmetric = true"),
    ],
)  # fmt: skip
def test_from_kwargs_bad_values_name_the_keyword(kind: str, kwargs: dict, expected: str) -> None:
    with pytest.raises(CaseError) as info:
        Case.from_kwargs(kind, **kwargs)
    assert expected in str(info.value)


def _sample(kind: str) -> Case:
    """A case far from the defaults (every section changed)."""
    from fiberflow.viscosity import Cross

    common = {"eta": Cross(eta0=1e4, lam=0.5, n=0.4), "beta": 5.0, "xi": 0.9, "Ci": 0.02,
              "closure": "ORW3", "orientation_model": None, "maxh": 4.0, "layers": 2,
              "nl_tol": 1e-5, "max_nonlinear": 7, "picard_steps": 1, "graddiv": 10.0,
              "min_jacobian": 0.1, "out": Path("o"), "progress": False}  # fmt: skip
    if kind == "disk":
        c, s = np.cos(0.5), np.sin(0.5)
        A0 = np.array([[c * c, c * s, 0.0], [c * s, s * s, 0.0], [0.0, 0.0, 0.0]])
        return Case.from_kwargs(kind, **common, A0=A0, model="iiso", r_gate=3.0, r_front=9.0,
                                gap=1.0, walls="noslip", dim=3, flow_rate=5.0, gate_travel=1.0,
                                n_steps=3, mesh_kind="netgen", n_phi=16, n_r=4,
                                coupling="explicit", max_stretch=4.0, vtk=False,
                                vtk_every=2)  # fmt: skip
    extra = {"squeeze": {"factor": "sparsecholesky", "nonlinear": "picard", "integrator": "euler",
                         "vtk_every": 3, "resume": True},
             "artifacts": {"nonlinear_method": "picard-newton"}}[kind]  # fmt: skip
    tilted = np.array([[0.5, 0.0, 0.1], [0.0, 0.3, 0.0], [0.1, 0.0, 0.2]])
    return Case.from_kwargs(kind, **common, **extra, A0=tilted, model="newtonian", h0=4.0,
                            r0=20.0, bc="noslip", friction=0.0, compression=0.3,
                            plate_speed=2.0, ramp=0.2, mesh_kind="occ", symmetric=False,
                            n_steps=5, solver="iterative", linear_tol=1e-8)  # fmt: skip


@pytest.mark.parametrize("kind", FE_KINDS)
@pytest.mark.parametrize("sample", [False, True], ids=["defaults", "changed"])
def test_from_kwargs_round_trip(kind: str, sample: bool) -> None:
    """kwargs -> case -> kwargs is the identity; the second case equals the first (the first
    default case holds no A0 of its own: its principal values and angle give it)."""
    case = _sample(kind) if sample else Case.default(kind)
    kw = case.kwargs()
    again = Case.from_kwargs(kind, **kw)
    kw2 = again.kwargs()
    np.testing.assert_array_equal(kw2.pop("A0"), kw.pop("A0"))
    assert kw2 == kw
    assert Case.from_kwargs(kind, **again.kwargs()) == again
    if sample:
        assert again == case
    json.dumps(case.to_dict())  # case.json is JSON


def test_sample_maps_through_to_the_keywords() -> None:
    kw = _sample("squeeze").simulate_kwargs()
    assert kw["r0"] == 20.0 and kw["h0"] == 4.0 and kw["orientation_model"] == "none"
    assert kw["symmetric"] is False and type(kw["eta"]).__name__ == "Cross"
    kw = _sample("disk").disk_kwargs()
    assert kw["flow_rate"] == 5.0 and kw["gate_speed"] is None and kw["walls"] == "noslip"


#: Defaults as documented (README, docstrings, the paper's set-up), pinned by hand: the solver
#: signatures are generated from the case, so this is the independent check of the declarations.
DOCUMENTED = {
    "squeeze": dict(model="tensorial", eta=1e5, beta=99.0, compression=0.5, h0=6.0, r0=30.0,
                    bc="slip", closure="IBOF", xi=1.0, Ci=0.01, plate_speed=1.0, ramp=0.1,
                    graddiv=100.0, friction=1e-6, max_nonlinear=30, picard_steps=2,
                    linear_tol=1e-10, min_jacobian=0.05, maxh=None, n_steps=None, nl_tol=None,
                    solver="auto", factor="auto", direct="auto", preconditioner="factor",
                    nonlinear="auto", integrator="ab2",
                    symmetric=True, mesh_kind="layered"),
    "artifacts": dict(model="iiso", compression=0.1, ramp=0.0, solver="direct", nl_tol=1e-7,
                      max_nonlinear=40, nonlinear_method="anderson"),
    "disk": dict(model="tensorial", r_gate=4.0, r_front=12.0, gap=2.0, walls="slip",
                 gate_speed=1.0, gate_travel=3.0, n_steps=12, n_phi=32, layers=4, nl_tol=1e-7,
                 max_nonlinear=30, picard_steps=2, coupling="implicit", max_stretch=12.0),
}


@pytest.mark.parametrize(
    ("kind", "module", "function"),
    [("squeeze", "fiberflow.fem.squeeze", "simulate"),
     ("artifacts", "fiberflow.fem.artifacts", "simulate_artifacts"),
     ("disk", "fiberflow.fem.disk", "simulate_disk")],
)  # fmt: skip
def test_solver_signatures_carry_the_documented_defaults(kind: str, module: str,
                                                         function: str) -> None:  # fmt: skip
    pytest.importorskip("ngsolve")
    import importlib

    fn = getattr(importlib.import_module(module), function)
    params = inspect.signature(fn).parameters
    for name, value in DOCUMENTED[kind].items():
        assert params[name].default == value, name
    assert list(params)[:2] == ["A0", "model"]
    assert all(params[h].default is None for h in HOOKS[kind])
    kw = Case.default(kind).kwargs()
    if kind == "disk":  # simulate_disk's A0=None is unidirectional along e1
        np.testing.assert_array_equal(kw["A0"], np.diag([1.0, 0.0, 0.0]))


def test_file_and_api_defaults_differ_only_where_declared() -> None:
    file_case, api_case = parse_case(""), Case.default("squeeze")
    assert file_case["material"]["model"] == "iiso" and api_case.material.model == "tensorial"
    assert file_case.numerics.symmetric is None and file_case.symmetric is True
    disk = parse_case("", kind="disk")
    assert disk.orientation.orientation_model == "none"
    assert Case.default("disk").orientation.orientation_model == "folgar_tucker"


def test_disk_case_files() -> None:
    case = parse_case("[geometry]\ngap = 1.5\n[mesh]\nn_phi = 16\n", kind="disk")
    assert case.kind == "disk" and case["geometry"]["gap"] == 1.5
    assert case.disk_kwargs()["gap"] == 1.5 and case.disk_kwargs()["n_phi"] == 16
    np.testing.assert_array_equal(case.A0, np.diag([1.0, 0.0, 0.0]))
    msg = error_of_disk("[geometry]\nheight = 6.0\n")
    assert "unknown key geometry.'height'" in msg and "gate_radius" in msg
    assert "both given" in error_of_disk("[process]\ngate_speed = 1.0\nflow_rate = 3.0\n")
    assert "mesh.layers = 3 must be even" in error_of_disk("[mesh]\nlayers = 3\n")
    assert "process.walls" in error_of_disk("[process]\nwalls = 'glue'\n")


def error_of_disk(text: str) -> str:
    with pytest.raises(CaseError) as info:
        parse_case(text, kind="disk")
    return str(info.value)


def test_squeeze_files_refuse_disk_keys() -> None:
    assert "unknown key process.'walls'" in error_of("[process]\nwalls = 'slip'\n")


def test_analytic_case_kind_and_kwargs() -> None:
    case = parse_case("[analytic]\nstudy = 'noslip'\nn_points = 5\n")
    assert case.kind == "analytic" and case.is_analytic
    kw = case.analytic_kwargs()
    assert kw["n"] == 5 and kw["r0"] == 30.0 and kw["orientation_params"] is None
    assert "A0" not in kw and "model" not in kw
    assert case.analytic.chi == (3.0,)
    assert "n" not in parse_case("[analytic]\nstudy = 'noslip'\n").analytic_kwargs()
    with pytest.raises(CaseError, match="study is required"):
        Case.from_kwargs("analytic")


def test_replace_validates_and_keeps_the_file_names() -> None:
    case = parse_case("[process]\nbc = 'noslip'\n")
    assert case.replace(maxh=2.0).numerics.maxh == 2.0
    assert case.replace(maxh=2.0).boundaries.bc == "noslip"
    with pytest.raises(CaseError, match="mesh.maxh"):
        case.replace(maxh=-1.0)


def test_to_dict_has_the_kind_and_resolved_values() -> None:
    d = parse_case("[material]\nrs = 6.0\n").to_dict()
    assert d["kind"] == "squeeze" and d["resolved"]["beta"] == 5.0
    assert d["material"]["rs"] == 6.0 and "gap" not in d["geometry"]
    assert dataclasses.is_dataclass(Case) and Case.__dataclass_params__.frozen


def test_initial_orientation_of_a_file_view() -> None:
    case = parse_case("[orientation]\nangle = 10.0\n")
    np.testing.assert_array_equal(initial_orientation(case.data), case.A0)


def test_fe_cases_take_the_orientation_schemes_analytic_ones_do_not() -> None:
    """FEC and ODF evolve A in the FE (fem/evolution.py); the closed forms need a closure."""
    from fiberflow.case import Case

    for kind in ("squeeze", "disk"):
        for text in ("fec", "ODF"):
            assert Case.from_kwargs(kind, closure=text).orientation.closure == text.upper()
    assert parse_case("[orientation]\nclosure = 'fec'\n").orientation.closure == "FEC"
    assert parse_case("[orientation]\nclosure = 'odf'\n", kind="disk").orientation.closure == "ODF"
    for kind in ("analytic", "artifacts"):
        with pytest.raises(CaseError, match="closure = 'FEC' is not allowed.*'NATURAL'"):
            Case.from_kwargs(kind, closure="FEC")
