"""Issue #7: which numerical practice makes IISO squeeze flow elliptical (paper Sec. 6)?

The Discussion proves that IISO (Favaloro et al. 2018; paper eqs. 6-10) cannot make a homogeneous
cylinder elliptical and suspects numerical artifacts in the published elliptical IISO results. The
study runs the IISO squeeze flow of the paper's cylinder (Sec. 4.2: 6 x 60 mm, ``A0 = diag(0.81,
0.19, 0)`` rotated by ``pi/4``, Folgar-Tucker ``xi = 1``, ``C_I = 0.01``, IBOF, ``R_s = 100``)
with each practice of :mod:`fiberflow.fem.artifacts` and their combinations, against the
consistent IISO solution and the tensorial one, and measures

* ``growth = a/b(c) - a/b(0)``: the non-circularity the flow adds up to compression ``c`` (the
  curved-side reference of the engine, ``LagrangianFlow.curve``, keeps the rim vertices on the
  circle, so jittered meshes start circular to round-off);
* its dependence on the step (compression per step) and on the mesh;
* for no-slip plates, the mesh dependence of the force and of the initial ellipse growth rate
  ``d(a/b)/dc`` (:func:`fiberflow.fem.artifacts.initial_response`, one solve per mesh).

A second part maps where IISO loses strong ellipticity (:mod:`fiberflow.ellipticity`): the
Legendre-Hadamard minimum over rank-one isochoric directions and rate directions, the critical
``beta`` over orientation families, the values at ``beta = 99``.

``run(out, quick)`` follows :mod:`fiberflow.studies.base`; the command line is ``fiberflow
artifacts [--quick]`` (:mod:`fiberflow.cli`). The long sweeps are in
``benchmarks/artifacts_convergence.py``.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from fiberflow.fem.artifacts import mode2_rates, noisy_rates
from fiberflow.orientation import paper_A0
from fiberflow.studies._plot import pyplot
from fiberflow.studies.base import Claim, StudyResult, level, save_figure, write_json

BETA = 99.0
ETA = 1.0e5  # Pa s (the paper's value is unreadable; shapes do not depend on it)

#: level -> sizes. ``slip``: (compression, steps, maxh, layers); ``steps``: the step sweep;
#: ``noslip``: (compression, steps, maxh, layers); ``meshes``: (maxh, layers) for the no-slip
#: mesh study; ``map``: orientation samples and LH search sizes.
SIZES: dict[str, dict[str, Any]] = {
    "tiny": {"slip": (0.04, 2, 30.0, 1), "steps": (2, 4), "noslip": (0.02, 1, 30.0, 1),
             "meshes": ((30.0, 1),), "map_planar": (0.5, 1.0), "map_axi": (1.0 / 3.0,),
             "lh": {"n_rates": 60, "n_dirs": 60, "n_refine": 1}, "noslip_consistent": False},
    "quick": {"slip": (0.2, 5, 10.0, 1), "steps": (2, 4, 8), "noslip": (0.04, 4, 15.0, 1),
              "meshes": ((15.0, 1), (15.0, 2), (15.0, 3)),
              "map_planar": (0.5, 0.7, 0.81, 1.0),
              "map_axi": (1.0 / 3.0, 0.7, 0.9, 1.0),
              "lh": {"n_rates": 300, "n_dirs": 150, "n_refine": 1}, "noslip_consistent": True},
    "full": {"slip": (0.5, 25, 10.0, 1), "steps": (2, 4, 8, 16, 32),
             "noslip": (0.14, 14, 10.0, 2),
             "meshes": ((15.0, 1), (15.0, 2), (15.0, 3), (10.0, 1), (10.0, 2), (10.0, 3),
                        (7.5, 3)),
             "map_planar": (0.5, 0.6, 0.7, 0.81, 0.9, 1.0),  # 0.81: the paper's A0
             "map_axi": tuple(np.linspace(1.0 / 3.0, 1.0, 5)),
             "lh": {"n_rates": 1500, "n_dirs": 300, "n_refine": 4}, "noslip_consistent": True},
}  # fmt: skip

#: Tolerances of the claims, with the reason for each.
CIRCLE_TOL = 1e-5  # consistent slip: D iterated to 1e-7 and a 1e-6 friction; measured ~1e-7
NOISE_AMPLITUDE = 0.5  # relative amplitude of the user-supplied random initial rate field




@dataclass(frozen=True)
class Case:
    """One FE run of the study: a label, the model and the artifact options."""

    label: str
    model: str
    lagged: bool = False
    initial: Any = None
    jitter: float = 0.0
    symmetric: bool = True
    euler: bool = False

    def options(self) -> Any:
        from fiberflow.fem.artifacts import ArtifactOptions

        return ArtifactOptions(lagged=self.lagged, initial_velocity=self.initial,
                               jitter=self.jitter, seed=3, forward_euler=self.euler)


def slip_cases() -> list[Case]:
    """Lubricated: every practice alone and combined, plus the two references."""
    noise = noisy_rates()
    return [
        Case("tensorial (reference)", "tensorial"),
        Case("IISO consistent", "iiso"),
        Case("IISO lag, from rest", "iiso", lagged=True, initial="rest"),
        Case("IISO lag, tensorial start", "iiso", lagged=True, initial="tensorial"),
        Case("IISO jittered mesh", "iiso", jitter=0.25),
        Case("IISO lag, tensorial start, jitter", "iiso", lagged=True, initial="tensorial",
             jitter=0.25),
        Case("IISO lag, noisy start", "iiso", lagged=True, initial=noise),
        Case("IISO lag, mode-2 start", "iiso", lagged=True, initial=mode2_rates()),
        Case("IISO lag, mode-2 start, jitter", "iiso", lagged=True, initial=mode2_rates(),
             jitter=0.25),
        Case("IISO consistent, mode-2 start", "iiso", initial=mode2_rates()),
        Case("IISO lag, mode-2 start, forward Euler", "iiso", lagged=True,
             initial=mode2_rates(), euler=True),
    ]  # fmt: skip


def noslip_cases(consistent: bool) -> list[Case]:
    """Non-lubricated: lag with two starts, the consistent IISO solution, the tensorial one."""
    cases = [
        Case("tensorial (reference)", "tensorial"),
        Case("IISO lag, from rest", "iiso", lagged=True, initial="rest"),
        Case("IISO lag, tensorial start", "iiso", lagged=True, initial="tensorial"),
        Case("IISO lag, tensorial start, forward Euler", "iiso", lagged=True,
             initial="tensorial", euler=True),
    ]
    if consistent:
        cases.insert(1, Case("IISO consistent", "iiso"))
    return cases


# ---------------------------------------------------------------------------------- runs
def _run(case: Case, bc: str, compression: float, n_steps: int, maxh: float,
         layers: int) -> dict[str, Any]:  # fmt: skip
    from fiberflow.fem.artifacts import simulate_artifacts

    t0 = time.perf_counter()
    try:
        r = simulate_artifacts(
            paper_A0(), case.model, case.options(), beta=BETA, eta=ETA, bc=bc,
            compression=compression, n_steps=n_steps, maxh=maxh, layers=layers,
            symmetric=case.symmetric, nl_tol=1e-6, max_nonlinear=80,
        )  # fmt: skip
    except Exception as exc:  # noqa: BLE001 - a failed case is data (e.g. divergence)
        return {"label": case.label, "bc": bc, "n_steps": n_steps, "maxh": maxh,
                "layers": layers, "error": f"{type(exc).__name__}: {exc}"[:400]}  # fmt: skip
    ar = r.axis_ratio
    return {"label": case.label, "bc": bc, "n_steps": n_steps, "maxh": maxh, "layers": layers,
            "compression": r.compression, "axis_ratio": ar, "growth": ar - ar[0],
            "force": r.force, "solves": int(np.sum(r.iterations)),
            "volume_error": r.volume_error, "seconds": time.perf_counter() - t0}  # fmt: skip


def _step_sweep(case: Case, bc: str, compression: float, steps: Sequence[int], maxh: float,
                layers: int) -> list[dict[str, Any]]:  # fmt: skip
    return [_run(case, bc, compression, n, maxh, layers) for n in steps]


def _mesh_sweep(meshes: Sequence[tuple[float, int]], consistent: bool) -> list[dict[str, Any]]:
    from fiberflow.fem.artifacts import ArtifactOptions, initial_response

    rows = []
    todo = [("tensorial", ArtifactOptions())]
    if consistent:
        todo.append(("iiso", ArtifactOptions()))
    todo.append(("iiso lag, tensorial start", ArtifactOptions(lagged=True,
                                                               initial_velocity="tensorial")))
    if consistent:  # solver-path check on the coarsest mesh: another starting field
        todo.append(("iiso, tensorial start", ArtifactOptions(initial_velocity="tensorial")))
    for name, opts in todo:
        model = "tensorial" if name == "tensorial" else "iiso"
        for maxh, layers in (meshes[:1] if name == "iiso, tensorial start" else meshes):
            try:
                r = initial_response(paper_A0(), model, opts, beta=BETA, eta=ETA, bc="noslip",
                                     maxh=maxh, layers=layers, nl_tol=1e-6,
                                     max_nonlinear=80)  # fmt: skip
                rows.append({"model": name, "maxh": maxh, "layers_half": layers,
                             "elements_through_thickness": 2 * layers, **r.summary(),
                             "non_elliptic_volume_fraction": _non_elliptic_fraction(model, r)})
            except Exception as exc:  # noqa: BLE001 - divergence is a result here
                rows.append({"model": name, "maxh": maxh, "layers_half": layers,
                             "error": f"{type(exc).__name__}: {exc}"[:300]})  # fmt: skip
    return rows


def _non_elliptic_fraction(model: str, r: Any) -> float:
    """Volume fraction of the elements whose IISO tangent at their own rate has ``LH < 0``."""
    from fiberflow import ellipticity as E
    from fiberflow.closures import closure
    from fiberflow.viscosity import IISO

    if model != "iiso" or len(r.rates) == 0:
        return float("nan")
    C = IISO(1.0, BETA).tangent(r.rates, closure(paper_A0()))
    vals, _, _ = E.lh_min_batch(C, 150)
    return float(np.sum(r.volumes[vals < 0.0]) / np.sum(r.volumes))


# ------------------------------------------------------------------------------ ellipticity
def ellipticity_data(lv: str) -> dict[str, Any]:
    """LH minima at the paper's A0 and the critical-beta map (:mod:`fiberflow.ellipticity`)."""
    from fiberflow import ellipticity as E
    from fiberflow.closures import closure
    from fiberflow.viscosity import IISO, Newtonian, Tensorial

    kw = SIZES[lv]["lh"]
    AA = closure(paper_A0())
    eq = np.diag([0.5, 0.5, -1.0])
    g = E.iiso_slope(AA, **kw)
    # the Newtonian and tensorial tangents (constant eta) do not depend on D: one rate suffices
    paper = {
        "newtonian_min": E.lh_min(Newtonian(1.0), eq, AA, n_dirs=2 * kw["n_dirs"]).value,
        "tensorial_min": E.lh_min(Tensorial(1.0, BETA), eq, AA, n_dirs=2 * kw["n_dirs"]).value,
        "iiso_equibiaxial": E.lh_min(IISO(1.0, BETA), eq, AA).value,
        "iiso_min_over_D": 1.0 + BETA * g.value,
        "iiso_G": g.value,
        "iiso_beta_crit": E.critical_beta(g.value),
        "iiso_worst_D": g.D,
        "iiso_worst_m": g.m,
        "iiso_worst_n": g.n,
    }
    phis = np.linspace(0.0, np.pi, 7 if lv == "tiny" else 13)
    paper["plate_shear_angles"] = phis
    paper["iiso_plate_shear"] = E.plate_shear_lh(IISO(1.0, BETA), AA, phis, n_dirs=kw["n_dirs"])
    maps = {fam: E.orientation_map(SIZES[lv][f"map_{key}"], fam, **kw)
            for fam, key in (("planar", "planar"), ("axisymmetric", "axi"))}  # fmt: skip
    return {"paper_A0": paper, "maps": maps}


def _ellipticity_figure(ell: dict[str, Any], out: Path) -> list[Path]:
    plt = pyplot()
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(9.5, 3.8))
    styles = {"planar": ("o-", "planar A = diag(a, 1-a, 0)"),
              "axisymmetric": ("s--", "axisymmetric A = diag(a, (1-a)/2, (1-a)/2)")}  # fmt: skip
    top = 300.0
    for fam, mp in ell["maps"].items():
        bc = np.asarray(mp["beta_crit"], dtype=float)
        line = ax1.semilogy(mp["a"], np.where(np.isfinite(bc), bc, np.nan), styles[fam][0],
                            ms=4, label=styles[fam][1])[0]  # fmt: skip
        inf = ~np.isfinite(bc)
        if inf.any():
            ax1.plot(np.asarray(mp["a"])[inf], np.full(inf.sum(), top), "^",
                     color=line.get_color(), ms=6,
                     label=f"{fam}: strongly elliptic for every beta")  # fmt: skip
    ax1.axhline(BETA, color="k", lw=0.8, ls=":")
    ax1.text(0.55, BETA * 1.12, "beta = 99 (R_s = 100)", fontsize=7)
    ax1.set_ylim(3.0, 1.5 * top)
    ax1.set(xlabel="largest eigenvalue a of A (-)",
            ylabel="critical beta of IISO (-)",
            title="IISO loses strong ellipticity for beta > beta_crit")  # fmt: skip
    ax1.legend(fontsize=7)
    betas = np.linspace(0.0, 120.0, 121)
    for fam, mp in ell["maps"].items():
        for a, G in zip(mp["a"], mp["G"], strict=True):
            if fam == "planar" and np.isclose(a, [0.5, 0.81, 1.0]).any() or (
                fam == "axisymmetric" and np.isclose(a, 1.0 / 3.0)
            ):
                ax2.plot(betas, 1.0 + betas * G, label=f"IISO, {fam} a = {a:.2f}")
    ax2.axhline(1.0, color="0.4", lw=1.5, label="Newtonian (= 1); tensorial >= 1")
    ax2.axhline(0.0, color="k", lw=0.8)
    ax2.axvline(BETA, color="k", lw=0.8, ls=":")
    ax2.set(xlabel="anisotropy parameter beta = R_s - 1 (-)",
            ylabel="min over D, m perp n of LH / eta (-)",
            title="Smallest Legendre-Hadamard value")  # fmt: skip
    ax2.legend(fontsize=6)
    fig.tight_layout()
    return save_figure(fig, out / "artifacts_ellipticity")


# -------------------------------------------------------------------------------- figures
def _artifacts_figure(data: dict[str, Any], out: Path) -> list[Path]:
    plt = pyplot()
    fig, axs = plt.subplots(2, 2, figsize=(10, 7.5))
    for ax, bc, title in ((axs[0, 0], "slip", "lubricated (slip plates)"),
                          (axs[0, 1], "noslip", "non-lubricated (no-slip plates)")):  # fmt: skip
        for row in data[bc]:
            if "error" in row:
                continue
            ls = "-" if "reference" in row["label"] else "--" if "lag" in row["label"] else ":"
            ax.semilogy(100 * row["compression"][1:], np.maximum(np.abs(row["growth"][1:]),
                        1e-9), ls, marker=".", label=row["label"])  # fmt: skip
        ax.set(xlabel="compression 1 - h/h0 (%)",
               ylabel="|a/b(c) - a/b(0)|, midplane outline (-)", title=title)  # fmt: skip
        ax.legend(fontsize=6)
    ax = axs[1, 0]
    for key, sweep in data["steps"].items():
        ok = [r for r in sweep["rows"] if "error" not in r]
        if not ok:
            continue
        dc = np.array([r["compression"][-1] / r["n_steps"] for r in ok]) * 100
        gr = np.array([abs(r["growth"][-1] - sweep["reference"]) for r in ok])
        ax.loglog(dc, np.maximum(gr, 1e-16), "o-", label=key)
    ax.set(xlabel="compression per step (%)",
           ylabel="|a/b growth - reference| at the end (-)",
           title="lagged viscosity: step dependence (at 4 % compression)")  # fmt: skip
    ax.legend(fontsize=6)
    ax = axs[1, 1]
    for model in sorted({r["model"] for r in data["meshes"]}):
        ok = [r for r in data["meshes"] if r["model"] == model and "error" not in r]
        if ok:
            ne = [r["ne"] for r in ok]
            ax.semilogx(ne, [r["ellipse_rate"] for r in ok], "o-", label=f"{model}: d(a/b)/dc")
    ax.set(xlabel="elements (half sample)", ylabel="initial ellipse rate d(a/b)/dc (-)",
           title="no-slip: mesh dependence at c = 0")  # fmt: skip
    ax.legend(fontsize=6)
    ax2 = ax.twinx()
    for model in sorted({r["model"] for r in data["meshes"]}):
        ok = [r for r in data["meshes"] if r["model"] == model and "error" not in r]
        if ok:
            ax2.semilogx([r["ne"] for r in ok], [r["force"] for r in ok], "x:", color="0.5")
    ax2.set_ylabel("force at c = 0 (N), grey crosses")
    ax2.grid(False)
    fig.tight_layout()
    return save_figure(fig, out / "artifacts_fe")


# --------------------------------------------------------------------------------- claims
def _final(rows: list[dict[str, Any]], label: str, key: str = "growth") -> float:
    for r in rows:
        if r["label"] == label and "error" not in r:
            return float(r[key][-1])
    return float("nan")


def _claims(data: dict[str, Any], ell: dict[str, Any]) -> list[Claim]:
    slip, p = data["slip"], ell["paper_A0"]
    cons = abs(_final(slip, "IISO consistent"))
    homog = max(abs(_final(slip, c)) for c in ("IISO lag, from rest", "IISO lag, tensorial start"))
    tens = _final(slip, "tensorial (reference)")
    worst = max((abs(float(r["growth"][-1])) for r in slip
                 if "error" not in r and r["label"].startswith("IISO")), default=float("nan"))
    claims = [
        Claim("artifacts-consistent-circular", "Sec. 6; Sec. 4.1 eq. 12",
              "The consistent IISO solution of lubricated squeeze stays circular",
              {"|a/b growth| at the end": cons}, f"<= {CIRCLE_TOL:g} (nonlinear tol 1e-6, "
              "friction 1e-6)", cons <= CIRCLE_TOL),
        Claim("artifacts-lag-homogeneous-circular", "Sec. 6",
              "A lagged IISO viscosity seeded by a homogeneous field (rest or the tensorial "
              "solution) cannot make lubricated squeeze elliptical: a homogeneous scalar "
              "viscosity gives the isotropic homogeneous flow",
              {"max |a/b growth|": homog}, f"<= {CIRCLE_TOL:g}", homog <= CIRCLE_TOL),
        Claim("artifacts-slip-worst-vs-tensorial", "Sec. 6",
              "In lubricated squeeze no practice gives IISO more than 1 % of the tensorial "
              "ellipse", {"worst IISO |growth|": worst, "tensorial growth": tens},
              "worst <= 0.01 * tensorial", bool(worst <= 0.01 * abs(tens))),
        Claim("artifacts-lh-tensorial", "Ogden 1984 Sec. 6.2.7; eq. 9",
              "The tensorial law is strongly elliptic (LH/eta >= 1 for every D)",
              {"min LH/eta at A0": p["tensorial_min"]}, ">= 1 - 1e-9",
              p["tensorial_min"] >= 1.0 - 1e-9),
        Claim("artifacts-lh-iiso", "Favaloro et al. 2018; Ogden 1984",
              "IISO at beta = 99 is not strongly elliptic for some D but is at the equibiaxial D "
              "of lubricated squeeze",
              {"min LH/eta over D": p["iiso_min_over_D"], "at equibiaxial D":
               p["iiso_equibiaxial"], "beta_crit at A0": p["iiso_beta_crit"]},
              "min < 0 < equibiaxial", p["iiso_min_over_D"] < 0.0 < p["iiso_equibiaxial"]),
    ]  # fmt: skip
    return claims + _noslip_claims(data)


def _mesh_rows(data: dict[str, Any], model: str) -> list[dict[str, Any]]:
    rows = [r for r in data["meshes"] if r["model"] == model and "error" not in r]
    return sorted(rows, key=lambda r: (r["elements_through_thickness"], r["ne"]))


def _step_slope(sweep: dict[str, Any]) -> float:
    """Observed order: log-log slope of ``|growth - reference|`` against the compression per
    step between the two smallest steps (the asymptotic range; all values are in the notes)."""
    ok = sorted((r for r in sweep["rows"] if "error" not in r), key=lambda r: r["n_steps"])[-2:]
    if len(ok) < 2:
        return float("nan")
    dc = np.log([r["compression"][-1] / r["n_steps"] for r in ok])
    e = np.log(np.maximum([abs(r["growth"][-1] - sweep["reference"]) for r in ok], 1e-300))
    return float(np.polyfit(dc, e, 1)[0])


def _noslip_claims(data: dict[str, Any]) -> list[Claim]:
    iiso, tens = _mesh_rows(data, "iiso"), _mesh_rows(data, "tensorial")
    out = []
    if len(iiso) >= 2 and tens:
        r0, r1 = iiso[0]["ellipse_rate"], iiso[-1]["ellipse_rate"]
        out.append(Claim(
            "artifacts-noslip-mesh-ellipse", "Sec. 6 (discretization effects)",
            "The consistent no-slip IISO ellipse is a discretization artifact: its initial growth "
            "rate falls with the elements through the thickness",
            {"d(a/b)/dc coarsest": r0, "d(a/b)/dc finest": r1,
             "tensorial d(a/b)/dc finest": tens[-1]["ellipse_rate"],
             "elements through thickness": [r["elements_through_thickness"] for r in iiso]},
            "finest <= 0.25 x coarsest", bool(r1 <= 0.25 * r0)))  # fmt: skip
        f0, f1 = iiso[0]["force"], iiso[-1]["force"]
        out.append(Claim(
            "artifacts-noslip-mesh-force",
            "Sec. 6 (discretization effects); docs/theory.md section 5",
            "No-slip IISO forces on 2-element-thick meshes exceed the finer-mesh ones by much "
            "more than the tensorial forces do",
            {"IISO coarse/fine": f0 / f1, "tensorial coarse/fine": tens[0]["force"] /
             tens[-1]["force"]}, "IISO ratio > 1.1 and > tensorial ratio",
            bool(f0 / f1 > 1.1 and f0 / f1 > tens[0]["force"] / tens[-1]["force"])))  # fmt: skip
    alt = _mesh_rows(data, "iiso, tensorial start")
    if alt and iiso:
        dF = abs(alt[0]["force"] / iiso[0]["force"] - 1.0)
        dr = abs(alt[0]["ellipse_rate"] - iiso[0]["ellipse_rate"])
        out.append(Claim(
            "artifacts-noslip-path-independent", "Sec. 6 (initial velocity field)",
            "The consistent no-slip IISO solution does not depend on the starting field of the "
            "iteration (the initial field matters only through a lag)",
            {"relative force change": dF, "d(a/b)/dc change": dr},
            "<= 1e-4 (nonlinear tolerance 1e-6 on D)", bool(dF <= 1e-4 and dr <= 1e-4)))
    for key, sweep in data["steps"].items():
        slope = _step_slope(sweep)
        out.append(Claim(
            "artifacts-lag-step-" + ("slip" if key.startswith("slip") else "noslip")
            + ("-euler" if "Euler" in key else ""), "Sec. 6",
            f"The lagged-viscosity error ({key}) vanishes as the step shrinks",
            {"log-log slope vs compression per step (two smallest steps)": slope,
             "|growth - reference| per step count": {
                 str(r["n_steps"]): abs(float(r["growth"][-1]) - sweep["reference"])
                 for r in sweep["rows"] if "error" not in r}},
            ">= 0.5 (first order expected)",
            bool(slope >= 0.5)))  # fmt: skip
    return out


def _verdict(data: dict[str, Any], slopes: dict[str, float], slip_worst: float) -> str:
    """One sentence, assembled from the measured outcomes only."""
    iiso = _mesh_rows(data, "iiso")
    mesh_shrinks = len(iiso) >= 2 and iiso[-1]["ellipse_rate"] <= 0.25 * iiso[0]["ellipse_rate"]
    lag_vanishes = bool(slopes) and all(v >= 0.5 for v in slopes.values())
    parts = []
    if iiso:
        parts.append(
            f"with no-slip plates the under-resolved discretization gives the largest IISO "
            f"ellipse (d(a/b)/dc {iiso[0]['ellipse_rate']:.3f} at "
            f"{iiso[0]['elements_through_thickness']} elements through the thickness), "
            + (f"which shrinks over the meshes of this run (up to "
               f"{iiso[-1]['elements_through_thickness']} elements; "
               "benchmarks/artifacts_convergence.py mesh goes further)" if mesh_shrinks else
               "which does NOT shrink clearly under the refinement tested"))  # fmt: skip
    parts.append("the lagged viscosity and anisotropic initial fields give "
                 + ("transient effects that vanish with the step" if lag_vanishes else
                    "effects that do not clearly vanish with the step"))  # fmt: skip
    parts.append(f"in lubricated squeeze the worst practice reaches {slip_worst:.2%} of the "
                 "tensorial ellipse")
    return "Verdict: " + "; ".join(parts) + "."


def conclusion(data: dict[str, Any], ell: dict[str, Any]) -> list[str]:
    """The short conclusion, every number taken from ``data`` and ``ell``."""
    slip = [r for r in data["slip"] if "error" not in r]
    tens = _final(data["slip"], "tensorial (reference)")
    worst = max((r for r in slip if r["label"].startswith("IISO")),
                key=lambda r: abs(r["growth"][-1]))  # fmt: skip
    c_s = slip[0]["compression"][-1]
    p = ell["paper_A0"]
    lines = [
        f"Lubricated squeeze (to {100 * c_s:.0f} %, {slip[0]['n_steps']} steps): the consistent "
        f"IISO outline stays circular (|a/b growth| {abs(_final(slip, 'IISO consistent')):.1e}); "
        f"a lagged viscosity seeded by rest or by the tensorial solution, and jittered meshes, "
        f"stay circular to the same level (a homogeneous or z-independent scalar viscosity keeps "
        f"the equibiaxial flow exact). The worst practice, '{worst['label']}', adds "
        f"{abs(worst['growth'][-1]):.1e} to a/b, {abs(worst['growth'][-1]) / abs(tens):.1%} of "
        f"the tensorial {tens:.3f}.",
    ]
    nos = {r["label"]: r for r in data["noslip"] if "error" not in r}
    if "IISO consistent" in nos and "tensorial (reference)" in nos:
        gc = nos["IISO consistent"]["growth"][-1]
        gt = nos["tensorial (reference)"]["growth"][-1]
        lines.append(
            f"No-slip squeeze on the coarse mesh ({2 * nos['IISO consistent']['layers']} "
            f"elements through the thickness, {100 * nos['IISO consistent']['compression'][-1]:.0f}"
            f" %): the consistent IISO solution itself is elliptical, a/b growth {gc:.2e} = "
            f"{gc / gt:.0%} of the tensorial {gt:.2e}; lagging the viscosity changes it by "
            + ", ".join(f"{nos[k]['growth'][-1] - gc:+.1e} ({k})" for k in nos
                        if k.startswith("IISO lag")) + ".")  # fmt: skip
    iiso, tm = _mesh_rows(data, "iiso"), _mesh_rows(data, "tensorial")
    if iiso:
        lines.append(
            "Mesh dependence at c = 0 (consistent IISO, no-slip): d(a/b)/dc = "
            + ", ".join(f"{r['ellipse_rate']:.3f} ({r['elements_through_thickness']} el., "
                        f"maxh {r['maxh']:g})" for r in iiso)
            + f" against the tensorial {tm[-1]['ellipse_rate']:.3f}; force "
            + ", ".join(f"{r['force']:.0f} N" for r in iiso)
            + " (tensorial " + ", ".join(f"{r['force']:.0f}" for r in tm) + " N); the IISO "
            "tangent fails the Legendre-Hadamard condition in "
            + ", ".join(f"{r['non_elliptic_volume_fraction']:.0%}" for r in iiso)
            + " of the volume.")  # fmt: skip
    slopes = {key: _step_slope(sweep) for key, sweep in data["steps"].items()}
    for key, slope in slopes.items():
        verdict = ("so it vanishes with the step (explicit codes take steps orders of magnitude "
                   "below the 0.5-2 % per step used here)" if slope >= 0.5 else
                   "so it does NOT shrink with the step at these step sizes")  # fmt: skip
        lines.append(f"Lag, {key}: error slope {slope:.2f} in the compression per step, "
                     f"{verdict}.")  # fmt: skip
    lines.append(
        f"Strong ellipticity at the paper's A0: IISO loses it for beta > {p['iiso_beta_crit']:.1f}"
        f" (min LH/eta at beta = 99: {p['iiso_min_over_D']:.2f}; at the equibiaxial D of "
        f"lubricated squeeze {p['iiso_equibiaxial']:.2f}); tensorial >= {p['tensorial_min']:.3f}.")
    lines.append(_verdict(data, slopes, abs(worst["growth"][-1]) / abs(tens)))
    return lines


# ------------------------------------------------------------------------------------ run
def run(out: Path, quick: bool) -> StudyResult:
    """The artifact study at the current size level; see the module docstring."""
    try:
        import ngsolve  # noqa: F401
    except ImportError as exc:
        from fiberflow.studies.base import StudyUnavailable

        raise StudyUnavailable(f"ngsolve is needed for the FE part ({exc})") from exc
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    lv = level(quick)
    sz = SIZES[lv]
    t0 = time.perf_counter()
    ell = ellipticity_data(lv)
    c, n, maxh, layers = sz["slip"]
    data: dict[str, Any] = {"slip": [_run(k, "slip", c, n, maxh, layers) for k in slip_cases()]}
    worst = Case("IISO lag, mode-2 start", "iiso", lagged=True, initial=mode2_rates())
    cs = min(c, 0.04)
    data["steps"] = {"slip, lag, mode-2 start (vs 0)": {
        "reference": 0.0, "rows": _step_sweep(worst, "slip", cs, sz["steps"], maxh, layers)}}
    cn, nn, mn, ln = sz["noslip"]
    data["noslip"] = [_run(k, "noslip", cn, nn, mn, ln)
                      for k in noslip_cases(sz["noslip_consistent"])]  # fmt: skip
    lagt = Case("IISO lag, tensorial start", "iiso", lagged=True, initial="tensorial")
    cns = min(cn, 0.04)
    ref = _run(Case("IISO consistent", "iiso"), "noslip", cns, max(sz["steps"]), mn, ln) if sz[
        "noslip_consistent"] else {"error": "not run"}
    r0 = float(ref["growth"][-1]) if "error" not in ref else 0.0
    data["steps"]["no-slip, lag, tensorial start (vs consistent)"] = {
        "reference": r0, "rows": _step_sweep(lagt, "noslip", cns, sz["steps"], mn, ln)}
    eul = Case("IISO lag, tensorial start, forward Euler", "iiso", lagged=True,
               initial="tensorial", euler=True)
    data["steps"]["no-slip, lag, tensorial start, forward Euler (vs consistent)"] = {
        "reference": r0, "rows": _step_sweep(eul, "noslip", cns, sz["steps"] + (2 * max(
            sz["steps"]),), mn, ln)}  # fmt: skip
    data["meshes"] = _mesh_sweep(sz["meshes"], sz["noslip_consistent"])
    data["seconds"] = time.perf_counter() - t0
    files = [write_json(out / "artifacts.json", {"level": lv, "fe": data, "ellipticity": ell})]
    figures = _ellipticity_figure(ell, out) + _artifacts_figure(data, out)
    concl = conclusion(data, ell)
    notes = _notes(data, ell) + concl
    files.append(_report(out, lv, concl, _notes(data, ell), figures))
    return StudyResult(data=files, figures=figures, claims=_claims(data, ell), notes=notes)


def _report(out: Path, lv: str, concl: list[str], notes: list[str],
            figures: list[Path]) -> Path:  # fmt: skip
    """``artifacts_report.md``: the report section (conclusion, numbers, figures)."""
    from fiberflow.studies.base import write_text

    pngs = [f for f in figures if f.suffix == ".png"]
    text = "\n".join(
        ["## Numerical artifacts and IISO ellipticity (issue #7, paper Sec. 6)", "",
         f"Size level: {lv}. Options of `fiberflow.fem.artifacts` are for studying artifacts, "
         "not recommended settings.", "", "### Conclusion", ""]
        + [f"- {c}" for c in concl] + ["", "### Numbers", ""] + [f"- {n}" for n in notes]
        + [""] + [f"![{f.stem}]({f.name})" for f in pngs] + [""])  # fmt: skip
    return write_text(out / "artifacts_report.md", text)


def _notes(data: dict[str, Any], ell: dict[str, Any]) -> list[str]:
    p = ell["paper_A0"]
    lines = [
        f"LH/eta at the paper's A0, beta = 99: Newtonian {p['newtonian_min']:.4g}, tensorial "
        f"{p['tensorial_min']:.4g}, IISO at equibiaxial D {p['iiso_equibiaxial']:.4g}, IISO min "
        f"over D {p['iiso_min_over_D']:.4g} (beta_crit {p['iiso_beta_crit']:.3g}).",
        "IISO LH/eta at the no-slip plate shear D = sym(e(phi) x e3), phi = 0..pi: "
        + ", ".join(f"{v:.3g}" for v in p["iiso_plate_shear"]),
    ]
    for fam, mp in ell["maps"].items():
        pairs = ", ".join(f"a={a:.2f}: {b:.3g}" for a, b in zip(mp["a"], mp["beta_crit"],
                                                                strict=True))  # fmt: skip
        lines.append(f"beta_crit ({fam}): {pairs}")
    for bc in ("slip", "noslip"):
        for r in data[bc]:
            if "error" in r:
                lines.append(f"{bc}: {r['label']}: FAILED {r['error'][:120]}")
            else:
                lines.append(f"{bc}: {r['label']}: a/b at c={r['compression'][-1]:.3g} = "
                             f"{r['axis_ratio'][-1]:.6g} (growth {r['growth'][-1]:+.3e}), "
                             f"force {r['force'][-1]:.4g} N")  # fmt: skip
    for key, sweep in data["steps"].items():
        vals = ", ".join(f"{r['n_steps']} steps: {r['growth'][-1]:+.2e}" for r in sweep["rows"]
                         if "error" not in r)  # fmt: skip
        lines.append(f"step sweep ({key}; reference {sweep['reference']:+.2e}): {vals}")
    for r in data["meshes"]:
        if "error" in r:
            lines.append(f"mesh {r['model']} maxh={r['maxh']} layers={r['layers_half']}: FAILED")
        else:
            lines.append(f"mesh {r['model']} maxh={r['maxh']} elements through thickness="
                         f"{r['elements_through_thickness']}: force {r['force']:.5g} N, "
                         f"d(a/b)/dc {r['ellipse_rate']:.4g} (phase {r['phi2']:.3f} rad), "
                         f"{r['solves']} solves, volume with LH < 0: "
                         f"{r['non_elliptic_volume_fraction']:.3f}")  # fmt: skip
    return lines
