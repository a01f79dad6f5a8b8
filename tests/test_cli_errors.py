"""The command line's error contract: bad input is one line and exit 2; a bug is "internal error" and exit 1."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest
import typer

from formats import InputError
from polargeo import cli

POLARGEO = Path(sys.executable).with_name("polargeo")


@pytest.fixture
def fake_app(monkeypatch):
    """A stand-in app whose commands raise on purpose (the real one stays untouched)."""
    app = typer.Typer(pretty_exceptions_enable=False)

    @app.callback()
    def _root() -> None:
        pass

    @app.command("bad-input")
    def bad_input() -> None:
        raise InputError("run.toml", "unknown key 'x'", "remove it")

    @app.command("bug")
    def bug() -> None:
        {}["missing"]

    monkeypatch.setattr(cli, "app", app)
    monkeypatch.delenv("POLARGEO_DEBUG", raising=False)
    return app


def _exit(argv, capsys):
    with pytest.raises(SystemExit) as ex:
        cli.main(argv)
    return ex.value.code, capsys.readouterr().err


def test_input_error_is_one_line_exit_2(fake_app, capsys):
    code, err = _exit(["bad-input"], capsys)
    assert code == 2
    assert err.strip() == "polargeo: error: run.toml: unknown key 'x'; remove it"


def test_a_bug_is_reported_as_internal_exit_1(fake_app, capsys):
    code, err = _exit(["bug"], capsys)
    assert code == 1
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("polargeo: internal error (KeyError")
    assert "please report" in lines[0] and "Traceback" not in err


def test_debug_environment_shows_the_traceback(fake_app, monkeypatch):
    monkeypatch.setenv("POLARGEO_DEBUG", "1")
    with pytest.raises(KeyError):
        cli.main(["bug"])
    with pytest.raises(InputError):
        cli.main(["bad-input"])


def test_debug_flag_shows_the_traceback_of_a_real_command():
    env = {k: v for k, v in __import__("os").environ.items() if k != "POLARGEO_DEBUG"}
    args = ["sun", "--lat", "0", "--lon", "0", "--utc", "2025-12-20T15:00:00"]   # no zone: bad input
    quiet = subprocess.run([str(POLARGEO), *args], capture_output=True, text=True, env=env, timeout=300)
    loud = subprocess.run([str(POLARGEO), "--debug", *args], capture_output=True, text=True, env=env, timeout=300)
    assert quiet.returncode == 2 and "Traceback" not in quiet.stderr
    assert loud.returncode == 1 and "Traceback" in loud.stderr and "time zone" in loud.stderr
