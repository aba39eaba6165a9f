"""Step and mesh dependence of spurious IISO ellipses (issue #7; paper Sec. 6).

The expensive sweeps behind ``fiberflow artifacts`` (:mod:`fiberflow.studies.artifacts`):

* ``mesh``: no-slip plates, the undeformed sample at full plate speed: force and initial ellipse
  growth rate ``d(a/b)/dc`` of the consistent IISO solution, the tensorial one and the lagged IISO
  one (tensorial start), over meshes from 2 to 8 elements through the thickness, plus jittered and
  full-height (no midplane symmetry) variants (:func:`fiberflow.fem.artifacts.initial_response`).
* ``steps``: lagged IISO viscosity against the consistent solution over the compression per step,
  lubricated (mode-2 seeded lag) and no-slip (tensorial start), 4 % compression.
* ``euler``: the same with the forward-Euler update of explicit codes.
* ``history``: no-slip to 14 % (the paper's Fig. 5 range) on a coarse and a finer mesh, consistent
  vs lagged vs tensorial.

Run one at a time on a shared machine (each is minutes):
``.venv/bin/python benchmarks/artifacts_convergence.py mesh --out results/bench_artifacts``.
Each sweep writes ``<out>/<sweep>.json`` and prints one line per run.
"""

from __future__ import annotations

import argparse
import json
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from fiberflow.fem.artifacts import (
    ArtifactOptions,
    initial_response,
    mode2_rates,
    simulate_artifacts,
)
from fiberflow.studies.artifacts import BETA, ETA, _non_elliptic_fraction, paper_A0

KW = {"beta": BETA, "eta": ETA, "nl_tol": 1e-6, "max_nonlinear": 100}
MESHES = ((15.0, 1), (15.0, 2), (15.0, 3), (10.0, 1), (10.0, 2), (10.0, 3), (10.0, 4),
          (7.5, 3), (7.5, 4), (6.0, 4))  # fmt: skip


def _emit(rows: list[dict[str, Any]], row: dict[str, Any]) -> None:
    rows.append(row)
    print(json.dumps({k: v for k, v in row.items() if not isinstance(v, list)}), flush=True)


def mesh_sweep(meshes: Sequence[tuple[float, int]] = MESHES) -> list[dict[str, Any]]:
    """Initial response over meshes, three models, plus jitter / full-height variants."""
    rows: list[dict[str, Any]] = []
    todo = [("tensorial", "tensorial", ArtifactOptions(), {}),
            ("iiso", "iiso", ArtifactOptions(), {}),
            ("iiso lag, tensorial start", "iiso",
             ArtifactOptions(lagged=True, initial_velocity="tensorial"), {})]  # fmt: skip
    variants = [(f"iiso jitter 0.25 seed {s}", "iiso", ArtifactOptions(jitter=0.25, seed=s),
                 {}) for s in (0, 1)]  # fmt: skip
    variants.append(("iiso full height", "iiso", ArtifactOptions(), {"symmetric": False}))
    for name, model, opts, extra in todo:
        for maxh, layers in meshes:
            _emit(rows, _one(name, model, opts, maxh, layers, extra))
    for name, model, opts, extra in variants:
        for maxh, layers in ((15.0, 2), (10.0, 3)):
            lay = 2 * layers if extra.get("symmetric") is False else layers
            _emit(rows, _one(name, model, opts, maxh, lay, extra))
    return rows


def _one(name: str, model: str, opts: ArtifactOptions, maxh: float, layers: int,
         extra: dict[str, Any]) -> dict[str, Any]:  # fmt: skip
    through = layers if extra.get("symmetric") is False else 2 * layers
    base = {"model": name, "maxh": maxh, "elements_through_thickness": through}
    try:
        r = initial_response(paper_A0(), model, opts, bc="noslip", maxh=maxh, layers=layers,
                             **extra, **KW)  # fmt: skip
    except Exception as exc:  # noqa: BLE001 - divergence is a result here
        return base | {"error": f"{type(exc).__name__}: {exc}"[:300]}
    return base | r.summary() | {"non_elliptic_volume_fraction": _non_elliptic_fraction(model, r)}


def _growth(model: str, opts: ArtifactOptions, bc: str, n: int, maxh: float, layers: int,
            compression: float = 0.04) -> dict[str, Any]:  # fmt: skip
    t0 = time.perf_counter()
    try:
        r = simulate_artifacts(paper_A0(), model, opts, bc=bc, compression=compression,
                               n_steps=n, maxh=maxh, layers=layers, **KW)  # fmt: skip
    except Exception as exc:  # noqa: BLE001
        return {"error": f"{type(exc).__name__}: {exc}"[:300]}
    ar = r.axis_ratio
    return {"growth": float(ar[-1] - ar[0]), "axis_ratio": ar.tolist(),
            "force": r.force.tolist(), "compression": r.compression.tolist(),
            "seconds": time.perf_counter() - t0}  # fmt: skip


def step_sweep() -> list[dict[str, Any]]:
    """Lag against consistent over the compression per step (4 % compression)."""
    rows: list[dict[str, Any]] = []
    m2 = ArtifactOptions(lagged=True, initial_velocity=mode2_rates())
    lag = ArtifactOptions(lagged=True, initial_velocity="tensorial")
    for n in (1, 2, 4, 8, 16, 32, 64):
        _emit(rows, {"case": "slip lag mode-2", "n_steps": n, "dc": 0.04 / n,
                     **_growth("iiso", m2, "slip", n, 10.0, 1)})  # fmt: skip
    for maxh, layers, steps in ((15.0, 1, (1, 2, 4, 8, 16, 32)), (10.0, 3, (2, 4, 8))):
        ref = _growth("iiso", ArtifactOptions(), "noslip", max(steps), maxh, layers)
        _emit(rows, {"case": "noslip consistent", "maxh": maxh, "layers": layers,
                     "n_steps": max(steps), **ref})  # fmt: skip
        for n in steps:
            _emit(rows, {"case": "noslip lag tensorial start", "maxh": maxh, "layers": layers,
                         "n_steps": n, "dc": 0.04 / n,
                         **_growth("iiso", lag, "noslip", n, maxh, layers)})  # fmt: skip
    return rows


def euler_sweep() -> list[dict[str, Any]]:
    """As :func:`step_sweep` with the forward-Euler update of explicit codes (``forward_euler``),
    no-slip on the coarse mesh (15 mm, 2 elements through the thickness) and slip."""
    rows: list[dict[str, Any]] = []
    fe = ArtifactOptions(forward_euler=True)
    ref = _growth("iiso", fe, "noslip", 64, 15.0, 1)
    _emit(rows, {"case": "noslip consistent euler", "maxh": 15.0, "layers": 1, "n_steps": 64,
                 **ref})  # fmt: skip
    _emit(rows, {"case": "noslip tensorial euler", "maxh": 15.0, "layers": 1, "n_steps": 4,
                 **_growth("tensorial", fe, "noslip", 4, 15.0, 1)})  # fmt: skip
    lag = ArtifactOptions(lagged=True, initial_velocity="tensorial", forward_euler=True)
    m2 = ArtifactOptions(lagged=True, initial_velocity=mode2_rates(), forward_euler=True)
    for n in (1, 2, 4, 8, 16, 32, 64):
        _emit(rows, {"case": "noslip lag tensorial start euler", "maxh": 15.0, "layers": 1,
                     "n_steps": n, "dc": 0.04 / n,
                     **_growth("iiso", lag, "noslip", n, 15.0, 1)})  # fmt: skip
        _emit(rows, {"case": "slip lag mode-2 euler", "n_steps": n, "dc": 0.04 / n,
                     **_growth("iiso", m2, "slip", n, 10.0, 1)})  # fmt: skip
    return rows


def history() -> list[dict[str, Any]]:
    """No-slip to 14 %: consistent, lagged and tensorial, on a coarse and a finer mesh."""
    rows: list[dict[str, Any]] = []
    lag = ArtifactOptions(lagged=True, initial_velocity="tensorial")
    for maxh, layers in ((15.0, 1), (10.0, 3)):
        for name, model, opts in (("tensorial", "tensorial", ArtifactOptions()),
                                  ("iiso", "iiso", ArtifactOptions()),
                                  ("iiso lag", "iiso", lag)):  # fmt: skip
            _emit(rows, {"case": name, "maxh": maxh, "layers": layers,
                         **_growth(model, opts, "noslip", 14, maxh, layers, 0.14)})  # fmt: skip
    return rows


def plot(out: Path) -> list[Path]:
    """Figure of the stored sweeps: ``<out>/artifacts_convergence.png`` and ``.pdf``."""
    from fiberflow.studies._plot import pyplot
    from fiberflow.studies.base import save_figure

    plt = pyplot()
    fig, axs = plt.subplots(1, 3, figsize=(13, 3.9))
    mesh = json.loads((out / "mesh.json").read_text())["rows"] if (out / "mesh.json").exists() \
        else []  # fmt: skip
    for model, mk, col in (("tensorial", "s", "C0"), ("iiso", "o", "C3"),
                           ("iiso lag, tensorial start", "^", "C2")):  # fmt: skip
        for maxh, ls in ((15.0, ":"), (10.0, "--"), (7.5, "-."), (6.0, "-")):
            rows = [r for r in mesh if r["model"] == model and r["maxh"] == maxh
                    and "error" not in r]  # fmt: skip
            if not rows:
                continue
            n = [r["elements_through_thickness"] for r in rows]
            lab = f"{model}, maxh {maxh:g} mm"
            kw = {"color": col, "ms": 4, "label": lab}
            axs[0].plot(n, [r["force"] for r in rows], mk + ls, **kw)
            axs[1].semilogy(n, [abs(r["ellipse_rate"]) for r in rows], mk + ls, **kw)
    extra = [r for r in mesh if ("jitter" in r["model"] or "full" in r["model"])
             and "error" not in r]  # fmt: skip
    if extra:
        n = [r["elements_through_thickness"] for r in extra]
        axs[0].plot(n, [r["force"] for r in extra], "kx", label="iiso, jittered / full height")
        axs[1].semilogy(n, [abs(r["ellipse_rate"]) for r in extra], "kx",
                        label="iiso, jittered / full height")  # fmt: skip
    axs[0].set(xlabel="elements through the thickness", ylabel="no-slip force at c = 0 (N)",
               title="force, eta = 1e5 Pa s, 1 mm/s")  # fmt: skip
    axs[1].set(xlabel="elements through the thickness",
               ylabel="initial ellipse rate |d(a/b)/dc| (-)", title="spurious IISO ellipse")
    axs[0].legend(fontsize=5)
    steps = json.loads((out / "steps.json").read_text())["rows"] if (out / "steps.json").exists() \
        else []  # fmt: skip
    if (out / "euler.json").exists():
        steps = steps + json.loads((out / "euler.json").read_text())["rows"]
    refs = {(r.get("maxh"), r.get("layers")): r["growth"] for r in steps
            if r["case"] == "noslip consistent" and "error" not in r}  # fmt: skip
    refs_e = {(r.get("maxh"), r.get("layers")): r["growth"] for r in steps
              if r["case"] == "noslip consistent euler" and "error" not in r}  # fmt: skip
    for case in ("slip lag mode-2", "noslip lag tensorial start", "slip lag mode-2 euler",
                 "noslip lag tensorial start euler"):  # fmt: skip
        for key in sorted({(r.get("maxh"), r.get("layers")) for r in steps if r["case"] == case},
                          key=str):  # fmt: skip
            rows = [r for r in steps if r["case"] == case and (r.get("maxh"), r.get("layers"))
                    == key and "error" not in r and r["n_steps"] > 1]  # fmt: skip
            table = refs_e if case.endswith("euler") else refs
            ref = table.get(key, 0.0) if case.startswith("noslip") else 0.0
            if rows:
                axs[2].loglog([100 * r["dc"] for r in rows],
                              [max(abs(r["growth"] - ref), 1e-12) for r in rows], "o-",
                              label=f"{case} {key if key[0] else ''}".strip())  # fmt: skip
    axs[2].set(xlabel="compression per step (%)", ylabel="|a/b growth - consistent| at 4 % (-)",
               title="lagged viscosity vs step")  # fmt: skip
    if axs[2].get_legend_handles_labels()[0]:
        axs[2].legend(fontsize=6)
    fig.tight_layout()
    return save_figure(fig, out / "artifacts_convergence")


SWEEPS = {"mesh": mesh_sweep, "steps": step_sweep, "euler": euler_sweep, "history": history}


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("sweep", choices=sorted(SWEEPS) + ["plot"],
                    help="which sweep to run, or 'plot' the stored ones")
    ap.add_argument("--out", type=Path, default=Path("results/bench_artifacts"))
    args = ap.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    if args.sweep == "plot":
        print("\n".join(str(p) for p in plot(args.out)))
        return 0
    t0 = time.perf_counter()
    rows = SWEEPS[args.sweep]()
    path = args.out / f"{args.sweep}.json"
    path.write_text(json.dumps({"rows": rows, "seconds": time.perf_counter() - t0}, indent=1,
                               default=lambda o: np.asarray(o).tolist()))  # fmt: skip
    print(f"wrote {path} ({time.perf_counter() - t0:.0f} s)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
