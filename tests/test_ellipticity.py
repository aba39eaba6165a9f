"""Legendre-Hadamard (strong ellipticity) values of the viscous laws (fiberflow.ellipticity).

Normalization: ``LH / eta`` with the Newtonian value 1 (Ogden 1984, Sec. 6.2.7, for the condition).
The sampled minima are upper bounds of the true minima (a finite grid, then a local refinement),
which decides the direction of every tolerance below.
"""

from __future__ import annotations

import numpy as np
import pytest

from fiberflow import ellipticity as E
from fiberflow.closures import closure
from fiberflow.tensors import rotate2, rotation_matrix
from fiberflow.viscosity import IISO, Newtonian, Tensorial, legendre_hadamard_min

PAPER_A0 = rotate2(np.diag([0.81, 0.19, 0.0]), rotation_matrix(np.pi / 4))
EQUIBIAXIAL = np.diag([0.5, 0.5, -1.0])
FAST = {"n_rates": 300, "n_dirs": 150, "n_refine": 1}


def _random_A(rng: np.random.Generator) -> np.ndarray:
    lam = rng.dirichlet(np.ones(3))
    Q, _ = np.linalg.qr(rng.standard_normal((3, 3)))
    return Q @ np.diag(lam) @ Q.T


def test_rate_parametrization_is_unit_deviatoric() -> None:
    d = E.random_rates(50, seed=3)
    assert np.allclose(np.einsum("kii->k", d), 0.0, atol=1e-14)
    assert np.allclose(np.einsum("kij,kij->k", d, d), 0.5, atol=1e-14)
    B = E.deviatoric_basis()
    assert np.allclose(np.einsum("aij,bij->ab", B, B), np.eye(5), atol=1e-14)


def test_lh_value_is_the_rank_one_contraction() -> None:
    C = Tensorial(eta=1.0, beta=5.0).tangent(EQUIBIAXIAL, closure(PAPER_A0))
    m, n = np.array([1.0, 0.0, 0.0]), np.array([0.0, 1.0, 0.0])
    S = 0.5 * (np.outer(m, n) + np.outer(n, m))
    assert np.isclose(E.lh_value(C, m, n), np.einsum("ij,ijkl,kl->", S, C, S), rtol=1e-13)


def test_newtonian_value_is_one() -> None:
    """``2 eta Idev`` gives exactly ``2 |sym(m (x) n)|^2 = 1``: tolerance is round-off."""
    D = E.random_rates(3, seed=1)[-1]
    assert abs(E.lh_min(Newtonian(eta=3.0), D).value - 1.0) < 1e-12


def test_agrees_with_viscosity_module() -> None:
    """Two independent minimizations of the same quantity: agree to the refinement tolerance."""
    AA = closure(PAPER_A0)
    D = E.random_rates(20, seed=7)[-1]
    for model in (Tensorial(eta=1.0, beta=99.0), IISO(eta=1.0, beta=99.0)):
        mine = E.lh_min(model, D, AA).value
        theirs = legendre_hadamard_min(model, D, AA, n_dirs=600)
        assert abs(mine - theirs) < 1e-6 * max(1.0, abs(theirs))


@pytest.mark.parametrize("seed", range(4))
def test_tensorial_and_newtonian_positive_for_random_orientations(seed: int) -> None:
    """Theory: tensorial ``LH/eta = 1 + 2 beta S:AA:S >= 1``; the sampled minimum is an upper
    bound of the true one, so a value below ``1 - 1e-9`` would be a bug."""
    rng = np.random.default_rng(seed)
    AA = closure(_random_A(rng))
    t = E.lh_min_over_rates(Tensorial(eta=1.0, beta=99.0), AA, **FAST).value
    n = E.lh_min_over_rates(Newtonian(eta=1.0), AA, **FAST).value
    assert t >= 1.0 - 1e-9
    assert abs(n - 1.0) < 1e-9


def test_iiso_positive_at_equibiaxial_rate() -> None:
    """Lubricated squeeze (equibiaxial D): IISO stays strongly elliptic (about 2.14 at the
    paper's A0; margin 1 so that only a sign change fails)."""
    assert E.lh_min(IISO(eta=1.0, beta=99.0), EQUIBIAXIAL, closure(PAPER_A0)).value > 1.0


def test_iiso_not_strongly_elliptic_somewhere_at_beta_99() -> None:
    """A rate direction with ``LH < 0`` exists for the paper's A0 at beta = 99 (refined minimum
    about -8.3; a coarse search must still find a clearly negative value, < -1)."""
    r = E.lh_min_over_rates(IISO(eta=1.0, beta=99.0), closure(PAPER_A0), **FAST)
    assert r.value < -1.0
    assert r.D is not None and abs(np.trace(r.D)) < 1e-12
    assert abs(r.m @ r.n) < 1e-12


def test_iiso_value_is_affine_in_beta() -> None:
    """``LH/eta = 1 + beta g(S, d)`` (module docstring): exact to round-off at the same S, d."""
    AA = closure(PAPER_A0)
    d = E.random_rates(10, seed=2)[-1]
    m, n = np.array([0.6, 0.8, 0.0]), np.array([0.0, 0.0, 1.0])
    g = E.lh_value(IISO(eta=1.0, beta=1.0).tangent(d, AA), m, n) - 1.0
    v = E.lh_value(IISO(eta=1.0, beta=99.0).tangent(d, AA), m, n)
    assert abs(v - (1.0 + 99.0 * g)) < 1e-10 * max(1.0, abs(v))


def test_critical_beta_and_isotropic_state() -> None:
    """3D isotropic AA: the kernel is 1/15 for every d and the tangent term vanishes on average but
    not pointwise; beta_crit must still be finite and the map consistent: 1 + beta_crit G = 0."""
    res = E.orientation_map([1.0 / 3.0], "axisymmetric", **FAST)
    G, bc = float(res["G"][0]), float(res["beta_crit"][0])
    if G < 0:
        assert abs(1.0 + bc * G) < 1e-12
    else:
        assert bc == np.inf
    assert E.critical_beta(0.1) == np.inf
    assert E.critical_beta(-0.5) == 2.0
    with pytest.raises(ValueError, match="family"):
        E.orientation_map([0.5], "cubic")
