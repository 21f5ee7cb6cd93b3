"""The play tool when things go wrong: a record target that cannot take a record is refused before
the game; a game that stops early (an error, a value the recorder refuses, Ctrl-C) keeps the steps
it played, with the reason; policy factories and policies that break their contract are named."""

from __future__ import annotations

import os

os.environ.setdefault("SDL_VIDEODRIVER", "dummy")

import re

import numpy as np
import pytest

from tank import battle_v0
from tank.controllers import BotController, PolicyController, PolicyError, load_policy_factory
from tank.env import TankEnv
from tank.episode import run_episode
from tank.play import main
from tank.recording import load_episode, partial_record_path

HEADLESS = ["--mode", "bvb", "--headless", "--seed", "3", "--max-steps", "12"]


def _env(max_cycles: int = 30) -> TankEnv:
    return battle_v0.parallel_env(controlled_teams=("red", "blue"), max_cycles=max_cycles)


def _bots(env: TankEnv) -> dict:
    return {agent: BotController("easy", seed=1) for agent in env.possible_agents}


# ---------------------------------------------------------------------- the target, before the game
@pytest.mark.parametrize(
    ("target", "reason"),
    [
        (lambda d: d, "is a directory; name a file in it"),
        (lambda d: d / "missing" / "x.npz", "folder .*missing does not exist"),
        (lambda d: d / "file.txt" / "x.npz", r"\S+/file\.txt is a file, not a folder"),
        (lambda d: d / "x.txt", r"a record is a NumPy archive, its file name ends in \.npz \(e\.g\. x\.txt\.npz\)"),
    ],
)
def test_a_record_target_that_cannot_take_the_record_is_refused_before_the_game(target, reason, tmp_path, capsys):
    (tmp_path / "file.txt").write_text("not a folder")
    path = target(tmp_path)
    with pytest.raises(SystemExit) as exit_info:
        main([*HEADLESS, "--record", str(path)])
    assert exit_info.value.code == 2
    captured = capsys.readouterr()
    assert captured.out == "", "no game was played"
    assert re.fullmatch(rf"python -m tank.play: error: --record {re.escape(str(path))}: {reason}.*",
                        captured.err.strip().splitlines()[-1])
    assert "Traceback" not in captured.err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["file.txt"], "nothing written"


def test_an_empty_record_target_and_a_lone_record_state_are_refused(capsys):
    with pytest.raises(SystemExit):
        main([*HEADLESS, "--record", ""])
    assert "error: --record '': an empty file name" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main([*HEADLESS, "--record-state"])
    assert "error: --record-state needs --record FILE" in capsys.readouterr().err


# ---------------------------------------------------------------------- a game that stops early
class _FailsAt:
    """Drives like the easy bot until the game reaches ``step``, then raises ``error``."""

    def __init__(self, step: int, error: BaseException) -> None:
        self.step, self.error, self.bot = step, error, BotController("easy", seed=1)

    def act(self, agent, observation, game):
        if game.step_count == self.step:
            raise self.error
        return self.bot.act(agent, observation, game)


def test_a_game_that_fails_midway_keeps_the_steps_it_played_with_the_reason(tmp_path):
    env = _env()
    controllers = {**_bots(env), "blue_1": _FailsAt(5, RuntimeError("the policy broke\nsecond line"))}
    target = tmp_path / "game.npz"
    with pytest.raises(RuntimeError, match="the policy broke") as error:
        run_episode(env, controllers, seed=0, record_to=target, metadata={"task": "battle"})
    partial = tmp_path / "game.partial.npz"
    assert partial_record_path(target) == partial
    assert error.value.__notes__ == [f"the 5 steps played before it are saved in {partial}"]
    assert not target.exists()
    kept = load_episode(partial)
    assert kept.num_steps == 5 and kept.metadata["steps"] == 5 and kept.metadata["task"] == "battle"
    assert kept.metadata["aborted_by"] == "RuntimeError: the policy broke"
    assert kept.metadata["completed"] is False and kept.metadata["winner"] is None
    # the steps kept are the game's: the first 5 of the same game played to its end
    whole = run_episode(_env(), _bots(env), seed=0, record=True).episode
    for name, array in kept.arrays().items():
        np.testing.assert_array_equal(array, getattr(whole, name)[: len(array)], err_msg=name)


def test_a_value_the_recorder_refuses_stops_the_game_and_keeps_the_steps_before_it(tmp_path, capsys, monkeypatch):
    """A planted observation outside its space at step 6: refused at that step, naming it, the
    agent and the element; the 6 steps before it are on disk."""
    real_step = TankEnv.step

    def step_with_a_bad_value(env, actions):
        observations, *rest = real_step(env, actions)
        if env.game.step_count == 7:
            observations["red_1"] = observations["red_1"].copy()
            observations["red_1"][3] = 7.0
        return (observations, *rest)

    monkeypatch.setattr(TankEnv, "step", step_with_a_bad_value)
    target = tmp_path / "game.npz"
    assert main([*HEADLESS, "--record", str(target)]) == 1
    captured = capsys.readouterr()
    partial = tmp_path / "game.partial.npz"
    assert captured.err.strip() == (
        "error: EpisodeRecorder step 6: observations['red_1'] holds 7 at element 3, outside its space [-1, 1]; "
        f"the 6 steps played before it are saved in {partial}"
    )
    kept = load_episode(partial)
    assert kept.num_steps == 6
    assert kept.metadata["aborted_by"].startswith("RecordingError: EpisodeRecorder step 6: observations['red_1']")


def _breaks_at(call: int, outcome):
    """A policy factory whose policies stand still, and at their ``call``-th call raise or return ``outcome``."""

    def factory(agent, observation_space, action_space):
        calls = []

        def policy(observation):
            calls.append(1)
            if len(calls) == call:
                if isinstance(outcome, BaseException):
                    raise outcome
                return outcome
            return np.array([0.0, 0.0, -1.0], np.float32)

        return policy

    return factory


def test_ctrl_c_keeps_the_steps_played(tmp_path, capsys):
    target = tmp_path / "game.npz"
    factories = {"blue": _breaks_at(4, KeyboardInterrupt())}
    assert main([*HEADLESS, "--record", str(target)], policy_factories=factories) == 130
    partial = tmp_path / "game.partial.npz"
    assert f"interrupted: the 3 steps played before it are saved in {partial}" in capsys.readouterr().err
    kept = load_episode(partial)
    assert kept.num_steps == 3 and kept.metadata["aborted_by"] == "KeyboardInterrupt"


def test_a_policy_that_returns_a_bad_action_midway_is_named_and_the_steps_are_kept(tmp_path, capsys):
    target = tmp_path / "game.npz"
    factories = {"blue": _breaks_at(5, np.array([0.0, 0.0, 5.0]))}
    assert main([*HEADLESS, "--record", str(target)], policy_factories=factories) == 1
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1
    assert re.fullmatch(r"error: policy:\S+_breaks_at.<locals>.factory for 'blue_0' returned a bad action: action of "
                        r"agent 'blue_0' is outside the action space \[-1, 1\]: .*; the 4 steps played before it are "
                        rf"saved in {re.escape(str(tmp_path / 'game.partial.npz'))}", err)
    assert load_episode(tmp_path / "game.partial.npz").num_steps == 4


def test_a_record_that_cannot_be_written_at_the_end_is_kept_elsewhere_and_said(tmp_path, capsys, monkeypatch):
    import tank.recording

    monkeypatch.setattr(tank.recording.tempfile, "tempdir", str(tmp_path / "tmp"))
    (tmp_path / "tmp").mkdir()
    real_save = tank.recording.save_episode
    target = tmp_path / "game.npz"

    def disk_full_at_the_target(path, episode):
        if str(path) == str(target):
            raise OSError(28, "No space left on device")
        return real_save(path, episode)

    monkeypatch.setattr(tank.recording, "save_episode", disk_full_at_the_target)
    assert main([*HEADLESS, "--record", str(target)]) == 1
    captured = capsys.readouterr()
    (fallback,) = (tmp_path / "tmp").iterdir()
    assert f"recorded 12 steps of 6 agents to {fallback}" in captured.out
    assert captured.err.strip() == (f"error: cannot write {target} (No space left on device); the record is saved in "
                                    f"{fallback} instead")
    assert load_episode(fallback).num_steps == 12


# ---------------------------------------------------------------------- policies and factories of the wrong type
def _returns_an_array(agent, observation_space, action_space):
    return np.zeros(3)


def _takes_nothing():
    return lambda observation: np.zeros(3)


@pytest.mark.parametrize(
    ("factory", "message"),
    [
        (42, "policy_factories['red']: int 42 is not callable; a policy factory is factory(agent, observation_space"),
        (_takes_nothing, "policy_factories['red']: the factory cannot be called as factory(agent, observation_space, "
                         "action_space) (too many positional arguments)"),
        (_returns_an_array, "the factory returned a ndarray for 'red_0', not a callable policy(observation) -> action"),
    ],
)
def test_a_factory_of_the_wrong_type_is_named(factory, message, capsys):
    with pytest.raises(SystemExit) as exit_info:
        main(HEADLESS, policy_factories={"red": factory})
    assert exit_info.value.code == 2
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err


def test_a_factory_named_on_the_command_line_is_checked(tmp_path, monkeypatch, capsys):
    (tmp_path / "breaks_on_import.py").write_text("raise RuntimeError('no GPU here')\n")
    (tmp_path / "holds_values.py").write_text("limit = 3\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    for spec, message in [
        ("breaks_on_import:f", "policy 'breaks_on_import:f': importing module 'breaks_on_import' failed "
                               "(RuntimeError: no GPU here)"),
        ("holds_values:limit", "policy 'holds_values:limit': int 3 is not callable"),
        ("holds_values:other", "policy 'holds_values:other': module 'holds_values' has no 'other'"),
    ]:
        with pytest.raises(SystemExit):
            main([*HEADLESS, "--red-policy", spec])
        assert message in capsys.readouterr().err
    with pytest.raises(PolicyError, match=r"policy 7: expected the text 'package.module:function', got int"):
        load_policy_factory(7)


@pytest.mark.parametrize(
    ("action", "message"),
    [
        ("up", r"must be real numbers, got 'up'"),
        ({"move": 1}, "must be real numbers"),
        (None, "must be real numbers"),
        ([True, False, True], "holds booleans"),
        ([0.0, np.nan, 1.0], "is not finite"),
        ([[0.0, 1.0], [1.0]], "cannot be read as a numeric array"),
    ],
)
def test_a_policy_output_of_the_wrong_type_is_named_with_the_agent(action, message):
    controller = PolicyController(lambda observation: action, name="policy:mine")
    with pytest.raises(PolicyError, match=r"^policy:mine for 'red_0' returned a bad action: action of agent 'red_0' "
                                          + message):
        controller.act("red_0", np.zeros(4), None)


def test_a_batch_of_one_is_an_action_and_a_non_callable_is_no_policy():
    controller = PolicyController(lambda observation: np.array([[0.5, 0.0, 1.0]]), name="batched")
    np.testing.assert_array_equal(controller.act("red_0", np.zeros(4), None), [0.5, 0.0, 1.0])
    with pytest.raises(PolicyError, match=r"^lonely: the policy is a str, not a callable policy\(observation\)"):
        PolicyController("not a policy", name="lonely")
    env = _env(max_cycles=3)
    with pytest.raises(ValueError, match=r"the controller of 'red_0' is a function, not a Controller"):
        run_episode(env, {**_bots(env), "red_0": lambda *args: np.zeros(3)})
