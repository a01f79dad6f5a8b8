"""The suite's opt-in test order (tests/conftest.py ``--order``)."""

import dataclasses
from pathlib import Path

import pytest

from conftest import ordered, parse_order


@dataclasses.dataclass(frozen=True)
class Item:                      # what the ordering reads of a pytest item
    path: Path
    cls: object
    name: str


def _suite():
    items = []
    for f in ("a", "b", "c"):
        for cls in (None, "K"):
            items += [Item(Path(f"test_{f}.py"), cls, f"{f}.{cls}.{k}") for k in range(3)]
    return items


def _runs(items, key):
    """The values of ``key`` in order, consecutive repeats merged."""
    out = []
    for it in items:
        if not out or out[-1] != key(it):
            out.append(key(it))
    return out


def test_file_order_is_the_collected_order():
    items = _suite()
    assert ordered(items, "file") == items


def test_reverse_reverses_files_classes_and_tests():
    items = _suite()
    assert [i.name for i in ordered(items, "reverse")] == [i.name for i in reversed(items)]


def test_random_is_a_seeded_permutation_that_keeps_files_and_classes_together():
    items = _suite()
    a, b, c = (ordered(items, "random", s) for s in (1, 1, 2))
    assert a == b and a != c and a != items
    assert sorted(i.name for i in a) == sorted(i.name for i in items)
    # Each file and each (file, class) is one run: their fixtures are built once.
    assert len(_runs(a, lambda i: i.path)) == 3
    assert len(_runs(a, lambda i: (i.path, i.cls))) == 6


@pytest.mark.parametrize("value, expected", [("file", ("file", None)), ("reverse", ("reverse", None)),
                                             ("random:17", ("random", 17))])
def test_order_values(value, expected):
    assert parse_order(value) == expected


@pytest.mark.parametrize("value", ["random", "random:x", "shuffle", "reverse:3", ""])
def test_bad_order_values_name_the_fix(value):
    with pytest.raises(pytest.UsageError, match="use file, reverse or random:SEED"):
        parse_order(value)
