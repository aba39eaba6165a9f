"""The sticking plate contact (``plate_contact``, :mod:`fiberflow.fem.plate_contact`): where a
vertex that reaches the plate sticks, that stuck nodes move with the plate, that the force with
the contact's share balances the midplane's reaction, the checkpointed state, bad input."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("ngsolve")

from fiberflow.fem.material import ElementLaw, model_object  # noqa: E402
from fiberflow.fem.mesh import cylinder_mesh  # noqa: E402
from fiberflow.fem.nonlinear import NonlinearIteration  # noqa: E402
from fiberflow.fem.plate_contact import PlateContact  # noqa: E402
from fiberflow.fem.squeeze import simulate, squeeze_flow  # noqa: E402

ETA = 1e5


@pytest.fixture()
def contact():
    """A coarse symmetric no-slip Newtonian squeeze flow (half height 3 mm, layers at z = 0,
    1.5, 3) with its plate contact."""
    cm = cylinder_mesh(maxh=15.0, layers=2)
    law = ElementLaw(model_object("newtonian", ETA, None), "IBOF")
    flow = squeeze_flow(cm, law, bc="noslip", update=lambda A, L, ds: A,
                        nonlinear=NonlinearIteration(), eta_ref=ETA, friction=0.0)  # fmt: skip
    return PlateContact(flow, cm)


def _ring(pc: PlateContact, z: float) -> np.ndarray:
    """Positions in ``pc.side`` of the free side vertices at reference height ``z``."""
    return np.nonzero(np.isclose(pc.flow.xyz0[pc.side, 2], z))[0]


def _solve(pc: PlateContact, speed: float = 1.0) -> None:
    fl = pc.flow
    fl.S.set_viscosity(fl.law.secant(np.broadcast_to(np.eye(3) / 3, (fl.ne, 3, 3)).copy(), None))
    pc.set_speed(speed)
    fl.S.solve(speed)


def test_a_vertex_that_reaches_the_plate_sticks_where_its_path_met_it(contact):
    """Exact arithmetic: a side vertex at z = 1.5 moved by (0.4, 0.2, 1.4) in a step in which the
    top plate comes down from 3 to 2.7 mm meets it at theta = 1.5 / 1.7 of the step; it is put
    there in plan and at the plate's final height."""
    pc, fl = contact, contact.flow
    i = _ring(pc, 1.5)[0]
    v = pc.side[i]
    d = fl.disp.vec.FV().NumPy()
    n1 = len(d) // 3
    d0 = d.copy()
    d[[v, n1 + v, 2 * n1 + v]] += (0.4, 0.2, 1.4)
    pc.after_step(d0, 0.0, 0.6)  # travel 0.6 mm of h0 = 6: the half's plate 3 -> 2.7 mm
    theta = 1.5 / 1.7
    xyz = fl.vertex_positions(np.array([v]))[0]
    np.testing.assert_allclose(xyz[:2], fl.xyz0[v, :2] + theta * np.array([0.4, 0.2]),
                               rtol=0, atol=1e-14)  # fmt: skip
    assert xyz[2] == pytest.approx(2.7, abs=1e-14)
    assert pc.stuck[i] == 0 and np.count_nonzero(pc.stuck >= 0) == 1
    assert pc.first == pytest.approx(0.1)
    assert pc.chi[0].vec.FV().NumPy()[v] == 1.0
    # the next step moves it with the plate only: down to 2.4 mm, in place
    d0 = d.copy()
    d[[v, n1 + v, 2 * n1 + v]] += (0.3, -0.1, 0.05)  # what the penalty's velocity error does
    pc.after_step(d0, 0.6, 1.2)
    xyz2 = fl.vertex_positions(np.array([v]))[0]
    np.testing.assert_allclose(xyz2, [*xyz[:2], 2.4], rtol=0, atol=1e-14)


def test_full_height_vertices_stick_to_the_bottom_plate_too():
    """Full height (plates at 0 and 6 mm, layers at 0, 3, 6): a side vertex at z = 3 moved by
    (0.4, 0.2, -3.4) passes the bottom plate at theta = 3 / 3.4 of the step and sticks there, to
    the bottom plate (index 1); exact arithmetic."""
    cm = cylinder_mesh(maxh=15.0, layers=2, symmetric=False)
    law = ElementLaw(model_object("newtonian", ETA, None), "IBOF")
    flow = squeeze_flow(cm, law, bc="noslip", update=lambda A, L, ds: A,
                        nonlinear=NonlinearIteration(), eta_ref=ETA, friction=0.0)  # fmt: skip
    pc = PlateContact(flow, cm)
    assert [name for name, _ in pc.plates] == ["top", "bottom"]
    i = _ring(pc, 3.0)[0]
    v = pc.side[i]
    d = flow.disp.vec.FV().NumPy()
    n1 = len(d) // 3
    d0 = d.copy()
    d[[v, n1 + v, 2 * n1 + v]] += (0.4, 0.2, -3.4)
    pc.after_step(d0, 0.0, 0.6)
    xyz = flow.vertex_positions(np.array([v]))[0]
    np.testing.assert_allclose(xyz, [*(flow.xyz0[v, :2] + 3.0 / 3.4 * np.array([0.4, 0.2])), 0.0],
                               rtol=0, atol=1e-14)  # fmt: skip
    assert pc.stuck[i] == 1 and pc.chi[1].vec.FV().NumPy()[v] == 1.0
    assert pc.chi[0].vec.FV().NumPy()[v] == 0.0


def test_edges_between_stuck_vertices_lie_straight_on_the_plate(contact):
    """After placement the vertical edge bubble of every side edge between two vertices on the
    plate is zero (the edge is straight in z and lies in the plate plane)."""
    pc, fl = contact, contact.flow
    ring = _ring(pc, 1.5)
    d = fl.disp.vec.FV().NumPy()
    n1 = len(d) // 3
    d0 = d.copy()
    d[2 * n1 + pc.side[ring]] += 1.6  # the whole ring beyond the plate
    d[2 * n1 + fl.nv + pc.edges] += 0.01  # and bent edges
    pc.after_step(d0, 0.0, 0.6)
    on = np.zeros(fl.nv, dtype=bool)
    on[pc.side[ring]] = on[pc.on_plate[0]] = True
    both = on[pc.edge_vertices].all(axis=1)
    assert both.sum() > len(ring)  # ring edges and those up to the rim
    assert np.all(d[2 * n1 + fl.nv + pc.edges[both]] == 0.0)
    assert np.all(d[2 * n1 + fl.nv + pc.edges[~both]] == 0.01)


def test_stuck_nodes_move_with_the_plate_and_the_force_balances(contact):
    """With the ring below the rim stuck, the solve gives its vertices the plate's velocity
    (0, 0, -0.5) per unit drive speed to the penalty's accuracy: its error is the traction it
    carries over its stiffness: 3e-4 of the speed here (measured), where the mid-thickness ring
    moves the layer above it rigidly with the plate and holds back the layer below (so 1e-3).
    Equilibrium: the viscous stresses of a rigid translation vanish, so the top plate's force
    with the contact's share equals the midplane's reaction, to the direct solver's round-off
    (1e-8 relative); without the share (a fifth of the load here) it misses by that share."""
    from fiberflow.fem.probes import plate_force

    pc, fl = contact, contact.flow
    ring = _ring(pc, 1.5)
    pc.restore({"contact_stuck": np.where(np.isin(np.arange(len(pc.side)), ring), 0, -1),
                "contact_xy": pc.flow.xyz0[pc.side, :2], "contact_first": np.array(0.0)})
    _solve(pc)
    u = fl.vertex_velocities(pc.side[ring])
    np.testing.assert_allclose(u, np.broadcast_to([0.0, 0.0, -0.5], u.shape), rtol=0, atol=1e-3)
    share, top, mid = pc.force(), plate_force(fl, "top"), plate_force(fl, "mid")
    assert abs(share) > 0.05 * top  # the stuck ring carries a sizeable part of the load
    assert top + share == pytest.approx(-mid, rel=1e-8)
    assert abs(top + mid) > 0.05 * top


def test_contact_state_round_trips(contact):
    pc = contact
    ring = _ring(pc, 1.5)
    stuck = np.full(len(pc.side), -1)
    stuck[ring[:3]] = 0
    xy = np.arange(2.0 * len(pc.side)).reshape(-1, 2)
    pc.restore({"contact_stuck": stuck, "contact_xy": xy, "contact_first": np.array(0.05)})
    st = pc.state()
    np.testing.assert_array_equal(st["contact_stuck"], stuck)
    np.testing.assert_array_equal(st["contact_xy"], xy)
    assert float(st["contact_first"]) == 0.05
    chi = pc.chi[0].vec.FV().NumPy()
    assert np.all(chi[pc.side[ring[:3]]] == 1.0) and np.all(chi[pc.on_plate[0]] == 1.0)
    assert chi.sum() == 3 + len(pc.on_plate[0])
    pc.restore(pc.state() | {"contact_first": np.array(np.nan)})
    assert pc.first is None


def test_a_coarse_run_with_contact_equals_one_without_until_contact():
    """The coarse default no-slip mesh does not resolve the rolling rim: its free surface stays
    below the plate, nothing sticks, and the run equals the one without contact (the penalty is
    inactive: 1e-9 relative, the direct solver's round-off)."""
    kw = dict(model="newtonian", bc="noslip", compression=0.05, maxh=15.0, layers=2, n_steps=2)
    A0 = np.eye(3) / 3
    a, b = simulate(A0, **kw), simulate(A0, plate_contact=True, **kw)
    np.testing.assert_allclose(b.force, a.force, rtol=1e-9)
    assert np.all(b.contact_force == 0.0) and np.all(b.contact_area == 0.0)
    assert b.info["plate_contact"] is None and a.contact_force is None


@pytest.mark.parametrize(("kw", "match"), [
    (dict(bc="slip"), "needs bc = 'noslip'"),
    (dict(bc="noslip", mold={"shape": "circle", "diameter": 80.0}), "cannot be combined"),
])  # fmt: skip
def test_plate_contact_refuses_what_it_does_not_do(kw, match):
    with pytest.raises(ValueError, match=match):
        simulate(np.eye(3) / 3, model="newtonian", compression=0.02, maxh=15.0, layers=2,
                 n_steps=1, plate_contact=True, **kw)  # fmt: skip


class _Lowered(PlateContact):
    """A contact whose plane lies 1.45 mm below the top plate (of the half's 3 mm): the ring at
    mid-thickness, which moves down more slowly than the plate, reaches it in the second step of
    the run below, so that even the coarse mesh has a contact state to checkpoint."""

    def plate_heights(self, travel: float) -> list[float]:
        return [h - 1.45 for h in super().plate_heights(travel)]


def test_resumed_run_with_contact_is_bit_identical(tmp_path, monkeypatch):
    """A run interrupted after the contact began and resumed from its checkpoint equals the
    uninterrupted run bit for bit (the stuck set and positions are in the checkpoint)."""
    from test_fem_resume import interrupting

    import fiberflow.fem.squeeze as sq

    monkeypatch.setattr(sq, "PlateContact", _Lowered)
    run = dict(model="tensorial", bc="noslip", compression=0.1, maxh=15.0, layers=2, n_steps=4,
               plate_contact=True, progress=False)  # fmt: skip
    ref = simulate(sq.paper_A0(), out=tmp_path / "ref", **run)
    assert 0.0 < ref.info["plate_contact"] < 0.06 and ref.contact_area[-1] > 0.0
    with pytest.raises(KeyboardInterrupt):
        simulate(sq.paper_A0(), out=tmp_path / "cut", orientation_step=interrupting(6), **run)
    res = simulate(sq.paper_A0(), out=tmp_path / "cut", resume=True, **run)
    k = res.info["resumed_at_step"]
    assert 1 <= k < 4 and ref.compression[k] > ref.info["plate_contact"] - 1e-12  # contact made
    for f in ("force", "contact_force", "contact_area", "semi_axes", "A", "volume"):
        assert np.array_equal(getattr(res, f), getattr(ref, f), equal_nan=True), f
    assert res.info["plate_contact"] == ref.info["plate_contact"]


def test_cli_refuses_contact_on_slip_plates_and_summarizes(tmp_path, capsys):
    """Exit 2 with the reason and no traceback; the summary line of a run with contact."""
    from types import SimpleNamespace

    from fiberflow.cli import _contact_line, main

    case = tmp_path / "c.toml"
    case.write_text('[process]\nbc = "slip"\nplate_contact = true\ncompression = 0.02\n'
                    "[mesh]\nmaxh = 15.0\nlayers = 1\n[solver]\nn_steps = 1\n")  # fmt: skip
    assert main(["squeeze", str(case), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert "needs bc = 'noslip', got 'slip'" in err and "Traceback" not in err
    res = SimpleNamespace(info={"plate_contact": 0.09}, force=np.array([1860.0, 3390.85]),
                          contact_force=np.array([0.0, 85.52]),
                          contact_area=np.array([0.0, 77.128]))  # fmt: skip
    assert _contact_line(res) == ("plate contact: first stuck vertex at compression 0.0900; at "
                                  "the end the stuck free surface (77.13 mm^2) carries 85.52 N "
                                  "(2.52% of the force)")  # fmt: skip
    res.info["plate_contact"] = None
    assert _contact_line(res).startswith("plate contact: nothing stuck;")


def test_resume_refuses_a_checkpoint_without_the_contact(tmp_path, contact):
    """A run without contact resumed with it is refused (its parameters differ), and a
    checkpoint that lacks the contact state (an older version's) is refused by name."""
    run = dict(model="newtonian", bc="noslip", compression=0.02, maxh=15.0, layers=2, n_steps=1,
               progress=False, out=tmp_path)  # fmt: skip
    simulate(np.eye(3) / 3, **run)
    with pytest.raises(ValueError, match="other parameters.*plate_contact"):
        simulate(np.eye(3) / 3, plate_contact=True, resume=True, **run)
    with pytest.raises(ValueError, match="without plate_contact"):
        contact.restore({"step": np.array(1)})
