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
        ("[geometry]\nheight = -6.0\n", "geometry.height", "> 0"),
        ("[process]\nbc = 'sticky'\n", "process.bc", "'noslip'"),
        ("[material]\nmodel = 'iso'\n", "material.model", "'iiso'"),
        ("[orientation]\nclosure = 'IBOFF'\n", "orientation.closure", "IBOF"),
        ("[solver]\nn_steps = 0\n", "solver.n_steps", ">= 1"),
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
