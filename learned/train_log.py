"""The training log ``OUT/log.csv``: one row per logged step, kept consistent with the resume checkpoint.

Rows are appended as training goes; a resumed run first keeps only the
rows up to its checkpoint (the steps after it are repeated), so after any
kill and rerun each step is logged once, as the uninterrupted run logs it.
"""

from __future__ import annotations

import csv
from pathlib import Path

_LOG_FIELDS = ["step", "lr", "loss", "elev_mse", "nll", "geo", "seq_per_s", "val_rmse_deg", "val_median_km",
               "wall_s"]


def log_row(path: Path, row: dict) -> None:
    new = not path.exists() or path.stat().st_size == 0   # a kill can leave the file created but empty
    with open(path, "a", newline="") as f:
        w = csv.DictWriter(f, fieldnames=_LOG_FIELDS)
        if new:
            w.writeheader()
        w.writerow({k: row.get(k, "") for k in w.fieldnames})


def truncate_log(path: Path, step: int) -> None:
    """Keep the log rows up to ``step``, the last checkpoint: the rows a killed run logged after it are
    the steps its resumed run repeats (with ``step`` 0, every row: a run killed before its first
    checkpoint starts over). A row torn by the kill is dropped too."""
    if not path.is_file():
        return
    from formats import write_text

    with open(path, newline="") as f:
        rows = list(csv.reader(f))
    body = rows[1:] if rows[:1] == [_LOG_FIELDS] else rows
    keep = [_LOG_FIELDS] + [r for r in body if len(r) == len(_LOG_FIELDS) and (k := _row_step(r)) is not None
                            and k <= step]
    if keep != rows:
        import io

        buf = io.StringIO()
        csv.writer(buf).writerows(keep)
        write_text(path, buf.getvalue())


def _row_step(row: list[str]) -> int | None:
    try:
        return int(float(row[0]))
    except ValueError:
        return None


__all__ = ["log_row", "truncate_log"]
