"""The house as the imports draw it (docs/design.md, "The rooms, as drawn by the imports").

Every project module's imports are read with :mod:`ast` (lazy imports inside
functions count: they are arrows too) and checked against the drawing:

* each room imports only the rooms below it (:data:`MAY_IMPORT`), so no
  arrow points back up, and only their public modules and names;
* the heavy third-party packages stay in their one room (Mitsuba in
  ``render``, torch in ``learned``, optimistix in ``inversion``, ...);
* no module is over :data:`MAX_LINES` lines, except the data tables listed;
* no file of the project names a machine path or a file outside the project.
"""

from __future__ import annotations

import ast
import dataclasses
import functools
import os
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

#: The rooms from the bottom of the house up; each may import only rooms listed before it.
LAYERS = ("physics", "formats", "scenes", "camera", "inversion", "synth", "render", "learned", "polargeo")

#: The arrows of the drawing: which rooms each room may import (directly or lazily).
MAY_IMPORT = {
    "physics": set(),                                   # closed forms; imports nothing of the project
    "formats": {"physics"},
    "scenes": {"formats"},
    "camera": {"formats", "physics"},
    "inversion": {"physics"},                           # arrays in, arrays out: reads no files
    "synth": {"formats", "physics"},
    "render": {"scenes", "synth", "formats", "physics"},  # synth: the aop3 frame representation
    "learned": {"synth", "inversion", "scenes", "formats", "physics"},
    "polargeo": {"learned", "render", "synth", "inversion", "camera", "scenes", "formats", "physics"},
}
#: Top-level consumers: they may import any room, and no room imports them.
CONSUMERS = ("bench", "scripts", "tests")

#: Third-party packages confined to one room (design.md: "torch lives here and nowhere else", ...).
CONFINED = {
    "mitsuba": "render", "drjit": "render",
    "torch": "learned", "safetensors": "learned",
    "optimistix": "inversion",
    "OpenEXR": "formats", "h5py": "formats",
    "PIL": "camera", "tifffile": "camera",
    "typer": "polargeo",
}

MAX_LINES = 400
#: Modules allowed over MAX_LINES because they are data, not logic (path → what the data is).
DATA_TABLES: dict[str, str] = {}
#: Temporary: modules being split right now, emptied as the splits land (empty: none is).
SPLITTING_NOW: set[str] = set()


@dataclasses.dataclass(frozen=True)
class Import:
    file: str          # path relative to the repository root
    line: int
    module: str        # the absolute module imported ("physics.stokes")
    names: tuple       # names imported from it (empty for ``import x``)

    @property
    def top(self) -> str:
        return self.module.split(".")[0]

    def __str__(self) -> str:
        return f"{self.file}:{self.line} imports {self.module}" + (f" ({', '.join(self.names)})" if self.names else "")


def package_of(rel: str) -> str:
    return rel.split("/")[0]


def python_files(packages) -> list[str]:
    out = []
    for pkg in packages:
        for path in sorted((ROOT / pkg).rglob("*.py")):
            if "__pycache__" not in path.parts:
                out.append(path.relative_to(ROOT).as_posix())
    return out


def imports_of(rel: str, source: str | None = None) -> list[Import]:
    """Every absolute import in a file; relative ones are resolved inside its package."""
    tree = ast.parse((ROOT / rel).read_text(encoding="utf-8") if source is None else source, rel)
    here = rel[:-3].split("/")
    if here[-1] == "__init__":
        here = here[:-1]
    out = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out.extend(Import(rel, node.lineno, a.name, ()) for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = here[:len(here) - node.level + (1 if rel.endswith("__init__.py") else 0)]
                module = ".".join(base + ([node.module] if node.module else []))
            else:
                module = node.module
            out.append(Import(rel, node.lineno, module, tuple(a.name for a in node.names)))
        elif (isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute)
              and node.func.attr == "import_module" and node.args
              and isinstance(node.args[0], ast.Constant) and isinstance(node.args[0].value, str)):
            out.append(Import(rel, node.lineno, node.args[0].value, ()))
    return out


@functools.cache
def project_imports(packages=LAYERS) -> tuple[Import, ...]:
    """Every import of the project (parsed once per session: five tests read it)."""
    return tuple(imp for rel in python_files(packages) for imp in imports_of(rel))


def arrows_against_the_drawing(imports) -> list[str]:
    """Imports from one room into another that :data:`MAY_IMPORT` does not draw."""
    bad = []
    for imp in imports:
        src, dst = package_of(imp.file), imp.top
        if dst == src:
            continue
        if dst in CONSUMERS and src in MAY_IMPORT:
            bad.append(f"{imp}: a room imports {dst}/")
        elif src in MAY_IMPORT and dst in MAY_IMPORT and dst not in MAY_IMPORT[src]:
            bad.append(f"{imp}: {src}/ may import only {sorted(MAY_IMPORT[src]) or 'nothing of the project'}")
    return bad


def private_crossings(imports) -> list[str]:
    """Imports of another room's private module or name (a leading underscore)."""
    bad = []
    for imp in imports:
        src, dst = package_of(imp.file), imp.top
        if dst == src or dst not in MAY_IMPORT:
            continue
        private = [p for p in imp.module.split(".")[1:] if p.startswith("_") and p != "__init__"]
        private += [n for n in imp.names if n.startswith("_")]
        if private:
            bad.append(f"{imp}: {', '.join(private)} is private to {dst}/")
    return bad


def long_modules(files) -> list[str]:
    out = []
    for rel in files:
        n = len((ROOT / rel).read_text(encoding="utf-8").splitlines())
        if n > MAX_LINES and rel not in DATA_TABLES and rel not in SPLITTING_NOW:
            out.append(f"{rel}: {n} lines (> {MAX_LINES}); split it by step")
    return out


# --- the drawing itself ---------------------------------------------------------------------

def test_the_drawing_has_no_arrow_back_up():
    assert set(MAY_IMPORT) == set(LAYERS)
    for room, below in MAY_IMPORT.items():
        for other in below:
            assert LAYERS.index(other) < LAYERS.index(room), f"{room} -> {other} points up the house"


def test_every_room_is_a_package():
    for room in LAYERS:
        assert (ROOT / room / "__init__.py").is_file(), room


# --- the imports against the drawing --------------------------------------------------------

def test_rooms_import_only_the_rooms_below_them():
    imports = project_imports()
    assert len(imports) > 200                     # the walk really read the tree
    assert arrows_against_the_drawing(imports) == []


def test_the_drawn_arrows_are_used():
    """Every arrow of the drawing is a real import: the drawing says what the code does."""
    used = {(package_of(i.file), i.top) for i in project_imports()}
    unused = sorted((src, dst) for src, below in MAY_IMPORT.items() for dst in below if (src, dst) not in used)
    assert unused == []


def test_bench_and_scripts_are_consumers_nothing_imports():
    imports = project_imports(LAYERS + ("bench", "scripts"))
    assert [str(i) for i in imports if i.top in ("bench", "scripts", "tests")
            and package_of(i.file) != i.top] == []


def test_rooms_use_each_others_public_names_only():
    assert private_crossings(project_imports()) == []


def test_heavy_packages_stay_in_their_room():
    bad = [f"{i}: {i.top} belongs to {CONFINED[i.top]}/ only" for i in project_imports()
           if i.top in CONFINED and package_of(i.file) != CONFINED[i.top]]
    assert bad == []


# --- size ------------------------------------------------------------------------------------

def test_no_module_is_over_the_line_limit():
    files = python_files(LAYERS + CONSUMERS)
    assert len(files) > 100
    assert long_modules(files) == []


def test_the_exceptions_are_still_needed():
    for rel in list(DATA_TABLES) + sorted(SPLITTING_NOW):
        path = ROOT / rel
        assert path.is_file(), f"{rel} is gone: remove it from the layout test's exceptions"
        n = len(path.read_text(encoding="utf-8").splitlines())
        assert n > MAX_LINES, f"{rel} is {n} lines now: remove it from the layout test's exceptions"


# --- what the files may name -----------------------------------------------------------------

#: Written in pieces so that this file does not contain them.
FORBIDDEN = ("DESIGN" + ".md", "../" + "shared", "shared" + "/reference", "/" + "work/", "/" + "root/")
TEXT_SUFFIXES = {".py", ".md", ".toml", ".json", ".txt", ".cfg", ".ini", ".yaml", ".yml", ".csv", ".rst",
                 ".geojson", ".sh", ".tex"}
#: Build output, caches and local data (.gitignore), never part of the project.
SKIP_DIRS = {".git", ".venv", "__pycache__", ".pytest_cache", ".jax_cache", "build", "out", "demo_out",
             "libraries", "eval_cache", "cache"}


def project_text_files() -> list[Path]:
    out = []
    for dirpath, dirnames, filenames in os.walk(ROOT):
        dirnames[:] = [d for d in dirnames if d not in SKIP_DIRS and not d.endswith(".egg-info")]
        for name in filenames:
            path = Path(dirpath) / name
            if (path.suffix in TEXT_SUFFIXES or name == "Makefile") and path.stat().st_size < 5_000_000:
                out.append(path)
    return sorted(out)


def forbidden_mentions(paths) -> list[str]:
    bad = []
    for path in paths:
        for k, line in enumerate(path.read_text(encoding="utf-8", errors="replace").splitlines(), 1):
            for word in FORBIDDEN:
                if word in line:
                    bad.append(f"{path.relative_to(ROOT)}:{k}: names {word!r}")
    return bad


def test_no_file_names_a_machine_path_or_a_file_outside_the_project():
    paths = project_text_files()
    rel = {p.relative_to(ROOT).as_posix() for p in paths}
    assert {"README.md", "Makefile", "docs/design.md", "tests/test_layout.py"} <= rel
    assert forbidden_mentions(paths) == []


# --- the checks can fail -----------------------------------------------------------------------

def test_the_checks_catch_planted_violations(tmp_path):
    """Each check, fed a planted violation, reports it (so a green run means something)."""
    up = imports_of("physics/_planted.py", "def f():\n    from render import render_frame\n")
    assert arrows_against_the_drawing(up) == [
        "physics/_planted.py:2 imports render (render_frame): physics/ may import only nothing of the project"]
    side = imports_of("inversion/_planted.py", "import formats.frame\n")
    assert len(arrows_against_the_drawing(side)) == 1
    consumer = imports_of("synth/_planted.py", "from bench.synth import main\n")
    assert "a room imports bench/" in arrows_against_the_drawing(consumer)[0]
    private = imports_of("render/_planted.py", "from synth.aop3 import _helper\nfrom inversion._x import y\n")
    assert len(private_crossings(private)) == 2
    relative = imports_of("learned/sub/mod.py", "from ..model import Net\n")
    assert relative[0].module == "learned.model" and arrows_against_the_drawing(relative) == []

    big = tmp_path / "big.py"
    big.write_text("x = 1\n" * (MAX_LINES + 1))
    rel = os.path.relpath(big, ROOT)
    assert long_modules([rel]) == [f"{rel}: {MAX_LINES + 1} lines (> {MAX_LINES}); split it by step"]
    (tmp_path / "ok.py").write_text("x = 1\n" * MAX_LINES)
    assert long_modules([os.path.relpath(tmp_path / "ok.py", ROOT)]) == []



def test_forbidden_mentions_reports_file_and_line(monkeypatch, tmp_path):
    monkeypatch.setattr(sys.modules[__name__], "ROOT", tmp_path)
    (tmp_path / "README.md").write_text(f"fine\nsee {FORBIDDEN[1]}/x\n")
    (tmp_path / "docs").mkdir()
    (tmp_path / "docs" / "a.py").write_text(f"# {FORBIDDEN[3]}x\n")
    (tmp_path / "out").mkdir()
    (tmp_path / "out" / "log.txt").write_text(FORBIDDEN[4])       # build output is not the project
    assert forbidden_mentions(project_text_files()) == [f"README.md:2: names {FORBIDDEN[1]!r}",
                                                        f"docs/a.py:1: names {FORBIDDEN[3]!r}"]
