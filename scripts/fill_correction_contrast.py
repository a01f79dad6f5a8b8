"""Store the per-water DoLP contrast in a correction file made before it was kept.

``--water auto`` chooses the per-water curve whose training water's median
DoLP contrast is nearest the sequence's own; a file without those medians is
refused. The training pairs, contrast included, are stored in every file's
provenance, so this re-fits the correction from them
(:func:`polargeo.calibration_fit.refit_from_provenance`, no render), checks
that the re-fitted curves agree with the stored ones (the stored fitted
elevations are rounded to 1e-3°), and writes the medians into the file
(atomically). The curves in the file are left as they were.

Usage::

    python scripts/fill_correction_contrast.py scenes/corrections/mitsuba_default.json
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np

sys.path[0] = str(Path(__file__).resolve().parents[1])

from formats import write_json  # noqa: E402
from inversion.mismatch import MismatchCorrection  # noqa: E402
from polargeo.calibration_fit import refit_from_provenance  # noqa: E402

#: Largest difference [°] between a stored and a re-fitted curve accepted as "the same fit".
AGREE_DEG = 0.01


def main(path: str) -> int:
    data = json.loads(Path(path).read_text())
    stored = MismatchCorrection.from_dict(data)
    refit = refit_from_provenance(data)
    grid = np.linspace(1.0, 89.0, 177)
    worst = max(float(np.max(np.abs(stored.curve(w)(grid) - refit.curve(w)(grid))))
                for w in [None, *stored.per_water])
    if worst > AGREE_DEG:
        print(f"error: {path}: the re-fit from its stored pairs differs from its curves by {worst:.3f}° "
              f"(> {AGREE_DEG}°); retrain it with polargeo correction fit", file=sys.stderr)
        return 1
    data["provenance"]["median_contrast"] = refit.provenance["median_contrast"]
    data["provenance"]["median_contrast_source"] = (
        "scripts/fill_correction_contrast.py: re-fit from provenance.pairs; curves agree to "
        f"{worst:.1e}°")
    write_json(path, data)
    print(f"{path}: median contrast {data['provenance']['median_contrast']} (curves agree to {worst:.1e}°)")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1]))
