"""The run bookkeeping the scripts share (cleanrl_marl/training.py): argument ranges, schedules, the logs."""

import types

import numpy as np
import pytest
import torch
from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

from cleanrl_marl.envs import EpisodeStats
from cleanrl_marl.training import NON_NEGATIVE, POSITIVE, UNIT, Every, RunLog, check_args


def args_of(**changes):
    values = {name: 1 for name in POSITIVE} | {name: 0 for name in NON_NEGATIVE} | {name: 0.5 for name in UNIT}
    values |= {"alpha": 0.5, "policy_noise": 0.2, "total_timesteps": 100, "log_interval": 40}
    return types.SimpleNamespace(**{**values, **changes})


def test_check_args_names_the_flag_out_of_its_range():
    check_args(args_of(), positive=("total_timesteps",), non_negative=("policy_noise",), unit=("alpha",))
    with pytest.raises(ValueError, match="--batch-size must be positive, got 0"):
        check_args(args_of(batch_size=0))
    with pytest.raises(ValueError, match="--learning-starts must be >= 0, got -1"):
        check_args(args_of(learning_starts=-1))
    with pytest.raises(ValueError, match="--policy-noise must be >= 0, got -0.1"):
        check_args(args_of(policy_noise=-0.1), non_negative=("policy_noise",))
    with pytest.raises(ValueError, match=r"--alpha must be in \[0, 1\], got 1.5"):
        check_args(args_of(alpha=1.5), unit=("alpha",))
    with pytest.raises(ValueError, match=r"--gamma must be in \[0, 1\], got 1.5"):
        check_args(args_of(gamma=1.5))
    with pytest.raises(ValueError, match="--critic-learning-rate must be positive, got nan"):
        check_args(args_of(critic_learning_rate=float("nan")))  # NaN fails every range
    check_args(args_of(max_cycles=None))  # an optional flag not given
    with pytest.raises(ValueError, match="--max-cycles must be positive, got 0"):
        check_args(args_of(max_cycles=0))


def test_every_is_due_once_per_multiple_and_never_at_zero():
    every = Every(100)
    assert [steps for steps in range(8, 400, 8) if every(steps)] == [104, 200, 304]
    never = Every(0)
    assert not any(never(steps) for steps in range(0, 1000, 8))


def test_run_log_writes_the_cleanrl_keys_and_the_progress_lines(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    log = RunLog("run", args_of(), ["a", "b"])
    episodes = EpisodeStats(np.array([3.0, 5.0]), np.array([[1.0, 2.0], [2.0, 3.0]]), np.array([25, 25]), [None, None])
    log.episodes({"episodes": episodes}, 8)
    log.episodes({}, 16)  # no episode ended: nothing logged
    log.losses({"qf1_loss": torch.tensor([1.0, 3.0])}, 16)
    for steps in range(8, 100, 8):
        log.progress(steps, steps - 8)
    log.close()
    lines = capsys.readouterr().out.splitlines()
    assert len(lines) == 2 and lines[0].startswith("step        40/100") and lines[0].endswith("4.00")
    events = EventAccumulator(str(tmp_path / "runs" / "run"))
    events.Reload()
    value = lambda tag: [(e.step, e.value) for e in events.Scalars(tag)]
    assert value("charts/episodic_return") == [(8, 4.0)] and value("charts/episodic_length") == [(8, 25.0)]
    assert value("charts/episodic_return/b") == [(8, 2.5)]
    assert value("losses/qf1_loss") == [(16, 2.0)] and value("losses/qf1_loss/a") == [(16, 1.0)]
    assert "charts/SPS" in events.Tags()["scalars"]


def test_a_seeds_run_log_reads_its_own_copies_episodes_and_names_its_seed(tmp_path, monkeypatch, capsys):
    """In a run of several seeds (--num-seeds) the log of the seed of copies 2-3 sees only those copies' episodes."""
    monkeypatch.chdir(tmp_path)
    log = RunLog("run", args_of(seed=8), ["a", "b"], copies=(2, 4))
    episodes = EpisodeStats(np.array([3.0, 5.0, 7.0]), np.array([[1.0, 2.0], [2.0, 3.0], [3.0, 4.0]]),
                            np.array([25, 24, 23]), [None, "won", "lost"], copies=np.array([0, 2, 3]))
    log.episodes({"episodes": episodes}, 8)
    log.episodes({"episodes": EpisodeStats(np.array([9.0]), np.array([[4.0, 5.0]]), np.array([25]), [None],
                                           copies=np.array([4]))}, 16)  # the next seed's copy: nothing logged
    for steps in range(8, 48, 8):
        log.progress(steps, steps - 8)
    log.close()
    (line,) = capsys.readouterr().out.splitlines()
    assert line.startswith("seed   8  step        40/100") and line.endswith("6.00")  # (5 + 7) / 2
    events = EventAccumulator(str(tmp_path / "runs" / "run"))
    events.Reload()
    value = lambda tag: [(e.step, e.value) for e in events.Scalars(tag)]
    assert value("charts/episodic_return") == [(8, 6.0)] and value("charts/episodic_length") == [(8, 23.5)]
    assert value("charts/episodic_return/a") == [(8, 2.5)]
