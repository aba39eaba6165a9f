"""Fast checks of the FE building blocks: mesh, Stokes solve, ellipse fit, files."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("ngsolve")

from fiberflow.fem import output  # noqa: E402
from fiberflow.fem.mesh import cylinder_mesh  # noqa: E402
from fiberflow.fem.squeeze import plate_conditions  # noqa: E402
from fiberflow.fem.stokes import StokesSolver  # noqa: E402
from fiberflow.tensors import I4_DEV, to_mandel4  # noqa: E402


def squeeze_solver(cm, bc="slip", eta_ref=1.0, **kw):
    """The squeeze's Stokes solver on ``cm`` (symmetric half: the top plate moves at half the
    drive speed), with the slip plates' null-mode friction ``1e-6 eta / height``."""
    kappa = 1e-6 * eta_ref / cm.height if bc == "slip" else 0.0
    return StokesSolver(cm.mesh, plate_conditions(cm, bc, kappa), eta_ref=eta_ref, **kw)


@pytest.mark.parametrize("kind", ["layered", "occ"])
def test_mesh_volume_normals_rings(kind):
    from ngsolve import CF, Integrate, specialcf, x, y, z

    cm = cylinder_mesh(6.0, 30.0, 10.0, kind=kind)
    m = cm.mesh
    assert set(m.GetBoundaries()) == {"top", "mid", "side"}
    vol = Integrate(CF(1.0), m)
    assert vol == pytest.approx(np.pi * 30**2 * 3.0, rel=0.02)
    n = specialcf.normal(3)
    # outer normals: int n.x ds = 3 V on the closed surface, split over the three parts
    top = Integrate(n * CF((x, y, z)), m, definedon=m.Boundaries("top"))
    assert top == pytest.approx(vol, rel=2e-3)
    assert Integrate(n * CF((x, y, z)), m, definedon=m.Boundaries("side")) == pytest.approx(
        2 * vol, rel=2e-3
    )
    for ring in cm.rings.values():
        xyz = np.array([m.vertices[int(i)].point for i in ring])
        assert np.allclose(np.hypot(xyz[:, 0], xyz[:, 1]), 30.0)


def _extents(cm) -> tuple[float, float]:
    """Median extent of the tetrahedra along the axis and along x."""
    xyz = np.array([v.point for v in cm.mesh.vertices])
    el = xyz[np.array([[v.nr for v in e.vertices] for e in cm.mesh.Elements()])]
    return float(np.median(np.ptp(el[:, :, 2], axis=1))), float(np.median(np.ptp(el[:, :, 0],
                                                                                   axis=1)))


def test_occ_layers_make_thin_tetrahedra():
    """``layers`` on an OCC mesh: tetrahedra ``height / layers`` thick and still ``maxh`` wide.
    Measured medians 0.41 / 2.6 mm (layers 6, maxh 3, half height 3 mm) against 3.0 / 1.7 mm
    isotropic; netgen's sizes are approximate, so the bounds are factors of 2 (the isotropic mesh
    is one element thick, which they exclude)."""
    from ngsolve import CF, Integrate

    thin = cylinder_mesh(6.0, 30.0, 3.0, kind="occ", layers=6)
    dz, dx = _extents(thin)
    assert thin.layers == 6
    assert 0.25 < dz < 1.0 and 1.5 < dx < 6.0
    iso = cylinder_mesh(6.0, 30.0, 3.0, kind="occ")
    assert iso.layers == 0 and _extents(iso)[0] > 1.5
    xyz = np.array([v.point for v in thin.mesh.vertices])
    assert xyz[:, 2].min() == 0.0 and xyz[:, 2].max() == pytest.approx(3.0, abs=1e-12)
    for ring in thin.rings.values():  # the rim circles, found by height after the scaling
        assert len(ring) > 50 and np.allclose(np.hypot(*xyz[ring, :2].T), 30.0)
    thin.mesh.Curve(2)  # onto the true (unstretched) cylinder: the volume to the P2 geometry error
    vol = Integrate(CF(1.0), thin.mesh)  # measured 6e-6 relative at maxh 6; stretched 10x off
    assert vol == pytest.approx(np.pi * 30**2 * 3.0, rel=1e-4)


def test_layers_through_thickness():
    assert cylinder_mesh(maxh=2.0).layers == 3  # 6 elements through the full 6 mm
    assert cylinder_mesh(maxh=2.0, symmetric=False).layers == 6


@pytest.mark.parametrize("solver", ["direct", "iterative"])
def test_newtonian_slip_exact(solver):
    """Lubricated Newtonian squeeze: u = epsdot (x/2, y/2, -z), p = eta epsdot (Trouton)."""
    from ngsolve import CF, Integrate, sqrt, x, y, z

    cm = cylinder_mesh(maxh=12.0)
    eta = 2.0
    S = squeeze_solver(cm, "slip", eta_ref=eta, solver=solver)
    S.set_viscosity(np.broadcast_to(to_mandel4(2 * eta * I4_DEV), (cm.mesh.ne, 6, 6)).copy())
    S.solve(3.0)  # drive speed 3: the top of the half moves down at 1.5 mm/s
    u, p = S.up.components
    ed = 1.5 / 3.0
    ex = CF((ed * x / 2, ed * y / 2, -ed * z))
    err = sqrt(Integrate((u - ex) ** 2, cm.mesh) / Integrate(ex**2, cm.mesh))
    assert err < 1e-5
    assert Integrate(p, cm.mesh) / Integrate(CF(1.0), cm.mesh) == pytest.approx(eta * ed, rel=1e-4)


def test_fit_ellipse_exact_and_circle():
    t = np.linspace(0, 2 * np.pi, 40, endpoint=False)
    a, b, th = 40.0, 25.0, -0.6
    R = np.array([[np.cos(th), -np.sin(th)], [np.sin(th), np.cos(th)]])
    xy = (R @ np.array([a * np.cos(t), b * np.sin(t)])).T + [1.0, 2.0]
    f = output.fit_ellipse(xy)
    assert f["method"] == "conic"
    assert np.allclose(f["semi_axes"], [a, b])
    assert f["angle"] == pytest.approx(th)
    area, c, _ = output.polygon_moments(output.order_by_angle(xy))
    assert c == pytest.approx([1.0, 2.0])
    assert area == pytest.approx(np.pi * a * b, rel=0.01)


def test_checkpoint_roundtrip(tmp_path):
    arrays = {"x": np.arange(5.0), "A": np.eye(3)}
    output.save_checkpoint(tmp_path / "c.npz", arrays, {"step": 3, "v": np.float64(1.5)})
    back, meta = output.load_checkpoint(tmp_path / "c.npz")
    assert meta == {"step": 3, "v": 1.5}
    assert np.array_equal(back["x"], arrays["x"])
    assert not list(tmp_path.glob("*.tmp"))
    output.atomic_write_json(tmp_path / "r.json", {"a": np.array([1.0, np.nan])})
    assert (tmp_path / "r.json").read_text().replace(" ", "").replace("\n", "") == (
        '{"a":[1.0,null]}'
    )


@pytest.mark.parametrize("bc", ["slip", "noslip"])
def test_block_operator_is_the_compound_matrix(bc):
    """The iterative solver applies ``[[A, B^T], [B, 0]]`` from the blocks; on a curved,
    deformed mesh with an anisotropic viscosity it must equal the assembled compound matrix to
    round-off (a quadrature-order mismatch showed up as 6e-5)."""
    from ngsolve import GridFunction

    cm = cylinder_mesh(maxh=15.0, layers=2)
    S = squeeze_solver(cm, bc, eta_ref=1e5, solver="iterative")
    rng = np.random.default_rng(0)
    Vm = to_mandel4(2e5 * I4_DEV) + 1e6 * np.diag(rng.random(6))
    S.set_viscosity(np.broadcast_to(Vm, (cm.mesh.ne, 6, 6)).copy())
    disp = GridFunction(S.V)
    disp.vec.FV().NumPy()[:] = 0.05 * rng.standard_normal(S.V.ndof)
    cm.mesh.SetDeformation(disp)
    try:
        S.a.Assemble()
        S.a_v.Assemble()
        S.b.Assemble()
        x = S.up.vec.CreateVector()
        x.FV().NumPy()[:] = rng.standard_normal(len(x))
        y_full = (S.a.mat * x).Evaluate().FV().NumPy()
        y_block = (S._operator() * x).Evaluate().FV().NumPy()
    finally:
        cm.mesh.UnsetDeformation()
    np.testing.assert_allclose(y_block, y_full, rtol=0, atol=1e-12 * np.abs(y_full).max())


def test_factor_choice_is_validated():
    from fiberflow.fem import pardiso

    cm = cylinder_mesh(maxh=15.0, layers=2)
    with pytest.raises(ValueError, match="factor must be"):
        squeeze_solver(cm, factor="lu")
    auto = squeeze_solver(cm, factor="auto").factor
    assert auto == ("pardiso" if pardiso.available() else "sparsecholesky")


def test_full_height_layered_mesh_is_mirror_symmetric():
    """The lower half of the layers uses the reflected prism split, so ``x3 -> h0 - x3`` maps the
    mesh's tetrahedra onto themselves (exactly: the levels are the same linspace)."""
    cm = cylinder_mesh(6.0, 30.0, 10.0, layers=4, symmetric=False)
    m = cm.mesh
    xyz = np.array([v.point for v in m.vertices])
    key = {tuple(np.round(p, 9)): i for i, p in enumerate(xyz)}
    image = np.array([key[tuple(np.round([p[0], p[1], 6.0 - p[2]], 9))] for p in xyz])
    tets = {frozenset(v.nr for v in el.vertices) for el in m.Elements()}
    assert {frozenset(image[list(t)]) for t in tets} == tets
    # the unmirrored rule is not symmetric, so this check can fail
    from fiberflow.fem.mesh import split_prisms

    plain = {frozenset(t) for t in split_prisms(np.array([[0, 1, 2]]), 2, 3)}
    mirror = {frozenset(int(i + 3 * (2 - 2 * (i // 3))) for i in t) for t in plain}
    assert mirror != plain


def test_full_height_run_equals_half_height():
    """A symmetric squeeze on the mirror-symmetric full-height mesh equals the half-height run with
    its symmetry plane: the discrete problem is symmetric, so its unique solution is, and only
    round-off separates the two (1e-9 relative; the unmirrored split differed by 0.9 % at 7 %)."""
    from fiberflow.fem.squeeze import paper_A0, simulate

    kw = dict(bc="noslip", compression=0.05, n_steps=3, maxh=10.0, progress=False)
    half = simulate(paper_A0(), "tensorial", layers=2, symmetric=True, **kw)
    full = simulate(paper_A0(), "tensorial", layers=4, symmetric=False, **kw)
    assert np.allclose(full.force, half.force, rtol=1e-9, atol=0)
    assert np.allclose(full.axis_ratio, half.axis_ratio, rtol=1e-9, atol=0)
