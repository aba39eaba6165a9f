"""Failure handling, checkpoints, resume and output files of the FE squeeze driver."""

from __future__ import annotations

import json

import numpy as np
import pytest

pytest.importorskip("ngsolve")

from fiberflow import orientation  # noqa: E402
from fiberflow.fem import (  # noqa: E402
    MeshDistortionError,
    NonFiniteError,
    NonlinearSolveError,
    paper_A0,
    simulate,
)
from fiberflow.fem.output import load_checkpoint  # noqa: E402

FAST = {"bc": "slip", "maxh": 15.0, "compression": 0.2, "n_steps": 4, "progress": False}


def test_huge_step_inverts_elements(tmp_path):
    with pytest.raises(MeshDistortionError, match=r"step 1: .*inverted or distorted") as e:
        simulate(paper_A0(), "tensorial", bc="noslip", maxh=15.0, layers=2, compression=0.9,
                 n_steps=1, progress=False, out=tmp_path)  # fmt: skip
    assert e.value.step == 1
    assert "last good state" in str(e.value)
    arrays, _ = load_checkpoint(tmp_path / "checkpoint.npz")
    assert int(arrays["step"]) == 0  # the last good state stays on disk


def test_nonlinear_not_converged():
    with pytest.raises(NonlinearSolveError, match="not converged in 1 solves"):
        simulate(paper_A0(), "iiso", max_nonlinear=1, **FAST)


def _nan_after_first(A, L, dt, *args, **kw):
    B = orientation.step(A, L, dt, *args, **kw)
    if dt > 0 and not np.allclose(L, 0.0) and _nan_after_first.calls >= 2:
        B = B * np.nan
    _nan_after_first.calls += 1
    return B


def test_nan_stops_run_and_resume_completes(tmp_path):
    ref = simulate(paper_A0(), "tensorial", **FAST)
    _nan_after_first.calls = 0
    with pytest.raises(NonFiniteError, match="non-finite"):
        simulate(paper_A0(), "tensorial", orientation_step=_nan_after_first, out=tmp_path, **FAST)
    arrays, _ = load_checkpoint(tmp_path / "checkpoint.npz")
    k = int(arrays["step"])
    assert 1 <= k < 4
    res = simulate(paper_A0(), "tensorial", out=tmp_path, resume=True, **FAST)
    assert res.info["resumed_at_step"] == k
    np.testing.assert_allclose(res.semi_axes, ref.semi_axes, rtol=1e-9)
    np.testing.assert_allclose(res.force, ref.force, rtol=1e-7)
    # outputs
    d = json.loads((tmp_path / "results.json").read_text())
    for key in ("compression", "force", "semi_axes_mid", "angle_mid", "volume", "semi_axes_top",
                "time", "iterations", "wall_time", "A", "outline_mid"):  # fmt: skip
        assert key in d
    assert np.array(d["semi_axes_mid"]).shape == (5, 2)
    assert d["complete"] is True
    pvd = tmp_path / "vtk" / "squeeze.pvd"
    assert pvd.exists() and "squeeze" in pvd.read_text()
    assert list((tmp_path / "vtk").glob("*.vtu"))


def test_resume_other_parameters_refused(tmp_path):
    simulate(paper_A0(), "tensorial", out=tmp_path, **FAST)
    with pytest.raises(ValueError, match="other parameters"):
        simulate(paper_A0(), "iiso", out=tmp_path, resume=True, **FAST)
