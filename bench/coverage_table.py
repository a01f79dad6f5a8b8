"""The README's coverage tables, generated from ``results/coverage/report.json`` (``bench/coverage.py run``).

Prints the Markdown block (held-out coverage per method, then per world) and
replaces the README's ``<!-- results:coverage -->`` … ``<!-- /results -->``
block with it, so every coverage figure in the README has the file and the
command behind it.

Usage::

    python bench/coverage_table.py [REPORT] [--readme README.md] [--print]
"""

from __future__ import annotations

import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _pct(x) -> str:
    return "–" if x is None else f"{100 * x:.0f} %"


def _km(x) -> str:
    return "–" if x is None else f"{x:.1f} km"


def coverage_block(rep: dict, source: str) -> str:
    """The Markdown block: per method (held out), per world (calibrated), provenance."""
    nominal = next(iter(rep["methods"].values()))["held_out"]["calibrated"]["nominal"]
    n1, n2 = (f"{100 * nominal[k]:.1f} %" for k in ("cover_1sigma", "cover_2sigma"))
    held = [w for w in rep["worlds"] if w not in rep["development_worlds"]]
    lines = [f"Held out ({', '.join(held)}; draw {rep['draws']['held_out']}): share of days whose truth lies "
             f"inside the ellipse, nominal {n1} / {n2}.", "",
             f"| method | 1σ ({n1}) | 2σ ({n2}) | solver's ellipse alone | median error | median 1σ semi-major "
             "| flagged `model_mismatch` | 2σ flagged / unflagged |",
             "|---|---|---|---|---|---|---|---|"]
    for m, v in rep["methods"].items():
        c, u = v["held_out"]["calibrated"], v["held_out"]["uncalibrated"]
        lines.append(f"| `{m}` | **{_pct(c['cover_1sigma'])}** | **{_pct(c['cover_2sigma'])}** | "
                     f"{_pct(u['cover_1sigma'])} / {_pct(u['cover_2sigma'])} | {_km(c['median_error_km'])} | "
                     f"{_km(c['median_semi_major_1sigma_km'])} | {c['flagged_mismatch']} of {c['n']} | "
                     f"{_pct(c['cover_2sigma_flagged'])} / {_pct(c['cover_2sigma_unflagged'])} |")
    methods = list(rep["methods"])
    lines += ["", "Per world, calibrated (1σ / 2σ / median error; `dev_*` are development worlds, "
              f"the calibration is chosen on {', '.join(rep['calibration_worlds'])}):", "",
              "| world | days | " + " | ".join(f"`{m}`" for m in methods) + " |",
              "|---|---|" + "---|" * len(methods)]
    for w in rep["worlds"]:
        cells = []
        for m in methods:
            c = rep["methods"][m]["per_world"][w]["calibrated"]
            cells.append(f"{_pct(c['cover_1sigma'])} / {_pct(c['cover_2sigma'])} / {_km(c['median_error_km'])}")
        lines.append(f"| {w} | {rep['n_days'][w]} | " + " | ".join(cells) + " |")
    lines += ["", f"<sub>From `{source}`, commit `{rep['git_commit'][:12]}`, fit code `{rep['fit_code']}`; made by "
              f"`{rep['command']}`; tables by `python bench/coverage_table.py`.</sub>"]
    return "\n".join(lines) + "\n"


def main(argv: list[str]) -> int:
    from formats import InputError, read_json
    from polargeo.results import shown_path
    from polargeo.results_md import update_readme

    args = [a for a in argv if not a.startswith("--")]
    readme = next((a.split("=", 1)[1] for a in argv if a.startswith("--readme=")), str(ROOT / "README.md"))
    path = Path(args[0]) if args else ROOT / "results" / "coverage" / "report.json"
    try:
        rep = read_json(path, "coverage report")
        block = coverage_block(rep, shown_path(path))
        if "--print" in argv:
            print(block)
            return 0
        update_readme(readme, {"coverage": block})
    except (InputError, KeyError, TypeError) as e:
        print(f"coverage_table.py: {path}: not a coverage report ({e}); make it with bench/coverage.py run"
              if not isinstance(e, InputError) else f"coverage_table.py: {e}", file=sys.stderr)
        return 2
    print(f"updated the coverage block of {shown_path(readme)}")
    return 0


if __name__ == "__main__":
    # Run as a script, the project root comes first on the path (bench/ holds a render.py); imported
    # (by the tests) it leaves the importer's path alone.
    sys.path[0] = str(ROOT)
    sys.exit(main(sys.argv[1:]))
