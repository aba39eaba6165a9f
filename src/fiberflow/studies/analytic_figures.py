"""Figures of the analytic part of the paper: Figs. 2, 8a/b, lubricated and no-slip squeeze.

Each function takes an output folder, writes ``<name>.png``, ``<name>.pdf`` and ``<name>.csv`` there
and returns ``{"data": ..., "paths": [...]}``. The squeeze figures use the paper's set-up (Sec.
4.2): cylinder 6 mm x 60 mm, ``A0 = diag(0.81, 0.19, 0)`` rotated by ``pi/4`` about ``e3``,
``R_s = 100`` (``beta = 99``), Folgar-Tucker ``xi = 1``, ``C_I = 0.01``, IBOF; ``eta = 1e5 Pa s``
and a plate speed of 1 mm/s (forces scale with both, shapes do not).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from ..analytic import cgd, ericsson, lubricated  # noqa: E402
from .base import save_figure, write_csv  # noqa: E402

__all__ = ["fig2", "fig8a", "fig8b", "lubricated_figure", "noslip_figure", "PAPER_SETUP"]

PAPER_SETUP: dict[str, Any] = {
    "beta": 99.0,
    "eta": 1.0e5,
    "xi": 1.0,
    "Ci": 0.01,
    "closure": "IBOF",
    "h0": 6.0,
    "r0": 30.0,
    "plate_speed": 1.0,
}
MODELS = ("newtonian", "iiso", "tensorial")
LABELS = {"newtonian": "Newtonian", "iiso": "IISO", "tensorial": "fully tensorial"}
STYLE = {
    "newtonian": {"color": "0.45", "ls": ":"},
    "iiso": {"color": "tab:blue", "ls": "-"},
    "tensorial": {"color": "tab:red", "ls": "--"},
}


def _out(out: str | Path) -> Path:
    path = Path(out)
    path.mkdir(parents=True, exist_ok=True)
    return path


def fig2(out: str | Path, chis: tuple[float, ...] = (3, 4, 6, 9, 18)) -> dict[str, Any]:
    """Paper Fig. 2: normalized in-plane velocity ``1 - f(x3)`` over the half height (eq. 14)."""
    out = _out(out)
    h = 1.0
    x3 = np.linspace(0.0, h / 2, 201)
    prof = {chi: 1.0 - ericsson.profile(x3, h, chi) for chi in chis}
    fig, ax = plt.subplots(figsize=(5.0, 3.6))
    for chi, y in prof.items():
        ax.plot(y, x3 / h, label=rf"$\chi = {chi:g}$")
    ax.plot(np.r_[1.0, 1.0], [0.0, 0.5], "k--", lw=1, label=r"lubricated ($\chi\to\infty$)")
    ax.set_xlabel(r"$1 - f(x_3)$  ($u_1 / (\dot\gamma_1 x_1)$, -)")
    ax.set_ylabel(r"$x_3 / h$ (-)")
    ax.set_xlim(0, 1.05)
    ax.set_ylim(0, 0.5)
    ax.set_title("Through-thickness profile, eq. 14")
    ax.legend(fontsize=8, loc="lower left")
    ax.grid(alpha=0.3)
    paths = save_figure(fig, out / "fig2_profiles")
    rows = zip(x3 / h, *prof.values(), strict=True)
    paths.append(
        write_csv(out / "fig2_profiles.csv", ["x3/h"] + [f"chi={c:g}" for c in chis], rows)
    )
    return {"data": {"x3_over_h": x3 / h, "one_minus_f": prof}, "paths": paths}


def fig8a(out: str | Path) -> dict[str, Any]:
    """Paper Fig. 8a: stretching kernel (eq. 25) over ``phi`` for several ``xi``."""
    out = _out(out)
    d = cgd.fig8_data()
    fig, ax = plt.subplots(figsize=(5.0, 3.6))
    for xi, k in zip(d["xis"], d["kernel"], strict=True):
        ax.plot(np.degrees(d["phi"]), k, label=rf"$\xi = {xi:g}$")
    ax.set_xlabel(r"circumferential angle $\varphi$ (deg)")
    ax.set_ylabel(r"stretching kernel $d : \mathbb{A}[d]$ (-)")
    ax.set_xlim(0, 90)
    ax.set_xticks([0, 15, 30, 45, 60, 75, 90])
    ax.set_title(r"CGD, fibres along $e_1$ (eq. 25)")
    ax.legend(fontsize=8, ncol=2)
    ax.grid(alpha=0.3)
    paths = save_figure(fig, out / "fig8a_kernel")
    rows = zip(d["phi"], *d["kernel"], strict=True)
    header = ["phi_rad"] + [f"xi={x:g}" for x in d["xis"]]
    paths.append(write_csv(out / "fig8a_kernel.csv", header, rows))
    return {"data": d, "paths": paths}


def fig8b(out: str | Path) -> dict[str, Any]:
    """Paper Fig. 8b: kernel ratio between ``phi = 0`` and ``pi/2`` over ``xi``: ``(xi - 1)^2``."""
    out = _out(out)
    d = cgd.fig8_data()
    fig, ax = plt.subplots(figsize=(5.0, 3.6))
    ax.plot(d["xi"], d["ratio"], "k-", label=r"$(\xi - 1)^2$")
    ax.axhline(1.0, color="0.5", lw=0.8)
    ax.axvline(2.0, color="0.5", lw=0.8, ls=":")
    ax.plot([0.3], [(0.3 - 1) ** 2], "o", color="tab:red", label=r"$\xi = 0.3$ (Favaloro et al.)")
    ax.set_xlabel(r"perturbation magnitude $\xi$ (-)")
    ax.set_ylabel(r"$d:\mathbb{A}[d](\varphi=0)\ /\ d:\mathbb{A}[d](\varphi=\pi/2)$ (-)")
    ax.set_xlim(d["xi"][0], d["xi"][-1])
    ax.set_title("CGD kernel ratio (eq. 25)")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    paths = save_figure(fig, out / "fig8b_ratio")
    paths.append(
        write_csv(out / "fig8b_ratio.csv", ["xi", "ratio"], zip(d["xi"], d["ratio"], strict=True))
    )
    return {"data": d, "paths": paths}


def _ellipse(a: float, b: float, ang: float) -> tuple[np.ndarray, np.ndarray]:
    t = np.linspace(0, 2 * np.pi, 241)
    ang = 0.0 if not np.isfinite(ang) else ang
    x, y = a * np.cos(t), b * np.sin(t)
    return x * np.cos(ang) - y * np.sin(ang), x * np.sin(ang) + y * np.cos(ang)


def _squeeze_figure(results: dict[str, Any], title: str, r0: float, stem: Path) -> list[Path]:
    from matplotlib.ticker import FuncFormatter

    fig, axs = plt.subplots(1, 3, figsize=(13.5, 4.2))
    for m, r in results.items():
        st, lab = STYLE[m], LABELS[m]
        c = 100 * r.compression
        circle = np.allclose(r.semi_axes[:, 0], r.semi_axes[:, 1], rtol=1e-8)
        axs[0].plot(c, r.semi_axes[:, 0], label=lab + (" (circle)" if circle else ", major"), **st)
        if not circle:
            axs[0].plot(c, r.semi_axes[:, 1], lw=0.9, label=f"{lab}, minor", **st)
        axs[1].plot(c, r.force / 1e3, label=lab, **st)
        x, y = _ellipse(*r.semi_axes[-1], r.angle[-1])
        a, b = r.semi_axes[-1]
        axs[2].plot(x, y, label=f"{lab} (a/b = {a / b:.3f})", **st)
    xc, yc = _ellipse(r0, r0, 0.0)
    axs[2].plot(xc, yc, color="k", lw=0.8, label="initial")
    w, v = np.linalg.eigh(lubricated.paper_A0()[:2, :2])
    arrow = 0.6 * r0 * v[:, -1]
    axs[2].annotate("", xy=tuple(arrow), xytext=(0, 0), arrowprops={"arrowstyle": "->"})
    axs[2].text(*(0.15 * r0 * v[:, -1] + [0.05 * r0, -0.12 * r0]), "fibres", fontsize=8)
    axs[0].set_ylabel("semi-axes (mm)")
    axs[0].set_title("Newtonian and IISO coincide", fontsize=9)
    axs[1].set_ylabel("compression force (kN)")
    axs[1].set_yscale("log")
    fmt = FuncFormatter(lambda y, _: f"{y:g}")
    axs[1].yaxis.set_major_formatter(fmt)
    axs[1].yaxis.set_minor_formatter(fmt)
    axs[1].tick_params(axis="y", which="minor", labelsize=7)
    for ax in axs[:2]:
        ax.set_xlabel(r"compression $1 - h/h_0$ (%)")
        ax.grid(alpha=0.3, which="both")
        ax.legend(fontsize=8)
    axs[2].set_aspect("equal")
    axs[2].set_xlabel(r"$x_1$ (mm)")
    axs[2].set_ylabel(r"$x_2$ (mm)")
    axs[2].set_title(f"top view at {100 * results['tensorial'].compression[-1]:.0f} %", fontsize=10)
    axs[2].legend(fontsize=7, loc="lower left", framealpha=0.9)
    axs[2].grid(alpha=0.3)
    lim = 1.05 * max(r.semi_axes[-1, 0] for r in results.values())
    axs[2].set_xlim(-lim, lim)
    axs[2].set_ylim(-1.35 * lim, lim)
    fig.suptitle(title, fontsize=11)
    fig.tight_layout()
    return save_figure(fig, stem)


def _rows(results: dict[str, Any]) -> tuple[list[str], list[list[float]]]:
    header = ["compression"]
    cols = [next(iter(results.values())).compression]
    for m, r in results.items():
        header += [f"{m}_major_mm", f"{m}_minor_mm", f"{m}_angle_rad", f"{m}_force_N"]
        cols += [r.semi_axes[:, 0], r.semi_axes[:, 1], r.angle, r.force]
    return header, [list(row) for row in zip(*cols, strict=True)]


def lubricated_figure(out: str | Path, n: int = 51, compression: float = 0.5) -> dict[str, Any]:
    """Lubricated squeeze (paper Sec. 4.1 and Figs. 4, 6): semi-axes, force and final top view."""
    out = _out(out)
    p = PAPER_SETUP
    res = {
        m: lubricated.squeeze(lubricated.paper_A0(), m, compression=compression, n=n, **p)
        for m in MODELS
    }
    title = (
        r"Lubricated squeeze, $A_0$ = diag(0.81, 0.19, 0) rotated by $\pi/4$, $R_s$ = 100,"
        r" FT $C_I$ = 0.01, IBOF, $\eta$ = 1e5 Pa s, 1 mm/s"
    )
    paths = _squeeze_figure(res, title, p["r0"], out / "lubricated_squeeze")
    header, rows = _rows(res)
    paths.append(write_csv(out / "lubricated_squeeze.csv", header, rows))
    return {"data": res, "paths": paths}


def noslip_figure(
    out: str | Path, n: int = 29, compression: float = 0.14, chi: float = 3.0
) -> dict[str, Any]:
    """Non-lubricated squeeze in Ericsson's model (eqs. 13-21; paper Figs. 5, 6)."""
    out = _out(out)
    p = PAPER_SETUP
    res = {
        m: ericsson.squeeze_noslip(
            lubricated.paper_A0(), m, compression=compression, chi=chi, n=n, **p
        )
        for m in MODELS
    }
    title = (
        rf"Non-lubricated squeeze (Ericsson's model, $\chi$ = {chi:g}), paper set-up,"
        r" $\eta$ = 1e5 Pa s, 1 mm/s"
    )
    paths = _squeeze_figure(res, title, p["r0"], out / "noslip_squeeze")
    header, rows = _rows(res)
    paths.append(write_csv(out / "noslip_squeeze.csv", header, rows))
    return {"data": res, "paths": paths}
