"""benchmark/select_checkpoint.py: which checkpoints of a run it plays, and which one it picks."""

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


def test_a_runs_checkpoints_come_in_step_order_from_the_first_step_asked(select_checkpoint, tmp_path):
    folder = tmp_path / "checkpoints"
    folder.mkdir()
    for name in ["step_100000.cleanrl_model", "step_20000.cleanrl_model", "step_60000.cleanrl_model",
                 "step_80000.cleanrl_model", "notes.txt", "step_40000.cleanrl_model.tmp"]:
        (folder / name).write_bytes(b"")
    found = select_checkpoint.run_checkpoints(tmp_path, from_step=60_000)
    assert [step for step, _ in found] == [60_000, 80_000, 100_000]  # numeric order, not the names'
    assert [path.name for _, path in found] == ["step_60000.cleanrl_model", "step_80000.cleanrl_model",
                                                "step_100000.cleanrl_model"]


def test_a_run_without_checkpoints_is_named_in_the_error(select_checkpoint, tmp_path):
    with pytest.raises(FileNotFoundError, match="no checkpoints/ folder"):
        select_checkpoint.run_checkpoints(tmp_path)
    (tmp_path / "checkpoints").mkdir()
    (tmp_path / "checkpoints" / "step_20000.cleanrl_model").write_bytes(b"")
    with pytest.raises(FileNotFoundError, match="from step 60000 on"):
        select_checkpoint.run_checkpoints(tmp_path, from_step=60_000)


def test_the_pick_is_the_most_wins_and_of_equal_wins_the_later_step(select_checkpoint):
    assert select_checkpoint.pick({60_000: 12, 80_000: 31, 100_000: 20}) == 80_000
    assert select_checkpoint.pick({60_000: 31, 80_000: 12, 100_000: 31}) == 100_000
    assert select_checkpoint.pick({200_000: 0}) == 200_000
