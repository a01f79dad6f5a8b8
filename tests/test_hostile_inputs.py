"""Hostile inputs: every one is refused (or accepted) with one clear line, no traceback, nothing half-written.

Each case of :mod:`hostile_cases` builds its input in a fresh folder, runs
``polargeo`` in-process (through :func:`polargeo.cli.main`, the console
entry point) and asserts the exit status, exactly one line on stderr (none
for a clean success), no traceback, the expected words in the message and
the state of the file system afterwards. The frame fit is replaced by a
tripwire in every in-process case: a bad input must be refused before any
fitting starts. The full-disk case runs the real console script in a
subprocess; kill -9 during each long-running command is tested in
``test_kill_resume.py``.

The table in docs/hostile_inputs.md is generated from the cases
(``python tests/test_hostile_inputs.py > docs/hostile_inputs.md``) and a
test checks that it lists every case with its message.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from hostile_cases import CASES, raw_day

EXE = Path(sys.executable).with_name("polargeo")
DOCS = Path(__file__).resolve().parents[1] / "docs" / "hostile_inputs.md"


# ---------------------------------------------------------------- running a case in-process

def _run(argv, capsys):
    from polargeo import cli

    with pytest.raises(SystemExit) as ex:
        cli.main([str(a) for a in argv])
    cap = capsys.readouterr()
    return ex.value.code, cap.out, cap.err


@pytest.fixture
def tripwire(monkeypatch):
    """No case may reach the frame fit: bad input is refused before any fitting."""
    import inversion.frame_fit as ff

    def boom(*a, **k):
        raise AssertionError("the frame fit ran: the input should have been refused before it")

    monkeypatch.setattr(ff, "fit_frames", boom)
    monkeypatch.delenv("POLARGEO_DEBUG", raising=False)


@pytest.mark.parametrize("case", CASES, ids=[c.id for c in CASES])
def test_hostile_input(case, tmp_path, capsys, tripwire):
    argv = case.make(tmp_path)
    capsys.readouterr()                          # drop anything the setup printed
    try:
        code, out, err = _run(argv, capsys)
    finally:
        for p in tmp_path.rglob("*"):            # let pytest clean read-only folders
            if p.is_dir():
                p.chmod(0o755)
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert "Traceback" not in err and "Traceback" not in out
    assert code == case.code, (code, err)
    if case.code == 0 and not case.warn:
        assert lines == [], err
    else:
        assert len(lines) == 1, err
        msg = lines[0].lower()
        assert msg.startswith("polargeo: error:" if case.code else "polargeo: warning:"), msg
        for word in case.says:
            assert word.lower() in msg, (word, msg)
    if case.after is not None:
        assert case.after(tmp_path), f"file system after {case.id}: {sorted(map(str, tmp_path.rglob('*')))}"
    assert not list(tmp_path.rglob(".*.ingest-*")) and not list(tmp_path.rglob(".polargeo-probe-*")), "left a temporary"


def test_the_battery_is_large_enough():
    assert len(CASES) >= 40 and len({c.id for c in CASES}) == len(CASES)


def test_docs_table_lists_every_case():
    from test_kill_resume import KILL_CASES

    text = DOCS.read_text(encoding="utf-8")
    for c in CASES:
        assert f"`{c.id}`" in text, f"docs/hostile_inputs.md misses {c.id}: regenerate it"
    for name in KILL_CASES:
        assert f"`{name}`" in text, f"docs/hostile_inputs.md misses {name}: regenerate it"


# ---------------------------------------------------------------- interrupted writes
# (kill -9 at a random moment during render, ingest, library build and train: tests/test_kill_resume.py)

def _env():
    env = dict(os.environ, JAX_PLATFORMS="cpu")
    env.pop("POLARGEO_DEBUG", None)
    return env


def test_a_killed_writers_temporary_is_removed_by_the_next_write(tmp_path):
    """atomic writes name their temporary .NAME.PID-*: the next write of NAME removes a dead PID's leftover only."""
    from formats import write_text

    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True,
                          text=True).stdout.strip()          # a PID that has exited
    stale = tmp_path / f".e.geojson.{dead}-abc.geojson"
    live = tmp_path / f".e.geojson.{os.getppid()}-def.geojson"   # a running process: another writer at work
    stale.write_text("half")
    live.write_text("busy")
    write_text(tmp_path / "e.geojson", "{}")
    assert not stale.exists() and live.exists() and (tmp_path / "e.geojson").read_text() == "{}"


def test_full_disk_during_ingest_is_one_line_and_leaves_nothing(tmp_path):
    """A write that fails midway (a 4 KiB file-size limit stands in for a full disk)."""
    import shlex

    raw = raw_day(tmp_path / "raw", n_frames=3)
    argv = [str(EXE), "ingest", str(raw), "--out", str(tmp_path / "out"), "--timestamps", str(raw / "times.csv"),
            "--size", "64"]
    # Ignore SIGXFSZ (write() then fails with EFBIG, as on a full disk) and cap files at 4 KiB; bash, not
    # preexec_fn, so that nothing forks this multithreaded test process by hand.
    r = subprocess.run(["bash", "-c", "trap '' XFSZ; ulimit -f 4; exec " + shlex.join(argv)], capture_output=True,
                       text=True, env=_env(), timeout=300)
    lines = r.stderr.strip().splitlines()
    assert r.returncode == 2 and len(lines) == 1 and "Traceback" not in r.stderr, r.stderr
    assert "cannot write" in lines[0] and "0000.exr" in lines[0]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["raw"]   # no output, no temporary


# ---------------------------------------------------------------- the docs table

def markdown_table() -> str:
    """docs/hostile_inputs.md: every case, what is fed in, the exit status and the message it gets (run in-process)."""
    import contextlib
    import io
    import tempfile

    import inversion.frame_fit as ff
    from polargeo import cli

    def boom(*a, **k):
        raise AssertionError("the frame fit ran")

    ff.fit_frames = boom
    rows = []
    for c in CASES:
        with tempfile.TemporaryDirectory() as d:
            argv = c.make(Path(d))
            err = io.StringIO()
            with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
                try:
                    cli.main([str(a) for a in argv])
                    code = 0
                except SystemExit as ex:
                    code = ex.code
            for p in Path(d).rglob("*"):
                if p.is_dir():
                    p.chmod(0o755)
            msg = (err.getvalue().strip().splitlines() or ["(nothing on stderr)"])[-1]
            msg = msg.replace(str(Path(d).resolve()), "DIR").replace(d, "DIR").replace("|", "\\|")
        rows.append(f"| `{c.id}` | {c.what} | {code} | {msg} |")
    head = ["# Hostile inputs and what polargeo says", "",
            "Generated from `tests/test_hostile_inputs.py` (`python tests/test_hostile_inputs.py > "
            "docs/hostile_inputs.md`); the test suite checks that every case is listed. `DIR` stands for the "
            "case's folder. Exit status 2: bad input, one line on stderr; 0: accepted (a warning line at most). "
            "Where the tests run as root, the read-only folder is `/proc` (root ignores file modes).", "",
            "Also tested there: a write that fails midway (full disk) leaves nothing, and a killed writer's "
            "temporary is removed by the next write. kill -9 at a seeded random moment during `render --sequence`, "
            "`ingest`, `library build` and `train`, then a rerun, is tested in `tests/test_kill_resume.py` "
            "(see the table at the end).", "",
            "| case | hostile input | exit | message |", "|---|---|---|---|"]
    from test_kill_resume import KILL_CASES

    kills = ["", "## kill -9, then a rerun (`tests/test_kill_resume.py`)", "",
             "Each command runs as a subprocess and gets SIGKILL at a moment drawn from a seeded generator once it "
             "has started writing; the same command is then run again.", "",
             "| test | command | killed | the rerun |", "|---|---|---|---|"]
    kills += [f"| `{name}` | `{cmd}` | {when} | {what} |" for name, (cmd, when, what) in KILL_CASES.items()]
    return "\n".join(head + rows + kills) + "\n"


if __name__ == "__main__":
    sys.stdout.write(markdown_table())
