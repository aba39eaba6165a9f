"""The nonlocal rate average (fiberflow.fem.smoothing) and the ``iiso_length`` regularization.

The average is checked against a dense double loop written from the formula, against hand values
for two elements, and for its invariants (constants and, on a symmetric lattice, linear fields are
kept; a length below the centroid spacing is the identity). The law hook: the secant uses the
averaged rate, the Newton tangents are refused. One coarse FE case: a length below the spacing
gives the local law's force, a resolved one a different, converged solution.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from fiberflow.case import CaseError, parse_case
from fiberflow.fem.smoothing import CUTOFF, NonlocalAverage, flow_rate_filter

R = np.diag([1.0, 1.0, -1.0])


def _dense(x: np.ndarray, vol: np.ndarray, D: np.ndarray, l: float, mirror: bool) -> np.ndarray:
    """The module formula as a plain double loop (independent of the sparse implementation)."""
    out = np.empty_like(D)
    for k in range(len(x)):
        num, den = np.zeros((3, 3)), 0.0
        for j in range(len(x)):
            images = [(x[j], D[j])] + ([(R @ x[j], R @ D[j] @ R)] if mirror else [])
            for y, Dj in images:
                r = np.linalg.norm(x[k] - y)
                if r < CUTOFF * l:
                    w = math.exp(-((r / l) ** 2)) * vol[j]
                    num, den = num + w * Dj, den + w
        out[k] = num / den
    return out


def _sym(rng: np.random.Generator, n: int) -> np.ndarray:
    M = rng.normal(size=(n, 3, 3))
    return 0.5 * (M + np.swapaxes(M, 1, 2))


@pytest.mark.parametrize("mirror", [False, True])
def test_average_matches_the_dense_formula(mirror: bool) -> None:
    rng = np.random.default_rng(3)
    x = rng.uniform([-3, -3, 0], [3, 3, 2], size=(40, 3))
    vol = rng.uniform(0.5, 2.0, size=40)
    D = _sym(rng, 40)
    avg = NonlocalAverage(1.2, mirror=mirror)
    avg.set_geometry(x, vol)
    # both sum the same ~40 terms in another order: round-off ~1e-15
    np.testing.assert_allclose(avg(D), _dense(x, vol, D, 1.2, mirror), rtol=0, atol=1e-12)


def test_two_elements_by_hand() -> None:
    x = np.array([[0.0, 0, 1.0], [1.5, 0, 1.0]])
    vol = np.array([1.0, 3.0])
    D = np.zeros((2, 3, 3))
    D[0, 0, 0], D[1, 0, 0] = 1.0, 5.0
    avg = NonlocalAverage(1.0)
    avg.set_geometry(x, vol)
    w = math.exp(-2.25)  # (1.5 / 1)^2
    assert avg(D)[0, 0, 0] == pytest.approx((1.0 + 3.0 * w * 5.0) / (1.0 + 3.0 * w), rel=1e-14)
    assert avg(D)[1, 0, 0] == pytest.approx((w * 1.0 + 3.0 * 5.0) / (w + 3.0), rel=1e-14)


def test_mirror_reflects_the_shear_across_the_midplane() -> None:
    """One element at z = 0.5 with D13 = 1 sees its image at z = -0.5 (distance 1) with D13 = -1:
    D13bar = (1 - e^-1) / (1 + e^-1) = tanh(1/2); D11 is even and stays."""
    D = np.zeros((1, 3, 3))
    D[0, 0, 2] = D[0, 2, 0] = 1.0
    D[0, 0, 0] = 2.0
    avg = NonlocalAverage(1.0, mirror=True)
    avg.set_geometry(np.array([[0.0, 0.0, 0.5]]), np.array([1.0]))
    out = avg(D)
    assert out[0, 0, 2] == pytest.approx(math.tanh(0.5), rel=1e-14)
    assert out[0, 2, 0] == pytest.approx(math.tanh(0.5), rel=1e-14)
    assert out[0, 0, 0] == pytest.approx(2.0, rel=1e-14)


def _lattice(n: int = 9, a: float = 1.0) -> np.ndarray:
    g = np.arange(n) * a
    return np.stack(np.meshgrid(g, g, g, indexing="ij"), -1).reshape(-1, 3)


def test_constants_are_kept_and_a_short_length_is_the_identity() -> None:
    rng = np.random.default_rng(0)
    x = _lattice(5)
    vol = rng.uniform(0.5, 1.5, len(x))
    avg = NonlocalAverage(2.0, mirror=True)
    avg.set_geometry(x + [0, 0, 0.5], vol)
    C = np.broadcast_to(np.diag([0.5, 0.5, -1.0]), (len(x), 3, 3))  # even in z: kept exactly
    np.testing.assert_allclose(avg(C), C, rtol=0, atol=1e-14)  # normalized weights, round-off
    short = NonlocalAverage(0.49 / CUTOFF)  # support below the spacing 1: each sees itself
    short.set_geometry(x, vol)
    D = _sym(rng, len(x))
    np.testing.assert_allclose(short(D), D, rtol=1e-15, atol=0)  # (V D) / V: one rounding
    assert short.neighbours() == 1.0


def test_linear_fields_are_kept_at_symmetric_points() -> None:
    """On a uniform lattice the kernel is symmetric about an interior point whose support lies
    inside: the average of a linear field is its value there (the first moment vanishes)."""
    x = _lattice(9)
    avg = NonlocalAverage(1.0)  # support radius 2: inside for points >= 2 from the faces
    avg.set_geometry(x, np.ones(len(x)))
    D = np.zeros((len(x), 3, 3))
    D[:, 0, 1] = D[:, 1, 0] = 0.3 + 2.0 * x[:, 0] - x[:, 2]
    inner = np.all((x >= 2) & (x <= 6), axis=1)
    np.testing.assert_allclose(avg(D)[inner], D[inner], rtol=0, atol=1e-12)
    edge = np.all(x == 0, axis=1)  # one-sided at a corner: not kept
    assert abs(avg(D)[edge][0, 0, 1] - D[edge][0, 0, 1]) > 0.1


@pytest.mark.parametrize("length", [0.0, -1.0, math.nan, math.inf, "2"])
def test_bad_length(length) -> None:
    with pytest.raises(ValueError, match="positive number"):
        NonlocalAverage(length)


def test_bad_geometry_and_rates() -> None:
    avg = NonlocalAverage(1.0)
    with pytest.raises(ValueError, match="set_geometry"):
        avg(np.zeros((2, 3, 3)))
    with pytest.raises(ValueError, match="centroids must be"):
        avg.set_geometry(np.zeros((2, 2)), np.ones(2))
    with pytest.raises(ValueError, match="positive"):
        avg.set_geometry(np.zeros((2, 3)), np.array([1.0, 0.0]))
    avg.set_geometry(np.zeros((2, 3)), np.ones(2))
    with pytest.raises(ValueError, match=r"D must be \(2, 3, 3\)"):
        avg(np.zeros((3, 3, 3)))


class _Vec:
    def __init__(self, a: np.ndarray) -> None:
        self.a = a

    def FV(self) -> _Vec:  # noqa: N802 - NGSolve's name
        return self

    def NumPy(self) -> np.ndarray:  # noqa: N802
        return self.a


class _Flow:
    """What the filter reads of a LagrangianFlow: displacement, centroids, volumes."""

    comm = None

    def __init__(self, x: np.ndarray) -> None:
        self.x, self.disp = x, type("G", (), {"vec": _Vec(np.zeros(5))})()

    def element_centroids(self) -> np.ndarray:
        return self.x

    def element_volumes(self) -> np.ndarray:
        return np.ones(len(self.x))


def test_flow_filter_rebuilds_the_weights_when_the_mesh_moves() -> None:
    x = np.array([[0.0, 0, 1.0], [1.0, 0, 1.0]])
    flow = _Flow(x)
    f = flow_rate_filter(flow, 1.0)
    D = np.zeros((2, 3, 3))
    D[0, 0, 0] = 1.0
    w = math.exp(-1.0)
    assert f(D)[1, 0, 0] == pytest.approx(w / (1.0 + w), rel=1e-14)
    f(D)
    assert f.rebuilds == 1  # same displacement: same weights
    flow.x = np.array([[0.0, 0, 1.0], [3.0, 0, 1.0]])  # moved beyond the support 2 l
    flow.disp.vec.a[0] = 1.0
    assert f(D)[1, 0, 0] == 0.0
    assert f.rebuilds == 2
    flow.comm = object()
    with pytest.raises(ValueError, match="serial"):
        flow_rate_filter(flow, 1.0)


# ---------------------------------------------------------------------------- the law hook
def test_element_law_evaluates_the_viscosity_at_the_averaged_rate() -> None:
    from fiberflow.closures import closure
    from fiberflow.fem.material import ElementLaw
    from fiberflow.orientation import paper_A0
    from fiberflow.tensors import I4_DEV, to_mandel4
    from fiberflow.viscosity import IISO, eta_iiso

    rng = np.random.default_rng(1)
    D = _sym(rng, 6)
    A = np.broadcast_to(paper_A0(), (6, 3, 3))
    Dbar = D[::-1].copy()  # any map: here a permutation of the elements
    law = ElementLaw(IISO(eta=2.0, beta=99.0), "IBOF", rate_filter=lambda d: d[::-1].copy())
    expect = 2.0 * eta_iiso(Dbar, closure(A, "IBOF"), 2.0, 99.0)[:, None, None] * to_mandel4(
        I4_DEV)  # fmt: skip
    np.testing.assert_allclose(law.secant(A, D), expect, rtol=1e-13)
    np.testing.assert_allclose(law.scalar_viscosity(A, D),
                               eta_iiso(Dbar, closure(A, "IBOF"), 2.0, 99.0), rtol=1e-13)
    plain = ElementLaw(IISO(eta=2.0, beta=99.0), "IBOF")
    same = ElementLaw(IISO(eta=2.0, beta=99.0), "IBOF", rate_filter=lambda d: d)
    np.testing.assert_array_equal(same.secant(A, D), plain.secant(A, D))
    for call in (law.tangent, law.secant_derivative, law.secant_factors):
        with pytest.raises(ValueError, match="iiso_length"):
            call(A, D)


def test_case_key() -> None:
    case = parse_case("[material]\nmodel = 'iiso'\niiso_length = 2.0\n")
    assert case.simulate_kwargs()["iiso_length"] == 2.0
    assert parse_case("[material]\nmodel = 'iiso'\n").simulate_kwargs()["iiso_length"] is None
    with pytest.raises(CaseError, match="iiso_length"):
        parse_case("[material]\niiso_length = -1.0\n")


# ------------------------------------------------------------------------ a coarse FE case
MESH = {"maxh": 15.0, "layers": 1}


def _initial_force(length: float | None) -> float:
    """The force at the start at full plate speed of a one-step run (no ramp)."""
    pytest.importorskip("ngsolve")
    from fiberflow.fem import simulate
    from fiberflow.orientation import paper_A0

    kw = {} if length is None else {"iiso_length": length}
    r = simulate(paper_A0(), "iiso", bc="noslip", nonlinear="anderson", nl_tol=1e-7,
                 max_nonlinear=80,
                 compression=0.005, n_steps=1, ramp=0.0, progress=False, **MESH, **kw)
    return float(r.force_full_speed[0])


def test_a_short_length_is_the_local_law_and_a_long_one_is_not() -> None:
    """The mesh's centroids are >= 0.5 mm apart (one layer of 3 mm split into tetrahedra), so a
    support of 0.2 mm (``l = 0.1``) leaves every element alone: the same discrete problem as the
    local law, the same force to the iteration's tolerance (1e-7 on D; 1e-5 relative on the
    force: its error is of the order of the change of D, with a margin of 10). A 3 mm length
    averages over many elements and moves the force by over 1 %."""
    plain, short, long = (_initial_force(ell) for ell in (None, 0.1, 3.0))
    assert short == pytest.approx(plain, rel=1e-5)
    assert abs(long / plain - 1.0) > 0.01


def test_newton_is_refused_with_a_length() -> None:
    pytest.importorskip("ngsolve")
    from fiberflow.fem import simulate
    from fiberflow.orientation import paper_A0

    with pytest.raises(ValueError, match="newton"):
        simulate(paper_A0(), "iiso", bc="noslip", iiso_length=2.0, nonlinear="newton",
                 compression=0.01, n_steps=1, progress=False, **MESH)  # fmt: skip
