"""Tests of fiberflow.viscosity (paper eqs. 5-10).

Tolerances: closed-form identities are checked to 1e-12 relative (only round-off separates the two
sides); finite-difference tangents to 1e-6 relative (central differences with step 1e-5 relative
have a truncation error ~1e-10 and round-off ~1e-11 of the stress scale); closure-based checks to
the closure's own accuracy, stated where used.
"""

from __future__ import annotations

import numpy as np
import pytest

from fiberflow import viscosity as v
from fiberflow.tensors import I2, I4_DEV, ddot, dev, rotate2, rotate4, rotation_matrix

AA_ISO = (
    np.einsum("ij,kl->ijkl", I2, I2)
    + np.einsum("ik,jl->ijkl", I2, I2)
    + np.einsum("il,jk->ijkl", I2, I2)
) / 15.0
E1 = np.array([1.0, 0.0, 0.0])
AA_UD = np.einsum("i,j,k,l->ijkl", E1, E1, E1, E1)


def random_aa(rng: np.random.Generator, batch: tuple[int, ...] = (), n_fib: int = 6) -> np.ndarray:
    """Admissible AA: a discrete fiber distribution (exact fourth moment of weighted directions)."""
    p = rng.normal(size=batch + (n_fib, 3))
    p /= np.linalg.norm(p, axis=-1, keepdims=True)
    w = rng.random(batch + (n_fib,))
    w /= w.sum(axis=-1, keepdims=True)
    return np.einsum("...a,...ai,...aj,...ak,...al->...ijkl", w, p, p, p, p)


def random_d(rng: np.random.Generator, batch: tuple[int, ...] = ()) -> np.ndarray:
    D = rng.normal(size=batch + (3, 3))
    return 0.5 * (D + np.swapaxes(D, -1, -2))


MODELS = [
    v.Newtonian(eta=3.0),
    v.Tensorial(eta=3.0, beta=99.0),
    v.IISO(eta=3.0, beta=99.0),
    v.Newtonian(eta=v.PowerLaw(K=2.0, n=0.4, gdot_min=1e-3)),
    v.Tensorial(eta=v.Cross(eta0=5.0, lam=0.7, n=0.3), beta=20.0),
    v.IISO(eta=v.CarreauYasuda(eta0=5.0, lam=0.5, n=0.3, a=1.5, eta_inf=0.1), beta=99.0),
    v.IISO(eta=v.Cross(eta0=2.0, lam=2.0, n=0.5), beta=-0.5),
]


def test_beta_from_rs() -> None:
    assert v.beta_from_rs(100.0) == 99.0
    with pytest.raises(ValueError, match="R_s"):
        v.beta_from_rs(0.0)


@pytest.mark.parametrize("bad", [-1.0, -2.0, float("nan")])
def test_bad_beta_refused(bad: float) -> None:
    with pytest.raises(ValueError, match="beta"):
        v.Tensorial(beta=bad)
    with pytest.raises(ValueError, match="beta"):
        v.IISO(beta=bad)


def test_bad_eta_and_name_refused() -> None:
    with pytest.raises(ValueError, match="eta"):
        v.Newtonian(eta=-1.0)
    with pytest.raises(ValueError, match="unknown viscosity model"):
        v.get_model("bingham")
    assert isinstance(v.get_model("IISO", eta=2.0, beta=3.0), v.IISO)


def test_isotropic_aa_gives_isotropic_value() -> None:
    """Exact isotropic AA: eta (1 + 2 beta / 15) for every D (1e-12: identity)."""
    rng = np.random.default_rng(1)
    D = random_d(rng, (50,))
    got = v.eta_iiso(D, AA_ISO, 2.0, 99.0)
    np.testing.assert_allclose(got, 2.0 * (1 + 2 * 99.0 / 15), rtol=1e-12)


def test_unidirectional_extension_and_shear() -> None:
    """e1^4 fibers: uniaxial extension along e1 -> 1 + 2 beta/3; shear in 1-2 or 1-3 -> 1."""
    ext = np.diag([1.0, -0.5, -0.5])
    np.testing.assert_allclose(v.eta_iiso(ext, AA_UD, 1.0, 99.0), 1 + 2 * 99 / 3, rtol=1e-12)
    for j in (1, 2):
        S = np.zeros((3, 3))
        S[0, j] = S[j, 0] = 0.7
        np.testing.assert_allclose(v.eta_iiso(S, AA_UD, 1.0, 99.0), 1.0, rtol=1e-12)


def test_planar_equibiaxial_exact() -> None:
    """Any planar exact AA under D = diag(1, 1, -2): eta (1 + beta/6) (1e-12: identity)."""
    rng = np.random.default_rng(2)
    ang = rng.uniform(0, np.pi, size=(20, 7))
    p = np.stack([np.cos(ang), np.sin(ang), np.zeros_like(ang)], axis=-1)
    w = rng.random((20, 7))
    w /= w.sum(axis=-1, keepdims=True)
    AA = np.einsum("...a,...ai,...aj,...ak,...al->...ijkl", w, p, p, p, p)
    got = v.eta_iiso(np.diag([1.0, 1.0, -2.0]), AA, 1.0, 99.0)
    np.testing.assert_allclose(got, 1 + 99 / 6, rtol=1e-12)


def test_planar_equibiaxial_with_closures() -> None:
    """With IBOF/HYBRID of planar A the value is close to 1 + beta/6.

    Closures do not reproduce a planar fourth moment exactly: the measured IBOF deviation of
    the kernel for A = diag(a, 1 - a, 0), a in [0.5, 1], is below 0.18 % (tolerance 0.5 %); the
    hybrid closure keeps AA_33kl = 0 and is exact here (1e-12).
    """
    closures = pytest.importorskip("fiberflow.closures")
    D = np.diag([1.0, 1.0, -2.0])
    for a in (0.5, 0.7, 0.81, 0.95):
        A = np.diag([a, 1 - a, 0.0])
        hyb = v.stretching_kernel(D, closures.closure(A, "HYBRID"))
        np.testing.assert_allclose(hyb, 1 / 12, rtol=1e-12)
        ibof = v.stretching_kernel(D, closures.closure(A, "IBOF"))
        np.testing.assert_allclose(ibof, 1 / 12, rtol=5e-3)


@pytest.mark.parametrize(
    "model", MODELS, ids=lambda m: f"{type(m).__name__}-{type(m.eta).__name__}"
)
def test_dissipation_equals_secant_energy(model: v.ViscosityModel) -> None:
    """D':tau == D':V[D'] on random batches (1e-12 relative: same quantity, round-off only)."""
    rng = np.random.default_rng(3)
    D = random_d(rng, (40,))
    AA = random_aa(rng, (40,))
    V = model.viscosity_tensor(AA, D)
    secant = ddot(dev(D), np.einsum("...ijkl,...kl->...ij", V, dev(D)))
    np.testing.assert_allclose(model.dissipation(D, AA), secant, rtol=1e-12)


def test_iiso_energy_equivalent_to_tensorial() -> None:
    """2 eta_iiso D':D' == D':V_tensorial[D'] (eqs. 6-7), 1e-12 relative."""
    rng = np.random.default_rng(4)
    D = random_d(rng, (60,))
    AA = random_aa(rng, (60,))
    for eta in (2.5, v.Cross(eta0=4.0, lam=1.0, n=0.4)):
        t, i = v.Tensorial(eta=eta, beta=99.0), v.IISO(eta=eta, beta=99.0)
        np.testing.assert_allclose(i.dissipation(D, AA), t.dissipation(D, AA), rtol=1e-12)
        Dd = dev(D)
        lhs = 2 * i.eta_iiso(D, AA) * ddot(Dd, Dd)
        np.testing.assert_allclose(lhs, t.dissipation(D, AA), rtol=1e-12)


def test_kernel_equals_deviatoric_kernel_and_is_rotation_covariant() -> None:
    rng = np.random.default_rng(5)
    D, AA = random_d(rng, (10,)), random_aa(rng, (10,))
    k = v.stretching_kernel(D, AA)
    g = np.sqrt(2 * ddot(dev(D), dev(D)))
    d = dev(D) / g[:, None, None]
    k2 = ddot(d, np.einsum("...ijkl,...kl->...ij", v.deviatoric_aa(AA), d))
    np.testing.assert_allclose(k, k2, rtol=1e-12)
    R = rotation_matrix(0.7, axis=(1.0, 2.0, -0.5))
    np.testing.assert_allclose(v.stretching_kernel(rotate2(D, R), rotate4(AA, R)), k, rtol=1e-12)


def test_deviatoric_aa_matches_projection() -> None:
    rng = np.random.default_rng(6)
    AA = random_aa(rng, (4,))
    ref = np.einsum("ijmn,...mnpq,pqkl->...ijkl", I4_DEV, AA, I4_DEV)
    np.testing.assert_allclose(v.deviatoric_aa(AA), ref, atol=1e-14)


@pytest.mark.parametrize(
    "model", MODELS, ids=lambda m: f"{type(m).__name__}-{type(m.eta).__name__}"
)
def test_tangent_matches_finite_differences(model: v.ViscosityModel) -> None:
    """Analytic tangent vs central differences of the stress (1e-6 relative, see module doc)."""
    rng = np.random.default_rng(7)
    for _ in range(3):
        D, AA = random_d(rng), random_aa(rng)
        C = model.tangent(D, AA)
        h = 1e-5 * np.abs(D).max()
        num = np.zeros_like(C)
        for k in range(3):
            for l in range(3):
                E = np.zeros((3, 3))
                E[k, l] += 0.5 * h
                E[l, k] += 0.5 * h
                num[..., k, l] = (model.stress(D + E, AA) - model.stress(D - E, AA)) / (2 * h)
        np.testing.assert_allclose(C, num, atol=1e-6 * np.abs(C).max())


def test_tangent_batched_equals_pointwise() -> None:
    rng = np.random.default_rng(8)
    D, AA = random_d(rng, (2, 3)), random_aa(rng, (2, 3))
    m = v.IISO(eta=v.Cross(), beta=99.0)
    C = m.tangent(D, AA)
    np.testing.assert_allclose(C[1, 2], m.tangent(D[1, 2], AA[1, 2]), rtol=1e-13)


def test_rest_state_is_defined() -> None:
    """At D = 0: kernel = 1/15 (direction mean for every AA), IISO tangent = secant."""
    rng = np.random.default_rng(9)
    AA = random_aa(rng)
    Z = np.zeros((3, 3))
    assert v.stretching_kernel(Z, AA) == pytest.approx(1 / 15)
    m = v.IISO(eta=2.0, beta=99.0)
    np.testing.assert_allclose(m.tangent(Z, AA), 2 * 2.0 * (1 + 2 * 99 / 15) * I4_DEV)
    np.testing.assert_array_equal(m.stress(Z, AA), 0.0)
    # the 1/15 claim: the kernel averaged over random deviatoric directions (Monte Carlo, 2 %)
    d = random_d(rng, (20000,))
    assert np.mean(v.stretching_kernel(d, AA)) == pytest.approx(1 / 15, rel=2e-2)


def test_viscosity_tensor_needs_d_when_required() -> None:
    with pytest.raises(ValueError, match="needs D"):
        v.IISO().viscosity_tensor(AA_ISO)
    with pytest.raises(ValueError, match="needs D"):
        v.Newtonian(eta=v.PowerLaw()).viscosity_tensor(None)
    np.testing.assert_allclose(v.Newtonian(eta=2.0).viscosity_tensor(None), 4.0 * I4_DEV)


def test_shear_thinning_laws() -> None:
    g = np.array([0.0, 1e-3, 1.0, 10.0])
    cy = v.CarreauYasuda(eta0=5.0, lam=1.0, n=0.5, a=2.0, eta_inf=0.0)
    np.testing.assert_allclose(cy(np.array([0.0, 1.0])), [5.0, 5.0 / np.sqrt(np.sqrt(2.0))])
    for law in (v.PowerLaw(K=2.0, n=0.4, gdot_min=1e-2), v.Cross(), cy):
        assert np.all(np.isfinite(law.gdot_deta(g)))
        x = np.array([0.3, 2.0])
        num = (law(x * (1 + 1e-6)) - law(x * (1 - 1e-6))) / (2e-6 * x)
        np.testing.assert_allclose(law.derivative(x), num, rtol=1e-6)
    with pytest.raises(ValueError, match="Cross.n"):
        v.Cross(n=1.5)


def test_legendre_hadamard_signs() -> None:
    """Normalized so that Newtonian = 1 exactly; tensorial >= 1 (V >= 2 eta Idev, beta >= 0);
    IISO at beta = 99 fails strong ellipticity: in-plane shear with fibres at pi/16 gives -9.2518
    (a scan; a 5-D search over D for e1^4 fibres reached -12.67). Tolerance 1e-3/1e-6: the
    minimization over n is converged far below that (dense sampling plus Nelder-Mead)."""
    rng = np.random.default_rng(10)
    D, AA = random_d(rng), random_aa(rng)
    assert v.legendre_hadamard_min(v.Newtonian(2.0), D, AA, n_dirs=200) == pytest.approx(1.0)
    for _ in range(3):
        D, AA = random_d(rng), random_aa(rng)
        assert v.legendre_hadamard_min(v.Tensorial(2.0, 99.0), D, AA, n_dirs=200) >= 1.0 - 1e-9
    D = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 0.0]])
    AA_rot = rotate4(AA_UD, rotation_matrix(np.pi / 16))
    assert v.legendre_hadamard_min(v.IISO(1.0, 99.0), D, AA_rot, n_dirs=300) == pytest.approx(
        -9.2518, abs=1e-3
    )
    # equibiaxial D (lubricated squeeze): elliptic for the paper's A = diag(0.81, 0.19, 0)
    # (value 2.155 with the exact two-direction AA), but not for fully aligned fibres (-7.25)
    e2 = np.array([0.0, 1.0, 0.0])
    AA_p = 0.81 * AA_UD + 0.19 * np.einsum("i,j,k,l->ijkl", e2, e2, e2, e2)
    Db = np.diag([1.0, 1.0, -2.0])
    m = v.IISO(1.0, 99.0)
    assert v.legendre_hadamard_min(m, Db, AA_p, n_dirs=300) == pytest.approx(2.155, abs=1e-6)
    assert v.legendre_hadamard_min(m, Db, AA_UD, n_dirs=300) == pytest.approx(-7.25, abs=1e-6)
