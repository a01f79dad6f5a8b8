"""polargeo application layer: the ``polargeo`` command and end-to-end pipelines.

The one room that knows all the others (nothing imports it). Modules:
:mod:`polargeo.cli` (the command; one module per subcommand in
:mod:`polargeo.commands`), :mod:`polargeo.locate` (sequence → estimator →
shared solver → GeoJSON), :mod:`polargeo.evaluate` (the Mitsuba-world
evaluation and the shipped correction's fit), :mod:`polargeo.demo`,
:mod:`polargeo.correction_io` (the mismatch-correction file) and
:mod:`polargeo.report` (JSON-safe numbers, package versions, progress bars).
Import from those modules; this package itself exports only its version.
"""

__version__ = "0.1.0"

__all__ = ["__version__"]
