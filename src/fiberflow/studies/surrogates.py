"""Which scalar surrogate reproduces the tensorial model? (paper Secs. 1.1 and 6, issue #18)

Every scalar model of :mod:`fiberflow.viscosity` and :mod:`fiberflow.surrogates` against the
tensorial model (eq. 9, ``R_s = 100``, IBOF, the paper's ``A0``) on:

* the lubricated squeeze in closed form (:func:`fiberflow.analytic.lubricated.squeeze`, Sec. 4.1,
  50 % compression): final axis ratio, force ratio, dissipation mismatch along the history;
* Ericsson's non-lubricated squeeze (:func:`fiberflow.analytic.ericsson.squeeze_noslip`, eqs.
  13-21, ``chi = 3``, 14 %): the initial midplane ratio ``g1/g2``, final axis ratio, force ratio;
* homogeneous simple shear and extension in the material frame of ``A0``: stress error
  ``|tau - tau_t| / |tau_t|`` and dissipation mismatch ``D:tau / D:V D - 1``;
* the center-gated disk rate (eq. 23, unperturbed ``xi = 0``) with fibres along ``e1`` (Sec. 5):
  the largest stress error over the circumference;
* strong ellipticity: ``min over D, m perp n`` of ``LH / eta``
  (:func:`fiberflow.ellipticity.lh_min_over_rates`; 1 for Newtonian, >= 1 tensorial).

Random states check the dissipation identities (eq. 6). In the default (full) mode the FE squeeze
(:func:`fiberflow.fem.squeeze.simulate`, :data:`FE_RUNS`: slip 10 %, no-slip 5 %, coarse meshes)
runs for each model too; a failed or missing FE run is reported as a note and decides no claim
(quick mode: closed forms only).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from fiberflow.analytic.cgd import AA_UD
from fiberflow.analytic.cgd import rate as disk_rate
from fiberflow.closures import closure
from fiberflow.ellipticity import lh_min, lh_min_over_rates
from fiberflow.studies._plot import pyplot
from fiberflow.studies.base import Claim, StudyResult, level, save_figure, write_csv, write_text
from fiberflow.surrogates import (
    IISOTseng,
    KinematicSurrogate,
    ThresholdModel,
    dissipation_mismatch,
)
from fiberflow.tensors import rotate2, rotation_matrix
from fiberflow.viscosity import IISO, Newtonian, Tensorial

ETA = 1.0e5  # Pa s (fiberflow.analytic.lubricated.DEFAULT_ETA)
BETA = 99.0  # R_s = 100 (paper Sec. 4.2)
ANGLE = np.pi / 4  # the paper's A0 is diag(0.81, 0.19, 0) rotated by pi/4 about e3
#: An energy-equivalent law matches the tensorial dissipation to round-off (relative).
EXACT_TOL = 1e-10
#: A surrogate "reproduces" a tensorial squeeze result when it agrees within 1 % (relative).
AGREE_TOL = 0.01


def models() -> dict[str, Any]:
    """The models compared, by label; ``tensorial`` is the reference."""
    return {
        "tensorial": Tensorial(eta=ETA, beta=BETA),
        "newtonian": Newtonian(eta=ETA),
        "iiso": IISO(eta=ETA, beta=BETA),
        "iiso_tseng": IISOTseng(eta=ETA, beta=BETA),
        "threshold": ThresholdModel(eta=ETA, beta=BETA),
        "kinematic": KinematicSurrogate(eta=ETA, beta=BETA),
        "kinematic_hadamard": KinematicSurrogate(eta=ETA, beta=BETA, form="hadamard"),
    }


def material_A0() -> np.ndarray:
    """``A0`` in its material frame, ``diag(0.81, 0.19, 0)`` (paper Sec. 4.2)."""
    return np.diag([0.81, 0.19, 0.0])


def paper_A0() -> np.ndarray:
    """The paper's ``A0``: the material one rotated by ``pi/4`` about ``e3``."""
    return rotate2(material_A0(), rotation_matrix(ANGLE))


# ------------------------------------------------------------------------------ homogeneous flows
def _sym(i: int, j: int) -> np.ndarray:
    E = np.zeros((3, 3))
    E[i, j] = E[j, i] = 1.0
    return E


def homogeneous_rates() -> dict[str, np.ndarray]:
    """Unit homogeneous rates in the material frame (``e1`` the major fibre direction)."""
    return {
        "shear_12": 0.5 * _sym(0, 1),  # in-plane shear along the fibres
        "shear_13": 0.5 * _sym(0, 2),  # plate shear along the fibres (no-slip layers)
        "shear_23": 0.5 * _sym(1, 2),  # plate shear across the fibres
        "ext_1": np.diag([1.0, -0.5, -0.5]),  # uniaxial extension along the fibres
        "ext_2": np.diag([-0.5, 1.0, -0.5]),  # uniaxial extension across the fibres
        "biax_3": np.diag([0.5, 0.5, -1.0]),  # equibiaxial: the lubricated squeeze
    }


def _stress_error(m: Any, ref: Any, D: np.ndarray, AA: np.ndarray) -> np.ndarray:
    t, tr = m.stress(D, AA), ref.stress(D, AA)
    return np.linalg.norm(t - tr, axis=(-2, -1)) / np.linalg.norm(tr, axis=(-2, -1))


def homogeneous(mods: dict[str, Any], AA: np.ndarray) -> dict[str, dict[str, float]]:
    """Stress error and dissipation mismatch of every model in each homogeneous flow."""
    ref = mods["tensorial"]
    out: dict[str, dict[str, float]] = {}
    for name, m in mods.items():
        row = {}
        for flow, D in homogeneous_rates().items():
            row[f"{flow}_stress_err"] = float(_stress_error(m, ref, D, AA))
            row[f"{flow}_diss"] = float(dissipation_mismatch(m, D, AA, beta=BETA))
        out[name] = row
    return out


def random_states(n: int, seed: int = 18) -> tuple[np.ndarray, np.ndarray]:
    """``n`` random rates ``D`` and IBOF ``AA`` of random orientations ``A``."""
    rng = np.random.default_rng(seed)
    lam = rng.dirichlet(np.ones(3), size=n)
    Q, _ = np.linalg.qr(rng.normal(size=(n, 3, 3)))
    A = np.einsum("nia,na,nja->nij", Q, lam, Q)
    D = rng.normal(size=(n, 3, 3))
    return 0.5 * (D + np.swapaxes(D, -1, -2)), closure(A, "IBOF")


def disk(mods: dict[str, Any], n_phi: int) -> dict[str, float]:
    """Largest stress error over the circumference for the disk rate (eq. 23, ``xi = 0``)."""
    phi = np.linspace(0.0, np.pi / 2, n_phi)
    D = disk_rate(0.0, phi)
    AA = np.broadcast_to(AA_UD, (n_phi, 3, 3, 3, 3))
    return {n: float(np.max(_stress_error(m, mods["tensorial"], D, AA))) for n, m in mods.items()}


def strong_ellipticity(model: Any, AA: np.ndarray, sizes: tuple[int, int, int]) -> float:
    """``min over D, m perp n`` of ``LH / eta`` (:func:`fiberflow.ellipticity.lh_min_over_rates`
    with ``sizes = (n_rates, n_dirs, n_refine)``). For the Newtonian and tensorial laws with a
    constant ``eta`` the tangent does not depend on ``D``, so one rate gives the minimum
    (:func:`fiberflow.ellipticity.lh_min`; the sampled search over rates would repeat it)."""
    if type(model) in (Newtonian, Tensorial) and isinstance(model.eta, float | int):
        return float(lh_min(model, np.diag([0.5, 0.5, -1.0]), AA, n_dirs=2 * sizes[1]).value)
    n_rates, n_dirs, n_refine = sizes
    return float(lh_min_over_rates(model, AA, n_rates=n_rates, n_dirs=n_dirs,
                                   n_refine=n_refine).value)  # fmt: skip


# --------------------------------------------------------------------------------- squeeze flows
@dataclass
class Squeeze:
    """Closed-form squeeze results of one model."""

    lub: Any
    noslip: Any
    lub_diss: float
    g_ratio0: float


def squeezes(mods: dict[str, Any], n: int) -> dict[str, Squeeze]:
    """Lubricated (50 %) and Ericsson (14 %, ``chi = 3``) closed forms for every model."""
    from fiberflow.analytic.ericsson import squeeze_noslip, strain_rate_ratio
    from fiberflow.analytic.lubricated import squeeze

    out = {}
    for name, m in mods.items():
        lub = squeeze(paper_A0(), m, compression=0.5, n=n)
        AA = closure(lub.A, "IBOF")
        diss = float(np.max(np.abs(dissipation_mismatch(m, lub.D, AA, beta=BETA))))
        ns = squeeze_noslip(paper_A0(), m, compression=0.14, n=max(3, n // 2))
        g0 = strain_rate_ratio(paper_A0(), model=m, h=6.0, r1=30.0, r2=30.0)
        out[name] = Squeeze(lub, ns, diss, float(g0))
    return out


def _axis(res: Any) -> np.ndarray:
    ax = np.asarray(res.semi_axes, dtype=float)
    return ax[:, 0] / ax[:, 1]


# ------------------------------------------------------------------------------------ FE (opt.)
#: FE runs: (boundary condition, compression, maxh in mm, steps); small, the closed forms decide.
#: No-slip maxh 10 instead of 6: a third of the time; the tensorial axis ratio moves by 3e-4, the
#: forces by 2 % (measured), and no claim rests on these runs.
FE_RUNS = (("slip", 0.1, 12.0, 10), ("noslip", 0.05, 10.0, 5))


def fe_runs(mods: dict[str, Any], out: Path, lv: str) -> tuple[dict[str, dict], list[str]]:
    """FE squeeze (:data:`FE_RUNS`) per model: final axis ratio and force; failures are notes."""
    if lv != "full":
        return {}, ["FE part skipped (quick mode: closed forms only)."]
    try:
        from fiberflow.fem.squeeze import simulate
    except ImportError as exc:
        return {}, [f"FE part skipped: fiberflow.fem is not available ({exc})."]
    res: dict[str, dict] = {name: {} for name in mods}
    notes = []
    for bc, comp, maxh, steps in FE_RUNS:
        for name, m in mods.items():
            try:
                r = simulate(paper_A0(), m, bc=bc, compression=comp, maxh=maxh, n_steps=steps,
                             ramp=0.0, progress=False)  # fmt: skip
                ax = np.asarray(r.semi_axes, dtype=float)
                res[name][bc] = (float(ax[-1, 0] / ax[-1, 1]), float(np.asarray(r.force)[-1]))
            except Exception as exc:  # noqa: BLE001 - the FE engine is optional here; reported
                notes.append(f"FE {bc} run of {name} failed: {type(exc).__name__}: {exc}")
    return res, notes


# --------------------------------------------------------------------------------------- the run
def run(out: Path, quick: bool) -> StudyResult:
    """Compare every scalar surrogate with the tensorial model; table, figures, claims."""
    lv = level(quick)
    n_sq, n_rand, n_phi, lh = {
        "tiny": (5, 20, 19, (60, 60, 1)),
        "quick": (11, 200, 91, (300, 200, 2)),
        "full": (26, 2000, 181, (1500, 300, 4)),
    }[lv]
    mods = models()
    AA0 = closure(material_A0(), "IBOF")
    sq = squeezes(mods, n_sq)
    hom = homogeneous(mods, AA0)
    dsk = disk(mods, n_phi)
    D, AA = random_states(n_rand)
    rand_diss = {
        n: float(np.max(np.abs(dissipation_mismatch(m, D, AA, beta=BETA)))) for n, m in mods.items()
    }
    # against each model's own tensorial reference (beta(gdot) for IISO-Tseng): eq. 6 identity
    identity = {n: float(np.max(np.abs(dissipation_mismatch(m, D, AA)))) for n, m in mods.items()}
    rand_err = {n: float(np.median(_stress_error(m, mods["tensorial"], D, AA)))
                for n, m in mods.items()}  # fmt: skip
    had_err = float(np.max(_stress_error(mods["kinematic_hadamard"], mods["tensorial"], D, AA)))
    lh_min = {n: strong_ellipticity(m, AA0, lh) for n, m in mods.items()}
    fe, fe_notes = fe_runs(mods, out, lv)
    table = _table(mods, sq, hom, dsk, (rand_diss, rand_err), lh_min, fe)
    data = [write_csv(out / "surrogates.csv", list(table[0]), [list(r.values()) for r in table])]
    data.append(write_text(out / "surrogates_table.md", _markdown(table)))
    conclusion = _conclusion(table)
    data.append(write_text(out / "conclusion.txt", conclusion + "\n"))
    figures = _plot(sq, out)
    claims = _claims(table, identity, rand_diss, had_err)
    caveat = (
        "Ericsson's closed-form force takes the plate-shear viscosity from the midplane tangent"
        " C_a3a3; for surrogates whose scalar depends on the direction of D (IISO and the others)"
        " the shear layers' own rate is not used, so noslip_force_ratio_0 overstates their force;"
        " the FE columns (fe_noslip_force_ratio) do not make this approximation."
    )
    notes = [conclusion, caveat, *fe_notes]
    return StudyResult(data=data, figures=figures, claims=claims, notes=notes)


def _table(mods, sq, hom, dsk, rand, lh_min, fe) -> list[dict[str, Any]]:
    t = sq["tensorial"]
    rand_diss, rand_err = rand
    nan = (float("nan"), float("nan"))
    rows = []
    for name in mods:
        s = sq[name]
        fe_s, fe_n = (fe.get(name, {}).get(bc, nan) for bc in ("slip", "noslip"))
        ref_s, ref_n = (fe.get("tensorial", {}).get(bc, nan) for bc in ("slip", "noslip"))
        rows.append({
            "model": name,
            "lub_axis_ratio": float(_axis(s.lub)[-1]),
            "lub_force_ratio_0": float(s.lub.force[0] / t.lub.force[0]),
            "lub_force_ratio_end": float(s.lub.force[-1] / t.lub.force[-1]),
            "lub_diss_mismatch": s.lub_diss,
            "noslip_g1_g2_0": s.g_ratio0,
            "noslip_axis_ratio": float(_axis(s.noslip)[-1]),
            "noslip_force_ratio_0": float(s.noslip.force[0] / t.noslip.force[0]),
            "shear_12_stress_err": hom[name]["shear_12_stress_err"],
            "shear_13_stress_err": hom[name]["shear_13_stress_err"],
            "ext_1_stress_err": hom[name]["ext_1_stress_err"],
            "shear_13_diss": hom[name]["shear_13_diss"],
            "ext_1_diss": hom[name]["ext_1_diss"],
            "disk_stress_err": dsk[name],
            "random_diss_mismatch": rand_diss[name],
            "random_stress_err_median": rand_err[name],
            "lh_min": lh_min[name],
            "fe_lub_axis_ratio": fe_s[0],
            "fe_lub_force_ratio": fe_s[1] / ref_s[1],
            "fe_noslip_axis_ratio": fe_n[0],
            "fe_noslip_force_ratio": fe_n[1] / ref_n[1],
        })  # fmt: skip
    return rows


def _markdown(table: list[dict[str, Any]]) -> str:
    cols = list(table[0])
    lines = ["| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
    for r in table:
        cells = [r["model"]] + [f"{r[c]:.4g}" for c in cols[1:]]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def _agrees(r: dict[str, Any], t: dict[str, Any], key: str) -> bool:
    return abs((r[key] - 1.0) - (t[key] - 1.0)) <= AGREE_TOL * max(abs(t[key] - 1.0), 1e-12)


def _conclusion(table: list[dict[str, Any]]) -> str:
    """The verdict, from the numbers: which surrogate reproduces which tensorial result."""
    t = next(r for r in table if r["model"] == "tensorial")
    parts = []
    for r in table:
        if r["model"] == "tensorial":
            continue
        lub = _agrees(r, t, "lub_axis_ratio")
        ns = _agrees(r, t, "noslip_axis_ratio")
        what = ("both squeeze shapes" if lub and ns else "the lubricated shape only" if lub
                else "the no-slip shape only" if ns else "neither squeeze shape")  # fmt: skip
        parts.append(
            f"{r['model']}: reproduces {what} (ellipticity - 1: lubricated "
            f"{r['lub_axis_ratio'] - 1:.3g} vs {t['lub_axis_ratio'] - 1:.3g}, no-slip "
            f"{r['noslip_axis_ratio'] - 1:.3g} vs {t['noslip_axis_ratio'] - 1:.3g}); force ratio "
            f"lubricated {r['lub_force_ratio_0']:.3g}, no-slip {r['noslip_force_ratio_0']:.3g}; "
            f"dissipation mismatch (random states) {r['random_diss_mismatch']:.2g}; "
            f"median stress error (random states) {r['random_stress_err_median']:.2g}; min LH/eta "
            f"{r['lh_min']:.3g}"
            + (f"; FE axis ratio lubricated {r['fe_lub_axis_ratio']:.4g} (tensorial "
               f"{t['fe_lub_axis_ratio']:.4g}), no-slip {r['fe_noslip_axis_ratio']:.4g} "
               f"({t['fe_noslip_axis_ratio']:.4g})" if np.isfinite(r["fe_lub_axis_ratio"]) else "")
        )  # fmt: skip
    both = [r["model"] for r in table if r["model"] != "tensorial"
            and _agrees(r, t, "lub_axis_ratio") and _agrees(r, t, "noslip_axis_ratio")]  # fmt: skip
    scalar = [m for m in both if m != "kinematic_hadamard"]
    head = (
        f"Surrogates reproducing both tensorial squeeze shapes within {AGREE_TOL:.0%}: "
        f"{', '.join(both) or 'none'}"
        + (
            "; of these, only kinematic_hadamard, which is the tensorial model itself for an"
            " orthotropic closure (six rate weights), and no restricted scalar surrogate."
            if both and not scalar
            else "."
        )
    )
    lost = [r["model"] for r in table if r["lh_min"] < 0.0]
    cost = (
        "Cost: not strongly elliptic (min LH/eta < 0) for "
        f"{', '.join(lost) or 'none'}; the kinematic surrogates also need a solver that lets the"
        " user replace the rate of strain (paper Sec. 6), which commercial isotropic codes do not."
    )
    return head + "\n" + cost + "\n" + "\n".join(parts)


def _claims(table, identity, rand_diss, had_err) -> list[Claim]:
    by = {r["model"]: r for r in table}
    t = by["tensorial"]
    equiv = ["iiso", "iiso_tseng", "kinematic", "kinematic_hadamard"]
    coaxial = ["newtonian", "iiso", "iiso_tseng", "threshold"]
    circ = {m: abs(by[m]["lub_axis_ratio"] - 1.0) for m in coaxial}
    kin_lub = max(abs(by["kinematic"]["lub_axis_ratio"] / t["lub_axis_ratio"] - 1.0),
                  abs(by["kinematic"]["lub_force_ratio_end"] - 1.0))  # fmt: skip
    return [
        Claim(
            "surrogates-energy-equivalent",
            "Sec. 3, eq. 6; Sec. 6",
            "IISO, IISO-Tseng (against beta(gdot)) and the kinematically informed surrogate"
            " dissipate exactly what the tensorial model dissipates, at every state",
            {f"max |mismatch| {m}": identity[m] for m in equiv},
            f"<= {EXACT_TOL:g} (round-off)",
            all(identity[m] <= EXACT_TOL for m in equiv),
        ),
        Claim(
            "threshold-not-conservative",
            "Sec. 1.1, ref. [26]",
            "The threshold model is not thermodynamically conservative",
            {"max |dissipation mismatch|, random states": rand_diss["threshold"],
             "mismatch in shear_13": by["threshold"]["shear_13_diss"]},  # fmt: skip
            ">= 0.01 somewhere",
            rand_diss["threshold"] >= 0.01,
        ),
        Claim(
            "coaxial-surrogates-circular",
            "Sec. 4.1, eq. 12",
            "Every coaxial scalar surrogate keeps the lubricated cylinder circular",
            {f"|axis ratio - 1| {m}": v for m, v in circ.items()},
            "<= 1e-8",
            max(circ.values()) <= 1e-8,
        ),
        Claim(
            "kinematic-reproduces-lubricated",
            "Sec. 6 (kinematically informed surrogate)",
            "The congruence-restricted kinematic surrogate reproduces the tensorial lubricated"
            " squeeze (shape and force)",
            {"max rel. deviation (axis ratio, final force)": kin_lub},
            "<= 1e-6",
            kin_lub <= 1e-6,
        ),
        Claim(
            "hadamard-is-tensorial",
            "Sec. 6; principal_weights",
            "The unrestricted rate rescaling (six weights) gives back the tensorial stress for an"
            " orthotropic closure",
            {"max rel. stress error, random states": had_err},
            f"<= {EXACT_TOL:g}",
            had_err <= EXACT_TOL,
        ),
    ]


def _plot(sq: dict[str, Squeeze], out: Path) -> list[Path]:
    plt = pyplot()
    fig, axes = plt.subplots(1, 3, figsize=(12, 3.6))
    order = [n for n in sq if n != "tensorial"] + ["tensorial"]  # the reference on top
    for name in order:
        s = sq[name]
        kw = {"color": "k", "ls": "--", "lw": 2.0} if name == "tensorial" else {"lw": 1.2}
        axes[0].plot(100 * s.lub.compression, _axis(s.lub), label=name, **kw)
        axes[1].plot(100 * s.noslip.compression, _axis(s.noslip), label=name, **kw)
        axes[2].semilogy(100 * s.lub.compression, s.lub.force, label=name, **kw)
    axes[0].set(xlabel="compression (%)", ylabel="major / minor axis", title="lubricated")
    axes[1].set(xlabel="compression (%)", ylabel="major / minor axis", title="no-slip (Ericsson)")
    axes[2].set(xlabel="compression (%)", ylabel="force (N)", title="lubricated force")
    axes[0].legend(fontsize=7)
    fig.tight_layout()
    return save_figure(fig, out / "surrogates")
