"""Markdown from results reports: ``results/<protocol>/report.md`` and the README's generated tables.

Every table is made from a report's stored aggregates (which
:func:`polargeo.results.read_report` has checked against its rows), and
carries the command and git commit that produced it, so a number in the
README always has a file and a command behind it.

README blocks are delimited by markers, one pair per results folder
(``results/cross-site`` → ``cross-site``)::

    <!-- results:cross-site -->
    ... (generated; do not edit) ...
    <!-- /results -->

:func:`update_readme` replaces what lies between them and nothing else.

References
----------
.. [1] S. Aghajanzadeh et al., "Global Underwater Geolocation from Time-Lapse
   Polarization Imagery" (the paper's cross-site and same-site figures
   quoted beside ours).
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any, Mapping, Sequence

from formats import InputError, read_input, write_text

__all__ = ["PAPER", "build_reports", "headline_table", "readme_block", "render_report_md", "update_readme"]

#: The paper's numbers on its real data (per protocol), quoted beside our simulated benchmark.
PAPER = {"cross-site": "median 513 km, elevation RMSE 4.5°",
         "same-site": "mean 9 km, elevation RMSE 1.3°"}

_BLOCK = re.compile(r"(<!-- results:(?P<name>[A-Za-z0-9_.-]+) -->\n)(?P<body>.*?)(<!-- /results -->)", re.S)


def _fmt(v, spec: str, unit: str = "") -> str:
    return "–" if v is None else f"{v:{spec}}{unit}"


def _provenance(report: Mapping[str, Any], source: str) -> str:
    g = report.get("git") or {}
    sha = (g.get("commit") or "unknown")[:12] + (" + uncommitted changes" if g.get("dirty") else "")
    return (f"<sub>From `{source}`, commit `{sha}`, {report.get('created_utc', '')}; "
            f"made by `{report['command']}`; tables by `polargeo report {Path(source).parent}`.</sub>")


def _estimators(report: Mapping[str, Any]) -> list[str]:
    return list(report["aggregates"]["overall"])


def _label(report, e: str) -> str:
    info = report.get("estimators", {}).get(e, {})
    return f"{e} (oracle)" if info.get("oracle") else e


def headline_table(report: Mapping[str, Any], group: str = "by_site") -> str:
    """Per group and estimator "median km / median RMSE °"; an "all" row; the paper's figure beside it."""
    ests = _estimators(report)
    agg = report["aggregates"]
    head = "| " + ("site" if group == "by_site" else "world") + " | " + " | ".join(_label(report, e) for e in ests) + " |"
    lines = [head, "|" + "---|" * (len(ests) + 1)]

    def cell(s):
        if not s or s["median_km"] is None:
            return "–"
        return f"{s['median_km']:.0f} km / {_fmt(s['median_rmse_deg'], '.2f', '°')}"

    for g, per in agg[group].items():
        lines.append(f"| {g} | " + " | ".join(cell(per.get(e)) for e in ests) + " |")
    lines.append("| **all** | " + " | ".join(f"**{cell(agg['overall'].get(e))}**" for e in ests) + " |")
    return "\n".join(lines)


def _overall_table(report: Mapping[str, Any], subset: str = "overall") -> str:
    stats = report["aggregates"][subset]
    cols = ["n (failed)", "median km", "mean km", "median RMSE °", "median abs N–S km", "median abs E–W km",
            "median CRLB km", "≤ 100 km", "≤ 500 km", "≤ 1000 km"]
    lines = ["| estimator | " + " | ".join(cols) + " |", "|" + "---|" * (len(cols) + 1)]
    for e, s in stats.items():
        vals = [f"{s['n']} ({s['n_failed']})", _fmt(s["median_km"], ".0f"), _fmt(s["mean_km"], ".0f"),
                _fmt(s["median_rmse_deg"], ".2f"), _fmt(s["median_abs_ns_km"], ".0f"),
                _fmt(s["median_abs_ew_km"], ".0f"), _fmt(s["median_crlb_km"], ".1f"),
                _fmt(s["within_100km"], ".0%"), _fmt(s["within_500km"], ".0%"), _fmt(s["within_1000km"], ".0%")]
        lines.append(f"| {_label(report, e)} | " + " | ".join(vals) + " |")
    return "\n".join(lines)


def readme_block(report: Mapping[str, Any], source: str) -> str:
    """The README's generated block for one report (table, paper figure, provenance line)."""
    proto = report["protocol"]
    group = "by_variant" if proto == "worlds" else "by_site"
    parts = [f"Median geodesic error / median elevation RMSE per {'world variant' if proto == 'worlds' else 'site'} "
             "(our simulated benchmark in the Mitsuba world, not the paper's real data)."]
    if proto in PAPER:
        parts[0] += f" The paper, on real data: {PAPER[proto]}."
    parts += ["", headline_table(report, group), ""]
    if report.get("not_run"):
        parts += ["Not run: " + "; ".join(f"{x['estimator']} at {x.get('site', 'all')}: {x['reason']}"
                                           for x in report["not_run"]) + ".", ""]
    parts.append(_provenance(report, source))
    return "\n".join(parts) + "\n"


def update_readme(readme: str | Path, blocks: Mapping[str, str]) -> list[str]:
    """Replace each ``<!-- results:NAME -->`` block of ``readme`` whose NAME is in ``blocks``; atomic.

    Returns the names replaced. Raises :class:`formats.InputError` when a
    requested block has no markers (add them where the table belongs).
    """
    readme = Path(readme)
    text = read_input(readme, "README")
    found = {m.group("name") for m in _BLOCK.finditer(text)}
    missing = sorted(set(blocks) - found)
    if missing:
        raise InputError(readme, f"no <!-- results:{missing[0]} --> ... <!-- /results --> markers",
                         f"add the two marker lines where the {missing[0]} table belongs")
    new = _BLOCK.sub(lambda m: m.group(1) + blocks[m.group("name")] + m.group(4)
                     if m.group("name") in blocks else m.group(0), text)
    if new != text:
        write_text(readme, new)
    return sorted(set(blocks))


def render_report_md(report: Mapping[str, Any], source: str, figures: Sequence[str | Path] = ()) -> str:
    """The Markdown report of one protocol: settings, tables (overall, per site, subsets), figures."""
    proto = report["protocol"]
    lines = [f"# Evaluation: {proto}", "",
             "Simulated benchmark in the project's Mitsuba world (not the paper's real data). Generated from "
             f"`{Path(source).name}` by `polargeo report`; do not edit.", "",
             f"- command: `{report['command']}`",
             f"- commit: `{(report.get('git') or {}).get('commit')}`"
             + (" (with uncommitted changes)" if (report.get("git") or {}).get("dirty") else ""),
             f"- created: {report.get('created_utc')}; wall time: {report.get('wall_s')} s",
             f"- settings: {', '.join(f'{k}={v}' for k, v in report.get('settings', {}).items())}",
             f"- seeds: {', '.join(f'{k}={v}' for k, v in report.get('seeds', {}).items())}",
             f"- versions: {', '.join(f'{k} {v}' for k, v in report.get('versions', {}).items() if v)}", ""]
    if report.get("estimators"):
        lines += ["## Estimators", ""]
        lines += [f"- **{_label(report, e)}** — {info.get('description', '')}" for e, info in report["estimators"].items()]
        lines.append("")
    if report.get("not_run"):
        lines += ["Not run:", ""] + [f"- {x['estimator']} at {x.get('site', 'all')}: {x['reason']}"
                                     for x in report["not_run"]] + [""]
    lines += ["## All sequences", "", _overall_table(report), ""]
    group = "by_variant" if proto == "worlds" else "by_site"
    lines += [f"## Per {'world variant' if proto == 'worlds' else 'site'} (median km / median RMSE °)", "",
              headline_table(report, group), ""]
    if proto == "worlds":
        lines += ["## Per place", "", headline_table(report, "by_site"), ""]
    for key, title in (("partial_arc", "Partial arcs"), ("cloudy", "Cloudy (overcast or dimmed sun)")):
        if report["aggregates"].get(key):
            lines += [f"## {title}", "", _overall_table(report, key), ""]
    if proto in PAPER:
        lines += [f"The paper, on real data ({proto}): {PAPER[proto]}.", ""]
    if figures:
        lines += ["## Figures", ""]
        lines += [f"![{Path(f).stem}]({Path(f).name})" for f in figures]
        lines.append("")
    return "\n".join(lines)


def build_reports(paths: Sequence[str | Path], readme: str | Path | None = None, *,
                  figures: bool = True) -> dict[str, Any]:
    """Regenerate each results folder's figures and ``report.md``, then the README blocks that exist.

    Parameters
    ----------
    paths : sequence of path
        Results folders (or their ``report.json``).
    readme : path, optional
        README whose ``<!-- results:FOLDER -->`` blocks to replace.
    figures : bool
        Draw the figures (maps, error distributions, elevation curves).

    Returns
    -------
    dict
        ``written``: files written; ``readme``: blocks replaced; ``skipped``:
        folders whose block the README lacks.
    """
    from polargeo.results import read_report

    written, blocks = [], {}
    for p in paths:
        p = Path(p)
        folder = p.parent if p.suffix == ".json" else p
        report = read_report(folder)
        source = str(folder / "report.json")
        figs = []
        if figures:
            from polargeo.figures import write_figures

            figs = write_figures(report, folder)
            written += [str(f) for f in figs]
        write_text(folder / "report.md", render_report_md(report, source, figs))
        written.append(str(folder / "report.md"))
        blocks[folder.name] = readme_block(report, source)
    replaced, skipped = [], []
    if readme is not None and blocks:
        text = read_input(readme, "README")
        present = {m.group("name") for m in _BLOCK.finditer(text)}
        skipped = sorted(set(blocks) - present)
        replaced = update_readme(readme, {k: v for k, v in blocks.items() if k in present}) if present & set(blocks) else []
    return {"written": written, "readme": replaced, "skipped": skipped}
