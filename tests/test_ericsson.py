"""Tests of fiberflow.analytic.ericsson (Ericsson et al. 1997; paper eqs. 13-21).

Tolerances: closed forms against each other and against the sympy derivation to 1e-12 relative
(round-off); kinematics against finite differences to 1e-6 (central differences, step 1e-6 mm);
integrated histories to 1e-7 relative (DOP853 at rtol 1e-9).
"""

from __future__ import annotations

import numpy as np
import pytest
import sympy as sp

from fiberflow.analytic import ericsson, lubricated
from fiberflow.closures import closure
from fiberflow.tensors import rotate2, rotation_matrix

SETUP = {"beta": 99.0, "xi": 1.0, "Ci": 0.01, "closure": "IBOF"}


def planar(a: float, angle: float = 0.0, a3: float = 0.0) -> np.ndarray:
    return rotate2(np.diag([a * (1 - a3), (1 - a) * (1 - a3), a3]), rotation_matrix(angle))


def test_profile_shape() -> None:
    """eq. 14: f(0) = 0, f(h/2) = 1, f'(0) = 0 (chi >= 3); plug flow for chi = inf."""
    for chi in (3.0, 4.5, 9.0):
        f = ericsson.profile(np.array([0.0, 1e-4, 3.0]), 6.0, chi)
        assert f[0] == 0.0 and f[2] == pytest.approx(1.0)
        assert f[1] / 1e-4 < 1e-3  # f'(0) = 0
    np.testing.assert_array_equal(ericsson.profile([0.0, 2.9, 3.0], 6.0, np.inf), [0, 0, 1])
    with pytest.raises(ValueError, match="x3"):
        ericsson.profile(3.5, 6.0, 3.0)


@pytest.mark.parametrize("chi", [3.0, 5.0])
def test_velocity_is_solenoidal_and_rate_matches(chi: float) -> None:
    """eq. 16 is the symmetric gradient of eq. 13; tr D = 0; u3(h/2) = hdot/2 with g1+g2 of the
    plate speed."""
    h, g1, g2 = 6.0, 0.3, 0.1
    x = np.array([4.0, -2.0, 1.3])
    eps = 1e-6
    grad = np.stack(
        [
            (
                ericsson.velocity(x + eps * e, g1, g2, h, chi)
                - ericsson.velocity(x - eps * e, g1, g2, h, chi)
            )
            / (2 * eps)
            for e in np.eye(3)
        ],
        axis=1,
    )
    D = ericsson.rate_of_deformation(x, g1, g2, h, chi)
    np.testing.assert_allclose(D, 0.5 * (grad + grad.T), atol=1e-6)
    assert np.trace(D) == pytest.approx(0.0, abs=1e-14)
    u_top = ericsson.velocity(np.array([5.0, 5.0, h / 2]), g1, g2, h, chi)
    np.testing.assert_allclose(u_top[:2], 0.0, atol=1e-14)  # no slip
    assert u_top[2] == pytest.approx(-(g1 + g2) * (1 - 1 / chi) * h / 2)


@pytest.mark.parametrize("a", [0.5, 0.81, 0.95])
def test_iiso_ratio_independent_of_orientation(a: float) -> None:
    """eqs. 20-21: 1 for chi > 3, (h^2 + 2 r2^2)/(h^2 + 2 r1^2) for chi = 3, any A (exact)."""
    A = planar(a, 0.3)
    kw = {"model": "iiso", "beta": 99.0, "h": 6.0, "r1": 31.0, "r2": 29.0}
    assert ericsson.strain_rate_ratio(A, chi=3, **kw) == (36 + 2 * 29**2) / (36 + 2 * 31**2)
    assert ericsson.strain_rate_ratio(A, chi=4, **kw) == 1.0
    assert ericsson.strain_rate_ratio(A, chi=np.inf, **kw) == 1.0


def _aa_subs(AA: np.ndarray) -> dict[sp.Symbol, float]:
    idx = [(0, 0, 0, 0), (1, 1, 1, 1), (2, 2, 2, 2), (0, 0, 1, 1), (0, 0, 2, 2), (1, 1, 2, 2)]
    return {s: float(AA[i]) for s, i in zip(ericsson.AA_SYMBOLS, idx, strict=True)}


@pytest.mark.parametrize("chi", [3, sp.oo])
def test_symbolic_derivation_matches_fast_formula(chi) -> None:
    """derive_ratio (sympy: eqs. 13-19 from scratch) == strain_rate_ratio, 1e-12 relative."""
    expr = ericsson.derive_ratio("tensorial", chi)
    for a, a3 in ((0.81, 0.0), (0.6, 0.1), (0.95, 0.02)):
        A = planar(a, 0.0, a3)
        AA = closure(A, "IBOF")
        vals = {sp.Symbol("beta", real=True): 99.0, sp.Symbol("h", positive=True): 5.0}
        vals |= {sp.Symbol("r1", positive=True): 33.0, sp.Symbol("r2", positive=True): 28.0}
        sym = float(expr.subs(_aa_subs(AA) | vals))
        fast = ericsson.strain_rate_ratio(
            A, model="tensorial", beta=99.0, chi=float(chi), h=5.0, r1=33.0, r2=28.0
        )
        assert fast == pytest.approx(sym, rel=1e-12)


def test_symbolic_derivation_iiso_reproduces_eqs_20_21() -> None:
    h, r1, r2 = (sp.Symbol(n, positive=True) for n in ("h", "r1", "r2"))
    assert (
        sp.simplify(ericsson.derive_ratio("iiso", 3) - (h**2 + 2 * r2**2) / (h**2 + 2 * r1**2)) == 0
    )
    assert ericsson.derive_ratio("iiso", 5) == 1


def test_tensorial_ratio_rotates_into_principal_frame() -> None:
    """A given at any in-plane angle gives the same ratio (principal frame, 1e-12)."""
    base = ericsson.strain_rate_ratio(planar(0.81), model="tensorial", beta=99.0)
    rot = ericsson.strain_rate_ratio(planar(0.81, np.pi / 4), model="tensorial", beta=99.0)
    assert rot == pytest.approx(base, rel=1e-12)
    assert base < 1.0  # less stretching along the fibres


def test_stefan_law_at_beta_zero() -> None:
    """Newtonian no-slip disk: F = Stefan (1 + 3 h^2/R^2) over the whole history, with R the
    volume-conserving radius (1e-9: closed form, radii integrated at rtol 1e-9)."""
    for model, kw in (("newtonian", {}), ("iiso", {"beta": 0.0}), ("tensorial", {"beta": 0.0})):
        r = ericsson.squeeze_noslip(planar(0.81), model, compression=0.14, n=4, eta=3e4, **kw)
        R, h = r.semi_axes[:, 0], r.height
        np.testing.assert_allclose(R**2 * h, 30.0**2 * 6.0, rtol=1e-9)
        stefan = ericsson.stefan_force(3e4, R, h, 1.0)
        np.testing.assert_allclose(r.force, stefan * (1 + 3 * h**2 / R**2), rtol=1e-9)


def test_paper_case_noslip() -> None:
    """IISO stays circular; tensorial elliptical, major axis perpendicular to the fibres."""
    A0 = lubricated.paper_A0()
    iiso = ericsson.squeeze_noslip(A0, "iiso", compression=0.14, n=3, **SETUP)
    ten = ericsson.squeeze_noslip(A0, "tensorial", compression=0.14, n=3, **SETUP)
    np.testing.assert_allclose(iiso.ratio, 1.0, rtol=1e-14)
    assert np.all(np.isnan(iiso.angle))
    assert ten.semi_axes[-1, 0] / ten.semi_axes[-1, 1] > 1.03
    assert ten.angle[-1] == pytest.approx(-np.pi / 4, abs=1e-12)
    assert ten.ratio[0] == pytest.approx(0.46416, abs=1e-5)  # initial g1/g2 (regression)
    assert iiso.force[0] > ten.force[0]
    # midplane orientation stays orthotropic about the rotated axes
    assert ten.A[-1, 0, 0] == pytest.approx(ten.A[-1, 1, 1], abs=1e-12)


def test_bad_parameters_refused() -> None:
    A0 = lubricated.paper_A0()
    with pytest.raises(ValueError, match="chi"):
        ericsson.strain_rate_ratio(A0, model="iiso", beta=99.0, chi=2.5)
    with pytest.raises(ValueError, match="beta"):
        ericsson.strain_rate_ratio(A0, model="tensorial", beta=-1.0)
    with pytest.raises(ValueError, match="beta is required"):
        ericsson.strain_rate_ratio(A0, model="tensorial")
    with pytest.raises(ValueError, match="beta"):
        ericsson.squeeze_noslip(A0, "tensorial", beta=-1.5)
    for bad in (0.0, 1.0, 1.2):
        with pytest.raises(ValueError, match="compression"):
            ericsson.squeeze_noslip(A0, "iiso", compression=bad)
    with pytest.raises(ValueError, match="chi"):
        ericsson.squeeze_noslip(A0, "iiso", chi=1.0)
    tilted = rotate2(np.diag([0.8, 0.15, 0.05]), rotation_matrix(0.3, axis=(1.0, 0.0, 0.0)))
    with pytest.raises(ValueError, match="principal axis"):
        ericsson.strain_rate_ratio(tilted, model="tensorial", beta=99.0)
    with pytest.raises(ValueError, match="h must be"):
        ericsson.strain_rate_ratio(A0, model="iiso", beta=1.0, h=0.0)
