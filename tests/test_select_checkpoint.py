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


def test_with_several_opponents_the_pick_is_the_best_weakest_result(select_checkpoint):
    wins = {60_000: (40, 5, 30), 80_000: (25, 20, 22), 100_000: (30, 20, 10)}
    assert select_checkpoint.pick(wins) == 80_000  # 20 is the best of the fewest wins (5, 20, 10)
    # equal weakest results: the most wins in all, then the later step
    assert select_checkpoint.pick({60_000: (20, 30), 80_000: (20, 25), 100_000: (30, 20)}) == 100_000
    assert select_checkpoint.pick({60_000: (20, 30), 80_000: (30, 20)}) == 80_000
