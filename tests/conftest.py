"""Test configuration: x64 for JAX, CPU only, quiet Mitsuba, and an opt-in test order.

``--order`` checks that no test depends on another having run first:

* ``file`` (default): files and tests in the order they are collected;
* ``reverse``: files, classes and tests each in reverse order;
* ``random:SEED``: files shuffled, then the classes inside each file, then
  the tests inside each class (``random.Random(SEED)``, so a failing order
  can be replayed). Tests of one file or class stay together, so module-
  and class-scoped fixtures are still built once.
"""

import collections
import os
import random

import pytest

os.environ.setdefault("JAX_PLATFORMS", "cpu")
os.environ.setdefault("DRJIT_LIBLLVM_PATH", "/usr/lib/x86_64-linux-gnu/libLLVM-19.so")

import jax  # noqa: E402

jax.config.update("jax_enable_x64", True)


def pytest_addoption(parser):
    parser.addoption("--order", default="file", metavar="ORDER",
                     help="Test order: file (default), reverse, or random:SEED (files, then classes, "
                          "then tests shuffled with that integer seed).")


def parse_order(value: str) -> tuple[str, int | None]:
    """``(mode, seed)`` of an ``--order`` value; ``pytest.UsageError`` naming the fix otherwise."""
    mode, _, seed = str(value).partition(":")
    if mode in ("file", "reverse") and not seed:
        return mode, None
    if mode == "random":
        try:
            return mode, int(seed)
        except ValueError:
            pass
    raise pytest.UsageError(f"--order {value!r}: use file, reverse or random:SEED (SEED an integer)")


def ordered(items, mode: str, seed: int | None = None) -> list:
    """``items`` in ``mode`` order, keeping each file's and each class's tests together."""
    if mode == "file":
        return list(items)
    files: dict = collections.OrderedDict()
    for item in items:
        cls = getattr(item, "cls", None)
        files.setdefault(item.path, collections.OrderedDict()).setdefault(cls, []).append(item)
    rng = random.Random(seed)

    def arrange(seq):
        seq = list(seq)
        if mode == "reverse":
            seq.reverse()
        else:
            rng.shuffle(seq)
        return seq

    return [item for groups in arrange(files.values()) for group in arrange(groups.values())
            for item in arrange(group)]


_ORDER = pytest.StashKey[tuple]()


def pytest_configure(config):
    config.stash[_ORDER] = parse_order(config.getoption("order"))


def pytest_report_header(config):
    mode, seed = config.stash[_ORDER]
    return f"test order: {mode}" + ("" if seed is None else f" (seed {seed})")


def pytest_collection_modifyitems(session, config, items):
    items[:] = ordered(items, *config.stash[_ORDER])


class _SharedArrays:
    """The model's tabulated constants shared by the suite's processes (:func:`inversion.compiled.set_array_store`).

    The sky-and-halo table takes a minute of quadrature; without this every
    worker computes it for itself. The first process to miss a key holds a
    lock on it until it has stored the value; the others wait and read it.
    """

    def __init__(self, folder):
        from polargeo.kernel_store import KernelStore

        self.files = KernelStore(folder)
        self.held = {}

    def get(self, key):
        import fcntl

        data = self.files.get(key)
        if data is not None:
            return data
        self.files.folder.mkdir(parents=True, exist_ok=True)
        lock = open(self.files.folder / f"{key}.lock", "w")
        fcntl.flock(lock, fcntl.LOCK_EX)        # another process computing it: wait for it
        data = self.files.get(key)
        if data is None:
            self.held[key] = lock               # this process computes it: released by put
        else:
            lock.close()
        return data

    def put(self, key, data):
        self.files.put(key, data)
        lock = self.held.pop(key, None)
        if lock is not None:
            lock.close()


def _session_root(tmp_path_factory):
    """The folder every xdist worker of this test session shares (fresh each session)."""
    base = tmp_path_factory.getbasetemp()
    return base.parent if os.environ.get("PYTEST_XDIST_WORKER") else base


@pytest.fixture(scope="session")
def subprocess_jax_cache(tmp_path_factory):
    """JAX's compilation cache for the ``polargeo`` processes the tests start, shared by the session.

    Their model tables and compiled kernels (float32, unlike the workers' own
    float64 programs) are then made once per session, not once per test module.
    """
    folder = _session_root(tmp_path_factory) / "subprocess-jax-cache"
    folder.mkdir(parents=True, exist_ok=True)
    return folder


@pytest.fixture(scope="session", autouse=True)
def shared_model_tables(tmp_path_factory):
    """One folder per test session for the tables, shared by its xdist workers (fresh each session)."""
    from inversion import compiled

    store = _SharedArrays(_session_root(tmp_path_factory) / "model-tables")
    compiled.set_array_store(store)
    yield store
    compiled.set_array_store(None)
    for lock in store.held.values():
        lock.close()
