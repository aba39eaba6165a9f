"""No-slip IISO on refined meshes: does the force converge, and does a regularization length fix it?

The paper's no-slip IISO case (examples/noslip_iiso.toml: beta = 99, ``A0`` with principal values
(0.81, 0.19, 0) at 45 degrees, IBOF, h0 = 6 mm, D = 60 mm, half-height mesh) at the start of the
compression, on a mesh sequence refined in plane (``maxh``) and through the half thickness
(``layers``), for

* the tensorial law (the baseline: linear, strongly elliptic for every ``D``),
* the local IISO law (paper eqs. 7-8), solved from two starting rates (the isotropic solution and
  the tensorial one) to expose several discrete solutions,
* IISO with the nonlocal rate average of :mod:`fiberflow.fem.smoothing` (``iiso_length = l``).

Per run: the plate force (N), the nonlinear solves, and statistics of ``eta_iiso / eta`` per
element: the volume-weighted coefficient of variation, the mean face jump ``|ln eta_K - ln eta_J|``
over interior faces (a smooth field has jumps ``O(h)``, a mesh-scale pattern ``O(1)``), and the
high-frequency fraction ``|eta - S eta| / |eta - mean eta|`` (``S``: one pass of the face-neighbour
average; ``-> 0`` for a resolved field). And the strong-ellipticity value ``min LH / eta`` of the
local IISO tangent at each element's rate and orientation
(:func:`fiberflow.ellipticity.lh_min_batch`) with the volume fraction where it is negative, and
the same statistics restricted to elements that lose ellipticity and to those that keep it.

``--transient`` adds the force at 7 % and 14 % compression (``fiberflow.fem.simulate``, 4 steps of
3.5 %, no ramp: the time-step error is the same on every mesh and cancels in the mesh study).

Writes ``summary.json``, ``table.csv`` and the figures (force against mesh size, ``eta_iiso``
and ``LH`` slices on two meshes) into ``--out``. The tensorial law is the baseline of the same
run (ratios IISO / tensorial in the table). Example (about 25 min on 2 cores)::

    nice python benchmarks/iiso_noslip_convergence.py --out results/iiso_conv --transient
"""

from __future__ import annotations

import argparse
import json
import math
import time
from pathlib import Path
from typing import Any

import numpy as np

from fiberflow.closures import closure_name
from fiberflow.ellipticity import lh_min_batch
from fiberflow.fem import probes
from fiberflow.fem import squeeze as _sq
from fiberflow.fem.errors import SimulationError
from fiberflow.fem.material import ElementLaw, model_object, reference_viscosity
from fiberflow.fem.mesh import cylinder_mesh
from fiberflow.fem.nonlinear import NonlinearIteration
from fiberflow.fem.smoothing import flow_rate_filter
from fiberflow.orientation import paper_A0
from fiberflow.verify.estimate import estimate_convergence

H0, R0, BETA, ETA, SPEED = 6.0, 30.0, 99.0, 1.0e5, 1.0
EQUIBIAXIAL = np.diag([0.5, 0.5, -1.0])
#: (maxh mm, layers through the half thickness): refined in plane and through the thickness.
MESHES = ((6.0, 2), (4.0, 3), (3.0, 4), (2.4, 5), (2.0, 6))
#: Refinement in one direction only: through the thickness at maxh 6, in plane at 3 layers.
SWEEPS = {"uniform": MESHES,
          "layers": ((6.0, 1), (6.0, 2), (6.0, 3), (6.0, 4), (6.0, 6), (6.0, 8)),
          "inplane": ((8.0, 3), (6.0, 3), (4.0, 3), (3.0, 3), (2.0, 3))}
LENGTHS = (1.0, 2.0)


def _A0() -> np.ndarray:
    return np.asarray(paper_A0(), dtype=float)


# ------------------------------------------------------------------------- one initial solve
def initial_solve(model: str, maxh: float, layers: int, *, length: float | None = None,
                  guess: str = "isotropic", solver: str = "direct", tol: float = 1e-6,
                  method: str | None = None, D_guess: np.ndarray | None = None
                  ) -> dict[str, Any]:  # fmt: skip
    """Force and element fields of the undeformed sample at plate speed ``SPEED``."""
    t0 = time.perf_counter()
    vm = model_object(model, ETA, BETA)
    cm = cylinder_mesh(H0, R0, maxh, layers=layers, symmetric=True)
    if method is None:
        method = "anderson" if length is not None or solver != "direct" else "auto"
    it = NonlinearIteration(method, tol, 80, 2)
    flow = _sq.squeeze_flow(cm, ElementLaw(vm, closure_name("IBOF")), bc="noslip",
                            update=lambda A, L, ds: A, nonlinear=it,
                            eta_ref=reference_viscosity(vm, EQUIBIAXIAL * SPEED / H0),
                            friction=1e-6, graddiv=100.0, solver=solver,
                            tol=1e-10)  # fmt: skip
    if length is not None:
        flow.law.rate_filter = flow_rate_filter(flow, length, mirror=True)
    A = np.broadcast_to(_A0(), (flow.ne, 3, 3)).copy()
    solves, D = flow.solve(A, SPEED, None if guess == "isotropic" else D_guess, 0)
    force = probes.plate_force(flow, "top")
    return {"model": model, "maxh": maxh, "layers": layers, "length": length, "guess": guess,
            "force": float(force), "solves": int(solves), "ne": int(flow.ne),
            "ndof": int(flow.S.ndof), "seconds": time.perf_counter() - t0,
            "D": D, "A": A, "x": flow.element_centroids(), "vol": flow.element_volumes(),
            "eta": flow.law.scalar_viscosity(A, D) / ETA, "faces": interior_faces(flow.mesh),
            "neighbours": (flow.law.rate_filter.average.neighbours()
                           if length is not None else 1.0)}  # fmt: skip


def interior_faces(mesh: Any) -> np.ndarray:
    """Pairs (nf, 2) of elements that share a face (tetrahedra)."""
    from ngsolve import VOL

    el = np.array([[v.nr for v in e.vertices] for e in mesh.Elements(VOL)], dtype=np.int64)
    tri = np.sort(np.concatenate([el[:, [1, 2, 3]], el[:, [0, 2, 3]], el[:, [0, 1, 3]],
                                  el[:, [0, 1, 2]]]), axis=1)  # fmt: skip
    owner = np.tile(np.arange(len(el)), 4)
    _, inv, cnt = np.unique(tri, axis=0, return_inverse=True, return_counts=True)
    inv = inv.ravel()
    shared = cnt[inv] == 2
    order = np.argsort(inv[shared], kind="stable")
    pairs = owner[shared][order].reshape(-1, 2)
    return pairs


# ------------------------------------------------------------------------------ statistics
def eta_statistics(eta: np.ndarray, vol: np.ndarray, faces: np.ndarray,
                   mask: np.ndarray | None = None) -> dict[str, float]:  # fmt: skip
    """Spread and oscillation measures of the element field ``eta`` (module docstring)."""
    m = np.ones(len(eta), bool) if mask is None else mask
    if not np.any(m):
        return {"cov": math.nan, "jump": math.nan, "hf": math.nan, "fraction": 0.0}
    w = vol[m] / vol[m].sum()
    mean = float(np.sum(w * eta[m]))
    cov = float(np.sqrt(np.sum(w * (eta[m] - mean) ** 2)) / mean)
    le = np.log(eta)
    fm = m[faces[:, 0]] | m[faces[:, 1]]
    jump = float(np.mean(np.abs(le[faces[fm, 0]] - le[faces[fm, 1]]))) if np.any(fm) else math.nan
    # one pass of the face-neighbour average
    s = np.zeros(len(eta))
    n = np.zeros(len(eta))
    np.add.at(s, faces[:, 0], eta[faces[:, 1]])
    np.add.at(s, faces[:, 1], eta[faces[:, 0]])
    np.add.at(n, faces.ravel(), 1.0)
    smooth = np.where(n > 0, s / np.maximum(n, 1), eta)
    dev = np.sqrt(np.sum(w * (eta[m] - mean) ** 2))
    hf = float(np.sqrt(np.sum(w * (eta[m] - smooth[m]) ** 2)) / dev) if dev > 0 else 0.0
    return {"cov": cov, "jump": jump, "hf": hf, "fraction": float(vol[m].sum() / vol.sum())}


def element_lh(D: np.ndarray, A: np.ndarray, chunk: int = 2000) -> np.ndarray:
    """``min_{m perp n} LH / eta`` of the local IISO tangent per element (150 normals)."""
    from fiberflow.closures import closure
    from fiberflow.viscosity import IISO

    law = IISO(eta=1.0, beta=BETA)
    out = np.empty(len(D))
    for i in range(0, len(D), chunk):
        s = slice(i, i + chunk)
        C = law.tangent(D[s], closure(A[s], "IBOF", validate=False))
        out[s] = lh_min_batch(C, n_dirs=150)[0]
    return out


def summarize(r: dict[str, Any]) -> dict[str, Any]:
    out = {k: r[k] for k in ("model", "maxh", "layers", "length", "guess", "force", "solves",
                             "ne", "ndof", "seconds", "neighbours")}  # fmt: skip
    out["h"] = (r["maxh"] ** 2 * (H0 / 2) / r["layers"]) ** (1 / 3)
    if r["model"] == "iiso":
        lh = element_lh(r["D"], r["A"])
        r["lh"] = lh
        out["eta"] = eta_statistics(r["eta"], r["vol"], r["faces"])
        out["lh_min"] = float(lh.min())
        out["lh_negative_fraction"] = float(r["vol"][lh < 0].sum() / r["vol"].sum())
        out["eta_where_lh_negative"] = eta_statistics(r["eta"], r["vol"], r["faces"], lh < 0)
        out["eta_where_lh_positive"] = eta_statistics(r["eta"], r["vol"], r["faces"], lh >= 0)
    return out


# ---------------------------------------------------------------------------- transient runs
def transient(maxh: float, layers: int, length: float | None, model: str = "iiso",
              solver: str = "direct") -> dict[str, Any]:  # fmt: skip
    """Force at 0, 7 and 14 % compression (4 steps, no ramp)."""
    from fiberflow.fem import simulate

    t0 = time.perf_counter()
    kw: dict[str, Any] = {"iiso_length": length} if length is not None else {}
    r = simulate(_A0(), model, beta=BETA, eta=ETA, bc="noslip", compression=0.14, n_steps=4,
                 ramp=0.0, maxh=maxh, layers=layers, symmetric=True, solver=solver,
                 progress=False, **kw)  # fmt: skip
    c = np.asarray(r.compression)
    f = np.asarray(r.force)
    at = {p: float(np.interp(p / 100, c, f)) for p in (7, 14)}
    ab = np.asarray(r.semi_axes)[-1]
    return {"model": model, "maxh": maxh, "layers": layers, "length": length,
            "force_0": float(r.force_full_speed[0]), "force_7": at[7], "force_14": at[14],
            "axis_ratio_14": float(ab[0] / ab[1]), "seconds": time.perf_counter() - t0}


# ---------------------------------------------------------------------------------- figures
def plot_force(rows: list[dict[str, Any]], out: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(5.2, 3.6))
    series: dict[str, list[tuple[float, float]]] = {}
    for r in rows:
        key = (r["model"] if r["length"] is None else f"iiso, l = {r['length']:g} mm")
        if r["model"] == "iiso" and r["length"] is None:
            key = f"iiso (start: {r['guess']})"
        series.setdefault(key, []).append((r["h"], r["force"]))
    for i, (k, pts) in enumerate(sorted(series.items())):
        h, f = np.array(sorted(pts)).T
        ax.plot(h, f, "o-" if "start" not in k else "s--", color=f"C{i}", label=k)
    ax.set_xscale("log")
    ax.invert_xaxis()
    ax.set_xlabel("mesh size h = (maxh^2 dz)^(1/3) (mm)")
    ax.set_ylabel("initial force (N)")
    ax.set_title("no-slip squeeze, initial force against refinement")
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(out / "force_vs_h.png", dpi=110)
    plt.close(fig)


def plot_slices(runs: list[dict[str, Any]], out: Path, name: str) -> None:
    """``eta_iiso / eta`` and ``LH / eta`` on the slice ``|y| < maxh/2`` (x against z), and
    ``eta_iiso / eta`` of the element layer at the plate (plan view)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.colors import TwoSlopeNorm

    fig, axes = plt.subplots(len(runs), 3, figsize=(13, 2.6 * len(runs) + 0.4), squeeze=False,
                             gridspec_kw={"width_ratios": [2.2, 2.2, 1]})  # fmt: skip
    for row, r in zip(axes, runs, strict=True):
        sel = (np.abs(r["x"][:, 1]) < 0.5 * r["maxh"]) & (r["x"][:, 0] > 0)
        x, z = r["x"][sel, 0], r["x"][sel, 2]
        lab = f"maxh {r['maxh']:g}, {r['layers']} layers" + (
            f", l = {r['length']:g} mm" if r["length"] is not None else "")
        s1 = row[0].scatter(x, z, c=r["eta"][sel], s=14, marker="s", cmap="viridis",
                            vmin=1.0, vmax=float(np.percentile(r["eta"], 99)))  # fmt: skip
        row[0].set_title(f"eta_iiso / eta ({lab})", fontsize=8)
        lh = r["lh"][sel]
        s2 = row[1].scatter(x, z, c=lh, s=14, marker="s", cmap="RdBu",
                            norm=TwoSlopeNorm(0.0, min(lh.min(), -1.0), max(lh.max(), 1.0)))
        row[1].set_title(f"min LH / eta, local IISO tangent ({lab})", fontsize=8)
        for ax, sc in ((row[0], s1), (row[1], s2)):
            ax.set_xlim(0, R0)
            ax.set_ylim(0, H0 / 2)
            ax.set_aspect(3.0)
            ax.set_xlabel("x (mm), slice |y| < maxh/2", fontsize=7)
            ax.set_ylabel("z (mm)", fontsize=7)
            ax.tick_params(labelsize=6)
            fig.colorbar(sc, ax=ax, shrink=0.8).ax.tick_params(labelsize=6)
        top = r["x"][:, 2] > (H0 / 2) * (1.0 - 1.0 / r["layers"])  # the plate's element layer
        sc = row[2].scatter(r["x"][top, 0], r["x"][top, 1], c=r["eta"][top], s=4, cmap="viridis")
        row[2].set_aspect(1.0)
        row[2].set_title("eta_iiso / eta, layer at the plate (plan)", fontsize=8)
        row[2].tick_params(labelsize=6)
        fig.colorbar(sc, ax=row[2], shrink=0.8).ax.tick_params(labelsize=6)
    fig.tight_layout()
    fig.savefig(out / name, dpi=110)
    plt.close(fig)


# ------------------------------------------------------------------------------------ main
def _tag(model: str, maxh: float, layers: int, length: float | None, guess: str) -> str:
    return f"{model}_m{maxh:g}_L{layers}_l{length if length is not None else 0:g}_{guess}"


def _record(out: Path, r: dict[str, Any], row: dict[str, Any]) -> None:
    """Append the run's row to ``rows.jsonl`` and its element fields to ``fields/<tag>.npz``."""
    tag = _tag(row["model"], row["maxh"], row["layers"], row["length"], row["guess"])
    if "x" in r:
        (out / "fields").mkdir(exist_ok=True)
        np.savez_compressed(out / "fields" / f"{tag}.npz", x=r["x"], eta=r["eta"],
                            lh=r.get("lh", np.zeros(0)), vol=r["vol"])  # fmt: skip
    with open(out / "rows.jsonl", "a", encoding="utf-8") as f:
        f.write(json.dumps(row | {"tag": tag}, default=float) + "\n")


def _done(out: Path) -> dict[str, dict[str, Any]]:
    path = out / "rows.jsonl"
    if not path.exists():
        return {}
    rows = [json.loads(line) for line in path.read_text().splitlines() if line.strip()]
    return {r["tag"]: r for r in rows}


def run_sweep(out: Path, meshes: tuple[tuple[float, int], ...], lengths: list[float],
              guesses: bool, iterative_from: int) -> None:  # fmt: skip
    """The initial solves on ``meshes`` (resumed: a run in ``rows.jsonl`` is not redone)."""
    for k, (maxh, layers) in enumerate(meshes):
        done = _done(out)
        solver = "iterative" if k >= iterative_from else "direct"
        jobs: list[dict[str, Any]] = [{}] + [{"length": ell} for ell in lengths]
        if guesses:
            jobs.insert(1, {"guess": "tensorial"})
        todo = [j for j in jobs if _tag("iiso", maxh, layers, j.get("length"),
                                        j.get("guess", "isotropic")) not in done]  # fmt: skip
        ttag = _tag("tensorial", maxh, layers, None, "isotropic")
        if not todo and ttag in done:
            continue
        tens = initial_solve("tensorial", maxh, layers, solver=solver)
        if ttag not in done:
            _record(out, tens, summarize(tens))
        for job in todo:
            if job.get("guess") == "tensorial":
                job = job | {"D_guess": tens["D"]}
            try:
                r = initial_solve("iiso", maxh, layers, solver=solver, **job)
            except SimulationError as e:  # an unconverged iteration is a result of the study
                row = {"model": "iiso", "maxh": maxh, "layers": layers,
                       "length": job.get("length"), "guess": job.get("guess", "isotropic"),
                       "force": math.nan, "error": str(e)}  # fmt: skip
                _record(out, {}, row)
                print(json.dumps(row), flush=True)
                continue
            row = summarize(r) | {"ratio_to_tensorial": r["force"] / tens["force"],
                                  "solver": solver}  # fmt: skip
            _record(out, r, row)
            print(json.dumps({q: row[q] for q in ("model", "maxh", "layers", "length", "guess",
                                                  "force", "solves", "ne", "seconds")}),
                  flush=True)  # fmt: skip


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", required=True)
    p.add_argument("--sweep", choices=sorted(SWEEPS), default="uniform",
                   help="mesh sequence: uniform refinement, or layers / in-plane only")
    p.add_argument("--levels", type=int, default=None, help="the first meshes of the sweep")
    p.add_argument("--lengths", type=float, nargs="*", default=list(LENGTHS))
    p.add_argument("--no-guesses", action="store_true",
                   help="leave out the IISO solve started from the tensorial rates")
    p.add_argument("--iterative-from", type=int, default=4,
                   help="first level solved with the iterative solver (MinRes + PARDISO)")
    p.add_argument("--transient", action="store_true", help="also the force at 7 and 14 %%")
    p.add_argument("--transient-levels", type=int, default=3)
    p.add_argument("--report-only", action="store_true", help="tables and figures of the runs")
    a = p.parse_args(argv)
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    meshes = SWEEPS[a.sweep][: a.levels]
    if not a.report_only:
        run_sweep(out, meshes, a.lengths, not a.no_guesses, a.iterative_from)
    if a.transient and not a.report_only:
        done = {r.get("tag") for r in _transient_rows(out)}
        for maxh, layers in meshes[: a.transient_levels]:
            for model, ell in [("tensorial", None), ("iiso", None)] + [("iiso", x)
                                                                      for x in a.lengths]:
                tag = _tag(model, maxh, layers, ell, "transient")
                if tag in done:
                    continue
                try:
                    row = transient(maxh, layers, ell, model=model)
                except SimulationError as e:
                    row = {"model": model, "maxh": maxh, "layers": layers, "length": ell,
                           "error": str(e)}  # fmt: skip
                with open(out / "transient.jsonl", "a", encoding="utf-8") as f:
                    f.write(json.dumps(row | {"tag": tag}) + "\n")
                print(json.dumps(row), flush=True)
    report(out)


def _transient_rows(out: Path) -> list[dict[str, Any]]:
    path = out / "transient.jsonl"
    if not path.exists():
        return []
    return [json.loads(line) for line in path.read_text().splitlines() if line.strip()]


def layer_profile(x: np.ndarray, eta: np.ndarray, vol: np.ndarray,
                  layers: int) -> tuple[np.ndarray, np.ndarray]:  # fmt: skip
    """Volume-weighted mean of ``eta`` per element layer (layer centres z, means)."""
    dz = (H0 / 2) / layers
    k = np.clip((x[:, 2] / dz).astype(int), 0, layers - 1)
    mean = np.bincount(k, vol * eta, layers) / np.bincount(k, vol, layers)
    return (np.arange(layers) + 0.5) * dz, mean


def plot_profiles(out: Path, rows: list[dict[str, Any]]) -> dict[str, Any]:
    """Per element layer against z, every mesh, per length: the mean ``eta_iiso`` (top row) and
    the volume fraction where the local IISO tangent is not strongly elliptic (bottom row).
    Returns the profiles and their largest layer-to-layer jump of ``ln eta``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    lengths = sorted({r["length"] for r in rows if r["model"] == "iiso"},
                     key=lambda v: -1 if v is None else v)  # fmt: skip
    fig, axes = plt.subplots(2, len(lengths), figsize=(3.3 * len(lengths), 5.6), squeeze=False)
    prof: dict[str, Any] = {}
    for col, ell in enumerate(lengths):
        for r in sorted((r for r in rows if r["model"] == "iiso" and r["length"] == ell
                         and r["guess"] == "isotropic"), key=lambda r: -r["h"]):  # fmt: skip
            f = out / "fields" / f"{r['tag']}.npz"
            if not f.exists():
                continue
            z = np.load(f)
            zc, m = layer_profile(z["x"], z["eta"], z["vol"], r["layers"])
            _, neg = layer_profile(z["x"], (z["lh"] < 0).astype(float), z["vol"], r["layers"])
            jump = float(np.max(np.abs(np.diff(np.log(m))))) if len(m) > 1 else 0.0
            prof[r["tag"]] = {"z": zc.tolist(), "eta": m.tolist(), "lh_negative": neg.tolist(),
                              "max_layer_jump": jump}  # fmt: skip
            dz = (H0 / 2) / r["layers"]
            edges = np.arange(r["layers"] + 1) * dz
            zz = np.column_stack([edges[:-1], edges[1:]]).ravel()
            lab = f"maxh {r['maxh']:g}, {r['layers']} layers"
            axes[0, col].plot(np.repeat(m, 2), zz, "-", label=lab)
            axes[1, col].plot(np.repeat(neg, 2), zz, "-", label=lab)
        axes[0, col].set_title("local IISO" if ell is None else f"IISO, l = {ell:g} mm",
                               fontsize=9)  # fmt: skip
        axes[0, col].set_xlabel("layer mean eta_iiso / eta", fontsize=8)
        axes[1, col].set_xlabel("volume fraction with LH < 0", fontsize=8)
        for ax in axes[:, col]:
            ax.set_ylabel("z (mm; plate at 3)", fontsize=8)
            ax.set_ylim(0, H0 / 2)
            ax.tick_params(labelsize=7)
            ax.legend(fontsize=6)
    fig.tight_layout()
    fig.savefig(out / "eta_profile.png", dpi=100)
    plt.close(fig)
    return prof


def report(out: Path) -> None:
    """``summary.json``, ``table.csv`` and the figures from the recorded runs."""
    rows = list(_done(out).values())
    failed = [r for r in rows if not math.isfinite(r["force"])]
    study = {"initial": rows, "estimates": estimates(rows), "failed": failed,
             "transient": _transient_rows(out)}
    (out / "summary.json").write_text(json.dumps(study, indent=1, default=float))
    write_table(rows, out / "table.csv")
    ok = [r for r in rows if math.isfinite(r["force"])]
    plot_force(ok, out)
    study["profiles"] = plot_profiles(out, ok)
    (out / "summary.json").write_text(json.dumps(study, indent=1, default=float))
    text = markdown(ok, study) + "".join(
        f"\nnot converged: {r['model']} maxh {r['maxh']:g}, {r['layers']} layers, l = "
        f"{r['length']}: {r['error'][:150]}\n" for r in failed)  # fmt: skip
    (out / "table.md").write_text(text)
    print(text)
    iiso = sorted({(r["maxh"], r["layers"]) for r in ok if r["model"] == "iiso"},
                  key=lambda m: -m[0] ** 2 / m[1])  # fmt: skip
    if len(iiso) < 2:
        return
    pick = [iiso[min(1, len(iiso) - 2)], iiso[-1]]  # the second coarsest and the finest
    for ell in sorted({r["length"] for r in ok if r["model"] == "iiso"},
                      key=lambda v: -1 if v is None else v):  # fmt: skip
        runs = []
        for maxh, layers in pick:
            f = out / "fields" / f"{_tag('iiso', maxh, layers, ell, 'isotropic')}.npz"
            if f.exists():
                z = np.load(f)
                runs.append({"x": z["x"], "eta": z["eta"], "lh": z["lh"], "maxh": maxh,
                             "layers": layers, "length": ell})  # fmt: skip
        if runs:
            plot_slices(runs, out, "slices_local.png" if ell is None else f"slices_l{ell:g}.png")


def estimates(rows: list[dict[str, Any]]) -> dict[str, Any]:
    """Grid-convergence estimates (:func:`fiberflow.verify.estimate.estimate_convergence`) of the
    initial force per law (the isotropic start for IISO)."""
    out = {}
    for key in {(r["model"], r["length"]) for r in rows}:
        sel = [r for r in rows if (r["model"], r["length"]) == key and r["guess"] == "isotropic"
               and math.isfinite(r["force"])]  # an unconverged run has no force
        if len(sel) >= 3:
            e = estimate_convergence([r["h"] for r in sel], [r["force"] for r in sel])
            out[f"{key[0]}" + ("" if key[1] is None else f"_l{key[1]:g}")] = e.to_dict() | {
                "reason": e.reason}
    return out


def markdown(rows: list[dict[str, Any]], study: dict[str, Any]) -> str:
    """The tables of the note: initial force per law and mesh, the layer measures, the
    estimates, and the transient forces."""
    prof = study["profiles"]
    tens = {(r["maxh"], r["layers"]): r["force"] for r in rows if r["model"] == "tensorial"}
    lines = ["| law | maxh | layers | elements | h (mm) | force (N) | / tensorial | solves | "
             "max layer jump of ln eta | LH<0 volume | HF fraction |",
             "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|"]  # fmt: skip
    for r in sorted(rows, key=lambda r: (r["model"], r["length"] or 0, r["guess"], -r["h"])):
        law = r["model"] + ("" if r["length"] is None else f", l = {r['length']:g} mm")
        law += "" if r["guess"] == "isotropic" else f" (start: {r['guess']})"
        p = prof.get(r.get("tag"), {})
        t = tens.get((r["maxh"], r["layers"]))
        lines.append(
            f"| {law} | {r['maxh']:g} | {r['layers']} | {r['ne']} | {r['h']:.2f} | "
            f"{r['force']:.0f} | {r['force'] / t if t else math.nan:.3f} | {r['solves']} | "
            f"{p.get('max_layer_jump', math.nan):.2f} | "
            f"{r.get('lh_negative_fraction', math.nan):.2f} | "
            f"{r.get('eta', {}).get('hf', math.nan):.2f} |")  # fmt: skip
    lines += ["", "| law | forces (coarse to fine) | order | estimate | error bar | converged |",
              "|---|---|---:|---:|---:|---|"]  # fmt: skip
    for k, e in sorted(study["estimates"].items()):
        vals = ", ".join(f"{v:.0f}" for v in e["values"])
        order = "-" if e["order"] is None else f"{e['order']:.2f}"
        lines.append(f"| {k} | {vals} | {order} | {e['estimate']:.0f} | {e['error']:.0f} | "
                     f"{e['converged']} {e['reason']} |")  # fmt: skip
    if study["transient"]:
        lines += ["", "| law | maxh | layers | F(0) | F(7 %) | F(14 %) | a/b at 14 % |",
                  "|---|---:|---:|---:|---:|---:|---:|"]  # fmt: skip
        for t in study["transient"]:
            law = t["model"] + ("" if t["length"] is None else f", l = {t['length']:g} mm")
            if "error" in t:
                lines.append(f"| {law} | {t['maxh']:g} | {t['layers']} | failed: "
                             f"{t['error'][:60]} | | | |")  # fmt: skip
                continue
            lines.append(f"| {law} | {t['maxh']:g} | {t['layers']} | {t['force_0']:.0f} | "
                         f"{t['force_7']:.0f} | {t['force_14']:.0f} | "
                         f"{t['axis_ratio_14']:.4f} |")  # fmt: skip
    return "\n".join(lines) + "\n"


def write_table(rows: list[dict[str, Any]], path: Path) -> None:
    import csv

    cols = ("model", "length", "guess", "maxh", "layers", "ne", "h", "force",
            "ratio_to_tensorial", "solves", "seconds")  # fmt: skip
    with open(path, "w", newline="", encoding="utf-8") as f:
        w = csv.writer(f)
        w.writerow([*cols, "eta_cov", "eta_jump", "eta_hf", "lh_min", "lh_neg_frac",
                    "jump_lh_neg", "jump_lh_pos"])  # fmt: skip
        for r in rows:
            e = r.get("eta", {})
            w.writerow([r.get(c) for c in cols] + [
                e.get("cov"), e.get("jump"), e.get("hf"), r.get("lh_min"),
                r.get("lh_negative_fraction"), r.get("eta_where_lh_negative", {}).get("jump"),
                r.get("eta_where_lh_positive", {}).get("jump")])  # fmt: skip


if __name__ == "__main__":
    main()
