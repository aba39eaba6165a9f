"""Tests of fiberflow.analytic.lubricated (paper Sec. 4.1, eqs. 11-12).

Tolerances: the homogeneous rate is solved to 1e-13 eta*epsdot, so stress conditions are checked to
1e-10 of the stress scale. Integrated histories use rtol 1e-9 (DOP853), so shapes and forces are
compared to 1e-7 relative (a hundred times the integrator tolerance, which accumulates over the
steps); exact identities of the flow (circularity: both singular values come from the same
isotropic L) to 1e-9.
"""

from __future__ import annotations

import numpy as np
import pytest

from fiberflow.analytic import ericsson, lubricated
from fiberflow.closures import closure
from fiberflow.tensors import rotate2, rotation_matrix
from fiberflow.viscosity import IISO, Cross, Tensorial

SETUP = {"beta": 99.0, "xi": 1.0, "Ci": 0.01, "closure": "IBOF"}


def random_orientation(rng: np.random.Generator, planar: bool = False) -> np.ndarray:
    lam = rng.dirichlet([1.0, 1.0] if planar else [1.0, 1.0, 1.0])
    lam = np.r_[lam, 0.0] if planar else lam
    R = rotation_matrix(rng.uniform(0, np.pi)) if planar else _random_rotation(rng)
    return rotate2(np.diag(lam), R)


def _random_rotation(rng: np.random.Generator) -> np.ndarray:
    Q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    return Q * np.sign(np.linalg.det(Q))


def test_newtonian_exact() -> None:
    """Newtonian: r = r0 sqrt(h0/h), sigma33 = -3 eta epsdot (Trouton), force = 3 eta v/h * area."""
    r = lubricated.squeeze(np.eye(3) / 3, "newtonian", compression=0.5, n=6, eta=2.0e4)
    h = r.height
    np.testing.assert_allclose(r.semi_axes, 30.0 * np.sqrt(6.0 / h)[:, None] * [1, 1], rtol=1e-7)
    np.testing.assert_allclose(r.sigma33_normalized, 3.0, rtol=1e-12)
    area = np.pi * 30.0**2 * 6.0 / h
    np.testing.assert_allclose(r.force, 3 * 2.0e4 * (1.0 / h) * area * 1e-6, rtol=1e-7)
    assert r.info["volume_error"] < 1e-8


def test_solve_rate_satisfies_free_surface_conditions() -> None:
    """sigma = sigma33 e3 e3 for tilted 3-D orientations (D13, D23 != 0), both models."""
    rng = np.random.default_rng(11)
    for model in (Tensorial(eta=3.0, beta=99.0), IISO(eta=3.0, beta=99.0)):
        for _ in range(3):
            AA = closure(random_orientation(rng), "IBOF")
            D = lubricated.solve_rate(model, AA, 0.7)
            tau = model.stress(D, AA)
            sigma = tau - 0.5 * (tau[0, 0] + tau[1, 1]) * np.eye(3)
            scale = 3.0 * 0.7 * 100
            off = sigma.copy()
            off[2, 2] = 0.0
            assert np.max(np.abs(off)) < 1e-10 * scale
            assert D[2, 2] == pytest.approx(-0.7, rel=1e-14)
            assert np.trace(D) == pytest.approx(0.0, abs=1e-14)


def test_solve_rate_iiso_is_coaxial() -> None:
    """IISO: D11 = D22 = epsdot/2 and no shear for any A (eq. 12 with gamma1 = gamma2)."""
    rng = np.random.default_rng(12)
    for _ in range(5):
        AA = closure(random_orientation(rng), "IBOF")
        D = lubricated.solve_rate(IISO(eta=1.0, beta=99.0), AA, 2.0)
        np.testing.assert_allclose(D, np.diag([1.0, 1.0, -2.0]), atol=1e-12)


def test_solve_rate_raises_on_non_convergence() -> None:
    AA = closure(lubricated.paper_A0(), "IBOF")
    with pytest.raises(lubricated.ConvergenceError, match="did not converge"):
        lubricated.solve_rate(Tensorial(beta=99.0), AA, 1.0, maxiter=0)


def test_shear_thinning_tensorial_converges() -> None:
    AA = closure(lubricated.paper_A0(), "IBOF")
    m = Tensorial(eta=Cross(eta0=1e5, lam=2.0, n=0.3), beta=99.0)
    D = lubricated.solve_rate(m, AA, 0.5)
    tau = m.stress(D, AA)
    assert abs(tau[0, 0] - tau[1, 1]) < 1e-10 * 1e5 * 0.5
    assert abs(tau[0, 1]) < 1e-10 * 1e5 * 0.5


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_iiso_stays_circular_for_any_A0(seed: int) -> None:
    """Random 3-D A0 (tilted out of plane too): IISO section stays a circle of r0 sqrt(h0/h)."""
    A0 = random_orientation(np.random.default_rng(seed))
    r = lubricated.squeeze(A0, "iiso", compression=0.5, n=3, **SETUP)
    np.testing.assert_allclose(r.semi_axes[:, 0], r.semi_axes[:, 1], rtol=1e-9)
    np.testing.assert_allclose(r.semi_axes[:, 0], 30.0 * np.sqrt(6.0 / r.height), rtol=1e-7)
    assert np.all(np.isnan(r.angle))


def test_paper_case_iiso_circular_tensorial_elliptical() -> None:
    """The paper's set-up: IISO circular; tensorial major axis perpendicular to the fibres
    (fibres at +pi/4, major axis at -pi/4, 1e-9 rad: symmetry of the orthotropic problem)."""
    A0 = lubricated.paper_A0()
    iiso = lubricated.squeeze(A0, "iiso", compression=0.5, n=3, **SETUP)
    ten = lubricated.squeeze(A0, "tensorial", compression=0.5, n=3, **SETUP)
    np.testing.assert_allclose(iiso.semi_axes[-1], [30 * np.sqrt(2)] * 2, rtol=1e-7)
    a, b = ten.semi_axes[-1]
    assert a / b > 1.5
    assert ten.angle[-1] == pytest.approx(-np.pi / 4, abs=1e-9)
    # values of this set-up (regression, 1e-6 relative); IISO / tensorial initial force ~ 2
    np.testing.assert_allclose(ten.semi_axes[-1], [55.4964178, 32.4345259], rtol=1e-6)
    assert iiso.force[0] / ten.force[0] == pytest.approx(2.0536, abs=1e-3)
    # the fibres reorient towards isotropy, symmetric about the pi/4 axis
    assert ten.A[-1, 0, 0] == pytest.approx(ten.A[-1, 1, 1], abs=1e-9)
    assert ten.A[-1, 0, 1] < A0[0, 1]


def test_rotation_covariance() -> None:
    """Rotating A0 by alpha about e3 rotates the ellipse by alpha (1e-7)."""
    base = lubricated.squeeze(np.diag([0.7, 0.3, 0.0]), "tensorial", compression=0.3, n=3, **SETUP)
    alpha = 0.4
    rot = lubricated.squeeze(
        rotate2(np.diag([0.7, 0.3, 0.0]), rotation_matrix(alpha)),
        "tensorial",
        compression=0.3,
        n=3,
        **SETUP,
    )
    np.testing.assert_allclose(rot.semi_axes, base.semi_axes, rtol=1e-7)
    turn = np.mod(rot.angle[1:] - base.angle[1:] - alpha + np.pi / 2, np.pi) - np.pi / 2
    np.testing.assert_allclose(turn, 0.0, atol=1e-7)  # axes are defined modulo pi
    assert base.angle[-1] == pytest.approx(np.pi / 2, abs=1e-9)  # perpendicular to e1 fibres
    np.testing.assert_allclose(rot.force, base.force, rtol=1e-7)


def test_lubricated_ratio_equals_ericsson_plug_limit() -> None:
    """Ericsson's tensorial ratio for chi > 3 equals D11/D22 of the lubricated solver (1e-10)."""
    rng = np.random.default_rng(13)
    for _ in range(3):
        A = random_orientation(rng, planar=True)
        AA = closure(A, "IBOF")
        D = lubricated.solve_rate(Tensorial(beta=99.0), AA, 1.0)
        Q, _ = ericsson.principal_frame(A)
        Dp = Q.T @ D @ Q
        for chi in (4.0, np.inf):
            g = ericsson.strain_rate_ratio(A, model="tensorial", beta=99.0, chi=chi)
            assert g == pytest.approx(Dp[0, 0] / Dp[1, 1], rel=1e-10)


def test_model_object_and_bad_inputs() -> None:
    A0 = lubricated.paper_A0()
    r = lubricated.squeeze(A0, IISO(eta=1e5, beta=99.0), compression=0.2, n=2)
    assert r.model.beta == 99.0
    with pytest.raises(ValueError, match="taken from the model object"):
        lubricated.squeeze(A0, IISO(), beta=3.0, compression=0.2, n=2)
    for bad in (0.0, 1.0, -0.1, 1.5):
        with pytest.raises(ValueError, match="compression"):
            lubricated.squeeze(A0, "iiso", compression=bad)
    with pytest.raises(ValueError, match="beta"):
        lubricated.squeeze(A0, "tensorial", beta=-1.0, compression=0.2)
    with pytest.raises(ValueError, match="unknown viscosity model"):
        lubricated.squeeze(A0, "maxwell", compression=0.2)
    with pytest.raises(ValueError, match="orientation model"):
        lubricated.squeeze(A0, "iiso", compression=0.2, orientation_model="nope")
    with pytest.raises(ValueError, match="trace"):
        lubricated.squeeze(np.eye(3), "iiso", compression=0.2)


def test_frozen_orientation_and_other_models() -> None:
    """orientation_model=None freezes A; Jeffery (no Ci parameter) runs.

    (Jeffery from a planar A0 with IBOF fails: IBOF's AA_33kl error drives A33 to -1e-7, which
    the orientation module's validation refuses; a non-planar A0 is used here.)
    """
    A0 = lubricated.paper_A0()
    r = lubricated.squeeze(A0, "tensorial", compression=0.2, n=2, orientation_model=None)
    np.testing.assert_allclose(r.A[-1], A0, atol=1e-12)
    A1 = rotate2(np.diag([0.7, 0.2, 0.1]), rotation_matrix(0.3))
    j = lubricated.squeeze(A1, "tensorial", compression=0.2, n=2, orientation_model="jeffery")
    assert np.all(np.isfinite(j.semi_axes))


def test_figure_smoke(tmp_path) -> None:
    from fiberflow.studies import analytic_figures

    res = analytic_figures.lubricated_figure(tmp_path, n=3, compression=0.2)
    assert all(p.exists() and p.stat().st_size > 0 for p in res["paths"])
