"""The ``polargeo`` command line: thin wrappers that parse and call library code.

Each module in :mod:`polargeo.commands` defines ``register(app)``; they are
discovered here so that adding a command never edits this file.

Errors: bad input -- :class:`formats.InputError`, and the ``ValueError`` /
``OSError`` that library code raises at the input edge with a one-line
message naming the file or argument -- is printed as that one line on stderr
with exit status 2. Anything else is a bug in polargeo: a short "internal
error, please report" line and exit status 1. ``--debug`` (or
``POLARGEO_DEBUG=1``) shows the traceback instead, for either. A usage
error (unknown option, a value of the wrong type) is one line too, exit 2.
polargeo's own warnings (:class:`physics.utc.UnverifiedTimeWarning`) are
one ``polargeo: warning:`` line on stderr each, every distinct message once.
"""

from __future__ import annotations

import importlib
import os
import pkgutil
import sys
import warnings

import typer
from typer._click import exceptions as _click_exc

from physics.utc import UnverifiedTimeWarning
from polargeo import commands as _commands

app = typer.Typer(
    name="polargeo",
    help="Underwater geolocation from the polarized sky seen through the water.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)


_debug = {"on": False}


@app.callback()
def _root(debug: bool = typer.Option(False, "--debug", help="Show the traceback of any error.")) -> None:
    """Underwater geolocation from the polarized sky seen through the water."""
    _debug["on"] = debug


def _debugging() -> bool:
    return _debug["on"] or os.environ.get("POLARGEO_DEBUG", "") not in ("", "0")


def _first_line(exc: BaseException) -> str:
    text = str(exc).strip()
    if isinstance(exc, OSError) and exc.strerror and exc.filename is None:
        text = exc.strerror.strip()          # OSError(errno, message): the message, without "[Errno N]"
    return text.splitlines()[0] if text else type(exc).__name__


_shown: set[str] = set()


def _show_warning(message, category, filename, lineno, file=None, line=None) -> None:
    text = _first_line(Warning(message))
    if text not in _shown:                  # the same warning from several call sites: once
        _shown.add(text)
        print(f"polargeo: warning: {text}", file=sys.stderr)


def _register_all() -> None:
    for info in sorted(pkgutil.iter_modules(_commands.__path__), key=lambda m: m.name):
        if info.name.startswith("_"):
            continue
        module = importlib.import_module(f"{_commands.__name__}.{info.name}")
        module.register(app)


_register_all()


def _jax_compilation_cache() -> None:
    """Keep JAX's compiled kernels between runs, so a second ``locate`` skips compilation.

    ``JAX_COMPILATION_CACHE_DIR`` wins; otherwise ``$XDG_CACHE_HOME/polargeo/jax``
    (``~/.cache/polargeo/jax``); ``POLARGEO_NO_JAX_CACHE=1`` turns it off.
    """
    if os.environ.get("POLARGEO_NO_JAX_CACHE", "") not in ("", "0"):
        return
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    path = os.environ.setdefault("JAX_COMPILATION_CACHE_DIR", os.path.join(base, "polargeo", "jax"))
    if "jax" in sys.modules:       # already imported: its config read the environment then
        import jax

        jax.config.update("jax_compilation_cache_dir", path)


def main(argv: list[str] | None = None) -> int:
    """Console entry point; returns the process exit status."""
    _shown.clear()
    _jax_compilation_cache()
    try:
        with warnings.catch_warnings():
            # Only polargeo's own warnings reach the user, one line each; library chatter stays out.
            warnings.simplefilter("ignore")
            warnings.filterwarnings("default", category=UnverifiedTimeWarning)
            warnings.showwarning = _show_warning
            rv = app(args=argv, standalone_mode=False)
    except _click_exc.ClickException as exc:
        if _debugging():
            raise
        hint = ""
        if isinstance(exc, _click_exc.UsageError) and exc.ctx is not None:
            hint = f" (see `{exc.ctx.command_path} --help`)"
        print(f"polargeo: error: {_first_line(Warning(exc.format_message()))}{hint}", file=sys.stderr)
        sys.exit(exc.exit_code)
    except typer.Abort:
        print("polargeo: aborted", file=sys.stderr)
        sys.exit(130)
    except typer.Exit as exc:
        sys.exit(exc.exit_code)
    except (ValueError, OSError) as exc:     # bad input (formats.InputError is a ValueError): the user can fix it
        if _debugging():
            raise
        print(f"polargeo: error: {_first_line(exc)}", file=sys.stderr)
        sys.exit(2)
    except Exception as exc:                            # a bug: say so, never dress it up as bad input
        if _debugging():
            raise
        print(f"polargeo: internal error ({type(exc).__name__}: {_first_line(exc)}); please report it "
              "with the output of `polargeo --debug ...`", file=sys.stderr)
        sys.exit(1)
    sys.exit(rv if isinstance(rv, int) else 0)


if __name__ == "__main__":
    main()
