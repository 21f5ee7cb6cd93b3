"""benchmark/select_checkpoint.py: which of a run's checkpoints it picks (the listing: tests/test_checkpoints.py)."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture
def select_checkpoint(monkeypatch):
    monkeypatch.syspath_prepend(str(ROOT / "benchmark"))
    import select_checkpoint

    yield select_checkpoint
    sys.modules.pop("select_checkpoint", None)


def test_the_pick_is_the_most_wins_and_of_equal_wins_the_later_step(select_checkpoint):
    assert select_checkpoint.pick({60_000: 12, 80_000: 31, 100_000: 20}) == 80_000
    assert select_checkpoint.pick({60_000: 31, 80_000: 12, 100_000: 31}) == 100_000
    assert select_checkpoint.pick({200_000: 0}) == 200_000
