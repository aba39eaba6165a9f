"""The ``fiberflow`` command line.

Exit codes: 0 success; 1 the run finished but a claim failed or a study errored; 2 bad usage or an
invalid case file; 3 a component this command needs is not installed or not written yet; 4 the
computation itself failed; 130 interrupted by Ctrl-C (a checkpoint is kept where the run
supports it).
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

EXIT_OK = 0
EXIT_CLAIMS = 1
EXIT_USAGE = 2
EXIT_UNAVAILABLE = 3
EXIT_FAILED = 4
EXIT_INTERRUPTED = 130


def _console() -> Any:
    from rich.console import Console

    return Console()


def _err(msg: str) -> None:
    print(f"fiberflow: error: {msg}", file=sys.stderr)


# ----------------------------------------------------------------------------------------- demo
def cmd_demo(args: argparse.Namespace) -> int:
    """Run the built-in orientation + viscosity demo, print a table, save a plot."""
    from rich.table import Table

    from fiberflow import demo

    if not args.rs > 0.0:
        _err(f"--rs must be a positive number (R_s = 1 + beta), got {args.rs!r}")
        return EXIT_USAGE
    try:
        res = demo.run(Path(args.out), beta=args.rs - 1.0)
    except demo.DemoUnavailable as exc:
        _err(str(exc))
        return EXIT_UNAVAILABLE
    table = Table(
        title=f"Folgar-Tucker in simple shear (xi=1, C_I=0.01, IBOF), IISO with R_s={args.rs:g}"
    )
    for h in res.header:
        table.add_column(h, justify="right")
    for row in res.rows:
        table.add_row(*(f"{x:.4g}" for x in row))
    con = _console()
    con.print(table)
    con.print("IISO: one scalar viscosity per (A, D), stress stays coaxial with D.")
    for f in res.files:
        con.print(f"wrote {f}")
    return EXIT_OK


def _add_demo(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "demo",
        help="a seconds-long orientation + viscosity demo (table and plot)",
        description=cmd_demo.__doc__,
    )
    p.add_argument("--out", default="fiberflow-demo", help="output folder (default: %(default)s)")
    p.add_argument(
        "--rs",
        type=float,
        default=100.0,
        help="anisotropy ratio R_s = 1 + beta (default: %(default)s)",
    )
    p.set_defaults(func=cmd_demo)


# ------------------------------------------------------------------------------------ reproduce
def _claims_table(outcomes: list) -> Any:
    from rich.table import Table

    table = Table(title="Claims of the paper")
    for col in ("study", "claim", "paper", "held"):
        table.add_column(col)
    from fiberflow.report import claim_word

    colour = {"held": "green", "failed": "red"}
    for o in outcomes:
        for c in o.claims:
            held = f"[{colour.get(c.verdict, 'magenta')}]{claim_word(c)}[/]"
            table.add_row(o.name, f"{c.name}: {c.statement}", c.reference, held)
        if o.status == "errored":
            err = o.error or ""
            err = err if len(err) <= 160 else err[:157] + "..."
            table.add_row(o.name, err, o.reference, "[yellow]ERRORED[/]")
    return table


def _announce(con: Any, n: int) -> tuple[Any, Any]:
    counter = {"i": 0}

    def on_start(study: Any) -> None:
        counter["i"] += 1
        con.print(f"[bold][{counter['i']}/{n}] {study.name}[/]: {study.title} ({study.reference})")

    def on_done(outcome: Any) -> None:
        from fiberflow.report import study_status

        word = {"ok": "[green]ok[/]", "failed": "[red]a claim failed[/]",
                "unconverged": "[magenta]a claim is unconverged[/]",
                "undecided": "[magenta]a claim is undecided within its error bar[/]"}.get(
            study_status(outcome), "[yellow]errored[/]")  # fmt: skip
        err = outcome.error or ""
        extra = f" - {err if len(err) <= 300 else err[:297] + '...'}" if err else ""
        con.print(f"    {word} ({outcome.wall_s:.1f} s){extra}")

    return on_start, on_done


def _not_run(studies: Sequence[Any], done: Sequence[Any]) -> list[Any]:
    """ERRORED outcomes for the studies an interruption kept from running (never hidden)."""
    from fiberflow.report import ERRORED, StudyOutcome

    finished = {o.name for o in done}
    return [StudyOutcome(s.name, s.title, s.reference, ERRORED, 0.0,
                         error="not run: interrupted (rerun with --resume)")
            for s in studies if s.name not in finished]  # fmt: skip


def cmd_reproduce(args: argparse.Namespace) -> int:
    """Run every study of the paper; write figures, data, report.md and report.html."""
    import time

    from fiberflow import report
    from fiberflow.studies import registry

    out = Path(args.out)
    # The Sec. 6 studies (disk, artifacts) belong to the full reproduction; --quick keeps to the
    # paper's figures (its 5-minute budget) unless --extras asks for them.
    extras = args.extras or not (args.quick or args.tiny)
    try:
        studies = registry.select(args.only, extras)
    except ValueError as exc:
        _err(str(exc))
        return EXIT_USAGE
    mode = "tiny (test)" if args.tiny else ("quick" if args.quick else "default")
    con = _console()
    on_start, on_done = _announce(con, len(studies))
    outcomes: list = []
    t0 = time.perf_counter()
    interrupted = False
    try:
        registry.run_all(
            out,
            args.quick,
            names=args.only,
            extras=extras,
            tiny=args.tiny,
            resume=args.resume,
            on_start=on_start,
            on_done=on_done,
            progress=not args.no_progress,
            outcomes=outcomes,
            jobs=args.jobs,
        )
    except KeyboardInterrupt:
        interrupted = True
        outcomes += _not_run(studies, outcomes)
        rank = {s.name: i for i, s in enumerate(studies)}
        outcomes.sort(key=lambda o: rank.get(o.name, len(rank)))
    wall = time.perf_counter() - t0
    meta = report.default_meta(mode + (", INTERRUPTED" if interrupted else ""), wall)
    files = report.write_report(outcomes, out, meta)
    con.print(_claims_table(outcomes))
    fe_header, fe_rows = report.fe_table(outcomes)
    if fe_rows:
        con.print(_table("FE error bars (Richardson estimate, GCI with Fs = 1.25)", fe_header,
                         fe_rows))  # fmt: skip
    for f in files:
        con.print(f"wrote {f}")
    con.print(f"wall time {wall:.1f} s ({mode}), verdict: {report.verdict(outcomes)}")
    if interrupted:
        flags = " --quick" if args.quick else ""
        _err(
            f"interrupted; the report covers the studies finished so far. FE checkpoints are in "
            f"{out / 'fem'}/<case>/checkpoint.npz; resume with: "
            f"fiberflow reproduce{flags} --out {out} --resume"
        )
        return EXIT_INTERRUPTED
    return EXIT_OK if report.verdict(outcomes) == "ok" else EXIT_CLAIMS


def _add_reproduce(sub: argparse._SubParsersAction) -> None:
    from fiberflow.studies import registry
    from fiberflow.studies.registry import STUDIES

    p = sub.add_parser(
        "reproduce",
        help="run every study of the paper and write report.md / report.html",
        description=cmd_reproduce.__doc__
        + " Studies: "
        + ", ".join(f"{s.name} ({s.reference})" for s in STUDIES)
        + ".",
        epilog="Exit code 0 when every claim held, 1 when a claim failed or is unconverged (an "
        "FE number without a trustworthy error bar) or a study errored, 130 when interrupted "
        "(rerun with --resume).",
    )
    p.add_argument(
        "--quick",
        action="store_true",
        help="coarse meshes and few steps (about 1 min on 2 cores; the default mode 8 CPU minutes)",
    )
    p.add_argument(
        "--out", default="results/reproduce", help="output folder (default: %(default)s)"
    )
    p.add_argument("--only", nargs="+", metavar="STUDY", help="run only these studies")
    p.add_argument(
        "--resume",
        action="store_true",
        help="reuse finished FE runs and continue interrupted ones from checkpoints",
    )
    p.add_argument(
        "--extras",
        action="store_true",
        help="with --quick: also run the Sec. 6 studies (disk, artifacts); the default mode "
        "always runs them",
    )
    p.add_argument("--no-progress", action="store_true", help="no progress bars")
    p.add_argument(
        "--jobs",
        type=_positive_int,
        default=registry.cpu_count(),
        metavar="N",
        help="studies run in N worker processes, each with cores/N threads; the report and the "
        "printed lines are those of --jobs 1, which runs them in this process with progress bars "
        "(default: the cores available, %(default)s)",
    )
    p.add_argument("--tiny", action="store_true", help=argparse.SUPPRESS)  # test hook
    p.set_defaults(func=cmd_reproduce)


def _positive_int(text: str) -> int:
    try:
        n = int(text)
    except ValueError:
        n = 0
    if n < 1:
        raise argparse.ArgumentTypeError(f"{text!r} is not a whole number >= 1")
    return n


# -------------------------------------------------------------------------------------- squeeze
def _load_case(path: str, kind: str | None = None) -> Any:
    """The validated case, or ``None`` after printing the error."""
    from fiberflow.case import CaseError, load_case

    try:
        return load_case(path, kind=kind)
    except CaseError as exc:
        _err(str(exc))
        return None


def _table(title: str, header: Sequence[str], rows: Sequence[Sequence[Any]]) -> Any:
    from rich.table import Table

    table = Table(title=title)
    for h in header:
        table.add_column(str(h), justify="right")
    for row in rows:
        table.add_row(*(f"{x:.5g}" if isinstance(x, float) else str(x) for x in row))
    return table


class _Stop(Exception):
    """Ends a command early with an exit code (the message is already printed)."""

    def __init__(self, code: int) -> None:
        super().__init__(code)
        self.code = code


def _squeeze_setup(args: argparse.Namespace) -> tuple[Any, Path, dict[str, Any]]:
    """Validated case, output folder and ``simulate`` keyword arguments, or :class:`_Stop`."""
    from fiberflow.case import CaseError

    case = _load_case(args.case)
    if case is None:
        raise _Stop(EXIT_USAGE)
    if case.is_analytic:
        _err(f"{args.case} has an [analytic] table; run it with: fiberflow analytic {args.case}")
        raise _Stop(EXIT_USAGE)
    out = case.output_folder(args.out)
    if out.exists() and not out.is_dir():
        _err(f"the output folder {out} is an existing file; choose another --out")
        raise _Stop(EXIT_USAGE)
    try:
        case = case.replace(out=out, resume=args.resume, progress=not args.no_progress,
                            overwrite=getattr(args, "overwrite", False),
                            force=getattr(args, "force", False))
        kw = case.simulate_kwargs()
    except CaseError as exc:
        _err(f"{args.case}: {exc}")
        raise _Stop(EXIT_USAGE) from None
    return case, out, kw


def _fem_simulate() -> tuple[Any, type]:
    """``(simulate, SimulationError)`` from the FE module, or :class:`_Stop` if it is missing."""
    try:
        from fiberflow.fem.squeeze import SimulationError, simulate
    except ImportError as exc:
        _err(f"the finite elements are not available ({exc}); install: pip install -e '.[fem]'")
        raise _Stop(EXIT_UNAVAILABLE) from None
    return simulate, SimulationError


def _checkpoint(out: Path) -> tuple[Path, bool]:
    """``(path, exists)`` of the run's checkpoint: ``checkpoint.npz``, or for an MPI run the
    per-rank files as the pattern ``checkpoint-rank*.npz``."""
    ckpt = out / "checkpoint.npz"
    if not ckpt.exists() and any(out.glob("checkpoint-rank*.npz")):
        return out / "checkpoint-rank*.npz", True
    return ckpt, ckpt.exists()


def _interrupted(out: Path, hint: str) -> int:
    ckpt, found = _checkpoint(out)
    if "*" in ckpt.name:
        hint = f"mpirun -np <the same number of ranks> {hint}"
    if found:
        _err(
            f"interrupted; the last finished step is checkpointed in {ckpt}. "
            f"Resume with: {hint} --resume"
        )
    else:
        _err(
            f"interrupted before the first step finished (no checkpoint in {out}); "
            f"rerun with: {hint}"
        )
    return EXIT_INTERRUPTED


def _mpi_root() -> bool:
    """True unless this is a rank other than 0 of an MPI run (those stay silent, write nothing).
    Raises :class:`fiberflow.fem.parallel.MPIError` for an MPI setup the driver refuses."""
    from fiberflow.fem.parallel import check_size, is_root, world

    comm = world()
    check_size(comm)
    return is_root(comm)


def _mpi_error(exc: Exception) -> int:
    """Report an MPI setup error once (rank 0, or every rank if MPI itself is unusable)."""
    from fiberflow.fem.parallel import MPIError, is_root, world

    try:
        root = is_root(world())
    except MPIError:
        root = True
    if root:
        _err(str(exc))
    return EXIT_USAGE


def _mpi_stop(root: bool, msg: str, code: int) -> int:
    """Report ``msg`` (rank 0) and end with ``code``; under MPI an error raised on some ranks
    only is reported by them and aborts every rank (``fiberflow.fem.parallel.stop_together``)."""
    from fiberflow.fem.parallel import rank, stop_together, world

    if root:
        _err(msg)
    comm = world()
    return stop_together(comm, code, report=None if root else
                         lambda: _err(f"rank {rank(comm)}: {msg}"))  # fmt: skip


def cmd_squeeze(args: argparse.Namespace) -> int:
    """Run the finite-element squeeze flow described by a TOML case file (also under
    ``mpirun -np N``: see the README's "Parallel runs and MPI")."""
    from fiberflow.fem.parallel import MPIError
    from fiberflow.studies.base import write_json

    try:
        case, out, kw = _squeeze_setup(args)
        con = _console()
        if args.check:
            con.print_json(data=case.to_dict())
            con.print(f"{args.case}: valid; output would go to {out}")
            return EXIT_OK
        simulate, SimulationError = _fem_simulate()
        root = _mpi_root()
    except _Stop as stop:
        return stop.code
    except MPIError as exc:
        return _mpi_error(exc)
    if root and not (args.resume and (out / "case.json").exists()):  # a resume keeps its case
        try:
            write_json(out / "case.json", case.to_dict())
        except OSError as exc:
            _err(f"cannot write to the output folder {out}: {exc.strerror or exc}")
            return EXIT_USAGE
    from fiberflow.fem.meshing import MeshingError

    hint = f"fiberflow squeeze {args.case}" + (f" --out {args.out}" if args.out else "")
    try:
        res = simulate(**kw)
    except KeyboardInterrupt:
        return _interrupted(out, hint)
    except SimulationError as exc:
        msg = (f"the simulation stopped: {exc}. Change the case (finer steps, smaller "
               f"compression) and rerun, or continue from the checkpoint with: {hint} --resume")
        return _mpi_stop(root, msg, EXIT_FAILED)
    except (ValueError, MPIError, MeshingError) as exc:
        return _mpi_stop(root, f"{args.case}: {exc}", EXIT_USAGE)
    if root:
        _print_squeeze(con, res, out)
    return EXIT_OK


def _print_squeeze(con: Any, res: Any, out: Path) -> None:
    import numpy as np

    ax = np.asarray(res.semi_axes, dtype=float)
    vol = np.asarray(res.volume, dtype=float)
    picks = sorted(set(np.linspace(0, len(ax) - 1, min(6, len(ax))).astype(int).tolist()))
    rows = [
        [
            float(res.compression[k]),
            float(ax[k, 0]),
            float(ax[k, 1]),
            float(ax[k, 0] / ax[k, 1]),
            float(res.force[k]),
        ]
        for k in picks
    ]
    con.print(
        _table(
            "squeeze flow (midplane contour)",
            ["compression", "a_major (mm)", "a_minor (mm)", "aspect", "force (N)"],
            rows,
        )
    )
    con.print(f"volume drift max |V/V0 - 1| = {np.max(np.abs(vol / vol[0] - 1.0)):.3g}")
    if getattr(res, "wall_contact", None) is not None:  # a mold: fill and first contacts
        hits = ", ".join(f"{w} {'none' if c is None else f'{c:.4f}'}"
                         for w, c in res.wall_contact.items())  # fmt: skip
        con.print(f"cavity filled to {res.fill_fraction[-1]:.4f}; first wall contact "
                  f"(compression): {hits}")  # fmt: skip
    if getattr(res, "contact_force", None) is not None:  # plate_contact
        con.print(_contact_line(res))
    ckpt, _ = _checkpoint(out)
    fig = _plot_outlines(res, out / "outline.png")
    con.print(
        f"wrote {out / 'results.json'}, {out / 'vtk'} (ParaView: open squeeze.pvd), {ckpt}, "
        f"{out / 'orientation.csv'}, {fig}"
    )


def _contact_line(res: Any) -> str:
    """The plate contact's summary: first stuck vertex, the stuck surface's share at the end."""
    first = res.info.get("plate_contact")
    when = "nothing stuck" if first is None else f"first stuck vertex at compression {first:.4f}"
    F, Fc = res.force[-1], res.contact_force[-1]
    share = f" ({Fc / F:.2%} of the force)" if F else ""
    return (f"plate contact: {when}; at the end the stuck free surface "
            f"({res.contact_area[-1]:.4g} mm^2) carries {Fc:.4g} N{share}")  # fmt: skip


def _plot_outlines(res: Any, path: Path) -> Path:
    """The midplane outline (the flow front of a charge) at six compressions, seen from above,
    and the force over the compression."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    n = len(res.outline_mid)
    picks = sorted(set(np.linspace(0, n - 1, min(6, n)).astype(int).tolist()))
    fig, (ax, af) = plt.subplots(1, 2, figsize=(9, 4))
    for k in picks:
        xy = np.vstack([res.outline_mid[k], res.outline_mid[k][:1]])
        ax.plot(xy[:, 0], xy[:, 1], lw=1, label=f"c = {res.compression[k]:.3f}")
    ax.set_aspect("equal")
    ax.set_xlabel("x (mm)")
    ax.set_ylabel("y (mm)")
    ax.set_title("midplane outline")
    ax.legend(fontsize=7)
    af.plot(res.compression, res.force, "k-")
    af.set_xlabel("compression 1 - h/h0")
    af.set_ylabel("plate force (N)")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def _add_squeeze(sub: argparse._SubParsersAction) -> None:
    from fiberflow.case import schema_text

    p = sub.add_parser(
        "squeeze",
        help="run a finite-element squeeze-flow case (TOML)",
        description=cmd_squeeze.__doc__ + " Keys of the case file:\n\n" + schema_text("case"),
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog="Exit codes: 0 ok, 2 invalid case file, 3 FE not installed, 4 the simulation "
        "failed (checkpoint kept), 130 interrupted (rerun with --resume).",
    )
    p.add_argument("case", help="the case file (see examples/*.toml)")
    p.add_argument("--out", help="output folder (default: [output] folder, else results/<case>)")
    p.add_argument("--resume", action="store_true", help="continue from the folder's checkpoint")
    p.add_argument("--overwrite", action="store_true",
                   help="replace an earlier run with other parameters in the output folder")
    p.add_argument("--force", action="store_true",
                   help="run even when the mesh's estimated memory exceeds what is available")
    p.add_argument("--check", action="store_true", help="validate the case file and stop")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=cmd_squeeze)


# ------------------------------------------------------------------------------------ converge
def cmd_converge(args: argparse.Namespace) -> int:
    """Run a squeeze case on refined meshes and time steps and give each result an error bar
    (observed order, Richardson estimate, grid-convergence index; fiberflow.verify.converge).
    Writes convergence.json, convergence.csv and a figure per quantity; exit code 1 when a
    quantity does not converge monotonically."""
    from fiberflow.verify import converge

    try:
        case, out, _ = _squeeze_setup(args)
        _fem_simulate()
    except _Stop as stop:
        return stop.code
    try:
        study = converge(case, out, levels=args.levels, ratio=args.ratio,
                         time_levels=args.time_levels, quantities=args.quantities,
                         progress=not args.no_progress)  # fmt: skip
    except ValueError as exc:
        _err(f"{args.case}: {exc}")
        return EXIT_USAGE
    con = _console()
    rows = [[fam, q, f"{e.estimate:.6g}", f"{e.error:.2g}", f"{e.order:.2f}",
             "yes" if e.converged else "NO"]
            for fam, est in (("mesh", study.mesh), ("time", study.time))
            for q, e in est.items() if not hasattr(e.estimate, "__len__")]  # fmt: skip
    con.print(_table("convergence (Richardson estimate, GCI error bar)",
                     ["levels", "quantity", "estimate", "error", "order", "converged"], rows))
    crossed = [(k, m["plate_crossing"]) for k, m in enumerate(study.levels)
               if m.get("plate_crossing") is not None]  # fmt: skip
    for k, c in crossed:
        con.print(f"[yellow]mesh level {k}: the free surface passed through a plate from "
                  f"compression {c:.4g} on (no plate contact in the model)[/]")  # fmt: skip
    con.print(f"wrote {out / 'convergence.json'}")
    ok = all(e.converged for est in (study.mesh, study.time) for e in est.values())
    return EXIT_OK if ok else EXIT_CLAIMS


def _add_converge(sub: argparse._SubParsersAction) -> None:
    from fiberflow.verify import QUANTITIES

    p = sub.add_parser("converge", help="error bars: a squeeze case on refined meshes and steps",
                       description=cmd_converge.__doc__)  # fmt: skip
    p.add_argument("case", help="the squeeze case file")
    p.add_argument("--out", help="output folder (default: [output] folder, else results/<case>)")
    p.add_argument("--levels", type=int, default=4, help="mesh levels (>= 3, default 4)")
    p.add_argument("--ratio", type=float, default=2**0.5, help="refinement ratio (default 1.41)")
    p.add_argument("--time-levels", type=int, default=3,
                   help="step sizes (>= 3, default 3; 0: mesh levels only)")
    p.add_argument("--quantities", nargs="+", choices=QUANTITIES, help="default: all")
    p.add_argument("--no-progress", action="store_true", help="no progress bars")
    p.set_defaults(func=cmd_converge, resume=True)


# ------------------------------------------------------------------------------------- analytic
def cmd_analytic(args: argparse.Namespace) -> int:
    """Run a closed-form study of the paper, or the [analytic] table of a case file."""
    from fiberflow.case import ANALYTIC_STUDIES

    target = args.target
    con = _console()
    if target in ANALYTIC_STUDIES:
        return _analytic_paper(con, target, args)
    if not target.endswith(".toml") and not Path(target).exists():
        _err(
            f"unknown analytic study {target!r}; expected one of {', '.join(ANALYTIC_STUDIES)} "
            "or a case file (.toml) with an [analytic] table"
        )
        return EXIT_USAGE
    case = _load_case(target)
    if case is None:
        return EXIT_USAGE
    if not case.is_analytic:
        _err(
            f'{target} has no [analytic] table; add [analytic] study = "lubricated" (or '
            f"noslip, cgd), or run it with the finite elements: fiberflow squeeze {target}"
        )
        return EXIT_USAGE
    from fiberflow.case import CaseError
    from fiberflow.studies import user_case

    out = Path(args.out) if args.out else case.output_folder()
    try:
        res = user_case.run(case, out)
    except (CaseError, ValueError) as exc:
        _err(f"{target}: {exc}")
        return EXIT_USAGE
    con.print(
        _table(
            f"{case.analytic.study}: {case.title or case.name}",
            res.header,
            res.rows,
        )
    )
    for f in res.result.data + res.result.figures:
        con.print(f"wrote {f}")
    return EXIT_OK if all(c.held for c in res.result.claims) else EXIT_CLAIMS


def _analytic_paper(con: Any, name: str, args: argparse.Namespace) -> int:
    from fiberflow.studies.registry import BY_NAME, run_study

    study = BY_NAME["fig8" if name == "cgd" else name]
    out = Path(args.out) if args.out else Path("results") / "analytic"
    outcome = run_study(study, out, not args.full)
    con.print(_claims_table([outcome]))
    if outcome.result:
        for f in outcome.result.data + outcome.result.figures:
            con.print(f"wrote {f}")
    if outcome.status == "errored":
        _err(outcome.traceback or outcome.error or "errored")
        return EXIT_FAILED
    return EXIT_OK if outcome.status == "ok" else EXIT_CLAIMS


def _add_analytic(sub: argparse._SubParsersAction) -> None:
    from fiberflow.case import ANALYTIC_STUDIES

    p = sub.add_parser(
        "analytic",
        help="closed-form studies: lubricated, noslip, cgd, appendix, fig2, or a case",
        description=cmd_analytic.__doc__ + " lubricated: Sec. 4.1 homogeneous squeeze between slip "
        "plates; noslip: Ericsson's non-lubricated model (eqs. 13-21); cgd: the center-gated disk "
        "kernel (eq. 25, Fig. 8); appendix: the vortex of the perturbation; fig2: the profiles.",
        epilog="Exit codes: 0 every claim held, 1 a claim failed, 2 bad usage or case file, "
        "4 the study crashed.",
    )
    p.add_argument(
        "target",
        metavar="STUDY|CASE.toml",
        help=f"one of {', '.join(ANALYTIC_STUDIES)}, or a case file with [analytic]",
    )
    p.add_argument(
        "--out",
        help="output folder (default: results/analytic/<study>, or the case's [output] folder)",
    )
    p.add_argument(
        "--full",
        action="store_true",
        help="the finer resolution of the default reproduce mode (paper studies only)",
    )
    p.set_defaults(func=cmd_analytic)


# ----------------------------------------------------------------------------------------- disk
def cmd_disk(args: argparse.Namespace) -> int:
    """Lagrangian FE run of the constant-gap center-gated disk fed by an isotropic inflow (paper
    Sec. 6), from a TOML case file. Writes results.json, case.json, vtk/disk.pvd and a front
    figure."""
    case = _load_case(args.case, kind="disk")
    if case is None:
        return EXIT_USAGE
    out = case.output_folder(args.out)
    changes: dict[str, Any] = {"out": out, "progress": not args.quiet}
    if args.no_vtk:
        changes["vtk"] = False
    kw = case.replace(**changes).disk_kwargs()
    try:
        from fiberflow.fem.disk import SimulationError, simulate_disk
        from fiberflow.studies.disk import plot_fronts
    except ImportError as exc:
        _err(f"the finite elements are not available ({exc}); install: pip install -e '.[fem]'")
        return EXIT_UNAVAILABLE
    from fiberflow.studies.base import write_json

    write_json(out / "case.json", case.to_dict())
    try:
        res = simulate_disk(**kw)
    except SimulationError as exc:
        _err(f"the simulation stopped: {exc}")
        return EXIT_FAILED
    except ValueError as exc:
        _err(f"{args.case}: {exc}")
        return EXIT_USAGE
    fig = plot_fronts({case.name: res}, out / "front")
    f = res.final
    print(f"{case.name}: front ratio along/across fibers {f['ratio_along_across']:.4f}, "
          f"ellipse axis ratio {f['ellipse_axis_ratio']:.4f}, r(45)/r(0) "
          f"{f['ratio_diagonal']:.4f}, gate pressure {f['gate_pressure']:.4g} Pa; "
          f"results in {out / 'results.json'}; figure {fig[0]}")  # fmt: skip
    return EXIT_OK


def _add_disk(sub: argparse._SubParsersAction) -> None:
    from fiberflow.case import schema_text

    p = sub.add_parser(
        "disk",
        help="run a constant-gap center-gated-disk FE case (TOML; see examples/disk_*.toml)",
        description=cmd_disk.__doc__ + " Keys of the case file:\n\n" + schema_text("disk"),
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog="Exit codes: 0 ok, 2 invalid case file, 3 FE not installed, 4 the simulation "
        "failed, 130 interrupted.",
    )
    p.add_argument("case", help="the case file, e.g. examples/disk_tensorial.toml")
    p.add_argument("--out", help="output folder (default: [output] folder, else results/<case>)")
    p.add_argument("--no-vtk", action="store_true", help="skip the ParaView series")
    p.add_argument("--quiet", "--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=cmd_disk)


# ------------------------------------------------------------------------------------ artifacts
def cmd_artifacts(args: argparse.Namespace) -> int:
    """Which numerical practice makes IISO squeeze flow elliptical (paper Sec. 6): lagged
    viscosity, initial velocity, mesh; and where IISO loses strong ellipticity."""
    try:
        from fiberflow.studies import artifacts
    except ImportError as exc:
        _err(f"fiberflow artifacts is not available in this installation ({exc})")
        return EXIT_UNAVAILABLE
    res = artifacts.run(Path(args.out), args.quick)
    for line in res.notes:
        print(line)
    for cl in res.claims:
        print(f"[{'HELD' if cl.held else 'NOT HELD'}] {cl.name}: {cl.statement}")
    print("figures:", ", ".join(str(p) for p in res.figures))
    return EXIT_OK if all(cl.held for cl in res.claims) else EXIT_CLAIMS


def _add_artifacts(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "artifacts",
        help="the study of numerical practices that make IISO squeeze elliptical",
        description=cmd_artifacts.__doc__,
        epilog="Exit codes: 0 every claim held, 1 a claim failed.",
    )
    p.add_argument(
        "--out", default="results/artifacts", help="output folder (default: %(default)s)"
    )
    p.add_argument("--quick", action="store_true", help="coarse sizes (about 1-3 min)")
    p.set_defaults(func=cmd_artifacts)


# ----------------------------------------------------------------------------------------- main
def build_parser() -> argparse.ArgumentParser:
    """The argument parser with every sub-command."""
    from fiberflow import __version__

    parser = argparse.ArgumentParser(
        prog="fiberflow",
        description="Flow of discontinuous-fiber-reinforced polymers: orientation, IISO and "
        "tensorial viscosity, squeeze flow, center-gated disk.",
        epilog="Exit codes: 0 ok, 1 a claim failed or is unconverged, or a study errored, 2 bad "
        "usage or case file, 3 component unavailable, 4 computation failed, 130 interrupted "
        "(resumable).",
    )
    parser.add_argument("--version", action="version", version=f"fiberflow {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    _add_demo(sub)
    _add_reproduce(sub)
    _add_squeeze(sub)
    _add_converge(sub)
    _add_analytic(sub)
    _add_disk(sub)
    _add_artifacts(sub)
    return parser


def _sigterm_as_interrupt() -> None:
    """Treat SIGTERM (a batch system ending the job) like Ctrl-C: checkpoint, report, exit 130."""
    import signal
    import threading

    def handler(signum: int, frame: Any) -> None:
        raise KeyboardInterrupt

    if threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGTERM, handler)


#: The sub-commands that run under ``mpirun -np N`` (distributed mesh and solver).
MPI_COMMANDS = ("squeeze",)


def _serial_only(command: str) -> int | None:
    """Refuse a serial sub-command started by an MPI launcher with more than one rank: every rank
    would run it in full and write the same files. Returns the exit code, or ``None`` to go on."""
    from fiberflow.fem.parallel import MPIError, launcher_rank, launcher_size

    try:
        n = launcher_size()
    except MPIError as exc:
        _err(str(exc))
        return EXIT_USAGE
    if n <= 1 or command in MPI_COMMANDS:
        return None
    if launcher_rank() == 0:
        _err(f"'fiberflow {command}' runs serially; it was started with {n} MPI ranks, each of "
             f"which would run all of it. Only 'fiberflow squeeze' runs under mpirun (the disk, "
             f"the studies and converge have no distributed mesh or solver); start "
             f"'fiberflow {command}' without mpirun")  # fmt: skip
    return EXIT_USAGE


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``fiberflow`` console script; returns the exit code."""
    if argv is None:
        _sigterm_as_interrupt()
    argv = list(sys.argv[1:] if argv is None else argv)
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return EXIT_USAGE
    refusal = _serial_only(args.command)
    if refusal is not None:
        return refusal
    try:
        return int(args.func(args))
    except KeyboardInterrupt:
        _err("interrupted")
        return EXIT_INTERRUPTED


if __name__ == "__main__":
    sys.exit(main())
