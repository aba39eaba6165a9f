"""Tests of fiberflow.analytic.cgd (paper Sec. 5, eqs. 23-25, Appendix eqs. 26-31).

Tolerances: the general kernel (d from eq. 23, contracted with AA) against eq. 25 and the ratio
against (xi - 1)^2 to 1e-12 (round-off only); symbolic results exactly (sympy simplify to 0).
"""

from __future__ import annotations

import numpy as np
import pytest
import sympy as sp

from fiberflow.analytic import cgd
from fiberflow.tensors import I2, rotate4, rotation_matrix

XI = np.linspace(-1.0, 5.0, 25)
PHI = np.linspace(0.0, 2 * np.pi, 37)


def test_rate_is_traceless_and_diagonal_in_polar_frame() -> None:
    D = cgd.rate(0.3, 0.7)
    np.testing.assert_allclose(np.trace(D), 0.0, atol=1e-15)
    er = np.array([np.cos(0.7), np.sin(0.7), 0.0])
    ep = np.array([-np.sin(0.7), np.cos(0.7), 0.0])
    assert er @ D @ er == pytest.approx(0.3 - 1.0)
    assert ep @ D @ ep == pytest.approx(1.0)
    assert er @ D @ ep == pytest.approx(0.0, abs=1e-15)


def test_general_kernel_equals_eq25_for_unidirectional_fibres() -> None:
    got = cgd.kernel(XI[:, None], PHI[None, :])
    want = cgd.kernel_closed_form(XI[:, None], PHI[None, :])
    np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-15)


def test_kernel_ratio_is_xi_minus_one_squared() -> None:
    np.testing.assert_allclose(cgd.kernel_ratio(XI), (XI - 1.0) ** 2, rtol=1e-12, atol=1e-14)
    k = cgd.kernel(2.0, PHI)
    np.testing.assert_allclose(k, 1.0 / 12.0, rtol=1e-12)  # xi = 2: constant


def test_kernel_for_other_orientations() -> None:
    """Rotating the fibres by phi0 shifts the kernel profile by phi0; isotropic AA gives 1/15."""
    AA = rotate4(cgd.AA_UD, rotation_matrix(0.4))
    np.testing.assert_allclose(cgd.kernel(0.3, PHI, AA), cgd.kernel(0.3, PHI - 0.4), rtol=1e-12)
    iso = (
        np.einsum("ij,kl->ijkl", I2, I2)
        + np.einsum("ik,jl->ijkl", I2, I2)
        + np.einsum("il,jk->ijkl", I2, I2)
    ) / 15.0
    np.testing.assert_allclose(cgd.kernel(XI[:, None], PHI[None], iso), 1 / 15, rtol=1e-12)


def test_fig8_data() -> None:
    d = cgd.fig8_data(n_phi=11, n_xi=9)
    assert d["kernel"].shape == (len(d["xis"]), 11)
    np.testing.assert_allclose(d["ratio"], (d["xi"] - 1) ** 2, rtol=1e-12, atol=1e-14)
    i = list(d["xis"]).index(0.3)
    assert d["kernel"][i, -1] > d["kernel"][i, 0]  # xi = 0.3: eta_iiso(pi/2) > eta_iiso(0)


def test_appendix_uphi() -> None:
    """u_phi = [r - (xi - 1)(r - r0)] phi + g2(r): linear in phi (a vortex), eq. 31."""
    res = cgd.appendix_uphi()
    r, r0, xi, phi = sp.symbols("r r0 xi phi", real=True)
    assert sp.simplify(res["u_r"] - (xi - 1) * (r - r0)) == 0
    assert sp.simplify(res["coefficient"] - (r - (xi - 1) * (r - r0))) == 0
    assert sp.simplify(res["vanishes_at"] - (xi - 1) * r0 / (xi - 2)) == 0
    assert sp.simplify(res["D_rphi_phi_coefficient"] + (xi - 1) * r0 / (2 * r)) == 0
    g2 = sp.Function("g2")
    assert sp.simplify(res["u_phi"] - res["coefficient"] * phi - g2(r)) == 0


def test_bad_xi_refused() -> None:
    with pytest.raises(ValueError, match="xi"):
        cgd.kernel(np.nan, 0.0)


def test_figures_smoke(tmp_path) -> None:
    from fiberflow.studies import analytic_figures

    for fn in (analytic_figures.fig2, analytic_figures.fig8a, analytic_figures.fig8b):
        res = fn(tmp_path)
        assert all(p.exists() and p.stat().st_size > 0 for p in res["paths"])
    res = analytic_figures.noslip_figure(tmp_path, n=3, compression=0.05)
    assert all(p.exists() for p in res["paths"])
