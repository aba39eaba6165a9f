"""The reproduction report: every claim of the paper, the numbers behind it, and whether it held.

:func:`write_report` turns the outcomes of ``fiberflow reproduce`` into

* ``report.md``: Markdown, figures referenced by relative path;
* ``report.html``: one self-contained file, figures embedded as base64 PNG, no external assets;
* ``claims.json``: the same claims, machine-readable.

A claim that failed is listed as FAILED; a study that crashed is listed as ERRORED with its
traceback. Nothing is dropped. Finite-element claims carry an error bar per number
(:mod:`fiberflow.studies._errorbars`): the report states value, Richardson estimate, GCI error
bar and observed order, lists a claim whose tested number is not converged as UNCONVERGED and
one whose error bar straddles its threshold as UNDECIDED, never as held.
"""

from __future__ import annotations

import base64
import html
import json
import platform
from collections.abc import Sequence
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

from fiberflow.studies import _errorbars as _eb
from fiberflow.studies.base import (
    ERRORED,
    FAILED,
    OK,
    Claim,
    StudyOutcome,
    worst,
    write_json,
    write_text,
)

__all__ = ["StudyOutcome", "write_report", "render_markdown", "render_html", "verdict",
           "study_status", "claim_word", "error_bar_text", "fe_rows", "fe_table", "FE_HEADER",
           "UNCONVERGED", "UNDECIDED"]  # fmt: skip

#: Run and study statuses beyond ok/failed/errored: a claim not held because a tested FE number
#: is not converged, or because its error bar straddles the threshold.
UNCONVERGED, UNDECIDED = _eb.UNCONVERGED, _eb.UNDECIDED


def study_status(o: StudyOutcome) -> str:
    """The study's status: ``errored``; else the worst of its claims (``failed`` before
    ``unconverged`` before ``undecided``; :func:`fiberflow.studies.base.worst`); ``ok`` when
    all held."""
    return worst([o.status, *(c.verdict for c in o.claims)])


def verdict(outcomes: Sequence[StudyOutcome]) -> str:
    """``ok`` if every study ran and every claim held, else the worst study status:
    ``errored``, ``failed``, ``unconverged``, ``undecided``."""
    return worst(study_status(o) for o in outcomes)


def claim_word(c: Claim) -> str:
    """``yes``, ``NO (failed)``, ``UNCONVERGED`` or ``UNDECIDED``."""
    return {_eb.HELD: "yes", FAILED: "NO (failed)", UNCONVERGED: "UNCONVERGED",
            UNDECIDED: "UNDECIDED (error bar straddles the threshold)"}.get(
                c.verdict, c.verdict.upper())  # fmt: skip


def _order(p: Any) -> str:
    """Observed order(s) to 2 decimals, ``-`` where undefined."""
    if p is None:
        return "-"
    if isinstance(p, list | tuple):
        return "[" + ", ".join(_order(x) for x in p) + "]"
    return f"{p:.2f}"


def _bar(b: dict[str, Any]) -> str:
    if b.get("estimate") is None:
        return f"{_fmt(b['value'])} (no error bar)"
    if not b["converged"]:
        return (f"{_fmt(b['value'])} (NOT CONVERGED: {b['reason']}; estimate "
                f"{_fmt(b['estimate'])} +- {_fmt(b['error'])})")  # fmt: skip
    order = "" if b["order"] is None else f", order {_order(b['order'])}"
    return f"{_fmt(b['value'])} (estimate {_fmt(b['estimate'])} +- {_fmt(b['error'])}{order})"


def error_bar_text(c: Claim, label: str) -> str:
    """``value (estimate E +- error, order p)`` of one FE number; the plain value otherwise."""
    bars = c.error_bars or {}
    return _bar(bars[label]) if label in bars else _fmt(c.numbers[label])


def _fmt(v: Any) -> str:
    if isinstance(v, float):
        return f"{v:.6g}"
    if isinstance(v, list | tuple):
        return "[" + ", ".join(_fmt(x) for x in v[:8]) + (", ..." if len(v) > 8 else "") + "]"
    return str(v)


def _cell(text: str) -> str:
    """Text safe inside a Markdown table cell."""
    return str(text).replace("|", "\\|").replace("\n", " ")


def _numbers(c: Claim) -> str:
    return "; ".join(f"{k} = {error_bar_text(c, k)}" for k in c.numbers)


def _rel(path: Path, root: Path) -> str:
    try:
        return Path(path).resolve().relative_to(root.resolve()).as_posix()
    except ValueError:
        return str(path)


def _status_word(status: str) -> str:
    return {OK: "OK", FAILED: "FAILED", ERRORED: "ERRORED"}.get(status, status.upper())


def _fe_bars(outcomes: Sequence[StudyOutcome]) -> list[tuple[Claim, str, dict[str, Any]]]:
    return [(c, k, b) for o in outcomes for c in o.claims for k, b in (c.error_bars or {}).items()]


def _converged(b: dict[str, Any]) -> str:
    return {True: "yes", False: f"NO: {b['reason']}", None: "no error bar"}[b["converged"]]


def fe_rows(outcomes: Sequence[StudyOutcome]) -> list[list[str]]:
    """One row per FE number, the columns of :data:`FE_HEADER`."""
    return [[c.name, k, _fmt(b["value"]), _dash(b["estimate"]), _dash(b["error"]),
             _order(b["order"]), _converged(b), claim_word(c), _fmt(b["values"])]
            for c, k, b in _fe_bars(outcomes)]  # fmt: skip


def _dash(x: Any) -> str:
    return "-" if x is None else _fmt(x)


def fe_table(outcomes: Sequence[StudyOutcome]) -> tuple[list[str], list[list[str]]]:
    """The terminal's compact FE table: claim, number, value, ``estimate +- error`` (or ``no
    error bar``), order, status (with the reason of a number not converged)."""
    rows = []
    for c, k, b in _fe_bars(outcomes):
        bar = ("no error bar" if b["estimate"] is None
               else f"{_fmt(b['estimate'])} +- {_fmt(b['error'])}")  # fmt: skip
        why = f" ({b['reason']})" if b["converged"] is False else ""
        rows.append([c.name, k, _fmt(b["value"]), bar, _order(b["order"]), claim_word(c) + why])
    return ["claim", "number", "value", "estimate +- error bar", "order", "status"], rows


FE_HEADER = ("claim", "number", "value (paper mesh)", "estimate (Richardson)", "error bar (GCI)",
              "order", "converged", "status", "values per level (finest first)")  # fmt: skip


def _header(meta: dict[str, Any]) -> list[str]:
    return [f"- {k}: {v}" for k, v in meta.items()]


# ------------------------------------------------------------------------------------ markdown
def render_markdown(outcomes: Sequence[StudyOutcome], out: Path, meta: dict[str, Any]) -> str:
    """The Markdown report."""
    lines = ["# fiberflow: reproduction of the paper's claims", ""]
    lines += _header(meta) + [f"- overall: **{_status_word(verdict(outcomes))}**", ""]
    lines += [
        "## Claims",
        "",
        "| claim | paper | held | numbers | tolerance |",
        "|---|---|---|---|---|",
    ]
    for o in outcomes:
        for c in o.claims:
            word = "yes" if c.verdict == _eb.HELD else f"**{claim_word(c)}**"
            cells = [f"{c.name}: {c.statement}", c.reference, word, _numbers(c), c.tolerance]
            lines.append("| " + " | ".join(_cell(x) for x in cells) + " |")
        if o.status == ERRORED:
            lines.append(f"| study {o.name} | {o.reference} | **ERRORED** | {_cell(o.error)} | |")
    rows = fe_rows(outcomes)
    if rows:
        lines += ["", "## Finite-element error bars", "",
                  "Each FE number on the paper's mesh and two coarser ones (ratio sqrt 2): "
                  "Richardson estimate, GCI error bar (Fs = 1.25), observed order.", "",
                  "| " + " | ".join(FE_HEADER) + " |", "|---" * len(FE_HEADER) + "|"]
        lines += ["| " + " | ".join(_cell(x) for x in r) + " |" for r in rows]
    lines += ["", "## Studies", ""]
    for o in outcomes:
        lines += _md_study(o, out)
    return "\n".join(lines) + "\n"


def _md_study(o: StudyOutcome, out: Path) -> list[str]:
    lines = [
        f"### {o.name}: {o.title}",
        "",
        f"Paper: {o.reference}. Status: **{_status_word(study_status(o))}** ({o.wall_s:.1f} s).",
        "",
    ]
    if o.error:
        lines += [f"Error: {o.error}", "", "```", (o.traceback or "").rstrip(), "```", ""]
    notes = o.notes + (o.result.notes if o.result else [])
    lines += [f"- {n}" for n in notes] + ([""] if notes else [])
    if o.result:
        for fig in o.result.figures:
            if Path(fig).suffix == ".png":
                lines += [f"![{Path(fig).stem}]({_rel(fig, out)})", ""]
        files = [_rel(p, out) for p in list(o.result.data) + list(o.result.figures)]
        if files:
            lines += ["Files: " + ", ".join(f"`{f}`" for f in files), ""]
    return lines


# ---------------------------------------------------------------------------------------- html
_CSS = """
body{font-family:system-ui,sans-serif;max-width:1100px;margin:2em auto;padding:0 1em;color:#222}
table{border-collapse:collapse;width:100%;font-size:0.9em}
td,th{border:1px solid #ccc;padding:4px 6px;vertical-align:top;text-align:left}
.ok{background:#e6f4e6}.failed{background:#fde2e2}.errored{background:#fff1cc}
.unconverged,.undecided{background:#e8e0f8}
pre{background:#f6f6f6;padding:8px;overflow-x:auto;font-size:0.8em}
img{max-width:100%;border:1px solid #ddd}
"""


def _esc(x: Any) -> str:
    return html.escape(str(x))


def _img_tag(path: Path) -> str:
    data = base64.b64encode(Path(path).read_bytes()).decode("ascii")
    return f'<img alt="{_esc(Path(path).stem)}" src="data:image/png;base64,{data}">'


def render_html(outcomes: Sequence[StudyOutcome], out: Path, meta: dict[str, Any]) -> str:
    """The self-contained HTML report (figures embedded as base64 PNG)."""
    v = verdict(outcomes)
    parts = [
        "<!DOCTYPE html><html><head><meta charset='utf-8'>",
        "<title>fiberflow reproduction report</title>",
        f"<style>{_CSS}</style></head><body>",
        "<h1>fiberflow: reproduction of the paper's claims</h1><ul>",
        *(f"<li>{_esc(k)}: {_esc(val)}</li>" for k, val in meta.items()),
        f"<li>overall: <b class='{v}'>{_status_word(v)}</b></li></ul>",
        "<h2>Claims</h2><table><tr><th>claim</th><th>paper</th><th>held</th>"
        "<th>numbers</th><th>tolerance</th></tr>",
    ]
    for o in outcomes:
        for c in o.claims:
            cls = OK if c.verdict == _eb.HELD else c.verdict
            word = claim_word(c)
            parts.append(
                f"<tr class='{cls}'><td><b>{_esc(c.name)}</b>: {_esc(c.statement)}</td>"
                f"<td>{_esc(c.reference)}</td><td>{word}</td><td>{_esc(_numbers(c))}</td>"
                f"<td>{_esc(c.tolerance)}</td></tr>"
            )
        if o.status == ERRORED:
            parts.append(
                f"<tr class='errored'><td>study {_esc(o.name)}</td><td>{_esc(o.reference)}</td>"
                f"<td>ERRORED</td><td>{_esc(o.error)}</td><td></td></tr>"
            )
    parts.append("</table>")
    rows = fe_rows(outcomes)
    if rows:
        parts += ["<h2>Finite-element error bars</h2><p>Each FE number on the paper's mesh and "
                  "two coarser ones (ratio sqrt 2): Richardson estimate, GCI error bar "
                  "(Fs = 1.25), observed order.</p><table><tr>"
                  + "".join(f"<th>{_esc(h)}</th>" for h in FE_HEADER) + "</tr>"]
        parts += ["<tr>" + "".join(f"<td>{_esc(x)}</td>" for x in r) + "</tr>" for r in rows]
        parts.append("</table>")
    parts.append("<h2>Studies</h2>")
    for o in outcomes:
        parts += _html_study(o, out)
    parts.append("</body></html>")
    return "\n".join(parts) + "\n"


def _html_study(o: StudyOutcome, out: Path) -> list[str]:
    parts = [
        f"<h3 id='{_esc(o.name)}'>{_esc(o.name)}: {_esc(o.title)}</h3>",
        f"<p>Paper: {_esc(o.reference)}. Status: <b class='{study_status(o)}'>"
        f"{_status_word(study_status(o))}</b> ({o.wall_s:.1f} s).</p>",
    ]
    if o.error:
        parts += [f"<p>Error: {_esc(o.error)}</p>", f"<pre>{_esc(o.traceback or '')}</pre>"]
    notes = o.notes + (o.result.notes if o.result else [])
    if notes:
        parts.append("<ul>" + "".join(f"<li>{_esc(n)}</li>" for n in notes) + "</ul>")
    if o.result:
        parts += [_img_tag(f) for f in o.result.figures if Path(f).suffix == ".png"]
        files = [_rel(p, out) for p in list(o.result.data) + list(o.result.figures)]
        if files:
            parts.append(
                "<p>Files: " + ", ".join(f"<code>{_esc(f)}</code>" for f in files) + "</p>"
            )
    return parts


# --------------------------------------------------------------------------------------- write
def default_meta(mode: str, wall_s: float) -> dict[str, Any]:
    """Run metadata shown at the top of the report."""
    from fiberflow import __version__

    return {
        "fiberflow": __version__,
        "mode": mode,
        "date (UTC)": datetime.now(UTC).strftime("%Y-%m-%d %H:%M:%S"),
        "wall time": f"{wall_s:.1f} s",
        "python": platform.python_version(),
        "machine": platform.platform(),
    }


def claims_json(outcomes: Sequence[StudyOutcome], meta: dict[str, Any]) -> dict[str, Any]:
    """Machine-readable summary: meta, overall verdict, each study with its claims."""
    return {
        "meta": meta,
        "verdict": verdict(outcomes),
        "studies": [
            {
                "name": o.name,
                "title": o.title,
                "reference": o.reference,
                "status": study_status(o),
                "wall_s": o.wall_s,
                "error": o.error,
                "traceback": o.traceback,
                "claims": [c.to_dict() for c in o.claims],
            }
            for o in outcomes
        ],
    }


def write_report(outcomes: Sequence[StudyOutcome], out: Path, meta: dict[str, Any]) -> list[Path]:
    """Write ``report.md``, ``report.html`` and ``claims.json`` into ``out`` (atomically)."""
    out = Path(out)
    return [
        write_text(out / "report.md", render_markdown(outcomes, out, meta)),
        write_text(out / "report.html", render_html(outcomes, out, meta)),
        write_json(out / "claims.json", claims_json(outcomes, meta)),
    ]


def load_claims(path: Path) -> dict[str, Any]:
    """Read a ``claims.json`` written by :func:`write_report`."""
    return json.loads(Path(path).read_text(encoding="utf-8"))
